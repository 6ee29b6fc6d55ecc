"""The tongue pushed up against the palate by a body force: penetration held at FTOLN on each pair.

Gravity reversed (head down, g along +z) presses the tongue's dorsum onto the hard palate with the
paper's contact settings (FKN 0.1, FTOLN 0.2 mm palate / 0.3 mm mandible, multipliers updated every
step: the scene files' choice for the heavily damped tongue).
"""
import os
from pathlib import Path

import numpy as np
import pytest

from tongue_fem.run import run_scene

ICP = str(Path(__file__).resolve().parents[2] / "shared" / "reference" / "artisynth_tongue" / "tongue3d" / "geometry")
FTOLN = {"hard_palate": 2.0e-4, "soft_palate": 2.0e-4, "mandible": 3.0e-4}


def _push_up(source, duration, resolution="coarse"):
    scene = {
        "scene": {"name": "push_up", "duration": duration},
        "mesh": {"source": source, "resolution": resolution, "formulation": "reduced"},
        "gravity": {"head": "head_down"},
        "damping": {"alpha": 10.0, "beta": 0.7},
        "contact": {"pairs": list(FTOLN), "fkn": 0.1, "ftoln": list(FTOLN.values()), "al_update": "always"},
    }
    res = run_scene(scene, write=False)
    assert res.status == "ok", res.message
    return res


def _gaps(res, pair):
    c = [comp for comp in res.model.components if comp.name == "contact"][0]
    p = [p for p in c.pairs if p.name == pair][0]
    g, _, _ = p.target.gap(res.state.x[p.nodes])
    return g


def test_builtin_tongue_pressed_on_the_palate_holds_ftoln():
    res = _push_up("builtin:tongue", 0.5)
    s = res.summary["contact"]
    # the dorsum reaches the hard palate and is held there
    assert s["hard_palate"]["final_force_N"] > 0.05
    for pair, tol in FTOLN.items():
        assert s[pair]["max_penetration_m"] <= 1.05 * tol, (pair, s[pair])
        assert s[pair]["final_penetration_m"] <= tol, (pair, s[pair])
        g = _gaps(res, pair)
        assert np.nanmin(np.where(np.isfinite(g), g, np.inf)) >= -tol, pair   # no node ends behind a target


@pytest.mark.skipif(not os.path.isdir(ICP), reason=f"ICP model not present at {ICP}")
def test_icp_tongue_pressed_on_the_palate_holds_ftoln():
    res = _push_up("icp:" + ICP, 0.3)
    s = res.summary["contact"]
    assert s["hard_palate"]["final_force_N"] > 0.05
    for pair, tol in FTOLN.items():
        assert s[pair]["final_penetration_m"] <= tol, (pair, s[pair])
        g = _gaps(res, pair)
        assert np.nanmin(np.where(np.isfinite(g), g, np.inf)) >= -tol, pair
    # hard palate and mandible: held at FTOLN throughout. The ICP soft palate starts with four
    # tongue nodes up to 0.7 mm inside it (the reference mesh as given); they are pushed out.
    assert s["hard_palate"]["max_penetration_m"] <= 1.05 * FTOLN["hard_palate"]
    assert s["mandible"]["max_penetration_m"] <= 1.05 * FTOLN["mandible"]
    assert s["soft_palate"]["final_penetration_m"] <= FTOLN["soft_palate"]
