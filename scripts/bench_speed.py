"""Issue 16's speed targets on the ICP Figure 5 upright scene, before/after, one and two threads.

Targets (written before the runs, from issue 16):

* ``preview`` (backward Euler, 10 ms): step loop <= 0.5 s per simulated s; the whole
  ``tongue-sim run`` process for 1 s simulated <= 2.5 s wall;
* ``paper`` (central difference at 0.9 of the stable step): step loop <= 10 s per simulated s,
  measured over ``--paper-duration`` simulated seconds (default the scene's whole 1 s; rounds up to
  8 measured its first 0.1 s and scaled it, which charged the run's one-off costs, its sparse
  analysis, first factorisation and the short last step's factorisation, ten times over);
* static equilibrium of a paper scene <= 1 s (a hook: :func:`static_seconds` times the ``static``
  integrator's equilibrium of the scene, or ``tongue_fem.equilibrium.solve`` where that package
  exists): the first solve of a new process is the verdict's figure; the same solve again in that
  process (no kernel loads from numba's cache, the sparse analyses kept) has a row beside it.

Each figure comes from a child process (``--child PHASE``) that builds the model, warms the numba
kernels up and times the loop (wall and process CPU seconds) with per-part timers; the whole
process is timed from outside. ``--vs DIR`` runs the same children on another checkout of the
package (e.g. ``git archive <commit> | tar -x -C DIR``) interleaved with this one (A B A B ...), and
the table gives the minimum over ``--repeats`` and the median beside it (JSON: every repeat). Threads: 1 = NUMBA_NUM_THREADS=1 and
OMP/OPENBLAS/MKL_NUM_THREADS=1; 2 = two of each and TONGUE_FEM_PARALLEL=1 (threaded element loops).
``--solvers`` compares the sparse solvers on the damping operator and the Newton matrix. The
``paper_gershgorin`` and ``paper_gershgorin_current`` phases (not among the defaults) are the paper
loop with ``time.stable_step = "gershgorin"`` or ``"gershgorin_current"``, opt-in bounds that change
the numbers (a ``--vs`` checkout without the key gives no figure for it).

    python scripts/bench_speed.py [--vs DIR] [--repeats 3] [--threads 1 2] [--solvers]

Writes scripts/results/bench_speed.json. The machine is shared: the load average is recorded with
every figure; the lead reruns it on a quiet machine.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "scenes" / "paper" / "fig5_upright.toml"


def tree_scene() -> Path:
    """The Figure 5 scene of the checkout whose package this child imported (a --vs checkout has
    its own scene file: its own keys and commands, e.g. step commands before the reproduction issue)."""
    import tongue_fem

    own = Path(tongue_fem.__file__).resolve().parents[1] / "scenes" / "paper" / "fig5_upright.toml"
    return own if own.is_file() else SCENE
TARGETS = {"preview_loop_s_per_s": 0.5, "preview_process_s": 2.5, "paper_loop_s_per_s": 10.0, "static_s": 1.0}


#: the ``paper_gershgorin`` phase's override: the elements' Gershgorin stable-step bound (opt-in;
#: other numbers than the default element bound's, scripts/bench_stable_step_bound.py --gershgorin)
GERSHGORIN = 'time.stable_step="gershgorin"'
#: the ``paper_gershgorin_current`` phase's: the same theorem on the assembled tangent at the current
#: state (round 15; the bound a switch of the default would take, docs/SPEED.md)
GERSHGORIN_CURRENT = 'time.stable_step="gershgorin_current"'


def icp_dir() -> str:
    env = os.environ.get("TONGUE_FEM_ICP_DIR")
    return str(Path(env) if env else ROOT.parent / "shared" / "reference" / "artisynth_tongue" / "tongue3d" / "geometry")


def overrides(quality: str) -> list:
    return [f'mesh.source="icp:{icp_dir()}"', f'time.quality="{quality}"']


# ------------------------------------------------------------------ children (one measurement each)
def _wrap(obj, name, key, acc):
    f = getattr(obj, name)

    def timed(*a, **k):
        t0 = time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            acc[key] += time.perf_counter() - t0

    setattr(obj, name, timed)


def child_loop(quality: str, duration: float, extra=()) -> dict:
    """One timed loop of the scene at ``quality`` with the scene overrides ``extra`` (e.g. the
    Gershgorin stable step of the ``paper_gershgorin`` phase)."""
    from tongue_fem.build import build_model
    from tongue_fem.simulation import Simulation

    t0 = time.perf_counter()
    b = build_model(tree_scene(), overrides(quality) + list(extra))
    build = time.perf_counter() - t0
    m, integ = b.model, b.integrator
    Simulation(m, integ, b.settings, duration=0.02 if quality == "preview" else 5e-4).run()  # numba warm-up
    try:  # the timed loop pays its own symbolic analysis (the warm-up kept it), as a run does
        from tongue_fem.cholesky import symbolic

        symbolic._CACHE.clear()
    except ImportError:  # a checkout without the package's own Cholesky
        pass
    acc = defaultdict(float)
    for blk in m.blocks:
        _wrap(blk, "add_internal_forces", "elements", acc)
    for c in m.components:
        _wrap(c, "add_forces", f"{c.name}", acc)
        _wrap(c, "after_step", f"{c.name} after_step", acc)
    if m.controller is not None:
        _wrap(m.controller, "update", "controller", acc)
    _wrap(integ, "damping_force" if hasattr(integ, "damping_force") else "forces", "damping C v", acc)
    sim = Simulation(m, integ, b.settings, duration=duration)
    _wrap(sim, "_check", "health checks", acc)
    _wrap(sim, "_reestimate", "stable-step re-estimate", acc)
    t0, c0 = time.perf_counter(), time.process_time()
    sim.run()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    entry = sim.state.memory.integrator
    out = {"quality": quality, "build_s": build, "simulated_s": sim.state.t, "steps": sim.steps_taken,
           "loop_wall_s": wall, "loop_cpu_s": cpu, "loop_s_per_s": wall / sim.state.t,
           "loop_cpu_s_per_s": cpu / sim.state.t, "us_per_step": 1e6 * wall / sim.steps_taken,
           "parts_us_per_step": {k: 1e6 * v / sim.steps_taken for k, v in acc.items()}}
    stats = getattr(entry, "stats", None)
    if stats:
        n = max(stats["steps"], 1)
        out["newton"] = {"iterations_per_step": stats["iterations"] / n,
                         "residuals_per_step": stats["force_evaluations"] / n,
                         "line_search_cuts_per_step": stats["line_search_cuts"] / n,
                         "factorizations": stats["factorizations"], "factorize_s": stats["time_factorize"],
                         "tangent_s": stats["time_tangent"]}
        out["parts_us_per_step"]["factorisation + tangent"] = 1e6 * (stats["time_factorize"] + stats["time_tangent"]) / n
    factor = getattr(entry, "factor", None)
    out["factor_kind"] = getattr(factor, "kind", None)
    return out


def static_seconds(quality: str = "paper") -> dict:
    """Seconds of the scene's static equilibrium from rest (gravity, hyoid, contact, the lambda model
    at steady state with the scene's final commands: ``tongue_fem.equilibrium.solve_equilibrium``,
    issue 14); a checkout without it: its Static integrator's load stepping. CPU beside wall. The
    figure is the first solve of a new process (the target's); ``static_again_s`` the same solve
    once more in that process."""
    from tongue_fem.build import build_model

    b = build_model(tree_scene(), overrides(quality) + ['time.integrator="static"'])
    m = b.model
    try:
        from tongue_fem.equilibrium import solve_equilibrium
    except ImportError:
        solve_equilibrium = None
    def solve():
        state = m.initial_state()
        t0, c0 = time.perf_counter(), time.process_time()
        if solve_equilibrium is not None:
            res = solve_equilibrium(m, state)
            how = f"tongue_fem.equilibrium.solve_equilibrium (converged {res.converged})"
        else:
            b.integrator.solve(m, state, m.passive_control())
            how = "integrators.implicit.Static.solve (load stepping)"
        return time.perf_counter() - t0, time.process_time() - c0, how

    first, first_cpu, how = solve()
    # the same solve again in this process: without the first call's loads of compiled kernels from
    # numba's cache and the sparse analyses (what a session's later solves, e.g. an inverse loop's, cost)
    again, again_cpu, _ = solve() if solve_equilibrium is not None else (None, None, None)
    return {"static_s": first, "static_cpu_s": first_cpu, "static_again_s": again, "static_again_cpu_s": again_cpu,
            "solver": how}


def child_process() -> dict:
    """The whole ``tongue-sim run`` of the preview for 1 s simulated, timed from outside."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        cmd = [sys.executable, "-m", "tongue_fem.cli", "run", str(tree_scene()), "--overwrite"] + \
              sum((["--set", o] for o in overrides("preview") + [f'output.directory="{d}/out"']), [])
        import resource

        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        ok = p.returncode == 0 and (Path(d) / "out" / "contour.png").exists()
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)  # the tongue-sim process's user + system
    return {"process_s": wall, "process_cpu_s": cpu, "ok": ok, "stderr_tail": "" if ok else p.stderr[-400:]}


# ------------------------------------------------------------------ parent
def thread_env(tree: Path, threads: int) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(tree) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    for k in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env[k] = str(threads)
    env["TONGUE_FEM_PARALLEL"] = "1" if threads > 1 else "0"
    return env


def run_child(tree: Path, threads: int, phase: str, args) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", phase, "--paper-duration", str(args.paper_duration)]
    p = subprocess.run(cmd, capture_output=True, text=True, env=thread_env(tree, threads), cwd=str(tree))
    if p.returncode != 0:
        return {"error": p.stderr.strip().splitlines()[-1] if p.stderr.strip() else f"exit {p.returncode}"}
    out = json.loads(p.stdout.strip().splitlines()[-1])
    out["load_average"] = os.getloadavg()[0]
    return out


def solver_table() -> list:
    """Factor and solve times of the package's supernodal Cholesky, cholespy (where installed) and
    SuperLU (MMD on A^T + A) on the damping operator and the Newton matrix: the factorisation
    with its analysis (a new pattern) and again (the pattern kept: the supernodal analysis is
    cached), the solve warm (the factor in cache: the median of 100 back-to-back) and cold (after
    32 MB of other memory traffic, as between the solves of a time loop: the median of 30)."""
    import numpy as np
    import scipy.sparse.linalg as spla

    from tongue_fem.build import build_model
    from tongue_fem.integrators.factorisation import BACKEND_ENV, HAVE_CHOLESPY, Factorisation
    from tongue_fem.simulation import Simulation

    try:
        from tongue_fem.cholesky import symbolic
    except ImportError:
        symbolic = None
    rows = []
    b = build_model(SCENE, overrides("paper"))
    sim = Simulation(b.model, b.integrator, b.settings, duration=2e-4).run()
    A_damp = b.integrator.damping.factorise(b.integrator.dofs, sim.state, sim.dt / 2).A
    groups = b.integrator.dofs.groups
    bp = build_model(SCENE, overrides("preview"))
    sp_ = Simulation(bp.model, bp.integrator, bp.settings, duration=0.02).run()
    ip = bp.integrator
    J = ip.jacobian(bp.model, sp_.state, sp_.control, ip.coefficients(0.01), np.zeros_like(sp_.state.x),
                    {"time_tangent": 0.0})
    J = ((J + J.T) * 0.5).tocsc()
    junk = np.zeros(32 * 2 ** 20 // 8)
    lu_opts = dict(permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
    # the supernodal Cholesky with either ordering (cholesky.ordering: the explicit integrator's damping
    # operator asks "auto", the implicit and equilibrium factors keep "mmd")
    solvers = [("cholesky", "supernodal", "mmd"), ("cholesky", "supernodal", "auto")] + \
        ([("cholesky", "cholespy", None)] if HAVE_CHOLESPY else []) + [("lu", None, None)]
    for name, A in (("damping operator T^T (M + dt/2 C) T", A_damp), ("Newton matrix (backward Euler, 10 ms)", J)):
        r = np.random.default_rng(0).standard_normal(A.shape[0])
        for kind, backend, ordering in solvers:
            if backend:
                os.environ[BACKEND_ENV] = backend
            if symbolic is not None:
                symbolic._CACHE.clear()
            t0 = time.perf_counter()
            F = Factorisation(A, kind, lu_opts, groups=groups, ordering=ordering)
            t_first = time.perf_counter() - t0
            t0 = time.perf_counter()
            F = Factorisation(A, kind, lu_opts, groups=groups, ordering=ordering)
            t_again = time.perf_counter() - t0
            F.solve(r)
            warm, cold = [], []
            for _ in range(100):
                t0 = time.perf_counter()
                q = F.solve(r)
                warm.append(time.perf_counter() - t0)
            for _ in range(30):
                junk += 1.0
                t0 = time.perf_counter()
                F.solve(r)
                cold.append(time.perf_counter() - t0)
            row = {"matrix": name, "n": A.shape[0], "nnz": int(A.nnz), "solver": F.kind,
                   "backend": F.backend or "superlu", "factor_first_ms": 1e3 * t_first, "factor_again_ms": 1e3 * t_again,
                   "solve_warm_median_us": 1e6 * float(np.median(warm)), "solve_warm_min_us": 1e6 * min(warm),
                   "solve_cold_median_us": 1e6 * float(np.median(cold)),
                   "residual": float(np.linalg.norm(A @ q - r) / np.linalg.norm(r))}
            if F.kind == "lu":
                lu = spla.splu(A, **lu_opts)
                row["L+U nnz"] = int(lu.L.nnz + lu.U.nnz)
            elif F.backend == "supernodal":
                row["L nnz"] = int(F._solve.__self__.nnz)
                row["ordering"] = F._solve.__self__.analysis.ordering
            rows.append(row)
    os.environ.pop(BACKEND_ENV, None)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--vs", help="another checkout of the package (the 'before'), run interleaved with this one")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, nargs="*", default=[1, 2])
    ap.add_argument("--paper-duration", type=float, default=1.0,
                    help="simulated seconds of the explicit run (default 1: the Figure 5 scene's duration)")
    ap.add_argument("--phases", nargs="*", default=["preview", "paper", "process", "static"])
    ap.add_argument("--solvers", action="store_true", help="also compare the sparse solvers")
    ap.add_argument("--out", default=str(ROOT / "scripts" / "results" / "bench_speed.json"))
    a = ap.parse_args(argv)
    if a.child:
        res = {"preview": lambda: child_loop("preview", 1.0), "paper": lambda: child_loop("paper", a.paper_duration),
               "paper_gershgorin": lambda: child_loop("paper", a.paper_duration, [GERSHGORIN]),
               "paper_gershgorin_current": lambda: child_loop("paper", a.paper_duration, [GERSHGORIN_CURRENT]),
               "process": child_process, "static": static_seconds}[a.child]()
        print(json.dumps(res, default=float))
        return 0
    if not Path(icp_dir()).is_dir():
        print(f"no ICP model at {icp_dir()} (set TONGUE_FEM_ICP_DIR): nothing to measure")
        return 1
    trees = [("after", ROOT)] + ([("before", Path(a.vs).resolve())] if a.vs else [])
    runs = defaultdict(list)
    for rep in range(a.repeats):
        for phase in a.phases:
            for threads in a.threads:
                for label, tree in trees:  # interleaved: after, before, after, before ...
                    r = run_child(tree, threads, phase, a)
                    runs[(phase, threads, label)].append(r)
                    print(f"[{rep + 1}/{a.repeats}] {phase:8s} {threads} thr {label:6s} "
                          f"{json.dumps({k: v for k, v in r.items() if not isinstance(v, dict)}, default=float)[:160]}",
                          flush=True)
    loop = ("loop_s_per_s", "loop_cpu_s_per_s", TARGETS["paper_loop_s_per_s"])
    # phase: (the child's figure, its CPU-time figure, the target, the table's label)
    phases = {"preview": ("loop_s_per_s", "loop_cpu_s_per_s", TARGETS["preview_loop_s_per_s"],
                          "preview step loop [s per simulated s]"),
              "paper": loop + ("paper step loop [s per simulated s]",),
              "paper_gershgorin": loop + ("paper loop, stable_step = gershgorin [s/s]",),
              "paper_gershgorin_current": loop + ("paper loop, stable_step = gershgorin_current [s/s]",),
              "process": ("process_s", "process_cpu_s", TARGETS["preview_process_s"], "tongue-sim run, preview 1 s [s wall]"),
              "static": ("static_s", "static_cpu_s", TARGETS["static_s"], "static equilibrium [s]")}
    figures = []  # (phase, key, CPU key, what): the static phase gives its second solve a row too
    for phase in a.phases:
        k, ck, _, what = phases[phase]
        figures.append((phase, k, ck, what))
        if phase == "static":
            figures.append((phase, "static_again_s", "static_again_cpu_s", "static equilibrium, again in-process [s]"))
    table = []
    for phase, k, ck, label_of in figures:
        for threads in a.threads:
            row = {"figure": label_of, "threads": threads, "target": phases[phase][2]}
            for label, _ in trees:
                ok = [r for r in runs[(phase, threads, label)] if r.get(k) is not None]
                if ok:
                    best = min(ok, key=lambda r: r[k])
                    row[label] = best[k]
                    # the CPU figure: its own minimum over the repeats (on a loaded machine the wall
                    # clock includes the time other processes held the core)
                    cpus = [r[ck] for r in ok if r.get(ck) is not None]
                    row[f"{label}_cpu"] = min(cpus) if cpus else None
                    row[f"{label}_run"] = best
                    row[f"{label}_load"] = best["load_average"]
                    # every repeat and their median: on a noisy machine the minimum of one side can
                    # fall in a quiet minute the other side never saw
                    row[f"{label}_all"] = [r[k] for r in ok]
                    row[f"{label}_median"] = float(statistics.median(row[f"{label}_all"]))
            if "after" in row:
                row["meets_target"] = bool(row["after"] <= phases[phase][2])
                if row.get("after_cpu") is not None:
                    row["meets_target_cpu"] = bool(row["after_cpu"] <= phases[phase][2])
            table.append(row)
    print(f"\n{'figure':42s} {'thr':>3s} {'target':>7s} {'before':>8s} {'after':>8s} {'bef cpu':>8s} {'aft cpu':>8s}"
          f" {'bef med':>8s} {'aft med':>8s} {'load':>5s}")
    for r in table:
        fmt = lambda v: f"{v:8.3f}" if isinstance(v, float) else f"{'-':>8s}"  # noqa: E731
        print(f"{r['figure']:42s} {r['threads']:3d} {r['target']:7.2f} {fmt(r.get('before'))} {fmt(r.get('after'))} "
              f"{fmt(r.get('before_cpu'))} {fmt(r.get('after_cpu'))} {fmt(r.get('before_median'))} "
              f"{fmt(r.get('after_median'))} {r.get('after_load', float('nan')):5.1f}")
    out = {"targets": TARGETS, "repeats": a.repeats, "note": "minimum over repeats (wall and CPU each its own "
           "minimum; every repeat and the median beside them); shared 2-core machine (load average beside each figure); before = --vs checkout", "vs": "given" if a.vs else None, "table": table,
           "load_average_at_end": os.getloadavg()}
    if a.solvers:
        out["solvers"] = solver_table()
        for r in out["solvers"]:
            how = f"{r['backend']} {r.get('ordering', '')}".strip()
            print(f"{r['matrix']:40s} {how:22s} factor {r['factor_first_ms']:6.1f} ms, again "
                  f"{r['factor_again_ms']:6.1f}; solve warm {r['solve_warm_median_us']:6.0f} us, cold "
                  f"{r['solve_cold_median_us']:6.0f} us" + (f"; L {r['L nnz']:,} nonzeros" if "L nnz" in r else ""))
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(out, indent=1, default=float))
    print("wrote", Path(a.out).relative_to(ROOT) if Path(a.out).is_relative_to(ROOT) else a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
