"""The cube root of the material kernels (materials/_kernels.py, _cbrt_lanes) against a long-double
reference and against libm's cbrt, which it replaced for speed (issue 16).

Claims, written before the runs:
- on |J| in [1/2, 2] (where the iteration runs) the error is at most 1 ulp of the double result,
  at both signs, and the result is correctly rounded at least as often as libm's cbrt is;
- outside that range (0, tiny, huge, inf, nan, both signs) the values are libm's, bit for bit;
- cubes of short binary fractions (exactly representable) give the exact roots; the range ends are
  within 1 ulp.
"""
import numpy as np
import pytest
from numba import njit

from tongue_fem.materials import _kernels as MK


@njit(cache=True, error_model="numpy")  # as the element kernels that inline the stage
def _lanes_cbrt(J):
    """J^{1/3} by the kernels' lane stage, 8 lanes at a time (the last batch padded with 1)."""
    out = np.empty_like(J)
    S = np.ones(MK.N_SCRATCH)
    for b in range(0, J.shape[0], MK.NL):
        nb = min(MK.NL, J.shape[0] - b)
        for q in range(nb):
            S[MK.O_J + q] = J[b + q]
        MK._cbrt_lanes(S, nb)
        for q in range(nb):
            out[b + q] = S[MK.O_T + q]
    return out


@njit(cache=True)
def _libm_cbrt(J):
    """The C library's cbrt, element by element (numba lowers np.cbrt of a scalar to libm's cbrt,
    which the kernels called before round 4). NumPy's own np.cbrt is not it since NumPy 2.4 (its
    SIMD cbrt is correctly rounded at 99 % where libm's is at 56 %), so it is not the reference."""
    out = np.empty_like(J)
    for i in range(J.shape[0]):
        out[i] = np.cbrt(J[i])
    return out


def _ulps(x, exact):
    return np.abs(x.astype(np.longdouble) - exact) / np.spacing(np.abs(x)).astype(np.longdouble)


LONG = pytest.mark.skipif(np.finfo(np.longdouble).nmant < 60, reason="needs an 80-bit long double reference")


@LONG
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_error_at_most_one_ulp_and_rounded_as_often_as_libm(sign):
    J = sign * np.random.default_rng(5).uniform(0.5, 2.0, 200_000)
    exact = np.cbrt(J.astype(np.longdouble))
    t = _lanes_cbrt(J)
    libm = _libm_cbrt(J)
    assert _ulps(t, exact).max() <= 1.0
    rounded = np.mean(t == exact.astype(np.float64))
    assert rounded >= np.mean(libm == exact.astype(np.float64))
    assert rounded > 0.8


def test_outside_the_range_libm_bit_for_bit():
    J = np.array([0.0, -0.0, 1e-300, -1e-300, 0.49999, -0.3, 2.00001, 7.9, -1e6, 1e300, np.inf, -np.inf, np.nan])
    t = _lanes_cbrt(J)
    ref = _libm_cbrt(J)
    assert np.array_equal(t, ref, equal_nan=True)
    assert np.array_equal(np.signbit(t), np.signbit(ref))


@LONG
def test_range_ends_and_exact_cubes():
    roots = np.array([1.0, -1.0, 1.25, 0.875, 1.125, -0.8125, 1.0625, 0.9375, 1.1875])
    assert np.array_equal(_lanes_cbrt(roots ** 3), roots)  # r^3 is exact for these r
    ends = np.array([0.5, 2.0, -0.5, -2.0])
    assert _ulps(_lanes_cbrt(ends), np.cbrt(ends.astype(np.longdouble))).max() <= 1.0
