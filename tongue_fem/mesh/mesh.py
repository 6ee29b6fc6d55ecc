"""The finite-element mesh: nodes, cells by type, named node and cell sets.

Conventions
-----------
* Units are SI: coordinates in metres.
* ``hex8`` cells use the VTK node order: nodes 0-3 counter-clockwise on the bottom face
  (seen from outside, i.e. from -zeta), 4-7 above them, so that the reference Jacobian is positive.
* ``tet4`` cells use the VTK order: (0, 1, 2) counter-clockwise seen from node 3.
* Cell indices are local to their cell type. A model numbers all cells globally as the hex8 block
  followed by the tet4 block (:meth:`Mesh.global_cell_index`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._sets import unique
from ..errors import MeshError

CELL_TYPES = ("hex8", "tet4")
NODES_PER_CELL = {"hex8": 8, "tet4": 4}

# Faces with outward normals (right-hand rule) for the VTK orders above.
HEX8_FACES = np.array(
    [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]],
    dtype=np.int64,
)
TET4_FACES = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]], dtype=np.int64)


@dataclass
class Mesh:
    """Nodes, cells per type and named sets.

    Attributes
    ----------
    nodes : (n_nodes, 3) float64 [m]
    cells : dict cell_type -> (n_cells, nodes_per_cell) int64, 0-based node indices
    node_sets : dict name -> (k,) int64 node indices
    cell_sets : dict name -> dict cell_type -> (k,) int64 cell indices local to that type
    """

    nodes: np.ndarray
    cells: dict = field(default_factory=dict)
    node_sets: dict = field(default_factory=dict)
    cell_sets: dict = field(default_factory=dict)

    def __post_init__(self):
        self.nodes = np.ascontiguousarray(self.nodes, dtype=np.float64)
        if self.nodes.ndim != 2 or self.nodes.shape[1] != 3:
            raise MeshError(f"nodes must have shape (n, 3), got {self.nodes.shape}")
        cells = {}
        for ctype, conn in self.cells.items():
            if ctype not in NODES_PER_CELL:
                raise MeshError(f"unknown cell type {ctype!r}; expected one of {CELL_TYPES}")
            conn = np.ascontiguousarray(conn, dtype=np.int64).reshape(-1, NODES_PER_CELL[ctype])
            if conn.size and (conn.min() < 0 or conn.max() >= self.n_nodes):
                bad = int(np.argmax((conn < 0).any(1) | (conn >= self.n_nodes).any(1)))
                raise MeshError(f"{ctype} cell {bad} references node outside 0..{self.n_nodes - 1}: {conn[bad]}")
            if len(conn):
                cells[ctype] = conn
        self.cells = {c: cells[c] for c in CELL_TYPES if c in cells}
        self.node_sets = {k: np.asarray(v, dtype=np.int64).ravel() for k, v in self.node_sets.items()}
        self.cell_sets = {
            k: {c: np.asarray(i, dtype=np.int64).ravel() for c, i in v.items()} for k, v in self.cell_sets.items()
        }

    # ------------------------------------------------------------------ sizes
    @property
    def n_nodes(self) -> int:
        return int(self.nodes.shape[0])

    def n_cells(self, cell_type: str | None = None) -> int:
        if cell_type is None:
            return int(sum(len(c) for c in self.cells.values()))
        return int(len(self.cells.get(cell_type, ())))

    def cell_offset(self, cell_type: str) -> int:
        """Global index of the first cell of ``cell_type`` (hex8 block first, then tet4)."""
        off = 0
        for c in CELL_TYPES:
            if c == cell_type:
                return off
            off += self.n_cells(c)
        raise MeshError(f"unknown cell type {cell_type!r}")

    def global_cell_index(self, cell_set: str) -> np.ndarray:
        """Global cell indices (hex8 block, then tet4 block) of a named cell set."""
        if cell_set not in self.cell_sets:
            raise MeshError(f"no cell set named {cell_set!r}; known: {sorted(self.cell_sets)}")
        parts = [self.cell_offset(c) + idx for c, idx in self.cell_sets[cell_set].items()]
        return np.concatenate(parts) if parts else np.zeros(0, np.int64)

    def used_nodes(self) -> np.ndarray:
        """Sorted indices of the nodes referenced by at least one cell."""
        if not self.cells:
            return np.zeros(0, np.int64)
        return unique(np.concatenate([c.ravel() for c in self.cells.values()]))

    # ------------------------------------------------------------- surfaces
    def boundary_faces(self, cell_set: str | None = None) -> dict:
        """Faces that belong to exactly one cell (of the whole mesh or of ``cell_set``).

        Returns
        -------
        dict with ``"quad"`` -> (n_q, 4) int64 and ``"tri"`` -> (n_t, 3) int64 node indices, ordered
        so that the right-hand normal points out of the cells. A degenerate hex face whose nodes
        repeat is reported as a triangle.
        """
        blocks = []  # every cell face in order (cell type, local face, cell), 4 columns (-1: none)
        for ctype, conn in self.cells.items():
            sel = conn
            if cell_set is not None:
                idx = self.cell_sets.get(cell_set, {}).get(ctype)
                if idx is None:
                    continue
                sel = conn[idx]
            sel = np.asarray(sel, dtype=np.int64)
            local = HEX8_FACES if ctype == "hex8" else TET4_FACES
            for f in local:
                fa = sel[:, f]
                if fa.shape[1] < 4:
                    fa = np.concatenate([fa, np.full((len(fa), 4 - fa.shape[1]), -1, np.int64)], axis=1)
                blocks.append(fa)
        faces = np.concatenate(blocks) if blocks else np.zeros((0, 4), np.int64)
        # a face's key: its distinct nodes sorted (-1 padded); a boundary face's key occurs once
        key = np.sort(faces, axis=1)
        key[:, 1:][key[:, 1:] == key[:, :-1]] = -1
        key = np.sort(key, axis=1)
        n_distinct = (key >= 0).sum(axis=1)
        if len(key):
            base = int(key.max()) + 2
            if base ** 4 < 2 ** 62:  # one integer per key (a sort of integers, ~10x faster than of rows)
                k1 = key + 1
                flat = ((k1[:, 0] * base + k1[:, 1]) * base + k1[:, 2]) * base + k1[:, 3]
                _, inverse, counts = np.unique(flat, return_inverse=True, return_counts=True)
            else:
                _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
            once = counts[inverse.reshape(-1)] == 1
        else:
            once = np.zeros(0, bool)
        keep = once & (n_distinct >= 3)
        # each kept face's nodes in its own order, a repeated node kept at its first place
        later = np.zeros(faces.shape, bool)
        for j in range(1, 4):
            later[:, j] = np.any(faces[:, j:j + 1] == faces[:, :j], axis=1)
        later |= faces < 0
        quads = faces[keep & (n_distinct == 4)]
        tri_rows = faces[keep & (n_distinct == 3)]
        tri_later = later[keep & (n_distinct == 3)]
        order = np.argsort(tri_later, axis=1, kind="stable")[:, :3]  # the three first occurrences
        tris = np.take_along_axis(tri_rows, order, axis=1)
        return {
            "quad": np.ascontiguousarray(quads, dtype=np.int64).reshape(-1, 4),
            "tri": np.ascontiguousarray(tris, dtype=np.int64).reshape(-1, 3),
        }

    def boundary_triangles(self, cell_set: str | None = None) -> np.ndarray:
        """Boundary faces split into triangles, outward oriented: (n_tri, 3) int64."""
        bf = self.boundary_faces(cell_set)
        q = bf["quad"]
        tri_q = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]]) if len(q) else np.zeros((0, 3), np.int64)
        return np.concatenate([tri_q, bf["tri"]]).astype(np.int64)

    def boundary_nodes(self) -> np.ndarray:
        bf = self.boundary_faces()
        return unique(np.concatenate([bf["quad"].ravel(), bf["tri"].ravel()]))

    # ----------------------------------------------------------------- I/O
    def to_meshio(self, point_data: dict | None = None, points: np.ndarray | None = None):
        import meshio

        names = {"hex8": "hexahedron", "tet4": "tetra"}
        return meshio.Mesh(
            self.nodes if points is None else points,
            [(names[c], conn) for c, conn in self.cells.items()],
            point_data=point_data or {},
        )

    @classmethod
    def from_meshio(cls, m) -> "Mesh":
        names = {"hexahedron": "hex8", "tetra": "tet4"}
        cells: dict = {}
        for block in m.cells:
            if block.type in names:
                key = names[block.type]
                cells[key] = np.concatenate([cells[key], block.data]) if key in cells else block.data
        if not cells:
            raise MeshError("the file holds no hexahedron or tetra cells")
        pts = np.asarray(m.points, dtype=np.float64)
        if pts.shape[1] == 2:
            raise MeshError("the file holds a 2D mesh; tongue_fem needs 3D points")
        node_sets = {}
        for k, v in m.point_sets.items():
            node_sets[k] = np.asarray(v, np.int64)
        return cls(pts, cells, node_sets=node_sets)

    @classmethod
    def read(cls, path) -> "Mesh":
        return cls.from_meshio(read_meshio(path, "mesh"))

    def write(self, path, point_data: dict | None = None) -> None:
        self.to_meshio(point_data).write(str(path))

    # -------------------------------------------------------------- geometry
    def select_nodes(self, predicate) -> np.ndarray:
        """Indices of the nodes where ``predicate(nodes) -> (n,) bool`` holds."""
        mask = np.asarray(predicate(self.nodes), dtype=bool)
        return np.flatnonzero(mask)


def read_meshio(path, what: str = "mesh"):
    """``meshio.read(path)``; any failure is a MeshError ``'cannot read <what> file <path>: <why>'``.

    meshio raises many types, prints its reasons and calls ``sys.exit(1)`` on a file it cannot
    parse: the SystemExit is caught and what it printed becomes the message (the library never
    prints).
    """
    import contextlib
    import io

    import meshio

    said = io.StringIO()
    try:
        with contextlib.redirect_stdout(said), contextlib.redirect_stderr(said):
            return meshio.read(str(path))
    except (Exception, SystemExit) as exc:
        why = " ".join(said.getvalue().split()) or str(exc) or type(exc).__name__
        raise MeshError(f"cannot read {what} file {path}: {why}") from None
