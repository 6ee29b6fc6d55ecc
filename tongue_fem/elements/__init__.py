"""Element blocks (hex8 full / fbar / reduced, tet4 standard / anp) with numba kernels."""
from .block import DEFAULT_FORMULATION, FORMULATIONS, ElementBlock

__all__ = ["ElementBlock", "FORMULATIONS", "DEFAULT_FORMULATION"]
