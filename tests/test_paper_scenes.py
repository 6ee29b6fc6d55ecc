"""Short runs of the paper scenes (scenes/paper/*.toml) on the coarse built-in tongue: the
qualitative claims of Figures 3-5 that already show after 0.06 s of simulated time.

The full-length comparison with the paper is ``scripts/reproduce_paper.py`` (REPRODUCTION.md).
Frame: +x posterior, +z superior. Displacements are of the mass-weighted centroid of the tongue
nodes (hyoid excluded). Each scene is run once per session (central difference, the scenes' own
integrator) and shared by the tests.
"""
from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from tongue_fem.run import run_scene

SCENES = Path(__file__).resolve().parents[1] / "scenes" / "paper"
DURATION = 0.06
OVERRIDES = ["mesh.resolution=coarse", "output.contour=false", "output.every=0.02"]


@lru_cache(maxsize=None)
def run(name: str):
    r = run_scene(SCENES / f"{name}.toml", duration=DURATION, overrides=OVERRIDES, write=False)
    assert r.status == "ok", f"{name}: {r.status} {r.message}"
    m = r.model
    tongue = np.asarray(m.mesh.node_sets["tongue"], np.int64)
    w = np.asarray(m.mass, float)[tongue]
    x = np.asarray(r.state.x, float)[tongue]
    X = np.asarray(m.X, float)[tongue]
    centroid = (w[:, None] * (x - X)).sum(0) / w.sum()
    max_disp = float(np.linalg.norm(x - X, axis=1).max())
    return {"centroid": centroid, "max_disp": max_disp, "summary": r.summary, "t": r.state.t}


def test_scenes_reach_the_end():
    r = run("fig3_upright")
    assert r["t"] == pytest.approx(DURATION)
    assert np.all(np.isfinite(r["centroid"]))


def test_upright_sag_is_downward_and_backward():
    """Figure 3, standing: the tongue moves backward and downward toward the larynx."""
    c = run("fig3_upright")["centroid"]
    assert c[2] < -1e-5          # downward by more than 10 micrometres in 60 ms
    assert c[0] > 0.0            # backward
    assert abs(c[2]) > abs(c[0])  # gravity is -z: mostly downward
    assert abs(c[1]) < 1e-3 * abs(c[2]) + 1e-9  # symmetric


def test_supine_sag_is_backward():
    """Figure 3, lying: gravity is +x (posterior), the tongue moves backward."""
    c = run("fig3_supine")["centroid"]
    assert c[0] > 1e-5
    assert abs(c[0]) > abs(c[2])


def test_supine_backward_sag_larger_than_upright():
    """Figure 3: the displacement toward the back of the mouth is larger lying than standing."""
    up, su = run("fig3_upright"), run("fig3_supine")
    assert su["centroid"][0] > 2.0 * up["centroid"][0]
    assert su["max_disp"] > up["max_disp"]


def test_reflex_alone_does_not_stop_the_sag():
    """Figure 4: the reflex alone (lambda = rest lengths) is insufficient: the tongue still sags."""
    free, reflex = run("fig3_upright"), run("fig4_upright")
    assert reflex["centroid"][2] < 0.5 * free["centroid"][2]   # still more than half the passive fall
    assert reflex["max_disp"] > 0.5 * free["max_disp"]


def test_ggp_mh_counteract_the_backward_sag():
    """Figure 5: GGP (97 %) + MH (90 %) pull the tongue forward against gravity's backward sag;
    the backward displacement is smaller than with the reflex only (upright) and than passive
    (supine). (The total displacement is not yet smaller at 60 ms: the commands first move the
    tongue forward; see REPRODUCTION.md for the 1 s runs.)"""
    assert run("fig5_upright")["centroid"][0] < run("fig4_upright")["centroid"][0]
    assert run("fig5_upright")["centroid"][0] < 0.0
    assert run("fig5_supine")["centroid"][0] < 0.5 * run("fig3_supine")["centroid"][0]


def test_ggp_mh_forces_positive_and_bounded():
    """Figure 5: GGP and MH are active; forces of the order of the paper's (1-3 N), below rho."""
    m = run("fig5_upright")["summary"]["muscles"]
    for mu, rho in (("GGP", 29.0), ("MH", 39.0)):
        assert 0.1 < m[mu]["max_force_N"] < rho
