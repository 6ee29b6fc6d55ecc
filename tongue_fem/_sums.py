"""NumPy's pairwise summation in numba (private): kernels that replace ``np.sum`` of a float64
array give the very same bits with :func:`_np_sum` (numpy/_core/src/umath/loops_utils.h.src:
leaves of <= 128 items summed in 8 partial sums, a plain sum below 8 items, halves above)."""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _block(a, lo, n):
    """NumPy's pairwise-sum leaf (n <= 128): a plain sum below 8 items, else 8 partial sums."""
    if n < 8:
        res = -0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    m = n - n % 8
    while i < m:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True)
def _pairwise(a, lo, n):
    """Sum of a[lo:lo + n] in the order of NumPy's pairwise summation of a contiguous float64
    array (leaves of <= 128 items, halves n2 = n // 2 - (n // 2) % 8 above; numpy/_core/src/umath/
    loops_utils.h.src), so that ``np.sum`` and this kernel give the same bits. The recursion runs
    on an explicit stack (numba's cache does not keep recursive functions safely)."""
    if n <= 128:
        return _block(a, lo, n)
    s_lo = np.empty(64, np.int64)
    s_n = np.empty(64, np.int64)
    s_stage = np.empty(64, np.int64)
    partial = np.empty(64)
    sp = 0
    s_lo[0], s_n[0], s_stage[0] = lo, n, 0
    ret = 0.0
    while sp >= 0:
        m = s_n[sp]
        if m <= 128:
            ret = _block(a, s_lo[sp], m)
            sp -= 1
            continue
        n2 = m // 2
        n2 -= n2 % 8
        if s_stage[sp] == 0:
            s_stage[sp] = 1
            sp += 1
            s_lo[sp], s_n[sp], s_stage[sp] = s_lo[sp - 1], n2, 0
        elif s_stage[sp] == 1:
            partial[sp] = ret
            s_stage[sp] = 2
            sp += 1
            s_lo[sp], s_n[sp], s_stage[sp] = s_lo[sp - 1] + n2, m - n2, 0
        else:
            ret = partial[sp] + ret
            sp -= 1
    return ret


@njit(cache=True)
def _np_sum(a, n):
    """``np.sum(a[:n])`` of a contiguous float64 array, the same bits."""
    return _pairwise(a, np.int64(0), n)  # int64, not a literal 0: one compile of _pairwise and _block




@njit(cache=True)
def _axis0_weighted_difference(w, x, X, out):
    """out (3,) = (w[:, None] * (x - X)).sum(0) for x, X (n, 3), w (n,): NumPy's reduction over
    the first axis of a C-contiguous array adds the rows in order (no pairwise split), so does this."""
    out[0] = out[1] = out[2] = 0.0
    for i in range(x.shape[0]):
        for k in range(3):
            out[k] += w[i] * (x[i, k] - X[i, k])


@njit(cache=True, error_model="numpy")
def _max_ratio(a, b):
    """np.max(a / b) for a, b (n,) (the same number: NaN when any ratio is NaN, -inf for n = 0;
    ``np.max`` raises for n = 0 instead)."""
    best = -np.inf
    for i in range(a.shape[0]):
        r = a[i] / b[i]
        if r != r:
            return r
        if r > best:
            best = r
    return best


@njit(cache=True)
def _max_distance(x, X):
    """max_i |x_i - X_i| for x, X (n, 3) (-inf for n = 0): ``np.linalg.norm(x - X, axis=1).max()``'s
    numbers (the row's squares added in order, then the square root)."""
    best = -np.inf
    for i in range(x.shape[0]):
        a, b, c = x[i, 0] - X[i, 0], x[i, 1] - X[i, 1], x[i, 2] - X[i, 2]
        d = np.sqrt((a * a + b * b) + c * c)
        if d != d:  # NaN, as np.max gives it
            return d
        if d > best:
            best = d
    return best


@njit(cache=True)
def _same(a, b):
    """``np.array_equal(a, b)`` for two 1-D float64 arrays (NaN never equal), without NumPy's
    temporary and its Python layer."""
    if a.shape[0] != b.shape[0]:
        return False
    differ = False
    for d in range(a.shape[0]):
        differ |= a[d] != b[d]
    return not differ
