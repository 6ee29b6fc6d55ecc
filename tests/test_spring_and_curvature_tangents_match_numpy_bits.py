"""The springs' tangent kernel (loads/springs.py, _spring_tangent) and the reuse of the contact
component's query (Contact.query_at) by the contact curvature (equilibrium/contact_curvature.py)
and the activation coupling's contact terms (Stiffening.pressing) give the triplets and terms of
the per-spring NumPy code and of a fresh target query, bit for bit, on the
built-in tongue: the Figure 5 upright scene's hyoid springs and, with multipliers of 0.5 N, its
pressing contact; the coarse Figure 3 supine scene's contact at its equilibrium, where a node
presses on a palate edge (the curvature term is made).

Threshold (written before the runs): the same triplets in the same order, their float64 bit
patterns equal (signed zeros included) and np.array_equal.
"""
from pathlib import Path

import numpy as np
import pytest

from tongue_fem.build import build_model
from tongue_fem.equilibrium import EquilibriumProblem, solve_equilibrium
from tongue_fem.equilibrium.contact_curvature import add_curvature_tangent
from tongue_fem.loads.springs import Springs

ROOT = Path(__file__).resolve().parents[1]


def same_bits(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return (a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b)
            and (a.dtype.kind != "f" or np.array_equal(a.view(np.uint64), b.view(np.uint64))))


def spring_tangent_numpy(sp, x, rows, cols, vals):
    """Springs.add_tangent before the kernel (its former body, verbatim)."""
    for s in range(len(sp.node)):
        a, b = int(sp.node[s]), int(sp.other[s])
        pb = x[b] if b >= 0 else sp.anchor[s]
        d = pb - x[a]
        l = float(np.linalg.norm(d))
        if l < 1e-300:
            continue
        n = d / l
        k = sp.k[s]
        Kb = k * np.outer(n, n) + k * (1.0 - sp.l0[s] / l) * (np.eye(3) - np.outer(n, n))
        ends = [(a, 1.0)] + ([(b, -1.0)] if b >= 0 else [])
        for i, si in ends:
            for j, sj in ends:
                rows.append(np.repeat(3 * i + np.arange(3), 3))
                cols.append(np.tile(3 * j + np.arange(3), 3))
                vals.append((si * sj * Kb).ravel())


def _cat(z, t):
    return np.concatenate(z).astype(t) if z else np.zeros(0, t)


@pytest.fixture(scope="module")
def tongue():
    b = build_model(ROOT / "scenes/paper/fig5_upright.toml")
    eq = solve_equilibrium(b.model, raise_on_fail=False)
    return b.model, eq.state


def test_spring_tangent_kernel_is_the_per_spring_numpy_code(tongue):
    """The model's hyoid springs at the equilibrium and at random states, plus node-to-node,
    zero-length (skipped) and slack springs: the same triplets, the same bits."""
    m, state = tongue
    sp0 = m.component("springs")
    assert sp0 is not None and len(sp0.node) >= 5
    n = m.n_nodes
    extra = Springs(node=[0, 5, 7, 9], other_node=[3, -1, 8, 9], anchor=np.zeros((4, 3)),
                    stiffness=[25.0, 10.0, 40.0, 5.0], rest_length=[0.01, 0.0, 1e-3, 0.02])
    rng = np.random.default_rng(9)
    for sp in (sp0, extra):
        for trial in range(4):
            st = state.copy()
            if trial:
                st.x += 1e-3 * rng.standard_normal((n, 3))
            if sp is extra:
                sp.anchor[1] = st.x[5]  # a zero-length spring: no triplets
            got, ref = ([], [], []), ([], [], [])
            sp.add_tangent(m, st, None, *got)
            spring_tangent_numpy(sp, st.x, *ref)
            for g, r, t in zip(got, ref, (np.int64, np.int64, np.float64)):
                assert same_bits(_cat(g, t), _cat(r, t))
            # one array each; extra: two node-node springs (36 triplets each); the zero-length anchor and the
            # spring from node 9 to itself make none
            assert len(got[2]) == 1 and len(_cat(got[2], float)) == (
                72 if sp is extra else 36 * np.sum(sp.other >= 0) + 9 * np.sum(sp.other < 0))


@pytest.fixture(scope="module")
def supine():
    b = build_model(ROOT / "scenes/paper/fig3_supine.toml", ["mesh.resolution='coarse'"])
    eq = solve_equilibrium(b.model, raise_on_fail=False)
    assert eq.converged
    return b.model, eq.state


def test_curvature_tangent_with_the_contact_query_is_the_fresh_query_one(supine, monkeypatch):
    """add_curvature_tangent with the contact component's query at the state (query_at) makes the
    triplets it makes with a fresh target query; query_at answers only at the query's exact bits."""
    m, state = supine
    P = EquilibriumProblem(m)
    ct = m.component("contact")
    ev = P.evaluate(state, P.commands_at(np.inf))  # the residual: the contact component queries here
    mem = ct.entry(state)
    assert all(ct.query_at(i, state.x, mem.pairs[i]) is not None for i in range(len(ct.pairs)))
    got = ([], [], [])
    n_got = add_curvature_tangent(m, state, ev.control, *got)
    from tongue_fem.contact.contact import Contact

    monkeypatch.setattr(Contact, "query_at", lambda self, i, x, st: None)
    ref = ([], [], [])
    n_ref = add_curvature_tangent(m, state, ev.control, *ref)
    monkeypatch.undo()
    assert n_got == n_ref and n_ref > 0
    for g, r, t in zip(got, ref, (np.int64, np.int64, np.float64)):
        assert same_bits(_cat(g, t), _cat(r, t))
    # another position (a signed zero's sign too) is not the cached query's
    st = state.copy()
    i0 = ct.pairs[0].nodes[0]
    st.x[i0, 0] = np.nextafter(st.x[i0, 0], np.inf)
    assert ct.query_at(0, st.x, mem.pairs[0]) is None
    st.x[i0] = state.x[i0]
    assert ct.query_at(0, st.x, mem.pairs[0]) is not None
    xs = mem.pairs[0].cache_x
    zero = np.flatnonzero(xs.ravel() == 0.0)
    if len(zero):
        flat = st.x[ct.pairs[0].nodes].ravel()
        flat[zero[0]] = -flat[zero[0]]
        st.x[ct.pairs[0].nodes] = flat.reshape(-1, 3)
        assert ct.query_at(0, st.x, mem.pairs[0]) is None


def test_stiffening_pressing_with_the_contact_query_is_the_fresh_query_one(tongue, monkeypatch):
    """Stiffening.pressing (the contact terms of the activation coupling) with query_at: the masks,
    nodes, gaps and normals of a fresh target query, bit for bit."""
    m, eq_state = tongue
    P = EquilibriumProblem(m)
    assert P.stiffening is not None and P.stiffening.contact is not None
    state = m.initial_state()  # the equilibrium's positions, a run memory of its own
    state.x[:] = eq_state.x
    state.rigid = [r.copy() for r in eq_state.rigid]
    for pm in m.component("contact").entry(state).pairs:
        pm.lam[:] = 0.5  # [N]: nodes near the targets press
    ev = P.evaluate(state, P.commands_at(np.inf))
    ct = m.component("contact")
    assert all(ct.query_at(i, state.x, st) is not None for i, st in enumerate(ct.entry(state).pairs))
    got = P.stiffening.pressing(state, ev.control)
    from tongue_fem.contact.contact import Contact

    monkeypatch.setattr(Contact, "query_at", lambda self, i, x, st: None)
    ref = P.stiffening.pressing(state, ev.control)
    assert len(got) == len(ref) and any(t is not None and t[0].any() for t in ref)
    for g, r in zip(got, ref):
        assert (g is None) == (r is None)
        if g is not None:
            for a, b in zip(g, r):
                assert same_bits(a, b)
