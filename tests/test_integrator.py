"""Central difference with Rayleigh damping: energy, wave speed, stability limits, rigid regions."""
import numpy as np
import pytest

from tongue_fem.build import build_model
from tongue_fem.loads import gravity_direction
from tongue_fem.loads.springs import _spring_forces
from tongue_fem.model import SimulationError
from tongue_fem.simulation import Simulation
from tongue_fem.stable_step import max_frequency

SOFT = {"model": "neo_hookean", "c10": 2.0e4, "bulk_modulus": 2.0e5, "density": 1000.0}


def _box(size, div, fixed=("x <= 0.0",), material=SOFT, damping=None, extra=None, formulation="fbar"):
    scene = {"mesh": {"source": "builtin:box", "size": list(size), "divisions": list(div), "formulation": formulation},
             "material": dict(material), "fixed": [{"nodes": f} for f in fixed]}
    if damping:
        scene["damping"] = damping
    scene.update(extra or {})
    return build_model(scene)


def _run_steps(b, n, dt, v0=None):
    m, integ = b.model, b.integrator
    s0 = m.initial_state()
    if v0 is not None:
        s0.v[:] = v0
        s0.v[m.fixed] = 0.0
    s1 = s0.copy()
    c = m.passive_control()
    energies = []
    for _ in range(n):
        integ.step(m, s0, s1, c, dt)
        e = s1.memory.integrator.energies
        energies.append(e["kinetic"] + e["strain"])
        s0, s1 = s1, s0
    return s0, np.array(energies)


def test_undamped_free_vibration_energy_drift_below_0p1_percent_over_1e4_steps():
    b = _box((0.02, 0.005, 0.005), (6, 2, 2))
    m = b.model
    L = 0.02
    v0 = np.zeros_like(m.X)
    v0[:, 2] = 0.05 * np.sin(np.pi * m.X[:, 0] / (2 * L))  # first-bending-like velocity field [m/s]
    dt = 0.9 * b.integrator.stable_dt(m.passive_control())[0]
    _, E = _run_steps(b, 10_000, dt, v0)
    E0 = E[0]
    assert E0 > 0
    drift = np.abs(E - E0).max() / E0
    assert drift < 1e-3, f"energy drift {drift:.2e}"


def test_wave_speed_of_a_laterally_confined_bar_matches_dilatational_speed():
    # 1D strain (y, z fixed everywhere): longitudinal waves travel at c = sqrt((K + 4/3 mu) / rho);
    # the fixed-free bar's first mode has omega_1 = (pi / 2) c / L.
    L, n = 0.06, 60
    b = build_model({"mesh": {"source": "builtin:box", "size": [L, 0.001, 0.001], "divisions": [n, 1, 1]},
                     "material": dict(SOFT), "fixed": [{"nodes": "x <= 0.0"}, {"nodes": "all", "components": ["y", "z"]}]})
    m = b.model
    mu, K, rho = 2 * SOFT["c10"], SOFT["bulk_modulus"], SOFT["density"]
    c = np.sqrt((K + 4.0 / 3.0 * mu) / rho)
    # start from the first-mode shape u_x = a sin(pi x / 2L), at rest
    s0 = m.initial_state()
    s0.x[:, 0] += 1e-5 * np.sin(np.pi * m.X[:, 0] / (2 * L))
    s1 = s0.copy()
    ctrl = m.passive_control()
    dt = 0.5 * b.integrator.stable_dt(m.passive_control())[0]
    tip = np.flatnonzero(np.isclose(m.X[:, 0], L))
    T_expected = 2 * np.pi / (np.pi / 2 * c / L)
    ts, us = [], []
    while s0.t < 2.2 * T_expected:
        b.integrator.step(m, s0, s1, ctrl, dt)
        s0, s1 = s1, s0
        ts.append(s0.t)
        us.append(s0.x[tip, 0].mean() - L)
    us = np.array(us)
    ts = np.array(ts)
    # downward zero crossings, linearly interpolated
    idx = np.flatnonzero((us[:-1] > 0) & (us[1:] <= 0))
    tc = ts[idx] + (ts[idx + 1] - ts[idx]) * us[idx] / (us[idx] - us[idx + 1])
    assert len(tc) >= 2
    T = np.diff(tc).mean()
    c_measured = (2 * np.pi / T) * 2 * L / np.pi
    assert abs(c_measured / c - 1) < 0.02, (c_measured, c)


def test_dt_above_limit_is_refused_with_the_limit_in_the_message():
    b = _box((0.02, 0.005, 0.005), (4, 1, 1))
    lim = b.integrator.stable_dt(b.model.passive_control())[0]
    with pytest.raises(SimulationError, match=f"{lim:.4g}"):
        Simulation(b.model, b.integrator, duration=0.01, dt=1.05 * lim)
    # allowed when asked for
    Simulation(b.model, b.integrator, duration=0.01, dt=1.05 * lim, allow_unstable=True)


def test_run_at_0p9_of_limit_is_stable_for_1e4_steps():
    b = _box((0.02, 0.005, 0.005), (4, 1, 1), extra={"gravity": {}})
    lim = b.integrator.stable_dt(b.model.passive_control())[0]
    sim = Simulation(b.model, b.integrator, duration=10_000 * 0.9 * lim * (1 - 1e-9), dt=0.9 * lim, output_every=1.0)
    sim.run()
    assert sim.steps_taken >= 10_000 - 1
    assert np.isfinite(sim.state.x).all()
    assert np.abs(sim.state.x - b.model.X).max() < 0.01


def test_paper_beta_implicit_is_stable_at_undamped_step_where_explicit_is_not():
    damping = {"alpha": 10.0, "beta": 0.7, "beta_treatment": "implicit"}
    # the element bound (named: the limit is compared with its 2 / w below)
    element = {"gravity": {}, "time": {"stable_step": "element"}}
    b = _box((0.02, 0.005, 0.005), (4, 1, 1), damping=damping, extra=element)
    lim = b.integrator.stable_dt(b.model.passive_control())[0]
    # the implicit treatment keeps the undamped limit 2 / w_max
    w, _, _ = max_frequency(b.model, b.model.passive_control(), b.integrator.stable_step.factor)
    assert lim == pytest.approx(2.0 / w)
    sim = Simulation(b.model, b.integrator, duration=2000 * 0.9 * lim, dt=0.9 * lim, output_every=1.0)
    sim.run()
    assert np.isfinite(sim.state.x).all()
    # the heavy damping leaves the box creeping toward its sag, with no kinetic energy to speak of
    e = sim.step_energies()
    assert e["kinetic"] < 1e-3 * e["strain"]
    # the explicit treatment at the same step diverges and is caught
    damping["beta_treatment"] = "explicit"
    be = _box((0.02, 0.005, 0.005), (4, 1, 1), damping=damping, extra=element)
    lim_e = be.integrator.stable_dt(be.model.passive_control())[0]
    assert lim_e < 0.05 * lim  # the damped explicit limit is far smaller
    sim = Simulation(be.model, be.integrator, duration=2000 * 0.9 * lim, dt=0.9 * lim, allow_unstable=True,
                     output_every=1.0)
    with pytest.raises(SimulationError) as ei:
        sim.run()
    assert ei.value.status in ("unstable", "inverted")
    assert ei.value.step is not None and ei.value.time is not None


@pytest.mark.parametrize("head, expected", [
    ("upright", (0, 0, -1)), ("supine", (1, 0, 0)), ("prone", (-1, 0, 0)), ("head_down", (0, 0, 1)),
    (90.0, (1, 0, 0)), (45.0, (np.sqrt(0.5), 0, -np.sqrt(0.5)))])
def test_gravity_direction_for_head_orientations(head, expected):
    assert np.allclose(gravity_direction(head), expected, atol=1e-15)


def test_gravity_cantilever_sags_in_the_direction_of_gravity():
    for head, axis, sign in (("upright", 2, -1), ("supine", 0, +1)):
        b = _box((0.02, 0.005, 0.005), (4, 1, 1), fixed=("z <= 0.0",) if head == "supine" else ("x <= 0.0",),
                 damping={"alpha": 100.0}, extra={"gravity": {"head": head}})
        sim = Simulation(b.model, b.integrator, duration=0.05, output_every=1.0)
        sim.run()
        u = sim.state.x - b.model.X
        k = int(np.argmax(np.abs(u[:, axis])))
        assert np.sign(u[k, axis]) == sign


def _spring_forces_reference(x, node, other, anchor, k, l0):
    f = np.zeros_like(x)
    E = 0.0
    for s in range(len(node)):
        pb = x[other[s]] if other[s] >= 0 else anchor[s]
        d = pb - x[node[s]]
        ln = np.linalg.norm(d)
        T = k[s] * (ln - l0[s])
        f[node[s]] += T * d / ln
        if other[s] >= 0:
            f[other[s]] -= T * d / ln
        E += 0.5 * k[s] * (ln - l0[s]) ** 2
    return f, E


def test_spring_kernel_matches_numpy_reference():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(10, 3))
    node = np.array([0, 1, 2, 3, 4], np.int64)
    other = np.array([5, -1, 6, -1, 0], np.int64)
    anchor = rng.normal(size=(5, 3))
    k = rng.uniform(1, 50, 5)
    l0 = rng.uniform(0.1, 1.0, 5)
    f = np.zeros_like(x)
    E = _spring_forces(x, node, other, anchor, k, l0, f)
    fr, Er = _spring_forces_reference(x, node, other, anchor, k, l0)
    assert np.allclose(f, fr, rtol=1e-12, atol=1e-14 * np.abs(fr).max())
    assert E == pytest.approx(Er, rel=1e-12)


def test_rigid_region_falls_freely_and_keeps_its_shape():
    # a box whose every node is one rigid region, nothing fixed: free fall at g, no deformation
    from tongue_fem.model import RigidBody

    b = _box((0.01, 0.01, 0.01), (2, 2, 2), fixed=(), extra={"gravity": {}})
    m = b.model
    m.rigid_bodies = [RigidBody.from_nodes("all", np.arange(m.n_nodes), m.X, m.mass)]
    from tongue_fem.integrators import CentralDifference

    integ = CentralDifference(m)
    sim = Simulation(m, integ, duration=0.05, dt=1e-4, output_every=1.0)
    sim.run()
    u = sim.state.x - m.X
    t = sim.state.t
    assert np.allclose(u[:, 2], -0.5 * 9.81 * t ** 2, rtol=2e-3)
    d0 = np.linalg.norm(m.X[:, None] - m.X[None], axis=-1)
    d1 = np.linalg.norm(sim.state.x[:, None] - sim.state.x[None], axis=-1)
    assert np.abs(d1 - d0).max() < 1e-12


def test_rigid_body_inertia_of_a_node_cloud():
    from tongue_fem.model import RigidBody

    X = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 2.0, 0], [0, -2.0, 0]])
    rb = RigidBody.from_nodes("r", np.arange(4), X, np.full(4, 0.5))
    assert rb.mass == pytest.approx(2.0)
    assert np.allclose(rb.com0, 0)
    # I_xx = sum m (y^2 + z^2) = 0.5 * 8, I_yy = 0.5 * 2, I_zz = 0.5 * 10
    assert np.allclose(np.diag(rb.inertia0), [4.0, 1.0, 5.0], rtol=1e-6)
