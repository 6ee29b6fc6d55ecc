"""Restart files: a run stopped at t1 and resumed from its checkpoint gives the numbers of a run
that was never stopped (issue 19, restart files).

The fig5 scene on the coarse built-in tongue keeps everything a run accumulates: the lambda
model's delay buffer and rate filter, contact multipliers, the rigid hyoid, the integrators'
factorisations, the automatic step's grid (central difference). The comparison is bit for bit:
every array of history.npz and the final state (positions, velocities, accelerations, the hyoid's
pose, energies, step count).
"""
from __future__ import annotations

import copy
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tongue_fem import run_scene
from tongue_fem.checkpoint_file import CHECKPOINT_FILE, read_header
from tongue_fem.output import read_history, read_summary
from tongue_fem.signals import StopRequest

ROOT = Path(__file__).resolve().parents[1]
FIG5 = ROOT / "scenes" / "paper" / "fig5_upright.toml"
COARSE = ['mesh.resolution="coarse"', "output.contour=false"]

# (integrator overrides, duration [s], stop at the first step with t >= t1 [s])
CASES = {
    "central_difference": (['time.integrator="central_difference"'], 0.05, 0.0213),   # dt auto, on its grid
    # the opt-in Gershgorin stable-step bound (issue 16, round 13): its re-estimates keep no state
    "central_difference_gershgorin": (['time.integrator="central_difference"', 'time.stable_step="gershgorin"'],
                                      0.05, 0.0213),
    # the current-state bound (round 15): its step follows the strain on the 0.9^k grid
    "central_difference_gershgorin_current": (['time.integrator="central_difference"',
                                              'time.stable_step="gershgorin_current"'], 0.05, 0.0213),
    "backward_euler": (['time.integrator="backward_euler"', "time.dt=0.005"], 0.05, 0.021),
    # the static integrator: a sequence of steady-state equilibria under fig5's shifted commands
    # with contact (its kept factorisation is rebuilt from its matrix on resume)
    "static": (['time.integrator="static"', "time.dt=0.0025"], 0.02, 0.009),
}


def _stop_at(t1):
    stop = StopRequest()

    def cb(sim, state):
        if state.t >= t1:
            stop.set(signal.SIGTERM)

    return stop, cb


def _final(res) -> dict:
    s = res.state
    out = {"x": s.x, "v": s.v, "a": s.a, "t": s.t, "step": s.step, "dissipated": s.dissipated,
           "work_external": s.work_external}
    for i, r in enumerate(s.rigid):
        out.update({f"rigid{i}_{k}": getattr(r, k) for k in ("com", "rotation", "velocity", "omega")})
    out["multipliers"] = np.concatenate([p.lam.ravel() for p in s.memory.components["contact"].pairs])
    return out


def assert_same_run(straight_dir, resumed_dir, a, b):
    """history.npz and the final state bit for bit; the summaries' numbers equal."""
    ha, hb = read_history(straight_dir), read_history(resumed_dir)
    assert sorted(ha) == sorted(hb)
    for k in ha:
        if k == "meta":
            assert ha[k]["n_frames"] == hb[k]["n_frames"]
            continue
        np.testing.assert_array_equal(ha[k], hb[k], err_msg=k)
    fa, fb = _final(a), _final(b)
    for k in fa:
        np.testing.assert_array_equal(fa[k], fb[k], err_msg=k)
    sa, sb = read_summary(straight_dir), read_summary(resumed_dir)
    for k in ("steps", "dt", "dt_min", "dt_max", "dt_limit", "simulated_time", "max_displacement_m", "final_displacement_m",
              "energy", "muscles", "contact", "controller"):
        assert sa[k] == sb[k], k


@pytest.mark.parametrize("case", list(CASES))
def test_run_stopped_then_resumed_equals_a_straight_run_bit_for_bit(case, tmp_path):
    extra, duration, t1 = CASES[case]
    ov = COARSE + extra
    straight = run_scene(FIG5, output=tmp_path / "straight", duration=duration, overrides=ov)
    assert straight.status == "ok", straight.message
    assert not (tmp_path / "straight" / CHECKPOINT_FILE).exists()        # a finished run keeps none

    stop, cb = _stop_at(t1)
    out = tmp_path / "stopped"
    first = run_scene(FIG5, output=out, duration=duration, overrides=ov, stop=stop, callbacks=[cb])
    s, h = read_summary(out), read_history(out)
    assert first.status == s["status"] == "terminated"
    assert s["message"].startswith("terminated by SIGTERM at step ") and "--resume" in s["message"]
    assert t1 <= s["simulated_time"] < duration and s["simulated_time"] == h["time"][-1]   # history ends there
    head = read_header(out / CHECKPOINT_FILE)
    assert head["time"] == s["simulated_time"] and head["step"] == s["steps"]
    n_before = int(np.sum(read_history(tmp_path / "straight")["time"] <= s["simulated_time"]))

    second = run_scene(FIG5, output=out, duration=duration, overrides=ov, resume=True)
    assert second.status == "ok", second.message
    assert second.summary["resumed_from"]["step"] == head["step"]
    assert second.simulation.steps_taken == straight.simulation.steps_taken
    assert 0 < head["step"] < straight.state.step and n_before >= 2
    assert_same_run(tmp_path / "straight", out, straight, second)


def test_periodic_checkpoints_resume_a_run_that_died_mid_step(tmp_path):
    """checkpoint_every = 0.01 s; the run dies by an exception at t ~ 0.036 s (no final checkpoint):
    the resume starts from the checkpoint at t >= 0.03 s, drops the frames recorded after it and
    ends as the straight run."""
    ov = COARSE + ['time.integrator="central_difference"', "output.checkpoint_every=0.01", "output.vtu=true"]
    straight = run_scene(FIG5, output=tmp_path / "straight", duration=0.05, overrides=ov)

    def dies(sim, state):
        if state.t > 0.036:
            raise RuntimeError("power cut")

    out = tmp_path / "died"
    first = run_scene(FIG5, output=out, duration=0.05, overrides=ov, callbacks=[dies])
    assert first.status == "error" and "power cut" in first.message
    head = read_header(out / CHECKPOINT_FILE)
    assert 0.03 <= head["time"] < 0.03 + 1.01 * first.summary["dt"]   # the first step at or after 0.03 s
    assert read_summary(out)["checkpoint"]["written"] == 3
    assert not [p for p in os.listdir(out) if p.endswith(".tmp")]
    from tongue_fem.safe_files import file_mode

    assert os.stat(out / CHECKPOINT_FILE).st_mode & 0o777 == file_mode()    # the umask, like every result file
    second = run_scene(FIG5, output=out, duration=0.05, overrides=ov, resume=True)
    assert second.status == "ok", second.message
    assert_same_run(tmp_path / "straight", out, straight, second)
    names = [sorted(p.name for p in (d / "frames").iterdir()) for d in (out, tmp_path / "straight")]
    assert names[0] == names[1]      # the frames the died run wrote after its checkpoint were replaced


def test_sigterm_to_the_cli_then_resume_equals_a_straight_run(tmp_path):
    """The issue's repro with a real SIGTERM: exit 143, status terminated, a checkpoint; the
    resumed run (same command with --resume) ends as an uninterrupted run, bit for bit."""
    out = tmp_path / "run"
    args = ["run", str(FIG5), "--duration", "0.1", "--set", "mesh.resolution=coarse", "--set", "output.contour=false",
            "--set", "output.vtu=true", "-q"]
    proc = subprocess.Popen([sys.executable, "-m", "tongue_fem.cli", *args, "-o", str(out)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 240
        while time.time() < deadline and proc.poll() is None and not (out / "frames" / "frame_00002.vtu").exists():
            time.sleep(0.02)
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, (stdout, stderr)
    s, h = read_summary(out), read_history(out)
    assert s["status"] == "terminated" and "terminated by SIGTERM at step" in s["message"]
    assert 0 < s["simulated_time"] == h["time"][-1] < 0.1
    assert read_header(out / CHECKPOINT_FILE)["step"] == s["steps"]

    from tongue_fem.cli import main
    assert main([*args, "--resume", str(out)]) == 0
    resumed = read_summary(out)
    assert resumed["status"] == "ok" and resumed["resumed_from"]["step"] == s["steps"]
    straight = run_scene(FIG5, output=tmp_path / "straight", duration=0.1,
                         overrides=['mesh.resolution="coarse"', "output.contour=false", "output.vtu=true"])
    assert straight.status == "ok"
    hs, hr = read_history(tmp_path / "straight"), read_history(out)
    for k in hs:
        if k != "meta":
            np.testing.assert_array_equal(hs[k], hr[k], err_msg=k)
    assert read_summary(tmp_path / "straight")["steps"] == resumed["steps"]


# ------------------------------------------------------------------ refusals (a small box: quick)
BOX = {
    "scene": {"name": "box", "duration": 0.01},
    "mesh": {"source": "builtin:box", "size": [0.02, 0.01, 0.01], "divisions": [4, 2, 2]},
    "material": {"model": "neo_hookean", "c10": 2.0e4, "bulk_modulus": 2.0e5},
    "fixed": [{"nodes": "x <= 0.0"}],
    "gravity": {},
    "output": {"every": 0.001, "contour": False},
}


@pytest.fixture
def stopped_box(tmp_path):
    """A box run terminated at t ~ 0.004 s: its folder (with checkpoint.pkl)."""
    stop, cb = _stop_at(0.004)
    out = tmp_path / "box"
    res = run_scene(BOX, output=out, stop=stop, callbacks=[cb])
    assert res.status == "terminated"
    return out


def test_resume_with_another_scene_value_is_refused_naming_the_key_and_both_values(stopped_box):
    from tongue_fem.errors import CheckpointError

    other = copy.deepcopy(BOX)
    other["material"]["c10"] = 3.0e4
    with pytest.raises(CheckpointError) as ei:
        run_scene(other, output=stopped_box, resume=True)
    msg = str(ei.value)
    assert str(stopped_box / CHECKPOINT_FILE) in msg
    assert "[material] c10 = 20000.0 in the checkpoint, 30000.0 now" in msg
    with pytest.raises(CheckpointError, match=r"\[scene\] duration = 0.01 in the checkpoint, 0.02 now"):
        run_scene(BOX, output=stopped_box, resume=True, duration=0.02)
    # what may differ: where and how often checkpoints are written
    res = run_scene(BOX, output=stopped_box, resume=True, overrides={"output.checkpoint_every": 0.002})
    assert res.status == "ok", res.message


def test_resume_from_a_different_model_is_refused(stopped_box, monkeypatch):
    from tongue_fem import checkpoint
    from tongue_fem.errors import CheckpointError

    monkeypatch.setattr(checkpoint, "model_fingerprint", lambda model: "another mesh file")
    with pytest.raises(CheckpointError, match="the model built now differs"):
        run_scene(BOX, output=stopped_box, resume=True)


def _toml(d) -> str:
    lines = []
    for sec, tab in d.items():
        if isinstance(tab, list):
            for it in tab:
                lines.append(f"[[{sec}]]")
                lines += [f"{k} = {json.dumps(v)}" for k, v in it.items()]
            continue
        lines.append(f"[{sec}]")
        lines += [f"{k} = {json.dumps(v)}" for k, v in tab.items()]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("damage", ["truncated", "flipped_byte", "not_ours", "other_format"])
def test_damaged_or_foreign_checkpoint_exits_2_naming_the_file_and_is_never_unpickled(damage, tmp_path, capsys):
    out = tmp_path / "box"
    scene = tmp_path / "box.toml"
    scene.write_text(_toml(BOX))
    stop, cb = _stop_at(0.004)
    assert run_scene(scene, output=out, stop=stop, callbacks=[cb]).status == "terminated"
    path = out / CHECKPOINT_FILE
    blob = path.read_bytes()
    canary = tmp_path / "unpickled"
    if damage == "truncated":
        path.write_bytes(blob[: len(blob) - 1000])
        want = "is truncated"
    elif damage == "flipped_byte":
        path.write_bytes(blob[:-50] + bytes([blob[-50] ^ 0xFF]) + blob[-49:])
        want = "is damaged"
    elif damage == "not_ours":  # a pickle that would create the canary file if it were loaded
        import pickle

        class Evil:
            def __reduce__(self):
                return (Path.touch, (canary,))

        path.write_bytes(pickle.dumps(Evil()))
        want = "is not a tongue_fem checkpoint"
    else:
        head = blob.split(b"\n", 2)
        path.write_bytes(head[0] + b"\n" + head[1].replace(b'"format":1', b'"format":99') + b"\n" + head[2])
        want = "format version 99"
    from tongue_fem.cli import main

    capsys.readouterr()
    assert main(["run", str(scene), "--resume", str(out), "-q"]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and want in err, err
    assert len(err.strip().splitlines()) == 1
    assert not canary.exists()
    assert read_summary(out)["status"] == "terminated"       # the stopped run's record is untouched


def test_resume_refuses_a_finished_run_and_a_folder_without_checkpoint(tmp_path):
    from tongue_fem.errors import CheckpointError

    done = tmp_path / "done"
    assert run_scene(BOX, output=done).status == "ok"
    with pytest.raises(CheckpointError, match=f"the run in {done} finished .*nothing to resume"):
        run_scene(BOX, output=done, resume=True)
    with pytest.raises(CheckpointError, match=f"{tmp_path / 'empty' / CHECKPOINT_FILE} does not exist"):
        run_scene(BOX, output=tmp_path / "empty", resume=True)


def test_a_stopped_run_folder_is_refused_without_resume_or_overwrite(stopped_box):
    from tongue_fem.errors import OutputDirError

    with pytest.raises(OutputDirError, match="already holds a run's results"):
        run_scene(BOX, output=stopped_box)
    with pytest.raises(OutputDirError, match="give one of them"):
        run_scene(BOX, output=stopped_box, overwrite=True, resume=True)
    res = run_scene(BOX, output=stopped_box, overwrite=True)     # --overwrite deletes the checkpoint too
    assert res.status == "ok" and not (stopped_box / CHECKPOINT_FILE).exists()
    assert "resumed_from" not in read_summary(stopped_box)


def test_stale_checkpoint_temporaries_are_cleaned(stopped_box):
    junk = stopped_box / ".checkpoint.pkl.abc123.tmp"
    junk.write_bytes(b"half a checkpoint")
    assert run_scene(BOX, output=stopped_box, resume=True).status == "ok"
    assert not junk.exists()


# what a Simulation holds that is not a loop counter: fixed for the run (settings, model, hooks)
# or the run's state and control (kept by the checkpoint themselves)
NOT_COUNTERS = {"settings", "model", "integrator", "duration", "safety", "allow_unstable", "output_every",
                "check_every", "keep_positions", "writer", "callbacks", "stop", "step_end", "stopping", "stopped",
                "stopped_by_callback", "state", "control", "resumed"}


def test_every_counter_of_the_time_loop_is_checkpointed():
    """A new attribute of the time loop must be declared a LOOP_COUNTER (kept by checkpoints) or
    fixed for the run here; else a resumed run could silently start it afresh."""
    from tongue_fem.build import build_model
    from tongue_fem.simulation import Simulation

    b = build_model(BOX)
    sim = Simulation(b.model, b.integrator, b.settings, duration=0.002).run()
    unknown = set(vars(sim)) - set(Simulation.LOOP_COUNTERS) - NOT_COUNTERS
    assert not unknown, f"Simulation attributes neither in LOOP_COUNTERS nor fixed for the run: {sorted(unknown)}"
    assert set(Simulation.LOOP_COUNTERS) <= set(vars(sim))


def test_kill_9_loses_at_most_checkpoint_every_and_the_resume_ends_as_a_straight_run(tmp_path):
    """kill -9 leaves summary.json 'running'; the resume starts from the last periodic checkpoint."""
    cantilever = ROOT / "scenes" / "box_cantilever.toml"
    ov = ["output.checkpoint_every=0.004", "output.vtu=true", "output.contour=false"]
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "tongue_fem.cli", "run", str(cantilever), "-o", str(out), "--duration", "0.1", "-q"]
    proc = subprocess.Popen(cmd + [a for o in ov for a in ("--set", o)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    try:
        deadline = time.time() + 240
        while time.time() < deadline and proc.poll() is None and not (out / "frames" / "frame_00003.vtu").exists():
            time.sleep(0.01)
        assert proc.poll() is None, proc.communicate()
        proc.kill()
        proc.wait(60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert read_summary(out)["status"] == "running"
    t_ckpt = read_header(out / CHECKPOINT_FILE)["time"]
    assert 0.004 <= t_ckpt < 0.1
    res = run_scene(cantilever, output=out, duration=0.1, overrides=ov, resume=True)
    assert res.status == "ok" and res.summary["resumed_from"]["time"] == t_ckpt
    straight = run_scene(cantilever, output=tmp_path / "straight", duration=0.1, overrides=ov)
    hs, hr = read_history(tmp_path / "straight"), read_history(out)
    for k in hs:
        if k != "meta":
            np.testing.assert_array_equal(hs[k], hr[k], err_msg=k)
    np.testing.assert_array_equal(straight.state.v, res.state.v)


def test_a_checkpoint_the_disk_cannot_hold(tmp_path, monkeypatch):
    """At a stop: the run still ends 'terminated' and says the checkpoint is missing; a periodic
    one: the run stops with status error naming checkpoint.pkl (like any result file)."""
    import errno

    from tongue_fem import checkpoint
    from tongue_fem.safe_files import write_error

    def full(path, *a, **k):
        raise write_error(path, OSError(errno.ENOSPC, "no space"))

    monkeypatch.setattr(checkpoint, "write_checkpoint", full)
    stop, cb = _stop_at(0.004)
    res = run_scene(BOX, output=tmp_path / "a", stop=stop, callbacks=[cb])
    assert res.status == "terminated"
    assert (f"the checkpoint could not be written (cannot write {tmp_path / 'a' / CHECKPOINT_FILE}: no space left "
            "on device)") in res.message
    res = run_scene(BOX, output=tmp_path / "b", overrides={"output.checkpoint_every": 0.002})
    assert res.status == "error"
    assert res.message == f"cannot write {tmp_path / 'b' / CHECKPOINT_FILE}: no space left on device"
    assert read_summary(tmp_path / "b")["status"] == "error"


def test_a_scene_whose_text_changed_but_not_its_keys_resumes_with_a_warning(tmp_path):
    scene = tmp_path / "box.toml"
    scene.write_text(_toml(BOX))
    stop, cb = _stop_at(0.004)
    assert run_scene(scene, output=tmp_path / "o", stop=stop, callbacks=[cb]).status == "terminated"
    scene.write_text("# a comment added after the stop\n" + _toml(BOX))
    res = run_scene(scene, output=tmp_path / "o", resume=True)
    assert res.status == "ok"
    assert any("every scene key has its checkpointed value" in w for w in read_summary(tmp_path / "o")["warnings"])


def test_counters_of_a_checkpoint_without_dt_max_resume_with_the_largest_step_they_imply():
    """A checkpoint written before the loop counted its largest step (dt_max) resumes: dt_max is
    taken as the larger of its last and first steps, the most those counters tell."""
    from tongue_fem.build import build_model
    from tongue_fem.simulation import Simulation

    b = build_model(BOX)
    sim = Simulation(b.model, b.integrator, b.settings, duration=0.002)
    sim.run()
    counters = {k: v for k, v in sim.loop_counters().items() if k != "dt_max"}
    resumed = Simulation(b.model, b.integrator, b.settings, state=sim.state, control=sim.control, counters=counters)
    assert resumed.dt_max == max(sim.dt, sim.dt_initial) == sim.dt_max
