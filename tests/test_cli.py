"""``tongue-sim run | info | plot`` through subprocesses: files, keys, shapes, units, physics, exit codes."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import tongue_fem
from tongue_fem import build_model, load_scene

ROOT = Path(__file__).resolve().parents[1]
CANTILEVER = ROOT / "scenes" / "box_cantilever.toml"
SUMMARY_KEYS = {"status", "message", "steps", "dt", "dt_min", "dt_max", "simulated_time", "wall_time_s", "n_nodes", "n_elements",
                "mass_kg", "max_displacement_m", "final_displacement_m", "energy", "muscles", "contact", "scene"}


def tongue_sim(*args, console=False, timeout=300):
    cmd = ([shutil.which("tongue-sim")] if console else [sys.executable, "-m", "tongue_fem.cli"]) + [str(a) for a in args]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT, env=env)


@pytest.fixture(scope="module")
def cantilever_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cantilever")
    p = tongue_sim("run", CANTILEVER, "--output", out, "--quiet")
    return p, out


def _expected_tip_deflection(cfg):
    """Euler-Bernoulli q L^4 / (8 E I), the value stated in the scene's comment."""
    L, b, h = cfg["mesh"]["size"]
    mu, K = 2.0 * cfg["material"]["c10"], cfg["material"]["bulk_modulus"]
    E = 9.0 * K * mu / (3.0 * K + mu)
    q = cfg["material"]["density"] * cfg["gravity"]["acceleration"] * b * h
    return q * L**4 / (8.0 * E * b * h**3 / 12.0)


def test_run_writes_summary_history_contour(cantilever_run):
    p, out = cantilever_run
    assert p.returncode == 0, p.stderr
    assert "status        ok" in p.stdout
    for f in ("summary.json", "history.npz", "contour.png"):
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    assert (out / "contour.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    s = json.loads((out / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(s), SUMMARY_KEYS - set(s)
    cfg = load_scene(CANTILEVER)
    assert s["status"] == "ok" and s["message"] == ""
    assert s["n_nodes"] == 17 * 5 * 5
    assert s["n_elements"] == {"hex8": 16 * 4 * 4, "tet4": 0}
    assert s["mass_kg"] == pytest.approx(0.004, rel=1e-9)                   # 4 cm x 1 cm x 1 cm of water
    assert s["simulated_time"] == pytest.approx(cfg["scene"]["duration"])
    # the last step is shortened to land on the duration; the full steps are within [dt_min, dt_max]
    assert (s["steps"] - 1) * s["dt_min"] < s["simulated_time"] <= s["steps"] * s["dt_max"] * (1 + 1e-12)
    assert 0 < s["dt_min"] <= s["dt"] <= s["dt_max"] and s["dt"] <= s["dt_limit"]
    assert s["wall_time_s"] > 0
    assert 0 < s["final_displacement_m"] <= s["max_displacement_m"] < 1e-3   # m: sub-millimetre
    assert {"kinetic", "strain", "gravity"} <= set(s["energy"])
    assert s["energy"]["strain"] > 0 and s["energy"]["gravity"] < 0            # J: hanging under its weight
    assert s["muscles"] == {} and s["contact"] == {}
    assert s["scene"]["mesh"]["divisions"] == [16, 4, 4]
    assert s["scene"]["output"]["directory"] == str(out)


def test_history_shapes_units_and_tip_deflection(cantilever_run):
    p, out = cantilever_run
    s = json.loads((out / "summary.json").read_text())
    cfg = load_scene(CANTILEVER)
    with np.load(out / "history.npz") as h:
        H = {k: h[k] for k in h.files}
    t, P = H["time"], H["positions"]
    n = s["n_nodes"]
    F = int(round(cfg["scene"]["duration"] / cfg["output"]["every"])) + 1
    assert t.shape == (F,) and P.shape == (F, n, 3)
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)
    assert t[-1] == pytest.approx(cfg["scene"]["duration"])
    assert np.allclose(np.diff(t), cfg["output"]["every"], rtol=0.01)
    energies = [k for k in H if k.startswith("energy_")]
    assert {"energy_kinetic", "energy_strain", "energy_total"} <= set(energies)
    for k in energies:
        assert H[k].shape == (F,) and np.all(np.isfinite(H[k])), k
    assert H["muscle_force"].shape == (F, 0) and len(H["muscle_names"]) == 0
    # positions in metres, near the reference box [0, 0.04] x [0, 0.01] x [0, 0.01]
    X = P[0]
    assert np.allclose(X.min(0), [0, 0, 0]) and np.allclose(X.max(0), [0.04, 0.01, 0.01])
    assert np.abs(P - X).max() < 1e-3
    assert np.linalg.norm(P - X, axis=2).max() <= s["max_displacement_m"] * (1 + 1e-12)  # frames are a subset
    assert np.linalg.norm(P[-1] - X, axis=1).max() == pytest.approx(s["final_displacement_m"], rel=1e-9)
    # the balance residual stays small next to the stored energy (0.6 % at the first frame, just after
    # gravity is switched on with alpha damping; 1e-5 at the end)
    assert np.abs(H["energy_total"]).max() < 1e-2 * H["energy_strain"].max()
    assert abs(H["energy_total"][-1]) < 1e-3 * H["energy_strain"][-1]
    # tip deflection vs Euler-Bernoulli from the scene's own parameters (stated in its comment: 0.334 mm)
    tip = np.isclose(X[:, 0], 0.04)
    w = -(P[-1, tip, 2] - X[tip, 2]).mean()
    expected = _expected_tip_deflection(cfg)
    assert expected == pytest.approx(0.334e-3, rel=0.005)
    assert w == pytest.approx(expected, rel=0.05)


def test_console_script_duration_and_set(tmp_path):
    exe = shutil.which("tongue-sim")
    if exe is None:
        pytest.skip("tongue-sim console script not on PATH")
    p = tongue_sim("run", CANTILEVER, "-o", tmp_path, "--duration", "0.02", "--set", "gravity.head=supine", "-q",
                   console=True)
    assert p.returncode == 0, p.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["simulated_time"] == pytest.approx(0.02)
    assert s["scene"]["scene"]["duration"] == 0.02
    assert s["scene"]["gravity"]["head"] == "supine"
    with np.load(tmp_path / "history.npz") as h:
        t, P = h["time"], h["positions"]
    assert t[-1] == pytest.approx(0.02) and len(t) == 3
    # supine: gravity along +x, i.e. along the beam's axis: the free end moves toward +x, hardly in z
    d = P[-1] - P[0]
    tip = np.isclose(P[0][:, 0], 0.04)
    assert d[tip, 0].mean() > 0
    assert np.abs(d[:, 2]).max() < 0.2 * np.abs(d[:, 0]).max()


def test_info_json_matches_python(tmp_path):
    p = tongue_sim("info", CANTILEVER, "--json")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    ref = tongue_fem.info(CANTILEVER)
    built = build_model(CANTILEVER)
    m = built.model
    for k in ("n_nodes", "n_elements", "mass_kg", "stable_dt_s", "volume_m3"):
        assert d[k] == pytest.approx(ref[k], rel=1e-12), k
    assert d["n_nodes"] == m.n_nodes == 425
    assert d["n_elements"] == {"hex8": 256, "tet4": 0}
    assert d["mass_kg"] == pytest.approx(m.total_mass()) == pytest.approx(0.004)
    assert d["volume_m3"] == pytest.approx(4e-6)
    dt, _, _ = built.integrator.stable_dt(m.passive_control())
    assert d["stable_dt_s"] == pytest.approx(dt, rel=1e-9)
    # the stable step is the one a run uses (safety x limit)
    assert d["n_fixed_nodes"] == 25
    assert d["muscles"] == {} and d["contact"] == {}
    assert {"x_min", "x_max"} <= set(d["node_sets"])


def test_info_with_set(tmp_path):
    p = tongue_sim("info", CANTILEVER, "--json", "--set", "mesh.divisions=[4, 2, 2]", "--set", "material.density=500")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["n_nodes"] == 5 * 3 * 3 and d["n_elements"]["hex8"] == 16
    assert d["mass_kg"] == pytest.approx(0.002)


@pytest.mark.parametrize("cmd", ["run", "info"])
def test_bad_scene_exit_2_one_line_naming_key(tmp_path, cmd):
    bad = tmp_path / "bad.toml"
    bad.write_text(CANTILEVER.read_text().replace("bulk_modulus = 2.0e6", "bulk_modulus = -2.0e6"))
    p = tongue_sim(cmd, bad, "-o", tmp_path / "out") if cmd == "run" else tongue_sim(cmd, bad)
    assert p.returncode == 2, (p.stdout, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert "bulk_modulus" in lines[0] and str(bad) in lines[0] and "[material]" in lines[0]
    assert "Traceback" not in p.stderr
    assert not (tmp_path / "out" / "summary.json").exists()


def test_bad_set_and_unknown_key_exit_2(tmp_path):
    p = tongue_sim("run", CANTILEVER, "-o", tmp_path, "--set", "gravity.hed=supine")
    assert p.returncode == 2 and "'hed'" in p.stderr and len(p.stderr.strip().splitlines()) == 1
    p = tongue_sim("run", CANTILEVER, "-o", tmp_path, "--set", "gravityhead")
    assert p.returncode == 2 and "gravityhead" in p.stderr
    p = tongue_sim("run", tmp_path / "missing.toml")
    assert p.returncode == 2 and "missing.toml" in p.stderr


def test_plot_writes_pngs(cantilever_run, tmp_path):
    _, out = cantilever_run
    d = tmp_path / "copy"
    shutil.copytree(out, d)
    for png in d.glob("*.png"):
        png.unlink()
    p = tongue_sim("plot", d)
    assert p.returncode == 0, p.stderr
    pngs = sorted(d.glob("*.png"))
    assert any(x.name == "contour.png" for x in pngs), pngs
    printed = [Path(line) for line in p.stdout.split()]
    assert printed and all(x.is_file() and x.read_bytes()[:4] == b"\x89PNG" for x in printed)
    assert {x.resolve() for x in printed} <= {x.resolve() for x in pngs}


def test_bad_input_below_the_scene_exits_2_naming_the_item(tmp_path):
    # an inconsistently oriented surface file (an OrientationError, one of the InputErrors) is bad
    # input like a bad scene key: exit 2, one line naming the triangle, no traceback
    (tmp_path / "lid.obj").write_text("v 0 0 0.02\nv 0.04 0 0.02\nv 0.04 0.01 0.02\nv 0 0.01 0.02\n"
                                      "f 1 2 3\nf 1 3 4\nf 1 4 3\n")
    scene = tmp_path / "s.toml"
    scene.write_text(CANTILEVER.read_text() + '\n[contact]\npairs = ["lid"]\n\n[contact.surfaces.lid]\n'
                     'type = "mesh"\nfile = "lid.obj"\n')
    p = tongue_sim("info", scene)
    assert p.returncode == 2, (p.stdout, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "triangle" in lines[0] and "lid" in lines[0], p.stderr
    assert "Traceback" not in p.stderr


def test_fast_exit_after_run_writes_what_the_normal_exit_writes(tmp_path):
    """``run`` ends by os._exit after its exit handlers and a flush (tongue_fem.cli.entry): the
    same files, the same numbers and the same printed summary as TONGUE_FEM_FAST_EXIT=0."""
    outs = {}
    for mode in ("1", "0"):
        out = tmp_path / f"fast{mode}"
        env = dict(os.environ, PYTHONUNBUFFERED="0", TONGUE_FEM_FAST_EXIT=mode)  # stdout block-buffered: the flush matters
        cmd = [sys.executable, "-m", "tongue_fem.cli", "run", str(CANTILEVER), "-o", str(out), "--duration", "0.01", "-q"]
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=ROOT, env=env)
        assert p.returncode == 0, p.stderr
        outs[mode] = (p, out)
    (pf, of), (pn, on) = outs["1"], outs["0"]
    def lines(p, out):  # the summary without its wall time and folder
        return [ln.replace(str(out), "OUT") for ln in p.stdout.splitlines() if not ln.startswith("time")]

    assert lines(pf, of) == lines(pn, on) and "status        ok" in pf.stdout
    assert pf.stdout.rstrip().splitlines()[-1].startswith("output")
    sf, sn = (json.loads((d / "summary.json").read_text()) for d in (of, on))
    for s in (sf, sn):  # the timings differ from run to run
        for k in ("wall_time_s", "steps_per_second", "wall_s_per_simulated_s"):
            s.pop(k)
        s["output"].pop("wall_time_s")
    assert json.dumps(sf, sort_keys=True).replace(str(of), "") == json.dumps(sn, sort_keys=True).replace(str(on), "")
    with np.load(of / "history.npz") as hf, np.load(on / "history.npz") as hn:
        assert sorted(hf.files) == sorted(hn.files)
        for k in hf.files:
            assert np.array_equal(hf[k], hn[k]), k


def test_fast_exit_steps_aside_while_another_thread_runs(monkeypatch):
    import threading

    from tongue_fem import cli

    calls = []
    monkeypatch.setattr(cli.os, "_exit", lambda rc: calls.append(rc))
    stop = threading.Event()
    t = threading.Thread(target=stop.wait)
    t.start()
    try:
        cli._fast_exit(0)  # another thread alive: returns, os._exit not called
    finally:
        stop.set()
        t.join()
    assert calls == []



def test_fast_exit_with_a_broken_stream_leaves_the_exit_handlers_to_the_normal_exit(monkeypatch):
    """A stream that cannot be flushed: _fast_exit returns before running the exit handlers (the
    normal exit then runs them, once); a flush failing only after them gives status 120."""
    import atexit

    from tongue_fem import cli

    class Broken:
        def flush(self):
            raise OSError("broken pipe")

    calls, ran = [], []
    monkeypatch.setattr(cli.os, "_exit", lambda rc: calls.append(rc))
    monkeypatch.setattr(atexit, "_run_exitfuncs", lambda: ran.append(1))
    monkeypatch.setattr(cli.sys, "stdout", Broken())
    cli._fast_exit(0)
    assert calls == [] and ran == []
    flushes = []

    class BreaksLater:
        def flush(self):
            flushes.append(1)
            if ran:
                raise OSError("broken pipe")

    monkeypatch.setattr(cli.sys, "stdout", BreaksLater())
    cli._fast_exit(0)
    assert ran == [1] and calls == [120]

def test_summary_prints_the_newton_counters_and_step_cuts_only_when_there_are_some():
    import io

    from tongue_fem.cli import _print_summary

    base = {"status": "ok", "message": "", "n_nodes": 10, "n_elements": {"hex8": 1}, "mass_kg": 0.001,
            "steps": 3, "integrator": "backward_euler", "simulated_time": 0.03, "dt": 0.01, "wall_time_s": 0.1,
            "max_displacement_m": 0.0, "final_displacement_m": 0.0}
    lines = {}
    for cuts in (0, 1, 2):
        out = io.StringIO()
        _print_summary({**base, "newton": {"iterations": 1, "factorizations": 2, "step_cuts": cuts}}, "d", out)
        lines[cuts] = [ln for ln in out.getvalue().splitlines() if ln.startswith("newton")]
    assert lines[0] == ["newton        1 iteration, 2 factorisations"]
    assert lines[1][0].endswith("1 step cut (a failed step taken again as two half steps)")
    assert "2 step cuts" in lines[2][0]
    out = io.StringIO()
    _print_summary({**base, "integrator": "central_difference"}, "d", out)  # explicit: no Newton line
    assert "newton" not in out.getvalue()


def test_summary_names_a_push_from_outside_the_target_and_the_key_that_releases_it():
    import io

    from tongue_fem.cli import _print_summary

    base = {"status": "ok", "message": "", "n_nodes": 10, "n_elements": {"hex8": 1}, "mass_kg": 0.001,
            "steps": 3, "integrator": "central_difference", "simulated_time": 0.03, "dt": 1e-4, "wall_time_s": 0.1,
            "max_displacement_m": 0.0, "final_displacement_m": 0.0}
    text = {}
    for held in (0.0, 0.27):
        out = io.StringIO()
        pair = {"max_penetration_m": 2e-4, "max_force_N": 0.4, "final_held_off_force_N": held}
        _print_summary({**base, "contact": {"soft_palate": pair}}, "d", out)
        text[held] = [ln for ln in out.getvalue().splitlines() if ln.startswith("contact")]
    assert text[0.0] == ["contact       soft_palate: max penetration 0.200 mm, max force 0.4 N"]
    assert text[0.27][0].endswith("; at the end 0.27 N pushes nodes from more than FTOLN outside the target "
                                  "([contact] al_release = true releases them)")


def test_summary_gives_the_range_of_steps_when_the_step_moved():
    import io

    from tongue_fem.cli import _print_summary

    base = {"status": "ok", "message": "", "n_nodes": 10, "n_elements": {"hex8": 1}, "mass_kg": 0.001,
            "steps": 3, "integrator": "central_difference", "simulated_time": 0.03, "wall_time_s": 0.1,
            "dt_limit": 1.18e-4, "max_displacement_m": 0.0, "final_displacement_m": 0.0}
    lines = {}
    for lo, hi in ((9.11e-5, 9.11e-5), (9.11e-5, 2.35e-4)):
        out = io.StringIO()
        _print_summary({**base, "dt": 9.11e-5, "dt_min": lo, "dt_max": hi}, "d", out)
        lines[hi] = [ln for ln in out.getvalue().splitlines() if ln.startswith("time")][0]
    assert "3 steps of 9.11e-05 s (stable limit 0.000118 s), wall" in lines[9.11e-5]
    assert "3 steps of 9.11e-05-0.000235 s (last 9.11e-05 s; stable limit 0.000118 s), wall" in lines[2.35e-4]
