"""Plane sections of surfaces and solids: midsagittal contours.

A plane is given by a point ``p`` [m] and a normal ``n`` (any length; normalised here). The signed
distance of a point ``q`` is ``d = (q - p) . n``.

Robustness
----------
* Sign rule: a vertex with ``d >= 0`` counts as being on the positive side (``d == 0`` is treated
  as positive). This is the classic consistent perturbation: the plane is moved infinitesimally
  towards the negative side, so every edge is either crossed or not, and no vertex lies *on* the
  plane topologically. A cut passing exactly through mesh nodes (the midline nodes of a symmetric
  tongue) gives crossing points located on those nodes (the crossing parameter is 0).
  A consequence: a boundary face lying exactly in the plane belongs to the contour only if the
  solid lies on the negative side of the plane.
* Crossing points are identified by the mesh edge they lie on (its sorted node pair), never by
  comparing coordinates, and each edge's point is computed once; segments are chained through these
  edge identities.

Conventions for the returned polylines
--------------------------------------
* Each polyline is a float64 array (k, 3) [m] in 3D.
* A *closed* polyline repeats its first point at the end (``poly[0] == poly[-1]`` exactly);
  :func:`is_closed` tests this. Open polylines (from open surfaces, :func:`slice_triangles`)
  do not.
* Consecutive duplicate points (zero-length pieces made when the plane passes through a vertex)
  are removed.
* Loops cut from an outward-oriented closed surface (:func:`slice_mesh`) run counter-clockwise
  seen from the side the normal points to: the outer contour of a section has a positive
  :func:`polyline_area` about ``n``; a hole has a negative one, so the sum of the signed areas is the
  area of the section.
* :func:`in_plane_coords` maps to 2D (u, v) coordinates with ``v`` the in-plane "up" direction
  (+z projected, or +y when the plane is horizontal) and ``u = n x v``. For the default midsagittal
  plane (normal +y) this gives (u, v) = (x, z): +x (posterior) to the right, +z up, i.e. the
  tongue seen from its left side. Note that this (u, v) basis is left-handed about ``n``
  (``u x v = -n``), so loops that are counter-clockwise about ``n`` are clockwise in (u, v).
"""
from __future__ import annotations

import numpy as np

from .._sets import unique
from .mesh import Mesh

__all__ = [
    "MIDSAGITTAL",
    "as_plane",
    "plane_basis",
    "slice_mesh",
    "slice_triangles",
    "polyline_area",
    "in_plane_coords",
    "is_closed",
    "section_area",
]

#: The midsagittal plane y = 0: (point, unit normal).
MIDSAGITTAL = (np.zeros(3), np.array([0.0, 1.0, 0.0]))


def as_plane(plane=None, plane_point=None, plane_normal=None):
    """Normalise a plane description to ``(point (3,), unit normal (3,))`` float64.

    ``plane`` may be None (midsagittal y = 0), a ``(point, normal)`` pair, a dict with ``point`` and
    ``normal`` keys or an object with ``point`` and ``normal`` attributes. ``plane_point`` /
    ``plane_normal`` override the corresponding part.
    """
    if plane is None:
        p, n = MIDSAGITTAL
    elif isinstance(plane, dict):
        p, n = plane["point"], plane["normal"]
    elif isinstance(plane, (tuple, list, np.ndarray)):
        p, n = plane
    else:
        p, n = plane.point, plane.normal
    if plane_point is not None:
        p = plane_point
    if plane_normal is not None:
        n = plane_normal
    p = np.asarray(p, dtype=np.float64).reshape(3)
    n = np.asarray(n, dtype=np.float64).reshape(3)
    norm = float(np.linalg.norm(n))
    if not np.isfinite(norm) or norm == 0.0:
        raise ValueError(f"plane normal must be a finite non-zero vector, got {n}")
    return p.copy(), n / norm


def plane_basis(normal, up=None):
    """In-plane unit vectors ``(u, v)`` for the plane of normal ``normal``.

    ``v`` is ``up`` (default +z, or +y when the normal is within ~8 degrees of z) projected on the
    plane and normalised; ``u = n x v``. For n = +y: u = +x, v = +z.
    """
    n = np.asarray(normal, dtype=np.float64).reshape(3)
    n = n / np.linalg.norm(n)
    if up is None:
        up = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.99 else np.array([0.0, 1.0, 0.0])
    up = np.asarray(up, dtype=np.float64).reshape(3)
    v = up - np.dot(up, n) * n
    nv = np.linalg.norm(v)
    if nv < 1e-12:
        raise ValueError(f"'up' direction {up} is parallel to the plane normal {n}")
    v = v / nv
    u = np.cross(n, v)
    return u, v


def is_closed(poly) -> bool:
    """True when the polyline repeats its first point at its end (the closed convention)."""
    poly = np.asarray(poly)
    return len(poly) >= 2 and bool(np.array_equal(poly[0], poly[-1]))


# ----------------------------------------------------------------------------- core
def _segments(vertices, triangles, p, n):
    """Directed cut segments of the triangles by the plane.

    Returns ``(keys, points, seg)``: ``keys`` (m, 2) int64 the sorted node pairs of the crossed
    edges (the identity of each crossing point), ``points`` (m, 3) their crossing points [m], and
    ``seg`` (n_seg, 2) int64 indices into them of each cut triangle's segment (start, end),
    oriented as ``n x N_triangle`` (counter-clockwise about ``n`` around the solid for outward
    triangles): from the crossing of the triangle's positive -> negative edge to the crossing of
    its negative -> positive edge.
    """
    tri = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    X = np.asarray(vertices, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != 3:
        raise ValueError(f"vertices must have shape (n, 3), got {X.shape}")
    if len(tri) == 0:
        return np.zeros((0, 2), np.int64), np.zeros((0, 3)), np.zeros((0, 2), np.int64)
    if tri.min() < 0 or tri.max() >= len(X):
        raise ValueError("triangles reference vertices outside the vertex array")
    used = unique(tri)
    d = np.zeros(len(X))
    d[used] = (X[used] - p) @ n
    if not np.all(np.isfinite(d[used])):
        raise ValueError("positions hold NaN or inf: cannot slice")
    pos = d >= 0.0
    s = pos[tri]  # (nt, 3)
    cnt = s.sum(1)
    cut = (cnt == 1) | (cnt == 2)
    tri = tri[cut]
    s = s[cut]
    if len(tri) == 0:
        return np.zeros((0, 2), np.int64), np.zeros((0, 3)), np.zeros((0, 2), np.int64)
    # oriented edges k: tri[:, k] -> tri[:, (k+1)%3]
    a = tri
    b = tri[:, [1, 2, 0]]
    sa = s
    sb = s[:, [1, 2, 0]]
    exit_ = sa & ~sb  # positive -> negative: segment start
    entry = ~sa & sb  # negative -> positive: segment end
    # exactly one exit and one entry edge per cut triangle
    ke = np.argmax(exit_, axis=1)
    kn = np.argmax(entry, axis=1)
    rows = np.arange(len(tri))
    start_edges = np.stack([a[rows, ke], b[rows, ke]], axis=1)
    end_edges = np.stack([a[rows, kn], b[rows, kn]], axis=1)
    all_edges = np.sort(np.concatenate([start_edges, end_edges]), axis=1)
    ukeys, inv = np.unique(all_edges, axis=0, return_inverse=True)
    inv = np.asarray(inv).reshape(-1)
    seg = np.stack([inv[: len(tri)], inv[len(tri):]], axis=1)
    i, j = ukeys[:, 0], ukeys[:, 1]
    di, dj = d[i], d[j]
    t = di / (di - dj)  # di and dj have opposite "signs" under the d >= 0 rule, so di != dj
    pts = X[i] + t[:, None] * (X[j] - X[i])
    # a crossing whose end has d == 0 lies exactly on that vertex
    pts[di == 0.0] = X[i[di == 0.0]]
    pts[dj == 0.0] = X[j[dj == 0.0]]
    return ukeys, pts, seg


def _chain(seg, n_points):
    """Chain directed segments (n_seg, 2) of point ids into polylines of point ids.

    Segments are followed forward where possible; at a point where only a reversed segment
    continues (inconsistently oriented open surfaces), it is walked backwards. Open chains start
    at points of odd degree. Returns a list of (ids list, closed bool).
    """
    n_seg = len(seg)
    inc = [[] for _ in range(n_points)]  # point -> segment ids
    for s_id, (a, b) in enumerate(seg):
        inc[a].append(s_id)
        if b != a:
            inc[b].append(s_id)
    used = np.zeros(n_seg, bool)
    deg = np.array([len(x) for x in inc])

    def next_seg(pt):
        # prefer a segment leaving pt forward
        best = -1
        for s_id in inc[pt]:
            if used[s_id]:
                continue
            if seg[s_id, 0] == pt:
                return s_id
            if best < 0:
                best = s_id
        return best

    def walk(start_pt, first):
        ids = [start_pt]
        pt = start_pt
        s_id = first
        while s_id >= 0:
            used[s_id] = True
            a, b = seg[s_id]
            pt = b if a == pt else a
            ids.append(pt)
            if pt == start_pt:
                break
            s_id = next_seg(pt)
        return ids

    out = []
    # open chains first: from odd-degree points
    for pt in np.flatnonzero(deg % 2 == 1):
        while True:
            s_id = next_seg(pt)
            if s_id < 0:
                break
            ids = walk(pt, s_id)
            out.append((ids, len(ids) > 2 and ids[0] == ids[-1]))
    for s_id in range(n_seg):
        if used[s_id]:
            continue
        start = int(seg[s_id, 0])
        ids = walk(start, s_id)
        closed = ids[0] == ids[-1]
        if not closed:
            # can happen only at non-manifold points: try extending backwards from the start
            back = []
            pt = start
            while True:
                nxt = next_seg(pt)
                if nxt < 0:
                    break
                used[nxt] = True
                a, b = seg[nxt]
                pt = b if a == pt else a
                back.append(pt)
                if pt == ids[-1]:
                    break
            ids = back[::-1] + ids
            closed = ids[0] == ids[-1]
        out.append((ids, closed))
    return out


def _to_polylines(chains, pts, min_points=2):
    polys = []
    for ids, closed in chains:
        P = pts[np.asarray(ids, dtype=np.int64)]
        # drop consecutive exact duplicates (vertex-on-plane cases)
        keep = np.ones(len(P), bool)
        keep[1:] = np.any(P[1:] != P[:-1], axis=1)
        P = P[keep]
        if closed:
            if len(P) < 4:  # fewer than three distinct points: a degenerate loop
                continue
            if not np.array_equal(P[0], P[-1]):
                P = np.vstack([P, P[:1]])
        elif len(P) < min_points:
            continue
        polys.append(np.ascontiguousarray(P))
    return polys


def slice_triangles(vertices, triangles, plane=None, plane_point=None, plane_normal=None):
    """Cut a triangle surface by a plane.

    Parameters
    ----------
    vertices : (nv, 3) float [m]
    triangles : (nt, 3) int, 0-based vertex indices (orientation optional)
    plane : see :func:`as_plane` (default midsagittal y = 0); ``plane_point`` / ``plane_normal``
        override it.

    Returns
    -------
    list of (k, 3) float64 polylines [m]. Closed loops repeat their first point at the end (see
    :func:`is_closed`); open polylines (the surface has a border crossing the plane) do not.
    For a consistently outward-oriented closed surface loops are counter-clockwise about the
    normal (positive :func:`polyline_area` for an outer contour).
    """
    p, n = as_plane(plane, plane_point, plane_normal)
    _, pts, seg = _segments(vertices, triangles, p, n)
    if len(seg) == 0:
        return []
    return _to_polylines(_chain(seg, len(pts)), pts)


def slice_mesh(mesh_or_boundary, x=None, plane_point=(0.0, 0.0, 0.0), plane_normal=(0.0, 1.0, 0.0),
               cell_set=None, plane=None, closed_only=True):
    """Contour of a solid's boundary surface cut by a plane (default: the midsagittal plane y = 0).

    Parameters
    ----------
    mesh_or_boundary : :class:`~tongue_fem.mesh.Mesh` (its outward boundary triangles are used,
        those of ``cell_set`` when given, e.g. ``"tongue"`` to leave the hyoid out), or an
        (n_tri, 3) int array of outward boundary triangles (e.g. ``mesh.boundary_triangles()``
        computed once and reused for many frames), or a ``(vertices (n,3), triangles)`` pair.
    x : (n_nodes, 3) float [m], current node positions (default: the mesh's reference nodes or
        the pair's vertices).
    plane_point, plane_normal : (3,) the plane (the normal need not be unit). ``plane`` (any form
        accepted by :func:`as_plane`) takes precedence when given.
    cell_set : str or None, name of a mesh cell set whose boundary is cut.
    closed_only : bool, drop open chains (only a non-closed surface produces them).

    Returns
    -------
    list of (k, 3) float64 closed polylines [m], each repeating its first point at the end,
    counter-clockwise about the normal for outer contours (holes clockwise), so that
    ``sum(polyline_area(c, normal) for c in loops)`` is the section area [m^2].
    """
    if plane is not None:
        p, n = as_plane(plane)
    else:
        p, n = as_plane(None, plane_point, plane_normal)
    if isinstance(mesh_or_boundary, Mesh):
        tri = mesh_or_boundary.boundary_triangles(cell_set)
        X = mesh_or_boundary.nodes if x is None else x
    elif isinstance(mesh_or_boundary, (tuple, list)) and len(mesh_or_boundary) == 2 and np.ndim(
            mesh_or_boundary[0]) == 2:
        verts, tri = mesh_or_boundary
        X = verts if x is None else x
    else:
        tri = np.asarray(mesh_or_boundary)
        if x is None:
            raise ValueError("slice_mesh: pass the node positions x with a bare triangle array")
        X = x
        if cell_set is not None:
            raise ValueError("slice_mesh: cell_set needs a Mesh, not a triangle array")
    X = np.asarray(X, dtype=np.float64)
    _, pts, seg = _segments(X, tri, p, n)
    if len(seg) == 0:
        return []
    polys = _to_polylines(_chain(seg, len(pts)), pts)
    if closed_only:
        polys = [q for q in polys if is_closed(q)]
    return polys


# ----------------------------------------------------------------------------- measures
def polyline_area(poly, normal=(0.0, 1.0, 0.0)) -> float:
    """Signed area [m^2] enclosed by a polyline, about ``normal`` (positive counter-clockwise).

    ``poly`` is (k, 3) (closed or not: an open one is closed by its chord) or (k, 2) in-plane
    coordinates, in which case ``normal`` is ignored and the usual 2D shoelace area is returned.
    """
    P = np.asarray(poly, dtype=np.float64)
    if len(P) < 3:
        return 0.0
    P = P - P[0]
    Q = np.roll(P, -1, axis=0)
    if P.shape[1] == 2:
        return 0.5 * float(np.sum(P[:, 0] * Q[:, 1] - P[:, 1] * Q[:, 0]))
    n = np.asarray(normal, dtype=np.float64).reshape(3)
    n = n / np.linalg.norm(n)
    return 0.5 * float(np.cross(P, Q).sum(0) @ n)


def section_area(polylines, normal=(0.0, 1.0, 0.0)) -> float:
    """Sum of the signed areas of closed polylines [m^2] (outer loops minus holes)."""
    return float(sum(polyline_area(q, normal) for q in polylines if is_closed(q)))


def in_plane_coords(poly, plane=None, up=None):
    """2D coordinates (k, 2) [m] of points (k, 3) in the plane's (u, v) basis (see :func:`plane_basis`).

    Coordinates are absolute projections ``(q . u, q . v)`` (not relative to the plane point), so
    that for any plane y = c they are (x, z). ``plane``: see :func:`as_plane` (default y = 0).
    """
    _, n = as_plane(plane)
    u, v = plane_basis(n, up)
    P = np.asarray(poly, dtype=np.float64).reshape(-1, 3)
    return np.stack([P @ u, P @ v], axis=1)
