"""Sweeps on dask.distributed: a 2 x 2 grid on a LocalCluster of 2 worker processes with an ok, an
unstable and bad-input points; results bit-identical to sequential runs; resume; --zip; Ctrl-C
leaves a valid partial table; a worker crash is a row; single-threaded workers; CLI exit codes.

One LocalCluster (2 processes) serves the whole module; the scene is a 2-cell box run for 20 ms.
"""
from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tongue_fem import run_scene
from tongue_fem.sweep import run_sweep
from tongue_fem.sweep.engine import local_cluster, map_points
from tongue_fem.sweep.point import PointTask, run_point

ROOT = Path(__file__).resolve().parents[1]

BOX = """\
[scene]
name = "sweep_box"
duration = 0.02

[mesh]
source = "builtin:box"
size = [0.02, 0.01, 0.01]
divisions = [2, 1, 1]
origin = [0.0, -0.005, 0.0]   # the midsagittal plane y = 0 cuts the box: a contour to measure

[material]
model = "neo_hookean"
c10 = 2.0e4
bulk_modulus = 2.0e5
density = 1000.0

[[fixed]]
nodes = "x <= 0.0"

[gravity]
head = "upright"

[damping]
alpha = 50.0

[time]
allow_unstable = true

[output]
every = 0.002
contour = false
"""
# time.dt = 0.0015 s is ~3x the stable step (~4.6e-4 s): that point blows up within ~10 steps;
# material.c10 = -1 is invalid: those points are bad input
GRID = {"time.dt": ["auto", 0.0015], "material.c10": [2.0e4, -1]}
EXPECTED = ["ok", "bad_input", "unstable", "bad_input"]


@pytest.fixture(scope="module")
def cluster():
    c = local_cluster(2)
    yield c
    c.close()


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    p = tmp_path_factory.mktemp("scene") / "box.toml"
    p.write_text(BOX)
    return p


@pytest.fixture(scope="module")
def sweep(cluster, scene, tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    table = run_sweep(scene, grid=GRID, scheduler=cluster.scheduler_address, output=out)
    return table, out


def test_two_by_two_grid_runs_every_point_and_a_bad_point_is_a_row(sweep):
    table, out = sweep
    assert [r["status"] for r in table.rows] == EXPECTED
    assert [(r["time.dt"], r["material.c10"]) for r in table.rows] == [
        ("auto", 2.0e4), ("auto", -1), (0.0015, 2.0e4), (0.0015, -1)]
    bad = table.rows[1]
    assert "c10" in bad["message"] and "-1" in bad["message"]
    assert "unstable" == table.rows[2]["status"] and "step" in table.rows[2]["message"]
    ok = table.rows[0]
    assert 0 < ok["final_displacement_m"] <= ok["max_displacement_m"] < 1e-2
    assert ok["centroid_dz_m"] < 0                      # sags under gravity (head upright: -z)
    assert 0 < ok["contour_distance_mean_m"] <= ok["contour_distance_max_m"] <= ok["max_displacement_m"] * 1.0001
    for r in table.rows[1:]:
        assert r["max_displacement_m"] is None          # no final state to measure
    pids = {json.loads((out / "runs" / str(i) / "point.json").read_text())["worker_pid"] for i in range(4)}
    assert os.getpid() not in pids                      # ran in the worker processes
    for i in (0, 2):
        assert (out / "runs" / str(i) / "summary.json").is_file() and (out / "runs" / str(i) / "history.npz").is_file()


def test_a_point_is_bit_identical_to_the_same_run_made_alone(sweep, scene, tmp_path):
    _, out = sweep
    rec = json.loads((out / "runs" / "0" / "point.json").read_text())
    alone = run_scene(scene, output=tmp_path / "alone", overrides=rec["overrides"])
    assert alone.status == "ok"
    with np.load(out / "runs" / "0" / "history.npz") as a, np.load(tmp_path / "alone" / "history.npz") as b:
        assert set(a.files) == set(b.files)
        for k in a.files:
            if k != "meta":
                np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    s = json.loads((out / "runs" / "0" / "summary.json").read_text())
    assert s["max_displacement_m"] == alone.summary["max_displacement_m"]
    assert s["steps"] == alone.summary["steps"]


def test_rerun_resumes_without_running_the_ok_points_again(sweep, cluster, scene, tmp_path):
    table, out = sweep
    ok_summary = out / "runs" / "0" / "summary.json"
    before = ok_summary.stat().st_mtime_ns
    again = run_sweep(scene, grid=GRID, scheduler=cluster.scheduler_address, output=out)
    assert [r["status"] for r in again.rows] == EXPECTED
    assert [r["reused"] for r in again.rows] == [True, False, False, False]   # failed points are retried
    assert ok_summary.stat().st_mtime_ns == before
    assert again.rows[0]["centroid_dz_m"] == table.rows[0]["centroid_dz_m"]
    # another value of a --set key is another run: not reused (in a copy, the folder stays for the others)
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    other = run_sweep(scene, grid={"time.dt": ["auto"]}, scheduler=cluster.scheduler_address, output=copy,
                      overrides=["material.c10=2.0e4", "scene.duration=0.01"])
    assert other.rows[0]["status"] == "ok" and other.rows[0]["reused"] is False
    assert json.loads((copy / "runs" / "0" / "summary.json").read_text())["simulated_time"] == pytest.approx(0.01)


def test_zip_pairs_the_lists(cluster, scene, tmp_path):
    t = run_sweep(scene, grid={"material.c10": [2.0e4, 4.0e4], "damping.alpha": [50.0, 80.0]}, zip=True,
                  scheduler=cluster.scheduler_address, output=tmp_path)
    assert [(r["material.c10"], r["damping.alpha"], r["status"]) for r in t.rows] == [
        (2.0e4, 50.0, "ok"), (4.0e4, 80.0, "ok")]
    assert t.rows[1]["centroid_dz_m"] != t.rows[0]["centroid_dz_m"]   # other inputs, other numbers


def test_table_files_hold_the_columns_with_their_units(sweep):
    table, out = sweep
    d = json.loads((out / "sweep.json").read_text())
    assert d["columns"][:3] == ["index", "time.dt", "material.c10"]
    for c in ("status", "message", "wall_s", "reused", "max_displacement_m", "final_displacement_m", "centroid_dx_m",
              "centroid_dz_m", "contour_distance_mean_m", "contour_distance_max_m"):
        assert c in d["columns"]
    assert d["units"]["time.dt"] == "s" and d["units"]["material.c10"] == "Pa" and d["units"]["wall_s"] == "s"
    assert all(d["units"][c] == "m" for c in d["columns"] if c.endswith("_m"))
    assert d["counts"] == {"ok": 1, "bad_input": 2, "unstable": 1}
    rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert [r["status"] for r in rows] == EXPECTED and list(rows[0]) == d["columns"]
    assert float(rows[0]["centroid_dz_m"]) == table.rows[0]["centroid_dz_m"]  # repr: no digits lost


def test_ctrl_c_leaves_a_valid_partial_table_and_the_rerun_finishes(cluster, scene, tmp_path):
    grid = {"material.c10": [2.0e4, 3.0e4, 4.0e4, 5.0e4]}
    seen = []

    def interrupt_after_first(done, total, row):
        seen.append(row)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(scene, grid=grid, scheduler=cluster.scheduler_address, output=tmp_path, progress=interrupt_after_first)
    d = json.loads((tmp_path / "sweep.json").read_text())
    rows = list(csv.DictReader((tmp_path / "sweep.csv").open()))
    statuses = [r["status"] for r in d["rows"]]
    assert len(rows) == len(d["rows"]) == 4 and [r["status"] for r in rows] == statuses
    assert statuses.count("ok") >= 1 and set(statuses) <= {"ok", "pending"}
    done = [i for i, s in enumerate(statuses) if s == "ok"]
    again = run_sweep(scene, grid=grid, scheduler=cluster.scheduler_address, output=tmp_path)
    assert [r["status"] for r in again.rows] == ["ok"] * 4
    assert all(again.rows[i]["reused"] for i in done)


def test_a_worker_that_dies_is_a_crashed_row_and_the_others_complete(cluster, scene, tmp_path):
    from distributed import Client

    def crash_on_one(task):
        if task.index == 1:
            os._exit(13)            # a segfault or an out-of-memory kill, as the scheduler sees it
        from tongue_fem.sweep.point import run_point as run

        return run(task)

    text = scene.read_text()
    import hashlib

    sha = hashlib.sha256(text.encode()).hexdigest()
    tasks = [PointTask(i, str(scene), sha, (f"material.c10={c}",), str(tmp_path / str(i)))
             for i, c in enumerate([2.0e4, 3.0e4, 4.0e4])]
    got = {}
    with Client(cluster, set_as_default=False) as client:
        map_points(client, crash_on_one, tasks, lambda t, rec: got.__setitem__(t.index, rec))
        client.wait_for_workers(2, timeout=60)   # the nanny restarts the dead worker
    assert got[1]["status"] == "crashed" and "died" in got[1]["message"]
    assert got[0]["status"] == got[2]["status"] == "ok"


def test_workers_run_numba_single_threaded(cluster):
    from distributed import Client

    def threads():
        import numba

        return os.environ.get("NUMBA_NUM_THREADS"), os.environ.get("OMP_NUM_THREADS"), numba.config.NUMBA_NUM_THREADS

    with Client(cluster, set_as_default=False) as client:
        res = client.run(threads)
    assert len(res) == 2 and set(res.values()) == {("1", "1", 1)}


def test_point_runner_sorts_failures_into_statuses(scene, tmp_path):
    import hashlib

    sha = hashlib.sha256(scene.read_text().encode()).hexdigest()
    rec = run_point(PointTask(0, str(scene), sha, ("mesh.source='missing.vtu'",), str(tmp_path / "0")))
    assert rec["status"] == "bad_input" and "missing.vtu" in rec["message"]
    rec = run_point(PointTask(1, str(scene), "0" * 64, (), str(tmp_path / "1")))
    assert rec["status"] == "bad_input" and "changed since the sweep started" in rec["message"]


def _sweep_cli(*args, timeout=240, env=None):
    cmd = [sys.executable, "-m", "tongue_fem.cli", "sweep"] + [str(a) for a in args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT,
                          env=dict(os.environ, PYTHONUNBUFFERED="1", **(env or {})))


def test_cli_exit_codes_and_outputs(cluster, scene, tmp_path):
    addr = cluster.scheduler_address
    p = _sweep_cli(scene, "--grid", "time.dt=auto,0.0015", "--grid", "material.c10=2.0e4,-1", "--scheduler", addr,
                   "-o", tmp_path / "a", "--plot", "centroid_dz_m")
    assert p.returncode == 1, p.stderr                   # some points failed, the others completed
    assert "bad_input" in p.stdout and "unstable" in p.stdout and "4/4 points" in p.stderr
    assert (tmp_path / "a" / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    p = _sweep_cli(scene, "--grid", "material.c10=2.0e4,3.0e4", "--workers", "1", "-o", tmp_path / "b", "-q")
    assert p.returncode == 0, p.stderr                   # the default: a LocalCluster of its own
    assert [r["status"] for r in csv.DictReader((tmp_path / "b" / "sweep.csv").open())] == ["ok", "ok"]
    p = _sweep_cli(scene, "--grid", "material.c10=2.0e4,3.0e4", "-o", tmp_path / "b", "-q")
    assert p.returncode == 0 and "2/2" not in p.stderr   # resumed: nothing to run, no cluster
    assert [r["reused"] for r in csv.DictReader((tmp_path / "b" / "sweep.csv").open())] == ["true", "true"]
    for bad, words in ((["--grid", "material.c1O=1,2"], ["material.c1O", "unknown key"]),
                       (["--grid", "material.c10=1,2", "--plot", "centroid"], ["--plot centroid"]),
                       (["--grid", "material.c10=1,2", "--set", "material.c10=3"], ["also set by --set"]),
                       (["--grid", "material.c10=1,2", "--set", "materal.c10=3"], ["materal", "unknown section"])):
        p = _sweep_cli(scene, *bad, "-o", tmp_path / "c")
        assert p.returncode == 2, (bad, p.stderr)
        assert all(w in p.stderr for w in words), p.stderr
        assert "Traceback" not in p.stderr
    # a scheduler nobody runs (a closed loopback port): exit 2 naming it, the pending table written
    p = _sweep_cli(scene, "--grid", "material.c10=2.0e4", "--scheduler", "tcp://127.0.0.1:9", "-o", tmp_path / "d",
                   env={"DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "2s"})
    assert p.returncode == 2 and "tcp://127.0.0.1:9" in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert [r["status"] for r in csv.DictReader((tmp_path / "d" / "sweep.csv").open())] == ["pending"]


def _sigint_as_in_a_terminal():
    """The child's SIGINT as a terminal's foreground job has it (default), also when the tests run
    as a background job, whose children inherit SIGINT ignored (and then rightly ignore Ctrl-C)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _ten_point_sweep_with_a_finished_point(scene, out, start_new_session=False):
    """A `tongue-sim sweep` of 10 one-second points on 2 workers, returned (Popen) once its table
    shows a finished point (or after 120 s, or when it ended)."""
    import time

    cmd = [sys.executable, "-m", "tongue_fem.cli", "sweep", str(scene), "--set", "scene.duration=1.0", "--workers", "2",
           "--grid", "material.c10=" + ",".join(str(2.0e4 + 1e3 * i) for i in range(10)), "-o", str(out)]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                         start_new_session=start_new_session, preexec_fn=_sigint_as_in_a_terminal)
    deadline = time.time() + 120
    while time.time() < deadline and p.poll() is None:
        try:
            if any(r["status"] != "pending" for r in json.loads((out / "sweep.json").read_text())["rows"]):
                break
        except (OSError, ValueError):
            pass
        time.sleep(0.1)
    return p


def test_ctrl_c_in_a_terminal_stops_the_sweep_with_a_valid_table(scene, tmp_path):
    """SIGINT to the whole process group (what a terminal's Ctrl-C does): the local workers ignore
    it, the driver cancels, closes its cluster and exits 130; the table is whole."""
    import signal

    out = tmp_path / "s"
    p = _ten_point_sweep_with_a_finished_point(scene, out, start_new_session=True)
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "Traceback" not in err and "resume" in err
    statuses = [r["status"] for r in csv.DictReader((out / "sweep.csv").open())]
    assert len(statuses) == 10 and "ok" in statuses and "pending" in statuses and set(statuses) <= {"ok", "pending"}


def test_cli_ctrl_c_exit_code_is_130(monkeypatch, scene, tmp_path, capsys):
    import tongue_fem.sweep.run as sweep_run
    from tongue_fem.cli import main

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(sweep_run, "run_sweep", interrupted)
    assert main(["sweep", str(scene), "--grid", "material.c10=1,2", "-o", str(tmp_path), "-q"]) == 130
    assert "resume" in capsys.readouterr().err


def test_sigterm_to_the_driver_stops_the_sweep_with_a_valid_table_and_exit_143(scene, tmp_path):
    """A batch scheduler's SIGTERM takes the Ctrl-C path: points cancelled, cluster closed, the
    table whole, exit 128 + 15."""
    import signal

    out = tmp_path / "t"
    p = _ten_point_sweep_with_a_finished_point(scene, out)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 143, err
    assert "SIGTERM" in err and "resume" in err and "Traceback" not in err
    statuses = [r["status"] for r in csv.DictReader((out / "sweep.csv").open())]
    assert len(statuses) == 10 and "ok" in statuses and set(statuses) <= {"ok", "pending"}
