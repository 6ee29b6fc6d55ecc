"""Paper section 3.2 / Figure 2 on a tongue: the reflex gain c = 112 1/m (from the 2D models) makes
the lambda loop unstable where c = 40 1/m stays stable, for the same scene and the same step.

Built-in tongue (coarse), Figure 5 commands, 15 ms delay, central difference at a fixed 60 us step.
With the paper's beta = 0.7 s both gains are stable (c = 112 with a 20x larger sustained force
oscillation, REPRODUCTION.md); the instability shows once the stiffness-proportional damping is
lighter, here beta = 0.1 s: the c = 112 run's oscillation grows until an element inverts, the
c = 40 run's decays.
"""
import numpy as np
import pytest

from tongue_fem.run import run_scene

SCENE = "scenes/paper/fig2_c40.toml"


def _run(c):
    ov = [f"muscles.c={c}", "mesh.resolution='coarse'", "damping.beta=0.1", "time.dt=6e-5", "output.every=0.002"]
    return run_scene(SCENE, duration=0.5, overrides=ov, write=False)


def _oscillation_growth(res):
    t = np.asarray(res.history["time"])
    F = np.asarray(res.history["muscle_force"]).sum(1)
    sel = (t >= 0.1) & np.isfinite(F)
    t, F = t[sel], F[sel]
    r = F - np.polyval(np.polyfit(t, F, 2), t)
    h = len(r) // 2
    return np.sqrt(np.mean(r[h:] ** 2)) / np.sqrt(np.mean(r[:h] ** 2))


@pytest.fixture(scope="module")
def runs():
    return {c: _run(c) for c in (40.0, 112.0)}


def test_c40_is_stable(runs):
    r = runs[40.0]
    assert r.status == "ok", r.message
    assert _oscillation_growth(r) < 1.0          # the force oscillation decays


def test_c112_goes_unstable_with_the_same_step(runs):
    r = runs[112.0]
    assert r.status in ("unstable", "inverted"), r.status
    assert "step" in r.message
    assert r.state.t < 0.5                        # it did not reach the end
    assert _oscillation_growth(r) > 1.2           # a growing oscillation before it stopped


def test_saturated_step_instability_is_caught():
    """Above the force-velocity damper's bound (dt B <= 2 M) the c = 112 tongue does not blow up:
    it settles into a period-2 limit cycle (velocities flip sign every step). The health check
    stops it as unstable instead of returning a smooth-looking, wrong answer."""
    ov = ["mesh.resolution='coarse'", "time.dt=2.1e-4", "time.allow_unstable=true", "output.every=0.002"]
    r = run_scene("scenes/paper/fig2_c112.toml", duration=0.5, overrides=ov, write=False)
    assert r.status == "unstable", r.message
    assert "velocity reversal" in r.message and "step" in r.message
    # the stop names the nodes that carry it; this scene has no contact to blame
    assert "The reversal is carried by nodes" in r.message and "contact" not in r.message
    # the automatic step (within the bound) runs the same scene cleanly
    ok = run_scene("scenes/paper/fig2_c112.toml", duration=0.3, overrides=ov[:1] + ov[3:], write=False)
    assert ok.status == "ok", ok.message
    assert ok.summary["dt"] < 2.1e-4
