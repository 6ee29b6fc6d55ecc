"""Numba kernels of the triangle-surface queries (private): closest points, signed gaps, the grid.

All kernels are module-level ``@njit(cache=True)`` functions writing into preallocated outputs.
Feature codes returned by the closest-point routine (Ericson, *Real-Time Collision Detection*,
5.1.5): 0, 1, 2 = vertex a, b, c; 3, 4, 5 = edge ab, bc, ca; 6 = face interior.
Edge ``e`` of triangle (a, b, c) is (a, b) for e = 0, (b, c) for e = 1, (c, a) for e = 2.

Status codes written by the queries:
0 far (no triangle within the search radius, or outside the grid): gap = +inf;
1 active: closest point inside the surface, |gap| <= radius, gap >= -max_depth;
2 outside the footprint of an open surface (closest feature on its boundary): gap = +inf;
3 too deep behind the surface (gap < -max_depth): ignored, gap = +inf.
"""
from __future__ import annotations

import numpy as np
from numba import njit

FAR, ACTIVE, OUTSIDE, TOO_DEEP = 0, 1, 2, 3


@njit(cache=True)
def _closest_on_triangle(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz, q):
    """Closest point of triangle abc to p, written into q (3,); returns the feature code."""
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        q[0], q[1], q[2] = ax, ay, az
        return 0
    bpx, bpy, bpz = px - bx, py - by, pz - bz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        q[0], q[1], q[2] = bx, by, bz
        return 1
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        q[0], q[1], q[2] = ax + v * abx, ay + v * aby, az + v * abz
        return 3
    cpx, cpy, cpz = px - cx, py - cy, pz - cz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        q[0], q[1], q[2] = cx, cy, cz
        return 2
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        q[0], q[1], q[2] = ax + w * acx, ay + w * acy, az + w * acz
        return 5
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        q[0], q[1], q[2] = bx + w * (cx - bx), by + w * (cy - by), bz + w * (cz - bz)
        return 4
    denom = 1.0 / (va + vb + vc)
    v = vb * denom
    w = vc * denom
    q[0] = ax + abx * v + acx * w
    q[1] = ay + aby * v + acy * w
    q[2] = az + abz * v + acz * w
    return 6


@njit(cache=True)
def _closest_points(points, verts, tris, tri_idx, closest, feature):
    """Closest point of triangle tri_idx[i] to points[i], for every i (test/reference helper)."""
    q = np.empty(3)
    for i in range(points.shape[0]):
        t = tri_idx[i]
        a, b, c = tris[t, 0], tris[t, 1], tris[t, 2]
        feature[i] = _closest_on_triangle(points[i, 0], points[i, 1], points[i, 2],
                                          verts[a, 0], verts[a, 1], verts[a, 2],
                                          verts[b, 0], verts[b, 1], verts[b, 2],
                                          verts[c, 0], verts[c, 1], verts[c, 2], q)
        closest[i, 0], closest[i, 1], closest[i, 2] = q[0], q[1], q[2]


@njit(cache=True, inline="always")
def _feature_normal(t, f, tris, face_n, edge_n, edge_bnd, vert_n, vert_bnd):
    """(nx, ny, nz, on the boundary) of feature f of triangle t: the pseudo-normal of the closest
    feature (Baerentzen & Aanaes 2005): the face normal, the edge's mean face normal or the
    angle-weighted vertex normal."""
    if f == 6:
        return face_n[t, 0], face_n[t, 1], face_n[t, 2], False
    if f >= 3:
        e = f - 3
        return edge_n[t, e, 0], edge_n[t, e, 1], edge_n[t, e, 2], edge_bnd[t, e]
    v = tris[t, f]
    return vert_n[v, 0], vert_n[v, 1], vert_n[v, 2], vert_bnd[v]


@njit(cache=True, inline="always")
def _closest_brute(px, py, pz, verts, tris, q, best_q):
    """(d2, triangle, feature) of the closest triangle of all to p (closest point into best_q)."""
    best_d2 = np.inf
    best_t = np.int64(-1)  # int64, not a literal -1 (which compiled the per-point finish, now _gap_status, twice)
    best_f = np.int64(-1)
    for t in range(tris.shape[0]):
        a, b, c = tris[t, 0], tris[t, 1], tris[t, 2]
        f = _closest_on_triangle(px, py, pz, verts[a, 0], verts[a, 1], verts[a, 2],
                                 verts[b, 0], verts[b, 1], verts[b, 2],
                                 verts[c, 0], verts[c, 1], verts[c, 2], q)
        d2 = (px - q[0]) ** 2 + (py - q[1]) ** 2 + (pz - q[2]) ** 2
        if d2 < best_d2:
            best_d2, best_t, best_f = d2, t, f
            best_q[0], best_q[1], best_q[2] = q[0], q[1], q[2]
    return best_d2, best_t, best_f


@njit(cache=True)
def _gap_status(p0, p1, p2, best_t, best_d2, q0, q1, q2, nx, ny, nz, bnd, radius, max_depth, cutoff):
    """(gap [m], n0, n1, n2, status, triangle) of a point p from its closest triangle best_t (-1:
    none), squared distance best_d2 [m^2], closest point q and the pseudo-normal (nx, ny, nz) of
    the closest feature (``bnd``: on an open surface's boundary). An active point farther than
    ``cutoff`` on the allowed side is FAR (gap inf, normal 0, triangle -1).

    Scalars in, scalars out: a call per point with no array argument (:func:`_finish` writes the
    arrays). With the arrays passed in, the call was about a sixth of the time: the cached query, one
    closest-point evaluation per point, took 0.62-0.64 us a point warm and alone, 0.51-0.56 with this
    split (2.0 GHz machine, alternating repeated runs); in a run's loop about 10 % less."""
    if best_t < 0 or best_d2 > radius * radius:
        return np.inf, 0.0, 0.0, 0.0, FAR, np.int64(-1)
    if bnd:
        return np.inf, 0.0, 0.0, 0.0, OUTSIDE, best_t
    dx, dy, dz = p0 - q0, p1 - q1, p2 - q2
    dist = np.sqrt(best_d2)
    s = 1.0 if dx * nx + dy * ny + dz * nz >= 0.0 else -1.0
    g = s * dist
    if g < -max_depth:
        return np.inf, 0.0, 0.0, 0.0, TOO_DEEP, best_t
    if g > cutoff:
        return np.inf, 0.0, 0.0, 0.0, FAR, np.int64(-1)
    # direction of steepest increase of the signed distance; the pseudo-normal on the surface
    if dist > 1e-12 * (1.0 + abs(p0) + abs(p1) + abs(p2)):
        return g, s * dx / dist, s * dy / dist, s * dz / dist, ACTIVE, best_t
    return g, nx, ny, nz, ACTIVE, best_t


@njit(cache=True, inline="always")
def _finish(i, p, best_t, best_f, best_q, best_d2, tris, face_n, edge_n, edge_bnd, vert_n, vert_bnd,
            radius, max_depth, cutoff, gap, normal, closest, tri_out, status):
    """Point i's gap, normal, closest point (NaN when no triangle), triangle and status from its
    closest triangle/feature (:func:`_gap_status`), written into the outputs."""
    nx, ny, nz, bnd = 0.0, 0.0, 0.0, False
    if best_t >= 0:
        nx, ny, nz, bnd = _feature_normal(best_t, best_f, tris, face_n, edge_n, edge_bnd, vert_n, vert_bnd)
        closest[i, 0], closest[i, 1], closest[i, 2] = best_q[0], best_q[1], best_q[2]
    else:
        closest[i, 0], closest[i, 1], closest[i, 2] = np.nan, np.nan, np.nan
    g, n0, n1, n2, st, tr = _gap_status(p[0], p[1], p[2], best_t, best_d2, best_q[0], best_q[1], best_q[2],
                                        nx, ny, nz, bnd, radius, max_depth, cutoff)
    gap[i] = g
    normal[i, 0], normal[i, 1], normal[i, 2] = n0, n1, n2
    status[i] = st
    tri_out[i] = tr


@njit(cache=True)
def _query_brute(points, verts, tris, face_n, edge_n, edge_bnd, vert_n, vert_bnd, radius, max_depth, cutoff,
                 gap, normal, closest, tri_out, status):
    """Closest triangle by examining every triangle: O(n_tri) per point (reference/benchmark)."""
    q = np.empty(3)
    best_q = np.empty(3)
    p = np.empty(3)
    for i in range(points.shape[0]):
        p[0], p[1], p[2] = points[i, 0], points[i, 1], points[i, 2]
        best_d2, best_t, best_f = _closest_brute(p[0], p[1], p[2], verts, tris, q, best_q)
        _finish(i, p, best_t, best_f, best_q, best_d2, tris, face_n, edge_n, edge_bnd, vert_n, vert_bnd,
                radius, max_depth, cutoff, gap, normal, closest, tri_out, status)


@njit(cache=True)
def _grid_count(verts, tris, origin, h, dims, radius, counts):
    """Number of (cell, triangle) entries per cell: triangle AABBs grown by ``radius``."""
    for t in range(tris.shape[0]):
        lo = np.empty(3, np.int64)
        hi = np.empty(3, np.int64)
        for k in range(3):
            mn = min(verts[tris[t, 0], k], verts[tris[t, 1], k], verts[tris[t, 2], k]) - radius
            mx = max(verts[tris[t, 0], k], verts[tris[t, 1], k], verts[tris[t, 2], k]) + radius
            lo[k] = max(0, int(np.floor((mn - origin[k]) / h)))
            hi[k] = min(dims[k] - 1, int(np.floor((mx - origin[k]) / h)))
        for i in range(lo[0], hi[0] + 1):
            for j in range(lo[1], hi[1] + 1):
                for k in range(lo[2], hi[2] + 1):
                    counts[(i * dims[1] + j) * dims[2] + k] += 1


@njit(cache=True)
def _grid_fill(verts, tris, origin, h, dims, radius, start, items):
    """Fill the CSR cell lists (``start`` from the counts' cumulative sum)."""
    fill = start[:-1].copy()
    for t in range(tris.shape[0]):
        lo = np.empty(3, np.int64)
        hi = np.empty(3, np.int64)
        for k in range(3):
            mn = min(verts[tris[t, 0], k], verts[tris[t, 1], k], verts[tris[t, 2], k]) - radius
            mx = max(verts[tris[t, 0], k], verts[tris[t, 1], k], verts[tris[t, 2], k]) + radius
            lo[k] = max(0, int(np.floor((mn - origin[k]) / h)))
            hi[k] = min(dims[k] - 1, int(np.floor((mx - origin[k]) / h)))
        for i in range(lo[0], hi[0] + 1):
            for j in range(lo[1], hi[1] + 1):
                for k in range(lo[2], hi[2] + 1):
                    c = (i * dims[1] + j) * dims[2] + k
                    items[fill[c]] = t
                    fill[c] += 1


@njit(cache=True)
def _query_grid(points, verts, tris, face_n, edge_n, edge_bnd, vert_n, vert_bnd, radius, max_depth, cutoff,
                origin, h, dims, start, items, gap, normal, closest, tri_out, status):
    """Closest triangle within ``radius`` using the uniform grid.

    Every triangle closer than ``radius`` to a point of cell c is listed in c (triangle AABBs are
    grown by ``radius`` when the grid is built), so a query examines the one cell holding the point:
    cost O(1) to locate it plus O(m_c) closest-point evaluations, m_c the triangles listed in it.
    """
    q = np.empty(3)
    best_q = np.empty(3)
    p = np.empty(3)
    for i in range(points.shape[0]):
        p[0], p[1], p[2] = points[i, 0], points[i, 1], points[i, 2]
        best_d2 = np.inf
        best_t = np.int64(-1)
        best_f = np.int64(-1)
        inside = True
        cid = 0
        for k in range(3):
            r = (p[k] - origin[k]) / h
            if not (r >= 0.0 and r < dims[k]):  # also rejects NaN
                inside = False
                break
            cid = cid * dims[k] + int(r)
        if inside:
            for m in range(start[cid], start[cid + 1]):
                t = items[m]
                a, b, c = tris[t, 0], tris[t, 1], tris[t, 2]
                f = _closest_on_triangle(p[0], p[1], p[2], verts[a, 0], verts[a, 1], verts[a, 2],
                                         verts[b, 0], verts[b, 1], verts[b, 2],
                                         verts[c, 0], verts[c, 1], verts[c, 2], q)
                d2 = (p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2 + (p[2] - q[2]) ** 2
                if d2 < best_d2 or (d2 == best_d2 and t < best_t):
                    best_d2, best_t, best_f = d2, t, f
                    best_q[0], best_q[1], best_q[2] = q[0], q[1], q[2]
        _finish(i, p, best_t, best_f, best_q, best_d2, tris, face_n, edge_n, edge_bnd, vert_n, vert_bnd,
                radius, max_depth, cutoff, gap, normal, closest, tri_out, status)


@njit(cache=True)
def _signed_distance(points, verts, tris, face_n, edge_n, edge_bnd, vert_n, vert_bnd, dist, tri_out):
    """Signed distance of every point to the closest triangle (every triangle examined), the sign
    that of (p - q) . n with n the pseudo-normal of the closest feature, boundary features included
    (no footprint, radius or depth limit); the closest triangle's index in tri_out."""
    q = np.empty(3)
    best_q = np.empty(3)
    for i in range(points.shape[0]):
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        best_d2, best_t, best_f = _closest_brute(px, py, pz, verts, tris, q, best_q)
        nx, ny, nz, _ = _feature_normal(best_t, best_f, tris, face_n, edge_n, edge_bnd, vert_n, vert_bnd)
        s = 1.0 if (px - best_q[0]) * nx + (py - best_q[1]) * ny + (pz - best_q[2]) * nz >= 0.0 else -1.0
        dist[i] = s * np.sqrt(best_d2)
        tri_out[i] = best_t


@njit(cache=True)
def _query_grid_cached(points, verts, tris, face_n, edge_n, edge_bnd, vert_n, vert_bnd, radius, max_depth,
                       cutoff, origin, h, dims, start, items, c_p0, c_cell, c_tri, c_dist, c_next, c_stats,
                       gap, normal, closest, tri_out, status):
    """:func:`_query_grid` with a per-point cache of the last full search: the same results, bit for bit.

    A full search of point i (in grid cell c) stores its position p0, c, the K = c_tri.shape[1]
    triangles of c closest to p0 (c_tri[i], -1 padded) and the distance c_next[i] of the next one
    (the (K+1)-th; inf when c lists no more). At a later position p in the same cell, every triangle
    t of c not kept has d_t(p) >= d_t(p0) - |p - p0| >= c_next - |p - p0| (triangle inequality).
    The kept ones are evaluated nearest first (c_dist: their distances at p0) and the rest skipped
    once the nearest so far is below c_dist - |p - p0| - eps, as they cannot be nearer (usually
    one evaluation). When the closest kept triangle is nearer than c_next - |p - p0| - eps (eps = 1e-9 h covers
    the rounding of the computed distances, ~1e-16 m here), the closest triangle of c is a kept one,
    found with the full search's own closest-point calls and tie rule (smallest distance, then the
    lowest index: independent of the order of the candidates), and _finish gets the same arguments.
    Otherwise (another cell, the margin used up) the full search runs and refreshes the cache.
    c_stats[0] += answers without a full search (from the cache or an empty cell), c_stats[1] += full
    searches.
    """
    K = c_tri.shape[1]
    q = np.empty(3)
    best_q = np.empty(3)
    p = np.empty(3)
    kd = np.empty(K + 1)
    kt = np.empty(K + 1, np.int64)
    eps = 1e-9 * h
    for i in range(points.shape[0]):
        p[0], p[1], p[2] = points[i, 0], points[i, 1], points[i, 2]
        best_d2 = np.inf
        best_t = np.int64(-1)
        best_f = np.int64(-1)
        inside = True
        cid = 0
        for k in range(3):
            r = (p[k] - origin[k]) / h
            if not (r >= 0.0 and r < dims[k]):  # also rejects NaN
                inside = False
                break
            cid = cid * dims[k] + int(r)
        if not inside:
            c_cell[i] = -1
        elif start[cid] == start[cid + 1]:  # the cell lists no triangle: nothing to search
            c_cell[i] = -1
            c_stats[0] += 1
        else:
            hit = False
            if c_cell[i] == cid:
                dd = np.sqrt((p[0] - c_p0[i, 0]) ** 2 + (p[1] - c_p0[i, 1]) ** 2 + (p[2] - c_p0[i, 2]) ** 2)
                for j in range(K):
                    t = c_tri[i, j]
                    if t < 0:
                        break
                    # kept in ascending distance at p0: the rest are no nearer than c_dist - dd
                    if best_t >= 0 and np.sqrt(best_d2) < c_dist[i, j] - dd - eps:
                        break
                    a, b, c = tris[t, 0], tris[t, 1], tris[t, 2]
                    f = _closest_on_triangle(p[0], p[1], p[2], verts[a, 0], verts[a, 1], verts[a, 2],
                                             verts[b, 0], verts[b, 1], verts[b, 2],
                                             verts[c, 0], verts[c, 1], verts[c, 2], q)
                    d2 = (p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2 + (p[2] - q[2]) ** 2
                    if d2 < best_d2 or (d2 == best_d2 and t < best_t):
                        best_d2, best_t, best_f = d2, t, f
                        best_q[0], best_q[1], best_q[2] = q[0], q[1], q[2]
                if best_t >= 0:
                    hit = np.sqrt(best_d2) < c_next[i] - dd - eps
            if hit:
                c_stats[0] += 1
            else:
                c_stats[1] += 1
                best_d2 = np.inf
                best_t = np.int64(-1)
                best_f = np.int64(-1)
                n_kept = 0                   # the K + 1 smallest distances so far, ascending
                for m in range(start[cid], start[cid + 1]):
                    t = items[m]
                    a, b, c = tris[t, 0], tris[t, 1], tris[t, 2]
                    f = _closest_on_triangle(p[0], p[1], p[2], verts[a, 0], verts[a, 1], verts[a, 2],
                                             verts[b, 0], verts[b, 1], verts[b, 2],
                                             verts[c, 0], verts[c, 1], verts[c, 2], q)
                    d2 = (p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2 + (p[2] - q[2]) ** 2
                    if d2 < best_d2 or (d2 == best_d2 and t < best_t):
                        best_d2, best_t, best_f = d2, t, f
                        best_q[0], best_q[1], best_q[2] = q[0], q[1], q[2]
                    if n_kept < K + 1 or d2 < kd[K]:
                        j = n_kept if n_kept < K + 1 else K
                        while j > 0 and kd[j - 1] > d2:
                            if j < K + 1:
                                kd[j] = kd[j - 1]
                                kt[j] = kt[j - 1]
                            j -= 1
                        kd[j] = d2
                        kt[j] = t
                        if n_kept < K + 1:
                            n_kept += 1
                c_cell[i] = cid
                for j in range(K):
                    c_tri[i, j] = kt[j] if j < n_kept else -1
                    c_dist[i, j] = np.sqrt(kd[j]) if j < n_kept else np.inf
                c_next[i] = np.sqrt(kd[K]) if n_kept == K + 1 else np.inf
                c_p0[i, 0], c_p0[i, 1], c_p0[i, 2] = p[0], p[1], p[2]
        _finish(i, p, best_t, best_f, best_q, best_d2, tris, face_n, edge_n, edge_bnd, vert_n, vert_bnd,
                radius, max_depth, cutoff, gap, normal, closest, tri_out, status)
