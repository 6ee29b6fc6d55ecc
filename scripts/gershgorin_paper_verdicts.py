#!/usr/bin/env python
"""Would the paper's verdicts change if the explicit step used a Gershgorin bound? (issue 16)

The opt-in ``[time] stable_step = "gershgorin"`` (tongue_fem/gershgorin.py) gives the ICP Figure 5
`paper` loop 1.6x fewer steps. Making it the default is the owner's decision, because it changes every
explicit number. This script answers the question that decision needs answered first: does any
verdict of scripts/reproduce_paper.py that rests on a central-difference run change with it?
Two parts of the reproduction use central difference at the automatic step:

* the stability study (Figure 2 / section 3.2, the coarse built-in tongue): c = 40 and 112 1/m at
  beta = 0.7, 0.3 and 0.1 s, at the automatic step ("auto"), at half of it ("half", time.safety =
  0.45) and with backward Euler at 1 ms, and the delay sweep 0-40 ms;
* the explicit check of Figure 5 (both models, 1 s): the force and contour verdicts with the
  central-difference runs in place of the backward-Euler ones.

It runs both parts with either bound, in one process pool, in the same hour (the backward-Euler runs
do not use the stable step and are run once), and judges them with scripts/reproduce_report.py's
own functions and scripts/reproduce_paper.py's thresholds. Writes
scripts/results/gershgorin_paper_verdicts.json (``--out``) and prints the table.

    python scripts/gershgorin_paper_verdicts.py [--icp DIR] [--jobs 2] [--no-delays] [--bound gershgorin_current]

``--bound gershgorin_current`` compares round 15's current-state bound (the one a switch of the
default would take) with the element bound instead of round 13's reference-geometry one.

The ICP part uses --icp, else the fetched copy (`tongue-sim fetch icp`), else TONGUE_FEM_ICP_DIR,
else the reference copy beside the repository; without any, the ICP rows are skipped.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_ICP = ROOT.parent / "shared" / "reference" / "artisynth_tongue" / "tongue3d" / "geometry"
OTHER_BOUNDS = ("gershgorin", "gershgorin_current")  # compared with "element" (--bound)

# ================================================================================================
# Thresholds, written on 2026-12-24 (round 14 of issue 16) BEFORE the first run of this script:
# T1 (stability study): every verdict word is the same with either bound: for each (c, beta) the
#    dynamic word of scripts/reproduce_report.py's _dynamic ("unstable" / "stable" / "dt-dependent"
#    over auto, half and backward Euler), each run's "grows" flag, and each delay's "grows" flag.
# T2 (Figure 5 explicit check): with either bound the check changes no Figure 5 verdict
#    (explicit_table's changed_verdicts empty), and the Gershgorin run's GGP and MH maximal forces
#    lie within FORCE_REL = 2 % of the default run's and its final contour distances (mean and max)
#    within CONTOUR_MM = 0.05 mm of the default run's (1/20 of the reproduction's HOLD_MAX_MM).
# A comparison in which both bounds took the same step measures nothing: every row records both
# steps, and the summary counts the rows whose steps differ.
# Round 16 (2026-12-24, written before the first `--bound gershgorin_current` run): the same T1 and
# T2, for the current-state bound of round 15 (`--bound gershgorin_current`) against the element
# bound; written to scripts/results/gershgorin_current_paper_verdicts.json.
# ================================================================================================
FORCE_REL = 0.02
CONTOUR_MM = 0.05


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # the pool's workers find its functions by module name
    spec.loader.exec_module(mod)
    return mod


def _cd_run(job) -> bool:
    return "time.integrator=central_difference" in job["overrides"]


def jobs(rp, sources, gain_duration, sweep_duration, delays, other="gershgorin"):
    """(shared backward-Euler jobs, {bound: central-difference jobs}) for the element bound and
    ``other``; names made unique by bound."""
    bounds = ("element", other)
    shared, by_bound = [], {b: [] for b in bounds}
    for key, src in sources.items():
        shared += rp.figure_jobs(key, src)
        for b in bounds:
            by_bound[b] += [{**j, "overrides": j["overrides"] + [f"time.stable_step={b}"], "bound": b}
                            for j in rp.explicit_jobs(key, src)]
    for j in rp.stability_jobs(["mesh.source=builtin:tongue", "mesh.resolution=coarse"], gain_duration, sweep_duration):
        if j["kind"] == "delay" and not delays:
            continue
        if _cd_run(j):
            for b in bounds:
                by_bound[b].append({**j, "overrides": j["overrides"] + [f"time.stable_step={b}"], "bound": b})
        else:
            shared.append(j)
    return shared, by_bound


def _steps(r):
    s = r.get("summary") or {}
    return {"status": r["status"], "dt_s": s.get("dt"), "dt_min_s": s.get("dt_min"), "steps": s.get("steps"),
            "wall_s": r["wall_s"], "message": r.get("message", "")[:200]}


def judge(rr, th, paper, shared, runs, other="gershgorin"):
    """The verdicts with the element bound and ``other`` and the T1 / T2 checks (module header)."""
    bounds = ("element", other)
    out = {"stability": {}, "explicit": {}}
    by = {b: [r for r in runs if r.get("bound") == b] for b in bounds}
    # T1: the stability study
    S = {b: {r["name"]: r for r in shared + by[b] if r["model"] == "stability"} for b in bounds}
    G = {b: {n: rr._grow(r, th) for n, r in S[b].items() if r["kind"] == "gain"} for b in bounds}
    rows, same = [], True
    for beta in (0.7, 0.3, 0.1):
        for c in (40, 112):
            w = {b: rr._dynamic(G[b], c, beta)[0] for b in bounds}
            if w["element"] is None:
                continue
            runs_cb = {}
            for m in ("auto", "half"):
                n = f"c{c}_beta{beta:g}_{m}"
                if n in S["element"] and n in S[other]:
                    runs_cb[m] = {b: {**_steps(S[b][n]), "grows": G[b][n]["grows"], "growth": G[b][n]["growth"]}
                                  for b in bounds}
            ok = w["element"] == w[other] and all(v["element"]["grows"] == v[other]["grows"]
                                                         for v in runs_cb.values())
            same &= ok
            rows.append({"c_per_m": c, "beta_s": beta, "word": w, "runs": runs_cb, "same": ok})
    delays = []
    for n in sorted((k for k in S["element"] if k.startswith("delay_")), key=lambda k: S["element"][k]["delay_ms"]):
        if n not in S[other]:
            continue
        e = {b: {**_steps(S[b][n]), **{k: v for k, v in rr._grow(S[b][n], th).items() if k in ("grows", "growth", "rms_N")}}
             for b in bounds}
        ok = e["element"]["grows"] == e[other]["grows"]
        same &= ok
        delays.append({"delay_ms": S["element"][n]["delay_ms"], "runs": e, "same": ok})
    both = [v for r in rows for v in r["runs"].values()] + [d["runs"] for d in delays]
    differ = sum(1 for v in both if v["element"]["dt_s"] != v[other]["dt_s"])
    out["stability"] = {"gain": rows, "delay": delays, "T1_met": bool(same),
                        "runs_compared": len(both), "runs_with_different_steps": differ}
    # T2: the Figure 5 explicit check
    t2 = True
    for key in sorted({r["model"] for r in shared if r["model"] != "stability"}):
        R = {b: {r["name"]: r for r in shared + by[b] if r["model"] == key} for b in bounds}
        tab = {b: rr.explicit_table(R[b], th, paper) for b in bounds}
        heads = []
        for head in ("upright", "supine"):
            n = f"fig5_{head}_cd"
            a, g = R["element"].get(n), R[other].get(n)
            if a is None or g is None:
                continue
            e = {"head": head, "element": _steps(a), other: _steps(g)}
            if a["status"] == "ok" and g["status"] == "ok":
                fa = {grp: rr._force(a, grp) for grp in ("GGP", "MH")}
                fg = {grp: rr._force(g, grp) for grp in ("GGP", "MH")}
                ca, cg = rr._cd(a), rr._cd(g)
                e.update(max_force_N={grp: [fa[grp], fg[grp]] for grp in fa},
                         force_rel_diff={grp: abs(fg[grp] - fa[grp]) / abs(fa[grp]) for grp in fa},
                         contour_mean_mm=[ca[0], cg[0]], contour_max_mm=[ca[1], cg[1]],
                         contour_diff_mm=[abs(cg[0] - ca[0]), abs(cg[1] - ca[1])])
                e["within"] = bool(max(e["force_rel_diff"].values()) <= FORCE_REL and max(e["contour_diff_mm"]) <= CONTOUR_MM)
            else:
                e["within"] = False
            t2 &= e["within"]
            heads.append(e)
        changed = {b: tab[b]["changed_verdicts"] for b in bounds}
        t2 &= not any(changed.values())
        out["explicit"][key] = {"heads": heads, "changed_verdicts": changed}
    out["T2_met"] = bool(t2)
    return out


def _row(cells, widths):
    return "  ".join(str(c).ljust(w) for c, w in zip(cells, widths))


def report(res) -> str:
    other = res.get("bound", "gershgorin")
    lines = []
    st = res["stability"]
    lines.append(f"stability study (coarse built-in tongue): T1 {'met' if st['T1_met'] else 'NOT met'}; "
                 f"{st['runs_with_different_steps']} of {st['runs_compared']} run pairs took different steps")
    w = (8, 7, 26, 28)
    lines.append(_row(("c [1/m]", "beta", f"word element / {other}", "auto dt at end [us] el / ge"), w))
    for r in st["gain"]:
        a = r["runs"].get("auto")
        dts = f"{1e6 * a['element']['dt_s']:.1f} / {1e6 * a[other]['dt_s']:.1f}" if a and a["element"]["dt_s"] else "-"
        lines.append(_row((r["c_per_m"], r["beta_s"], f"{r['word']['element']} / {r['word'][other]}", dts), w))
    for d in st["delay"]:
        e, g = d["runs"]["element"], d["runs"][other]
        lines.append(f"  delay {d['delay_ms']:>3} ms: grows {e['grows']} / {g['grows']}, growth {e['growth']:.3f} / "
                     f"{g['growth']:.3f}, dt {1e6 * (e['dt_s'] or 0):.1f} / {1e6 * (g['dt_s'] or 0):.1f} us, "
                     f"wall {e['wall_s']:.1f} / {g['wall_s']:.1f} s")
    lines.append(f"Figure 5 explicit check: T2 {'met' if res['T2_met'] else 'NOT met'}")
    for key, v in res["explicit"].items():
        for h in v["heads"]:
            if "force_rel_diff" not in h:
                lines.append(f"  {key} {h['head']}: status {h['element']['status']} / {h[other]['status']}")
                continue
            lines.append(f"  {key} {h['head']}: steps {h['element']['steps']} / {h[other]['steps']}, "
                         f"GGP {h['max_force_N']['GGP'][0]:.4f} / {h['max_force_N']['GGP'][1]:.4f} N, "
                         f"MH {h['max_force_N']['MH'][0]:.4f} / {h['max_force_N']['MH'][1]:.4f} N, "
                         f"contour mean {h['contour_mean_mm'][0]:.4f} / {h['contour_mean_mm'][1]:.4f} mm, "
                         f"max {h['contour_max_mm'][0]:.4f} / {h['contour_max_mm'][1]:.4f} mm, "
                         f"wall {h['element']['wall_s']:.1f} / {h[other]['wall_s']:.1f} s")
        lines.append(f"  {key} changed verdicts: {v['changed_verdicts']}")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--icp", help="the ICP geometry folder")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--gain-duration", type=float, default=0.5)
    ap.add_argument("--sweep-duration", type=float, default=0.3)
    ap.add_argument("--builtin-resolution", default="medium", choices=("coarse", "medium", "fine"))
    ap.add_argument("--no-delays", action="store_true", help="skip the delay sweep (its 0 ms run is the longest)")
    ap.add_argument("--bound", default="gershgorin", choices=OTHER_BOUNDS,
                    help="the stable-step bound compared with the element bound (default: gershgorin)")
    ap.add_argument("--out", help="default: scripts/results/gershgorin_paper_verdicts.json, or "
                    "gershgorin_current_paper_verdicts.json with --bound gershgorin_current")
    ap.add_argument("--raw", help="also pickle the raw runs to this file (not for the repository)")
    ap.add_argument("--from-raw", help="judge the runs pickled by --raw instead of running them again")
    args = ap.parse_args(argv)
    from tongue_fem.datasets import available_icp_source, icp_source_argument

    rp, rr = _load("reproduce_paper"), _load("reproduce_report")
    sources = {"builtin": ["mesh.source=builtin:tongue", f"mesh.resolution={args.builtin_resolution}"]}
    icp = icp_source_argument(args.icp) if args.icp else available_icp_source(os.environ.get("TONGUE_FEM_ICP_DIR"),
                                                                              DEFAULT_ICP)
    if icp:
        sources["icp"] = [f"mesh.source={icp}"]
    other = args.bound
    if args.out is None:
        args.out = str(ROOT / "scripts" / "results" / f"{other}_paper_verdicts.json")
    shared, by_bound = jobs(rp, sources, args.gain_duration, args.sweep_duration, not args.no_delays, other)
    every = shared + [j for b in ("element", other) for j in by_bound[b]]
    if args.from_raw:
        import pickle

        with open(args.from_raw, "rb") as fh:
            results, total, load = pickle.load(fh)
    else:
        print(f"{len(every)} runs ({len(shared)} backward Euler, shared), {args.jobs} at a time", flush=True)
        t0 = time.perf_counter()
        results = rp.run_pool(every, args.jobs)
        total = time.perf_counter() - t0
        load = os.getloadavg()[0]
        if args.raw:
            import pickle

            with open(args.raw, "wb") as fh:
                pickle.dump((results, total, load), fh)
    th = rp.thresholds()
    sh = [r for r in results if "bound" not in r]
    judged = judge(rr, th, rp.PAPER, sh, [r for r in results if "bound" in r], other)
    res = {"command": "python scripts/gershgorin_paper_verdicts.py"
           + (f" --bound {other}" if other != "gershgorin" else "")
           + (" --no-delays" if args.no_delays else "") + (f" --jobs {args.jobs}" if args.jobs != 2 else ""),
           "bound": other,
           "thresholds": {"force_rel": FORCE_REL, "contour_mm": CONTOUR_MM,
                          "written": "2026-12-24, before the runs" if other == "gershgorin"
                          else "2026-12-24 (round 14's, for gershgorin_current written in round 16), before its runs"},
           "reproduction_thresholds": th, "sources": sorted(sources), "builtin_resolution": args.builtin_resolution,
           "gain_duration_s": args.gain_duration, "sweep_duration_s": args.sweep_duration, "total_wall_s": total,
           "load_average_at_end": load, **judged, "T1_met": judged["stability"]["T1_met"]}
    text = report(res)
    print(text)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(res, indent=1, default=float)
    if icp and icp.startswith("icp:"):  # no path of this machine in the results
        text = text.replace(icp[4:], "$TONGUE_FEM_ICP_DIR")
    out.write_text(text, encoding="utf-8")
    print(f"wrote {out.relative_to(ROOT) if out.is_relative_to(ROOT) else out.name} in {total:.0f} s")


if __name__ == "__main__":
    main()
