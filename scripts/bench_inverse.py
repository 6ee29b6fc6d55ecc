"""Benchmark of the equilibrium and inverse solvers (issue 14 item 5), on one core.

Targets (written before the runs, issue 14 / 16):

* ICP, one orientation (the Figure 5 scene upright, all 11 muscles, target "initial") solved in
  <= 60 s wall;
* every paper scene's static equilibrium from rest (issue 16's target: <= 1 s), built-in medium
  tongue and ICP;
* at every head pitch of scripts/results/inverse_head_pitch.json (run that first): midsagittal
  contour RMS <= 0.2 mm and largest nodal residual <= 1.0 mm; where missed, the best achieved,
  the worst-held region and which commands sit at a bound.

One core: NUMBA_NUM_THREADS, OMP/OPENBLAS/MKL threads = 1 (set before numpy loads). The machine
these numbers come from is shared (2 cores, several sessions): they are preliminary, the lead
reruns them on a quiet machine. CPU time (process time, one thread) is recorded beside the wall time:
on the loaded machine it is the closer estimate of the quiet-machine wall time. Writes scripts/results/bench_inverse.json.

    python scripts/bench_inverse.py [--skip-inverse] [--skip-static]
"""
from __future__ import annotations

import os

for _v in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
INVERSE_WALL_LIMIT_S = 60.0
STATIC_WALL_LIMIT_S = 1.0
CONTOUR_RMS_LIMIT_MM = 0.2
NODAL_MAX_LIMIT_MM = 1.0


def icp_source() -> str | None:
    d = Path(os.environ.get("TONGUE_FEM_ICP_DIR") or ROOT.parent / "shared/reference/artisynth_tongue/tongue3d/geometry")
    return f"icp:{d}" if (d / "tongue.elem").is_file() else None


def load_average() -> float | None:
    try:
        return float(os.getloadavg()[0])
    except OSError:
        return None


def bench_static(sources) -> list:
    from tongue_fem.build import build_model
    from tongue_fem.equilibrium import solve_equilibrium

    rows = []
    for src in sources:
        for scene in sorted((ROOT / "scenes" / "paper").glob("*.toml")):
            b = build_model(scene, [f"mesh.source={json.dumps(src)}"])
            solve_equilibrium(b.model)  # warm-up: numba caches, the contact grids
            t0, c0 = time.perf_counter(), time.process_time()
            eq = solve_equilibrium(b.model, raise_on_fail=False)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            rows.append({"scene": scene.stem, "source": src.split(":")[0], "converged": eq.converged,
                         "wall_s": wall, "cpu_s": cpu, "within_1s": wall <= STATIC_WALL_LIMIT_S,
                         "cpu_within_1s": cpu <= STATIC_WALL_LIMIT_S,
                         "newton_iterations": eq.log.iterations, "factorizations": eq.log.factorizations,
                         "gmres_iterations": eq.log.krylov, "contact_rounds": eq.contact_rounds,
                         "load_average": load_average()})
            print(f"static  {rows[-1]['source']:8s} {scene.stem:13s} {wall:6.2f} s wall {cpu:6.2f} s CPU  it {eq.log.iterations:3d} "
                  f"fac {eq.log.factorizations:2d} gmres {eq.log.krylov:4d} rounds {eq.contact_rounds:2d}", flush=True)
    return rows


def bench_inverse(source) -> dict:
    from tongue_fem.build import build_model
    from tongue_fem.inverse import solve_commands

    scene = ROOT / "scenes" / "paper" / "fig5_upright.toml"
    b = build_model(scene, [f"mesh.source={json.dumps(source)}"])
    t0, c0 = time.perf_counter(), time.process_time()
    res = solve_commands(None, "initial", built=b, passive=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    r = {"scene": "fig5_upright", "source": source.split(":")[0], "status": res.status, "wall_s": wall,
         "cpu_s": cpu, "within_60s": wall <= INVERSE_WALL_LIMIT_S, "cpu_within_60s": cpu <= INVERSE_WALL_LIMIT_S, "evaluations": res.evaluations, "iterations": res.iterations,
         "residual_max_mm": 1e3 * res.residual_max_m, "contour_rms_mm": 1e3 * res.contour_rms_m,
         "load_average": load_average()}
    print(f"inverse {r['source']:8s} fig5_upright  {wall:6.1f} s wall {cpu:6.1f} s CPU  ({res.evaluations} equilibria, status {res.status})",
          flush=True)
    return r


def pitch_verdicts() -> list:
    p = ROOT / "scripts" / "results" / "inverse_head_pitch.json"
    if not p.is_file():
        print("scripts/results/inverse_head_pitch.json missing: run scripts/inverse_head_pitch.py first")
        return []
    rows = json.loads(p.read_text())["rows"]
    out = []
    for r in rows:
        if r["kind"] != "all":
            continue
        ok_c = r["contour_rms_mm"] is not None and r["contour_rms_mm"] <= CONTOUR_RMS_LIMIT_MM
        ok_n = r["residual_max_mm"] is not None and r["residual_max_mm"] <= NODAL_MAX_LIMIT_MM
        out.append({"source": r["source"], "pitch_deg": r["pitch_deg"], "contour_rms_mm": r["contour_rms_mm"],
                    "contour_ok": ok_c, "residual_max_mm": r["residual_max_mm"], "residual_ok": ok_n,
                    "worst_region": r.get("residual_max_region"), "at_bound": r.get("at_bound")})
        f = lambda v: "-" if v is None else f"{v:.3f}"  # noqa: E731
        print(f"pitch   {r['source']:8s} {r['pitch_deg']:4.0f} deg  contour RMS {f(r['contour_rms_mm'])} mm "
              f"({'ok' if ok_c else 'MISSED'} <= {CONTOUR_RMS_LIMIT_MM}), max nodal {f(r['residual_max_mm'])} mm "
              f"({'ok' if ok_n else 'MISSED'} <= {NODAL_MAX_LIMIT_MM}), worst {r.get('residual_max_region')}, "
              f"at bound {r.get('at_bound')}")
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip-inverse", action="store_true")
    ap.add_argument("--skip-static", action="store_true")
    a = ap.parse_args()
    icp = icp_source()
    sources = ["builtin:tongue"] + ([icp] if icp else [])
    out = {"limits": {"inverse_wall_s": INVERSE_WALL_LIMIT_S, "static_wall_s": STATIC_WALL_LIMIT_S,
                      "contour_rms_mm": CONTOUR_RMS_LIMIT_MM, "nodal_max_mm": NODAL_MAX_LIMIT_MM},
           "threads": 1, "note": "shared 2-core machine with other sessions: timings preliminary",
           "load_average_start": load_average()}
    import time

    stamp = time.strftime("%Y-%m-%d")
    if not a.skip_inverse and icp:
        out["inverse"] = bench_inverse(icp)
        out["inverse_run"] = f"{stamp}, load average at start {out['load_average_start']:.2f}"
    if not a.skip_static:
        out["static"] = bench_static(sources)
        out["static_run"] = f"{stamp}, load average at start {out['load_average_start']:.2f}"
    out["pitch"] = pitch_verdicts()
    res = ROOT / "scripts" / "results"
    res.mkdir(parents=True, exist_ok=True)
    path = res / "bench_inverse.json"
    if path.is_file() and (a.skip_inverse or a.skip_static):
        # a partial run keeps the other section of the last full one, each section with its own run
        old = json.loads(path.read_text())
        for k in ("inverse", "static"):
            if k not in out and k in old:
                out[k] = old[k]
                out[f"{k}_run"] = old.get(f"{k}_run", f"an earlier run (load average at start "
                                                         f"{old.get('load_average_start')})")
    path.write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
