"""Tongue anatomy: the built-in parametric tongue, the ICP/ANSYS model reader, muscles and fibers.

``load_anatomy("builtin:tongue", resolution)`` or ``load_anatomy("icp:<dir>")`` return an
:class:`Anatomy` (see ``docs/ANATOMY.md``).
"""
from .model import (BUNDLE_NAMES, MUSCLE_GROUPS, PAIR_NAMES, PAPER_RHO, Anatomy, AnatomyError, Muscle, SpringSet,
                    TargetSurface)
from .builtin import builtin_tongue
from .icp import load_icp
from .io import read_anatomy, save_anatomy
from .loader import load_anatomy
from .tetrahedralize import to_tet4

__all__ = ["BUNDLE_NAMES", "MUSCLE_GROUPS", "PAIR_NAMES", "PAPER_RHO", "Anatomy", "AnatomyError", "Muscle",
           "SpringSet", "TargetSurface", "builtin_tongue", "load_anatomy", "load_icp", "read_anatomy", "save_anatomy", "to_tet4"]
