"""Small NumPy geometry helpers: hex8 Gauss-point Jacobians, volumes, surface orientation."""
from __future__ import annotations

import numpy as np

# VTK hex8 reference corners (xi, eta, zeta) in [-1, 1]
HEX8_CORNERS = np.array(
    [[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1], [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]],
    dtype=np.float64,
)
_G = 1.0 / np.sqrt(3.0)
GAUSS_2x2x2 = np.array([[i, j, k] for i in (-_G, _G) for j in (-_G, _G) for k in (-_G, _G)])


def hex8_shape_gradients(points: np.ndarray) -> np.ndarray:
    """dN/dxi at reference points (q, 3) -> (q, 8, 3)."""
    c = HEX8_CORNERS
    p = np.asarray(points, np.float64)
    f = 1.0 + p[:, None, :] * c[None, :, :]  # (q, 8, 3)
    g = np.empty_like(f)
    g[..., 0] = c[:, 0] * f[..., 1] * f[..., 2]
    g[..., 1] = c[:, 1] * f[..., 0] * f[..., 2]
    g[..., 2] = c[:, 2] * f[..., 0] * f[..., 1]
    return g / 8.0


def hex8_jacobians(nodes: np.ndarray, conn: np.ndarray, points: np.ndarray = GAUSS_2x2x2) -> np.ndarray:
    """det(dx/dxi) at each reference point of each hex8: (ne, q) [m^3 per unit reference volume]."""
    X = np.asarray(nodes)[np.asarray(conn, np.int64)]  # (ne, 8, 3)
    dN = hex8_shape_gradients(points)  # (q, 8, 3)
    J = np.einsum("eai,qaj->eqij", X, dN)
    return np.linalg.det(J)


def hex8_volumes(nodes: np.ndarray, conn: np.ndarray) -> np.ndarray:
    """(ne,) volumes [m^3] by 2x2x2 Gauss quadrature (exact for trilinear hexes)."""
    if len(conn) == 0:
        return np.zeros(0)
    return hex8_jacobians(nodes, conn).sum(1)  # Gauss weights are 1


def tet4_volumes(nodes: np.ndarray, conn: np.ndarray) -> np.ndarray:
    """(nt,) signed volumes [m^3] of VTK-ordered tets (positive when (0,1,2) is CCW seen from 3)."""
    if len(conn) == 0:
        return np.zeros(0)
    p = np.asarray(nodes)[np.asarray(conn, np.int64)]
    return np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0]) / 6.0


def orient_consistently(triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flip triangles so that neighbours agree (shared edges run opposite ways).

    Returns (triangles (nt, 3), component (nt,) int64 id of the edge-connected patch).
    Non-manifold edges (more than two triangles) are ignored for propagation.
    """
    tri = np.array(triangles, np.int64, copy=True)
    nt = len(tri)
    edges = {}
    for t in range(nt):
        for a, b in ((0, 1), (1, 2), (2, 0)):
            key = (min(tri[t, a], tri[t, b]), max(tri[t, a], tri[t, b]))
            edges.setdefault(key, []).append(t)
    nbrs = [[] for _ in range(nt)]
    for key, ts in edges.items():
        if len(ts) == 2:
            nbrs[ts[0]].append((ts[1], key))
            nbrs[ts[1]].append((ts[0], key))
    comp = -np.ones(nt, np.int64)

    def directed(t, key):
        for a, b in ((0, 1), (1, 2), (2, 0)):
            if (tri[t, a], tri[t, b]) == key:
                return 1
            if (tri[t, b], tri[t, a]) == key:
                return -1
        return 0

    c = 0
    for seed in range(nt):
        if comp[seed] >= 0:
            continue
        comp[seed] = c
        stack = [seed]
        while stack:
            t = stack.pop()
            for u, key in nbrs[t]:
                if comp[u] >= 0:
                    continue
                # consistent when the shared edge runs in opposite directions
                if directed(t, key) == directed(u, key):
                    tri[u] = tri[u, [0, 2, 1]]
                comp[u] = c
                stack.append(u)
        c += 1
    return tri, comp


def quads_to_triangles(faces: np.ndarray) -> np.ndarray:
    """(n, 4) quads, possibly degenerate (K == L: a triangle) -> (m, 3) triangles, same orientation."""
    out = []
    for f in np.asarray(faces, np.int64):
        u = []
        for n in f:
            if n not in u:
                u.append(int(n))
        if len(u) == 3:
            out.append(u)
        elif len(u) == 4:
            out.append([u[0], u[1], u[2]])
            out.append([u[0], u[2], u[3]])
    return np.array(out, np.int64).reshape(-1, 3)
