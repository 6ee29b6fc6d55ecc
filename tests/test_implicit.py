"""Implicit integrators (backward Euler, Newmark, static): equilibrium vs the explicit path,
quadratic Newton convergence, Newmark energy conservation, backward-Euler numerical damping of the
first bending mode against the amplification factor, the tangent vs finite differences, rigid
regions and the Newton failure message."""
import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from tongue_fem.build import build_model
from tongue_fem.integrators import CentralDifference
from tongue_fem.integrators import implicit
from tongue_fem.loads import Springs
from tongue_fem.model import RigidBody, SimulationError
from tongue_fem.simulation import Simulation

# box_cantilever.toml: 4 x 1 x 1 cm, c10 = 2e5 Pa neo-Hookean, K = 2e6 Pa, clamped at x = 0
L = 0.04


def _cantilever(gravity=True, alpha=0.0, div=(16, 4, 4)):
    scene = {"mesh": {"source": "builtin:box", "size": [L, 0.01, 0.01], "divisions": list(div), "formulation": "fbar"},
             "material": {"model": "neo_hookean", "c10": 2.0e5, "bulk_modulus": 2.0e6},
             "fixed": [{"nodes": "x <= 0.0"}], "damping": {"alpha": alpha}}
    if gravity:
        scene["gravity"] = {"head": "upright"}
    return build_model(scene).model


def _tip(m):
    return np.flatnonzero(np.isclose(m.X[:, 0], L))


def _static(m, **kw):
    st = implicit.make("static", m, {"tolerance": 1e-10, "load_steps": 1, **kw})
    s0 = m.initial_state()
    s1 = s0.copy()
    st.step(m, s0, s1, m.passive_control(), 1.0)
    return st, s1


@pytest.fixture(scope="module")
def hanging():
    """The cantilever's static gravity deflection (integrator, state)."""
    m = _cantilever()
    st, s = _static(m)
    return m, st, s


def _first_mode(m):
    """(omega_1 [rad/s], mode (n, 3) M-normalised): the first vertical (z) bending mode of the
    reference stiffness on the free dofs (the square section makes the y and z modes a degenerate
    pair: the z mode is the pair's combination with no y motion at the tip)."""
    K = m.element_tangent(m.X, m.passive_control())
    free = np.flatnonzero(~np.repeat(m.fixed, 3))
    Kf = K.tocsr()[free][:, free]
    Mf = sp.diags(np.repeat(m.mass, 3)[free])
    lam, vec = spla.eigsh(Kf, k=2, M=Mf.tocsc(), sigma=0.0, which="LM")
    assert abs(lam[1] - lam[0]) < 1e-6 * lam[0]
    V = np.zeros((3 * m.n_nodes, 2))
    V[free] = vec
    tip_z = 3 * _tip(m) + 2
    cz = V[tip_z].sum(0)
    phi = V @ cz
    phi /= np.sqrt(np.sum(np.repeat(m.mass, 3) * phi * phi))
    return float(np.sqrt(lam.mean())), phi.reshape(-1, 3)


def _modal_energy(m, s, phi, w):
    """1/2 (qdot^2 + w^2 q^2) of the mode phi (M-normalised): q = phi^T M (x - X)."""
    q = float(np.sum(m.mass[:, None] * phi * (s.x - m.X)))
    qd = float(np.sum(m.mass[:, None] * phi * s.v))
    return 0.5 * (qd * qd + w * w * q * q)


# ====================================================================== static
def test_static_cantilever_agrees_with_explicit_run_to_rest_and_converges_quadratically(hanging):
    m, st, s = hanging
    tip = _tip(m)
    w_static = float((s.x[tip, 2] - m.X[tip, 2]).mean())
    assert -3.6e-4 < w_static < -3.2e-4  # Euler-Bernoulli 0.334 mm (+ shear deformation)

    # quadratic convergence: relative residuals of the full Newton solve
    r = np.array(s.memory.integrator.residual_history)
    assert r[-1] <= 1e-10 and len(r) <= 7
    tail = r[-3:]  # the last two ratios r_{k+1} / r_k^2 stay bounded, digits roughly double
    assert tail[2] / tail[1] ** 2 < 1e3 and tail[1] / tail[0] ** 2 < 1e3, r
    assert np.log10(tail[2]) < 1.6 * np.log10(tail[1]), r

    # explicit central difference, heavily damped, run to rest
    me = _cantilever(alpha=200.0)
    cd = CentralDifference(me)
    sim = Simulation(me, cd, duration=0.25, keep_positions=False, output_every=0.25)
    sim.run()
    w_cd = float((sim.state.x[tip, 2] - me.X[tip, 2]).mean())
    assert abs(w_cd - w_static) < 5e-3 * abs(w_static), (w_cd, w_static)


def test_static_load_stepping_reaches_the_same_equilibrium(hanging):
    m, _, s_ref = hanging
    st, s = _static(m, load_steps=4)
    assert [round(mu, 6) for mu, _ in s.memory.integrator.increment_log] == [0.25, 0.5, 0.75, 1.0]
    assert np.abs(s.x - s_ref.x).max() < 1e-9
    # a second quasi-static step at the same control: already in equilibrium, no iteration
    s2 = s.copy()
    st.step(m, s, s2, m.passive_control(), 1.0)
    assert len(s2.memory.integrator.residual_history) == 1 and np.abs(s2.x - s.x).max() < 1e-12


# ====================================================================== dynamics
def _release(hanging, name, dt, n_steps, **kw):
    """Release the hanging cantilever without gravity; (model, states list, integrator)."""
    m_g, _, s_hang = hanging
    m = _cantilever(gravity=False)
    integ = implicit.make(name, m, {"tolerance": 1e-11, **kw})
    s0 = m.initial_state()
    s0.x[:] = s_hang.x
    s1 = s0.copy()
    c = m.passive_control()
    states = [s0.copy()]
    for _ in range(n_steps):
        integ.step(m, s0, s1, c, dt)
        states.append(s1.copy())
        s0, s1 = s1, s0
    return m, states, integ


def test_newmark_conserves_energy_of_undamped_free_vibration(hanging):
    # (1) small amplitude (first-mode shape, tip at L / 4000): the cantilever is then linear to
    # ~1e-8 (geometric terms ~ rotation^2) and average acceleration conserves KE + W per period
    m = _cantilever(gravity=False)
    w1, phi = _first_mode(m)
    T = 2 * np.pi / w1
    n = 32
    tip = _tip(m)
    integ = implicit.make("newmark", m, {"tolerance": 1e-11})
    s0 = m.initial_state()
    s0.x += 1e-5 * phi / phi[tip, 2].mean()
    s1 = s0.copy()
    c = m.passive_control()
    E, wz = [], []
    for k in range(n + 1):
        E.append(integ.kinetic_energy(s0) + m.elastic_forces(s0.x, c, np.zeros_like(s0.x)))
        wz.append((s0.x[tip, 2] - m.X[tip, 2]).mean())
        if k < n:
            integ.step(m, s0, s1, c, T / n)
            s0, s1 = s1, s0
    E = np.array(E)
    assert np.abs(E - E[0]).max() / E[0] < 1e-6, np.abs(E - E[0]).max() / E[0]
    assert min(wz) < -0.9e-5 and wz[-1] > 0.9e-5  # a full period: back near the start

    # (2) large amplitude (released from the gravity deflection): the scheme's own balance
    # KE1 - KE0 = (f0 + f1)/2 . (x1 - x0) holds to the Newton tolerance, and the energy
    # integrator.energy_n reports matches the state at the step end
    m, states, integ = _release(hanging, "newmark", T / 32, 16)
    mis = 0.0
    f = [np.zeros_like(m.X) for _ in states]
    for s, fi in zip(states, f):
        m.elastic_forces(s.x, c, fi)
    for k in range(len(states) - 1):
        dKE = integ.kinetic_energy(states[k + 1]) - integ.kinetic_energy(states[k])
        mis += abs(dKE - 0.5 * np.sum((f[k] + f[k + 1]) * (states[k + 1].x - states[k].x)))
    W0 = m.elastic_forces(states[0].x, c, np.zeros_like(m.X))
    assert mis < 1e-9 * W0
    energies = states[-1].memory.integrator.energies
    assert energies["time"] == pytest.approx(states[-1].t)
    assert energies["kinetic"] == pytest.approx(integ.kinetic_energy(states[-1]), rel=1e-12)


def test_backward_euler_damps_the_first_mode_by_its_amplification_factor(hanging):
    m = _cantilever(gravity=False)
    w1, phi = _first_mode(m)
    T = 2 * np.pi / w1
    n = 20
    dt = T / n
    m, states, integ = _release(hanging, "backward_euler", dt, n)
    E = np.array([_modal_energy(m, s, phi, w1) for s in states])
    # z = v + i w q obeys z1 = z0 / (1 - i w dt): modal energy ratio per step 1 / (1 + w^2 dt^2)
    expected = (1.0 + (w1 * dt) ** 2) ** (-n)
    measured = E[-1] / E[0]
    assert 0.1 < expected < 0.3
    assert measured == pytest.approx(expected, rel=0.03), (measured, expected)
    # and per step, it decays monotonically (no energy gain)
    assert np.all(np.diff(E) < 0)


def test_newmark_through_simulation_with_auto_step_and_modified_newton(hanging):
    m = _cantilever()
    integ = implicit.make("newmark", m, {"tolerance": 1e-8, "safety": 0.9, "default_dt": 0.002})
    lim, src, idx = integ.stable_dt(m.passive_control())
    assert src == "implicit" and lim == pytest.approx(0.002 / 0.9)
    sim = Simulation(m, integ, duration=0.02, keep_positions=False)
    assert sim.dt == pytest.approx(0.002)
    sim.run()
    assert sim.state.step == 10
    # the factorisation is reused: far fewer factorisations than iterations
    stats = sim.state.memory.integrator.stats
    assert stats["factorizations"] < stats["iterations"] / 2
    # energy balance: kinetic + strain + gravity potential = 0 (started at rest, undamped) up to
    # the trapezoidal rule's error on the geometric nonlinearity (~1e-5 here)
    e = sim.energies()
    V = sum(m.potential_energy(sim.state).values())
    assert abs(e["kinetic"] + e["strain"] + V) < 1e-4 * e["strain"]


# ====================================================================== tangent
def test_tangent_with_gravity_and_springs_matches_finite_differences():
    m = _cantilever(div=(4, 2, 2))
    tipn = _tip(m)
    m.components.append(Springs(tipn, -np.ones(len(tipn), np.int64), m.X[tipn] + [0.0, 0.0, 0.01],
                                np.full(len(tipn), 50.0), np.full(len(tipn), 0.008)))
    rng = np.random.default_rng(3)
    s = m.initial_state()
    s.x += 4e-4 * rng.standard_normal(s.x.shape) * ~m.fixed[:, None]
    c = m.passive_control()
    K = m.tangent(s, c)
    d = rng.standard_normal(s.x.shape) * ~m.fixed[:, None]
    h = 1e-7
    f = np.zeros_like(s.x)
    fp, fm = np.zeros_like(f), np.zeros_like(f)
    sp_, sm_ = s.copy(), s.copy()
    sp_.x += h * d
    sm_.x -= h * d
    m.forces(sp_, c, fp)
    m.forces(sm_, c, fm)
    fd = -(fp - fm).reshape(-1) / (2 * h)
    Kd = K @ d.reshape(-1)
    assert np.linalg.norm(Kd - fd) < 1e-6 * np.linalg.norm(Kd)


# ====================================================================== rigid regions
def test_backward_euler_with_a_rigid_region_on_springs_keeps_it_rigid_and_converges():
    m = _cantilever(div=(8, 2, 2))
    rig = np.flatnonzero(m.X[:, 0] >= 0.03 - 1e-12)
    m.rigid_bodies.append(RigidBody.from_nodes("end", rig, m.X, m.mass))
    tipn = _tip(m)
    m.components.append(Springs(tipn[:2], -np.ones(2, np.int64), m.X[tipn[:2]] + [0.0, 0.01, 0.0],
                                np.full(2, 20.0), np.full(2, 0.0)))
    integ = implicit.make("backward_euler", m, {"tolerance": 1e-9, "newton": "full"})
    s0 = m.initial_state()
    s1 = s0.copy()
    c = m.passive_control()
    D0 = np.linalg.norm(m.X[rig][:, None] - m.X[rig][None], axis=2)
    for _ in range(5):
        integ.step(m, s0, s1, c, 0.005)
        s0, s1 = s1, s0
        assert s0.memory.integrator.residual_history[-1] <= 1e-9
        assert len(s0.memory.integrator.residual_history) <= 8
    D = np.linalg.norm(s0.x[rig][:, None] - s0.x[rig][None], axis=2)
    assert np.abs(D - D0).max() < 1e-12
    rs = s0.rigid[0]
    assert rs.com[2] < m.rigid_bodies[0].com0[2] - 1e-6  # it sags under gravity
    assert rs.com[1] > m.rigid_bodies[0].com0[1]         # and is pulled toward +y by the springs
    assert np.allclose(rs.rotation @ rs.rotation.T, np.eye(3), atol=1e-12)


# ====================================================================== failure
def test_newton_failure_raises_with_the_iteration_log():
    m = _cantilever(div=(4, 2, 2))
    integ = implicit.make("backward_euler", m, {"tolerance": 1e-14, "max_iterations": 2, "newton": "modified",
                                               "contraction": 1.0})
    s0 = m.initial_state()
    s1 = s0.copy()
    with pytest.raises(SimulationError) as ei:
        integ.step(m, s0, s1, m.passive_control(), 0.05)
    msg = str(ei.value)
    assert "Newton failed" in msg and "iter  0" in msg and "iter  2" in msg and "|r|/|f|" in msg
    assert "after 4 automatic step cuts to dt = 0.00313 s" in msg  # the default max_step_cuts = 4
    assert ei.value.step == 1 and ei.value.status == "unstable"


def test_a_failed_step_is_taken_again_as_half_steps_exactly():
    """A step that fails is replaced by two half steps (recursively), which are exactly the steps an
    integrator given the halved dt would take: here dt = 0.1 fails, 0.05 fails, 0.025 converges, so
    the step is four steps of 0.025 (three cuts), bit for bit, and keeps its step number and time."""
    m = _cantilever(div=(4, 2, 2))
    ctl = m.passive_control()

    class FailsAboveDt(implicit.BackwardEuler):
        def _step(self, model, s0, s1, control, dt):
            if dt > 0.03:
                raise SimulationError("Newton failed (test)", status="unstable", step=s0.step + 1, time=s0.t + dt)
            super()._step(model, s0, s1, control, dt)

    cut = FailsAboveDt(m, {"tolerance": 1e-10})
    s0 = m.initial_state()
    s1 = s0.copy()
    cut.step(m, s0, s1, ctl, 0.1)
    ref = implicit.make("backward_euler", m, {"tolerance": 1e-10})
    r = m.initial_state()
    for _ in range(4):
        r1 = r.copy()
        ref.step(m, r, r1, ctl, 0.025)
        r = r1
    assert np.array_equal(s1.x, r.x) and np.array_equal(s1.v, r.v) and np.array_equal(s1.a, r.a)
    assert s1.dissipated == r.dissipated and s1.work_external == r.work_external
    assert s1.step == 1 and s1.t == 0.1
    assert s1.memory.integrator.stats["step_cuts"] == 3


def test_step_cuts_rescue_a_real_newton_failure_and_never_touch_converging_steps():
    """A soft cantilever dropped under gravity with 8 Newton iterations allowed: the 50 ms step fails
    without cuts and converges with them; a step that converges is the same with and without cuts."""
    scene = {"mesh": {"source": "builtin:box", "size": [L, 0.01, 0.01], "divisions": [4, 2, 2], "formulation": "fbar"},
             "material": {"model": "neo_hookean", "c10": 300.0, "bulk_modulus": 3000.0},
             "fixed": [{"nodes": "x <= 0.0"}], "gravity": {"head": "upright"}}
    m = build_model(scene).model
    ctl = m.passive_control()
    cfg = {"tolerance": 1e-6, "max_iterations": 8}
    s0 = m.initial_state()
    with pytest.raises(SimulationError, match="Newton failed"):
        implicit.make("backward_euler", m, {**cfg, "max_step_cuts": 0}).step(m, s0, s0.copy(), ctl, 0.05)
    s1 = s0.copy()
    implicit.make("backward_euler", m, cfg).step(m, s0, s1, ctl, 0.05)
    assert s1.memory.integrator.stats["step_cuts"] > 0 and s1.step == 1 and s1.t == 0.05
    assert np.all(np.isfinite(s1.x)) and s1.x[:, 2].min() < m.X[:, 2].min() - 0.005  # it fell
    # through a Simulation: the cut steps keep the run's steps, frame times and summary counters
    b = build_model({**scene, "time": {"integrator": "backward_euler", "dt": 0.05, **cfg}, "output": {"every": 0.05}})
    sim = Simulation(b.model, b.integrator, b.settings, duration=0.1).run()
    assert sim.steps_taken == 2 and sim.state.t == 0.1 and sim.state.step == 2
    assert list(sim.history["time"]) == [0.0, 0.05, 0.1]
    assert sim.state.memory.integrator.stats["step_cuts"] > 0
    a, b = s0.copy(), s0.copy()  # a 5 ms step converges: identical with 0 and 4 cuts allowed
    s0b = m.initial_state()
    implicit.make("backward_euler", m, {**cfg, "max_step_cuts": 0}).step(m, s0, a, ctl, 0.005)
    implicit.make("backward_euler", m, cfg).step(m, s0b, b, ctl, 0.005)
    assert np.array_equal(a.x, b.x) and b.memory.integrator.stats["step_cuts"] == 0


def test_make_rejects_unknown_names_and_rotation_log_inverts_exp():
    m = _cantilever(div=(2, 1, 1))
    with pytest.raises(ValueError):
        implicit.make("crank_nicolson", m, {})
    from tongue_fem.integrators.rigid import rotation_from_vector, rotation_vector

    rng = np.random.default_rng(0)
    for th in (1e-8, 0.3, 2.0, np.pi - 1e-6):
        n = rng.standard_normal(3)
        phi = th * n / np.linalg.norm(n)
        assert np.allclose(rotation_vector(rotation_from_vector(phi)), phi, atol=1e-6 * max(th, 1e-3))
