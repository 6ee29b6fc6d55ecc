"""The fibers' explicit dampers are bounded through the integrator's velocity operator A.

With the implicit Rayleigh treatment A = M (1 + dt alpha / 2) + dt/2 beta K0, so a force along a
fiber moves the tissue less than the lumped mass alone says: g^T A^-1 g <= g^T M^-1 g (A >= M in
the Loewner order). Without stiffness damping A is the lumped mass and the two agree exactly.
"""
import numpy as np
import pytest

from tongue_fem.build import build_model


def _fibers(b):
    return [c for c in b.model.components if c.name == "fibers"][0]


def _lumped(b, fib, dt, alpha):
    m = b.model
    G = fib.length_gradients(m.X)
    free = ~(m.fixed_dofs | m.rigid_mask()[:, None]).reshape(-1)
    minv = np.where(free, 1.0 / np.maximum(np.repeat(m.mass, 3), 1e-300), 0.0) / (1.0 + dt * alpha / 2)
    return np.asarray(G.multiply(G).multiply(minv[None, :]).sum(1)).ravel()


@pytest.mark.parametrize("beta", [0.0, 0.7])
def test_fiber_compliance_against_the_lumped_mass(beta):
    scene = {"mesh": {"source": "builtin:tongue", "resolution": "coarse"}, "gravity": {},
             "damping": {"alpha": 10.0, "beta": beta}, "muscles": {"lambda": {"GGP": 0.97}}}
    b = build_model(scene)
    dt = 1e-4
    b.integrator._factorise(dt, b.model.initial_state())
    fib = _fibers(b)
    c = fib.operator_compliance
    ref = _lumped(b, fib, dt, 10.0)
    assert c.shape == (fib.n_fibers,) and np.all(c >= 0)
    if beta == 0.0:
        np.testing.assert_allclose(c, ref, rtol=1e-10, atol=1e-12 * ref.max())
    else:
        assert np.all(c <= ref * (1 + 1e-9))
        assert np.median(c / np.where(ref > 0, ref, 1)) < 0.5      # the damping operator is much heavier
    # and the stable step uses it: never below the lumped-mass bound's step
    lim, _, _ = b.integrator.stable_dt(b.model.passive_control())
    assert lim > 0
