"""The per-step fast paths of issue 16's second round against the code they replace.

* the cached triangle-surface query (a per-point memory of the last full grid search) returns the
  uncached grid search's results bit for bit along random walks, through cell changes, exact
  ties at shared vertices, far points and points outside the grid;
* the contact kernels (normal forces, the after-step multiplier update and its statistics) give
  the NumPy path's numbers bit for bit, in every update mode, on random gaps, states and histories;
  the pairwise sum kernel is np.sum's;
"""
import copy
from types import SimpleNamespace

import numpy as np
import pytest

from tongue_fem.contact import ContactPair, Plane, TriangleSurface
from tongue_fem import _sums
from tongue_fem.contact import _kernels as CK
from tongue_fem.contact.contact import Contact
from tongue_fem.mesh.surface import Query, QueryCache
from tongue_fem.run_memory import RunMemory

from test_contact_geometry import dome, icosphere


def _assert_same_query(a, b):
    for name in ("gap", "normal", "closest", "status", "triangle"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.mark.parametrize("step", [2e-6, 1e-4, 1e-3])
def test_cached_query_equals_the_grid_search_along_random_walks(step):
    V, T = dome(n=21, size=0.05, height=0.012)
    s = TriangleSurface(V, T, "dome", cutoff=3e-3, max_depth=2e-3)
    rng = np.random.default_rng(3)
    k = 200
    xy = rng.uniform(-0.03, 0.03, (k, 2))            # some outside the surface's footprint and grid
    z = 0.012 * (1 - (xy ** 2).sum(1) / 0.025 ** 2 / 2) + rng.uniform(-3e-3, 4e-3, k)
    p = np.column_stack([xy, z])
    p[:5] = V[[0, 50, 221, 230, 400]] + np.array([0.0, 0.0, -1e-3])  # below shared vertices: exact ties
    p[5] = (np.nan, 0.0, 0.0)
    cache = QueryCache(k)
    for _ in range(150):
        _assert_same_query(s.query(p, cache=cache), s.query(p))
        p = p + step * rng.standard_normal(p.shape)
        p[5] = (np.nan, 0.0, 0.0)
    hits, full = cache.stats
    assert 0 < hits + full <= 150 * (k - 1)           # points inside the grid, once per query
    if step <= 2e-6:
        assert hits > 0.8 * (hits + full)              # a slow walk is served from the cache


def test_cached_query_on_a_closed_surface_and_its_checks():
    V, T = icosphere(0.01, subdiv=3)
    s = TriangleSurface(V, T, "ball", cutoff=3e-3, max_depth=2e-3)
    rng = np.random.default_rng(5)
    d = rng.standard_normal((300, 3))
    p = d / np.linalg.norm(d, axis=1)[:, None] * rng.uniform(0.008, 0.0125, (300, 1))
    cache = QueryCache(300)
    for _ in range(60):
        _assert_same_query(s.query(p, cache=cache), s.query(p))
        p += 2e-5 * rng.standard_normal(p.shape)
    with pytest.raises(ValueError, match="query cache holds"):
        s.query(p[:10], cache=cache)
    with pytest.raises(ValueError, match="own radius"):
        s.query(p, radius=1e-3, cache=cache)


def test_pairwise_sum_kernel_is_numpy_sum():
    rng = np.random.default_rng(0)
    for n in list(range(0, 40)) + [127, 128, 129, 255, 256, 257, 1000]:
        a = rng.standard_normal(n) * 10.0 ** rng.uniform(-6, 6, n)
        assert _sums._np_sum(a, n) == np.sum(a)


def test_axis0_and_row_norm_kernels_have_numpys_bits():
    rng = np.random.default_rng(5)
    for n in (1, 2, 7, 100, 825, 3001):
        w = rng.uniform(0.0, 1e-3, n)
        x = rng.standard_normal((n, 3))
        X = x + 1e-3 * rng.standard_normal((n, 3))
        out = np.empty(3)
        _sums._axis0_weighted_difference(w, x, X, out)
        np.testing.assert_array_equal(out.view(np.int64), (w[:, None] * (x - X)).sum(0).view(np.int64))
        assert _sums._max_distance(x, X) == float(np.linalg.norm(x - X, axis=1).max())
    x[3, 1] = np.nan
    assert np.isnan(_sums._max_distance(x, X))


def _contact_case(mode, seed, n=120, release=False):
    rng = np.random.default_rng(seed)
    nodes = rng.permutation(400)[:n]
    pair = ContactPair("p", nodes, Plane((0, 0, 0), (0, 0, 1)), ftoln=2e-4,
                       stiffness=rng.uniform(50.0, 500.0, n))
    c = Contact([pair], al_update=mode, al_relaxation=0.7, gate=0.5, al_release=release)
    mass = rng.uniform(0.0, 2e-4, 400)
    mass[nodes[:3]] = 0.0                                   # massless nodes (w = inf)
    model = SimpleNamespace(mass=mass)
    mem = RunMemory({"contact": c.new_memory(model)}, None, None)
    st = mem.components["contact"].pairs[0]
    st.lam[:] = np.where(rng.random(n) < 0.5, rng.uniform(0, 0.05, n), 0.0)
    st.vn_prev[:] = rng.standard_normal(n) * 1e-3
    st.quiet[:] = rng.uniform(0, 0.02, n)
    st.t_prev = 0.1
    st.k = pair.stiffness
    gap = rng.uniform(-1e-3, 1e-3, n)
    normal = rng.standard_normal((n, 3))
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    status = rng.choice([0, 1, 1, 1, 2, 3], n)
    q = Query(gap, normal, np.zeros((n, 3)), status, np.full(n, -1))
    v = rng.standard_normal((400, 3)) * np.where(rng.random(400) < 0.3, 1e-7, 1e-3)[:, None]
    state = SimpleNamespace(x=rng.standard_normal((400, 3)), v=v, t=0.1 + 1e-4, memory=mem)
    st.cache_x, st.cache_q = state.x[nodes], q                  # the query this state gives
    return c, model, state, mem, q


@pytest.mark.parametrize("release", [False, True])
@pytest.mark.parametrize("mode", ["off", "always", "quasi_static", "pressing"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_contact_kernels_equal_the_numpy_path(mode, seed, release):
    c, model, state, mem, q = _contact_case(mode, seed, release=release)
    pair = c.pairs[0]
    # forces
    f_k = np.zeros((400, 3))
    c.add_forces(model, state, None, f_k)
    st = mem.components["contact"].pairs[0]
    g, p, on = c._normal(q, st.k, st)
    f_np = np.zeros((400, 3))
    f_np[pair.nodes[on]] += (p[:, None] * q.normal)[on]
    np.testing.assert_array_equal(f_k, f_np)
    # the after-step update, twice (the second sees the first's history)
    ref = copy.deepcopy(mem)
    st_ref = ref.components["contact"].pairs[0]
    state_ref = SimpleNamespace(x=state.x, v=state.v, t=state.t, memory=ref)
    for t in (state.t, state.t + 1e-4):
        state.t = state_ref.t = t
        n_k = c._augment_kernel(model, state, CK.MODES[mode], 0, st, st.k, q)
        n_np = c._augment_numpy(model, state_ref, mode, 0, st_ref, st_ref.k, state.x[pair.nodes], q)
        assert n_k == n_np
        for name in ("lam", "vn_prev", "quiet"):
            np.testing.assert_array_equal(getattr(st, name), getattr(st_ref, name), err_msg=name)
        for name in ("update_energy", "n_updates", "ignored_deep", "n_active", "pen", "force", "max_pen",
                     "max_force", "max_node_force", "n_released", "held_off", "max_held_off", "t_prev"):
            assert getattr(st, name) == getattr(st_ref, name), name
    if mode == "always":
        assert n_k > 0
    if release and mode != "off" and seed == 2:   # the release path is exercised: seed 2 releases a node
        assert st.n_released > 0
    if not release:
        assert st.n_released == 0


def test_lambda_controller_kernel_equals_the_numpy_update():
    """A Figure 5 run (built-in tongue, coarse): at states along the run, the kernel's update and
    the NumPy update write the same control, to the 1-ulp differences of NumPy's AVX-512 expm1 /
    arctan from the C library's (relative 1e-14 written before the run)."""
    from tongue_fem.build import build_model
    from tongue_fem.simulation import Simulation

    b = build_model("scenes/paper/fig5_upright.toml", ['mesh.resolution="coarse"', "scene.duration=0.03"])
    m, ctl = b.model, b.model.controller
    sim = Simulation(m, b.integrator, b.settings)
    checked = []

    def compare(sim_, s):
        if s.step % 25:
            return None
        c_k, c_np = copy.deepcopy(sim_.control), copy.deepcopy(sim_.control)
        mem_k, mem_np = copy.deepcopy(s.memory), copy.deepcopy(s.memory)
        s_k, s_np = s.copy(), s.copy()
        s_k.memory, s_np.memory = mem_k, mem_np
        ctl.update(m, s_k, c_k)
        ctl.use_kernel = False
        try:
            ctl.update(m, s_np, c_np)
        finally:
            del ctl.use_kernel
        for name in ("fiber_tension", "fiber_activation", "muscle_activation", "fiber_rate_gain", "element_scale"):
            np.testing.assert_allclose(getattr(c_k, name), getattr(c_np, name), rtol=1e-14, atol=1e-300, err_msg=name)
        for name in ("rate_f", "last_lengths_delayed", "last_rates_delayed", "last_lambda", "last_force"):
            np.testing.assert_allclose(getattr(mem_k.controller, name), getattr(mem_np.controller, name), rtol=1e-14,
                                       atol=1e-300, err_msg=name)
        assert mem_k.controller.t_rate == mem_np.controller.t_rate
        checked.append(float(np.max(c_k.fiber_tension)))
        return None

    sim.callbacks.append(compare)
    sim.run()
    assert len(checked) >= 3 and max(checked) > 0  # active fibers were compared


def test_rigid_normal_equations_kernel_equals_the_block_formula():
    from tongue_fem.integrators import _kernels as IK
    from tongue_fem.integrators.rigid import _rigid_mass, rigid_block

    rng = np.random.default_rng(4)
    x = rng.standard_normal((50, 3)) * 0.01
    a = rng.standard_normal((50, 3))
    mass = rng.uniform(1e-5, 1e-4, 50)
    nodes = np.array([3, 7, 11, 20, 21, 40, 49], np.int64)
    com = x[nodes].mean(0)
    M, rhs = np.empty((6, 6)), np.empty(6)
    IK._rigid_normal_equations(nodes, mass, x, com, a, M, rhs)
    B = rigid_block(x[nodes] - com)
    np.testing.assert_allclose(M, _rigid_mass(mass[nodes], B), rtol=1e-13, atol=1e-20)
    np.testing.assert_allclose(rhs, np.einsum("k,kia,ki->a", mass[nodes], B, a[nodes]), rtol=1e-13, atol=1e-20)


def test_lambda_kernel_reads_the_delay_buffer_as_delay_buffer_does():
    """The kernel's delayed lengths and rates (the ring's rows and time steps found once per call
    for all fibers, control/_kernels._rate_plan) are DelayBuffer.sample's and rate's bit for bit,
    on rings that wrap, before and after the run's start is dropped, at stored times, between
    them, before the first and after the newest."""
    from tongue_fem.control import _kernels as LK
    from tongue_fem.control.delay_buffer import DelayBuffer

    rng = np.random.default_rng(11)
    nf, nm = 40, 4
    checked = 0
    for trial in range(120):
        cap = int(rng.integers(2, 30))
        buf = DelayBuffer(cap, nf)
        t = float(rng.uniform(0.0, 1.0))
        for _ in range(int(rng.integers(1, 2 * cap + 2))):
            buf.push(t, rng.standard_normal(nf))
            t += float(rng.uniform(1e-4, 3e-4))
        ts, _ = buf.history()
        for td in (ts[0] - 1e-3, ts[-1] + 1e-3, ts[int(rng.integers(0, len(ts)))], float(rng.uniform(ts[0], ts[-1]))):
            try:
                l_ref, r_ref = buf.sample(td), buf.rate(td)
            except Exception:  # before the oldest kept sample of a ring that dropped the start
                continue
            l_del, r_del = np.empty(nf), np.empty(nf)
            x, v = rng.standard_normal((10, 3)), rng.standard_normal((10, 3))
            seg = rng.integers(0, 10, (nf, 2)).astype(np.int64)
            ok = LK._lambda_update(
                buf._t, buf._v, buf._start, len(buf), buf.overwritten, td, np.zeros(nf), 0.01, 112.0, np.ones(nf),
                np.full(nf, 0.03), False, 0.8, 0.5, 0.1, 2.0, 0.01, True, 1.2, x, v, seg, np.arange(nf, dtype=np.int64),
                2, 0.0, np.zeros(nf), np.zeros(nf), 0.0, False, rng.integers(0, nm, nf).astype(np.int64), np.ones(nm),
                3.0, False, np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64), l_del, r_del,
                np.empty(nf), np.empty(nf), np.empty(nf), np.empty(nm), np.empty(nm), np.ones(1))
            assert ok
            assert l_del.tobytes() == np.asarray(l_ref, float).tobytes(), (trial, td)
            assert r_del.tobytes() == np.asarray(r_ref, float).tobytes(), (trial, td)
            checked += 1
    assert checked > 300
