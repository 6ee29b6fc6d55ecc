"""The steady-state equilibrium's pieces against plain formulas and finite differences.

Built-in coarse tongue, Figure 5 scene (GGP 0.97, MH 0.90 plus reflexes), at a perturbed
configuration where many fibers are stretched past threshold and several muscles stiffen.
"""
import numpy as np
import pytest

from tongue_fem.build import build_model
from tongue_fem.equilibrium import CoupledSolver, EquilibriumProblem
from tongue_fem.equilibrium.steady_fibers import SteadyFibers

SCENE = "scenes/paper/fig5_upright.toml"


@pytest.fixture(scope="module")
def setup():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    b = build_model(root / SCENE, ["mesh.resolution='coarse'"])
    m = b.model
    P = EquilibriumProblem(m)
    s = m.initial_state()
    rng = np.random.default_rng(3)
    # a sagging, slightly stretched configuration: 2 mm down, 1 mm back, 0.3 mm noise
    free = m.free_mask()
    s.x[free] += np.array([0.001, 0.0, -0.002]) * (s.x[free, 2:3] - s.x[:, 2].min()) / np.ptp(s.x[:, 2])
    s.x[free] += 3e-4 * rng.standard_normal((int(free.sum()), 3))
    cmd = P.commands_at(np.inf)
    cmd[[i for i, mu in enumerate(m.muscles) if mu.group == "GGM"]] = 0.95
    return m, P, s, cmd


def test_steady_tension_is_the_lambda_law_at_zero_rate(setup):
    m, P, s, cmd = setup
    ctrl = m.controller
    fs = P.fibers.evaluate(s.x, cmd)
    fb = next(c for c in m.components if c.name == "fibers")
    l = fb.fiber_lengths(s.x)
    lam = fb.weights * ctrl.longest_rest_length[fb.fiber_muscle] * cmd[fb.fiber_muscle]
    A = np.maximum(0.0, l - lam)
    fv0 = 0.80 + 0.5 * np.arctan(0.43)  # GEPPETO force-velocity factor at zero rate
    T = ctrl.rho_fiber * (np.exp(ctrl.c * A) - 1.0) * fv0
    assert np.count_nonzero(A > 0) > 20
    np.testing.assert_allclose(fs.T, T, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(fs.k, np.where(A > 0, ctrl.c * ctrl.rho_fiber * np.exp(ctrl.c * A) * fv0, 0.0),
                               rtol=1e-12)


def test_fiber_force_is_minus_tension_times_length_gradient(setup):
    m, P, s, cmd = setup
    fs = P.fibers.evaluate(s.x, cmd)
    fb = next(c for c in m.components if c.name == "fibers")
    f = np.zeros((m.n_nodes, 3))
    control = m.passive_control()
    control.fiber_tension = fs.T
    fb.add_forces(m, s, control, f)
    np.testing.assert_allclose(-P.fibers.nodal(fs, fs.T, m.n_nodes), f, atol=1e-14)


def test_steady_fiber_stiffness_matches_finite_differences(setup):
    """k g g^T (steady state) + (T/l)(I - n n^T) (geometric) = -d f_fibers / dx."""
    import scipy.sparse as sp

    m, P, s, cmd = setup
    SF: SteadyFibers = P.fibers
    fs = SF.evaluate(s.x, cmd)
    fb = next(c for c in m.components if c.name == "fibers")
    control = m.passive_control()
    control.fiber_tension = fs.T
    rows, cols, vals = [], [], []
    fb.add_tangent(m, s, control, rows, cols, vals)
    SF.add_tangent(fs, rows, cols, vals)
    n3 = 3 * m.n_nodes
    K = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n3, n3)).tocsr()

    def force(x):
        return -SF.nodal(SF.evaluate(x, cmd), SF.evaluate(x, cmd).T, m.n_nodes).ravel()

    rng = np.random.default_rng(5)
    h = 1e-8
    for _ in range(3):
        v = rng.standard_normal(n3)
        fd = -(force(s.x + h * v.reshape(-1, 3)) - force(s.x - h * v.reshape(-1, 3))) / (2 * h)
        np.testing.assert_allclose(K @ v, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


def test_coupled_jacobian_matches_finite_differences_and_needs_the_coupling(setup):
    """K_q + U W^T equals dR/dq; without the rank-one activation terms it does not."""
    m, P, s, cmd = setup
    ev = P.evaluate(s, cmd)
    Kq, U, W = P.jacobian_parts(s, ev, True)
    assert U.shape[1] >= 4  # several muscles stiffen with their force here
    d = P.dofs
    rng = np.random.default_rng(7)
    h = 1e-8
    for _ in range(3):
        v = rng.standard_normal(d.n_gen)
        sp_, sm = s.copy(), s.copy()
        d.increment(sp_, h * v)
        d.increment(sm, -h * v)
        fd = (P.evaluate(sp_, cmd).R - P.evaluate(sm, cmd).R) / (2 * h)
        exact = Kq @ v + U @ (W.T @ v)
        np.testing.assert_allclose(exact, fd, rtol=1e-5, atol=1e-5 * np.abs(fd).max())
        assert np.abs(Kq @ v - fd).max() > 1e-3 * np.abs(fd).max()


def test_woodbury_solves_equal_the_dense_solves(setup):
    m, P, s, cmd = setup
    ev = P.evaluate(s, cmd)
    Kq, U, W = P.jacobian_parts(s, ev, True)
    J = Kq.toarray() + U @ W.T
    solver = CoupledSolver(Kq, U, W)
    b = np.random.default_rng(1).standard_normal(len(J))
    np.testing.assert_allclose(solver.solve(b), np.linalg.solve(J, b), rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(solver.solve_transpose(b), np.linalg.solve(J.T, b), rtol=1e-8, atol=1e-12)


def test_stiffening_factor_is_the_controllers(setup):
    """element_scale = max over a cell's muscles of 1 + (s_max - 1) a_m, as the controller writes it."""
    m, P, s, cmd = setup
    ctrl = m.controller
    a = np.linspace(0.0, 1.0, ctrl.n_muscles)[::-1]
    scale, owner = P.stiffening.scale(a)
    ref = np.ones(m.n_cells)
    for j, cells in enumerate(ctrl.muscle_cells):
        ref[cells] = np.maximum(ref[cells], 1.0 + (ctrl.s_max - 1.0) * a[j])
    np.testing.assert_allclose(scale, ref, rtol=0, atol=0)
    assert np.all((owner >= 0) == np.isin(np.arange(m.n_cells), np.concatenate(ctrl.muscle_cells)))


def test_command_derivative_matches_finite_differences(setup):
    """dR/dp_m (analytic: dT_i/dp = -k_i w_i L_m, through the fibers and the stiffening)."""
    m, P, s, cmd = setup
    ev = P.evaluate(s, cmd)
    names = [mu.name for mu in m.muscles]
    muscles = [names.index("GGP_L"), names.index("MH_L")]
    D = P.command_jacobian(s, ev, muscles)
    h = 1e-7
    for j, mu in enumerate(muscles):
        cp, cm = cmd.copy(), cmd.copy()
        cp[mu] += h
        cm[mu] -= h
        fd = (P.evaluate(s, cp).R - P.evaluate(s, cm).R) / (2 * h)
        np.testing.assert_allclose(D[:, j], fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


def test_kept_pattern_stiffness_equals_the_sparse_sums(setup):
    """K_q on the kept pattern (NewtonMatrix) is SciPy's sums and triple product up to round-off,
    at a second state too (the pattern reused, the fibers' stiff set changed)."""
    m, P, s, cmd = setup
    patterns, stiff = [], []
    for scale in (1.0, 0.5):
        st = s.copy()
        st.x[:] = m.X + scale * (s.x - m.X)
        ev = P.evaluate(st, cmd)
        A, B = P.stiffness(st, ev), P.stiffness_by_sums(st, ev)
        big = np.abs(B.data).max()
        assert np.abs((A - B).toarray()).max() <= 1e-12 * big
        patterns.append((A.indptr.copy(), A.indices.copy()))
        stiff.append(ev.fibers.k > 0)
    assert P._matrix.rebuilds == 1
    # the zeros are kept: one pattern for both states, although their stiff fibers differ
    assert not np.array_equal(stiff[0], stiff[1])
    assert np.array_equal(patterns[0][0], patterns[1][0]) and np.array_equal(patterns[0][1], patterns[1][1])


def test_asymmetry_and_symmetric_part_are_scipys_on_the_kept_pattern():
    """coupled_solver._asymmetry_and_symmetric_part: the asymmetry max|K - K^T| / max|K| and the
    values of SciPy's (K + K^T) / 2, kept on K's pattern (stored zeros too) where it is symmetric;
    SciPy's own sums where it is not; NaN asymmetry with a NaN entry."""
    import scipy.sparse as sp

    from tongue_fem.equilibrium.coupled_solver import _asymmetry_and_symmetric_part

    rng = np.random.default_rng(8)
    n = 40
    G = sp.random(n, n, density=0.1, random_state=rng)
    pattern = ((G + G.T) != 0).astype(float) + sp.eye(n)
    K = sp.csc_matrix(pattern.multiply(rng.standard_normal((n, n))))
    K.data[::7] = 0.0  # stored zeros, as a kept-pattern Jacobian has
    K.sort_indices()
    asym, S = _asymmetry_and_symmetric_part(K)
    D = (K - K.T).tocsc()
    assert asym == np.abs(D.data).max() / np.abs(K.data).max()
    ref = ((K + K.T) * 0.5).tocsc()
    np.testing.assert_array_equal(S.toarray(), ref.toarray())
    assert np.array_equal(S.indptr, K.indptr) and np.array_equal(S.indices, K.indices)  # zeros kept
    one_sided = sp.csc_matrix(sp.triu(K) + sp.eye(n))  # not structurally symmetric: SciPy's sums
    asym2, S2 = _asymmetry_and_symmetric_part(one_sided)
    assert asym2 == np.abs((one_sided - one_sided.T).data).max() / np.abs(one_sided.data).max()
    np.testing.assert_array_equal(S2.toarray(), ((one_sided + one_sided.T) * 0.5).toarray())
    K.data[3] = np.nan
    assert np.isnan(_asymmetry_and_symmetric_part(K)[0])


def test_cholesky_solves_of_a_nearly_symmetric_matrix_are_exact():
    """CoupledSolver with K slightly unsymmetric (the rigid block away from equilibrium): the
    Cholesky of the symmetric part refined on K solves K + U W^T exactly; a clearly unsymmetric
    K falls back to SuperLU; a pickled solver solves with the same bits."""
    import pickle

    import scipy.sparse as sp

    from tongue_fem.equilibrium import coupled_solver as cs

    rng = np.random.default_rng(5)
    n, k = 60, 3
    G = sp.random(n, n, density=0.08, random_state=rng)
    S = (G @ G.T + sp.eye(n) * 2.0).tocsc()
    N = sp.random(n, n, density=0.05, random_state=rng).tocsc()
    U, W = 0.1 * rng.standard_normal((n, k)), 0.1 * rng.standard_normal((n, k))
    b = rng.standard_normal(n)
    for eps, chol in ((0.0, True), (1e-7, True), (1e-1, False)):
        K = (S + eps * np.abs(S).max() * N).tocsc()
        solver = cs.CoupledSolver(K, U, W)
        assert (solver._chol is not None) == (chol and cs.HAVE_CHOLESKY)
        J = K.toarray() + U @ W.T
        np.testing.assert_allclose(solver.solve(b), np.linalg.solve(J, b), rtol=1e-10, atol=1e-13)
        np.testing.assert_allclose(solver.solve_transpose(b), np.linalg.solve(J.T, b), rtol=1e-10, atol=1e-13)
        np.testing.assert_allclose(solver.precondition(b), np.linalg.solve(J, b), rtol=1e-3 + 10 * eps)
        again = pickle.loads(pickle.dumps(solver))
        assert np.array_equal(again.solve(b), solver.solve(b))


def test_the_preconditioner_is_the_exact_inverse_of_the_symmetric_part_plus_the_coupling():
    """CoupledSolver.precondition(b) = (S + U W^T)^-1 b and precondition_transpose(b) =
    (S + W U^T)^-1 b, S = (K + K^T) / 2 (the Woodbury identity with S^-1 unrefined), for a K
    unsymmetric enough that this differs from the exact J^-1 b."""
    import scipy.sparse as sp

    from tongue_fem.equilibrium import coupled_solver as cs

    if not cs.HAVE_CHOLESKY:
        pytest.skip("the preconditioner is the exact solve without a Cholesky backend")
    rng = np.random.default_rng(6)
    n, k = 60, 3
    G = sp.random(n, n, density=0.08, random_state=rng)
    S0 = (G @ G.T + sp.eye(n) * 2.0).tocsc()
    N = sp.random(n, n, density=0.05, random_state=rng).tocsc()
    K = (S0 + 1e-5 * np.abs(S0).max() * N).tocsc()
    U, W = 0.1 * rng.standard_normal((n, k)), 0.1 * rng.standard_normal((n, k))
    b = rng.standard_normal(n)
    solver = cs.CoupledSolver(K, U, W)
    assert solver._chol is not None and solver._asym > cs.EXACT_SYMMETRY
    S = 0.5 * (K + K.T).toarray()
    np.testing.assert_allclose(solver.precondition(b), np.linalg.solve(S + U @ W.T, b), rtol=1e-11, atol=1e-14)
    np.testing.assert_allclose(solver.precondition_transpose(b), np.linalg.solve(S + W @ U.T, b), rtol=1e-11,
                               atol=1e-14)
    exact = np.linalg.solve(K.toarray() + U @ W.T, b)
    assert np.max(np.abs(solver.precondition(b) - exact)) > 1e-9 * np.max(np.abs(exact))  # a different map


def test_a_kept_factorisation_is_replaced_after_a_long_gmres_solve():
    """refactor_after: the static solve of a paper scene refactorises when a GMRES solve with the
    kept factorisation took more than that many iterations (0: only when GMRES fails), and lands
    on the same equilibrium (within 1e-9 of the sag: issue 16's criterion for a changed path)."""
    from pathlib import Path

    from tongue_fem.equilibrium import EquilibriumSettings, solve_equilibrium

    b = build_model(Path(__file__).resolve().parents[1] / SCENE, ["mesh.resolution='coarse'"])
    m = b.model
    lazy = solve_equilibrium(m, settings=EquilibriumSettings(refactor_after=0))
    eager = solve_equilibrium(m, settings=EquilibriumSettings(refactor_after=4))
    assert lazy.converged and eager.converged
    assert eager.log.factorizations > lazy.log.factorizations
    assert eager.log.krylov < lazy.log.krylov
    sag = np.max(np.linalg.norm(lazy.state.x - m.X, axis=1))
    assert np.max(np.linalg.norm(eager.state.x - lazy.state.x, axis=1)) <= 1e-9 * sag


def test_without_the_cholesky_wheel_superlu_solves(setup, monkeypatch):
    """Without cholespy the solver factorises K by SuperLU, with the same solves."""
    from tongue_fem.equilibrium import coupled_solver as cs

    m, P, s, cmd = setup
    ev = P.evaluate(s, cmd)
    Kq, U, W = P.jacobian_parts(s, ev, True)
    b = np.random.default_rng(2).standard_normal(Kq.shape[0])
    with_chol = cs.CoupledSolver(Kq, U, W)
    monkeypatch.setattr(cs, "HAVE_CHOLESKY", False)
    lu = cs.CoupledSolver(Kq, U, W)
    assert lu._chol is None and lu._lu is not None
    x = lu.solve(b)
    np.testing.assert_allclose(with_chol.solve(b), x, rtol=1e-8, atol=1e-12 * np.abs(x).max())
    np.testing.assert_array_equal(lu.precondition(b), x)


def test_the_supernodal_cholesky_solves_as_cholespy_forward_adjoint_and_several_columns(setup, monkeypatch):
    """The coupled solver on the package's supernodal Cholesky (the backend where the cholespy wheel
    is absent): J^-1 b, J^-T b and the Woodbury columns as with the default backend. Its LL^T
    refuses an indefinite S (this perturbed state's S has a negative eigenvalue, which cholespy's
    LDL^T accepts), and SuperLU then factorises K: the same solves either way."""
    from tongue_fem.equilibrium import coupled_solver as cs
    from tongue_fem.integrators.factorisation import BACKEND_ENV

    m, P, s, cmd = setup
    ev = P.evaluate(s, cmd)
    Kq, U, W = P.jacobian_parts(s, ev, True)
    rng = np.random.default_rng(3)
    b = rng.standard_normal(Kq.shape[0])
    B = rng.standard_normal((Kq.shape[0], 4))
    ref = cs.CoupledSolver(Kq, U, W)
    monkeypatch.setenv(BACKEND_ENV, "supernodal")
    sn = cs.CoupledSolver(Kq, U, W)
    assert (sn._chol is not None and sn._chol.backend == "supernodal") or sn._lu is not None
    for f in ("solve", "solve_transpose"):
        x = getattr(ref, f)(b)
        np.testing.assert_allclose(getattr(sn, f)(b), x, rtol=1e-8, atol=1e-12 * np.abs(x).max())
    X = ref.solve(B)
    np.testing.assert_allclose(sn.solve(B), X, rtol=1e-8, atol=1e-12 * np.abs(X).max())
