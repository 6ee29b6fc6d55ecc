"""numba kernels of the kept Newton-matrix pattern (private; wrapper in :mod:`.newton_matrix`,
plain-NumPy reference ``np.searchsorted`` in tests/test_newton_matrix.py)."""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _positions(P, row_ptr, n, keys):
    """The position in the sorted pattern keys P (row * n + col, int64) of each key, or -1 where
    a key is not in P: a binary search inside the key's row, P[row_ptr[r]:row_ptr[r + 1]]
    (row_ptr (n + 1,): where each row's keys start), instead of one over the whole pattern."""
    out = np.empty(len(keys), np.int64)
    for q in range(len(keys)):
        key = keys[q]
        r = key // n
        lo, hi = row_ptr[r], row_ptr[r + 1]
        while lo < hi:
            mid = (lo + hi) >> 1
            if P[mid] < key:
                lo = mid + 1
            else:
                hi = mid
        out[q] = lo if lo < row_ptr[r + 1] and P[lo] == key else -1
    return out
