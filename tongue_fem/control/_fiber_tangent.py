"""numba kernel of the fibers' geometric tangent triplets (private; the wrapper is
:meth:`Fibers.add_tangent <tongue_fem.control.fibers.Fibers.add_tangent>`, the NumPy expression it
replaced kept in tests/test_fiber_tangents_match_numpy_bits.py)."""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _geometric_tangent(x, seg, tension, seg_fiber, rows, cols, vals):
    """COO triplets of K_s = (T/l) (I - n n^T) on the blocks [[+, -], [-, +]] of every segment
    with tension T > 0 and length l > 0; returns (ns, n_on): the segments written and those with
    T > 0 (the NumPy code appended its four arrays, empty or not, when n_on > 0).

    x (n, 3) [m]; seg (n_seg, 2) int64; tension (n_fibers,) [N]; seg_fiber (n_seg,) int64; rows,
    cols (36 n_seg,) int64, vals (36 n_seg,) [N/m]: filled as the former NumPy code's four
    appended arrays one after the other, blocks (a, a) +, (b, b) +, (a, b) -, (b, a) -, each over
    the kept segments in order, 3 x 3 row-major. Per segment d = x_b - x_a, l = sqrt((d0^2 + d1^2)
    + d2^2) (np.linalg.norm(d, axis=1)'s sum), n = d / l, entry (i, j) = (T / l) (e_ij - n_i n_j)
    and its sign times that: the bits of the NumPy expression.
    """
    ns = 0
    n_on = 0
    keep = np.empty(seg.shape[0], np.int64)
    L = np.empty(seg.shape[0])
    for s in range(seg.shape[0]):
        T = tension[seg_fiber[s]]
        if not T > 0:
            continue
        n_on += 1
        a, b = seg[s, 0], seg[s, 1]
        d0, d1, d2 = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1], x[b, 2] - x[a, 2]
        ls = np.sqrt((d0 * d0 + d1 * d1) + d2 * d2)
        if not ls > 0:
            continue
        keep[ns] = s
        L[ns] = ls
        ns += 1
    P = np.empty(9)
    for q in range(ns):
        s = keep[q]
        a, b = seg[s, 0], seg[s, 1]
        ls = L[q]
        n0, n1, n2 = (x[b, 0] - x[a, 0]) / ls, (x[b, 1] - x[a, 1]) / ls, (x[b, 2] - x[a, 2]) / ls
        nv = (n0, n1, n2)
        c = tension[seg_fiber[s]] / ls
        for i in range(3):
            for j in range(3):
                e = 1.0 if i == j else 0.0
                P[3 * i + j] = c * (e - nv[i] * nv[j])
        for blk in range(4):
            ra = a if blk == 0 or blk == 2 else b
            cb = a if blk == 0 or blk == 3 else b
            sgn = 1.0 if blk < 2 else -1.0
            o = blk * 9 * ns + 9 * q
            for i in range(3):
                for j in range(3):
                    rows[o + 3 * i + j] = 3 * ra + i
                    cols[o + 3 * i + j] = 3 * cb + j
                    vals[o + 3 * i + j] = sgn * P[3 * i + j]
    return ns, n_on
