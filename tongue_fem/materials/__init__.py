"""Hyperelastic laws (Yeoh family) and activation stiffening."""
from .activation import ARTISYNTH_MAX_FACTOR, max_stiffening_factor, stiffening_factor
from .yeoh import MooneyRivlin, NeoHookean, Yeoh

__all__ = ["Yeoh", "NeoHookean", "MooneyRivlin", "stiffening_factor", "max_stiffening_factor",
           "ARTISYNTH_MAX_FACTOR"]
