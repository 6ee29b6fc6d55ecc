"""Node-to-rigid-surface contact with augmented-Lagrangian penalties (paper 2.2.3).

Targets: :class:`Plane`, :class:`Sphere`, :class:`TriangleSurface` (grid-accelerated, open or
closed). :class:`ContactPair` binds model nodes to a target; :class:`Contact` is the force
component (``name = "contact"``) that applies the penalties, updates the multipliers in
``after_step`` and reports ``summary()`` / ``history()``.

Scene usage::

    contact = Contact.from_anatomy(anatomy, fkn=0.1)          # paper FTOLN per pair
    # or: Contact([ContactPair("hard_palate", nodes, TriangleSurface(V, T, "hard_palate"),
    #                          fkn=0.1, ftoln=2e-4)])
    model.components.append(contact)
    # time loop: integrator.step(...); then contact.after_step(model, accepted_state)
    # static / implicit solvers: converge, then contact.augment(model, state) and re-solve until it
    # returns 0 (no node penetrates more than FTOLN).

Units: metres, newtons; multipliers are nodal forces [N].
"""
from .contact import DEFAULT_FTOLN, Contact, ContactPair
from .targets import OrientationError, Plane, Query, Sphere, TriangleSurface

__all__ = ["DEFAULT_FTOLN", "Contact", "ContactPair", "OrientationError", "Plane", "Query", "Sphere",
           "TriangleSurface"]
