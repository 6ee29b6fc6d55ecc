"""The contact stiffness that the faceted targets' edges and vertices add (the turning normal).

A node whose closest point on a triangulated target lies on an edge or a vertex (not inside a
face) sees a normal n = (x - c) / g that turns as it moves: with t the edge's unit direction,

    dn/dx = (I - n n^T - t t^T) / g   (edge),     dn/dx = (I - n n^T) / g   (vertex)

(g the signed gap, c the closest point), so its contact force p n has the stiffness
-d(p n)/dx = k n n^T - p dn/dx. ``Contact.add_tangent`` holds k n n^T and notes that it neglects
this curvature term (exact inside faces); a static Newton solve that ends with a pressing node on a
palate edge then converges only linearly (ratio ~0.96 per iteration on fig3_supine). This module
gives the missing term -p dn/dx for the equilibrium's Jacobian. |g| is bounded below by
``min_gap`` [m] (the term diverges for a node exactly on an edge with a positive multiplier).
"""
from __future__ import annotations

import numpy as np

from ..mesh.surface import TriangleSurface


def _barycentric(P, A, B, C):
    v0, v1, v2 = B - A, C - A, P - A
    d00 = np.einsum("ij,ij->i", v0, v0)
    d01 = np.einsum("ij,ij->i", v0, v1)
    d11 = np.einsum("ij,ij->i", v1, v1)
    d20 = np.einsum("ij,ij->i", v2, v0)
    d21 = np.einsum("ij,ij->i", v2, v1)
    den = d00 * d11 - d01 * d01
    den = np.where(den != 0, den, 1.0)
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    return np.stack([1.0 - v - w, v, w], axis=1)


def add_curvature_tangent(model, state, control, rows: list, cols: list, vals: list,
                          min_gap: float = 1e-7, tol: float = 1e-9) -> int:
    """Append COO triplets of -p dn/dx for the pressing nodes whose closest feature on a
    TriangleSurface target is an edge or a vertex; returns how many nodes got one."""
    ct = model.component("contact")
    if ct is None:
        return 0
    mem = ct.entry(state)
    count = 0
    for i, pair in enumerate(ct.pairs):
        T = pair.target
        if not isinstance(T, TriangleSurface):
            continue
        # the query the contact component made at this state, if any (the same bits as a fresh one:
        # the cached grid search gives the uncached one's results, mesh/_surface_kernels.py)
        q = ct.query_at(i, state.x, mem.pairs[i])
        if q is None:
            q = T.query(state.x[pair.nodes])
        act = q.status == 1
        if not act.any():
            continue
        k = ct.penalty.stiffness(model, control, i)
        lam = mem.pairs[i].lam
        p = np.where(act, lam - k * np.where(act, q.gap, 0.0), 0.0)
        on = np.flatnonzero(act & (p > 0) & (q.triangle >= 0))
        if not len(on):
            continue
        tri = T.triangles[q.triangle[on]]
        V = T.vertices
        bc = _barycentric(q.closest[on], V[tri[:, 0]], V[tri[:, 1]], V[tri[:, 2]])
        zero = np.abs(bc) <= tol
        nz = zero.sum(1)
        feature = (nz >= 1)
        if not feature.any():
            continue
        sel = np.flatnonzero(feature)
        n = q.normal[on[sel]]
        P = np.eye(3)[None] - n[:, :, None] * n[:, None, :]
        edge = nz[sel] == 1
        for jj in np.flatnonzero(edge):
            keep = np.flatnonzero(~zero[sel[jj]])
            a, b = V[tri[sel[jj], keep[0]]], V[tri[sel[jj], keep[1]]]
            t = (b - a) / np.linalg.norm(b - a)
            P[jj] -= np.outer(t, t)
        g = q.gap[on[sel]]
        g = np.where(np.abs(g) < min_gap, np.where(g < 0, -min_gap, min_gap), g)
        Kb = -(p[on[sel]] / g)[:, None, None] * P
        d = 3 * pair.nodes[on[sel]]
        r_ = (d[:, None, None] + np.arange(3)[None, :, None]) + np.zeros((1, 1, 3), np.int64)
        c_ = (d[:, None, None] + np.arange(3)[None, None, :]) + np.zeros((1, 3, 1), np.int64)
        rows.append(r_.ravel())
        cols.append(c_.ravel())
        vals.append(Kb.ravel())
        count += len(sel)
    return count
