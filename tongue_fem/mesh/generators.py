"""Structured meshes for verification scenes and tests."""
from __future__ import annotations

import numpy as np

from .mesh import Mesh

# Split of a hex (VTK order) into 6 tetrahedra around the 0-6 diagonal, all positively oriented.
_HEX_TO_TETS = np.array(
    [[0, 1, 2, 6], [0, 2, 3, 6], [0, 3, 7, 6], [0, 7, 4, 6], [0, 4, 5, 6], [0, 5, 1, 6]], dtype=np.int64
)


def box_mesh(size=(0.04, 0.02, 0.02), divisions=(8, 4, 4), cell_type="hex8", origin=(0.0, 0.0, 0.0),
             distortion=0.0, seed=0) -> Mesh:
    """A box [origin, origin + size] split into ``divisions`` hexahedra (or 6 tets per hex).

    Parameters
    ----------
    size : (3,) float [m]
    divisions : (3,) int, cells along x, y, z
    cell_type : "hex8" | "tet4"
    distortion : float, interior nodes are moved randomly by up to this fraction of the local
        cell size (0 gives a regular grid); the boundary stays flat so analytic solutions hold.
    seed : int, for the distortion (deterministic)

    Node sets: ``x_min``, ``x_max``, ``y_min``, ``y_max``, ``z_min``, ``z_max``, ``all``.
    """
    size = np.asarray(size, float)
    div = np.asarray(divisions, int)
    if np.any(size <= 0) or np.any(div < 1):
        raise ValueError(f"box size must be > 0 and divisions >= 1, got size={size}, divisions={div}")
    axes = [np.linspace(origin[k], origin[k] + size[k], div[k] + 1) for k in range(3)]
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    nodes = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
    nx, ny, nz = div + 1

    def nid(i, j, k):
        return (i * ny + j) * nz + k

    i, j, k = np.meshgrid(np.arange(div[0]), np.arange(div[1]), np.arange(div[2]), indexing="ij")
    i, j, k = i.ravel(), j.ravel(), k.ravel()
    hexes = np.stack(
        [nid(i, j, k), nid(i + 1, j, k), nid(i + 1, j + 1, k), nid(i, j + 1, k),
         nid(i, j, k + 1), nid(i + 1, j, k + 1), nid(i + 1, j + 1, k + 1), nid(i, j + 1, k + 1)], axis=1)
    if distortion:
        rng = np.random.default_rng(seed)
        h = size / div
        lo = np.asarray(origin, float)
        hi = lo + size
        interior = np.all((nodes > lo + 1e-12 * size) & (nodes < hi - 1e-12 * size), axis=1)
        nodes[interior] += distortion * h * rng.uniform(-0.5, 0.5, (int(interior.sum()), 3))
    if cell_type == "hex8":
        cells = {"hex8": hexes}
    elif cell_type == "tet4":
        cells = {"tet4": hexes[:, _HEX_TO_TETS].reshape(-1, 4)}
    else:
        raise ValueError(f"box cell_type must be 'hex8' or 'tet4', got {cell_type!r}")
    tol = 1e-9 * float(size.max())
    lo = np.asarray(origin, float)
    hi = lo + size
    sets = {"all": np.arange(len(nodes))}
    for a, name in enumerate("xyz"):
        sets[f"{name}_min"] = np.flatnonzero(np.abs(nodes[:, a] - lo[a]) < tol)
        sets[f"{name}_max"] = np.flatnonzero(np.abs(nodes[:, a] - hi[a]) < tol)
    ctype = "hex8" if cell_type == "hex8" else "tet4"
    return Mesh(nodes, cells, node_sets=sets, cell_sets={"all": {ctype: np.arange(len(cells[ctype]))}})
