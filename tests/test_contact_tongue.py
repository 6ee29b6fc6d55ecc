"""The tongue pushed up against the palate by a body force: penetration held at FTOLN on each pair.

Gravity reversed (head down, g along +z) presses the tongue's dorsum onto the hard palate with the
paper's contact settings (FKN 0.1, FTOLN 0.2 mm palate / 0.3 mm mandible, multipliers updated every
step while a node penetrates and is not moving out: the scene files' choice for the damped tongue).
"""

import numpy as np

from tongue_fem.run import run_scene

FTOLN = {"hard_palate": 2.0e-4, "soft_palate": 2.0e-4, "mandible": 3.0e-4}


def push_up_scene(source, duration, resolution="coarse") -> dict:
    """The scene (a dict): head down, the tongue pressed on its targets by gravity (module docstring);
    also scripts/bench_stable_step_bound.py's --contact-overshoot study."""
    return {
        "scene": {"name": "push_up", "duration": duration},
        "mesh": {"source": source, "resolution": resolution, "formulation": "reduced"},
        "gravity": {"head": "head_down"},
        "damping": {"alpha": 10.0, "beta": 0.7},
        "contact": {"pairs": list(FTOLN), "fkn": 0.1, "ftoln": list(FTOLN.values()), "al_update": "pressing"},
    }


def _push_up(source, duration, resolution="coarse", time=None):
    scene = push_up_scene(source, duration, resolution)
    if time:
        scene["time"] = dict(time)
    res = run_scene(scene, write=False)
    assert res.status == "ok", res.message
    return res


def _gaps(res, pair):
    c = [comp for comp in res.model.components if comp.name == "contact"][0]
    p = [p for p in c.pairs if p.name == pair][0]
    g, _, _ = p.target.gap(res.state.x[p.nodes])
    return g


def test_builtin_tongue_pressed_on_the_palate_holds_ftoln():
    # the element bound's step, named: the 5 % margin below is that step's (see the comment below)
    res = _push_up("builtin:tongue", 0.5, time={"stable_step": "element"})
    s = res.summary["contact"]
    # the dorsum reaches the hard palate and is held there
    assert s["hard_palate"]["final_force_N"] > 0.05
    # a node's multiplier is raised once it exceeds FTOLN, so it hovers at FTOLN (within 5 %). The
    # multipliers are updated once a step, so the largest overshoot grows with the step, nearly in
    # proportion: 2.6 % at 200 us, 3.8 % at 312 us, 4.9 % at this scene's automatic 401 us, 6.2 % at
    # the Gershgorin bound's 524 us (round 14 of issue 16: scripts/bench_stable_step_bound.py
    # --contact-overshoot; not strictly, 4.8 % at the Gershgorin bound's 408 us)
    for pair, tol in FTOLN.items():
        assert s[pair]["max_penetration_m"] <= 1.05 * tol, (pair, s[pair])
        assert s[pair]["final_penetration_m"] <= 1.05 * tol, (pair, s[pair])
        g = _gaps(res, pair)
        assert np.nanmin(np.where(np.isfinite(g), g, np.inf)) >= -1.05 * tol, pair   # no node ends behind a target


def test_icp_tongue_pressed_on_the_palate_holds_ftoln(icp_dir):
    res = _push_up(f"icp:{icp_dir}", 0.3)
    s = res.summary["contact"]
    assert s["hard_palate"]["final_force_N"] > 0.05
    # hard palate and mandible: held at FTOLN throughout
    for pair in ("hard_palate", "mandible"):
        tol = FTOLN[pair]
        assert s[pair]["max_penetration_m"] <= 1.05 * tol, (pair, s[pair])
        g = _gaps(res, pair)
        assert np.nanmin(np.where(np.isfinite(g), g, np.inf)) >= -1.05 * tol, pair
    # the reference mesh starts with tongue nodes up to 0.7 mm inside the soft palate: they are
    # pushed out (slowly: the tissue creeps with beta = 0.7 s; ~0.4 mm left after 1 s), never deeper
    init = s["soft_palate"]["max_penetration_m"]
    assert 0.5e-3 < init < 0.8e-3
    assert s["soft_palate"]["final_penetration_m"] < 0.9 * init
    g = _gaps(res, "soft_palate")
    assert np.nanmin(np.where(np.isfinite(g), g, np.inf)) >= -init


def test_the_built_in_supine_tongue_ends_with_a_push_from_outside_the_soft_palate_unless_released():
    """The built-in tongue supine (scenes/paper/fig3_supine.toml, the paper preset, 1 s): by default
    it ends with soft-palate nodes that a held multiplier pushes from more than FTOLN outside the
    target (0.27 N of the pair's 0.39 N, scripts/compare_al_release.py); with ``[contact] al_release
    = true`` nodes are released and none is left so. The summary reports both."""
    from tongue_fem.run import run_scene

    out = {}
    for release in (False, True):
        r = run_scene("scenes/paper/fig3_supine.toml", overrides=['time.quality="paper"', "output.contour=false",
                                                                  f"contact.al_release={str(release).lower()}"],
                      write=False)
        assert r.ok, r.message
        out[release] = r.summary["contact"]["soft_palate"]
    held, released = out[False], out[True]
    assert held["multiplier_releases"] == 0 and held["final_held_off_force_N"] > 0.5 * held["final_force_N"] > 0.1
    assert released["multiplier_releases"] > 0 and released["final_held_off_force_N"] == 0.0
    assert released["final_penetration_m"] <= 1.05 * released["ftoln_m"]


def test_al_release_reaches_the_contact_and_defaults_to_off():
    """[contact] al_release (round 16): false by default (the numbers of rounds 1-16), the scene's
    value is the component's, and a value that is not a boolean is refused naming the key."""
    import pytest

    from tongue_fem.build import build_model
    from tongue_fem.scene import SceneError

    scene = push_up_scene("builtin:tongue", 0.01)
    assert [c for c in build_model(scene).model.components if c.name == "contact"][0].al_release is False
    scene["contact"]["al_release"] = True
    assert [c for c in build_model(scene).model.components if c.name == "contact"][0].al_release is True
    scene["contact"]["al_release"] = "yes"
    with pytest.raises(SceneError, match="al_release"):
        build_model(scene)


def test_al_relaxation_reaches_the_contact_and_is_checked():
    """[contact] al_relaxation (round 16 of issue 16): the scene's value is the component's; outside
    (0, 1] the scene is refused naming the key. The default, 1, is the textbook lambda <- p."""
    import pytest

    from tongue_fem.build import build_model
    from tongue_fem.scene import SceneError

    scene = push_up_scene("builtin:tongue", 0.01)
    assert [c for c in build_model(scene).model.components if c.name == "contact"][0].al_relaxation == 1.0
    scene["contact"]["al_relaxation"] = 0.3
    assert [c for c in build_model(scene).model.components if c.name == "contact"][0].al_relaxation == 0.3
    for bad in (0.0, 1.5):
        scene["contact"]["al_relaxation"] = bad
        with pytest.raises(SceneError, match="al_relaxation"):
            build_model(scene)
