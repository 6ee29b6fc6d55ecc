"""numba kernels of the kept Newton-matrix pattern (private; wrapper in :mod:`.newton_matrix`,
plain-NumPy reference ``np.searchsorted`` in tests/test_newton_matrix.py)."""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _positions(P, row_ptr, n, keys):
    """The position in the sorted pattern keys P (row * n + col, int64) of each key, or -1 where
    a key is not in P: a binary search inside the key's row, P[row_ptr[r]:row_ptr[r + 1]]
    (row_ptr (n + 1,): where each row's keys start), instead of one over the whole pattern; a key
    one past the previous one found is looked for first at the next position (a 3 x 3 block's
    row of triplets: two of its three keys without a search)."""
    out = np.empty(len(keys), np.int64)
    prev, pkey = -1, -2
    for q in range(len(keys)):
        key = keys[q]
        if prev >= 0 and key == pkey + 1 and prev + 1 < P.shape[0] and P[prev + 1] == key:
            out[q] = prev + 1
        else:
            r = key // n
            lo, hi = row_ptr[r], row_ptr[r + 1]
            while lo < hi:
                mid = (lo + hi) >> 1
                if P[mid] < key:
                    lo = mid + 1
                else:
                    hi = mid
            out[q] = lo if lo < row_ptr[r + 1] and P[lo] == key else -1
        prev, pkey = out[q], key
    return out


@njit(cache=True)
def _symmetric_part(indptr, indices, data, out):
    """For a CSC (or CSR) matrix A with sorted indices: (structurally symmetric, max |a_ij - a_ji|,
    max |a_ij|, a NaN seen) and, when structurally symmetric, out = the values of (A + A^T) / 2 on
    A's own pattern, each (a_ij + a_ji) * 0.5 (the bits of SciPy's ``(A + A.T) * 0.5``: addition
    commutes exactly). The partner of entry p = (i, j) is found by the transpose's counting walk:
    taking the columns j in order, the next unread slot of column i holds row j when the pattern
    is symmetric (checked entry by entry: False as soon as a slot holds another row)."""
    n = indptr.shape[0] - 1
    nxt = indptr[:-1].copy()
    dmax = 0.0
    amax = 0.0
    nan = False
    for j in range(n):
        for p in range(indptr[j], indptr[j + 1]):
            i = indices[p]
            q = nxt[i]
            if q >= indptr[i + 1] or indices[q] != j:
                return False, dmax, amax, nan
            nxt[i] = q + 1
            a, b = data[p], data[q]
            d = abs(a - b)
            if not (d == d and a == a):
                nan = True
            if d > dmax:
                dmax = d
            if abs(a) > amax:
                amax = abs(a)
            out[p] = (a + b) * 0.5
    return True, dmax, amax, nan
