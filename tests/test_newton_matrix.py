"""The Newton matrix on a kept pattern (integrators/newton_matrix.py) against the matrix rebuilt by
SciPy's sums and triple product at every call (ImplicitBase.fixed_pattern = False).

Threshold (written before the runs): max |J_fixed - J_rebuilt| <= 1e-13 max |J| (the rigid
columns and the component entries that meet in one place are summed in another order; without
components and rigid regions the same bits), the rebuilt matrix's entries all in the kept pattern
(which may store more), on the Figure 5 scene (rigid hyoid, springs, fibers, contact; coarse
built-in tongue) and on a box without rigid regions, for the dynamic and the static coefficients; and an entry
outside the kept pattern grows it and is kept.
"""
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from tongue_fem.build import build_model
from tongue_fem.integrators.implicit_base import ImplicitBase
from tongue_fem.integrators.newton_matrix import NewtonMatrix
from tongue_fem.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]
TOL = 1e-13


def _run(scene, overrides, duration):
    b = build_model(ROOT / scene, overrides)
    sim = Simulation(b.model, b.integrator, b.settings, duration=duration).run()
    return b.model, b.integrator, sim.state, sim.control


def _both(integ, model, state, control, key, nodal, monkeypatch):
    monkeypatch.setattr(ImplicitBase, "fixed_pattern", False)
    J0 = integ.jacobian(model, state, control, key, nodal, {"time_tangent": 0.0})
    monkeypatch.setattr(ImplicitBase, "fixed_pattern", True)
    J1 = integ.jacobian(model, state, control, key, nodal, {"time_tangent": 0.0})
    return sp.csr_matrix(J0), sp.csr_matrix(J1)


def _assert_same(J0, J1):
    assert J0.shape == J1.shape
    scale = abs(J0).max()
    assert abs(J1 - J0).max() <= TOL * scale
    # every stored entry of the rebuilt matrix is in the kept pattern (which may store more: zeros)
    S0, S1 = J0.copy(), J1.copy()
    S0.data[:], S1.data[:] = 1.0, 1.0
    assert (S0 - S1).max() <= 0.0


@pytest.mark.parametrize("integrator", ["backward_euler", "static"])
def test_kept_pattern_equals_the_rebuilt_matrix_with_a_rigid_hyoid_and_contact(integrator, monkeypatch):
    model, integ, state, control = _run("scenes/paper/fig5_upright.toml", [
        'mesh.resolution="coarse"', 'time.integrator="backward_euler"', "time.dt=0.005"], 0.03)
    assert model.rigid_bodies and any(c.name == "contact" for c in model.components)
    key = (0.0, 0.0, 1.0) if integrator == "static" else integ.coefficients(0.005)
    nodal = np.random.default_rng(1).standard_normal(state.x.shape)
    for _ in range(2):  # the second call reuses the pattern and the maps
        J0, J1 = _both(integ, model, state, control, key, nodal, monkeypatch)
        _assert_same(J0, J1)


def test_kept_pattern_equals_the_rebuilt_matrix_without_rigid_regions(monkeypatch):
    model, integ, state, control = _run("scenes/box_compression.toml", [
        'time.integrator="backward_euler"', "time.dt=0.002"], 0.01)
    assert not model.rigid_bodies
    nodal = np.zeros_like(state.x)
    J0, J1 = _both(integ, model, state, control, integ.coefficients(0.002), nodal, monkeypatch)
    _assert_same(J0, J1)
    assert (J1 != J0).nnz == 0
    assert np.array_equal(J1.indptr, J0.indptr) and np.array_equal(J1.indices, J0.indices)  # the factor's pattern


def test_an_entry_outside_the_kept_pattern_grows_it():
    model, integ, state, control = _run("scenes/box_compression.toml", [
        'time.integrator="backward_euler"', "time.dt=0.002"], 0.004)
    nm = NewtonMatrix(integ.dofs, integ.damping)
    blocks = [b.tangent(state.x, control.element_scale[b.offset:b.offset + b.n_elements]) for b in model.blocks]
    n3 = 3 * model.n_nodes
    cm, cc, ck = 2.0, 0.5, 1.0
    none = np.zeros(0, np.int64)
    nm.nodal_values(blocks, none, none, np.zeros(0), cm, cc, ck)
    assert nm.rebuilds == 1
    r = np.array([0, 0, n3 - 1, 5])  # (0, n3 - 1) and (n3 - 1, 0) couple far nodes: outside the pattern
    c = np.array([n3 - 1, n3 - 1, 0, 5])
    v = np.array([1.5, 2.5, -3.0, 7.0])
    a = nm.nodal_values(blocks, r, c, v, cm, cc, ck)
    assert nm.rebuilds == 2
    Kc = sp.coo_matrix((v, (r, c)), shape=(n3, n3)).tocsr()
    K = sum(blocks[1:], blocks[0]) + Kc
    A = sp.csr_matrix(integ.damping.matrix(cm, cc, base=ck * K))
    P = nm._P
    got = sp.csr_matrix((a, (P // n3, P % n3)), shape=(n3, n3))
    assert abs(got - A).max() <= TOL * abs(A).max()
    assert got[0, n3 - 1] == pytest.approx(4.0) and got[n3 - 1, 0] == pytest.approx(-3.0)
    nm.nodal_values(blocks, r, c, v, cm, cc, ck)
    assert nm.rebuilds == 2  # kept


def test_newton_factorisation_key_test_agrees_with_np_allclose():
    """The factor-reuse key is compared in scalars (np.allclose cost ~30 us a step): the same answer
    as np.allclose(rtol=1e-12, atol=0), NaN and infinities included."""
    from tongue_fem.integrators.newton import _same_key

    inf, nan = np.inf, np.nan
    base = (1.0e4, 100.0, 1.0)
    for other in [base, (1.0e4, 100.0, 1.0 + 1e-13), (1.0e4, 100.0, 1.0 + 1e-11), (1.0e4 * (1 + 5e-13), 100.0, 1.0),
                  (inf, 100.0, 1.0), (nan, 100.0, 1.0), (0.0, 100.0, 1.0)]:
        for a, b in ((base, other), (other, base), (other, other)):
            assert _same_key(a, b) == bool(np.allclose(a, b, rtol=1e-12, atol=0.0)), (a, b)
    assert not _same_key((inf, 1.0, 1.0), (-inf, 1.0, 1.0))
    assert not _same_key(None, base)


def test_pattern_positions_kernel_matches_a_search_of_the_whole_pattern():
    """_positions (a binary search inside each key's row, the next position first for a key one
    past the last) against np.searchsorted on all of P; keys outside P (in an empty row, between,
    before and after a row's keys, one past a row's last) give -1."""
    from tongue_fem.integrators._pattern_kernels import _positions

    rng = np.random.default_rng(3)
    n = 40
    P = np.unique(rng.integers(0, n * n, 300)).astype(np.int64)
    P = P[(P // n) != 7]  # row 7 empty
    row_ptr = np.searchsorted(P, np.arange(n + 1, dtype=np.int64) * n)
    runs = np.concatenate([P[k] + np.arange(4) for k in range(0, len(P), 11)])  # consecutive keys, as 3 x 3 blocks make
    runs = runs[runs < n * n]
    keys = np.concatenate([P[rng.permutation(len(P))[:120]], rng.integers(0, n * n, 200), [7 * n + 3, 0, n * n - 1],
                           runs, P[:40], P[:40] + 1, [P[5], P[5] + 1, P[5] + 2, P[5] + 3]])
    got = _positions(P, row_ptr, n, keys.astype(np.int64))
    ref = np.searchsorted(P, keys)
    found = (ref < len(P)) & (P[np.minimum(ref, len(P) - 1)] == keys)
    np.testing.assert_array_equal(got, np.where(found, ref, -1))
    assert np.any(got < 0) and np.any(got >= 0)
    # a pattern of 3 x 3 node blocks and the row-major triplets of some blocks (and of absent ones)
    nb = 12
    bi, bj = np.nonzero(rng.random((nb, nb)) < 0.3)
    a3 = np.arange(3)
    blk = lambda i, j: ((3 * i[:, None, None] + a3[None, :, None]) * (3 * nb)  # noqa: E731
                        + 3 * j[:, None, None] + a3[None, None, :]).ravel()
    P3 = np.unique(blk(bi, bj)).astype(np.int64)
    rp3 = np.searchsorted(P3, np.arange(3 * nb + 1, dtype=np.int64) * 3 * nb)
    pick = rng.integers(0, nb, (2, 60))
    k3 = np.concatenate([blk(bi[:25], bj[:25]), blk(pick[0], pick[1])]).astype(np.int64)
    ref3 = np.searchsorted(P3, k3)
    found3 = (ref3 < len(P3)) & (P3[np.minimum(ref3, len(P3) - 1)] == k3)
    np.testing.assert_array_equal(_positions(P3, rp3, 3 * nb, k3), np.where(found3, ref3, -1))
    assert np.any(~found3) and np.all(found3[:225])
