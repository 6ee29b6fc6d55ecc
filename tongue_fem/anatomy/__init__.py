"""Tongue anatomy: the built-in parametric tongue, the ICP/ANSYS model reader, muscles and fibers.

``load_anatomy("builtin:tongue", resolution)`` or ``load_anatomy("icp:<dir>")`` return an
:class:`Anatomy` (see ``docs/ANATOMY.md``).
"""
from .model import (BUNDLE_NAMES, MUSCLE_GROUPS, PAIR_NAMES, PAPER_RHO, Anatomy, AnatomyError, Muscle, SpringSet,
                    TargetSurface)
from .icp import load_icp

__all__ = ["BUNDLE_NAMES", "MUSCLE_GROUPS", "PAIR_NAMES", "PAPER_RHO", "Anatomy", "AnatomyError", "Muscle",
           "SpringSet", "TargetSurface", "load_icp"]
