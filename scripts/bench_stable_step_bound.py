"""How conservative the explicit stable step is: the element-by-element bound against the assembled
system's highest natural frequency (issue 16, the paper loop).

The central-difference step (``dt = "auto"``) is safety x 2 / w, w the element bound of
``tongue_fem.stable_step.max_frequency`` (each cell's calibrated 2 c_d / L with its activation
scale, DESIGN.md) with the components' bounds added in quadrature. This script compares, for the
ICP tongue (and the built-in one) with the Figure 5 scene's `paper` preset:

* at the reference state: the element bound, the highest frequency of M^-1/2 K_el M^-1/2 on the free
  degrees of freedom (Lanczos, the calibration's own eigenvalue) and their ratio;
* during the scene (``--duration``, default 1 s; 0 skips): at a few times, the bound in use, the
  step it gives, the true highest frequency of the current elements' tangent and of the whole
  tangent (components included), and the step 2 / w would allow with the components' bounds kept.

It changes nothing in the run (the same numbers as `tongue-sim run`); it measures the margin a
tighter bound could take. ``--dt-study`` adds what the step costs in accuracy: the ICP scene at the
preset's safety 0.9 and at 0.45 (half the step), with its contact, with its contact's augmented-
Lagrangian multipliers never updated (``al_update = "off"``: a pure penalty) and without its contact
pairs, and the largest nodal distance between the two final states of each. Writes scripts/results/bench_stable_step_bound.json (``--out``).
``--gershgorin`` instead measures the opt-in ``time.stable_step = "gershgorin"`` bound
(tongue_fem.gershgorin): its steps and final state against the default's and a half-step
reference (:func:`gershgorin_study`), and with ``--all-scenes`` every paper scene with either bound
(:func:`gershgorin_scenes`), into scripts/results/bench_stable_step_gershgorin.json; with
``--held-multipliers`` the Figure 5 study with the contact multipliers never updated, into
scripts/results/bench_stable_step_gershgorin_held.json (is the option's accuracy cost the
multipliers' once-a-step update?). ``--contact-overshoot``: the built-in tongue pressed on the palate
(tests/test_contact_tongue.py's scene) with either bound at three safeties, how far a transient
penetration goes past FTOLN against the step (:func:`contact_overshoot`).

    python scripts/bench_stable_step_bound.py [--icp DIR] [--duration 1.0] [--builtin] [--dt-study]
    python scripts/bench_stable_step_bound.py --gershgorin [--all-scenes] [--held-multipliers] [--icp DIR] [--duration 1.0]
    python scripts/bench_stable_step_bound.py --contact-overshoot
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_ICP = ROOT.parent / "shared" / "reference" / "artisynth_tongue" / "tongue3d" / "geometry"
SCENE = ROOT / "scenes" / "paper" / "fig5_upright.toml"
MARKS = (0.0, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0)


def highest_frequency(model, K) -> float:
    """The assembled system's highest natural frequency [rad/s] for the stiffness K: the stable-step
    calibration's own eigenvalue (``tongue_fem.stable_step``), to 1e-8, of K's symmetric part (the
    whole tangent's contact and fiber terms need not be symmetric)."""
    from tongue_fem.stable_step import largest_eigenvalue, mass_scaled_free

    A = mass_scaled_free(model, K)
    return float(np.sqrt(largest_eigenvalue((0.5 * (A + A.T)).tocsr(), tol=1e-8)))


def study(source: str, duration: float) -> dict:
    from tongue_fem.build import build_model
    from tongue_fem.simulation import Simulation
    from tongue_fem.stable_step import element_frequency, max_frequency

    b = build_model(SCENE, [f"mesh.source={json.dumps(source)}", 'time.quality="paper"'])
    m, integ = b.model, b.integrator
    ss = integ.stable_step
    ctrl0 = m.passive_control()
    w_el, _ = element_frequency(m, ctrl0, ss.factor)
    w_true = highest_frequency(m, m.element_tangent(m.X, ctrl0))
    from tongue_fem.gershgorin import GershgorinBound

    gb = GershgorinBound(m)  # the opt-in bound's value beside (the run keeps the scene's own bound)
    w_g = gb.frequency(ctrl0)[0]
    out = {"source": source.split(":")[0], "n_nodes": m.n_nodes, "n_cells": m.n_cells, "factor": ss.factor,
           "reference": {"element_bound_rad_s": w_el, "assembled_rad_s": w_true, "ratio": w_el / w_true,
                         "gershgorin_bound_rad_s": w_g},
           "during_run": []}
    print(f"{out['source']}: {m.n_nodes} nodes; reference state: element bound {w_el:.0f} rad/s, assembled "
          f"{w_true:.0f} rad/s (ratio {w_el / w_true:.2f}, calibration factor {ss.factor:.3f})")
    if duration <= 0:
        return out
    marks = [t for t in MARKS if t <= duration + 1e-12]
    sim = Simulation(m, integ, b.settings, duration=duration)

    def at_mark(s, st):
        if marks and st.t >= marks[0] - 1e-12:
            marks.pop(0)
            c = s.control
            w_used, src, idx = max_frequency(m, c, ss.factor, st)
            comps = {cc.name: float(cc.max_frequency(m, c, st)) for cc in m.components}
            w_el_t = highest_frequency(m, m.element_tangent(st.x, c))
            w_all_t = highest_frequency(m, m.tangent(st, c))
            w_tight = float(np.sqrt(w_el_t ** 2 + sum(v ** 2 for v in comps.values())))
            row = {"t_s": st.t, "dt_s": s.dt, "bound_rad_s": w_used, "bound_set_by": src if src != "element" else f"element {idx}",
                   "max_activation_scale": float(c.element_scale.max()), "true_elements_rad_s": w_el_t,
                   "true_tangent_rad_s": w_all_t, "components_rad_s": comps,
                   "gershgorin_bound_rad_s": gb.frequency(c)[0],
                   "dt_from_true_elements_and_component_bounds_s": b.settings.safety * 2.0 / w_tight}
            out["during_run"].append(row)
            print(f"  t {st.t:5.3f} s: dt {s.dt * 1e6:6.1f} us from {w_used:6.0f} rad/s ({row['bound_set_by']}); "
                  f"true: elements {w_el_t:5.0f}, whole tangent {w_all_t:5.0f} rad/s; components "
                  + ", ".join(f"{k} {v:.0f}" for k, v in comps.items() if v > 0)
                  + f" -> {row['dt_from_true_elements_and_component_bounds_s'] * 1e6:5.1f} us")
        return True

    sim.callbacks.append(at_mark)
    sim.run()
    return out


def dt_study(source: str, duration: float) -> dict:
    """Final states at safety 0.9 and 0.45 with the scene's contact, with its multipliers never updated
    and without it (a copy of the scene without its [contact] table, in a temporary directory); the
    largest nodal distance between the two of each."""
    import tempfile
    import time

    from tongue_fem.build import build_model
    from tongue_fem.simulation import Simulation

    text = SCENE.read_text()
    i = text.index("[contact]")
    j = text.index("\n[", i + 1)
    out = {"duration_s": duration}
    with tempfile.TemporaryDirectory() as d:
        nocontact = Path(d) / "fig5_upright_no_contact.toml"
        nocontact.write_text(text[:i] + text[j + 1:])
        for label, scene, extra in (("with contact", SCENE, []),
                                    ("with contact, multipliers never updated", SCENE, ['contact.al_update="off"']),
                                    ("without contact", nocontact, [])):
            runs = {}
            for safety in (0.9, 0.45):
                b = build_model(scene, [f"mesh.source={json.dumps(source)}", 'time.quality="paper"', f"time.safety={safety}"]
                                + extra)
                sim = Simulation(b.model, b.integrator, b.settings, duration=duration)
                t0 = time.perf_counter()
                sim.run()
                runs[safety] = (sim.state.x.copy(), sim.steps_taken, time.perf_counter() - t0, sim.max_displacement)
            diff = float(np.max(np.linalg.norm(runs[0.9][0] - runs[0.45][0], axis=1)))
            out[label] = {"steps": {str(k): v[1] for k, v in runs.items()}, "wall_s": {str(k): v[2] for k, v in runs.items()},
                          "max_displacement_m": runs[0.45][3], "final_state_max_nodal_difference_m": diff}
            print(f"dt study, {label}: safety 0.9 ({runs[0.9][1]} steps) against 0.45 ({runs[0.45][1]}): final "
                  f"states {diff * 1e3:.5f} mm apart (largest displacement {runs[0.45][3] * 1e3:.3f} mm)")
    return out


HELD_MM = 1e-3  # mm: gershgorin_study's threshold with the multipliers held (its docstring)


def gershgorin_study(source: str, duration: float, extra_overrides=()) -> dict:
    """The speed / accuracy trade of ``time.stable_step = "gershgorin"``: the scene with the default
    element bound and with the Gershgorin bound (both at the preset's safety 0.9), against a
    reference at half the default's step (the element bound at safety 0.45); steps, loop seconds
    (one process, the runs one after another; the speed verdict is bench_speed.py's
    ``paper_gershgorin`` phase) and the largest nodal distance of each final state from the
    reference's. Thresholds, written before the runs: the Gershgorin run's distance within 3x
    the default's, and at most 1 % of the largest displacement.

    ``extra_overrides`` go to every run (``--held-multipliers``: ``contact.al_update = "off"``, the
    contact a pure penalty at the start's multipliers). Threshold of that study, written before its
    run (round 14): both bounds' final states within HELD_MM = 1e-3 mm of the reference's, i.e. with
    the multipliers' once-a-step update taken out, the step no longer matters at either bound (round
    10's dt study found 2e-5-3e-5 mm for the default)."""
    import time

    from tongue_fem.build import build_model
    from tongue_fem.simulation import Simulation

    runs = {}
    for label, extra in (("element, safety 0.9 (default)", ['time.stable_step="element"', "time.safety=0.9"]),
                         ("gershgorin, safety 0.9", ['time.stable_step="gershgorin"', "time.safety=0.9"]),
                         ("reference: element, safety 0.45", ['time.stable_step="element"', "time.safety=0.45"])):
        b = build_model(SCENE, [f"mesh.source={json.dumps(source)}", 'time.quality="paper"'] + extra
                        + list(extra_overrides))
        Simulation(b.model, b.integrator, b.settings, duration=5e-4).run()  # kernels loaded
        sim = Simulation(b.model, b.integrator, b.settings, duration=duration)
        t0 = time.perf_counter()
        sim.run()
        runs[label] = {"x": sim.state.x.copy(), "steps": sim.steps_taken, "loop_s": time.perf_counter() - t0,
                       "dt_last_s": sim.dt, "dt_min_s": sim.dt_min, "max_displacement_m": sim.max_displacement,
                       "set_by_at_end": sim.dt_source}
    ref = runs["reference: element, safety 0.45"]
    out = {"duration_s": duration, "extra_overrides": list(extra_overrides), "runs": {}}
    for label, r in runs.items():
        d = float(np.max(np.linalg.norm(r["x"] - ref["x"], axis=1)))
        out["runs"][label] = {k: v for k, v in r.items() if k != "x"} | {"final_state_max_nodal_distance_from_reference_m": d,
                                                                      "loop_s_per_simulated_s": r["loop_s"] / duration}
        print(f"{label:34s} {r['steps']:6d} steps, loop {r['loop_s'] / duration:6.2f} s per s, dt {r['dt_last_s'] * 1e6:6.1f} us "
              f"(end: {r['set_by_at_end']}), final state {d * 1e3:.5f} mm from the reference")
    e = out["runs"]["element, safety 0.9 (default)"]["final_state_max_nodal_distance_from_reference_m"]
    g = out["runs"]["gershgorin, safety 0.9"]["final_state_max_nodal_distance_from_reference_m"]
    out["verdict"] = {"gershgorin_within_3x_the_default_distance": bool(g <= 3 * e),
                      "gershgorin_within_1_percent_of_the_largest_displacement": bool(g <= 0.01 * ref["max_displacement_m"]),
                      "steps_ratio_default_over_gershgorin": runs["element, safety 0.9 (default)"]["steps"]
                      / runs["gershgorin, safety 0.9"]["steps"]}
    if extra_overrides:
        out["verdict"]["both_within_held_mm_of_the_reference"] = bool(max(e, g) <= HELD_MM * 1e-3)
    print("verdict:", out["verdict"])
    return out


def gershgorin_scenes(source: str) -> dict:
    """Every paper scene (scenes/paper/*.toml, ``paper`` preset, each its own duration) with the
    element bound, with ``time.stable_step = "gershgorin"`` and at half the element bound's step
    (safety 0.45, the reference): status, steps, loop seconds, the largest nodal distance between
    the first two final states and of each from the reference's. Thresholds, written before the
    runs: the same status in every scene; final states within 0.05 mm of each other (3x the
    Figure 5 default's own distance from a half-step run, 0.016 mm) where both ran to the end
    (a first run without the references missed it in fig3_supine, 0.114 mm, and fig5_supine,
    0.070 mm, so the references were added, with the Figure 5 study's threshold:) and the
    Gershgorin run within 3x the default's distance from the reference in every scene."""
    import time

    from tongue_fem.build import build_model
    from tongue_fem.errors import SimulationError
    from tongue_fem.simulation import Simulation

    rows = {}
    for scene in sorted((ROOT / "scenes" / "paper").glob("*.toml")):
        runs = {}
        for bound, safety in (("element", 0.9), ("gershgorin", 0.9), ("reference", 0.45)):
            b = build_model(scene, [f"mesh.source={json.dumps(source)}", 'time.quality="paper"',
                                    f'time.stable_step="{"element" if bound == "reference" else bound}"',
                                    f"time.safety={safety}"])
            sim = Simulation(b.model, b.integrator, b.settings)
            t0 = time.perf_counter()
            status, message = "ok", ""
            try:
                sim.run()
            except SimulationError as exc:
                status, message = exc.status, str(exc)[:200]
            runs[bound] = {"status": status, "message": message, "steps": sim.steps_taken, "t_end_s": sim.state.t,
                           "loop_s": time.perf_counter() - t0, "max_displacement_m": sim.max_displacement,
                           "x": sim.state.x.copy()}
        e, g, r = runs["element"], runs["gershgorin"], runs["reference"]

        def dist(a, b):
            return float(np.max(np.linalg.norm(a["x"] - b["x"], axis=1))) if a["status"] == b["status"] == "ok" else None

        d, de, dg = dist(e, g), dist(e, r), dist(g, r)
        rows[scene.stem] = {k: {kk: vv for kk, vv in v.items() if kk != "x"} for k, v in runs.items()}
        rows[scene.stem].update({"final_state_max_nodal_distance_m": d, "element_from_reference_m": de,
                                 "gershgorin_from_reference_m": dg})
        mm = lambda v: f"{v * 1e3:.4f}" if v is not None else "-"  # noqa: E731
        print(f"{scene.stem:12s} element {e['status']:8s} {e['steps']:6d} steps {e['loop_s']:6.1f} s | gershgorin "
              f"{g['status']:8s} {g['steps']:6d} steps {g['loop_s']:6.1f} s | {mm(d)} mm apart; from the half-step "
              f"reference ({r['steps']} steps): element {mm(de)}, gershgorin {mm(dg)} mm (largest displacement "
              f"{r['max_displacement_m'] * 1e3:.3f} mm)", flush=True)
    same = all(r["element"]["status"] == r["gershgorin"]["status"] for r in rows.values())
    close = all(r["final_state_max_nodal_distance_m"] is None or r["final_state_max_nodal_distance_m"] <= 5e-5
                for r in rows.values())
    within = all(r["gershgorin_from_reference_m"] is None or r["element_from_reference_m"] is None
                 or r["gershgorin_from_reference_m"] <= 3 * r["element_from_reference_m"] for r in rows.values())
    out = {"scenes": rows, "verdict": {"same_status_in_every_scene": same, "final_states_within_0p05_mm": close,
                                       "gershgorin_within_3x_the_default_distance_from_the_reference": within}}
    print("verdict:", out["verdict"])
    return out


OVERSHOOT_RUNS = (("element", 0.45), ("element", 0.7), ("element", 0.9), ("gershgorin", 0.45), ("gershgorin", 0.7),
                  ("gershgorin", 0.9))


def contact_overshoot() -> dict:
    """How far a transient penetration goes past FTOLN against the step: the built-in tongue pressed
    on the hard palate (tests/test_contact_tongue.py's scene: coarse, head down, 0.5 s, multipliers
    updated every step while a node presses) with either bound at safety 0.45, 0.7 and 0.9; steps,
    the last dt, the largest and the final penetration of the hard palate over its FTOLN.
    Thresholds, written before this function's first run (after a one-off run in round 14 had shown
    the numbers): the largest overshoot increases with the step over the six runs, and the default
    (element bound, safety 0.9) stays within the test's 5 %."""
    import importlib.util

    from tongue_fem.run import run_scene

    spec = importlib.util.spec_from_file_location("test_contact_tongue", ROOT / "tests" / "test_contact_tongue.py")
    scenes = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(scenes)
    ftoln = scenes.FTOLN["hard_palate"]
    rows = []
    for bound, safety in OVERSHOOT_RUNS:
        sc = scenes.push_up_scene("builtin:tongue", 0.5)
        sc["time"] = {"stable_step": bound, "safety": safety}
        res = run_scene(sc, write=False)
        c = res.summary["contact"]["hard_palate"]
        rows.append({"bound": bound, "safety": safety, "status": res.status, "steps": res.summary["steps"],
                     "dt_s": res.summary["dt"], "max_penetration_over_ftoln": c["max_penetration_m"] / ftoln,
                     "final_penetration_over_ftoln": c["final_penetration_m"] / ftoln})
        r = rows[-1]
        print(f"{bound:10s} safety {safety:4.2f}: {r['steps']:5d} steps, dt {r['dt_s'] * 1e6:6.1f} us, largest penetration "
              f"{r['max_penetration_over_ftoln']:.4f} FTOLN, final {r['final_penetration_over_ftoln']:.4f}")
    by_dt = sorted(rows, key=lambda r: r["dt_s"])
    default = next(r for r in rows if r["bound"] == "element" and r["safety"] == 0.9)
    verdict = {"overshoot_increases_with_the_step": all(a["max_penetration_over_ftoln"] < b["max_penetration_over_ftoln"]
                                                        for a, b in zip(by_dt, by_dt[1:])),
               "default_within_5_percent": bool(default["max_penetration_over_ftoln"] <= 1.05)}
    print("verdict:", verdict)
    return {"scene": "tests/test_contact_tongue.py push_up_scene('builtin:tongue', 0.5)", "runs": rows, "verdict": verdict}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--icp", default=None, help="the ICP geometry directory (default: TONGUE_FEM_ICP_DIR or the reference copy)")
    ap.add_argument("--duration", type=float, default=1.0, help="simulated seconds of the Figure 5 paper scene (0: reference only)")
    ap.add_argument("--builtin", action="store_true", help="also the built-in tongue")
    ap.add_argument("--dt-study", action="store_true", help="also the final states at half the step, with and without contact")
    ap.add_argument("--gershgorin", action="store_true", help="only the speed / accuracy trade of time.stable_step = "
                    "\"gershgorin\" (writes bench_stable_step_gershgorin.json unless --out)")
    ap.add_argument("--all-scenes", action="store_true", help="with --gershgorin: also every paper scene, element "
                    "bound against the Gershgorin bound")
    ap.add_argument("--held-multipliers", action="store_true", help="with --gershgorin: the contact multipliers "
                    "never updated (contact.al_update = \"off\"; writes bench_stable_step_gershgorin_held.json unless --out)")
    ap.add_argument("--contact-overshoot", action="store_true", help="only the palate contact's overshoot past FTOLN "
                    "against the step, either bound (writes bench_stable_step_contact_overshoot.json unless --out)")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    if a.contact_overshoot:
        out = Path(a.out or ROOT / "scripts" / "results" / "bench_stable_step_contact_overshoot.json")
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(contact_overshoot(), indent=1) + "\n")
        print(f"wrote {out.relative_to(ROOT) if out.is_relative_to(ROOT) else out}")
        return 0
    icp = Path(a.icp or os.environ.get("TONGUE_FEM_ICP_DIR") or DEFAULT_ICP)
    sources = ([f"icp:{icp}"] if (icp / "tongue.elem").is_file() else []) + (["builtin:tongue"] if a.builtin or not
                                                                               (icp / "tongue.elem").is_file() else [])
    if a.gershgorin:
        if not (sources and sources[0].startswith("icp:")):
            print("the Gershgorin study needs the ICP model (--icp or TONGUE_FEM_ICP_DIR)")
            return 1
        held = ['contact.al_update="off"'] if a.held_multipliers else []
        res = {"scene": "scenes/paper/fig5_upright.toml, time.quality = paper",
               "gershgorin_study_icp": gershgorin_study(sources[0], a.duration if a.duration > 0 else 1.0, held)}
        if a.all_scenes:
            res["gershgorin_paper_scenes_icp"] = gershgorin_scenes(sources[0])
        name = "bench_stable_step_gershgorin_held.json" if held else "bench_stable_step_gershgorin.json"
        out = Path(a.out or ROOT / "scripts" / "results" / name)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(res, indent=1) + "\n")
        print(f"wrote {out.relative_to(ROOT) if out.is_relative_to(ROOT) else out}")
        return 0
    a.out = a.out or str(ROOT / "scripts" / "results" / "bench_stable_step_bound.json")
    res = {"scene": "scenes/paper/fig5_upright.toml, time.quality = paper", "studies": [study(s, a.duration) for s in sources]}
    if a.dt_study and sources and sources[0].startswith("icp:"):
        res["dt_study_icp"] = dt_study(sources[0], a.duration if a.duration > 0 else 1.0)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(res, indent=1) + "\n")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
