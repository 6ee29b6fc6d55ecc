"""Node-to-rigid-surface contact with augmented-Lagrangian penalties (paper 2.2.3).

Targets: :class:`Plane`, :class:`Sphere`, :class:`TriangleSurface` (grid-accelerated, open or
closed). :class:`ContactPair` binds model nodes to a target; :class:`Contact` is the force
component (``name = "contact"``) that applies the penalties, updates the multipliers in
``after_step`` and reports ``summary()`` / ``history()``.
"""
from .contact import DEFAULT_FTOLN, Contact, ContactPair
from .targets import OrientationError, Plane, Query, Sphere, TriangleSurface

__all__ = ["DEFAULT_FTOLN", "Contact", "ContactPair", "OrientationError", "Plane", "Query", "Sphere",
           "TriangleSurface"]
