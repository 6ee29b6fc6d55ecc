"""Runs stopped early keep a summary.json with a status and every frame written before, readable.

Signals (SIGINT, SIGTERM, SIGHUP) and the other ways of stopping in a subprocess: tests/test_stop_outcomes.py.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from tongue_fem import info, run_scene

ROOT = Path(__file__).resolve().parents[1]

SMALL_BOX = {
    "scene": {"name": "small_box", "duration": 0.05},
    "mesh": {"source": "builtin:box", "size": [0.02, 0.01, 0.01], "divisions": [4, 2, 2]},
    "material": {"model": "neo_hookean", "c10": 2.0e4, "bulk_modulus": 2.0e5},
    "fixed": [{"nodes": "x <= 0.0"}],
    "gravity": {"head": "upright"},
    "output": {"every": 0.001},
}


def _read(out: Path):
    s = json.loads((out / "summary.json").read_text())
    with np.load(out / "history.npz") as h:
        H = {k: h[k] for k in h.files}
    return s, H


def _check_frames(H, n_nodes):
    t, P = H["time"], H["positions"]
    assert t.ndim == 1 and len(t) >= 2
    assert P.shape == (len(t), n_nodes, 3)
    assert np.all(np.diff(t) > 0)
    for k, v in H.items():
        if k.startswith("energy_"):
            assert v.shape == t.shape, k
    return t, P


def test_callback_exception_gives_status_error(tmp_path):
    t_stop = 0.012

    def boom(sim, state):
        if state.t > t_stop:
            raise RuntimeError("sensor failure")

    res = run_scene(SMALL_BOX, output=tmp_path, callbacks=[boom])
    assert res.status == "error"
    assert "RuntimeError" in res.message and "sensor failure" in res.message
    s, H = _read(tmp_path)
    assert s["status"] == "error" and "sensor failure" in s["message"]
    t, P = _check_frames(H, s["n_nodes"])
    # every frame up to the exception, and none after it
    assert t[-1] <= s["simulated_time"] + 1e-12
    assert t_stop < s["simulated_time"] < t_stop + 0.002
    assert len(t) == pytest.approx(int(t_stop / SMALL_BOX["output"]["every"]) + 1, abs=2)
    # a frame is the first step at or after each multiple of output.every
    lag = t - np.arange(len(t)) * SMALL_BOX["output"]["every"]
    assert np.all(lag >= -1e-12) and np.all(lag < s["dt"] * (1 + 1e-9))
    assert np.all(np.isfinite(P))
    # positions in the file are the ones the run had in memory
    assert np.allclose(P, np.asarray(res.history["positions"])[: len(t)])


def test_callback_returning_false_stops_ok(tmp_path):
    res = run_scene(SMALL_BOX, output=tmp_path, callbacks=[lambda sim, st: st.t < 0.005])
    s, H = _read(tmp_path)
    assert res.status == s["status"] == "ok"
    assert "callback" in s["message"]
    assert 0.005 <= s["simulated_time"] < 0.006
    _check_frames(H, s["n_nodes"])


def test_unstable_step_stops_with_status_unstable(tmp_path):
    # the element bound, named: 1.5x its calibrated limit is past the true one (1.5x a strict
    # bound, such as stable_step = "gershgorin_current", need not be)
    scene = json.loads(json.dumps(SMALL_BOX))
    scene.setdefault("time", {})["stable_step"] = "element"
    limit = info(scene)["stable_dt_s"]
    scene["gravity"]["acceleration"] = 1.0      # a small load: the instability, not the load, ends the run
    scene["time"] = {"dt": 1.5 * limit, "allow_unstable": True, "check_every": 1, "stable_step": "element"}
    res = run_scene(scene, output=tmp_path)
    s, H = _read(tmp_path)
    assert res.status == s["status"] == "unstable", s["message"]
    m = re.search(r"at step (\d+), t = ([0-9.eE+-]+) s", s["message"])
    assert m, s["message"]
    step, t_fail = int(m.group(1)), float(m.group(2))
    assert 0 < step <= s["steps"]
    assert t_fail == pytest.approx(step * 1.5 * limit, rel=1e-6)
    assert t_fail < scene["scene"]["duration"]
    # caught by the energy-growth check, early, before the state overflows
    assert "energy growth" in s["message"] and step < 10
    t, P = _check_frames(H, s["n_nodes"])
    assert t[-1] <= t_fail + 1e-12
    assert np.all(np.isfinite(P))
    for k, v in H.items():
        if k.startswith("energy_"):
            assert np.all(np.isfinite(v)), k


def test_refused_unstable_dt_names_the_limit(tmp_path):
    limit = info(SMALL_BOX)["stable_dt_s"]
    scene = json.loads(json.dumps(SMALL_BOX))
    scene["time"] = {"dt": 1.5 * limit}
    res = run_scene(scene, output=tmp_path)
    assert res.status == "error"
    assert "stability limit" in res.message and f"{limit:.4g}" in res.message and "allow_unstable" in res.message
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["status"] == "error"


def test_inverted_element_stops_with_status_inverted(tmp_path):
    scene = json.loads(json.dumps(SMALL_BOX))
    scene["material"] = {"model": "neo_hookean", "c10": 10.0, "bulk_modulus": 100.0}   # very soft
    scene["load"] = [{"nodes": "x >= 0.02", "total_force": [0.0, 0.0, -50.0]}]         # huge
    scene["scene"]["duration"] = 0.5
    scene["time"] = {"check_every": 1}     # J checked every step (the default, 10, lets the overflow win)
    res = run_scene(scene, output=tmp_path)
    s, H = _read(tmp_path)
    assert res.status == s["status"] == "inverted", s["message"]
    m = re.search(r"inverted element (\d+) \(J = ([-0-9.eE+]+)\) at step (\d+), t = ([0-9.eE+-]+) s", s["message"])
    assert m, s["message"]
    elem = int(m.group(1))
    assert 0 <= elem < s["n_elements"]["hex8"]
    assert float(m.group(2)) <= 0.0
    assert s["simulated_time"] < 0.5
    t, P = _check_frames(H, s["n_nodes"])
    assert np.all(np.isfinite(P))
    assert t[-1] <= float(m.group(4)) + 1e-12
