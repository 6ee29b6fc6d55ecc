"""The kept Newton-matrix pattern's fill kernels (integrators/_fill_kernels.py) give the bits of the
NumPy / SciPy expressions they replaced, on the built-in tongue's data (Figure 5 upright, medium
mesh: a rigid hyoid of 189 nodes, springs, fibers and palate contact) at its static equilibrium and
at a perturbed state.

Threshold (written before the runs): equality of the float64 bit patterns (signed zeros and NaN
payloads included), and np.array_equal. The references are the replaced code, kept here verbatim
(restrict's former body, the einsum of the rigid geometric block, SciPy's csr @ dense, ...).
"""
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from tongue_fem.build import build_model
from tongue_fem.equilibrium import EquilibriumProblem, solve_equilibrium
from tongue_fem.integrators import _fill_kernels as FK
from tongue_fem.integrators.damping import Damping
from tongue_fem.integrators.newton_matrix import NewtonMatrix
from tongue_fem.integrators.rigid import rigid_block, skew

ROOT = Path(__file__).resolve().parents[1]


def bits(a) -> np.ndarray:
    return np.ascontiguousarray(a, np.float64).view(np.uint64)


def same_bits(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and np.array_equal(bits(a), bits(b)) and np.array_equal(a, b, equal_nan=True)


@pytest.fixture(scope="module")
def tongue():
    """(model, problem, [equilibrium state, perturbed state]) of the built-in Figure 5 upright scene."""
    b = build_model(ROOT / "scenes/paper/fig5_upright.toml")
    m = b.model
    eq = solve_equilibrium(m, raise_on_fail=False)
    assert m.rigid_bodies and m.component("contact") is not None and m.component("springs") is not None
    P = EquilibriumProblem(m)
    s2 = eq.state.copy()
    s2.x[m.free_mask()] += 2e-4 * np.random.default_rng(5).standard_normal((int(m.free_mask().sum()), 3))
    return m, P, [eq.state, s2]


def _inputs(m, P, state):
    ev = P.evaluate(state, P.commands_at(np.inf))
    rows, cols, vals = P._triplets(state, ev)
    assert rows  # springs, fibers, contact
    blocks = [b.tangent(state.x, ev.control.element_scale[b.offset:b.offset + b.n_elements]) for b in m.blocks]
    cat = np.concatenate
    return ev, blocks, cat(rows).astype(np.int64), cat(cols).astype(np.int64), cat(vals).astype(np.float64)


def geometric_in_order(g, r):
    """sum_k [g_k]x [r_k]x from 0.0 over the nodes k and, inside, j: the order np.einsum("kij,kjl->il")
    took on the machine this round was measured on (bitwise, every count of the test below); NumPy's
    einsum may take another on other SIMD widths, so the references use this loop instead."""
    Sg, Sr = skew(g), skew(r)
    G = np.empty((3, 3))
    for i in range(3):
        for m in range(3):
            acc = 0.0
            for p in range(len(g)):
                for j in range(3):
                    acc += Sg[p, i, j] * Sr[p, j, m]
            G[i, m] = acc
    return G


def restrict_numpy(nm, a, state, nodal):
    """NewtonMatrix.restrict's values before the kernels (its former body, verbatim but for the
    geometric block's einsum, written as :func:`geometric_in_order`)."""
    d = nm.dofs
    vals = [a[nm._src_ff]]
    if nm._nrg:
        B = np.zeros((nm._nr, nm._nrg))
        G = np.zeros((nm._nrg, nm._nrg))
        k0 = 0
        for b, c0, rb, _, r in d._rigid(state):
            k = 3 * len(r)
            B[k0:k0 + k, 6 * b:6 * b + 6] = rigid_block(r).reshape(k, 6)
            G[6 * b + 3:6 * b + 6, 6 * b + 3:6 * b + 6] = geometric_in_order(nodal[rb.nodes], r)
            k0 += k
        (yp, yc, ys), (zp, zc, zs) = nm._ycol, nm._zcol
        Y = sp.csr_matrix((a[ys], yc, yp), shape=(len(yp) - 1, nm._nr)) @ B
        Z = sp.csr_matrix((a[zs], zc, zp), shape=(len(zp) - 1, nm._nr)) @ B
        vals += [Y[nm._y_free_local].ravel(), Z.ravel(), (B.T @ Y[nm._y_rigid_local] + G).ravel()]
    data = np.empty(len(nm._jidx))
    data[nm._jpos] = np.concatenate(vals)
    return data


@pytest.mark.parametrize("which", [0, 1])
def test_nodal_values_and_restrict_are_the_numpy_bits_on_the_static_problem(tongue, which):
    """The equilibrium's K_q: A on P by the kernels = the NumPy expression, J's values = restrict's
    former NumPy/SciPy body, at the solution and at a perturbed state (the pattern reused)."""
    m, P, states = tongue
    state = states[which]
    ev, blocks, r, c, v = _inputs(m, P, state)
    nm = P._matrix
    a = nm.nodal_values(blocks, r, c, v, 0.0, 0.0, 1.0)
    a_ref = nm._nodal_values_numpy(blocks, r * nm.n3 + c, v, 0.0, 0.0, 1.0)
    assert same_bits(a, a_ref)
    for keep in (True, False):
        J = nm.restrict(a, state, -ev.f, keep_zeros=keep)
        ref = sp.csc_matrix((restrict_numpy(nm, a_ref, state, -ev.f), nm._jidx.copy(), nm._jptr.copy()), shape=J.shape)
        if not keep:
            ref.eliminate_zeros()
        assert same_bits(J.data, ref.data) and np.array_equal(J.indices, ref.indices)
        assert np.array_equal(J.indptr, ref.indptr)
    assert nm._nrg == 6 and np.count_nonzero(J.data) > 0


def test_nodal_values_with_damping_and_a_repeated_triplet_are_the_numpy_bits(tongue):
    """Dynamic coefficients (cm, cc != 0, ck != 1, stiffness damping with K0) and component
    triplets with repeated positions, signed zeros and an infinity: the kernel's A is the bits of
    ``zeros; data[pos] += K.data; data += bincount; data *= ck; diag; K0``."""
    m, P, states = tongue
    state = states[1]
    _, blocks, r, c, v = _inputs(m, P, state)
    K0 = m.element_tangent(m.X, m.passive_control())
    nm = NewtonMatrix(P.dofs, Damping(m.mass, 3.0, 0.004, K0))
    rng = np.random.default_rng(2)
    pick = rng.integers(0, len(r), 40)
    r2 = np.concatenate([r, r[pick], r[:3]])
    c2 = np.concatenate([c, c[pick], c[:3]])
    v2 = np.concatenate([v, rng.standard_normal(40) * 1e3, [-0.0, np.inf, -0.0]])
    for cm, cc, ck in ((2.0e4, 150.0, 1.0), (1.0e5, 0.3, 0.7), (0.0, 0.0, 1.0)):
        a = nm.nodal_values(blocks, r2, c2, v2, cm, cc, ck)
        ref = nm._nodal_values_numpy(blocks, r2 * nm.n3 + c2, v2, cm, cc, ck)
        assert same_bits(a, ref), (cm, cc, ck)
    assert nm.rebuilds == 1


def test_rows_times_is_scipys_sparse_times_dense(tongue):
    """_rows_times = (csr_matrix((a[src], col, ptr)) @ B)[rows] of SciPy on the hyoid's columns,
    and on random data with -0.0 entries."""
    m, P, states = tongue
    state = states[1]
    ev, blocks, r, c, v = _inputs(m, P, state)
    nm = P._matrix
    a = nm.nodal_values(blocks, r, c, v, 0.0, 0.0, 1.0)
    rng = np.random.default_rng(4)
    B = rng.standard_normal((nm._nr, 6))
    B[::5, 2] = -0.0
    for ptr, col, src in (nm._ycol, nm._zcol):
        S = sp.csr_matrix((a[src], col, ptr), shape=(len(ptr) - 1, nm._nr))
        ref = S @ B
        rows = np.arange(len(ptr) - 1, dtype=np.int64)[::-1].copy()
        out = np.full(len(rows) * 6, np.nan)
        FK._rows_times(ptr, col, src, a, B, rows, np.arange(len(out), dtype=np.int64), out)
        assert same_bits(out.reshape(-1, 6), ref[rows])


def test_rigid_block_and_geometric_kernels_are_rigid_block_and_the_einsum():
    """_rigid_rows = rigid_block (its -0.0 included); _rigid_geometric = the sums in the order of
    :func:`geometric_in_order` bit for bit (another summation order differs in a few entries of most
    of these), and np.einsum("kij,kjl->il", skew(g), skew(r)) to 1e-15 of its largest entry (bitwise
    on the round's machine; NumPy's order may depend on the SIMD width) for node counts 1 to 2000."""
    rng = np.random.default_rng(6)
    for k in (1, 2, 3, 7, 64, 189, 486, 2000):
        r = 0.02 * rng.standard_normal((k, 3))
        g = 10.0 ** rng.integers(-3, 3) * rng.standard_normal((k, 3))
        g[0, 1] = -0.0
        B = np.full((3 * k + 5, 14), np.nan)
        FK._rigid_rows(r, B, 5, 8)
        assert same_bits(B[5:, 8:14], rigid_block(r).reshape(3 * k, 6))
        G = np.full((9, 9), np.nan)
        FK._rigid_geometric(g, r, G, 3)
        assert same_bits(G[3:6, 3:6], geometric_in_order(g, r))
        E = np.einsum("kij,kjl->il", skew(g), skew(r))
        assert np.abs(G[3:6, 3:6] - E).max() <= 1e-15 * np.abs(E).max()


def test_same_ints_and_gather_are_array_equal_and_fancy_indexing():
    rng = np.random.default_rng(7)
    a = rng.integers(0, 1000, 10_001).astype(np.int32)
    assert FK._same_ints(a, a.copy()) and np.array_equal(a, a.copy())
    for where in (0, 4095, 4096, 10_000):
        b = a.copy()
        b[where] += 1
        assert not FK._same_ints(a, b)
    assert not FK._same_ints(a, a[:-1]) and FK._same_ints(a[:0], a[:0])
    assert FK._same_ints(a, a.astype(np.int64))
    x = rng.standard_normal(500)
    x[3] = -0.0
    src = rng.permutation(500)[:300].astype(np.int64)
    dst = rng.permutation(400)[:300].astype(np.int64)
    full = np.full(500, -1, np.int64)
    full[src] = dst
    out, ref = np.full(400, 7.0), np.full(400, 7.0)
    FK._gather(out, full, x)
    ref[dst] = x[src]
    assert same_bits(out, ref)


def test_same_keys_is_array_equal_of_the_formed_keys():
    rng = np.random.default_rng(12)
    n = 9000
    r = rng.integers(0, n, 20_000).astype(np.int64)
    c = rng.integers(0, n, 20_000).astype(np.int64)
    keys = r * n + c
    assert FK._same_keys(r, c, n, keys.copy()) and FK._same_keys(r[:0], c[:0], n, keys[:0])
    for where in (0, 4095, 4096, 19_999):
        k2 = keys.copy()
        k2[where] += 1
        assert not FK._same_keys(r, c, n, k2) and not np.array_equal(r * n + c, k2)
    assert not FK._same_keys(r, c, n, keys[:-1]) and not FK._same_keys(r[:-1], c, n, keys[:-1])
