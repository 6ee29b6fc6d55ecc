#!/usr/bin/env python
"""Reproduce the claims of the seed paper, Buchaillard, Perrier & Payan, "A 3D biomechanical vocal
tract model to study speech production control: How to take into account the gravity?"
(Proc. 7th International Seminar on Speech Production, 2006; arXiv physics/0701285), Figures 2-5.

    python scripts/reproduce_paper.py [--icp icp|DIR] [--jobs N] [--no-explicit] [--out docs/reproduction]

What it runs (scenes/paper/*.toml, unchanged apart from the overrides listed in the report):

* Figures 3-5 (gravity only; reflex only; GGP = 0.97, MH = 0.90 shifted from the rest length over
  the scenes' ``shift_duration`` = 0.1 s), head upright and supine, on the built-in tongue and,
  with ``--icp``, on the ICP model: backward Euler, dt = 10 ms (the ``preview`` method), 1 s;
* the command-shift sensitivity of the Figure 5 forces (shift durations 0 = step, 0.05, 0.1, 0.2,
  0.5 s), the same method;
* the deviations: [hyoid] springs = "icp" (12, with the thyrohyoid membrane) against the paper's 10,
  [contact] initial_penetration = "keep" against "adjust", K = 100 C10 against 10 C10 (Figures 3, 5);
  a run whose final penetration exceeds FTOLN is rerun at dt = 2.5 ms;
* the stability study on the coarse built-in tongue (Figure 2 / section 3.2): c = 40 and 112 1/m
  at the paper's beta = 0.7 s with central difference at the automatic step and at half of it and
  backward Euler at 1 ms; the same at lighter damping (beta = 0.3, 0.1 s); the delay sweep 0, 10,
  15, 20, 40 ms; the verdict of the linearised analysis (scripts/results/reflex_stability.json,
  scripts/reflex_stability.py) when it is there;
* unless ``--no-explicit``: the Figure 5 scenes once with central difference at the automatic
  step on both models (the check of the implicit method on the force and contour verdicts).

It writes ``<out>/results.json`` (every number), the contour figures ``<out>/*.png`` and
``REPRODUCTION.md`` (repository root; every number in it comes from this run, no path of this
machine in either). ``--report-only`` rewrites the report from results.json.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "scenes" / "paper"
from tongue_fem.datasets import DatasetError, icp_source_argument, resolve_icp_source  # noqa: E402

# ================================================================================================
# Verdict thresholds, written on 2026-12-15 (issue 13) BEFORE the runs that they judge; the
# metrics are the paper's own quantities: the midsagittal contours of Figures 3-5 (initial vs
# final, tongue_fem.mesh.contour_distance.section_contour_distance: mean over both contours'
# arc length and max = symmetric Hausdorff distance at the contour vertices) and the maximal
# muscle forces of section 5 (sum over the muscle's fibers, both sides).
#
# HOLD_MAX_MM = 1.0: a posture is "held" when the final contour stays within 1 mm of the initial
#   one everywhere (max distance). Reason: the paper judges postures by eye on figures whose axes
#   span ~5-6 cm, where 1 mm (1/50 of the axis) is about the line width that separates its solid
#   and dotted contours; it is also 5 x the palate FTOLN (0.2 mm), the contact model's own slack.
# DRIFT_MEAN_MM = 0.5: "not held" (Figure 4, Figure 5 supine) needs the contour to have moved as a
#   whole, not one node: mean distance > 0.5 mm besides max > HOLD_MAX_MM.
# Figure 5 upright "holds": reproduced if max <= HOLD_MAX_MM at 1 s; partly if the mean is at most
#   HALF_OF_REFLEX = 0.5 x the reflex-only (Figure 4) mean, i.e. the commands remove at least half
#   of the drift the reflex leaves; else not reproduced.
# Figure 5 supine "not fully counteracted": reproduced if its max > HOLD_MAX_MM and its mean >=
#   SUPINE_WORSE = 1.5 x the upright mean (clearly worse than upright); partly if only max >
#   HOLD_MAX_MM; else not reproduced.
# Figure 4 "insufficient": reproduced if max > HOLD_MAX_MM and mean > DRIFT_MEAN_MM; partly if one.
# Figure 3: upright backward (centroid dx > 0) and downward (dz < 0); supine: larger backward
#   displacement (centroid dx supine > upright) and a larger contour distance (mean supine >
#   upright); partly if one of the two.
# Forces, at the default command shift: ordering reproduced if GGP supine > upright and MH upright
#   > supine (partly: one of them); magnitudes reproduced if all four are within FORCE_TOL = 30 % of
#   the paper (GGP 1.06 / 1.33 N, MH 2.99 / 2.66 N), partly if all within a factor FORCE_NEAR = 2.
# Stability: a run "grows" if it stops unstable / inverted or its force-oscillation growth (RMS
#   of the last half / first half of the last 60 % of the run, about a quadratic trend) exceeds
#   GROWTH_LIMIT = 1.5; dynamically unstable if it grows at the automatic step, at half of it and
#   with backward Euler at 1 ms; stable if it grows in none; "dt-dependent" otherwise. The physical
#   verdict on c = 112 at beta = 0.7 s is the linearised analysis's (reflex_stability.json).
#   Delays: 10-20 ms reproduced if none grows; 0 ms "at least as stable" if it does not grow and
#   its oscillation RMS is <= that of 10 ms.
# Penetration: a final penetration is within FTOLN if <= (1 + PEN_TOL) x FTOLN, PEN_TOL = 0.02.
# ================================================================================================
HOLD_MAX_MM = 1.0
DRIFT_MEAN_MM = 0.5
HALF_OF_REFLEX = 0.5
SUPINE_WORSE = 1.5
FORCE_TOL = 0.30
FORCE_NEAR = 2.0
GROWTH_LIMIT = 1.5
PEN_TOL = 0.02

PAPER = {"mass_g": 92.0, "force": {"upright": {"GGP": 1.06, "MH": 2.99}, "supine": {"GGP": 1.33, "MH": 2.66}},
         "young_modulus_Pa": 6.2e3, "c10": 1037.0}
DEFAULT_SHIFT = 0.1                       # s, the paper scenes' shift_duration (see REPRODUCTION.md)
SHIFTS = (0.0, 0.05, 0.1, 0.2, 0.5)       # s, the sensitivity table (0: step at t = 0)
CONTOUR_TIMES = (0.5, 1.0)                # s, the Figure 5 caption names both
BETAS = (0.3, 0.1)                        # s, lighter stiffness-proportional damping
DELAYS_MS = (0, 10, 15, 20, 40)
K_STIFF = 100.0                           # bulk modulus / C10 of the K sensitivity (scenes: 10)
BE = ["time.integrator=backward_euler", "time.dt=0.01"]
CD = ["time.integrator=central_difference"]


def shown(text) -> str:
    """``text`` with this machine's paths made relative to the repository (report and JSON)."""
    return str(text).replace(str(ROOT) + os.sep, "").replace(str(ROOT.parent), "..")


# ----------------------------------------------------------------------------- one run (worker)
def _frame_at(times, t):
    times = np.asarray(times, float)
    return int(np.argmin(np.abs(times - t))) if len(times) else 0


def _metrics(model, hist):
    """Displacements (centroid, tip, dorsum; final frame) and the midsagittal contour distance
    initial vs the frames nearest CONTOUR_TIMES and the final one."""
    from tongue_fem.mesh.contour_distance import section_contour_distance

    mesh = model.mesh
    X = np.asarray(model.X, float)
    tongue = np.asarray(mesh.node_sets["tongue"], np.int64)
    mid = np.intersect1d(np.asarray(mesh.node_sets.get("midsagittal", tongue), np.int64), tongue)
    mid = mid if len(mid) else tongue
    tip, dorsum = int(mid[np.argmin(X[mid, 0])]), int(mid[np.argmax(X[mid, 2])])
    w = np.asarray(model.mass, float)[tongue]
    pos = np.asarray(hist["positions"], float)
    t = np.asarray(hist["time"], float)
    ok = np.all(np.isfinite(pos.reshape(len(pos), -1)), axis=1)
    last = int(np.nonzero(ok)[0][-1]) if ok.any() else 0
    cen = np.einsum("n,fnk->fk", w, pos[:, tongue] - X[tongue][None]) / w.sum()
    cs = "tongue" if "tongue" in mesh.cell_sets else None
    contour = {}
    for tc in CONTOUR_TIMES:
        k = _frame_at(t[: last + 1], tc)
        d = section_contour_distance(mesh, X, pos[k], cell_set=cs)
        contour[f"{tc:g}"] = {"t_s": float(t[k]), "mean_mm": d["mean_m"] * 1e3, "max_mm": d["max_m"] * 1e3}
    d = section_contour_distance(mesh, X, pos[last], cell_set=cs)
    contour["final"] = {"t_s": float(t[last]), "mean_mm": d["mean_m"] * 1e3, "max_mm": d["max_m"] * 1e3}
    return {"last_frame": last, "t_final": float(t[last]), "centroid_mm": (cen[last] * 1e3).tolist(),
            "tip_mm": ((pos[last, tip] - X[tip]) * 1e3).tolist(), "dorsum_mm": ((pos[last, dorsum] - X[dorsum]) * 1e3).tolist(),
            "max_node_mm": float(np.linalg.norm(pos[last, tongue] - X[tongue], axis=1).max() * 1e3), "contour": contour}


def _group_forces(model, hist):
    if "muscle_force" not in hist or not len(hist["muscle_force"]):
        return {}
    F = np.asarray(hist["muscle_force"], float)
    out = {}
    for i, mu in enumerate(model.muscles):
        out[mu.group] = out.get(mu.group, 0.0) + F[:, i]
    out["total"] = F.sum(1)
    return {k: np.asarray(v).tolist() for k, v in out.items()}


def thresholds() -> dict:
    """The verdict thresholds above, as the analysis (reproduce_report) reads them."""
    return {"hold_max_mm": HOLD_MAX_MM, "drift_mean_mm": DRIFT_MEAN_MM, "half_of_reflex": HALF_OF_REFLEX,
            "supine_worse": SUPINE_WORSE, "force_tol": FORCE_TOL, "force_near": FORCE_NEAR,
            "growth_limit": GROWTH_LIMIT, "pen_tol": PEN_TOL}


def run_one(job: dict) -> dict:
    """One run; an implicit figure run whose Newton iteration fails is rerun once with central
    difference at its stable step (both attempts reported: ``first_attempt``). Not a stability
    run: there a failing Newton iteration is part of the evidence."""
    r = _run_one(job)
    implicit = any(o.startswith("time.integrator=") and "central" not in o for o in job["overrides"])
    if (r["status"] == "unstable" and "Newton failed" in r.get("message", "") and implicit
            and job["kind"] not in ("gain", "delay")):
        first = {k: r.get(k) for k in ("status", "message", "wall_s", "t_final")}
        ov = [o for o in job["overrides"] if not o.startswith(("time.dt=", "time.integrator="))]
        r = _run_one({**job, "overrides": ov + CD})
        r["first_attempt"] = first
        r["wall_s"] += first["wall_s"]
    return r


def _run_one(job: dict) -> dict:
    from tongue_fem.run import run_scene

    t0 = time.perf_counter()
    try:
        r = run_scene(str(job["scene"]), duration=job["duration"], overrides=list(job["overrides"]) + ["output.contour=false"],
                      write=False)
    except Exception as exc:  # keep going: the report says what failed
        return {**job, "status": "error", "message": f"{type(exc).__name__}: {exc}", "wall_s": time.perf_counter() - t0}
    m, h, s = r.model, r.history, r.summary
    out = {**job, "status": r.status, "message": r.message[:500], "wall_s": time.perf_counter() - t0,
           "summary": {k: s.get(k) for k in ("steps", "dt", "dt_min", "integrator", "wall_s_per_simulated_s",
                                              "simulated_time", "mass_kg")},
           "initial_penetration": s.get("initial_penetration", {}),
           "contact": {p: {k: c.get(k) for k in ("max_penetration_m", "final_penetration_m", "ftoln_m", "final_force_N")}
                       for p, c in (s.get("contact") or {}).items()},
           "muscles": {k: {"max_force_N": v.get("max_force_N"), "final_force_N": v.get("final_force_N")}
                       for k, v in (s.get("muscles") or {}).items()},
           "time": np.asarray(h["time"], float).tolist(), "group_force": _group_forces(m, h)}
    out.update(_metrics(m, h))
    if job.get("keep_positions"):
        t = np.asarray(h["time"], float)
        out["x"] = {f"{tc:g}": np.asarray(h["positions"][min(_frame_at(t, tc), out["last_frame"])], float)
                    for tc in CONTOUR_TIMES}
    return out


# ----------------------------------------------------------------------------- jobs
def _job(model, kind, name, scene, duration, overrides, **extra):
    return {"model": model, "kind": kind, "name": name, "scene": str(SCENES / f"{scene}.toml"), "duration": duration,
            "overrides": list(overrides), **extra}


def figure_jobs(model, src):
    return [_job(model, "figure", f"{fig}_{head}", f"{fig}_{head}", 1.0, src + BE, fig=fig, head=head, keep_positions=True)
            for fig in ("fig3", "fig4", "fig5") for head in ("upright", "supine")]


def sensitivity_jobs(model, src):
    return [_job(model, "shift", f"fig5_{head}_shift{s:g}", f"fig5_{head}", 1.0, src + BE + [f"muscles.shift_duration={s!r}"],
                 head=head, shift_s=s)
            for s in SHIFTS if s != DEFAULT_SHIFT for head in ("upright", "supine")]


def deviation_jobs(model, src, icp: bool):
    out = []
    for fig in ("fig3", "fig5"):
        for head in ("upright", "supine"):
            sc = f"{fig}_{head}"
            out.append(_job(model, "deviation", f"{sc}_K{K_STIFF:g}", sc, 1.0,
                            src + BE + [f"material.bulk_modulus={K_STIFF * PAPER['c10']!r}"], fig=fig, head=head, deviation="K"))
            if icp:
                out.append(_job(model, "deviation", f"{sc}_springs_icp", sc, 1.0, src + BE + ["hyoid.springs=icp"],
                                fig=fig, head=head, deviation="springs"))
                out.append(_job(model, "deviation", f"{sc}_keep_penetration", sc, 1.0,
                                src + BE + ["contact.initial_penetration=keep"], fig=fig, head=head, deviation="penetration"))
    return out


def stability_jobs(src, gain_duration, sweep_duration):
    out = []
    cd2 = CD + ["output.every=0.002"]
    half = cd2 + ["time.safety=0.45"]
    be1 = ["time.integrator=backward_euler", "time.dt=0.001", "output.every=0.002"]
    for beta in (0.7,) + BETAS:
        b = [] if beta == 0.7 else [f"damping.beta={beta!r}"]
        for c in (40, 112):
            for method, ov in (("auto", cd2), ("half", half), ("be1ms", be1)):
                if beta != 0.7 and c == 40 and method != "auto":
                    continue
                out.append(_job("stability", "gain", f"c{c}_beta{beta:g}_{method}", f"fig2_c{c}", gain_duration,
                                src + ov + b, c=c, beta=beta, method=method))
    for d in DELAYS_MS:
        out.append(_job("stability", "delay", f"delay_{d}ms", "fig5_upright", sweep_duration,
                        src + cd2 + [f"muscles.delay={d / 1000.0!r}"], delay_ms=d))
    return out


def explicit_jobs(model, src):
    return [_job(model, "explicit", f"fig5_{head}_cd", f"fig5_{head}", 1.0, src + CD, head=head) for head in ("upright", "supine")]


def penetration_reruns(results):
    """Figure runs whose final penetration exceeds FTOLN, rerun at dt = 2.5 ms (the multipliers are
    updated once per step: does a finer step bring the penetration under FTOLN?)."""
    out = []
    for r in results:
        if r["kind"] != "figure" or r["status"] != "ok":
            continue
        over = [p for p, c in r["contact"].items() if (c.get("final_penetration_m") or 0) > (1 + PEN_TOL) * c["ftoln_m"]]
        if over:
            ov = [o for o in r["overrides"] if not o.startswith("time.dt=")] + ["time.dt=0.0025"]
            out.append({**{k: r[k] for k in ("model", "scene", "duration", "fig", "head")}, "kind": "penetration",
                        "name": f"{r['name']}_dt2.5ms", "overrides": ov, "of": r["name"], "pairs": over})
    return out


# ----------------------------------------------------------------------------- main
def run_pool(jobs, n):
    jobs = sorted(jobs, key=lambda j: -(j["duration"] * (20 if j["kind"] == "explicit" else 1)
                                        * (3 if j["model"] == "icp" else 1) * (40 if j.get("delay_ms") == 0 else 1)))
    out = []
    with ProcessPoolExecutor(max_workers=max(1, n)) as ex:
        for r in ex.map(run_one, jobs):
            print(f"  {r['model']:9s} {r['name']:28s} {r['status']:8s} {r['wall_s']:7.1f} s  {r.get('message', '')[:100]}",
                  flush=True)
            out.append(r)
    return out


def sibling(name: str):
    """scripts/<name>.py (reproduce_report: the analysis and figures; reproduce_markdown: the
    report), loaded by its file."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name(f"{name}.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main(argv=None):
    analysis, markdown = sibling("reproduce_report"), sibling("reproduce_markdown")
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--icp", help="the ICP model: icp (after `tongue-sim fetch icp`), icp:DIR or DIR")
    ap.add_argument("--out", default=str(ROOT / "docs" / "reproduction"))
    ap.add_argument("--report", default=str(ROOT / "REPRODUCTION.md"))
    ap.add_argument("--builtin-resolution", default="medium", choices=("coarse", "medium", "fine"))
    ap.add_argument("--gain-duration", type=float, default=0.5)
    ap.add_argument("--sweep-duration", type=float, default=0.3)
    ap.add_argument("--no-explicit", action="store_true", help="skip the central-difference check of Figure 5")
    ap.add_argument("--no-stability", action="store_true", help="skip the stability study")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--report-only", action="store_true", help="rewrite the report from <out>/results.json")
    ap.add_argument("--raw", help="also pickle the raw runs (positions included) to this file (not for the repository)")
    ap.add_argument("--from-raw", help="analyse the runs pickled by --raw instead of running them again")
    args = ap.parse_args(argv)
    out = Path(args.out)
    if args.report_only:
        res = json.loads((out / "results.json").read_text(encoding="utf-8"))
        analysis.refresh_linearised(res)  # made by scripts/reflex_stability.py, maybe after the runs
        markdown.write_report(Path(args.report), res)
        return
    try:
        icp = icp_source_argument(args.icp) if args.icp else None
        icp_dir = resolve_icp_source(icp) if icp else None
    except DatasetError as exc:
        ap.error(str(exc))
    sources = {"builtin": ["mesh.source=builtin:tongue", f"mesh.resolution={args.builtin_resolution}"]}
    if icp:
        sources["icp"] = [f"mesh.source={icp}"]
    if args.from_raw:
        import pickle

        with open(args.from_raw, "rb") as fh:
            raw = pickle.load(fh)
        return finish(args, list(argv if argv is not None else sys.argv[1:]), raw["results"], raw["total"], sources, icp,
                      icp_dir, analysis, markdown, raw.get("load"))
    jobs = []
    for key, src in sources.items():
        jobs += figure_jobs(key, src) + sensitivity_jobs(key, src) + deviation_jobs(key, src, key == "icp")
        if not args.no_explicit:
            jobs += explicit_jobs(key, src)
    if not args.no_stability:
        jobs += stability_jobs(["mesh.source=builtin:tongue", "mesh.resolution=coarse"], args.gain_duration,
                               args.sweep_duration)
    t0 = time.perf_counter()
    print(f"{len(jobs)} runs, {args.jobs} at a time", flush=True)
    results = run_pool(jobs, args.jobs)
    again = penetration_reruns(results)
    if again:
        print(f"{len(again)} reruns at dt = 2.5 ms (final penetration above FTOLN)", flush=True)
        results += run_pool(again, args.jobs)
    total = time.perf_counter() - t0
    argv = list(argv if argv is not None else sys.argv[1:])
    if args.raw:
        import pickle

        with open(args.raw, "wb") as fh:
            pickle.dump({"argv": argv, "results": results, "total": total, "load": os.getloadavg()[0]}, fh)
    finish(args, argv, results, total, sources, icp, icp_dir, analysis, markdown)


def finish(args, argv, results, total, sources, icp, icp_dir, analysis, markdown, load=None):
    """Analyse the runs, write results.json, the figures and the report."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    argv = [a for i, a in enumerate(argv) if a not in ("--raw", "--from-raw") and (i == 0 or argv[i - 1] not in ("--raw", "--from-raw"))]
    res = {"command": "python scripts/reproduce_paper.py " + " ".join(shown(Path(a).resolve()) if Path(a).exists() else shown(a)
                                                                      for a in argv),
           "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}",
           "load_average_at_end": os.getloadavg()[0] if load is None else load,
           "settings": {"builtin_resolution": args.builtin_resolution, "icp": shown(icp) if icp else None, "jobs": args.jobs,
                        "gain_duration": args.gain_duration, "sweep_duration": args.sweep_duration,
                        "default_shift_s": DEFAULT_SHIFT, "shifts_s": list(SHIFTS), "contour_times_s": list(CONTOUR_TIMES)},
           "thresholds": thresholds(),
           "paper": PAPER, "total_wall_s": total}
    analysis.analyse(res, results, sources, out, icp_dir)
    res["runs"] = [{k: v for k, v in r.items() if k != "x"} for r in results]
    for r in res["runs"]:  # the force histories the report uses; no path of this machine in the results
        r["group_force"] = {k: v for k, v in r.get("group_force", {}).items() if k in ("GGP", "MH", "total")}
        r["scene"] = shown(r["scene"])
        r["overrides"] = [shown(o) for o in r["overrides"]]
    with open(out / "results.json", "w", encoding="utf-8") as fh:
        json.dump(res, fh, indent=1, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    markdown.write_report(Path(args.report), res)
    print(f"wrote {shown(Path(args.report).resolve())}, {shown(out.resolve())}/results.json and figures in {total:.0f} s")


if __name__ == "__main__":
    main()
