#!/usr/bin/env python
"""What would ``[contact] al_release = true`` change in the paper scenes? (issue 16, round 16)

``al_release`` (tongue_fem/contact/contact.py) releases a contact node outside its target by more
than FTOLN that a held multiplier still pushes (lambda = 0). It is opt-in, because a default must
leave the paper scenes' numbers alone (threshold C2, written before the first runs: the paper
scenes bit-identical, else opt-in with the differences reported). This script runs every scene of
``scenes/paper`` on the built-in and the ICP tongue, at the ``preview`` and ``paper`` presets, with
the key false and true, in the same process for both, and reports per run:

* ``releases``: the nodes released per pair with the key true (0: the release never triggered);
* ``bit_identical``: the final positions and velocities equal bit for bit;
* ``max_dx_m`` / ``max_dv_m_s``: the largest nodal difference of the final positions [m] and
  velocities [m/s];
* ``force_N``: each pair's final normal force [N] with the key false and true, and
  ``held_off_N``: the part of it (key false) pushing nodes that sit outside their target by more
  than FTOLN, the force the release removes (the summary's ``final_held_off_force_N``).

Writes scripts/results/compare_al_release.json (``--out``) and prints the table.

    python scripts/compare_al_release.py [--icp DIR] [--jobs 2] [--out FILE]

The ICP rows use --icp, else TONGUE_FEM_ICP_DIR, else the reference copy beside the repository;
without any they are skipped.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_ICP = ROOT.parent / "shared" / "reference" / "artisynth_tongue" / "tongue3d" / "geometry"
SCENES = ROOT / "scenes" / "paper"


def run_pair(job: dict) -> dict:
    """One scene with al_release false and true: the comparison row (module docstring)."""
    import numpy as np

    from tongue_fem.run import run_scene

    rows = {}
    for release in (False, True):
        ov = [f'time.quality="{job["quality"]}"', "output.contour=false", f"contact.al_release={str(release).lower()}"]
        if job["icp"]:
            ov.append(f"mesh.source={json.dumps('icp:' + job['icp'])}")
        t0 = time.perf_counter()
        r = run_scene(str(SCENES / job["scene"]), overrides=ov, write=False)
        c = r.summary.get("contact") or {}
        rows[release] = {"result": r, "wall_s": time.perf_counter() - t0, "status": r.status,
                         "releases": {k: v.get("multiplier_releases") for k, v in c.items()},
                         "force_N": {k: v.get("final_force_N") for k, v in c.items()},
                         "held_off_N": {k: v.get("final_held_off_force_N") for k, v in c.items()}}
    a, b = rows[False]["result"], rows[True]["result"]
    xa, xb, va, vb = (np.asarray(z) for z in (a.state.x, b.state.x, a.state.v, b.state.v))
    return {"scene": f"scenes/paper/{job['scene']}", "mesh": "icp" if job["icp"] else "builtin",
            "quality": job["quality"], "status": [rows[False]["status"], rows[True]["status"]],
            "releases": rows[True]["releases"],
            "bit_identical": bool(np.array_equal(xa, xb) and np.array_equal(va, vb)),
            "max_dx_m": float(np.abs(xa - xb).max()), "max_dv_m_s": float(np.abs(va - vb).max()),
            "force_N": {"false": rows[False]["force_N"], "true": rows[True]["force_N"]},
            "held_off_N": rows[False]["held_off_N"], "wall_s": [rows[False]["wall_s"], rows[True]["wall_s"]]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--icp", default=None, help="the ICP geometry directory")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=str(ROOT / "scripts" / "results" / "compare_al_release.json"))
    a = ap.parse_args()
    icp = Path(a.icp or os.environ.get("TONGUE_FEM_ICP_DIR") or DEFAULT_ICP)
    icp = str(icp) if (icp / "tongue.elem").is_file() else None
    if icp is None:
        print("no ICP model (--icp or TONGUE_FEM_ICP_DIR): the ICP rows are skipped")
    scenes = sorted(p.name for p in SCENES.glob("*.toml"))
    jobs = [{"scene": s, "quality": q, "icp": m} for m in ([None, icp] if icp else [None])
            for q in ("preview", "paper") for s in scenes]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(a.jobs) as pool:
        rows = list(pool.map(run_pair, jobs))
    print(f"{'scene':34s} {'mesh':7s} {'preset':7s} {'releases':>8s} {'same bits':>9s} {'max dx [mm]':>11s} "
          f"{'held-off force [N]':>18s}")
    for r in rows:
        print(f"{r['scene']:34s} {r['mesh']:7s} {r['quality']:7s} {sum(r['releases'].values()):8d} "
              f"{str(r['bit_identical']):>9s} {r['max_dx_m'] * 1e3:11.4f} {sum(r['held_off_N'].values()):18.4f}")
    changed = [r for r in rows if not r["bit_identical"]]
    verdict = {"runs": len(rows), "bit_identical": len(rows) - len(changed),
               "changed": [f"{r['scene']} ({r['mesh']}, {r['quality']})" for r in changed],
               "identical_wherever_nothing_is_released": all(r["bit_identical"] for r in rows
                                                             if not any(r["releases"].values())),
               "C2_default_possible": not changed}
    print("verdict:", verdict)
    res = {"icp": "$TONGUE_FEM_ICP_DIR" if icp else None, "wall_s": time.perf_counter() - t0,
           "thresholds": "written before the runs (round 16): C2, the paper scenes bit-identical with the key true, "
                         "else the key stays opt-in and the differences are reported",
           "rows": rows, "verdict": verdict}
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=1) + "\n")
    print("wrote", os.path.relpath(out, ROOT) if out.resolve().is_relative_to(ROOT) else out)
    return 0 if verdict["identical_wherever_nothing_is_released"] else 1


if __name__ == "__main__":
    sys.exit(main())
