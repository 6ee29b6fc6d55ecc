"""Numerical stability at the extremes of the parameter space.

Every case either runs stably (finite positions, status "ok") or stops with the documented clear
error: a SimulationError whose status is unstable / inverted / error, with step and time set and a
message naming them (and the element when one is to blame), or -- via run_scene -- a Result whose
status says so, with summary.json readable and every frame of history.npz finite. None may produce
NaN silently, hang or lose frames. Small meshes and short durations: the whole file runs in well
under 90 s.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from tongue_fem.build import build_model
from tongue_fem.model import SimulationError
from tongue_fem.output import read_history, read_summary
from tongue_fem.run import run_scene
from tongue_fem.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]
FIG5 = ROOT / "scenes/paper/fig5_upright.toml"
FIG2_C112 = ROOT / "scenes/paper/fig2_c112.toml"
GROUPS = ["GGP", "GGM", "GGA", "STY", "GH", "MH", "HG", "VERT", "TRANS", "IL", "SL"]
PAPER_DAMPING = {"alpha": 10.0, "beta": 0.7}
BAD_STATUS = ("unstable", "inverted", "error")


def box(divisions=(4, 2, 2), size=(0.02, 0.01, 0.01), **material):
    mat = {"model": "yeoh", "c10": 1037.0, "c20": 486.0}
    mat.update(material)
    return {"scene": {"name": "box"}, "mesh": {"source": "builtin:box", "size": list(size), "divisions": list(divisions)},
            "material": mat, "fixed": [{"nodes": "x <= 0.0"}], "gravity": {}, "damping": PAPER_DAMPING.copy(),
            "output": {"every": 0.002, "contour": False}}


def limit_of(scene, overrides=None):
    b = build_model(scene, overrides)
    return b.integrator.stable_dt(b.model.passive_control())[0]


def check_written(res, tmp: Path, duration: float, every: float):
    """summary.json and history.npz agree with the Result; every frame finite; no frame lost."""
    s = read_summary(tmp)
    assert s["status"] == res.status
    json.dumps(s)  # serialisable
    h = read_history(tmp)
    pos = np.asarray(h["positions"])
    t = np.asarray(h["time"])
    assert pos.ndim == 3 and pos.shape[0] == len(t) >= 1
    assert np.isfinite(pos).all(), "a frame with non-finite positions was written"
    assert np.isfinite(t).all() and np.all(np.diff(t) > 0)
    mem = np.asarray(res.history["positions"])
    assert mem.shape == pos.shape and np.allclose(mem, pos)
    if res.status == "ok":
        # every frame: the initial one, one per `every` and the final one
        expected = int(np.floor(duration / every + 1e-9)) + 1
        assert len(t) in (expected, expected + 1), (len(t), expected)
        assert t[-1] == pytest.approx(duration, rel=1e-9, abs=1e-12)
        assert s["simulated_time"] == pytest.approx(duration, rel=1e-9, abs=1e-12)
    return s, h


def assert_clean_outcome(res, tmp, duration, every):
    """ok and finite, or a named stop with step/time in the message; the files readable either way."""
    s, h = check_written(res, tmp, duration, every)
    if res.status == "ok":
        assert np.isfinite(res.state.x).all()
        assert np.isfinite(res.summary["max_displacement_m"])
    else:
        assert res.status in BAD_STATUS, res.status
        assert res.message
        assert "step" in res.message and ("t =" in res.message or "time" in res.message), res.message
    return s, h


def run(scene, tmp, duration, overrides=None):
    t0 = time.perf_counter()
    res = run_scene(scene, output=tmp, duration=duration, overrides=overrides, write=True)
    assert time.perf_counter() - t0 < 60, "run took too long (hang?)"
    return res


# --------------------------------------------------------------------------- stiffness ratio
@pytest.mark.parametrize("formulation", ["fbar", "reduced"])
def test_nearly_incompressible_K_over_mu_1e4_runs_at_small_auto_step(tmp_path, formulation):
    c10 = 1037.0
    sc = box(bulk_modulus=2.0e4 * c10)           # K / mu = 2e4 c10 / (2 c10) = 1e4
    sc["mesh"]["formulation"] = formulation
    soft = limit_of(box())
    lim = limit_of(sc)
    assert lim < soft / 20, (lim, soft)          # the bulk wave sets the step: ~sqrt(1e4 / 14) smaller
    duration = 8 * 0.9 * lim
    sc["output"]["every"] = duration / 2
    res = run(sc, tmp_path, duration)
    assert res.status == "ok", res.message
    assert res.summary["steps"] >= 8
    assert res.summary["dt"] == pytest.approx(0.9 * lim, rel=1e-6)
    assert_clean_outcome(res, tmp_path, duration, duration / 2)


# --------------------------------------------------------------------------- step at the limit
def test_dt_at_0p99_of_the_limit_runs(tmp_path):
    # the element bound, named: its limit does not move as the box sags, where a fixed dt at 0.99 of
    # stable_step = "gershgorin_current"'s initial limit is refused once the strain lowers it
    sc = box()
    sc["time"] = {"stable_step": "element"}
    lim = limit_of(sc)
    sc["time"]["dt"] = 0.99 * lim
    duration = 300 * 0.99 * lim
    sc["output"]["every"] = duration / 5
    res = run(sc, tmp_path, duration)
    assert res.status == "ok", res.message
    assert res.summary["steps"] >= 300
    s, h = assert_clean_outcome(res, tmp_path, duration, duration / 5)
    # stable: displacement stays at the scale of the static sag (mm), far from a blow-up
    assert res.summary["max_displacement_m"] < 5e-3


def test_dt_at_1p01_of_the_limit_is_refused_naming_the_limit(tmp_path):
    sc = box()
    lim = limit_of(sc)
    sc["time"] = {"dt": 1.01 * lim}
    b = build_model(sc)
    with pytest.raises(SimulationError) as ei:
        Simulation(b.model, b.integrator, b.settings, duration=0.01)
    msg = str(ei.value)
    assert f"{lim:.4g}" in msg and "stability limit" in msg and "element" in msg
    assert ei.value.status == "error"
    # through run_scene: a Result with the same message and a readable summary, no frame lost
    res = run(sc, tmp_path, 0.01)
    assert res.status == "error" and f"{lim:.4g}" in res.message
    s = read_summary(tmp_path)
    assert s["status"] == "error" and f"{lim:.4g}" in s["message"]
    # allow_unstable accepts it (the user's explicit choice)
    sc["time"]["allow_unstable"] = True
    b = build_model(sc)
    Simulation(b.model, b.integrator, b.settings, duration=0.001)


# --------------------------------------------------------------------------- muscles
def tongue_activation_all(excitation=1.0):
    return {"scene": {"name": "all_active"}, "mesh": {"source": "builtin:tongue", "resolution": "coarse"},
            "gravity": {}, "damping": PAPER_DAMPING.copy(), "hyoid": {},
            "muscles": {"model": "activation", "excitation": {g: excitation for g in GROUPS}},
            "output": {"every": 0.005, "contour": False}}


def test_full_activation_of_every_muscle_at_once(tmp_path):
    sc = tongue_activation_all(1.0)
    b = build_model(sc)
    groups = {mu.group for mu in b.model.muscles}
    assert groups == set(GROUPS)
    duration = 0.02
    res = run(sc, tmp_path, duration)
    s, h = assert_clean_outcome(res, tmp_path, duration, 0.005)
    if res.status == "ok":
        # stiffening shrinks the automatic step (re-estimated): it must be below the passive one
        assert res.summary["dt_min"] < 0.9 * limit_of({k: v for k, v in sc.items() if k != "muscles"})
        F = np.asarray(res.history["muscle_force"])
        assert np.isfinite(F).all() and F.max() > 0


@pytest.mark.parametrize("c", [112.0])
def test_lambda_gain_c_112(tmp_path, c):
    duration = 0.03
    res = run(FIG2_C112, tmp_path, duration, [f"muscles.c={c}", "mesh.resolution=coarse", "output.contour=false"])
    assert res.status == "ok", res.message
    assert_clean_outcome(res, tmp_path, duration, 0.01)
    F = np.asarray(res.history["muscle_force"])
    assert np.isfinite(F).all()


@pytest.mark.parametrize("delay", [0.0, 0.05])
def test_feedback_delay_extremes(tmp_path, delay):
    """Delays 0 and 50 ms run at the automatic step (the undelayed reflex's spring and unfiltered
    damper are in the stable-step bound)."""
    duration = 0.03
    res = run(FIG5, tmp_path, duration, [f"muscles.delay={delay}", "mesh.resolution=coarse", "output.contour=false"])
    assert res.status == "ok", res.message
    s, h = assert_clean_outcome(res, tmp_path, duration, 0.01)
    assert np.isfinite(np.asarray(h["muscle_force"])).all()


def _force_oscillation_rms(res, t_from):
    """RMS [N] of the summed muscle force about a quadratic trend after t_from [s]."""
    t = np.asarray(res.history["time"], float)
    f = np.asarray(res.history["muscle_force"], float).sum(1)
    sel = t >= t_from
    r = f[sel] - np.polyval(np.polyfit(t[sel], f[sel], 2), t[sel])
    return float(np.sqrt(np.mean(r ** 2)))


def test_zero_delay_runs_at_the_automatic_step_and_oscillates_less_than_10_ms():
    """Physically no delay is the most stable reflex: with the Figure 5 commands applied as a step
    (the hardest start), delay = 0 runs at the automatic explicit step and its muscle-force
    oscillation after 20 ms is no larger than with a 10 ms delay (measured: ~4e-4 vs ~2.5e-2 N on
    the coarse tongue). Before the undelayed damper was bounded as unfiltered, delay = 0 stopped
    'unstable' after ~50 steps (a period-2 oscillation of the explicit damper)."""
    ov = ["mesh.resolution=coarse", "muscles.shift_duration=0.0", "output.every=0.001", "output.contour=false"]
    rms = {}
    for d in (0.0, 0.01):
        res = run_scene(FIG5, duration=0.05, overrides=ov + [f"muscles.delay={d}"], write=False)
        assert res.status == "ok", (d, res.message)
        rms[d] = _force_oscillation_rms(res, 0.02)
    assert rms[0.0] <= rms[0.01], rms


# --------------------------------------------------------------------------- gravity
@pytest.mark.parametrize("head", ["supine", "head_down"])
def test_head_orientations(tmp_path, head):
    duration = 0.03
    res = run(FIG5, tmp_path, duration, [f"gravity.head={head!r}", "mesh.resolution=coarse", "output.contour=false"])
    assert res.status == "ok", res.message
    s, h = assert_clean_outcome(res, tmp_path, duration, 0.01)
    g = np.asarray(res.model.gravity)
    expect = {"supine": [9.81, 0, 0], "head_down": [0, 0, 9.81]}[head]
    assert np.allclose(g, expect, atol=1e-9)
    # relative to the upright run (same muscle commands), the tongue moves towards the new gravity
    up = run_scene(FIG5, duration=duration, overrides=["mesh.resolution=coarse"], write=False)
    free = ~res.model.fixed
    du = (res.state.x - up.state.x)[free].mean(0)
    g_up = np.asarray(up.model.gravity)
    assert du @ (g - g_up) > 0, du


def test_five_g_gravity(tmp_path):
    sc = {"scene": {"name": "5g"}, "mesh": {"source": "builtin:tongue", "resolution": "coarse"},
          "gravity": {"acceleration": 49.05}, "damping": PAPER_DAMPING.copy(), "output": {"every": 0.01, "contour": False}}
    duration = 0.04
    res = run(sc, tmp_path, duration)
    assert res.status == "ok", res.message
    assert_clean_outcome(res, tmp_path, duration, 0.01)
    res1 = run_scene(dict(sc, gravity={"acceleration": 9.81}), duration=duration, write=False)
    d5 = np.linalg.norm(res.state.x - res.model.X, axis=1).max()
    d1 = np.linalg.norm(res1.state.x - res1.model.X, axis=1).max()
    assert 3.0 < d5 / d1 < 6.0, (d5, d1)  # early-time response ~ proportional to the load


# --------------------------------------------------------------------------- contact
def test_contact_with_initial_penetration_pushes_out(tmp_path):
    sc = box(divisions=(4, 2, 2), size=(0.02, 0.01, 0.01))
    del sc["fixed"]
    sc["mesh"]["origin"] = [0.0, 0.0, -0.001]    # bottom face 1 mm into the floor z = 0
    sc["contact"] = {"pairs": ["floor"], "surfaces": {"floor": {"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 1]}},
                     "ftoln": 2e-4}
    sc["damping"] = {"alpha": 40.0, "beta": 0.0}
    duration = 0.3
    sc["output"]["every"] = 0.02
    res = run(sc, tmp_path, duration)
    assert_clean_outcome(res, tmp_path, duration, 0.02)
    assert res.status == "ok", res.message
    zmin0 = res.model.X[:, 2].min()
    zmin = res.state.x[:, 2].min()
    assert zmin0 == pytest.approx(-0.001)
    assert zmin > -0.3e-3, zmin                   # pushed out to about the allowed penetration (0.2 mm)
    # no explosive ejection: the box is not thrown off the floor, the floor carries its weight
    assert res.state.x[:, 2].min() < 1e-3
    assert np.abs(res.state.v).max() < 1.0
    weight = res.model.total_mass() * 9.81
    assert res.history["contact_force_floor"][-1] == pytest.approx(weight, rel=0.3)


# --------------------------------------------------------------------------- degenerate elements
def test_icp_mesh_near_degenerate_elements_paper_parameters(tmp_path, icp_dir):
    b = build_model(FIG5, [f"mesh.source='icp:{icp_dir}'"])
    J = min(blk.jacobians(b.model.X).min() for blk in b.model.blocks)
    assert J > 0
    lim = b.integrator.stable_dt(b.model.passive_control())[0]
    duration = 12 * 0.9 * lim
    res = run(FIG5, tmp_path, duration, [f"mesh.source='icp:{icp_dir}'", f"output.every={duration / 3!r}",
                                         "output.contour=false"])
    s, h = assert_clean_outcome(res, tmp_path, duration, duration / 3)
    assert res.status == "ok", res.message
    assert res.summary["steps"] >= 10


# --------------------------------------------------------------------------- no damping
def test_zero_damping_conserves_energy(tmp_path):
    sc = {"scene": {"name": "undamped"}, "mesh": {"source": "builtin:tongue", "resolution": "coarse"},
          "gravity": {}, "damping": {"alpha": 0.0, "beta": 0.0}, "output": {"every": 0.005, "contour": False}}
    duration = 0.04
    res = run(sc, tmp_path, duration)
    assert res.status == "ok", res.message
    s, h = assert_clean_outcome(res, tmp_path, duration, 0.005)
    tot = np.asarray(res.history["energy_total"])
    ke = np.asarray(res.history["energy_kinetic"])
    assert np.isfinite(tot).all() and ke.max() > 0
    V = np.asarray(res.history["energy_gravity"])
    # energy balance KE + W + V - W_ext stays ~0 relative to the work of gravity (loose; the closed balance is checked below)
    assert np.abs(tot).max() < 0.03 * np.abs(V).max(), (np.abs(tot).max(), np.abs(V).max())


def test_zero_damping_energy_balance_is_closed():
    sc = {"mesh": {"source": "builtin:tongue", "resolution": "coarse"}, "gravity": {}, "damping": {"alpha": 0.0, "beta": 0.0},
          "output": {"every": 0.005}}
    res = run_scene(sc, duration=0.04, write=False)
    tot = np.asarray(res.history["energy_total"])
    V = np.asarray(res.history["energy_gravity"])
    assert np.abs(tot).max() < 2e-3 * np.abs(V).max(), (np.abs(tot).max(), np.abs(V).max())


# --------------------------------------------------------------------------- the stop itself
def test_unstable_step_stops_with_step_time_and_finite_frames(tmp_path):
    """allow_unstable at 3 x the limit: the health checks must stop it, naming step and time."""
    sc = box()
    lim = limit_of(sc)
    sc["time"] = {"dt": 3.0 * lim, "allow_unstable": True, "check_every": 1}
    sc["damping"] = {"alpha": 0.0, "beta": 0.0}
    sc["output"]["every"] = 5 * 3.0 * lim
    duration = 3000 * 3.0 * lim
    res = run(sc, tmp_path, duration)
    assert res.status in ("unstable", "inverted"), (res.status, res.message)
    s, h = check_written(res, tmp_path, duration, sc["output"]["every"])
    assert "step" in res.message and "t =" in res.message
    assert s["simulated_time"] < duration
    b = build_model(sc)
    with pytest.raises(SimulationError) as ei:
        Simulation(b.model, b.integrator, b.settings, duration=duration).run()
    e = ei.value
    assert e.status in ("unstable", "inverted") and e.step is not None and e.step > 0 and e.time > 0
    assert f"step {e.step}" in str(e)
    if e.status == "inverted":
        assert e.element is not None and f"element {e.element}" in str(e)
