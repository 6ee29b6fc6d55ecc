"""The fibers' tangent kernels give the triplets of the NumPy code they replaced, bit for bit: the
fibers component's geometric stiffness (control/_fiber_tangent.py, MuscleFibers.add_tangent) and
the steady-state length stiffness sum_i k_i g_i g_i^T (equilibrium/steady_fibers.py,
SteadyFibers.add_tangent), on the built-in tongue's Figure 5 upright scene (GGP and MH active, reflexes)
at its static equilibrium and at perturbed states.

Threshold (written before the runs): the same list of arrays (lengths), the concatenated rows, cols
and values equal, the values' float64 bit patterns too (signed zeros included).
"""
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tongue_fem.build import build_model
from tongue_fem.equilibrium import EquilibriumProblem, solve_equilibrium

ROOT = Path(__file__).resolve().parents[1]


def geometric_tangent_numpy(fb, state, control, rows, cols, vals):
    """MuscleFibers.add_tangent before the kernel (its former body, verbatim)."""
    if fb.n_segments == 0:
        return
    T = np.asarray(control.fiber_tension, dtype=np.float64)[fb.seg_fiber]
    on = T > 0
    if not np.any(on):
        return
    seg = fb.seg[on]
    d = state.x[seg[:, 1]] - state.x[seg[:, 0]]
    L = np.linalg.norm(d, axis=1)
    ok = L > 0
    seg, d, L, Ts = seg[ok], d[ok], L[ok], T[on][ok]
    nvec = d / L[:, None]
    P = (Ts / L)[:, None, None] * (np.eye(3)[None] - nvec[:, :, None] * nvec[:, None, :])
    k3 = np.arange(3)
    for (ia, ib, sgn) in ((0, 0, 1.0), (1, 1, 1.0), (0, 1, -1.0), (1, 0, -1.0)):
        r = (3 * seg[:, ia])[:, None, None] + k3[None, :, None] + 0 * k3[None, None, :]
        c = (3 * seg[:, ib])[:, None, None] + 0 * k3[None, :, None] + k3[None, None, :]
        rows.append(r.ravel().astype(np.int64))
        cols.append(c.ravel().astype(np.int64))
        vals.append((sgn * P).ravel())


def length_tangent_numpy(sf, fs, rows, cols, vals):
    """SteadyFibers.add_tangent before the kernel (its former body, verbatim)."""
    on = fs.k[sf.pair_fiber] > 0
    if not np.any(on):
        return
    pi, pj = sf.pair_i[on], sf.pair_j[on]
    kk = fs.k[sf.pair_fiber[on]]
    blk = kk[:, None, None] * fs.g[pi][:, :, None] * fs.g[pj][:, None, :]
    a = np.arange(3)
    r = 3 * sf.chain_node[pi][:, None, None] + a[None, :, None] + 0 * a[None, None, :]
    c = 3 * sf.chain_node[pj][:, None, None] + 0 * a[None, :, None] + a[None, None, :]
    rows.append(r.ravel())
    cols.append(c.ravel())
    vals.append(blk.ravel())


def assert_same(got, ref):
    for g, r, t in zip(got, ref, (np.int64, np.int64, np.float64)):
        assert [len(z) for z in g] == [len(z) for z in r]
        cg = np.concatenate(g).astype(t) if g else np.zeros(0, t)
        cr = np.concatenate(r).astype(t) if r else np.zeros(0, t)
        assert cg.shape == cr.shape and np.array_equal(cg, cr)
        if t is np.float64:
            assert np.array_equal(cg.view(np.uint64), cr.view(np.uint64))


@pytest.fixture(scope="module")
def tongue():
    b = build_model(ROOT / "scenes/paper/fig5_upright.toml")
    m = b.model
    eq = solve_equilibrium(m, raise_on_fail=False)
    P = EquilibriumProblem(m)
    rng = np.random.default_rng(11)
    states = [eq.state]
    for amp in (3e-4, 1e-3):
        s = eq.state.copy()
        free = m.free_mask()
        s.x[free] += amp * rng.standard_normal((int(free.sum()), 3))
        states.append(s)
    return m, P, states


def test_fibers_geometric_tangent_kernel_is_the_numpy_code(tongue):
    """At the equilibrium and two perturbed states, with the steady tensions (many > 0), and with a
    zero-length segment, a NaN and a zero tension: the same triplets, the same bits."""
    m, P, states = tongue
    fb = m.component("fibers")
    for s in states:
        ev = P.evaluate(s, P.commands_at(np.inf))
        T = np.asarray(ev.control.fiber_tension, float)
        assert np.count_nonzero(T > 0) > 20
        for case in range(3):
            ctrl, st = ev.control, s
            if case == 1:  # a NaN, a zero and a negative tension
                ctrl = replace(ctrl, fiber_tension=T.copy())
                ctrl.fiber_tension[np.flatnonzero(T > 0)[:3]] = (np.nan, 0.0, -1.0)
            if case == 2:  # a segment of zero length (its end on its start)
                st = s.copy()
                k = int(np.flatnonzero(T[fb.seg_fiber] > 0)[0])
                st.x[fb.seg[k, 1]] = st.x[fb.seg[k, 0]]
            got, ref = ([], [], []), ([], [], [])
            fb.add_tangent(m, st, ctrl, *got)
            geometric_tangent_numpy(fb, st, ctrl, *ref)
            assert len(ref[0]) == 4
            assert_same(got, ref)
    none = replace(ev.control, fiber_tension=np.zeros_like(T))
    got = ([], [], [])
    fb.add_tangent(m, states[0], none, *got)
    assert got == ([], [], [])


def test_steady_length_tangent_kernel_is_the_numpy_code(tongue):
    """sum_i k_i g_i g_i^T at the three states (stiff fibers differ between them), and with a NaN
    and every k zero: the same triplets, the same bits."""
    m, P, states = tongue
    counts = []
    for s in states:
        fs = P.evaluate(s, P.commands_at(np.inf)).fibers
        counts.append(int(np.count_nonzero(fs.k > 0)))
        for case in range(3):
            if case == 1:
                fs.k = fs.k.copy()
                fs.k[np.flatnonzero(fs.k > 0)[:1]] = np.nan
            if case == 2:
                fs.k = np.zeros_like(fs.k)
            got, ref = ([], [], []), ([], [], [])
            P.fibers.add_tangent(fs, *got)
            length_tangent_numpy(P.fibers, fs, *ref)
            assert_same(got, ref)
            assert (len(ref[0]) == 0) == (case == 2)
    assert min(counts) > 20 and len(set(counts)) > 1
