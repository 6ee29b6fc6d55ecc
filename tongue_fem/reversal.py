"""Which nodes carry a step-to-step velocity reversal (the health check's period-2 stop).

The check (:meth:`~tongue_fem.simulation.Simulation._check`) stops a central-difference run whose
v(n-1/2) . M v(n+1/2) has stayed negative: the velocities flip sign every step. That is either the
whole mesh past its stable step or a few nodes chattering, e.g. contact nodes at the edge of a
target while the rest of the tongue has come to rest (issue 16, round 16: two soft-palate nodes
of the ICP tongue under strong commands, ~1 um at ~0.05 m/s, steady for 70 ms before the stop). The
stop's message says which, so that the user does not shorten a step that is not the cause.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Carriers:
    """The nodes that carry a velocity reversal.

    nodes : the nodes with the largest reversal, largest first (at most ``top``)
    share : the part of the whole reversal they carry, in [0, 1]
    pairs : the contact pairs whose nodes they include
    release_hint : the contact does not release nodes held off their target (``al_release``
        false), so the message names the key
    """

    nodes: tuple
    share: float
    pairs: tuple
    release_hint: bool

    @property
    def contact_chatter(self) -> bool:
        """A few contact nodes carry most of it: a contact chatter, not the mesh past its step."""
        return self.share >= 0.5 and bool(self.pairs)

    def clause(self) -> str:
        """The sentence the stop's message ends with, e.g. ". The reversal is carried by nodes 821,
        408 (93 % of it), contact nodes of 'soft_palate': a contact chatter, which a smaller step may
        not cure" (and, without ``al_release``, the key that releases such nodes), or ". It is spread
        over the mesh (nodes ... carry 4 % of it)"."""
        names = ", ".join(str(i) for i in self.nodes)
        if self.share < 0.5:
            return f". It is spread over the mesh (nodes {names} carry {100 * self.share:.0f} % of it)"
        where = ""
        if self.pairs:
            where = (f", contact nodes of {', '.join(repr(n) for n in self.pairs)}: a contact chatter, which a "
                     "smaller step may not cure")
            if self.release_hint:
                where += " ([contact] al_release = true releases a node that a held multiplier pushes from outside its target)"
        return f". The reversal is carried by nodes {names} ({100 * self.share:.0f} % of it){where}"


def find_carriers(model, v_previous: np.ndarray, v_new: np.ndarray, top: int = 3) -> Carriers | None:
    """The nodes whose reversal dominates (:class:`Carriers`), or None when no node reverses.

    Parameters
    ----------
    model : Model with ``mass`` (n_nodes,) [kg] and ``components`` (a ``contact`` component's
        ``pairs`` name their nodes)
    v_previous, v_new : (n_nodes, 3) float64 [m/s], v(n-1/2) and v(n+1/2)
    top : how many nodes to name
    """
    e = np.asarray(model.mass) * np.einsum("ij,ij->i", v_previous, v_new)   # [J] x 2 per node
    neg = np.minimum(e, 0.0)
    total = float(neg.sum())
    if not total < 0.0:
        return None
    order = np.argsort(neg, kind="stable")[:top]
    order = order[neg[order] < 0.0]
    share = float(neg[order].sum()) / total
    pairs, released = [], True
    for c in getattr(model, "components", ()):
        if c.name == "contact":
            released = bool(getattr(c, "al_release", False))
            for p in c.pairs:
                if np.isin(order, p.nodes).any():
                    pairs.append(p.name)
    return Carriers(tuple(int(i) for i in order), share, tuple(pairs), not released)

