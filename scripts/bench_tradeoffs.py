"""Speed against accuracy, knob by knob, on the built-in tongue.

Two scenes, shortened to fit the budget (default 0.1 s of simulated time instead of 1 s; the
paper's Figure 5 is a 1 s hold -- the errors below are those of the first 0.1 s, dominated by the
gravity sag and the onset of the lambda feedback after its 15 ms delay):

* ``gravity``: the passive tongue hanging from its jaw, tongue_fixed and hyoid attachment nodes
  under gravity, paper damping (alpha 10, beta 0.7), no hyoid, muscles or contact;
* ``fig5``: scenes/paper/fig5_upright.toml (lambda GGP 0.97, MH 0.90, hyoid, three contact pairs).

Reference: the finest affordable setting, medium resolution, fbar, safety 0.5 (dt = 0.5 x the
stable limit); its own convergence is shown by ``ref_half_dt`` (safety 0.25). The fine resolution
is not affordable within the budget on 2 shared cores.

Each case changes one knob from the ``paper`` setting (medium, fbar, safety 0.9) -- or from coarse
for the resolution-related ones -- and runs in its own subprocess (peak RSS = ru_maxrss of that
child; it includes ~0.2 GB of Python/NumPy/numba baseline, reported as ``baseline_rss_mb``).

Errors against the reference, at the final time:
* ``landmark_mm``: max over 5 landmarks (tip, dorsum, blade, root, midsagittal centroid: the nodes
  nearest to fixed coordinates taken on the medium mesh, so that coarse and medium compare) of
  |u_case - u_ref| [mm] -- the metric used across resolutions;
* ``midsag_mm``: max over nodes with |y| < 1 mm of |x_case - x_ref| [mm] (same mesh only);
* ``max_nodal_mm``: max over all nodes of |x_case - x_ref| [mm] (same mesh only);
* ``ggp_force_err_N``, ``mh_force_err_N``: |force at the final time - the reference's| (fig5; the
  maximal force measured nothing here: with the former step commands it was the t = 0 value,
  identical in every case on one mesh, and with the shifted commands it is reached at the end of
  the 0.1 s window anyway).
Cost: ``wall_s_per_sim_s`` of the time loop (build excluded, reported as build_s), cpu_s_per_sim_s
(process CPU time: robust to the other jobs on the machine), peak RSS [MB].

Usage: python scripts/bench_tradeoffs.py [--duration 0.1] [--only gravity|fig5] [--no-plot]
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FIG5 = ROOT / "scenes/paper/fig5_upright.toml"
C10 = 1037.0

GRAVITY = {"scene": {"name": "gravity"}, "mesh": {"source": "builtin:tongue", "resolution": "medium", "formulation": "fbar"},
           "gravity": {}, "damping": {"alpha": 10.0, "beta": 0.7}, "time": {"safety": 0.9}}

# label -> (overrides relative to the paper setting, description)
CASES = {
    "reference": (["time.safety=0.5"], "medium fbar, 0.5 x stable step"),
    "ref_half_dt": (["time.safety=0.25"], "reference with the step halved (its convergence)"),
    "paper": ([], "medium fbar, safety 0.9 (QUALITY_PRESETS paper)"),
    "medium_full": (["mesh.formulation='full'"], "hex formulation full (2x2x2)"),
    "medium_reduced": (["mesh.formulation='reduced'"], "hex formulation reduced (1 point + hourglass)"),
    "medium_mass_scaling_2x": (["time.mass_scaling_dt=MS2"], "selective mass scaling to 2 x the stable step"),
    "medium_mass_scaling_4x": (["time.mass_scaling_dt=MS4"], "selective mass scaling to 4 x the stable step"),
    "medium_gershgorin": (["time.stable_step='gershgorin'"], "the opt-in Gershgorin stable-step bound (issue 16, round 13)"),
    "medium_K_over_mu_50": ([f"material.bulk_modulus={100 * C10}"], "K/mu = 50 (default K = 10 C10 is K/mu = 5): a model change"),
    "coarse_fbar": (["mesh.resolution='coarse'"], "coarse resolution"),
    "coarse_fbar_safety0.5": (["mesh.resolution='coarse'", "time.safety=0.5"], None),
    "coarse_reduced": (["mesh.resolution='coarse'", "mesh.formulation='reduced'"], "QUALITY_PRESETS preview"),
    "coarse_full": (["mesh.resolution='coarse'", "mesh.formulation='full'"], None),
    "coarse_K_over_mu_500": (["mesh.resolution='coarse'", f"material.bulk_modulus={1000 * C10}"], "K/mu = 500 on coarse (cost of stiffness)"),
    "coarse_mass_scaling_2x": (["mesh.resolution='coarse'", "time.mass_scaling_dt=MS2"], None),
    "backward_euler_10ms": (["time.integrator='backward_euler'", "time.dt=0.01"], "implicit backward Euler, dt 10 ms"),
    "backward_euler_2ms": (["time.integrator='backward_euler'", "time.dt=0.002"], "implicit backward Euler, dt 2 ms"),
    "damping_explicit": (["damping.beta_treatment='explicit'"], "beta K0 explicit: damped limit (not run if its step is tiny)"),
    "contact_off": (["DROP.contact"], "fig5 without the contact pairs"),
}
FIG5_ONLY = {"contact_off"}

LANDMARK_NAMES = ["tip", "dorsum", "blade", "root", "midsag_centroid"]


def _landmark_coords(X, free):
    """Fixed coordinates on a mesh (the medium reference): tip (most anterior midsagittal free node), dorsum
    (highest), blade (highest of the anterior third), root (most posterior at mid height), centroid."""
    mid = free & (np.abs(X[:, 1]) < 2e-3)
    P = X[mid]
    tip = P[np.argmin(P[:, 0])]
    dorsum = P[np.argmax(P[:, 2])]
    x0, x1 = P[:, 0].min(), P[:, 0].max()
    ant = P[P[:, 0] < x0 + (x1 - x0) / 3]
    blade = ant[np.argmax(ant[:, 2])]
    zmid = 0.5 * (P[:, 2].min() + P[:, 2].max())
    band = P[np.abs(P[:, 2] - zmid) < 0.15 * (P[:, 2].max() - P[:, 2].min())]
    root = band[np.argmax(band[:, 0])]
    cen = P.mean(0)
    return np.array([tip, dorsum, blade, root, cen])


# ------------------------------------------------------------------------------------------ child
def run_case(scene_name, label, duration, out_npz):
    import tracemalloc  # noqa: F401  (RSS is used; tracemalloc would slow the loop)

    from tongue_fem.build import build_model
    from tongue_fem.scene import load_scene
    from tongue_fem.simulation import Simulation
    from tongue_fem.run import _muscle_summary

    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    ov = list(CASES[label][0])
    base = FIG5 if scene_name == "fig5" else GRAVITY
    drop = [o[5:] for o in ov if o.startswith("DROP.")]
    ov = [o for o in ov if not o.startswith("DROP.")]
    if drop or any("MS" in o for o in ov):
        # raw scene dict (SceneConfig.to_dict() does not round-trip through validation: gravity.direction = None)
        import copy
        import tomllib

        raw = copy.deepcopy(GRAVITY) if scene_name == "gravity" else tomllib.loads(FIG5.read_text())
        for d in drop:
            raw.pop(d, None)
        plain = [o for o in ov if "MS" not in o]
        if any("MS" in o for o in ov):
            probe = build_model(raw, plain or None)
            lim = probe.integrator.stable_dt(probe.model.passive_control())[0]
            for o in ov:
                if "MS" in o:
                    plain.append(f"time.mass_scaling_dt={float(o.split('MS')[1]) * lim!r}")
            del probe
        base, ov = raw, plain
    ov.append(f"scene.duration={duration!r}")
    t0 = time.perf_counter()
    built = build_model(base, ov)
    t_build = time.perf_counter() - t0
    m = built.model
    integ = built.integrator
    rec = {"scene": scene_name, "case": label, "n_nodes": m.n_nodes, "n_hex": int(m.mesh.n_cells("hex8")),
           "formulation": built.config["mesh"]["formulation"], "resolution": built.config["mesh"]["resolution"],
           "integrator": integ.name, "build_s": t_build, "added_mass_kg": m.added_mass, "mass_kg": m.total_mass()}
    try:
        sim = Simulation(m, integ, built.settings)
    except Exception as exc:
        rec.update(status="refused", message=str(exc))
        return rec
    rec["dt"] = sim.dt
    rec["dt_limit"] = sim.dt_limit
    est_steps = duration / sim.dt
    if est_steps > 200000:
        # a full run is unaffordable: time 200 steps and extrapolate
        sim.duration = 200 * sim.dt
        rec["extrapolated_from_steps"] = 200
    t0 = time.perf_counter()
    c0 = time.process_time()
    status, msg = "ok", ""
    try:
        sim.run()
    except Exception as exc:
        status, msg = getattr(exc, "status", "error"), str(exc)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    tsim = sim.state.t
    rec.update(status=status, message=msg, steps=sim.steps_taken, simulated_s=tsim, run_wall_s=wall, run_cpu_s=cpu,
               wall_s_per_sim_s=wall / tsim if tsim > 0 else None, cpu_s_per_sim_s=cpu / tsim if tsim > 0 else None,
               dt_min=sim.dt_min, peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
               baseline_rss_mb=rss0, load_average=os.getloadavg()[0])
    hist = {k: np.asarray(v) for k, v in sim.history.items() if k == "muscle_force"}
    ms = _muscle_summary(m, hist) if m.muscles else {}
    rec["ggp_final_force_N"] = ms.get("GGP", {}).get("final_force_N")
    rec["mh_final_force_N"] = ms.get("MH", {}).get("final_force_N")
    if "extrapolated_from_steps" in rec:
        rec["note"] = f"dt = {sim.dt:.3g} s: {est_steps:.3g} steps for {duration} s; cost extrapolated, no error measured"
    else:
        np.savez(out_npz, X=m.X, x=sim.state.x, fixed=m.fixed)
    return rec


# ------------------------------------------------------------------------------------------ parent
def compare(rec, ref_npz, case_npz, lm_coords):
    R = np.load(ref_npz)
    C = np.load(case_npz)
    uR = R["x"] - R["X"]
    uC = C["x"] - C["X"]

    def nearest(X, P):
        return np.array([np.argmin(np.linalg.norm(X - p, axis=1)) for p in P])

    iR = nearest(R["X"], lm_coords)
    iC = nearest(C["X"], lm_coords)
    d = np.linalg.norm(uC[iC] - uR[iR], axis=1) * 1e3
    rec["landmark_mm"] = float(d.max())
    rec["landmark_err_mm"] = dict(zip(LANDMARK_NAMES, map(float, d)))
    rec["landmark_disp_mm"] = dict(zip(LANDMARK_NAMES, map(float, np.linalg.norm(uC[iC], axis=1) * 1e3)))
    if R["X"].shape == C["X"].shape and np.allclose(R["X"], C["X"]):
        diff = np.linalg.norm(C["x"] - R["x"], axis=1) * 1e3
        mid = np.abs(R["X"][:, 1]) < 1e-3
        rec["midsag_mm"] = float(diff[mid].max())
        rec["max_nodal_mm"] = float(diff.max())
    else:
        rec["midsag_mm"] = rec["max_nodal_mm"] = None
    rec["max_disp_mm"] = float(np.linalg.norm(uC, axis=1).max() * 1e3)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=0.1)
    ap.add_argument("--only", choices=["gravity", "fig5"], default=None)
    ap.add_argument("--cases", default=None, help="comma-separated subset")
    ap.add_argument("--out", default=str(ROOT / "scripts/results/bench_tradeoffs.json"))
    ap.add_argument("--no-plot", action="store_true")
    ap.add_argument("--child", nargs=4, metavar=("SCENE", "CASE", "DURATION", "NPZ"), help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        rec = run_case(a.child[0], a.child[1], float(a.child[2]), a.child[3])
        print("RESULT " + json.dumps(rec, default=float))
        return
    scenes = [a.only] if a.only else ["gravity", "fig5"]
    labels = a.cases.split(",") if a.cases else list(CASES)
    if "reference" not in labels:
        labels = ["reference"] + labels
    tmp = Path(tempfile.mkdtemp(prefix="tradeoffs_"))
    out = {"duration_s": a.duration, "reference": "medium, fbar, safety 0.5", "cases": {k: {"overrides": v[0], "doc": v[1]}
                                                                                         for k, v in CASES.items()},
           "landmarks": LANDMARK_NAMES, "rows": []}
    if Path(a.out).exists() and a.cases:
        prev = json.loads(Path(a.out).read_text())
        out["rows"] = [r for r in prev.get("rows", []) if not (r["scene"] in scenes and r["case"] in labels)]
    t_all = time.perf_counter()
    for sc in scenes:
        ref_npz = None
        lm = None
        for label in labels:
            if label in FIG5_ONLY and sc != "fig5":
                continue
            npz = tmp / f"{sc}_{label}.npz"
            t0 = time.perf_counter()
            p = subprocess.run([sys.executable, __file__, "--child", sc, label, repr(a.duration), str(npz)],
                               capture_output=True, text=True, timeout=900)
            line = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")]
            if not line:
                rec = {"scene": sc, "case": label, "status": "crashed", "message": p.stderr[-800:]}
            else:
                rec = json.loads(line[-1][7:])
            rec["subprocess_s"] = time.perf_counter() - t0
            if label == "reference" and npz.exists():
                ref_npz = npz
                R = np.load(npz)
                lm = _landmark_coords(R["X"], ~R["fixed"])
                out.setdefault("landmark_coords_m", {})[sc] = lm.tolist()
            if ref_npz is not None and npz.exists():
                compare(rec, ref_npz, npz, lm)
            ref = next((r for r in out["rows"] if r["scene"] == sc and r["case"] == "reference"), None)
            if ref is None and label == "reference":
                ref = rec
            for k, kk in (("ggp_final_force_N", "ggp_force_err_N"), ("mh_final_force_N", "mh_force_err_N")):
                if rec.get(k) is not None and ref and ref.get(k) is not None:
                    rec[kk] = abs(rec[k] - ref[k])
            out["rows"].append(rec)
            print(f"{sc:8s} {label:24s} {rec.get('status'):8s} dt {rec.get('dt') or 0:.3g} "
                  f"wall {rec.get('wall_s_per_sim_s') or float('nan'):8.2f} s/s cpu {rec.get('cpu_s_per_sim_s') or float('nan'):8.2f} "
                  f"lm {rec.get('landmark_mm') if rec.get('landmark_mm') is not None else float('nan'):.4f} mm "
                  f"rss {rec.get('peak_rss_mb') or 0:.0f} MB  [{rec['subprocess_s']:.0f} s]", flush=True)
            Path(a.out).parent.mkdir(parents=True, exist_ok=True)
            Path(a.out).write_text(json.dumps(out, indent=1, default=float))
    out["total_wall_s"] = time.perf_counter() - t_all
    Path(a.out).write_text(json.dumps(out, indent=1, default=float))
    print_table(out)
    if not a.no_plot:
        plot(out, ROOT / "docs/tradeoffs.png")


def fmt(v, f="{:.3g}"):
    return "-" if v is None else f.format(v)


def print_table(out):
    hdr = f"{'scene':8s} {'case':24s} {'status':8s} {'dt us':>7s} {'wall s/s':>9s} {'cpu s/s':>8s} {'RSS MB':>7s} " \
          f"{'landmk mm':>9s} {'midsag mm':>9s} {'max mm':>8s} {'GGP dF(T)':>9s} {'MH dF(T)':>8s}"
    print(hdr)
    for r in out["rows"]:
        print(f"{r['scene']:8s} {r['case']:24s} {r.get('status', '?'):8s} {fmt((r.get('dt') or 0) * 1e6, '{:.1f}'):>7s} "
              f"{fmt(r.get('wall_s_per_sim_s')):>9s} {fmt(r.get('cpu_s_per_sim_s')):>8s} {fmt(r.get('peak_rss_mb'), '{:.0f}'):>7s} "
              f"{fmt(r.get('landmark_mm')):>9s} {fmt(r.get('midsag_mm')):>9s} {fmt(r.get('max_nodal_mm')):>8s} "
              f"{fmt(r.get('ggp_force_err_N')):>9s} {fmt(r.get('mh_force_err_N')):>8s}")


def plot(out, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    for ax, sc in zip(axes, ["gravity", "fig5"]):
        rows = [r for r in out["rows"] if r["scene"] == sc and r.get("landmark_mm") is not None
                and r.get("cpu_s_per_sim_s") and r["case"] not in ("reference",)]
        if not rows:
            continue
        c = np.array([r["cpu_s_per_sim_s"] for r in rows])
        e = np.array([max(r["landmark_mm"], 1e-4) for r in rows])
        ax.scatter(c, e, c=["C1" if "K_over_mu" in r["case"] else "C0" for r in rows])
        for r, ci, ei in zip(rows, c, e):
            ax.annotate(r["case"], (ci, ei), fontsize=7, xytext=(3, 3), textcoords="offset points")
        order = np.argsort(c)
        best = np.inf
        px, py = [], []
        for i in order:
            if "K_over_mu" in rows[i]["case"] or rows[i]["case"] == "ref_half_dt":
                continue
            if e[i] < best:
                best = e[i]
                px.append(c[i])
                py.append(e[i])
        ax.step(px, py, where="post", color="C2", label="Pareto front (numerical knobs)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("cost: CPU s per simulated s")
        ax.set_ylabel("error: max landmark displacement error vs reference [mm]")
        ax.set_title(f"{sc} ({out['duration_s']} s simulated; ref medium fbar 0.5 dt)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print("wrote", path)




def markdown(out) -> str:
    """The measured table as Markdown (docs/TRADEOFFS.md embeds it)."""
    lines = ["| scene | case | status | dt [us] | wall s/s | CPU s/s | peak RSS MB | landmark err mm | midsag err mm | max nodal err mm | GGP dF(T) N | MH dF(T) N |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in out["rows"]:
        lines.append(f"| {r['scene']} | {r['case']} | {r.get('status')} | {fmt((r.get('dt') or 0) * 1e6, '{:.1f}')} | "
                     f"{fmt(r.get('wall_s_per_sim_s'))} | {fmt(r.get('cpu_s_per_sim_s'))} | {fmt(r.get('peak_rss_mb'), '{:.0f}')} | "
                     f"{fmt(r.get('landmark_mm'))} | {fmt(r.get('midsag_mm'))} | {fmt(r.get('max_nodal_mm'))} | "
                     f"{fmt(r.get('ggp_force_err_N'))} | {fmt(r.get('mh_force_err_N'))} |")
    return "\n".join(lines)


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--markdown":  # print the table of an existing JSON
        print(markdown(json.loads(Path(sys.argv[2] if len(sys.argv) > 2 else ROOT / "scripts/results/bench_tradeoffs.json").read_text())))
    else:
        main()
