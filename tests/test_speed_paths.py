"""The fast paths of issue 16 against their plain references.

* DofMap.project / expand (numba kernels) equal T^T r and T q with the sparse T of DofMap.T;
* the Rodrigues rotation in scalars equals the matrix formula;
* Factorisation "cholesky" solves as SuperLU does, survives a pickle, and falls back to LU on an
  indefinite matrix (and says so in ``kind``); the library prints nothing when it falls back;
* the backward-Euler predictor's choice among its guesses leaves the converged step within the
  Newton tolerance of the step from the plain x0 + dt v0 guess.
"""
import pickle

import numpy as np
import pytest
import scipy.sparse as sp

from tongue_fem.build import build_model
from tongue_fem.integrators import implicit
from tongue_fem.integrators.factorisation import (BACKEND_ENV, HAVE_CHOLESPY, Factorisation, cholesky_backend,
                                                  is_symmetric)
from tongue_fem.integrators.rigid import DofMap, rotation_from_vector, skew
from tongue_fem.model import RigidBody

L = 0.03


def _model_with_rigid_end():
    scene = {"mesh": {"source": "builtin:box", "size": [L, 0.01, 0.01], "divisions": [6, 2, 2], "formulation": "fbar"},
             "material": {"model": "neo_hookean", "c10": 2.0e5, "bulk_modulus": 2.0e6},
             "fixed": [{"nodes": "x <= 0.0"}], "gravity": {"head": "upright"}}
    m = build_model(scene).model
    rig = np.flatnonzero(m.X[:, 0] >= L - 1e-12)
    m.rigid_bodies.append(RigidBody.from_nodes("end", rig, m.X, m.mass))
    return m


def test_project_and_expand_equal_the_sparse_velocity_map():
    m = _model_with_rigid_end()
    d = DofMap(m)
    s = m.initial_state()
    rng = np.random.default_rng(1)
    s.x = s.x + 1e-4 * rng.standard_normal(s.x.shape)  # offsets away from the reference
    s.rigid[0].com = s.rigid[0].com + 1e-4
    T = d.T(s).toarray()
    r = rng.standard_normal((m.n_nodes, 3))
    np.testing.assert_allclose(d.project(r, s), T.T @ r.reshape(-1), rtol=1e-13, atol=1e-15)
    q = rng.standard_normal(d.n_gen)
    np.testing.assert_allclose(d.expand(q, s).reshape(-1), T @ q, rtol=1e-13, atol=1e-15)
    w = d.weights
    assert d.weighted_norm(q) == pytest.approx(float(np.linalg.norm(w * q)), rel=1e-14)


@pytest.mark.parametrize("phi", [[0.1, -0.2, 0.3], [1e-13, 0.0, 0.0], [2.0, 1.0, -3.0], [0.0, 0.0, np.pi]])
def test_rotation_from_vector_is_rodrigues(phi):
    phi = np.asarray(phi, float)
    th = np.linalg.norm(phi)
    K = skew(phi[None])[0]
    R = np.eye(3) + K if th < 1e-12 else np.eye(3) + np.sin(th) / th * K + (1 - np.cos(th)) / th ** 2 * (K @ K)
    np.testing.assert_allclose(rotation_from_vector(phi), R, rtol=0, atol=1e-15)


def _spd(n=60, seed=0):
    rng = np.random.default_rng(seed)
    B = sp.random(n, n, density=0.08, random_state=seed) + sp.eye(n)
    return (B @ B.T + sp.eye(n) * 0.1).tocsc(), rng.standard_normal(n)


@pytest.mark.parametrize("backend", ["cholespy", "supernodal"])
def test_cholesky_solves_as_superlu_and_survives_a_pickle(backend, monkeypatch):
    if backend == "cholespy" and not HAVE_CHOLESPY:
        pytest.skip("the cholespy wheel is not installed")
    monkeypatch.setenv(BACKEND_ENV, backend)
    A, r = _spd()
    c = Factorisation(A, "cholesky")
    assert c.backend == backend
    lu = Factorisation(A, "lu")
    assert c.kind == "cholesky" and is_symmetric(A)
    np.testing.assert_allclose(c.solve(r), lu.solve(r), rtol=1e-10)
    again = pickle.loads(pickle.dumps(c))  # the factors are rebuilt from the kept matrix
    np.testing.assert_array_equal(again.solve(r), c.solve(r))
    assert again.kind == "cholesky"


@pytest.mark.parametrize("backend", ["cholespy", "supernodal"])
def test_cholesky_falls_back_to_lu_on_an_indefinite_matrix(backend, capfd, monkeypatch):
    if backend == "cholespy" and not HAVE_CHOLESPY:
        pytest.skip("the cholespy wheel is not installed")
    monkeypatch.setenv(BACKEND_ENV, backend)
    A = sp.csc_matrix(np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 3.0]]))
    r = np.array([1.0, 0.0, 1.0])
    f = Factorisation(A, "cholesky")
    assert f.kind == "lu"
    np.testing.assert_allclose(A @ f.solve(r), r, rtol=1e-13)
    out, err = capfd.readouterr()
    assert out == "" and err == ""  # CHOLMOD's warning is silenced


def test_backward_euler_predictor_changes_the_step_only_within_the_newton_tolerance():
    m = _model_with_rigid_end()
    tol = 1e-9

    def run(plain: bool):
        integ = implicit.make("backward_euler", m, {"tolerance": tol})
        if plain:  # the x0 + dt v0 guess of the first version
            integ.predictor = lambda mem, s0, vg0, ag0, dt: (dt * vg0, None)
        s0 = m.initial_state()
        s1 = s0.copy()
        c = m.passive_control()
        iters = 0
        for _ in range(12):
            integ.step(m, s0, s1, c, 0.002)
            s0, s1 = s1, s0
            iters += len(s0.memory.integrator.log.rel) - 1
        return s0.x - m.X, iters

    u_new, it_new = run(False)
    u_old, it_old = run(True)
    # the residual tolerance 1e-9 of |f| bounds the position error by ~tol x the displacement
    # (the Newton matrix is well conditioned at this step); 1e-6 of it is a generous bound
    assert np.max(np.abs(u_new - u_old)) <= 1e-6 * np.max(np.abs(u_old))
    assert it_new <= it_old


def test_cholesky_backend_is_chosen_by_the_environment_and_a_bad_value_is_named(monkeypatch):
    monkeypatch.delenv(BACKEND_ENV, raising=False)
    assert cholesky_backend() == "supernodal"  # auto: the package's own (faster in the loops, README)
    monkeypatch.setenv(BACKEND_ENV, "supernodal")
    assert cholesky_backend() == "supernodal"
    monkeypatch.setenv(BACKEND_ENV, "chol")
    with pytest.raises(ValueError, match="TONGUE_FEM_CHOLESKY='chol'"):
        Factorisation(_spd()[0], "cholesky")  # not swallowed by the fallback to LU


def test_without_the_wheel_the_supernodal_backend_runs_a_scene_as_cholespy_does(monkeypatch):
    """The backward-Euler run of a rigid-ended bar: the same trajectory with either backend (to
    the solvers' round-off, far below the Newton tolerance)."""
    if not HAVE_CHOLESPY:
        pytest.skip("the cholespy wheel is not installed: nothing to compare with")
    m = _model_with_rigid_end()
    out = {}
    for backend in ("cholespy", "supernodal"):
        monkeypatch.setenv(BACKEND_ENV, backend)
        integ = implicit.make("backward_euler", m, {"tolerance": 1e-10})
        s0 = m.initial_state()
        s1 = s0.copy()
        c = m.passive_control()
        for _ in range(12):
            integ.step(m, s0, s1, c, 0.002)
            s0, s1 = s1, s0
        assert s0.memory.integrator.factor.backend == backend
        out[backend] = s0.x.copy()
    u = np.abs(out["cholespy"] - m.X).max()
    assert u > 0
    np.testing.assert_allclose(out["supernodal"], out["cholespy"], rtol=0, atol=1e-8 * u)


def _bits(M):
    M = sp.csc_matrix(M, copy=True)
    M.eliminate_zeros()
    M.sort_indices()
    return M.indptr.tolist(), M.indices.tolist(), M.data.view(np.int64).tolist()


@pytest.mark.parametrize("case", ["symmetric", "nearly", "nonsymmetric", "cancelling", "structural", "unsorted", "nan"])
def test_symmetrised_has_the_verdict_of_is_symmetric_and_the_bits_of_scipys_symmetric_part(case):
    from tongue_fem.integrators.factorisation import symmetrised

    rng = np.random.default_rng(3)
    B = sp.random(40, 40, density=0.12, random_state=4, format="csc") + sp.eye(40)
    A = (B + B.T).tocsc()
    A.data = rng.standard_normal(A.nnz)
    A = (A + A.T).tocsc()  # values symmetric, pattern symmetric
    if case == "nearly":
        A.data = A.data * (1 + 1e-15 * rng.standard_normal(A.nnz))
    elif case in ("nonsymmetric", "unsorted"):
        A.data = A.data + 1e-3 * rng.standard_normal(A.nnz)
    elif case == "cancelling":  # one pair sums to exactly zero: SciPy drops it, symmetrised keeps a 0
        A.data = A.data + 1e-3 * rng.standard_normal(A.nnz)
        j = 3
        p = A.indptr[j] + (1 if A.indices[A.indptr[j]] == j else 0)
        i = A.indices[p]
        q = A.indptr[i] + int(np.flatnonzero(A.indices[A.indptr[i]:A.indptr[i + 1]] == j)[0])
        A.data[q] = -A.data[p]
    elif case == "structural":  # an entry without its mirror: the SciPy path
        A = A.tolil()
        A[0, 39] = 0.5 if A[39, 0] == 0 else A[0, 39]
        A[39, 0] = 0.0
        A = A.tocsc()
        A.eliminate_zeros()
    elif case == "nan":
        A.data[5] = np.nan
    if case == "unsorted":
        A = (A.T.tocsr() @ sp.eye(40, format="csc")).tocsc()  # a product: unsorted indices
        A.has_sorted_indices = False
    ref = A.copy()
    sym, S = symmetrised(A)
    assert sym == is_symmetric(ref)
    assert _bits(S) == _bits(((ref + ref.T) * 0.5).tocsc())
    if case == "cancelling":
        assert S.nnz == ref.nnz  # the cancelled pair stays, as explicit zeros
    assert (A != ref).nnz == 0 or case == "nan"  # A itself keeps its values (sorted in place)


def test_the_analysis_digest_is_reused_only_for_the_same_pattern_and_node_blocks():
    from tongue_fem.cholesky import symbolic

    B = sp.random(30, 30, density=0.1, random_state=1, format="csc")
    A = (B @ B.T + 30 * sp.eye(30)).tocsc()
    A.sort_indices()
    g = np.arange(30) // 3
    a1 = symbolic.analyse(A, g)
    assert symbolic._last_digest(A.copy(), g, "mmd") is not None
    assert symbolic.analyse(A.copy(), g) is a1
    C = A.tolil()
    C[0, 29] = C[29, 0] = 1e-3
    C = C.tocsc()
    assert symbolic._last_digest(C, g, "mmd") is None  # another pattern: hashed again
    assert symbolic.analyse(C, g) is not a1
    assert symbolic._last_digest(C, g[::-1].copy(), "mmd") is None  # other node blocks: hashed again
    assert symbolic.analyse(A, None) is not a1


@pytest.mark.parametrize("w0", [0.0, -0.25])
def test_dynamic_residual_kernel_has_the_bits_of_the_numpy_residual(w0):
    from tongue_fem.integrators import _step_kernels as SK
    from tongue_fem.integrators.damping import Damping
    from tongue_fem.integrators.rigid import norm_of_squares

    m = _model_with_rigid_end()
    d = DofMap(m)
    s = m.initial_state()
    rng = np.random.default_rng(7)
    n = m.n_nodes
    s.x[:] = s.x + 1e-4 * rng.standard_normal(s.x.shape)
    dm = Damping(m.mass, 3.0, 2e-3, m.tangent(m.initial_state(), m.passive_control()))
    v1, a1, fe, fc, fnc, Cv0, f0 = (rng.standard_normal((n, 3)) for _ in range(7))
    w1 = 1.0 + w0
    # the residual as NumPy wrote it (implicit._DynamicStep.residual before the kernel)
    f = fe + fc + fnc
    Ma_ref = m.mass[:, None] * a1
    Cv_ref = dm.force(v1)
    r_ref = Ma_ref + w1 * (Cv_ref - f)
    if w0 != 0.0:
        r_ref += w0 * (Cv0 - f0)
    scale_ref = d.projected_norm([Ma_ref, Cv_ref, fe, fc + fnc], s)
    R_ref = d.project(r_ref, s)
    Ma, Cv, r, buf = (np.empty((n, 3)) for _ in range(4))
    R, out, sq = np.empty(d.n_gen), np.empty(d.n_gen), np.empty(4)
    SK._dynamic_residual(*dm.kernel_operands, dm.alpha, dm.beta, dm.mass, m.mass, v1, a1, fe, fc, fnc, w1, w0, Cv0, f0,
                         d.free_dofs, d._nodes_ptr, d._nodes, s.x, d._coms(s), d.weights, Ma, Cv, r, R, buf, out, sq)
    for got, ref in ((Ma, Ma_ref), (Cv, Cv_ref), (r, r_ref), (R, R_ref)):
        np.testing.assert_array_equal(got.view(np.int64), ref.view(np.int64))
    assert norm_of_squares(sq) == scale_ref and scale_ref > 0


def test_free_dof_increment_and_displacement_kernels_are_numpys_fancy_indexing():
    from tongue_fem.integrators import _kernels as K

    m = _model_with_rigid_end()
    d = DofMap(m)
    rng = np.random.default_rng(11)
    x0 = m.X + 1e-3 * rng.standard_normal(m.X.shape)
    x1 = x0 + 1e-4 * rng.standard_normal(m.X.shape)
    dq = rng.standard_normal(d.n_gen)
    ref = x1.copy()
    ref.reshape(-1)[d.free_dofs] += dq[:d.n_free]
    got = x1.copy()
    K._add_free(got.reshape(-1), d.free_dofs, dq)
    np.testing.assert_array_equal(got.view(np.int64), ref.view(np.int64))
    u = np.empty(d.n_gen)
    K._free_difference(x1.reshape(-1), x0.reshape(-1), d.free_dofs, u)
    np.testing.assert_array_equal(u[:d.n_free], (x1 - x0).reshape(-1)[d.free_dofs])



@pytest.mark.parametrize("fmt", ["csr", "csc", "csc_unsorted"])
def test_restrict_kernel_has_the_bits_of_scipys_triple_product(fmt):
    m = _model_with_rigid_end()
    rig2 = np.flatnonzero((m.X[:, 0] > 0.4 * L) & (m.X[:, 0] < 0.6 * L))  # a second region, mid-span
    m.rigid_bodies.append(RigidBody.from_nodes("mid", rig2, m.X, m.mass))
    d = DofMap(m)
    s = m.initial_state()
    rng = np.random.default_rng(2)
    s.x[:] = s.x + 1e-4 * rng.standard_normal(s.x.shape)
    for rs in s.rigid:
        rs.com = rs.com + 1e-4
    K = m.tangent(m.initial_state(), m.passive_control()).tocsr()
    A = K + sp.diags(rng.uniform(0.5, 2.0, K.shape[0])).tocsr()
    A.data = A.data * (1 + 1e-3 * rng.standard_normal(A.nnz))  # values not symmetric
    A.data[:5] = 0.0  # explicit zeros
    if fmt != "csr":
        A = A.tocsc()
        if fmt == "csc_unsorted":
            perm = np.arange(A.nnz)
            for j in range(A.shape[1]):  # reverse each column's stored order
                perm[A.indptr[j]:A.indptr[j + 1]] = perm[A.indptr[j]:A.indptr[j + 1]][::-1]
            A = sp.csc_matrix((A.data[perm], A.indices[perm], A.indptr), shape=A.shape)
            A.has_sorted_indices = False

    def bits(M):
        M = sp.csc_matrix(M, copy=True)
        M.sort_indices()
        M.eliminate_zeros()
        return M.indptr.tolist(), M.indices.tolist(), M.data.view(np.int64).tolist()

    got = d.restrict(A, s)
    assert got.has_sorted_indices and bits(got) == bits(d.restrict_by_products(A, s))
