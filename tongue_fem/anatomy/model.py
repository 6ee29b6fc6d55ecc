"""Anatomy data: muscles with macro-fibers, hyoid springs, rigid target surfaces, node sets.

Everything is SI (metres, newtons, kg/m^3) and 0-based int64 indices into ``Anatomy.mesh.nodes``.

Force split (documented choice)
-------------------------------
Table 1 of the paper gives one force-generation capability rho_m [N] per muscle (both sides
together). We split it

* **equally between the two sides** of a paired muscle (``GGP_L`` and ``GGP_R`` get rho_m / 2 each;
  the unpaired ``SL`` keeps rho_SL), since the model is left/right symmetric, and
* **equally between the macro-fibers of a bundle** (rho_i = rho_bundle / n_f, so sum_i rho_i =
  rho_bundle). The lambda model already makes fiber i depend on its length through
  lambda_i = w_i lambda_m; weighting rho_i by w_i as well would count length twice and would give
  short fibers (the tip of GGA, the short TRANS fibers near the tip) almost no force. A macro-fiber
  stands for an equal share of the muscle's cross-section, which is also how ArtiSynth distributes a
  bundle's maximal force over its fibres.

``Muscle.fiber_rho`` returns the per-fiber rho_i [N].
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._sets import unique
from ..errors import AnatomyError
from ..mesh import Mesh
from ..mesh.surface import TriangleSurface
from .muscle_names import muscle_indices

#: Muscle groups in the order of CreateMuscles.mac.
MUSCLE_GROUPS = ("GGP", "GGM", "GGA", "STY", "GH", "MH", "HG", "VERT", "TRANS", "IL", "SL")
#: The 21 bundle names in the order of CreateMuscles.mac / Fibers.mac.
BUNDLE_NAMES = tuple(
    n for g in MUSCLE_GROUPS for n in ((g,) if g == "SL" else (g + "_L", g + "_R"))
)
#: Paper Table 1, force generation capability per muscle (both sides) [N].
PAPER_RHO = {"GGP": 29.0, "GGM": 26.0, "GGA": 12.0, "STY": 24.0, "GH": 18.0, "MH": 39.0, "HG": 65.0,
             "VERT": 30.0, "TRANS": 45.0, "IL": 19.0, "SL": 14.0}
#: Target-surface (contact pair) names.
PAIR_NAMES = ("hard_palate", "soft_palate", "mandible")


def split_bundle_name(name: str) -> tuple[str, str]:
    """``"GGP_L"`` -> ``("GGP", "L")``; ``"SL"`` -> ``("SL", "")``."""
    if name.endswith("_L") or name.endswith("_R"):
        return name[:-2], name[-1]
    return name, ""


def fiber_lengths(nodes: np.ndarray, fibers) -> np.ndarray:
    """Length [m] of each node chain (sum of its segment lengths): (n_f,)."""
    out = np.zeros(len(fibers))
    for i, ch in enumerate(fibers):
        p = nodes[np.asarray(ch, np.int64)]
        out[i] = float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())
    return out


@dataclass
class Muscle:
    """One muscle bundle.

    Attributes
    ----------
    name : bundle name, e.g. ``"GGP_L"`` or ``"SL"``
    group : muscle name of paper Table 1, e.g. ``"GGP"``
    side : ``"L"`` (y < 0), ``"R"`` (y > 0) or ``""`` (unpaired)
    cells : (n_c,) int64, global cell indices (hex8 block, then tet4 block)
    fibers : list of (k_i,) int64 node chains, k_i >= 2 (macro-fibers)
    rest_lengths : (n_f,) float64 [m], chain lengths in the reference configuration
    weights : (n_f,) float64, w_i = rest length / longest rest length of the muscle group
    rho : float [N], this bundle's force capability (sum of its fibers' rho_i)
    """

    name: str
    group: str
    side: str
    cells: np.ndarray
    fibers: list
    rest_lengths: np.ndarray
    weights: np.ndarray
    rho: float

    def __post_init__(self):
        self.cells = np.asarray(self.cells, np.int64).ravel()
        self.fibers = [np.asarray(f, np.int64).ravel() for f in self.fibers]
        self.rest_lengths = np.asarray(self.rest_lengths, np.float64).ravel()
        self.weights = np.asarray(self.weights, np.float64).ravel()

    @property
    def n_fibers(self) -> int:
        return len(self.fibers)

    @property
    def n_segments(self) -> int:
        return int(sum(len(f) - 1 for f in self.fibers))

    @property
    def fiber_rho(self) -> np.ndarray:
        """(n_f,) [N] per-fiber rho_i = rho / n_f (equal split, see the module docstring)."""
        n = max(self.n_fibers, 1)
        return np.full(self.n_fibers, self.rho / n)

    def segments(self) -> np.ndarray:
        """(n_segments, 2) int64 node pairs of all fiber segments."""
        segs = [np.stack([f[:-1], f[1:]], 1) for f in self.fibers]
        return np.concatenate(segs) if segs else np.zeros((0, 2), np.int64)


@dataclass
class SpringSet:
    """Linear springs from a mesh node to a fixed point or to another mesh node.

    Attributes
    ----------
    node : (k,) int64, the mesh node at one end (a hyoid node)
    anchor : (k, 3) float64 [m], the fixed end point (used when other_node == -1)
    other_node : (k,) int64, the mesh node at the other end, -1 when that end is the fixed anchor
    stiffness : (k,) float64 [N/m]
    rest_length : (k,) float64 [m]
    names : list of k str
    """

    node: np.ndarray
    anchor: np.ndarray
    other_node: np.ndarray
    stiffness: np.ndarray
    rest_length: np.ndarray
    names: list = field(default_factory=list)

    def __post_init__(self):
        self.node = np.asarray(self.node, np.int64).ravel()
        self.anchor = np.asarray(self.anchor, np.float64).reshape(-1, 3)
        self.other_node = np.asarray(self.other_node, np.int64).ravel()
        self.stiffness = np.asarray(self.stiffness, np.float64).ravel()
        self.rest_length = np.asarray(self.rest_length, np.float64).ravel()
        self.names = list(self.names)

    def __len__(self) -> int:
        return int(len(self.node))

    def lengths(self, x: np.ndarray) -> np.ndarray:
        """(k,) [m] current spring lengths for node positions x (n, 3)."""
        other = np.where(self.other_node[:, None] >= 0, x[np.maximum(self.other_node, 0)], self.anchor)
        return np.linalg.norm(x[self.node] - other, axis=1)


@dataclass
class TargetSurface:
    """A rigid triangulated surface (plain data); right-hand normals point TOWARD the tongue.

    vertices : (nv, 3) float64 [m]; triangles : (nt, 3) int64. Closest points and signed distances
    are those of its :meth:`surface` (the package's one closest-point code).
    """

    name: str
    vertices: np.ndarray
    triangles: np.ndarray

    def __post_init__(self):
        self.vertices = np.ascontiguousarray(self.vertices, np.float64).reshape(-1, 3)
        self.triangles = np.ascontiguousarray(self.triangles, np.int64).reshape(-1, 3)

    def normals(self) -> np.ndarray:
        """(nt, 3) unit normals (right-hand rule), pointing out of the rigid structure toward the tongue."""
        p = self.vertices[self.triangles]
        n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)

    def areas(self) -> np.ndarray:
        p = self.vertices[self.triangles]
        return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)

    def surface(self):
        """The :class:`~tongue_fem.mesh.surface.TriangleSurface` of these triangles (closest points,
        signed distances; normals toward the tongue are its allowed side)."""
        return TriangleSurface(self.vertices, self.triangles, self.name, check=False)


@dataclass
class Anatomy:
    """A tongue model ready for the scene builder.

    Attributes
    ----------
    mesh : Mesh, tongue hex8 cells then hyoid tet4 cells; node sets ``tongue``, ``hyoid``,
        ``midsagittal``, ``jaw_attachment``, ``hyoid_attachment``, ``tongue_fixed``, ``hyoid_insertion``,
        ``styloid``; cell sets ``tongue``, ``hyoid``, every bundle and every group
    muscles : list of Muscle, in BUNDLE_NAMES order
    springs : SpringSet (hyoid springs)
    surfaces : {pair: TargetSurface} for ``hard_palate``, ``soft_palate``, ``mandible``
    contact_nodes : {pair: (k,) int64} tongue surface nodes that may touch that surface
    rigid_nodes : (k,) int64, hyoid nodes + ``hyoid_insertion`` (one rigid body)
    fixed_nodes : (k,) int64, ``jaw_attachment`` + ``tongue_fixed`` + ``styloid``
    tissue_density : float [kg/m^3] (tongue hex8 cells)
    hyoid_density : float [kg/m^3] (hyoid tet4 cells)
    source : str, e.g. ``"builtin:tongue"`` or ``"icp:/path"``
    info : dict, free-form provenance and counts (JSON-serialisable)
    """

    mesh: Mesh
    muscles: list
    springs: SpringSet
    surfaces: dict
    contact_nodes: dict
    rigid_nodes: np.ndarray
    fixed_nodes: np.ndarray
    tissue_density: float = 1000.0
    hyoid_density: float = 1000.0
    source: str = ""
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        self.rigid_nodes = unique(np.asarray(self.rigid_nodes, np.int64))
        self.fixed_nodes = unique(np.asarray(self.fixed_nodes, np.int64))
        self.contact_nodes = {k: np.asarray(v, np.int64).ravel() for k, v in self.contact_nodes.items()}

    # ------------------------------------------------------------ muscles
    @property
    def muscle_names(self) -> list:
        return [m.name for m in self.muscles]

    @property
    def groups(self) -> list:
        out = []
        for m in self.muscles:
            if m.group not in out:
                out.append(m.group)
        return out

    def muscles_named(self, name: str) -> list:
        """Bundles a name resolves to: a group (``"GGP"`` -> GGP_L, GGP_R; ``"SL"`` -> SL) or a bundle.

        Raises AnatomyError naming the known names when nothing matches.
        """
        return [self.muscles[j] for j in muscle_indices(self.muscles, name)]

    @property
    def n_fibers(self) -> int:
        return int(sum(m.n_fibers for m in self.muscles))

    def all_fibers(self) -> list:
        """Every fiber chain, muscle by muscle (the model-wide fiber numbering)."""
        return [f for m in self.muscles for f in m.fibers]

    def fiber_muscle_index(self) -> np.ndarray:
        """(n_fibers,) int64, index into ``muscles`` of each fiber in the model-wide numbering."""
        return np.concatenate([np.full(m.n_fibers, i, np.int64) for i, m in enumerate(self.muscles)])

    # ----------------------------------------------------------- geometry
    def cell_volumes(self) -> dict:
        """{"hex8": (ne,), "tet4": (nt,)} reference volumes [m^3] (2x2x2 Gauss for hex8)."""
        from .geometry import hex8_volumes, tet4_volumes

        out = {}
        if "hex8" in self.mesh.cells:
            out["hex8"] = hex8_volumes(self.mesh.nodes, self.mesh.cells["hex8"])
        if "tet4" in self.mesh.cells:
            out["tet4"] = tet4_volumes(self.mesh.nodes, self.mesh.cells["tet4"])
        return out

    def tongue_volume(self) -> float:
        return float(self.cell_volumes().get("hex8", np.zeros(0)).sum())

    def hyoid_volume(self) -> float:
        return float(self.cell_volumes().get("tet4", np.zeros(0)).sum())

    def tongue_mass(self) -> float:
        return self.tissue_density * self.tongue_volume()

    def hyoid_mass(self) -> float:
        return self.hyoid_density * self.hyoid_volume()

    def muscle_volume(self, name: str) -> float:
        """Volume [m^3] of the union of the cells of the bundles ``name`` resolves to."""
        vol = np.concatenate([v for v in self.cell_volumes().values()])
        cells = unique(np.concatenate([m.cells for m in self.muscles_named(name)]))
        return float(vol[cells].sum())

    def penetration(self) -> dict:
        """{pair: (n_penetrating, max_depth_m, min_gap_m)} of contact nodes vs their target surface at rest."""
        out = {}
        for pair, surf in self.surfaces.items():
            nodes = self.contact_nodes.get(pair, np.zeros(0, np.int64))
            if len(nodes) == 0:
                out[pair] = (0, 0.0, float("nan"))
                continue
            d, _ = surf.surface().signed_distance(self.mesh.nodes[nodes])
            out[pair] = (int((d < 0).sum()), float(max(0.0, -d.min())), float(d.min()))
        return out

    def summary(self) -> dict:
        """JSON-friendly counts, masses and volumes."""
        return {
            "source": self.source,
            "n_nodes": self.mesh.n_nodes,
            "n_elements": {c: int(len(v)) for c, v in self.mesh.cells.items()},
            "tongue_volume_m3": self.tongue_volume(),
            "tongue_mass_kg": self.tongue_mass(),
            "hyoid_volume_m3": self.hyoid_volume(),
            "hyoid_mass_kg": self.hyoid_mass(),
            "muscles": {m.name: {"n_elements": int(len(m.cells)), "n_fibers": m.n_fibers,
                                 "n_segments": m.n_segments, "rho_N": m.rho} for m in self.muscles},
            "node_sets": {k: int(len(v)) for k, v in self.mesh.node_sets.items()},
            "n_springs": len(self.springs),
            "surfaces": {k: int(len(s.triangles)) for k, s in self.surfaces.items()},
            "contact_nodes": {k: int(len(v)) for k, v in self.contact_nodes.items()},
        }


def build_muscles(mesh: Mesh, bundles: dict, fibers: dict, rho: dict | None = None) -> list:
    """Muscle list from {bundle: global cell idx} and {bundle: [node chains]}.

    rho : {group: rho_m [N]} (default: paper Table 1), split equally between sides.
    Weights w_i use the longest rest length of the group (both sides).
    """
    rho = PAPER_RHO if rho is None else rho
    names = [n for n in BUNDLE_NAMES if n in bundles] + [n for n in bundles if n not in BUNDLE_NAMES]
    lengths = {n: fiber_lengths(mesh.nodes, fibers.get(n, [])) for n in names}
    longest = {}
    for n in names:
        g, _ = split_bundle_name(n)
        if len(lengths[n]):
            longest[g] = max(longest.get(g, 0.0), float(lengths[n].max()))
    n_sides = {}
    for n in names:
        g, _ = split_bundle_name(n)
        n_sides[g] = n_sides.get(g, 0) + 1
    out = []
    for n in names:
        g, side = split_bundle_name(n)
        L = lengths[n]
        w = L / longest[g] if len(L) else L
        out.append(Muscle(n, g, side, bundles[n], fibers.get(n, []), L, w, float(rho.get(g, 0.0)) / n_sides[g]))
    return out
