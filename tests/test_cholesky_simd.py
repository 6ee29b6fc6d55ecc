"""The vectorised dot of the supernodal solves (tongue_fem.cholesky._simd.dot8) keeps its fixed
sum order to the bit: against a NumPy expression of the order, at every length and memory offset,
and inside the compiled solves against the solves run as Python with that reference."""
from __future__ import annotations

import types

import numpy as np
import pytest
import scipy.sparse as sp
from numba import njit
from numba.core.errors import TypingError

from tongue_fem.cholesky import _kernels as K
from tongue_fem.cholesky._simd import dot8, dot8x4
from tongue_fem.cholesky.factor import SupernodalCholesky


def _reference_dot8(a, b):
    """The order of dot8 by NumPy, not as dot8's own loop: the products in rows of eight, summed
    row after row down each column (NumPy reduces over a C array's first axis in order, no
    pairwise split: the eight partial sums over i mod 8), combined as a tree, plus the sequential
    tail."""
    n = len(a)
    m = n // 8
    p = np.asarray(a[:8 * m], float) * np.asarray(b[:8 * m], float)
    s = p.reshape(m, 8).sum(axis=0) if m else np.zeros(8)
    r = 0.0
    for x, y in zip(a[8 * m:n], b[8 * m:n]):
        r += float(x) * float(y)
    return float((((s[0] + s[4]) + (s[1] + s[5])) + ((s[2] + s[6]) + (s[3] + s[7]))) + r)


@njit(cache=True)
def _dot_of_slices(a, b, o, n):
    return dot8(a[o:o + n], b[o:o + n])


def test_dot8_has_the_bits_of_the_reference_order_at_every_length_and_offset():
    rng = np.random.default_rng(3)
    # terms of mixed magnitude, so that another order would change the last bits
    a = rng.standard_normal(200) * np.exp(rng.uniform(-20, 20, 200))
    b = rng.standard_normal(200)
    for o in range(9):  # offsets that leave the vector loads unaligned
        for n in range(0, 75):
            assert _dot_of_slices(a, b, o, n) == _reference_dot8(a[o:o + n], b[o:o + n]), (o, n)


@njit(cache=True)
def _dot8x4_of(L, o, stride, n, b):
    return dot8x4(L, o, o + stride, o + 2 * stride, o + 3 * stride, n, b)


def test_dot8x4_gives_each_column_the_bits_of_dot8_at_every_length_and_offset():
    """Four columns sharing one buffer load: each its own dot8, whatever the length (the vector
    loop, the tail, both) and the columns' offsets (the loads unaligned)."""
    rng = np.random.default_rng(7)
    L = rng.standard_normal(700) * np.exp(rng.uniform(-20, 20, 700))
    b = rng.standard_normal(120)
    for o in (0, 1, 3, 5):
        for stride in (75, 80, 83):
            for n in range(0, 75):
                got = _dot8x4_of(L, o, stride, n, b[o:])
                ref = tuple(_reference_dot8(L[o + c * stride:o + c * stride + n], b[o:o + n]) for c in range(4))
                assert got == ref, (o, stride, n)
                assert dot8x4(L, o, o + stride, o + 2 * stride, o + 3 * stride, n, b[o:]) == ref  # as Python


def test_dot8_called_from_python_runs_the_same_order():
    """The plain-Python dot8 (for Python callers, or numba's JIT disabled) is the reference too."""
    rng = np.random.default_rng(4)
    a = rng.standard_normal(90) * np.exp(rng.uniform(-20, 20, 90))
    b = rng.standard_normal(90)
    for n in (0, 1, 7, 8, 9, 63, 90):
        assert dot8(a[:n], b[:n]) == _reference_dot8(a[:n], b[:n]) == _dot_of_slices(a, b, 0, n)


def test_dot8_differs_from_a_sequential_sum_so_the_order_test_can_fail():
    """The data above tell the orders apart (else the bit test would pass for any order)."""
    rng = np.random.default_rng(3)
    a = rng.standard_normal(200) * np.exp(rng.uniform(-20, 20, 200))
    b = rng.standard_normal(200)
    seq = 0.0
    for x, y in zip(a[:64], b[:64]):
        seq += x * y
    assert _dot_of_slices(a, b, 0, 64) != seq


def test_dot8_passes_nan_and_inf_through():
    a = np.array([1.0, np.nan] + [1.0] * 10)
    assert np.isnan(_dot_of_slices(a, np.ones(12), 0, 12))
    a = np.array([np.inf] + [1.0] * 11)
    assert _dot_of_slices(a, np.ones(12), 0, 12) == np.inf


def test_dot8_refuses_strided_arrays():
    @njit
    def strided(a):
        return dot8(a[::2], a[::2])

    with pytest.raises(TypingError, match="C-contiguous"):
        strided(np.ones(16))


def _reference_dot8x4(L, o0, o1, o2, o3, n, b):
    return tuple(_reference_dot8(L[o:o + n], b[:n]) for o in (o0, o1, o2, o3))


def _as_python(kernel):
    """A compiled kernel of tongue_fem.cholesky._kernels run as Python, with the reference dots
    (and its inlined helpers as Python)."""
    f = kernel.py_func
    g = {**vars(K), "dot8": _reference_dot8, "dot8x4": _reference_dot8x4}
    g["_forward4"] = types.FunctionType(K._forward4.py_func.__code__, g, "_forward4")
    return types.FunctionType(f.__code__, g, f.__name__)


def _spd(n, seed):
    rng = np.random.default_rng(seed)
    R = sp.random(n, n, density=0.04, random_state=rng) + sp.eye(n)
    return (R @ R.T + n * sp.eye(n)).tocsc()


@pytest.mark.parametrize("nrhs", [1, 3])
def test_the_compiled_solves_have_the_bits_of_the_python_solve_with_the_reference_dot(nrhs):
    A = _spd(120, 5)
    F = SupernodalCholesky(A)
    an = F.analysis
    assert np.max(np.diff(an.rp)) >= 16  # panels long enough for the vector loop
    B = np.ascontiguousarray(np.random.default_rng(1).standard_normal((A.shape[0], nrhs)))
    kernel = K._solve if nrhs == 1 else K._solve_many
    got, ref = np.empty_like(B), np.empty_like(B)
    kernel(an.first, an.rp, an.ri, an.px, F.Lx, an.perm, B, got)
    _as_python(kernel)(an.first, an.rp, an.ri, an.px, F.Lx, an.perm, B, ref)
    np.testing.assert_array_equal(got, ref)
    np.testing.assert_allclose(A @ got, B, rtol=0, atol=1e-10 * np.abs(B).max())


@njit(cache=True)
def _column_solve(first, rp, ri, px, Lx, perm, B, X):
    """The solve as round 9 had it, one column at a time (forward axpy per column, backward one
    dot8 per column): the reference the four-column blocks of _solve must match to the bit."""
    n, nrhs = B.shape
    ns = len(first) - 1
    y = np.empty(n)
    t = np.empty(n)
    for r in range(nrhs):
        for i in range(n):
            y[i] = B[perm[i], r]
        for s in range(ns):
            f, k = first[s], first[s + 1] - first[s]
            m, base = rp[s + 1] - rp[s], px[s]
            Rb = ri[rp[s] + k:rp[s + 1]]
            ts = t[:m]
            ts[:k] = y[f:f + k]
            ts[k:] = 0.0
            for j in range(k):
                cj = Lx[base + j * m + j:base + (j + 1) * m]
                xj = ts[j] / cj[0]
                ts[j] = xj
                tj = t[j + 1:m]
                cb = cj[1:]
                for i in range(m - j - 1):
                    tj[i] -= cb[i] * xj
            y[f:f + k] = ts[:k]
            tb = ts[k:]
            for i in range(m - k):
                y[Rb[i]] += tb[i]
        for s in range(ns - 1, -1, -1):
            f, k = first[s], first[s + 1] - first[s]
            m, base = rp[s + 1] - rp[s], px[s]
            Rb = ri[rp[s] + k:rp[s + 1]]
            ts = t[:m]
            tb = ts[k:]
            for i in range(m - k):
                tb[i] = y[Rb[i]]
            for j in range(k):
                ts[j] = y[f + j] - dot8(Lx[base + j * m + k:base + (j + 1) * m], tb)
            for j in range(k - 1, -1, -1):
                cj = Lx[base + j * m + j:base + j * m + k]
                ts[j] = (ts[j] - dot8(cj[1:], t[j + 1:k])) / cj[0]
            y[f:f + k] = ts[:k]
        for i in range(n):
            X[perm[i], r] = y[i]


def _mesh_like_spd(nx, seed):
    """A 3-dof-per-node stiffness-like SPD matrix on an nx^3 grid (supernodes of many columns)."""
    g = np.arange(nx ** 3).reshape(nx, nx, nx)
    rows, cols = [], []
    for d in range(3):
        a = np.take(g, range(nx - 1), axis=d).ravel()
        b = np.take(g, range(1, nx), axis=d).ravel()
        rows += [a, b]
        cols += [b, a]
    P = sp.coo_matrix((np.ones(sum(len(r) for r in rows)), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(nx ** 3, nx ** 3)).tocsr()
    P = (P + sp.eye(nx ** 3)).astype(bool).astype(float)
    rng = np.random.default_rng(seed)
    R = sp.kron(P, np.ones((3, 3))).tocoo()
    R.data = rng.standard_normal(R.nnz)
    R = sp.csr_matrix(R)
    return (R @ R.T + sp.diags(1e-3 * 10.0 ** rng.uniform(-2, 2, R.shape[0]))).tocsc()


@pytest.mark.parametrize("nx, seed", [(4, 0), (6, 1), (7, 2)])
def test_the_four_column_solve_has_the_bits_of_the_column_at_a_time_solve(nx, seed):
    """_solve's four-column blocks (forward: one pass over t per block; backward: dot8x4) repeat the
    column loops' operations entry by entry: the same bits, on panels of every width mod 4."""
    A = _mesh_like_spd(nx, seed)
    F = SupernodalCholesky(A, ordering="nd")
    an = F.analysis
    widths = np.diff(an.first)
    assert widths.max() >= 8 and {int(w) % 4 for w in widths if w >= 4} == {0, 1, 2, 3}  # every remainder
    rng = np.random.default_rng(seed)
    for scale in (1e-9, 1.0, 1e7):
        B = np.ascontiguousarray(rng.standard_normal((A.shape[0], 1)) * scale)
        got, ref = np.empty_like(B), np.empty_like(B)
        K._solve(an.first, an.rp, an.ri, an.px, F.Lx, an.perm, B, got)
        _column_solve(an.first, an.rp, an.ri, an.px, F.Lx, an.perm, B, ref)
        assert got.tobytes() == ref.tobytes()
        np.testing.assert_allclose(A @ got, B, rtol=0, atol=1e-8 * np.abs(B).max() * 1e3)
