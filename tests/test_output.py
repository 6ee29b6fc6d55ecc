"""OutputWriter: incremental, crash-safe summary.json / history.npz / VTU frames."""
import json
import os

import meshio
import numpy as np
import pytest

from tongue_fem.mesh import Mesh
from tongue_fem.mesh.generators import box_mesh
from tongue_fem.model import SimulationError
from tongue_fem.output import (HISTORY_FILE, SUMMARY_FILE, OutputWriter, read_history, read_summary,
                               to_jsonable, write_json_atomic)


def small_mesh():
    m = box_mesh((0.04, 0.02, 0.02), (2, 1, 1))
    sets = dict(m.cell_sets)
    sets["tongue"] = {"hex8": np.array([0])}
    return Mesh(m.nodes, m.cells, m.node_sets, sets)


def frame(m, t):
    x = m.nodes + np.array([0.0, 0.0, -0.001]) * t
    series = {"energy_kinetic": 0.5 * t, "energy_strain": np.float32(t ** 2),
              "muscle_force": np.array([t, 2 * t]), "contact_force_hard_palate": 0.1 * t}
    return x, series


def test_frames_keys_shapes_units(tmp_path):
    m = small_mesh()
    tri = np.array([[0, 1, 2]])
    w = OutputWriter(tmp_path / "run", m, every=0.01, vtu=False, scene={"scene": {"name": "t"}},
                     muscle_names=["GGP", "MH"], extra_series=["energy_contact"],
                     surfaces={"hard_palate": (m.nodes[:3], tri)})
    s = read_summary(tmp_path / "run")
    assert s["status"] == "running" and s["scene"] == {"scene": {"name": "t"}}
    assert s["n_nodes"] == m.n_nodes and s["n_elements"] == {"hex8": 2}
    times = [0.0, 0.01, 0.02, 0.03]
    for t in times:
        x, series = frame(m, t)
        w.write_frame(t, x, series)
    out = w.finalize("ok", "done", {"steps": np.int64(30), "dt": np.float64(1e-3)})
    assert out["status"] == "ok"
    h = read_history(tmp_path / "run")
    F, n = len(times), m.n_nodes
    assert h["time"].shape == (F,) and np.allclose(h["time"], times)
    assert h["positions"].shape == (F, n, 3)
    assert np.allclose(h["positions"][-1], m.nodes + [0, 0, -0.00003])
    assert np.allclose(h["reference_positions"], m.nodes)
    assert h["energy_kinetic"].shape == (F,) and np.allclose(h["energy_kinetic"], 0.5 * np.array(times))
    assert np.all(np.isnan(h["energy_contact"]))  # declared, never given
    assert h["muscle_force"].shape == (F, 2) and list(h["muscle_names"]) == ["GGP", "MH"]
    assert h["contact_force_hard_palate"].shape == (F,)
    assert np.array_equal(h["cells_hex8"], m.cells["hex8"])
    assert np.array_equal(h["contour_triangles"], m.boundary_triangles("tongue"))
    assert np.array_equal(h["surface_hard_palate_triangles"], tri)
    assert h["meta"]["units"]["positions"] == "m" and h["meta"]["n_frames"] == F
    s = read_summary(tmp_path / "run")
    assert s["status"] == "ok" and s["message"] == "done" and s["steps"] == 30 and s["dt"] == 1e-3
    assert s["simulated_time"] == pytest.approx(0.03) and s["output"]["n_frames"] == F


def test_due_every():
    m = small_mesh()
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        w = OutputWriter(d, m, every=0.005)
        assert w.due(0.0)
        w.write_frame(0.0, m.nodes)
        dts = np.full(100, 0.0007)
        t, frames = 0.0, [0.0]
        for dt in dts:
            t += dt
            if w.due(t):
                w.write_frame(t, m.nodes)
                frames.append(t)
        # one frame per multiple of every, at the first step at or after it
        k = np.floor(np.array(frames[1:]) / 0.005 + 1e-9)
        assert np.array_equal(k, np.arange(1, len(frames)))
        assert len(frames) == 1 + int(np.floor(t / 0.005 + 1e-9))
        # exact multiples (0.005 * 3 in floating point) are due
        w2 = OutputWriter(os.path.join(d, "b"), m, every=0.005)
        w2.write_frame(0.0, m.nodes)
        assert not w2.due(0.0049)
        assert w2.due(0.001 * 5)
        w3 = OutputWriter(os.path.join(d, "c"), m, every=0)
        assert w3.due(0.0)
        w3.write_frame(0.0, m.nodes)
        assert w3.due(1e-9)
        w.finalize("ok")
        w2.finalize("ok")
        w3.finalize("ok")


def test_crash_in_with_block_keeps_whole_frames(tmp_path):
    m = small_mesh()
    d = tmp_path / "crash"
    with pytest.raises(RuntimeError, match="boom"):
        with OutputWriter(d, m, every=0.01, muscle_names=["GGP", "MH"]) as w:
            w.update_summary({"steps": 7})
            for i in range(5):
                x, series = frame(m, 0.01 * i)
                w.write_frame(0.01 * i, x, series)
                assert read_summary(d)["status"] == "running"
            raise RuntimeError("boom")
    s = read_summary(d)
    assert s["status"] == "error" and "boom" in s["message"] and s["steps"] == 7
    h = read_history(d)
    assert len(h["time"]) == 5
    for k, v in h.items():
        if k in ("time", "positions") or k.startswith(("energy_", "muscle_force", "contact_force_")):
            assert v.shape[0] == 5, k


def test_simulation_error_and_interrupt_status(tmp_path):
    m = small_mesh()
    with pytest.raises(SimulationError):
        with OutputWriter(tmp_path / "a", m, every=0.01) as w:
            w.write_frame(0.0, m.nodes, {"energy_kinetic": 0.0})
            raise SimulationError("inverted element 3", status="inverted", step=12, time=0.02, element=3)
    s = read_summary(tmp_path / "a")
    assert s["status"] == "inverted" and s["message"] == "inverted element 3"
    assert s["failure_step"] == 12 and s["failure_element"] == 3
    with pytest.raises(KeyboardInterrupt):
        with OutputWriter(tmp_path / "b", m, every=0.01) as w:
            w.write_frame(0.0, m.nodes)
            w.write_frame(0.01, m.nodes)
            raise KeyboardInterrupt
    assert read_summary(tmp_path / "b")["status"] == "interrupted"
    assert read_history(tmp_path / "b")["positions"].shape == (2, m.n_nodes, 3)
    # explicit finalize inside the block wins over the exit
    with pytest.raises(ValueError):
        with OutputWriter(tmp_path / "c", m) as w:
            w.write_frame(0.0, m.nodes)
            w.finalize("unstable", "energy growth")
            raise ValueError("after")
    assert read_summary(tmp_path / "c")["status"] == "unstable"
    # a normal exit without finalize is "ok"
    with OutputWriter(tmp_path / "d", m) as w:
        w.write_frame(0.0, m.nodes)
    assert read_summary(tmp_path / "d")["status"] == "ok"


def test_periodic_flush_without_finalize(tmp_path):
    """A hard kill (no finalize): history.npz already holds whole frames, flushed periodically."""
    m = small_mesh()
    w = OutputWriter(tmp_path, m, every=0.01, flush_interval=0.0)
    for i in range(3):
        w.write_frame(0.01 * i, m.nodes, {"energy_kinetic": float(i)})
        h = read_history(tmp_path)
        assert len(h["time"]) == i + 1 and h["positions"].shape[0] == i + 1
        assert h["energy_kinetic"].shape == (i + 1,)
    w2 = OutputWriter(tmp_path / "slow", m, every=0.01, flush_interval=1e6)
    for i in range(3):
        w2.write_frame(0.01 * i, m.nodes)
    assert len(read_history(tmp_path / "slow")["time"]) == 1  # the first frame is flushed at once
    w2.finalize("ok")
    assert len(read_history(tmp_path / "slow")["time"]) == 3


def test_atomic_replace_leaves_no_temp_files(tmp_path, monkeypatch):
    m = small_mesh()
    w = OutputWriter(tmp_path, m, flush_interval=0.0)
    w.write_frame(0.0, m.nodes)
    before = (tmp_path / HISTORY_FILE).read_bytes()
    # a failure while writing the new file leaves the old one intact and no temp file
    import tongue_fem.output as out

    def bad_savez(fh, **kw):
        fh.write(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(out.np, "savez", bad_savez)
    with pytest.raises(OSError):
        w.write_frame(0.01, m.nodes)
    monkeypatch.undo()
    assert (tmp_path / HISTORY_FILE).read_bytes() == before
    assert len(read_history(tmp_path)["time"]) == 1
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]
    w.finalize("ok")
    assert len(read_history(tmp_path)["time"]) == 2
    assert sorted(os.listdir(tmp_path)) == [HISTORY_FILE, SUMMARY_FILE]


def test_vtu_frames_readable(tmp_path):
    m = box_mesh((0.04, 0.02, 0.02), (2, 1, 1), "tet4")
    with OutputWriter(tmp_path, m, every=0.01, vtu=True) as w:
        for i in range(3):
            x = m.nodes.copy()
            x[:, 0] += 0.001 * i
            w.write_frame(0.01 * i, x)
    for i in range(3):
        r = meshio.read(tmp_path / "frames" / f"frame_{i:05d}.vtu")
        assert np.allclose(r.points, m.nodes)
        assert np.allclose(r.point_data["displacement"][:, 0], 0.001 * i)
        assert r.cells[0].type == "tetra" and len(r.cells[0].data) == m.n_cells()
    pvd = (tmp_path / "frames.pvd").read_text()
    assert pvd.count("<DataSet") == 3 and "frame_00002.vtu" in pvd


def test_json_numpy_and_nan(tmp_path):
    data = {"a": np.float64(np.nan), "b": np.int32(3), "c": np.arange(3), "d": (1.0, np.inf),
            "e": {1: np.bool_(True)}, "f": tmp_path, "g": [np.float32(0.5)]}
    j = to_jsonable(data)
    assert j == {"a": None, "b": 3, "c": [0, 1, 2], "d": [1.0, None], "e": {"1": True}, "f": str(tmp_path),
                 "g": [0.5]}
    write_json_atomic(tmp_path / "x.json", data)
    json.loads((tmp_path / "x.json").read_text())  # strict JSON
    m = small_mesh()
    w = OutputWriter(tmp_path / "r", m, scene={"time": {"dt": np.float64(1e-4)}})
    w.write_frame(0.0, m.nodes, {"energy_kinetic": np.nan})
    w.finalize("unstable", "non-finite values", {"max_displacement_m": np.float32(np.nan), "energy": {"kinetic": np.inf}})
    text = (tmp_path / "r" / SUMMARY_FILE).read_text()
    assert "NaN" not in text and "Infinity" not in text
    s = read_summary(tmp_path / "r")
    assert s["max_displacement_m"] is None and s["scene"]["time"]["dt"] == 1e-4
    assert np.isnan(read_history(tmp_path / "r")["energy_kinetic"][0])


def test_series_validation_and_late_keys(tmp_path):
    m = small_mesh()
    w = OutputWriter(tmp_path, m, muscle_names=["A", "B"])
    with pytest.raises(ValueError, match="shape"):
        w.write_frame(0.0, m.nodes[:-1])
    with pytest.raises(ValueError, match="muscle"):
        w.write_frame(0.0, m.nodes, {"muscle_force": [1.0, 2.0, 3.0]})
    with pytest.raises(ValueError, match="reserved"):
        w.write_frame(0.0, m.nodes, {"time": 1.0})
    w.write_frame(0.0, m.nodes, {"energy_kinetic": 1.0})
    w.write_frame(0.01, m.nodes, {"energy_kinetic": 2.0, "fiber_length": [1.0, 2.0, 3.0]})
    with pytest.raises(ValueError, match="changed shape"):
        w.write_frame(0.02, m.nodes, {"fiber_length": [1.0]})
    w.finalize("ok")
    h = read_history(tmp_path)
    assert h["time"].shape == (2,)
    assert h["fiber_length"].shape == (2, 3) and np.all(np.isnan(h["fiber_length"][0]))
    assert h["muscle_force"].shape == (2, 2) and np.all(np.isnan(h["muscle_force"]))
    with pytest.raises(RuntimeError):
        w.write_frame(0.03, m.nodes)


def test_passive_run_has_empty_muscle_force(tmp_path):
    m = small_mesh()
    with OutputWriter(tmp_path, m) as w:
        w.write_frame(0.0, m.nodes)
    h = read_history(tmp_path)
    assert h["muscle_force"].shape == (1, 0) and h["muscle_names"].shape == (0,)
