"""Force-velocity factor against the cited formula (GEPPETO constants, Laboissiere et al. 1996)."""
import numpy as np
import pytest

from tongue_fem.control.force_velocity import LABOISSIERE_1996, ForceVelocity, force_velocity


def reference(v, lr, f1=0.80, f2=0.5, f3=0.43, f4=0.8 / 1.5, f5=0.023 / 0.7):
    r = v / lr
    return max(0.0, f1 + f2 * np.arctan(f3 + f4 * r) + f5 * r)


def test_matches_formula_pointwise():
    lr = 0.045
    for v in (-0.5, -0.2, -0.1, -0.03, 0.0, 0.02, 0.1, 0.4, 2.0):
        assert force_velocity(v, lr) == pytest.approx(reference(v, lr), rel=1e-14, abs=1e-15)


def test_shape_isometric_shortening_lengthening():
    lr = 0.05
    v = np.linspace(-0.6, 0.6, 2001)
    f = LABOISSIERE_1996(v, lr)
    assert f[1000] == pytest.approx(0.80 + 0.5 * np.arctan(0.43), rel=1e-14)
    assert abs(f[1000] - 1.0) < 0.005
    assert np.all(f >= 0.0)
    assert np.all(np.diff(f) >= 0.0)                                     # monotone in v
    assert LABOISSIERE_1996(-3 * lr, lr) < 0.3                           # steep drop when shortening fast
    assert LABOISSIERE_1996(-6 * lr, lr) == 0.0                          # clipped, never negative
    assert 1.5 < LABOISSIERE_1996(5 * lr, lr) < 1.8                      # lengthening plateau
    # normalised variant is exactly 1 at zero velocity
    assert ForceVelocity(normalize=True)(0.0, lr) == pytest.approx(1.0, rel=1e-15)


def test_derivative_matches_finite_difference():
    lr = 0.04
    for v in (-0.1, -0.01, 0.0, 0.05):
        h = 1e-7
        fd = (LABOISSIERE_1996(v + h, lr) - LABOISSIERE_1996(v - h, lr)) / (2 * h)
        assert LABOISSIERE_1996.derivative(v, lr) == pytest.approx(fd, rel=1e-6)
    assert LABOISSIERE_1996.derivative(-1.0, lr) == 0.0
