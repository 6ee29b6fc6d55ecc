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
from tongue_fem.cholesky._simd import dot8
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


def _as_python(kernel):
    """A compiled kernel of tongue_fem.cholesky._kernels run as Python, with the reference dot."""
    f = kernel.py_func
    return types.FunctionType(f.__code__, {**vars(K), "dot8": _reference_dot8}, f.__name__)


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
