"""An anatomy with its hexahedral tongue split into tetrahedra (6 per hex), for tet4 studies.

The split follows the hex's 0-6 diagonal (``tongue_fem.mesh.generators``), so a positively
oriented parallelepiped gives six positive tets; a strongly distorted hex can give an inverted one,
which is reported with its hex. Every cell set and muscle follows its cells: hex h becomes tets
6 h ... 6 h + 5 of the tet4 block, the hyoid tets come after them.
"""
from __future__ import annotations

import copy

import numpy as np

from ..mesh import Mesh
from ..mesh.generators import _HEX_TO_TETS
from .model import AnatomyError


def to_tet4(anatomy):
    """A copy of ``anatomy`` whose hex8 cells are split into tet4 cells (hyoid tets unchanged)."""
    mesh = anatomy.mesh
    hexes = mesh.cells.get("hex8")
    if hexes is None or not len(hexes):
        return anatomy
    n_hex = len(hexes)
    tets_t = hexes[:, _HEX_TO_TETS].reshape(-1, 4)
    X = mesh.nodes
    p = X[tets_t]
    vol = np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0]) / 6.0
    if np.any(vol <= 0):
        bad = int(np.flatnonzero(vol <= 0)[0])
        raise AnatomyError(f"splitting hex8 cell {bad // 6} into tets gives an inverted tet ({bad % 6} of 6); "
                           "use element = \"hex8\" for this mesh")
    old_tets = mesh.cells.get("tet4", np.zeros((0, 4), np.int64))
    tets = np.concatenate([tets_t, old_tets])

    def remap(cells_by_type):
        parts = []
        if "hex8" in cells_by_type:
            h = np.asarray(cells_by_type["hex8"], np.int64)
            parts.append((6 * h[:, None] + np.arange(6)).ravel())
        if "tet4" in cells_by_type:
            parts.append(6 * n_hex + np.asarray(cells_by_type["tet4"], np.int64))
        return {"tet4": np.concatenate(parts) if parts else np.zeros(0, np.int64)}

    new_mesh = Mesh(X.copy(), {"tet4": tets}, node_sets=dict(mesh.node_sets),
                    cell_sets={k: remap(v) for k, v in mesh.cell_sets.items()})
    out = copy.copy(anatomy)
    out.mesh = new_mesh
    muscles = []
    for m in anatomy.muscles:
        mm = copy.copy(m)
        c = np.asarray(m.cells, np.int64)       # global: hex block first (offset 0), then tets
        is_hex = c < n_hex
        mm.cells = np.concatenate([(6 * c[is_hex][:, None] + np.arange(6)).ravel(), 6 * n_hex + (c[~is_hex] - n_hex)])
        muscles.append(mm)
    out.muscles = muscles
    out.info = dict(anatomy.info, tetrahedralized=f"{n_hex} hex8 -> {6 * n_hex} tet4")
    return out
