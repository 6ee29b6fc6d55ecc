"""The Gershgorin stable-step bound (``[time] stable_step = "gershgorin"``, tongue_fem.gershgorin):
its row sums are the cells' own, it bounds the highest frequency for any activation field, a run at
0.9 of it is stable while one above the true limit is not, and the default stays the element bound."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tongue_fem.build import build_model
from tongue_fem.errors import SimulationError
from tongue_fem.gershgorin import GershgorinBound
from tongue_fem.simulation import Simulation
from tongue_fem.stable_step import free_dofs

PAPER_DAMPING = {"alpha": 10.0, "beta": 0.7}


def box(bound="gershgorin", divisions=(6, 4, 4), distortion=0.45, **mesh):
    """A distorted box, irregular cells (hex8 F-bar unless ``mesh`` says otherwise)."""
    return {"scene": {"name": "box"},
            "mesh": {"source": "builtin:box", "size": [0.03, 0.012, 0.01], "divisions": list(divisions),
                     "distortion": distortion, **mesh},
            "material": {"model": "yeoh", "c10": 1037.0, "c20": 486.0}, "fixed": [{"nodes": "x <= 0.0"}],
            "gravity": {}, "damping": PAPER_DAMPING.copy(), "time": {"stable_step": bound},
            "output": {"every": 0.01, "contour": False}}


def dense_A(model, x, ctrl):
    """M^-1/2 K(x, s) M^-1/2 on the free dofs (dense), K the elements' tangent at positions x
    (n_nodes, 3) [m] with the cells' scales of ``ctrl``."""
    K = model.element_tangent(x, ctrl).toarray()
    free = free_dofs(model)
    d = 1.0 / np.sqrt(np.repeat(model.mass, 3)[free])
    return d[:, None] * K[np.ix_(free, free)] * d[None, :]


def true_omega(model, scale):
    """sqrt of the largest eigenvalue of M^-1/2 K(s) M^-1/2 on the free dofs (dense), K(s) the
    elements' tangent at the reference state with the cells' scales s; and that control."""
    ctrl = model.passive_control()
    ctrl.element_scale[:] = scale
    A = dense_A(model, model.X, ctrl)
    return float(np.sqrt(np.linalg.eigvalsh(0.5 * (A + A.T))[-1])), ctrl


def test_the_default_is_the_element_bound_and_the_key_chooses_gershgorin():
    b = build_model(box("element"))
    assert b.integrator.stable_step.bound == "element" and b.integrator.stable_step.gershgorin is None
    b = build_model({k: v for k, v in box().items() if k != "time"})
    assert b.integrator.stable_step.bound == "element"
    g = build_model(box())
    assert g.integrator.stable_step.bound == "gershgorin"
    lim, src, node = g.integrator.stable_dt(g.model.passive_control())
    assert src == "gershgorin" and 0 <= node < g.model.n_nodes and np.isfinite(lim)
    with pytest.raises(ValueError, match="stable_step"):
        build_model(box("assembled"))


@pytest.mark.parametrize("formulation", ["fbar", "full", "reduced"])
def test_the_row_sums_are_those_of_each_cell_alone(formulation):
    """The colouring's row sums against each cell's tangent taken alone (plain NumPy, one cell at a
    time), for a random activation field."""
    b = build_model(box(divisions=(4, 3, 2), formulation=formulation))
    m = b.model
    bound = b.integrator.stable_step.gershgorin
    blk = m.blocks[0]
    s = np.random.default_rng(3).uniform(1.0, 17.0, m.n_cells)
    ctrl = m.passive_control()
    ctrl.element_scale[:] = s
    d = np.where(free_dofs(m), 1.0 / np.sqrt(np.repeat(m.mass, 3)), 0.0)
    ref = np.zeros(3 * m.n_nodes)
    for e in range(blk.n_elements):
        one = np.zeros(blk.n_elements)
        one[e] = s[e]
        Ke = blk.tangent(m.X, one).toarray()
        ref += (np.abs(Ke) * d[:, None] * d[None, :]).sum(axis=1)
    G = bound.row_sums(ctrl)
    np.testing.assert_allclose(G, ref, rtol=1e-12, atol=1e-12 * ref.max())
    assert np.all(G[~free_dofs(m)] == 0.0)


def test_the_bound_holds_for_random_activation_fields_within_a_factor_two():
    """Above the true highest frequency for every field (Gershgorin), and within 2x of it (a bound
    that measures something: the element bound before calibration is off by up to sqrt(3))."""
    b = build_model(box())
    m, bound = b.model, b.integrator.stable_step.gershgorin
    rng = np.random.default_rng(4)
    for trial in range(9):
        s = np.ones(m.n_cells)
        if trial % 3 == 0:
            s = rng.uniform(1.0, 1.5, m.n_cells)
        elif trial % 3 == 1:
            s[rng.integers(m.n_cells)] = rng.uniform(2.0, 17.0)
        else:
            s[rng.permutation(m.n_cells)[: m.n_cells // 3]] = rng.uniform(1.0, 17.0)
        w_true, ctrl = true_omega(m, s)
        w_g, _ = bound.frequency(ctrl)
        assert w_true <= w_g * (1 + 1e-12), (trial, w_true, w_g)
        assert w_g <= 2.0 * w_true, (trial, w_true, w_g)


def test_a_step_at_0p9_of_the_limit_runs_and_one_above_the_true_limit_blows_up():
    """Undamped, under gravity: the box swings ~3 cm (the sag's strain stiffening raises the
    frequency above the reference one the bound is taken at: the margin must cover it). Stable
    means the swing of the element bound's run: the two steps' central differences agree to
    O(dt^2), 1e-3 of the swing allowed (6e-5 measured)."""
    sc = box()
    sc["damping"] = {}
    b = build_model(sc)
    m = b.model
    lim, src, _ = b.integrator.stable_dt(m.passive_control())
    w_true, _ = true_omega(m, 1.0)
    assert src == "gershgorin" and lim <= 2.0 / w_true
    duration = 400 * 0.9 * lim
    sim = Simulation(m, b.integrator, b.settings, duration=duration)
    sim.run()
    assert sim.steps_taken >= 400 and np.isfinite(sim.state.x).all()
    assert sim.dt_source == "gershgorin"
    el = box("element")
    el["damping"] = {}
    e = build_model(el)
    ref = Simulation(e.model, e.integrator, e.settings, duration=duration)
    ref.run()
    assert ref.steps_taken != sim.steps_taken  # two different steps
    assert abs(sim.max_displacement - ref.max_displacement) <= 1e-3 * ref.max_displacement
    sc["time"].update(dt=1.05 * 2.0 / w_true, allow_unstable=True)
    b = build_model(sc)
    sim = Simulation(b.model, b.integrator, b.settings, duration=400 * 1.05 * 2.0 / w_true)
    with pytest.raises(SimulationError) as ei:
        sim.run()
    assert ei.value.status in ("unstable", "inverted")


def test_the_tet4_anp_formulation_is_refused_naming_the_key_and_block():
    with pytest.raises(ValueError, match=r"stable_step.*block 0.*anp"):
        build_model(box(divisions=(3, 2, 2), distortion=0.0, element="tet4", tet_formulation="anp"))
    b = build_model(box(divisions=(3, 2, 2), distortion=0.0, element="tet4"))  # standard tet4: cell-local
    assert b.integrator.stable_step.bound == "gershgorin"


def test_full_activation_on_the_builtin_tongue_runs_stably():
    groups = ["GGP", "GGM", "GGA", "STY", "GH", "MH", "HG", "VERT", "TRANS", "IL", "SL"]
    sc = {"scene": {"name": "all_active"}, "mesh": {"source": "builtin:tongue", "resolution": "coarse"},
          "gravity": {}, "damping": PAPER_DAMPING.copy(), "hyoid": {}, "time": {"stable_step": "gershgorin"},
          "muscles": {"model": "activation", "excitation": {g: 1.0 for g in groups}},
          "output": {"every": 0.005, "contour": False}}
    b = build_model(sc)
    sim = Simulation(b.model, b.integrator, b.settings, duration=0.02)
    sim.run()
    assert np.isfinite(sim.state.x).all()
    assert sim.control.element_scale.max() > 5  # stiffened: the bound follows it
    w0, _ = b.integrator.stable_step.gershgorin.frequency(b.model.passive_control())
    w1, _ = b.integrator.stable_step.gershgorin.frequency(sim.control)
    assert w1 > 1.5 * w0


def test_on_the_icp_tongue_the_bound_is_between_the_assembly_and_half_the_element_bound(icp_dir):
    """The module docstring's figures: 8065 rad/s against 5848 (the assembly, Lanczos) and 15846
    (the element bound) at the reference state."""
    import json

    from tongue_fem.stable_step import element_frequency, largest_eigenvalue, mass_scaled_free

    root = Path(__file__).resolve().parents[1]
    b = build_model(root / "scenes" / "paper" / "fig5_upright.toml",
                    [f"mesh.source={json.dumps(f'icp:{icp_dir}')}", 'time.quality="paper"', 'time.stable_step="gershgorin"'])
    m, ss = b.model, b.integrator.stable_step
    ctrl = m.passive_control()
    w_g, _ = ss.gershgorin.frequency(ctrl)
    w_el, _ = element_frequency(m, ctrl, ss.factor)
    w_true = float(np.sqrt(largest_eigenvalue(mass_scaled_free(m, m.element_tangent(m.X, ctrl)), tol=1e-8)))
    assert w_true <= w_g <= 0.55 * w_el
    assert abs(w_g - 8065) < 10 and abs(w_el - 15846) < 10 and abs(w_true - 5848) < 10


def test_info_names_the_gershgorin_bound_and_its_node():
    import tongue_fem

    b = build_model(box(divisions=(4, 3, 2)))
    out = tongue_fem.info(b)
    lim, src, node = b.integrator.stable_dt(b.model.passive_control())
    assert out["stable_dt_set_by"] == f"gershgorin bound, node {node}" and out["stable_dt_s"] == lim


# ------------------------------------------------------------------ the extremes of test_extremes.py
GERSHGORIN = ['time.stable_step="gershgorin"']


def test_extremes_nearly_incompressible_and_a_step_at_0p99_of_its_limit_run(tmp_path):
    """K / mu = 1e4 (the bulk wave sets the step) at the automatic step, and the soft box at a
    fixed step 0.99 of the Gershgorin limit: both run, finite, at the scale of the static sag."""
    from test_extremes import assert_clean_outcome, box as ext_box, limit_of, run

    stiff = ext_box(bulk_modulus=2.0e4 * 1037.0)
    lim = limit_of(stiff, GERSHGORIN)
    assert lim < limit_of(ext_box(), GERSHGORIN) / 20
    duration = 8 * 0.9 * lim
    stiff["output"]["every"] = duration / 2
    res = run(stiff, tmp_path / "stiff", duration, GERSHGORIN)
    assert res.status == "ok", res.message
    assert res.summary["dt"] == pytest.approx(0.9 * lim, rel=1e-6)
    assert_clean_outcome(res, tmp_path / "stiff", duration, duration / 2)
    sc = ext_box()
    lim = limit_of(sc, GERSHGORIN)
    sc["time"] = {"dt": 0.99 * lim}
    duration = 300 * 0.99 * lim
    sc["output"]["every"] = duration / 5
    res = run(sc, tmp_path / "soft", duration, GERSHGORIN)
    assert res.status == "ok", res.message
    assert res.summary["steps"] >= 300
    assert_clean_outcome(res, tmp_path / "soft", duration, duration / 5)
    assert res.summary["max_displacement_m"] < 5e-3


def test_extremes_five_g_gravity_and_zero_damping_on_the_builtin_tongue(tmp_path):
    from test_extremes import assert_clean_outcome, run

    sc = {"scene": {"name": "5g"}, "mesh": {"source": "builtin:tongue", "resolution": "coarse"},
          "gravity": {"acceleration": 49.05}, "damping": PAPER_DAMPING.copy(), "output": {"every": 0.01, "contour": False}}
    res = run(sc, tmp_path / "5g", 0.04, GERSHGORIN)
    assert res.status == "ok", res.message
    assert res.summary["dt_limit_set_by"].startswith(("the elements' Gershgorin bound", "component"))
    assert_clean_outcome(res, tmp_path / "5g", 0.04, 0.01)
    sc = {"scene": {"name": "undamped"}, "mesh": {"source": "builtin:tongue", "resolution": "coarse"},
          "gravity": {}, "damping": {"alpha": 0.0, "beta": 0.0}, "output": {"every": 0.005, "contour": False}}
    res = run(sc, tmp_path / "undamped", 0.04, GERSHGORIN)
    assert res.status == "ok", res.message
    assert_clean_outcome(res, tmp_path / "undamped", 0.04, 0.005)
    tot = np.asarray(res.history["energy_total"])
    V = np.asarray(res.history["energy_gravity"])
    assert np.abs(tot).max() < 0.03 * np.abs(V).max()  # test_extremes' bound for the element step
