"""Gravity as a body force on the lumped nodal masses, for any head orientation.

Frame (ICP): +x posterior, +y lateral, +z superior. ``head``:

* ``"upright"``: g along -z (sitting or standing);
* ``"supine"``: lying on the back, face up: g along +x (toward the back of the head);
* ``"prone"``: lying face down: g along -x;
* ``"head_down"``: inverted: g along +z;
* a pitch angle theta [degrees] rotating the head backward from upright:
  g = |g| (sin theta, 0, -cos theta), so 0 is upright, 90 supine, -90 prone, 180 head down.
"""
from __future__ import annotations

import numpy as np

from .._sums import _axis0_weighted_difference
from ..protocols import Component

_NAMED = {"upright": 0.0, "supine": 90.0, "prone": -90.0, "head_down": 180.0}


def gravity_direction(head) -> np.ndarray:
    """Unit vector of gravity (3,) for a named head orientation or a pitch angle in degrees."""
    if isinstance(head, str):
        if head not in _NAMED:
            raise ValueError(f"unknown head orientation {head!r}; expected one of {sorted(_NAMED)} or an angle in degrees")
        theta = _NAMED[head]
    else:
        theta = float(head)
    th = np.deg2rad(theta)
    d = np.array([np.sin(th), 0.0, -np.cos(th)])
    d[np.abs(d) < 1e-15] = 0.0
    return d


class Gravity(Component):
    """Body force f_i = m_i g on every node [N].

    Parameters
    ----------
    acceleration : (3,) float64 [m/s^2], the gravity vector
    """

    name = "gravity"
    conservative = True

    def __init__(self, acceleration):
        self.g = np.asarray(acceleration, dtype=np.float64).reshape(3)
        self._mg = (None, None)  # (the mass array, m g (n, 3) [N]) of the last model

    def add_forces(self, model, state, control, f):
        mass, mg = self._mg
        if mass is not model.mass:  # m g once per model (the same products every step)
            mass, mg = model.mass, model.mass[:, None] * self.g[None, :]
            self._mg = (mass, mg)
        f += mg

    def potential_energy(self, model, state) -> float:
        # V = -sum m g . (x - X), zero in the reference configuration; the sum over nodes by a
        # kernel (NumPy's order for (m (x - X)).sum(0): the same bits, without its slow 3-wide reduction)
        s = np.empty(3)
        _axis0_weighted_difference(np.ascontiguousarray(model.mass, dtype=np.float64),
                                   np.ascontiguousarray(state.x, dtype=np.float64),
                                   np.ascontiguousarray(model.X, dtype=np.float64), s)
        return float(-s @ self.g)

    def summary(self, memory=None) -> dict:
        return {"acceleration_m_s2": self.g.tolist()}
