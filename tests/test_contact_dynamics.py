"""Contact physics with a self-contained explicit integrator (lumped masses, central difference).

These tests depend only on tongue_fem.contact: the "model" is a minimal object with ``mass`` and
``blocks = []``; every pair gives its penalty stiffness explicitly.
"""
from types import SimpleNamespace

import numpy as np
import pytest

from tongue_fem.contact import Contact, ContactPair, Plane, TriangleSurface
from tongue_fem.run_memory import RunMemory

G = 9.81


class Springs:
    """Linear springs between nodes (i, j) with rest lengths from x0: a rigid-ish block."""

    def __init__(self, pairs, x0, k):
        self.i, self.j = np.asarray(pairs).T
        self.L0 = np.linalg.norm(x0[self.j] - x0[self.i], axis=1)
        self.k = k

    def add(self, x, f):
        d = x[self.j] - x[self.i]
        L = np.linalg.norm(d, axis=1)
        fs = (self.k * (L - self.L0) / L)[:, None] * d
        np.add.at(f, self.i, fs)
        np.add.at(f, self.j, -fs)


def run(contact, mass, x0, v0, dt, n_steps, gravity=(0, 0, -G), alpha=0.0, springs=None, record=None):
    """Central difference: v(n+1/2) = [(1 - a dt/2) v(n-1/2) + dt f(x_n)/m] / (1 + a dt/2)."""
    model = SimpleNamespace(mass=np.asarray(mass, float), blocks=[], mesh=None)
    state = SimpleNamespace(t=0.0, x=np.array(x0, float), v=np.array(v0, float), step=0,
                            memory=RunMemory.for_parts(model, [contact]))
    g = np.asarray(gravity, float)
    m = model.mass[:, None]
    f = np.zeros_like(state.x)
    out = []
    for n in range(n_steps):
        f[:] = m * g
        if springs is not None:
            springs.add(state.x, f)
        contact.add_forces(model, state, None, f)
        v_old = state.v.copy()
        state.v = ((1 - alpha * dt / 2) * state.v + dt * f / m) / (1 + alpha * dt / 2)
        x_old = state.x.copy()
        state.x = state.x + dt * state.v
        state.t += dt
        state.step += 1
        contact.after_step(model, state)
        if record is not None:
            out.append(record(state, x_old, v_old))
    return model, state, out


def cube_block(edge=0.02, mass=0.1, z0=0.0):
    c = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float) * edge
    c[:, 2] += z0
    pairs = [(a, b) for a in range(8) for b in range(a + 1, 8)]
    return c, np.full(8, mass / 8), pairs


# --------------------------------------------------------------------------- (a) resting block
def test_block_resting_on_plane_al_meets_ftoln_and_weight():
    x0, m, sp = cube_block()
    bottom = np.flatnonzero(x0[:, 2] == 0)
    ftoln = 2e-4
    kn = 500.0  # per node: penalty alone would sink W / (4 kn) = 4.9e-4 m > FTOLN
    pair = ContactPair("floor", bottom, Plane((0, 0, 0), (0, 0, 1)), ftoln=ftoln, stiffness=kn)
    c = Contact([pair])
    springs = Springs(sp, x0, 1e5)
    model, st, out = run(c, m, x0, np.zeros_like(x0), 1e-4, 15000, alpha=20.0, springs=springs,
                         record=lambda s, xo, vo: -s.x[bottom, 2].min())
    W = m.sum() * G
    pen = -st.x[bottom, 2]
    assert W / (4 * kn) > 2 * ftoln
    assert np.all(pen <= ftoln) and np.all(pen > -1e-5)
    F = c.history(st.memory)["contact_force_floor"]
    assert F == pytest.approx(W, rel=1e-2)
    s = c.summary(st.memory)["floor"]
    assert s["multiplier_updates"] >= 4 and s["n_nodes"] == 4 and s["n_faces"] == 0
    assert s["max_penetration_m"] > ftoln  # before the updates
    assert np.sum(c.multipliers(st.memory)["floor"]) > 0.5 * W  # the multipliers carry most of the load


def test_pure_penalty_resting_force_is_weight():
    x0, m, sp = cube_block()
    bottom = np.flatnonzero(x0[:, 2] == 0)
    c = Contact([ContactPair("floor", bottom, Plane((0, 0, 0), (0, 0, 1)), stiffness=2000.0)], al_update="off")
    model, st, _ = run(c, m, x0, np.zeros_like(x0), 1e-4, 8000, alpha=20.0, springs=Springs(sp, x0, 1e5))
    W = m.sum() * G
    assert np.allclose(-st.x[bottom, 2], W / 4 / 2000.0, rtol=1e-2)
    assert c.history(st.memory)["contact_force_floor"] == pytest.approx(W, rel=1e-3)
    assert c.conservative
    assert c.potential_energy(model, st) == pytest.approx(4 * 0.5 * 2000.0 * (W / 4 / 2000.0) ** 2, rel=2e-2)


# --------------------------------------------------------------------------- (c) tilted plane
def tilted(theta_deg):
    th = np.radians(theta_deg)
    n = np.array([-np.sin(th), 0.0, np.cos(th)])
    down = np.array([-np.cos(th), 0.0, -np.sin(th)])  # unit vector down the slope
    return th, n, down


def slide(theta_deg, mu, T=0.5, dt=1e-4, kn=1e4, mass=0.1):
    th, n, down = tilted(theta_deg)
    pen0 = mass * G * np.cos(th) / kn   # start at the normal equilibrium: no normal oscillation
    x0 = (-pen0 * n)[None]
    c = Contact([ContactPair("slope", [0], Plane((0, 0, 0), n), friction=mu, stiffness=kn)])
    steps = int(round(T / dt))
    _, st, out = run(c, [mass], x0, np.zeros((1, 3)), dt, steps,
                     record=lambda s, xo, vo: (s.t, float((s.x[0] - x0[0]) @ down), float(s.x[0] @ n)))
    t, s, h = map(np.array, zip(*out))
    return t, s, h, c.summary(st.memory)


def fit_acceleration(t, s, t_min=0.1):
    sel = t >= t_min
    p = np.polyfit(t[sel], s[sel], 2)
    return 2 * p[0]


@pytest.mark.parametrize("theta", [10.0, 30.0, 45.0])
def test_frictionless_slide_acceleration(theta):
    t, s, h, c = slide(theta, 0.0)
    a = fit_acceleration(t, s)
    assert a == pytest.approx(G * np.sin(np.radians(theta)), rel=0.02)
    assert np.all(h < 0) and np.all(h > -2e-4)  # stays in contact, penetration below FTOLN


def test_friction_sticks_below_tan_theta():
    mu, theta = 0.5, 20.0
    assert np.tan(np.radians(theta)) < mu
    t, s, h, c = slide(theta, mu)
    assert np.max(np.abs(s)) < 2e-4           # stick-spring stretch only (~ W sin / k_t = 3e-5 m)
    assert abs(s[-1] - s[len(s) // 2]) < 1e-4  # no creep
    # sliding would have moved 0.5 g (sin - mu cos) t^2 > 0 ... and the frictionless case a lot
    t0, s0, _, _ = slide(theta, 0.0)
    assert s0[-1] > 0.3


@pytest.mark.parametrize("theta,mu", [(30.0, 0.2), (45.0, 0.5)])
def test_friction_slides_above_tan_theta(theta, mu):
    th = np.radians(theta)
    assert np.tan(th) > mu
    t, s, h, summary = slide(theta, mu)
    a = fit_acceleration(t, s)
    assert a == pytest.approx(G * (np.sin(th) - mu * np.cos(th)), rel=0.02)
    assert summary["slope"]["friction_dissipated_J"] > 0


# --------------------------------------------------------------------------- (d) bouncing, thin targets
def apexes(z, v):
    """Heights where the vertical velocity changes from + to - (flight apexes)."""
    i = np.flatnonzero((v[:-1] > 0) & (v[1:] <= 0))
    return z[i + 1]


def test_bounce_energy_conserved_per_impact():
    m, kn = 0.01, 1e4                 # w = 1000 rad/s, w dt = 0.1, penetration ~ v / w = 1 mm > FTOLN
    c = Contact([ContactPair("floor", [0], Plane((0, 0, 0), (0, 0, 1)), stiffness=kn, ftoln=2e-4)])
    x0 = np.array([[0.0, 0.0, 1e-3]])
    v0 = np.array([[0.0, 0.0, -1.0]])
    E0 = 0.5 * m * 1.0 + m * G * 1e-3

    def rec(s, xo, vo):
        # leapfrog energy in flight: 1/2 m v(n+1/2)^2 + m g (z_n + z_{n+1}) / 2 is exact for constant g
        return s.x[0, 2], s.v[0, 2], 0.5 * m * s.v[0, 2] ** 2 + m * G * 0.5 * (xo[0, 2] + s.x[0, 2]), xo[0, 2]
    _, st, out = run(c, [m], x0, v0, 1e-4, 7000, record=rec)
    z, v, E, zo = map(np.array, zip(*out))
    flight = (z > 0) & (zo > 0)
    # energies of successive flights
    segs = np.split(np.flatnonzero(flight), np.flatnonzero(np.diff(np.flatnonzero(flight)) > 1) + 1)
    Es = [E[sg].mean() for sg in segs if len(sg) > 10]
    assert len(Es) >= 3
    for Ea, Eb in zip([E0] + Es[:-1], Es):
        assert abs(Eb - Ea) / Ea < 0.01
    assert c.summary(st.memory)["floor"]["multiplier_updates"] == 0   # impacts are not quasi-static: pure penalty
    assert c.summary(st.memory)["floor"]["max_penetration_m"] == pytest.approx(1.0 / np.sqrt(kn / m), rel=0.1)
    h = apexes(z, v)
    assert len(h) >= 3 and np.allclose(h, h[0], rtol=0.01)


def square_shell(n=8, size=0.1):
    xs = np.linspace(-size / 2, size / 2, n + 1)
    X, Y = np.meshgrid(xs, xs, indexing="ij")
    V = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    T = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])  # normals +z
    return V, T


def test_no_tunnelling_through_thin_shell_at_1_m_per_s():
    V, T = square_shell()
    shell = TriangleSurface(V, T, "shell", cutoff=3e-3, max_depth=2e-3)
    m, kn = 0.01, 1e4   # stopping depth v / w = 1 mm < max_depth = 2 mm
    c = Contact([ContactPair("shell", [0], shell, stiffness=kn)])
    x0 = np.array([[-0.004, 0.003, 2e-3]])
    v0 = np.array([[0.3, 0.2, -1.0]])   # crosses triangle edges while in contact
    _, st, out = run(c, [m], x0, v0, 1e-4, 600, gravity=(0, 0, 0),
                     record=lambda s, xo, vo: (s.x[0, 2], s.memory.components["contact"].pairs[0].cache_q.status[0]))
    z, status = map(np.array, zip(*out))
    assert z.min() < -5e-4 and z.min() > -2e-3
    assert not np.any(status == 3)
    assert st.x[0, 2] > 0 and st.v[0, 2] == pytest.approx(1.0, rel=0.01)  # elastic rebound


def test_thin_shell_depth_limit():
    V, T = square_shell()
    shell = TriangleSurface(V, T, "shell", cutoff=3e-3, max_depth=2e-3)
    m, kn = 0.01, 1e4
    # far behind the shell: no force at all (no false contact from behind)
    c = Contact([ContactPair("shell", [0], shell, stiffness=kn)])
    x0 = np.array([[-0.02, 0.0, -5e-3]])
    _, st, _ = run(c, [m], x0, np.array([[1.0, 0.0, 0.05]]), 1e-4, 400, gravity=(0, 0, 0))
    assert np.allclose(st.v, [[1.0, 0.0, 0.05]]) and st.x[0, 2] < -2e-3
    # too fast to stop within max_depth (v > w max_depth = 2 m/s): documented pass-through
    c = Contact([ContactPair("shell", [0], shell, stiffness=kn)])
    _, st, out = run(c, [m], np.array([[0.0, 0.0, 1e-3]]), np.array([[0.0, 0.0, -5.0]]), 1e-4, 200,
                     gravity=(0, 0, 0), record=lambda s, xo, vo: s.memory.components["contact"].pairs[0].cache_q.status[0])
    assert st.x[0, 2] < -2e-3 and 3 in out


# --------------------------------------------------------------------------- component protocol bits
def test_max_frequency_and_tangent_fd():
    from tongue_fem.contact import Sphere
    model = SimpleNamespace(mass=np.array([0.01, 0.02, 0.04]), blocks=[], mesh=None)
    sph = Sphere((0.0, 0.0, -0.01), 0.01)
    c = Contact([ContactPair("ball", [0, 1, 2], sph, stiffness=[1e4, 2e4, 1e3], friction=0.3)])
    assert c.max_frequency(model, None) == pytest.approx(1000.0)
    x = np.array([[0.001, 0.0, -1e-4], [0.0, -0.002, -2e-4], [0.0, 0.0, 0.01]])
    state = SimpleNamespace(t=0.0, x=x.copy(), v=np.zeros_like(x), memory=RunMemory.for_parts(model, [c]))
    c.after_step(model, state)  # anchors the two contacting nodes at x
    state.x = x + np.array([[2e-6, -1e-6, 0], [1e-5, 3e-6, -1e-6], [0, 0, 0]])  # node 0 sticks, 1 slips
    rows, cols, vals = [], [], []
    c.add_tangent(model, state, None, rows, cols, vals)
    import scipy.sparse as sp
    Kc = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(9, 9)).toarray()

    def force(xx):
        f = np.zeros_like(xx)
        state.memory.components["contact"].pairs[0].cache_x = None
        c.add_forces(model, SimpleNamespace(t=0, x=xx, v=None, memory=state.memory), None, f)
        return f.ravel()
    f0 = force(state.x)
    h = 1e-9
    Kfd = np.zeros((9, 9))
    for j in range(9):
        xp = state.x.copy().ravel()
        xp[j] += h
        xm = state.x.copy().ravel()
        xm[j] -= h
        Kfd[:, j] = -(force(xp.reshape(3, 3)) - force(xm.reshape(3, 3))) / (2 * h)
    assert np.linalg.norm(f0) > 0
    assert np.allclose(Kc, Kfd, rtol=1e-4, atol=1e-3 * np.abs(Kfd).max())


# --------------------------------------------------------------------------- (g) release
@pytest.mark.parametrize("friction", [0.0, 0.3])   # the kernel's path and the NumPy path
@pytest.mark.parametrize("mode", ["always", "pressing", "quasi_static"])
def test_a_node_held_off_its_target_by_more_than_ftoln_is_released(mode, friction):
    """Three nodes over a plane, each with a multiplier of 0.4 N and k = 10 N/m (p = lambda - k g > 0
    until g = 40 mm): node 0 at g = 1 mm (> FTOLN = 0.2 mm, outside its target) is released
    (lambda = 0, no force, its -p^2/2k in the multiplier energy); node 1 at g = 0.1 mm (within FTOLN)
    and node 2 under the plane keep pressing. With ``"off"`` (bookkeeping only) or without
    ``al_release`` (the default) nothing is released."""
    ftoln, k, lam0 = 2e-4, 10.0, 0.4
    x = np.array([[0.0, 0.0, 1e-3], [0.01, 0.0, 1e-4], [0.02, 0.0, -1e-5]])
    model = SimpleNamespace(mass=np.full(3, 1e-5), blocks=[], mesh=None)
    results = {}
    for m, release in ((mode, True), ("off", True), ("default", False)):
        c = Contact([ContactPair("floor", [0, 1, 2], Plane((0, 0, 0), (0, 0, 1)), ftoln=ftoln, stiffness=k,
                                 friction=friction)], al_update=mode if m == "default" else m, al_release=release)
        state = SimpleNamespace(t=0.0, x=x.copy(), v=np.zeros((3, 3)), step=0,
                                memory=RunMemory.for_parts(model, [c]))
        st = state.memory.components["contact"].pairs[0]
        st.lam[:] = lam0
        c.after_step(model, state)
        f = np.zeros((3, 3))
        c.add_forces(model, state, None, f)
        results[m] = (st.lam.copy(), f, c.summary(state.memory)["floor"])
    lam, f, s = results[mode]
    assert lam[0] == 0.0 and f[0, 2] == 0.0 and s["multiplier_releases"] == 1
    assert lam[1] > 0.0 and f[1, 2] == pytest.approx(lam0 - k * 1e-4) and lam[2] > 0.0
    p0 = lam0 - k * 1e-3
    assert s["multiplier_energy_J"] == pytest.approx(-p0 ** 2 / (2 * k), rel=1e-12)
    assert s["n_active"] == 2 and s["final_held_off_force_N"] == 0.0
    for m in ("off", "default"):   # held: node 0's push from 1 mm outside is reported
        lam, f, s = results[m]
        assert lam[0] == lam0 and f[0, 2] == pytest.approx(p0) and s["multiplier_releases"] == 0
        assert s["final_held_off_force_N"] == pytest.approx(p0) == s["max_held_off_force_N"]
    assert np.all(results["off"][0] == lam0)


def test_a_pair_memory_pickled_before_the_release_count_resumes_with_it_at_zero():
    """A checkpoint of an earlier round holds 9 statistics; the release count (the 10th) starts at 0
    and the others keep their values."""
    import pickle

    from tongue_fem.contact.pair import PairMemory

    st = PairMemory(ContactPair("floor", [0, 1], Plane((0, 0, 0), (0, 0, 1)), stiffness=10.0))
    st.n_updates, st.max_pen = 7, 1e-4
    d = st.__dict__.copy()
    d["stats"] = d["stats"][:9].copy()
    old = PairMemory.__new__(PairMemory)
    old.__setstate__(d)
    back = pickle.loads(pickle.dumps(old))
    assert back.n_released == 0 and back.n_updates == 7 and back.max_pen == 1e-4 and len(back.stats) == 12 and back.max_held_off == 0.0
