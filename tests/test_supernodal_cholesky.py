"""The supernodal Cholesky (tongue_fem.cholesky) against plain NumPy/SciPy references: its kernels
(elimination tree, postorder, column counts, structures) against dense and scipy computations,
its factor against numpy.linalg.cholesky of the permuted matrix, its solves against a dense
solve, and its failure on an indefinite matrix."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from tongue_fem.cholesky import NotPositiveDefinite, SupernodalCholesky, symbolic
from tongue_fem.cholesky import _kernels as K


def _spd(n: int, density: float, seed: int, blocks: int = 1) -> sp.csc_matrix:
    """A random sparse SPD matrix (a graph Laplacian-like pattern, diagonally dominant), with
    ``blocks`` x ``blocks`` node blocks like a finite-element matrix."""
    rng = np.random.default_rng(seed)
    G = sp.random(n, n, density=density, random_state=rng, format="csr")
    G = G + G.T
    if blocks > 1:
        G = sp.kron(G, np.ones((blocks, blocks)))
    G = sp.csc_matrix(G)
    G.data = rng.standard_normal(G.nnz) * 0.1
    G = (G + G.T) * 0.5
    N = G.shape[0]
    A = G + sp.diags(np.abs(G).sum(axis=1).A1 + 1.0 + rng.random(N))
    A = sp.csc_matrix(A)
    A.sort_indices()
    return A


def _mesh_matrix(nx: int = 6) -> sp.csc_matrix:
    """A 3D 7-point Laplacian (nx^3 nodes) with 3 x 3 node blocks: a finite-element-like pattern."""
    I = sp.identity(nx)
    T = sp.diags([-np.ones(nx - 1), 2 * np.ones(nx), -np.ones(nx - 1)], [-1, 0, 1])
    L = sp.kron(sp.kron(T, I), I) + sp.kron(sp.kron(I, T), I) + sp.kron(sp.kron(I, I), T)
    B = np.array([[2.0, 0.3, 0.1], [0.3, 1.5, 0.2], [0.1, 0.2, 1.0]])
    A = sp.kron(L, B) + sp.identity(3 * nx ** 3) * 1e-3
    A = sp.csc_matrix(A)
    A.sort_indices()
    return A


def _etree_reference(A_dense: np.ndarray) -> np.ndarray:
    """parent[j] = the row of the first off-diagonal nonzero of column j of the dense Cholesky."""
    L = np.linalg.cholesky(A_dense)
    n = len(L)
    parent = np.full(n, -1)
    for j in range(n):
        nz = np.flatnonzero(np.abs(L[j + 1:, j]) > 0)
        if len(nz):
            parent[j] = j + 1 + nz[0]
    return parent


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_etree_and_column_counts_match_the_dense_cholesky(seed):
    A = _spd(40, 0.06, seed)
    n = A.shape[0]
    U = sp.triu(A, format="csc")
    U.sort_indices()
    Ap, Ai = U.indptr.astype(np.int64), U.indices.astype(np.int64)
    parent = K._etree(n, Ap, Ai)
    np.testing.assert_array_equal(parent, _etree_reference(A.toarray()))
    counts = K._column_counts(n, Ap, Ai, parent)
    # structural counts: a symbolic Cholesky of the pattern (|values| > 0 can cancel only by chance)
    Ld = np.linalg.cholesky(A.toarray())
    assert np.all(counts >= (np.abs(Ld) > 1e-300).sum(axis=0))
    Lpat = np.abs(np.linalg.cholesky(sp.csc_matrix((np.abs(A.data) + 1.0, A.indices, A.indptr)).toarray()
                                     + n * np.eye(n))) > 0
    np.testing.assert_array_equal(counts, Lpat.sum(axis=0))


def test_postorder_numbers_children_before_parents_and_subtrees_contiguously():
    A = _spd(60, 0.05, 3)
    U = sp.triu(A, format="csc")
    n = A.shape[0]
    parent = K._etree(n, U.indptr.astype(np.int64), U.indices.astype(np.int64))
    post = K._postorder(n, parent)
    assert sorted(post.tolist()) == list(range(n))
    rank = np.empty(n, int)
    rank[post] = np.arange(n)
    for j in range(n):
        if parent[j] >= 0:
            assert rank[j] < rank[parent[j]]
    # subtree of each node = a contiguous range of ranks ending at the node
    size = np.ones(n, int)
    for j in post:
        if parent[j] >= 0:
            size[parent[j]] += size[j]
    for j in range(n):
        desc = [i for i in range(n) if _is_ancestor(parent, j, i)]
        assert sorted(rank[desc].tolist()) == list(range(rank[j] - size[j] + 1, rank[j] + 1))


def _is_ancestor(parent, a, i) -> bool:
    while i != -1:
        if i == a:
            return True
        i = parent[i]
    return False


@pytest.mark.parametrize("make", [lambda: _spd(80, 0.04, 5), lambda: _spd(30, 0.08, 6, blocks=3), _mesh_matrix])
def test_factor_equals_numpy_cholesky_of_the_permuted_matrix(make):
    A = make()
    c = SupernodalCholesky(A)
    an = c.analysis
    Ap = A.toarray()[np.ix_(an.perm, an.perm)]
    Lref = np.linalg.cholesky(Ap)
    L = np.zeros_like(Lref)
    for s in range(an.n_supernodes):
        f, k = an.first[s], an.first[s + 1] - an.first[s]
        R = an.ri[an.rp[s]:an.rp[s + 1]]
        panel = c.Lx[an.px[s]:an.px[s + 1]].reshape(k, len(R)).T  # column-major panel
        for j in range(k):
            L[R[j:], f + j] = panel[j:, j]
    np.testing.assert_allclose(L, Lref, rtol=0, atol=1e-12 * np.abs(Lref).max())


def _column_by_column(A, an) -> np.ndarray:
    """The panels of A's factor by the plain loop the blocked kernel reorganises (right-looking by
    supernodes, column by column: each entry's updates subtracted one by one in ascending column
    order, each ancestor entry's update summed over the panel's columns from 0 and then
    subtracted), in Python: the reference of the blocked kernel's bits."""
    Lx = np.zeros(int(an.px[-1]))
    for q in range(A.nnz):
        if an.amap[q] >= 0:
            Lx[an.amap[q]] += A.data[q]
    rowpos = np.full(an.n, -1)
    for s in range(an.n_supernodes):
        k, base = int(an.first[s + 1] - an.first[s]), int(an.px[s])
        R = an.ri[an.rp[s]:an.rp[s + 1]]
        m = len(R)
        P = Lx[base:base + m * k]  # a view: column j is P[j * m:(j + 1) * m]
        for j in range(k):
            d = np.sqrt(P[j * m + j])
            P[j * m + j] = d
            for i in range(j + 1, m):
                P[j * m + i] /= d
            for jj in range(j + 1, k):
                w = P[j * m + jj]
                for i in range(jj, m):
                    P[jj * m + i] -= P[j * m + i] * w
        for a in range(k, m):
            c = R[a]
            t = an.snode[c]
            Rt = an.ri[an.rp[t]:an.rp[t + 1]]
            rowpos[Rt] = np.arange(len(Rt))
            o = int(an.px[t] + (c - an.first[t]) * len(Rt))
            for i in range(a, m):
                u = 0.0
                for p in range(k):
                    u += P[p * m + i] * P[p * m + a]
                Lx[o + rowpos[R[i]]] -= u
    return Lx


@pytest.mark.parametrize("make", [lambda: _spd(60, 0.05, 3), lambda: _mesh_matrix(4)])
def test_the_blocked_factorisation_has_the_bits_of_the_column_by_column_loop(make):
    A = make()
    c = SupernodalCholesky(A)
    assert max(np.diff(c.analysis.first)) >= 8  # supernodes wide enough for the blocks of four
    np.testing.assert_array_equal(c.Lx, _column_by_column(A, c.analysis))


def test_node_blocks_give_one_analysis_whatever_exact_zeros_are_dropped():
    """Two matrices of one node-block pattern, one missing an entry of a block (an exact zero
    SciPy dropped), share the analysis of the closed pattern; their factors are the same bits."""
    A = _mesh_matrix(4)
    n = A.shape[0]
    groups = np.arange(n) // 3
    cols = np.repeat(np.arange(n), np.diff(A.indptr))
    pair = ((A.indices == 1) & (cols == 4)) | ((A.indices == 4) & (cols == 1))
    assert pair.sum() == 2  # dofs 1 and 4: an off-diagonal pair of the block of nodes 0 and 1
    Ab = A.copy()
    Ab.data[pair] = 0.0  # the same values, the pair an explicit zero
    B = Ab.copy()
    B.eliminate_zeros()  # ... and dropped
    assert B.nnz == A.nnz - 2
    ca, cb = SupernodalCholesky(A, groups), SupernodalCholesky(B, groups)
    assert ca.analysis.perm is cb.analysis.perm and ca.analysis.ri is cb.analysis.ri
    assert len(cb.analysis.amap) == B.nnz
    np.testing.assert_array_equal(cb.Lx, SupernodalCholesky(Ab, groups).Lx)
    b = np.cos(np.arange(n))
    np.testing.assert_allclose(cb.solve(b), np.linalg.solve(B.toarray(), b), rtol=1e-10)
    with pytest.raises(ValueError, match="groups"):
        SupernodalCholesky(A, groups[:-1])


@pytest.mark.parametrize("make", [lambda: _spd(120, 0.03, 7), _mesh_matrix])
def test_solve_matches_a_dense_solve_for_one_and_several_right_hand_sides(make):
    A = make()
    c = SupernodalCholesky(A)
    rng = np.random.default_rng(0)
    b = rng.standard_normal(A.shape[0])
    x = c.solve(b)
    ref = np.linalg.solve(A.toarray(), b)
    assert x.shape == b.shape
    np.testing.assert_allclose(x, ref, rtol=1e-10, atol=1e-12 * np.abs(ref).max())
    B = rng.standard_normal((A.shape[0], 3))
    X = c.solve(B)
    np.testing.assert_allclose(X, np.linalg.solve(A.toarray(), B), rtol=1e-10, atol=1e-12 * np.abs(ref).max())
    np.testing.assert_array_equal(X[:, 0], c.solve(B[:, 0].copy()))


def test_only_one_triangle_is_read_and_a_lower_triangle_alone_gives_the_same_bits():
    A = _mesh_matrix(4)
    full = SupernodalCholesky(A)
    b = np.arange(A.shape[0], dtype=float)
    # the analysis is of the pattern: the full matrix's pattern, so give the same pattern with
    # the upper copies zeroed where they are not read
    an = full.analysis
    upper_copies = an.amap < 0
    B = A.copy()
    B.data[upper_copies] = 0.0
    np.testing.assert_array_equal(SupernodalCholesky(B).solve(b), full.solve(b))


def test_the_same_matrix_gives_the_same_bits_and_the_analysis_is_kept_per_pattern():
    A = _mesh_matrix(5)
    b = np.sin(np.arange(A.shape[0]))
    c1, c2 = SupernodalCholesky(A), SupernodalCholesky(A.copy())
    assert c1.analysis is c2.analysis
    np.testing.assert_array_equal(c1.solve(b), c2.solve(b))
    A2 = A.copy()
    A2.data *= 2.0
    c3 = SupernodalCholesky(A2)
    assert c3.analysis is c1.analysis  # same pattern, new values: numeric part only
    np.testing.assert_allclose(c3.solve(b), 0.5 * c1.solve(b), rtol=1e-12)


def test_fill_is_that_of_the_mmd_ordering_and_supernodes_cover_every_column():
    A = _mesh_matrix(6)
    an = SupernodalCholesky(A).analysis
    assert an.first[0] == 0 and an.first[-1] == A.shape[0] and np.all(np.diff(an.first) > 0)
    assert np.all(an.snode[an.first[:-1]] == np.arange(an.n_supernodes))
    # relaxed supernodes store few zeros: within 25 % of the exact factor's nonzeros
    Ap = A.toarray()[np.ix_(an.perm, an.perm)]
    exact = int((np.abs(np.linalg.cholesky(Ap)) > 0).sum())
    assert exact <= an.nnz_L <= 1.25 * exact
    # each structure is sorted and starts with the supernode's columns
    for s in range(an.n_supernodes):
        R = an.ri[an.rp[s]:an.rp[s + 1]]
        k = an.first[s + 1] - an.first[s]
        np.testing.assert_array_equal(R[:k], np.arange(an.first[s], an.first[s + 1]))
        assert np.all(np.diff(R) > 0)


def test_an_indefinite_matrix_raises_naming_the_pivot_row():
    A = _mesh_matrix(3).tolil()
    A[5, 5] = -1.0
    with pytest.raises(NotPositiveDefinite, match="not positive definite.*row"):
        SupernodalCholesky(A.tocsc())
    with pytest.raises(ValueError, match="square"):
        SupernodalCholesky(sp.csc_matrix(np.ones((2, 3))))


def test_pattern_key_tells_patterns_apart():
    A = _mesh_matrix(3)
    B = A.tolil()
    B[0, A.shape[0] - 1] = B[A.shape[0] - 1, 0] = 1e-3
    assert symbolic.pattern_key(A) == symbolic.pattern_key(A.copy())
    assert symbolic.pattern_key(A) != symbolic.pattern_key(B.tocsc())


def _supernodes_reference(parent, count, relax=symbolic.RELAX):
    """Fundamental supernodes relaxed, in plain Python (the reference of K._supernodes)."""
    n = len(parent)
    nchild = np.bincount(parent[parent >= 0], minlength=n)
    starts = [0] if n else []
    for j in range(1, n):
        if not (parent[j - 1] == j and count[j - 1] == count[j] + 1 and nchild[j] == 1):
            starts.append(j)
    first = starts + [n]
    ns = len(first) - 1
    cols = [first[s + 1] - first[s] for s in range(ns)]
    rows = [int(count[first[s]]) for s in range(ns)]
    zeros, keep, prev = [0] * ns, [True] * ns, [s - 1 for s in range(ns)]
    for s in range(1, ns):
        c = prev[s]
        if c < 0:
            continue
        last_c = first[s] - 1
        if parent[last_c] < first[s] or parent[last_c] >= first[s] + cols[s]:
            continue
        k, m = cols[c] + cols[s], cols[c] + rows[s]
        z = zeros[c] + zeros[s] + cols[c] * (m - rows[c])
        total = k * m - k * (k - 1) // 2
        if any(k <= kc and z <= zc * total for kc, zc in relax):
            keep[c] = False
            cols[s], rows[s], zeros[s] = k, m, z
            prev[s] = prev[c]
    return np.array([first[s] - (cols[s] - (first[s + 1] - first[s])) for s in range(ns) if keep[s]] + [n])


@pytest.mark.parametrize("make", [lambda: _spd(80, 0.04, 5), lambda: _spd(30, 0.08, 6, blocks=3), _mesh_matrix])
def test_supernodes_kernel_matches_the_python_reference(make):
    A = make()
    an = SupernodalCholesky(A).analysis
    U = sp.triu(A.toarray()[np.ix_(an.perm, an.perm)] != 0, format="csc")
    U.sort_indices()
    Up, Ui = U.indptr.astype(np.int64), U.indices.astype(np.int64)
    parent = K._etree(A.shape[0], Up, Ui)
    count = K._column_counts(A.shape[0], Up, Ui, parent)
    rc = np.array([c for c, _ in symbolic.RELAX], np.int64)
    rz = np.array([z for _, z in symbolic.RELAX], np.float64)
    got = K._supernodes(parent, count, rc, rz)
    np.testing.assert_array_equal(got, _supernodes_reference(parent, count))
    np.testing.assert_array_equal(got, an.first)  # the analysis' own supernodes


@pytest.mark.parametrize("close", [False, True])
def test_symmetric_runs_kernel_is_the_pattern_of_a_plus_a_transpose_closed_under_node_blocks(close):
    A = _spd(40, 0.05, 9, blocks=3).tolil()
    A[5, 30] = 0.3  # one entry without its transpose
    A = A.tocsc()
    A.sort_indices()
    n = A.shape[0]
    g = np.arange(n) // 3
    Pp, Pi, runs, Qp, Qi = K._symmetric_runs(n, A.indptr.astype(np.int64), A.indices.astype(np.int64), g, n // 3,
                                             close)
    S = (abs(A) + abs(A).T) != 0
    if close:  # dense reference: block (a, b) full where any of its entries is
        B = S.toarray().reshape(n // 3, 3, n // 3, 3).any(axis=(1, 3))
        S = sp.csc_matrix(np.kron(B, np.ones((3, 3))) != 0)
    S = sp.csc_matrix(S)
    S.sort_indices()
    np.testing.assert_array_equal(Pp, S.indptr)
    np.testing.assert_array_equal(Pi, S.indices)
    # column runs: consecutive columns of one pattern share a run
    dense = S.toarray()
    same = [np.array_equal(dense[:, j], dense[:, j - 1]) for j in range(1, n)]
    np.testing.assert_array_equal(np.diff(runs) == 0, same)


@pytest.mark.parametrize("make", [lambda: _spd(80, 0.04, 5), lambda: _spd(30, 0.08, 6, blocks=3), _mesh_matrix])
def test_the_ordering_is_superlus_mmd_of_the_full_factorisation(make):
    """The ordering comes from an incomplete factorisation that drops every entry: SuperLU orders
    the columns before factorising, so perm_c is that of the complete splu."""
    import scipy.sparse.linalg as spla

    A = make()
    n = A.shape[0]
    Pp, Pi, runs, Qp, Qi = K._symmetric_runs(n, A.indptr.astype(np.int64), A.indices.astype(np.int64),
                                             np.zeros(n, np.int64), 1, False)
    ng = int(runs[-1]) + 1
    P = sp.csc_matrix((np.ones(len(Pi)), Pi, Pp), shape=(n, n))
    G = sp.csc_matrix((np.ones(n), runs, np.arange(n + 1)), shape=(ng, n))
    Q = (G @ P @ G.T).tocsc()
    Q.data[:] = -1.0
    Q = (Q + sp.diags(np.full(ng, float(Q.getnnz(axis=0).max() + 2)))).tocsc()
    lu = spla.splu(Q, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
    rank = np.empty(ng, np.int64)
    rank[np.argsort(np.asarray(lu.perm_c, np.int64))] = np.arange(ng)
    np.testing.assert_array_equal(symbolic._ordering(n, Pp, Pi, runs, how="mmd")[0], np.argsort(rank[runs], kind="stable"))
    # the quotient graph from the analysis kernel is SciPy's G P G^T, values and all
    Qk = symbolic.quotient_matrix(n, Pp, Pi, runs, (Qp, Qi))
    for a, b in ((Qk.indptr, Q.indptr), (Qk.indices, Q.indices), (Qk.data, Q.data)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(symbolic._ordering(n, Pp, Pi, runs, (Qp, Qi), "mmd")[0],
                                  symbolic._ordering(n, Pp, Pi, runs, how="mmd")[0])


def test_the_quotient_graph_of_a_pattern_without_diagonal_entries_is_scipys():
    A = sp.csc_matrix(np.array([[0, 0, 1, 1], [0, 0, 1, 1], [1, 1, 0, 0], [1, 1, 0, 0]], float))
    A.sort_indices()
    n = A.shape[0]
    Pp, Pi, runs, Qp, Qi = K._symmetric_runs(n, A.indptr.astype(np.int64), A.indices.astype(np.int64),
                                             np.zeros(n, np.int64), 1, False)
    ref = symbolic.quotient_matrix(n, Pp, Pi, runs)
    got = symbolic.quotient_matrix(n, Pp, Pi, runs, (Qp, Qi))
    assert ref.nnz == 4  # the diagonal SciPy's sum adds
    for a, b in ((got.indptr, ref.indptr), (got.indices, ref.indices), (got.data, ref.data)):
        np.testing.assert_array_equal(a, b)


def test_the_kernels_integer_sort_is_numpys_sort():
    """_sort_ints (the heapsort the analysis uses in place of np.sort, whose compiled code cost every
    cold process about 4 s) orders any int64 array as np.sort does: empty, one entry, ties, sorted
    and reversed input, random rows of the sizes the structures have."""
    from tongue_fem.cholesky._kernels import _sort_ints

    rng = np.random.default_rng(7)
    cases = [np.empty(0, np.int64), np.array([5]), np.array([2, 2, 1, 2]), np.arange(9), np.arange(9)[::-1].copy()]
    cases += [rng.integers(0, 50, size=m) for m in (2, 3, 7, 64, 301)]
    cases += [rng.permutation(2000)[:m] for m in (17, 500)]
    for a in cases:
        got = np.array(a, np.int64)
        _sort_ints(got)
        assert np.array_equal(got, np.sort(a)), a
