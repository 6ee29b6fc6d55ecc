"""Element-kernel benchmark: ns per element per force evaluation (and per tangent) for every
formulation, before (the pre-issue-16 kernels, tests/legacy_kernels.py) and after (the package), beside
a flop-count floor measured on this CPU in the same run.

    python scripts/bench_kernels.py [--repeats 9] [--quick] [--threads N] [--no-before] [--out PATH]
                                    [--gflops RATE]

Meshes: hex8 box 10 x 8 x 9 (720 cells) and tet4 box 9 x 9 x 10 x 6 (4860 cells), distortion 0.3,
the paper's Yeoh tongue law (c10 = 1037, c20 = 486 Pa, K = 10 c10), a deformed state, heterogeneous
activation scale. The floor is (counted flops per element) / (GFLOP/s of a numba fused-multiply-add
loop on an L1-resident array), i.e. the time the arithmetic alone would take at this core's vector peak;
ratio = measured min / floor. Before and after are timed back to back, alternating, in this process.

Timing: with one thread, the CPU time of this thread (time.thread_time), so that other processes on a
shared machine inflate the figures less than wall time would (they still share caches and cores);
with --threads N > 1 the hex8 full / F-bar blocks run threaded (ElementBlock(parallel=True)) and the
wall time is used. Min and median of the repeats are reported. Writes scripts/results/bench_kernels.json
(or --out).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[1]


def _parse(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--quick", action="store_true", help="fewer repeats, shorter timings")
    ap.add_argument("--threads", type=int, default=1, help="numba threads (> 1: threaded hex8 blocks)")
    ap.add_argument("--no-before", action="store_true", help="skip the pre-issue-16 kernels")
    ap.add_argument("--out", default=str(ROOT / "scripts" / "results" / "bench_kernels.json"))
    ap.add_argument("--gflops", type=float, default=None,
                    help="use this vector FMA rate [GFLOP/s] for the floors instead of the one measured now "
                         "(a loaded machine measures it low)")
    return ap.parse_args(argv)


ARGS = _parse(sys.argv[1:] if __name__ == "__main__" else [])
os.environ.setdefault("NUMBA_NUM_THREADS", str(max(1, ARGS.threads)))

import numba  # noqa: E402
import numpy as np  # noqa: E402
from numba import njit  # noqa: E402

from tongue_fem.elements import ElementBlock  # noqa: E402
from tongue_fem.materials import Yeoh  # noqa: E402
from tongue_fem.mesh.generators import box_mesh  # noqa: E402

# Arithmetic operations (add, mul, sub, div; cbrt counted as 1, though its iteration takes ~20) per element,
# counted by hand for c01 = 0.
# Forces: the new kernels do the old operations (the same results but for the cube root's last bit), so one count serves
# both: Yeoh P (with U) ~106, without U ~98; F from k nodes 18 k; stress scatter 21 k.
FLOPS_FORCE = {
    "hex8/full": 8 * (144 + 106 + 168 + 3),
    "hex8/fbar": 8 * (144 + 98 + 7 + 168 + 144) + 60,
    "hex8/reduced": 144 + 192 + 106 + 30 + 384,
    "tet4/standard": 72 + 106 + 84 + 3,
    "tet4/anp": 72 + 98 + 5 + 84 + 20 + 2 + 89,
}
# Tangents, the old algorithm (complex-step material tangent 9 complex P ~ 9 x 474; B^T A B: 135 k + 63 k^2;
# d2J: 18 k + 36 k^2; scatter 9 k^2): the floor the targets were written against.
FLOPS_TANGENT_OLD = {
    "hex8/full": 8 * (9 * 474 + 1080 + 4032 + 144) + 576,
    "hex8/fbar": 8 * (9 * 474 + 1080 + 4032 + 144 + 2448 + 144) + 2880 + 576,
    "hex8/reduced": 9 * 474 + 1080 + 4032 + 144 + 704 + 576,
    "tet4/standard": 9 * 474 + 540 + 1008 + 72 + 144,
    "tet4/anp": 9 * 474 + 540 + 1008 + 72 + 144 + 648 + 1300,
}
# Tangents, the new algorithm (elements/_tangent_kernels.py): per point F 18 k, cof/J/cbrt/coefficients/
# weights ~94, per node u, g, p, r, x 51, per node pair a <= b (k (k+1)/2 blocks) 63; scatter 9 k^2;
# F-bar adds dv/dx 1344, K G G^T 672, v and the d2J terms 40; reduced the hourglass 360; anp the star 1300.
FLOPS_TANGENT_NEW = {
    "hex8/full": 8 * (144 + 94 + 8 * 51 + 36 * 63) + 576,
    "hex8/fbar": 8 * (144 + 94 + 8 * 51 + 36 * 63) + 1344 + 672 + 40 + 576,
    "hex8/reduced": 144 + 94 + 8 * 51 + 36 * 63 + 360 + 576,
    "tet4/standard": 72 + 94 + 4 * 51 + 10 * 63 + 144,
    "tet4/anp": 72 + 94 + 4 * 51 + 10 * 63 + 3 + 144 + 1300,
}
TARGETS_US = {"hex8/fbar": (0.5, 10.0)}  # issue 16 item 3: F-bar force <= 0.5 us, tangent <= 10 us


@njit(cache=True, fastmath=True)
def _fma_loop(y, a, b, reps):
    """y <- y a + b, reps times over an L1-resident array: 2 flops per entry per pass (vectorises)."""
    n = y.shape[0]
    for _ in range(reps):
        for i in range(n):
            y[i] = y[i] * a + b
    return y[0]


@njit(cache=True)
def _scalar_chains(reps, a, b):
    """8 independent scalar multiply-add chains (no vectorisation): 16 flops per iteration."""
    x0 = 1.0
    x1 = 1.1
    x2 = 1.2
    x3 = 1.3
    x4 = 1.4
    x5 = 1.5
    x6 = 1.6
    x7 = 1.7
    for _ in range(reps):
        x0 = x0 * a + b
        x1 = x1 * a + b
        x2 = x2 * a + b
        x3 = x3 * a + b
        x4 = x4 * a + b
        x5 = x5 * a + b
        x6 = x6 * a + b
        x7 = x7 * a + b
    return x0 + x1 + x2 + x3 + x4 + x5 + x6 + x7


def measure_gflops(repeats: int, clock) -> tuple[float, float]:
    y = np.ones(1024)
    a, b = 0.999999, 1e-7
    _fma_loop(y, a, b, 2)
    _scalar_chains(2, a, b)
    reps = 20000
    tv, ts = [], []
    for _ in range(repeats):
        t = clock()
        _fma_loop(y, a, b, reps)
        tv.append(clock() - t)
        t = clock()
        _scalar_chains(reps * 64, a, b)
        ts.append(clock() - t)
    vec = 2.0 * y.size * reps / np.min(tv) / 1e9
    sca = 16.0 * reps * 64 / np.min(ts) / 1e9
    return float(vec), float(sca)


def time_pair(funs, repeats: int, min_time: float, clock):
    """[(median, min) seconds per call] for each function, the functions alternating batch by batch."""
    inners = []
    for fun in funs:
        fun()
        t = clock()
        fun()
        inners.append(max(1, int(min_time / max(clock() - t, 1e-7))))
    ts = [[] for _ in funs]
    for _ in range(repeats):
        for k, fun in enumerate(funs):
            t = clock()
            for _ in range(inners[k]):
                fun()
            ts[k].append((clock() - t) / inners[k])
    return [(float(np.median(v)), float(np.min(v))) for v in ts]


def main(args=ARGS):
    repeats = 3 if args.quick else args.repeats
    min_time = 0.01 if args.quick else 0.05
    threads = max(1, args.threads)
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    clock = time.thread_time if threads == 1 else time.perf_counter
    legacy = None
    if not args.no_before:
        import importlib.util  # the pre-issue-16 kernels: the reference copy kept in the tests

        spec = importlib.util.spec_from_file_location("legacy_kernels", ROOT / "tests" / "legacy_kernels.py")
        legacy = importlib.util.module_from_spec(spec)
        # registered under its name before it runs: numba's disk cache of its kernels rebuilds their
        # environment by importing "legacy_kernels" (the tests import it by that name too)
        sys.modules["legacy_kernels"] = legacy
        spec.loader.exec_module(legacy)

    load0 = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    gf_vec, gf_sca = measure_gflops(repeats, clock)
    mat = Yeoh(1037.0, 486.0, bulk_modulus=10 * 1037.0)
    rng = np.random.default_rng(0)
    rows = []
    for ct, fms, div in (("hex8", ("full", "fbar", "reduced"), (10, 8, 9)),
                         ("tet4", ("standard", "anp"), (9, 9, 10))):
        mesh = box_mesh((0.05, 0.04, 0.045), div, ct, distortion=0.3, seed=1)
        A = np.eye(3) + 0.1 * rng.uniform(-1, 1, (3, 3))
        x = mesh.nodes @ A.T + 2e-4 * rng.uniform(-1, 1, mesh.nodes.shape)
        for fm in fms:
            blk = ElementBlock(mesh.nodes, mesh.cells[ct], ct, fm, mat, 1000.0, parallel=threads > 1)
            s = 1.0 + rng.random(blk.n_elements)
            f = np.zeros_like(x)
            ne = blk.n_elements
            key = f"{ct}/{fm}"
            ffun = [lambda: blk.add_internal_forces(x, s, f)]
            kfun = [lambda: blk.tangent(x, s)]
            if legacy is not None:
                ffun.append(lambda: legacy.legacy_forces(blk, x, s))
                kfun.append(lambda: legacy.legacy_tangent_data(blk, x, s))
            tf = time_pair(ffun, repeats, min_time, clock)
            tk = time_pair(kfun, max(3, repeats // 2 + 1), min_time, clock)
            floor_f = FLOPS_FORCE[key] / gf_vec
            floor_k_old = FLOPS_TANGENT_OLD[key] / gf_vec
            floor_k_new = FLOPS_TANGENT_NEW[key] / gf_vec
            r = {
                "cell_type": ct, "formulation": fm, "n_elements": ne, "n_nodes": mesh.n_nodes,
                "force_ns_per_element": tf[0][0] / ne * 1e9, "force_ns_per_element_min": tf[0][1] / ne * 1e9,
                "force_flops_per_element": FLOPS_FORCE[key], "force_floor_ns_per_element": floor_f,
                "force_floor_ratio": tf[0][1] / ne * 1e9 / floor_f,
                "tangent_ns_per_element": tk[0][0] / ne * 1e9, "tangent_ns_per_element_min": tk[0][1] / ne * 1e9,
                "tangent_flops_per_element_old_algorithm": FLOPS_TANGENT_OLD[key],
                "tangent_flops_per_element": FLOPS_TANGENT_NEW[key],
                "tangent_floor_ns_per_element_old_algorithm": floor_k_old,
                "tangent_floor_ns_per_element": floor_k_new,
                "tangent_floor_ratio_old_algorithm": tk[0][1] / ne * 1e9 / floor_k_old,
                "tangent_floor_ratio": tk[0][1] / ne * 1e9 / floor_k_new,
                "tangent_nnz": int(blk.tangent(x, s).nnz),
            }
            if legacy is not None:
                f_old, W_old = legacy.legacy_forces(blk, x, s)
                f_new, W_new = blk.internal_forces(x, s)
                d_old = legacy.legacy_tangent_data(blk, x, s)
                d_new = blk.tangent(x, s).data
                r.update({
                    "before_force_ns_per_element": tf[1][0] / ne * 1e9,
                    "before_force_ns_per_element_min": tf[1][1] / ne * 1e9,
                    "before_tangent_ns_per_element": tk[1][0] / ne * 1e9,
                    "before_tangent_ns_per_element_min": tk[1][1] / ne * 1e9,
                    "force_max_rel_diff_vs_before": float(np.abs(f_new - f_old).max() / np.abs(f_old).max()),
                    "energy_rel_diff_vs_before": float(abs(W_new - W_old) / abs(W_old)),
                    "tangent_max_rel_diff_vs_before": float(np.abs(d_new - d_old).max() / np.abs(d_old).max()),
                })
            rows.append(r)
    # the vector rate again at the end (the machine may be shared: keep the better of the two)
    gv2, gs2 = measure_gflops(repeats, clock)
    if gv2 > gf_vec:
        for r in rows:
            for k in list(r):
                if "floor_ns" in k:
                    r[k] *= gf_vec / gv2
                elif "floor_ratio" in k:
                    r[k] *= gv2 / gf_vec
        gf_vec = gv2
    gf_sca = max(gf_sca, gs2)
    gf_measured = gf_vec
    if args.gflops is not None:
        for r in rows:
            for k in list(r):
                if "floor_ns" in k:
                    r[k] *= gf_vec / args.gflops
                elif "floor_ratio" in k:
                    r[k] *= args.gflops / gf_vec
        gf_vec = args.gflops
    load1 = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    clock_name = "thread CPU time" if threads == 1 else "wall time"
    given = f" (floors use {args.gflops:.2f} given)" if args.gflops is not None else ""
    print(f"CPU: {platform.processor() or platform.machine()}; FMA loop {gf_measured:.2f} GFLOP/s (vector){given}, "
          f"{gf_sca:.2f} GFLOP/s (scalar chains); {threads} thread(s), {clock_name}; "
          f"load average {load0[0]:.2f} -> {load1[0]:.2f}")
    print(f"{'block':14s} {'ne':>5s} | {'force ns/el: before':>19s} {'after':>7s} {'floor':>6s} {'ratio':>6s} | "
          f"{'tangent ns/el: before':>21s} {'after':>7s} {'floor':>6s} {'ratio':>6s} {'old-floor ratio':>15s}")
    for r in rows:
        bf = r.get("before_force_ns_per_element_min", float("nan"))
        bk = r.get("before_tangent_ns_per_element_min", float("nan"))
        print(f"{r['cell_type'] + '/' + r['formulation']:14s} {r['n_elements']:5d} | {bf:19.0f} "
              f"{r['force_ns_per_element_min']:7.0f} {r['force_floor_ns_per_element']:6.0f} "
              f"{r['force_floor_ratio']:6.2f} | {bk:21.0f} {r['tangent_ns_per_element_min']:7.0f} "
              f"{r['tangent_floor_ns_per_element']:6.0f} {r['tangent_floor_ratio']:6.2f} "
              f"{r['tangent_floor_ratio_old_algorithm']:15.2f}")
    if legacy is not None:
        print("max rel. difference vs before (forces / tangents): " + ", ".join(
            f"{r['cell_type']}/{r['formulation']} {r['force_max_rel_diff_vs_before']:.0e}/"
            f"{r['tangent_max_rel_diff_vs_before']:.0e}" for r in rows))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({
        "gflops_vector_fma": gf_vec, "gflops_vector_fma_measured": gf_measured,
        "gflops_vector_fma_given": args.gflops, "gflops_scalar_chains": gf_sca, "repeats": repeats, "threads": threads,
        "clock": clock_name, "load_average_start": list(load0), "load_average_end": list(load1),
        "note": ("ns per element: median and min of repeats (ratios use the min); floor = counted flops / "
                 "vector FMA rate; 'before' = the pre-issue-16 kernels (tests/legacy_kernels.py) timed "
                 "alternately in the same process; tangent floors for the old and the new algorithm"),
        "targets_us": TARGETS_US, "python": sys.version.split()[0], "numba": numba.__version__,
        "machine": platform.machine(), "results": rows}, indent=2))
    print(f"wrote {out.relative_to(ROOT) if out.is_relative_to(ROOT) else out}")


if __name__ == "__main__":
    main()
