"""A supernodal sparse Cholesky in numba (BSD, no compiled dependency): the symbolic analysis kept
per pattern (:mod:`.symbolic`), the numeric factor and its solves (:mod:`.factor`)."""
from .factor import NotPositiveDefinite, SupernodalCholesky
from .symbolic import analyse

__all__ = ["NotPositiveDefinite", "SupernodalCholesky", "analyse"]
