"""The fill-reducing ordering of the supernodal Cholesky (tongue_fem.cholesky.ordering): the better of
minimum degree and nested dissection by fill, deterministic, the solves unchanged beyond round-off."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from tongue_fem.cholesky import _kernels as K
from tongue_fem.cholesky import ordering as O
from tongue_fem.cholesky import symbolic
from tongue_fem.cholesky.factor import SupernodalCholesky

needs_metis = pytest.mark.skipif(not O.HAVE_METIS, reason="pymetis is not installed")


def _grid_matrix(nx: int, ny: int, nz: int, dofs: int = 3):
    """An SPD stiffness-like matrix of an nx x ny x nz grid of nodes (27-point neighbourhoods,
    ``dofs`` per node) and the node of each dof."""
    idx = np.arange(nx * ny * nz).reshape(nx, ny, nz)
    rows, cols = [], []
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            for dz in (-1, 0, 1):
                a = idx[max(0, -dx):nx - max(0, dx), max(0, -dy):ny - max(0, dy), max(0, -dz):nz - max(0, dz)]
                b = idx[max(0, dx):nx + min(0, dx) or None, max(0, dy):ny + min(0, dy) or None,
                        max(0, dz):nz + min(0, dz) or None]
                rows.append(a.ravel())
                cols.append(b.ravel())
    r, c = np.concatenate(rows), np.concatenate(cols)
    N = sp.csr_matrix((np.ones(len(r)), (r, c)), shape=(idx.size,) * 2)
    B = sp.kron(N, np.ones((dofs, dofs)), format="csc")
    rng = np.random.default_rng(3)
    B.data = rng.uniform(-1.0, 1.0, B.nnz)
    A = (B + B.T).tocsc()
    A = (A + sp.diags(np.abs(A).sum(axis=1).A1 + 1.0)).tocsc()
    A.sort_indices()
    return A, np.repeat(np.arange(idx.size), dofs)


def _quotient(A, groups):
    n = A.shape[0]
    _, g = np.unique(groups, return_inverse=True)
    Pp, Pi, runs, Qp, Qi = K._symmetric_runs(n, A.indptr.astype(np.int64), A.indices.astype(np.int64),
                                             g.astype(np.int64), int(g.max()) + 1, True)
    return symbolic.quotient_matrix(n, Pp, Pi, runs, (Qp, Qi))


def test_fill_of_an_ordering_is_the_nonzeros_of_the_dense_cholesky_factor():
    """The symbolic count against NumPy's factor of a matrix with the pattern, positive entries
    and a dominant diagonal (no cancellation: every structural nonzero of L is nonzero)."""
    A, _ = _grid_matrix(3, 3, 2, dofs=1)
    n = A.shape[0]
    rng = np.random.default_rng(0)
    for _ in range(5):
        order = rng.permutation(n)
        dense = (A.toarray() != 0)[np.ix_(order, order)] * 0.01 + np.eye(n) * n
        assert O.fill(A, order) == int((np.linalg.cholesky(dense) != 0).sum())


@needs_metis
def test_auto_takes_the_candidate_of_least_fill_and_beats_minimum_degree_on_a_3d_grid():
    A, groups = _grid_matrix(8, 8, 8)
    Q = _quotient(A, groups)
    order, name = O.choose(Q, "auto")
    fills = {"mmd": O.fill(Q, O.mmd(Q))} | {f"nd(seed={s})": O.fill(Q, O.nested_dissection(Q, s)) for s in O.ND_SEEDS}
    assert O.fill(Q, order) == min(fills.values()) and fills[name] == min(fills.values())
    assert name.startswith("nd")  # nested dissection wins on a 3D grid (fewer nonzeros than MMD)
    mmd = SupernodalCholesky(A, groups, "mmd")
    auto = SupernodalCholesky(A, groups, "auto")
    assert auto.analysis.ordering == name and mmd.analysis.ordering == "mmd"
    assert auto.nnz < mmd.nnz
    b = np.random.default_rng(1).standard_normal(A.shape[0])
    x_mmd, x_auto = mmd.solve(b), auto.solve(b)
    assert np.linalg.norm(A @ x_auto - b) <= 1e-13 * np.linalg.norm(b)
    np.testing.assert_allclose(x_auto, x_mmd, rtol=0, atol=1e-13 * np.abs(x_mmd).max())


@needs_metis
def test_orderings_are_deterministic_and_the_analysis_is_kept_per_method():
    A, groups = _grid_matrix(6, 5, 4)
    Q = _quotient(A, groups)
    for s in O.ND_SEEDS:
        np.testing.assert_array_equal(O.nested_dissection(Q, s), O.nested_dissection(Q, s))
    symbolic._CACHE.clear()
    a1 = symbolic.analyse(A, groups, "auto")
    symbolic._CACHE.clear()
    symbolic._LAST.clear()
    a2 = symbolic.analyse(A, groups, "auto")
    np.testing.assert_array_equal(a1.perm, a2.perm)
    assert symbolic.analyse(A, groups, "auto") is a2
    assert symbolic.analyse(A, groups, "mmd") is not a2  # one pattern, another method: its own analysis
    assert symbolic.analyse(A, groups, "mmd").ordering == "mmd"


def test_the_environment_overrides_the_callers_method_and_a_bad_value_names_the_variable(monkeypatch):
    A, groups = _grid_matrix(4, 4, 3)
    monkeypatch.setenv(O.ORDERING_ENV, "mmd")
    assert SupernodalCholesky(A, groups, "auto").analysis.ordering == "mmd"
    assert O.method("auto") == "mmd"
    monkeypatch.setenv(O.ORDERING_ENV, "metis")
    with pytest.raises(ValueError, match="TONGUE_FEM_ORDERING='metis'.*auto, mmd, nd"):
        SupernodalCholesky(A, groups)
    monkeypatch.delenv(O.ORDERING_ENV)
    assert O.method() == "mmd" and O.method("auto") == "auto"
    with pytest.raises(ValueError, match="ordering='amd'"):
        SupernodalCholesky(A, groups, "amd")


def test_without_pymetis_auto_is_minimum_degree(monkeypatch):
    A, groups = _grid_matrix(5, 4, 3)
    monkeypatch.setattr(O, "HAVE_METIS", False)
    symbolic._CACHE.clear()
    symbolic._LAST.clear()
    assert SupernodalCholesky(A, groups, "auto").analysis.ordering == "mmd"
    with pytest.raises(ValueError, match="pymetis"):
        O.method("nd")
    symbolic._CACHE.clear()
    symbolic._LAST.clear()


@needs_metis
def test_a_failing_metis_leaves_auto_with_minimum_degree_and_nd_raises(monkeypatch):
    A, groups = _grid_matrix(5, 4, 3)
    Q = _quotient(A, groups)

    def broken(Q, seed):
        raise RuntimeError("METIS_ERROR")

    monkeypatch.setattr(O, "nested_dissection", broken)
    order, name = O.choose(Q, "auto")
    assert name == "mmd"
    np.testing.assert_array_equal(order, O.mmd(Q))
    with pytest.raises(RuntimeError, match="METIS_ERROR"):
        O.choose(Q, "nd")


def test_graphs_without_edges_or_with_parts_are_ordered_and_solved():
    """A diagonal matrix (no edges), two disconnected blocks with isolated vertices, a 1 x 1 matrix."""
    D = (sp.identity(12, format="csc") * 2.0).tocsc()
    assert SupernodalCholesky(D, np.arange(12) // 3, "auto").analysis.ordering == "mmd"
    B = sp.random(20, 20, density=0.3, random_state=0)
    B = (sp.block_diag([B + B.T, B + B.T, sp.csc_matrix((3, 3))]) + 50.0 * sp.identity(43)).tocsc()
    B.sort_indices()
    F = SupernodalCholesky(B, np.arange(43), "auto")
    b = np.ones(43)
    assert np.linalg.norm(B @ F.solve(b) - b) <= 1e-13 * np.linalg.norm(b)
    assert SupernodalCholesky(sp.csc_matrix(np.array([[4.0]])), None, "auto").solve(np.array([2.0]))[0] == 0.5


@needs_metis
def test_the_explicit_integrators_damping_operator_is_ordered_by_least_fill(icp_dir):
    """On the ICP tongue (the paper scene's damping operator) nested dissection gives a factor with
    at least 10 % fewer nonzeros than minimum degree (measured 16 %); the central-difference
    integrator asks for it, and its solve agrees with minimum degree's to round-off."""
    from pathlib import Path

    from tongue_fem.build import build_model
    from tongue_fem.run_memory import memory_of

    fig5 = Path(__file__).resolve().parents[1] / "scenes" / "paper" / "fig5_upright.toml"
    b = build_model(fig5, [f"mesh.source='icp:{icp_dir}'", "time.quality='paper'"])
    cd, state = b.integrator, b.model.initial_state()
    dt = 1e-4
    op = cd._operator(memory_of(state).integrator_entry(cd), dt, state)  # the one a step makes
    assert op.ordering == "auto"
    A, groups = op.A, cd.dofs.groups
    auto, mmd = symbolic.analyse(A, groups, "auto"), symbolic.analyse(A, groups, "mmd")
    assert auto.ordering.startswith("nd") and auto.nnz_L <= 0.9 * mmd.nnz_L, (auto.nnz_L, mmd.nnz_L)
    r = np.random.default_rng(2).standard_normal(A.shape[0])
    x_mmd = SupernodalCholesky(A, groups, "mmd").solve(r)
    np.testing.assert_allclose(op.solve(r), x_mmd, rtol=0, atol=1e-13 * np.abs(x_mmd).max())
