"""The preview's Newton tolerance as a speed/accuracy knob (issue 16), ICP Figure 5 upright scene.

The ``preview`` preset (backward Euler, 10 ms) solves each step to |r|/|f| <= ``time.tolerance``
(default 1e-6). A looser tolerance takes fewer Newton iterations per step; what it costs is the
difference from the Newton-converged trajectory of the same step (tolerance 1e-9, the reference).
For scale, the preview's own discretisation error against the paper-quality answer is
0.042 mm (cited from docs/TRADEOFFS.md, ``bench_tradeoffs.py``, built-in tongue: not measured here).

Measured per tolerance: the step loop's CPU seconds per simulated second (minimum over
``--repeats`` runs in this process, numba warm), Newton iterations, residual evaluations and
factorisations per step, and the largest nodal distance from the reference over the recorded
frames (every 10 ms) [mm] and as a fraction of the largest displacement. One thread.

    python scripts/bench_newton_tolerance.py [--repeats 3] [--tolerances 1e-9 1e-6 1e-5 1e-4 1e-3]
                                             [--all-scenes]

--all-scenes runs every paper scene (scenes/paper/*.toml) on the built-in tongue and on the ICP
tongue at the tightest and loosest tolerances given and the default 1e-6, one row per scene; each
scene's reference is the tightest tolerance its Newton solves reach (the given one, else 10x looser
up to 1e-7: contact on faceted targets floors some residuals). Writes scripts/results/bench_newton_tolerance.json (table + the machine's load
average; --all-scenes: bench_newton_tolerance_scenes.json).
"""
from __future__ import annotations

import os

for _v in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "scenes" / "paper" / "fig5_upright.toml"
PREVIEW_DISCRETISATION_MM = 0.042  # cited: docs/TRADEOFFS.md (bench_tradeoffs.py), not measured here


def icp_dir() -> Path:
    env = os.environ.get("TONGUE_FEM_ICP_DIR")
    return Path(env) if env else ROOT.parent / "shared" / "reference" / "artisynth_tongue" / "tongue3d" / "geometry"


def measure(tolerance: float, repeats: int, scene: Path = SCENE, source: str | None = None) -> dict:
    """Loop CPU s per simulated s (min of ``repeats``), Newton counts and the recorded positions
    (frames, n_nodes, 3) [m] of a 1 s preview run of ``scene`` at ``tolerance`` (source: the
    [mesh] source, default the ICP tongue)."""
    from tongue_fem.build import build_model
    from tongue_fem.simulation import Simulation

    source = f"icp:{icp_dir()}" if source is None else source
    b = build_model(scene, [f'mesh.source="{source}"', 'time.quality="preview"', f"time.tolerance={tolerance!r}"])
    Simulation(b.model, b.integrator, b.settings, duration=0.02).run()  # numba warm-up
    best, sim = np.inf, None
    for _ in range(repeats):
        s = Simulation(b.model, b.integrator, b.settings, duration=1.0, keep_positions=True)
        c0 = time.process_time()
        s.run()
        best = min(best, (time.process_time() - c0) / s.state.t)
        sim = s
    st = sim.state.memory.integrator.stats
    n = max(st["steps"], 1)
    return {"tolerance": tolerance, "loop_cpu_s_per_s": best, "iterations_per_step": st["iterations"] / n,
            "residuals_per_step": st["force_evaluations"] / n, "factorizations": st["factorizations"],
            "positions": np.asarray(sim.history["positions"]), "X": b.model.X}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--tolerances", type=float, nargs="*", default=[1e-9, 1e-6, 1e-5, 1e-4, 1e-3])
    ap.add_argument("--out", default=str(ROOT / "scripts" / "results" / "bench_newton_tolerance.json"))
    ap.add_argument("--all-scenes", action="store_true", help="every paper scene on both tongues")
    a = ap.parse_args(argv)
    if a.all_scenes:
        return all_scenes(a)
    if not (icp_dir() / "tongue.elem").is_file():
        print(f"no ICP model at {icp_dir()} (set TONGUE_FEM_ICP_DIR): nothing to measure")
        return 1
    tols = sorted(set(a.tolerances))
    runs = [measure(t, a.repeats) for t in tols]
    ref = runs[0]  # the tightest tolerance
    motion = float(np.linalg.norm(ref["positions"] - ref["X"][None], axis=2).max())
    rows = []
    print(f"reference: tolerance {ref['tolerance']:g}; largest displacement {1e3 * motion:.3f} mm")
    print(f"{'tolerance':>9s} {'CPU s/s':>8s} {'iter/step':>9s} {'resid/step':>10s} {'factor.':>7s} "
          f"{'max diff [mm]':>13s} {'of motion':>9s}")
    for r in runs:
        d = float(np.linalg.norm(r["positions"] - ref["positions"], axis=2).max())
        row = {k: v for k, v in r.items() if k not in ("positions", "X")}
        row.update(max_diff_mm=1e3 * d, max_diff_of_motion=d / motion,
                   max_diff_of_preview_error=1e3 * d / PREVIEW_DISCRETISATION_MM)
        rows.append(row)
        print(f"{r['tolerance']:9.0e} {r['loop_cpu_s_per_s']:8.3f} {r['iterations_per_step']:9.2f} "
              f"{r['residuals_per_step']:10.2f} {r['factorizations']:7d} {1e3 * d:13.2e} {d / motion:9.1e}")
    out = {"scene": "scenes/paper/fig5_upright.toml on the ICP tongue, preview (backward Euler 10 ms), 1 s",
           "reference_tolerance": ref["tolerance"], "largest_displacement_mm": 1e3 * motion,
           "preview_discretisation_error_mm_cited": PREVIEW_DISCRETISATION_MM, "repeats": a.repeats,
           "threads": 1, "load_average_at_end": os.getloadavg(), "table": rows}
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(out, indent=1, default=float) + "\n")
    print("wrote", Path(a.out).relative_to(ROOT) if Path(a.out).is_relative_to(ROOT) else a.out)
    return 0


def all_scenes(a) -> int:
    """One row per (tongue, paper scene): loop CPU s per s and the largest trajectory difference
    from the tightest tolerance, at the default 1e-6 and at the loosest tolerance given."""
    from tongue_fem.errors import SimulationError

    tight, loose = min(a.tolerances), max(a.tolerances)
    tols = sorted({tight, 1e-6, loose})
    sources = [("builtin", "builtin:tongue")]
    if (icp_dir() / "tongue.elem").is_file():
        sources.append(("icp", f"icp:{icp_dir()}"))
    rows = []
    print(f"{'tongue':8s} {'scene':14s} " + " ".join(f"{'CPU s/s ' + format(t, 'g'):>14s}" for t in tols)
          + " " + " ".join(f"{'diff mm ' + format(t, 'g'):>14s}" for t in tols[1:]))
    for tongue, source in sources:
        for scene in sorted((ROOT / "scenes" / "paper").glob("*.toml")):
            runs, t_ref = {}, tight
            while True:  # the reference: the tightest tolerance Newton reaches (contact on faceted
                try:     # targets can floor the residual near 1e-7, tests/test_speed_paths.py)
                    runs[t_ref] = measure(t_ref, a.repeats, scene, source)
                    break
                except SimulationError:
                    t_ref *= 10.0
                    if t_ref > 1e-7:
                        raise
            failed = {}
            for t in tols:
                if t > t_ref:
                    try:
                        runs[t] = measure(t, a.repeats, scene, source)
                    except SimulationError as exc:  # recorded, not fatal: the row says which failed
                        failed[f"{t:g}"] = str(exc).splitlines()[0]
            ref = runs[t_ref]
            motion = float(np.linalg.norm(ref["positions"] - ref["X"][None], axis=2).max())
            row = {"tongue": tongue, "scene": scene.stem, "reference_tolerance": t_ref,
                   "largest_displacement_mm": 1e3 * motion}
            for t, r in runs.items():
                d = float(np.linalg.norm(r["positions"] - ref["positions"], axis=2).max())
                row[f"{t:g}"] = {k: v for k, v in r.items() if k not in ("positions", "X")} | {
                    "max_diff_mm": 1e3 * d, "max_diff_of_motion": d / motion if motion > 0 else 0.0}
            row["failed"] = failed
            rows.append(row)
            cell = lambda t, k, f: format(row[f"{t:g}"][k], f) if f"{t:g}" in row else "-"  # noqa: E731
            print(f"{tongue:8s} {scene.stem:14s} " + " ".join(f"{cell(t, 'loop_cpu_s_per_s', '.3f'):>14s}" for t in tols)
                  + " " + " ".join(f"{cell(t, 'max_diff_mm', '.2e'):>14s}" for t in tols[1:])
                  + ("" if t_ref == tight else f"  (reference at {t_ref:g})")
                  + "".join(f"  [{t} failed: {m[:90]}]" for t, m in failed.items()), flush=True)
    out = {"what": "every paper scene, preview (backward Euler 10 ms), 1 s, each scene's own reference at the "
                   "tightest tolerance", "tolerances": tols, "repeats": a.repeats, "threads": 1,
           "preview_discretisation_error_mm_cited": PREVIEW_DISCRETISATION_MM,
           "load_average_at_end": os.getloadavg(), "table": rows}
    path = Path(a.out).with_name("bench_newton_tolerance_scenes.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1, default=float) + "\n")
    print("wrote", path.relative_to(ROOT) if path.is_relative_to(ROOT) else path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
