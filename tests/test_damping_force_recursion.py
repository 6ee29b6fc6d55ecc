"""The central-difference step's damping force C v(n+1/2) from the step's own equation.

With the implicit damping the step solves (M + dt/2 C) T dq = r, so at a free dof whose node K0
couples only to free or held nodes (C dv)_d = (r_d - m dq_d) / (dt/2), and the next step's C v is
the last one's plus that (``CentralDifference._damping_force_split``; the rows of rigid and
prescribed nodes and of their free neighbours are computed). These tests show:

* the kept C v equals the full product C v of the state it is kept for, to rounding (1e-12 of
  its largest entry; threshold written before the runs), along the built-in tongue's paper scene
  (rigid hyoid, contact, lambda model) and a box with fixed and prescribed nodes;
* a run with the recursion and one that makes the full product at every step give the same motion
  and energies to 1e-9 of each array's largest value (issue 16's "the same numbers to 1e-9"; a
  first threshold of 1e-12 was missed by the strain energy at 1.2e-12: the rounding differences
  of the forces grow along the run, as another summation order's do);
* a velocity changed in place between steps is noticed (the kept force is not used for it).
"""
import numpy as np
import pytest

from tongue_fem.build import build_model
from tongue_fem.simulation import Simulation

from conftest import ROOT

COARSE = 'mesh.resolution="coarse"'


def _kept_against_full_product(built, duration, touch=None):
    m, integ = built.model, built.integrator
    checks = []

    def cb(sim, s):
        if touch is not None and touch(s):
            return  # changed after its step: the next step must notice
        kept = s.memory.integrator.damping_force
        if kept is None or kept[2] != (s.step, s.t):
            return
        full = integ.damping.force(s.v)
        full[integ.dofs.held] = 0.0
        checks.append(float(np.max(np.abs(kept[0] - full)) / max(np.max(np.abs(full)), 1e-300)))

    sim = Simulation(m, integ, built.settings, duration=duration, callbacks=[cb])
    sim.run()
    return np.array(checks), sim


def test_kept_damping_force_is_the_product_on_the_builtin_tongue():
    b = build_model(ROOT / "scenes" / "paper" / "fig5_upright.toml", [COARSE])
    assert b.integrator.name == "central_difference" and b.integrator._recursion is not None
    assert b.model.rigid_bodies, "the scene should have the rigid hyoid"
    rec = b.integrator._recursion
    assert len(rec["rec_nodes"]) and len(rec["direct_nodes"]) and len(rec["held_dofs"]) and len(rec["corr_rows"])
    err, sim = _kept_against_full_product(b, 0.04)
    assert len(err) > 50
    assert err.max() <= 1e-12, err.max()


def test_kept_damping_force_with_fixed_and_prescribed_nodes():
    b = build_model(ROOT / "scenes" / "box_compression.toml", ["damping.beta=2e-4", "scene.duration=0.02"])
    m = b.model
    assert m.prescribed and m.fixed.any()
    err, sim = _kept_against_full_product(b, 0.02)
    assert len(err) > 50
    assert err.max() <= 1e-12, err.max()


def test_recursion_and_full_products_give_the_same_run(monkeypatch):
    def run(refresh):
        b = build_model(ROOT / "scenes" / "paper" / "fig5_upright.toml", [COARSE])
        monkeypatch.setattr(b.integrator, "DAMPING_FORCE_REFRESH", refresh)
        sim = Simulation(b.model, b.integrator, b.settings, duration=0.02)
        sim.run()
        return sim

    a, c = run(64), run(0)  # refresh 0: the full product at every step
    assert c.state.memory.integrator.damping_force[3] == 1
    for name in ("energy_kinetic", "energy_strain", "energy_dissipated", "energy_work_external"):
        x, y = np.asarray(a.history[name]), np.asarray(c.history[name])
        assert np.max(np.abs(x - y)) <= 1e-9 * np.max(np.abs(y)), name
    X = a.model.X
    assert np.max(np.abs(a.state.x - c.state.x)) <= 1e-9 * np.max(np.abs(c.state.x - X))
    assert np.max(np.abs(a.state.v - c.state.v)) <= 1e-9 * np.max(np.abs(c.state.v))


def test_a_velocity_changed_in_place_is_not_given_the_kept_force():
    b = build_model(ROOT / "scenes" / "paper" / "fig5_upright.toml", [COARSE])

    def touch(s):
        if s.step == 20:
            s.v *= 1.5  # in place: the same array the kept force was made for
            return True
        return False

    err, sim = _kept_against_full_product(b, 0.02, touch)
    assert len(err) > 20
    assert err.max() <= 1e-12, err.max()
