"""Does the Gershgorin stable step still hold where the tongue deforms most? (issue 16, round 15)

``[time] stable_step = "gershgorin"`` (tongue_fem/gershgorin.py; the default ``"auto"`` on branch
proposal/gershgorin-default) bounds the elements' highest frequency by the Gershgorin row sums of
the lumped-mass system **at the reference geometry**, scaled by each cell's activation. What it
leaves out is the stiffening a large strain brings (the Yeoh C20 term, the F-bar pressure at a
compressed cell) and the contact and fiber tangents beyond their own bounds. The element bound
leaves them out too, but it sits 1.96x further from the assembly's frequency on the ICP tongue, so
the switch spends that hidden margin. This study runs scenes chosen for large strain, strong
activation and heavy contact with the Gershgorin bound at the preset's safety 0.9, and at a few
times takes the true highest frequency (Lanczos, the calibration's eigenvalue) of

* the elements' tangent at the current state, against the Gershgorin bound for the same
  activation (``ratio_elements``), and
* the whole tangent (springs, fibers, contact), against the bound the step was taken from
  (elements and components in quadrature; ``ratio_whole``).

A ratio above 1 means the bound no longer holds at that state; above 1 / safety = 1.11, a step of
0.9 x the bound is past the true limit. Thresholds, written before the first run (the session's
log): X1 every run ends ok (no instability, no inverted element); X2 at every mark the elements'
ratio <= 1. The largest ratios are reported (X3). Then (added after that run, which met both) the
scenes again and three at 20 g with each bound: the element bound, this one, and
``"gershgorin_current"`` (the bound at the current state; thresholds G1 / G2 in ``main``). Writes
scripts/results/bench_gershgorin_extremes.json (``--out``).

    python scripts/bench_gershgorin_extremes.py [--icp DIR] [--out FILE]
    python scripts/bench_gershgorin_extremes.py --cause   # then: the strong case's contact-cadence runs
    python scripts/bench_gershgorin_extremes.py --relaxation   # the strong case with al_relaxation < 1 (round 16)
    python scripts/bench_gershgorin_extremes.py --release   # the strong case with the contact's release (round 16)
"""
from __future__ import annotations

import argparse
import functools
import importlib.util
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_ICP = ROOT.parent / "shared" / "reference" / "artisynth_tongue" / "tongue3d" / "geometry"
SCENES = ROOT / "scenes" / "paper"
#: (name, scene file, duration [s], overrides beyond the source, the preset and the bound, marks [s])
CASES = (
    ("ICP fig5_upright (the paper scene)", "fig5_upright.toml", 1.0, [], (0.0, 0.1, 0.3, 1.0)),
    ("ICP fig5_supine at 5 g", "fig5_supine.toml", 0.5, ["gravity.acceleration=49.05"], (0.0, 0.1, 0.3, 0.5)),
    ("ICP strong commands: GGP, HG, STY, TRANS at 0.7 of rest", "fig5_upright.toml", 0.5,
     ["muscles.lambda={GGP = 0.7, HG = 0.7, STY = 0.7, TRANS = 0.7}"], (0.0, 0.1, 0.2, 0.3, 0.5)),
    ("built-in tongue, head down at 5 g (pressed on the palate)", "fig3_upright.toml", 0.5,
     ['gravity.head="head_down"', "gravity.acceleration=49.05"], (0.0, 0.1, 0.3, 0.5)),
)


#: the strains of 20 g (added after the first run; the last one, a collapse, is reported, not judged)
HARD = (
    ("ICP supine at 20 g", "fig3_supine.toml", 0.5, ["gravity.acceleration=196.2"], (0.1, 0.3, 0.5)),
    ("built-in tongue, head down at 20 g", "fig3_upright.toml", 0.5,
     ['gravity.head="head_down"', "gravity.acceleration=196.2"], (0.1, 0.3, 0.5)),
    ("built-in tongue, supine at 20 g (it collapses: 39 mm in 0.1 s)", "fig3_supine.toml", 0.3,
     ["gravity.acceleration=196.2"], (0.1, 0.2)),
)


@functools.cache
def _highest_frequency():
    """bench_stable_step_bound.highest_frequency (Lanczos, the calibration's eigenvalue), loaded once."""
    spec = importlib.util.spec_from_file_location("bench_stable_step_bound", ROOT / "scripts" / "bench_stable_step_bound.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.highest_frequency


def run_case(name: str, scene: str, duration: float, extra: list, marks: tuple, icp: str, bound: str = "gershgorin") -> dict:
    """One scene with ``bound`` ("element", "gershgorin" or "gershgorin_current"), the ratios and the
    Courant number at ``marks`` [s] (each row at the first step that reaches its mark). Their largest
    values are given over every mark and over the marks after t = 0: every ICP case starts from the
    same state, so a t = 0 mark sets the same largest value in each (0.711 and 0.640 with the
    Gershgorin bound) and says nothing of the scene."""
    from tongue_fem.build import build_model
    from tongue_fem.errors import SimulationError
    from tongue_fem.simulation import Simulation
    from tongue_fem.gershgorin import GershgorinBound
    from tongue_fem.stable_step import gershgorin_max_frequency, max_frequency

    highest_frequency = _highest_frequency()
    source = "builtin:tongue" if name.startswith("built-in") else f"icp:{icp}"
    b = build_model(SCENES / scene, [f"mesh.source={json.dumps(source)}", 'time.quality="paper"',
                                     f'time.stable_step="{bound}"'] + list(extra))
    m, integ = b.model, b.integrator
    ss = integ.stable_step
    gb = ss.gershgorin if ss.gershgorin is not None else GershgorinBound(m)  # the element runs: the bound beside
    todo = sorted(marks)
    rows = []

    def at_mark(sim, st):
        if todo and st.t >= todo[0] - 1e-12:
            mark = todo.pop(0)
            c = sim.control
            w_el = highest_frequency(m, m.element_tangent(st.x, c))
            w_all = highest_frequency(m, m.tangent(st, c))
            w_g = gb.frequency(c, st)[0]  # the reference-geometry bound ignores the state
            w_used = (max_frequency(m, c, ss.factor, st) if bound == "element"  # what the step is taken from
                      else gershgorin_max_frequency(m, c, gb, st))[0]
            disp = float(((st.x - m.X) ** 2).sum(axis=1).max() ** 0.5)
            rows.append({"mark_s": mark, "t_s": st.t, "dt_s": sim.dt, "max_activation_scale": float(c.element_scale.max()),
                         "max_displacement_m": disp, "true_elements_rad_s": w_el, "gershgorin_rad_s": w_g,
                         "ratio_elements": w_el / w_g, "true_whole_rad_s": w_all, "bound_in_use_rad_s": w_used,
                         "ratio_whole": w_all / w_used, "courant": w_all * sim.dt / 2.0})
            r = rows[-1]
            print(f"  t {st.t:5.3f} s: dt {sim.dt * 1e6:6.1f} us, s_max {r['max_activation_scale']:5.2f}, |u| "
                  f"{disp * 1e3:5.2f} mm; elements {w_el:6.0f} / Gershgorin {w_g:6.0f} rad/s = {r['ratio_elements']:.3f}"
                  + f"; whole {w_all:6.0f} / bound {w_used:6.0f} = {r['ratio_whole']:.3f}; Courant {r['courant']:.3f}", flush=True)
        return True

    sim = Simulation(m, integ, b.settings, duration=duration)
    sim.callbacks.append(at_mark)
    t0 = time.perf_counter()
    status, message = "ok", ""
    try:
        sim.run()
    except SimulationError as exc:
        status, message = exc.status or "error", str(exc)[:300]
    out = {"name": name, "bound": bound, "scene": f"scenes/paper/{scene}", "source": source.split(":")[0], "duration_s": duration,
           "overrides": list(extra), "status": status, "message": message, "steps": sim.steps_taken,
           "wall_s": time.perf_counter() - t0, "marks": rows,
           "max_ratio_elements": max(r["ratio_elements"] for r in rows) if rows else None,
           "max_ratio_whole": max(r["ratio_whole"] for r in rows) if rows else None,
           "max_courant": max(r["courant"] for r in rows) if rows else None}
    later = [r for r in rows if r["mark_s"] > 0.0]  # the t = 0 mark is taken after the first step
    for key in ("ratio_elements", "ratio_whole", "courant"):
        out[f"max_{key}_after_start"] = max(r[key] for r in later) if later else None
    print(f"{name} ({bound}): {status}, {sim.steps_taken} steps; largest ratio, elements {out['max_ratio_elements']:.3f}, "
          f"whole {out['max_ratio_whole']:.3f}; largest Courant number {out['max_courant']:.3f}"
          + (f" ({out['max_courant_after_start']:.3f} after the start)" if later else ""), flush=True)
    return out


def contact_cadence(icp: str, modes=("pressing", "quasi_static", "off"), more=()) -> dict:
    """The strong-commands case at fixed steps (the element bound's 24.9 us and gershgorin_current's
    45.1 us), 0.8 s, with the paper scenes' contact multipliers (updated every step while a node
    presses: ``al_update = "pressing"``), with the calm-gated ``"quasi_static"`` updates and with the
    multipliers held (``"off"``): is its instability the bound's or the multipliers' updates? (added
    after the comparison's runs)."""
    from tongue_fem.run import run_scene

    name, scene, _, extra, _ = CASES[2]
    rows = []
    for dt in (2.49e-5, 4.51e-5):
        for al in modes:
            ov = [f"mesh.source={json.dumps(f'icp:{icp}')}", 'time.quality="paper"', f"time.dt={dt!r}",
                  "time.allow_unstable=true", f'contact.al_update="{al}"', "output.contour=false"] + list(extra) + list(more)
            r = run_scene(str(SCENES / scene), duration=0.8, overrides=ov, write=False)
            c = r.summary.get("contact") or {}
            rows.append({"dt_s": dt, "al_update": al, "status": r.status, "t_end_s": r.summary.get("simulated_time"),
                         "message": r.message[:200],
                         "multiplier_releases": {k: v.get("multiplier_releases") for k, v in c.items()},
                         "max_penetration_m": {k: v.get("max_penetration_m") for k, v in c.items()}})
            print(f"  dt {dt * 1e6:5.1f} us, al_update {al:8s}: {r.status} at {rows[-1]['t_end_s']:.3f} s", flush=True)
    return {"case": name, "duration_s": 0.8, "runs": rows}


def release_cure(icp: str) -> dict:
    """Round 16: the strong case's stop is a soft-palate chatter (tongue_fem/reversal.py names its
    nodes): nodes 408 and 821 held lambda = 0.40 N at gap +1 mm, outside their target, with
    k = 10.8 N/m, so p = lambda - k g > 0 pushed them from 1 mm away, along the normal of whichever
    face was closest, which flipped every step. ``[contact] al_release = true`` (opt-in) releases
    such a node (lambda = 0 once g > FTOLN). Threshold written before the runs: C1, the cadence runs
    with ``pressing`` and ``quasi_static`` end ok to 0.8 s at both steps. Then (report) the 0.5 s
    case of G1 again with ``gershgorin_current``, the run that went unstable at 0.47 s."""
    cad = contact_cadence(icp, modes=("pressing", "quasi_static"), more=["contact.al_release=true"])
    c1 = all(r["status"] == "ok" for r in cad["runs"])
    name, scene, duration, extra, marks = CASES[2]
    g1 = run_case(name, scene, duration, list(extra) + ["contact.al_release=true"], marks, icp=icp,
                  bound="gershgorin_current")
    return {"case": cad["case"], "duration_s": cad["duration_s"], "runs": cad["runs"], "C1_met": c1,
            "g1_case_gershgorin_current": g1,
            "thresholds": "written before the runs (round 16): C1 the pressing and quasi_static runs end ok "
                          "to 0.8 s at 24.9 and 45.1 us"}


def relaxation_cure(icp: str, dts=(2.49e-5, 4.51e-5), relaxations=(1.0, 0.5, 0.25, 0.1), duration=0.8) -> dict:
    """Round 16: does an under-relaxed multiplier update, lambda <- lambda + r (p - lambda)
    (``[contact] al_relaxation = r``), cure the strong case's instability with the paper scenes'
    ``pressing`` updates, at the element bound's and gershgorin_current's steps? Thresholds written
    before the runs: R1, some r in {0.5, 0.25, 0.1} runs ok to 0.8 s at both steps; R2, at the
    largest such r the palate push-up test scene (tests/test_contact_tongue.py, the built-in
    tongue, the element step) keeps its largest penetration <= 1.05 FTOLN on every pair."""
    import sys

    from tongue_fem.run import run_scene

    name, scene, _, extra, _ = CASES[2]
    rows = []
    for dt in dts:
        for r_ in relaxations:
            ov = [f"mesh.source={json.dumps(f'icp:{icp}')}", 'time.quality="paper"', f"time.dt={dt!r}",
                  "time.allow_unstable=true", 'contact.al_update="pressing"', f"contact.al_relaxation={r_!r}",
                  "output.contour=false"] + list(extra)
            res = run_scene(str(SCENES / scene), duration=duration, overrides=ov, write=False)
            c = res.summary.get("contact") or {}
            rows.append({"dt_s": dt, "al_relaxation": r_, "status": res.status,
                         "t_end_s": res.summary.get("simulated_time"), "message": res.message[:200],
                         "max_penetration_m": {k: v.get("max_penetration_m") for k, v in c.items()},
                         "final_penetration_m": {k: v.get("final_penetration_m") for k, v in c.items()}})
            print(f"  dt {dt * 1e6:5.1f} us, al_relaxation {r_:4.2f}: {res.status} at {rows[-1]['t_end_s']:.3f} s",
                  flush=True)
    cured = [r_ for r_ in relaxations if r_ < 1.0
             and all(x["status"] == "ok" for x in rows if x["al_relaxation"] == r_)]
    r1 = bool(cured)
    push = None
    if r1:
        sys.path.insert(0, str(ROOT / "tests"))
        from test_contact_tongue import FTOLN, push_up_scene

        sc = push_up_scene("builtin:tongue", 0.5)
        sc["contact"]["al_relaxation"] = max(cured)
        sc["time"] = {"stable_step": "element"}
        res = run_scene(sc, write=False)
        c = res.summary["contact"]
        ratio = {k: c[k]["max_penetration_m"] / t for k, t in FTOLN.items()}
        push = {"al_relaxation": max(cured), "status": res.status, "max_penetration_over_ftoln": ratio,
                "final_penetration_over_ftoln": {k: c[k]["final_penetration_m"] / t for k, t in FTOLN.items()}}
        print(f"  push-up scene at al_relaxation {max(cured)}: {res.status}, largest penetration / FTOLN "
              f"{max(ratio.values()):.4f}", flush=True)
    r2 = bool(push and push["status"] == "ok" and max(push["max_penetration_over_ftoln"].values()) <= 1.05)
    return {"case": name, "duration_s": duration, "al_update": "pressing", "runs": rows, "cured_by": cured,
            "push_up_at_largest_cure": push, "R1_met": r1, "R2_met": r2,
            "thresholds": "written before the runs (round 16): R1 some r in {0.5, 0.25, 0.1} ok to 0.8 s at both "
                          "steps; R2 at the largest such r the push-up scene's largest penetration <= 1.05 FTOLN"}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--icp", default=None, help="the ICP geometry directory (default: TONGUE_FEM_ICP_DIR or the reference copy)")
    ap.add_argument("--out", default=str(ROOT / "scripts" / "results" / "bench_gershgorin_extremes.json"))
    ap.add_argument("--cause", action="store_true", help="only the strong case's contact-cadence runs, added to --out")
    ap.add_argument("--relaxation", action="store_true",
                    help="only the strong case with under-relaxed multiplier updates (round 16), added to --out")
    ap.add_argument("--release", action="store_true",
                    help="only the strong case with the contact's release of nodes held off their target (round 16), added to --out")
    a = ap.parse_args()
    icp = Path(a.icp or os.environ.get("TONGUE_FEM_ICP_DIR") or DEFAULT_ICP)
    if not (icp / "tongue.elem").is_file():
        print("this study needs the ICP model (--icp or TONGUE_FEM_ICP_DIR)")
        return 1
    if a.cause or a.relaxation or a.release:
        out = Path(a.out)
        res = json.loads(out.read_text())
        if a.cause:
            res["strong_case_contact_cadence"] = contact_cadence(str(icp))
        if a.relaxation:
            res["strong_case_relaxation"] = relaxation_cure(str(icp))
        if a.release:
            res["strong_case_release"] = release_cure(str(icp))
        out.write_text(json.dumps(res, indent=1) + "\n")
        print(f"wrote {out.relative_to(ROOT) if out.is_relative_to(ROOT) else out}")
        return 0
    runs = []
    for case in CASES:
        print(case[0], flush=True)
        runs.append(run_case(*case, icp=str(icp)))
    # added after the first run (round 15): 20 g, where the reference-geometry bound went unstable,
    # with each of the three bounds; thresholds written before the gershgorin_current runs: G1 the
    # four cases above and the first two below end ok with it, G2 its Courant number w x dt / 2 <= 1
    # at every mark (the whole tangent's true highest frequency at that state)
    compare = []
    for case in CASES + HARD:
        for bound in ("element", "gershgorin", "gershgorin_current"):
            if bound == "gershgorin" and case in CASES:
                continue  # the runs above
            print(f"{case[0]}, {bound}", flush=True)
            compare.append(run_case(*case, icp=str(icp), bound=bound))
    current = [r for r in compare if r["bound"] == "gershgorin_current" and r["name"] != HARD[-1][0]]
    verdict = {"X1_every_run_ok": all(r["status"] == "ok" for r in runs),
               "X2_elements_bound_holds_at_every_mark": all(r["max_ratio_elements"] is not None and r["max_ratio_elements"] <= 1.0
                                                            for r in runs),
               "X3_largest_ratio_elements": max(r["max_ratio_elements"] or 0.0 for r in runs),
               "X3_largest_ratio_whole": max(r["max_ratio_whole"] or 0.0 for r in runs),
               "G1_gershgorin_current_every_run_ok": all(r["status"] == "ok" for r in current),
               "G2_gershgorin_current_courant_at_most_1": all(r["max_courant"] is not None and r["max_courant"] <= 1.0
                                                             for r in current),
               "status_by_bound": {f"{r['name']} / {r['bound']}": r["status"] for r in runs + compare},
               # report only: the largest Courant number of each bound's runs, t = 0 marks left out
               "largest_courant_after_start_by_bound": {
                   bnd: max(r["max_courant_after_start"] for r in runs + compare
                            if r["bound"] == bnd and r["max_courant_after_start"] is not None)
                   for bnd in ("element", "gershgorin", "gershgorin_current")}}
    print("verdict:", verdict)
    res = {"bound": 'time.stable_step = "gershgorin", time.quality = "paper" (safety 0.9)',
           "icp": "$TONGUE_FEM_ICP_DIR", "runs": runs, "compare_bounds": compare, "verdict": verdict}
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=1) + "\n")
    print(f"wrote {out.relative_to(ROOT) if out.is_relative_to(ROOT) else out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
