"""A contact pair (model nodes against a rigid target) and the per-run memory of the contact."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._sets import unique
from ..mesh.surface import QueryCache


class ContactPair:
    """Model nodes (the contact surface) against a rigid target.

    Parameters
    ----------
    name : str
    nodes : (k,) int64, model node indices (unique); only these nodes feel the contact
    target : Plane | Sphere | TriangleSurface (anything with ``query(points)``)
    fkn : float, normal stiffness factor (ANSYS FKN), default 0.1 (paper)
    ftoln : float [m], allowed penetration (ANSYS FTOLN, absolute), default 2e-4
    friction : float, Coulomb coefficient mu (0: frictionless)
    stiffness : None, float or (k,) [N/m], overrides the element-based normal stiffness
    tangential_factor : float, k_t = tangential_factor x k_n (friction stick stiffness)
    """

    def __init__(self, name: str, nodes, target, fkn: float = 0.1, ftoln: float = 2e-4, friction: float = 0.0,
                 stiffness=None, tangential_factor: float = 1.0):
        self.name = str(name)
        self.nodes = np.ascontiguousarray(nodes, dtype=np.int64).ravel()
        if len(self.nodes) == 0:
            raise ValueError(f"contact pair {name!r} has no nodes")
        if len(unique(self.nodes)) != len(self.nodes):
            raise ValueError(f"contact pair {name!r}: node indices repeat")
        if self.nodes.min() < 0:
            raise ValueError(f"contact pair {name!r}: negative node index")
        self.target = target
        self.fkn = float(fkn)
        self.ftoln = float(ftoln)
        self.friction = float(friction)
        self.tangential_factor = float(tangential_factor)
        if self.fkn <= 0 or self.ftoln < 0 or self.friction < 0 or self.tangential_factor <= 0:
            raise ValueError(f"contact pair {name!r}: need fkn > 0, ftoln >= 0, friction >= 0, "
                             f"tangential_factor > 0")
        if stiffness is not None:
            s = np.broadcast_to(np.asarray(stiffness, dtype=np.float64), self.nodes.shape).copy()
            if np.any(~(s > 0)):
                raise ValueError(f"contact pair {name!r}: stiffness must be > 0")
            stiffness = s
        self.stiffness = stiffness

    @property
    def n_nodes(self) -> int:
        return int(len(self.nodes))


class PairMemory:
    """A pair's run entry: multipliers, friction anchors, the quasi-static gate's history, the
    query cache, the last normal stiffness used and the run's statistics."""

    def __init__(self, pair: ContactPair):
        k = pair.n_nodes
        self.lam = np.zeros(k)            # [N]
        self.anchor = np.zeros((k, 3))    # [m]
        self.anchored = np.zeros(k, bool)
        self.vn_prev = np.zeros(k)
        self.quiet = np.zeros(k)          # [s] time the node has been quasi-static (gate)
        self.t_prev = None
        self.cache_x = None
        self.cache_q = None
        self.search = QueryCache(k)       # per-node memory of the last full search (TriangleSurface)
        self.k = None                     # (k,) [N/m], last normal stiffness used
        self.k_scale = None               # the control.element_scale it was made for (None: passive)
        # bookkeeping: the statistics of _STATS live in one array, which the update kernel reads and
        # writes in place (contact._kernels._augment's stats)
        self.stats = np.zeros(len(_STATS))
        self.friction_dissipated = 0.0


    def __setstate__(self, d):
        # a run memory pickled before the search cache existed gets an empty one, one pickled
        # before the statistics array its attributes in one
        d = dict(d)
        if "stats" not in d:
            d["stats"] = np.array([float(d.pop(name, 0.0)) for name, _ in _STATS])
        elif len(d["stats"]) < len(_STATS):  # pickled before later statistics existed: they start at 0
            d["stats"] = np.concatenate([d["stats"], np.zeros(len(_STATS) - len(d["stats"]))])
        self.__dict__.update(d)
        if "search" not in d:
            self.search = QueryCache(len(self.lam))


def _stat(index: int, kind):
    def get(self):
        return kind(self.stats[index])

    def set_(self, value):
        self.stats[index] = value

    return property(get, set_)


# the run statistics of a pair, in the order of the update kernel's stats array: update_energy [J]
# (energy added by multiplier updates), n_updates, ignored_deep (nodes behind max_depth), n_active,
# pen [m] / force [N] (last accepted state's largest penetration / total normal force), their run
# maxima max_pen [m], max_force [N] and max_node_force [N], n_released (nodes released: outside
# the target by more than FTOLN with a multiplier still pushing, their lambda set to 0), and
# held_off [N] / max_held_off [N] (the last state's / the run's largest normal force on nodes
# outside the target by more than FTOLN: a held multiplier's push from outside, 0 with al_release)
_STATS = (("update_energy", float), ("n_updates", int), ("ignored_deep", int), ("n_active", int), ("pen", float),
          ("force", float), ("max_pen", float), ("max_force", float), ("max_node_force", float),
          ("n_released", int), ("held_off", float), ("max_held_off", float))
for _i, (_name, _kind) in enumerate(_STATS):
    setattr(PairMemory, _name, _stat(_i, _kind))


@dataclass
class ContactMemory:
    """The contact's run entry: one :class:`PairMemory` per pair."""

    pairs: list
