"""The Gershgorin bound at the current state (``[time] stable_step = "gershgorin_current"``,
tongue_fem.gershgorin.CurrentGershgorinBound): its row sums are those of the elements' assembled
tangent at the state, it bounds the highest frequency of strained states where the bound taken at
the reference geometry does not, and it takes every formulation."""
from __future__ import annotations

import numpy as np
import pytest

from tongue_fem.build import build_model
from tongue_fem.errors import SimulationError
from tongue_fem.gershgorin import CurrentGershgorinBound, GershgorinBound
from tongue_fem.simulation import Simulation
from tongue_fem.stable_step import free_dofs

from test_gershgorin_stable_step import PAPER_DAMPING, box, dense_A


def stretched(model, factor):
    """(n_nodes, 3) [m]: the initial positions stretched isochorically along x by ``factor``
    (y and z by 1 / sqrt(factor)), about the box's centre."""
    X = model.X
    c = X.mean(axis=0)
    return c + (X - c) * np.array([factor, factor ** -0.5, factor ** -0.5])


def test_row_sums_are_those_of_the_assembled_tangent_at_the_state():
    b = build_model(box("gershgorin_current"))
    m, bound = b.model, b.integrator.stable_step.gershgorin
    assert isinstance(bound, CurrentGershgorinBound) and b.integrator.stable_step.bound == "gershgorin_current"
    ctrl = m.passive_control()
    ctrl.element_scale[:] = np.random.default_rng(5).uniform(1.0, 17.0, m.n_cells)
    st = m.initial_state()
    st.x = stretched(m, 1.3)
    G = bound.row_sums(ctrl, st)
    ref = np.zeros(3 * m.n_nodes)
    ref[free_dofs(m)] = np.abs(dense_A(m, st.x, ctrl)).sum(axis=1)  # plain NumPy
    assert np.allclose(G, ref, rtol=1e-12, atol=1e-12 * ref.max())
    w, node = bound.frequency(ctrl, st)
    assert w == pytest.approx(np.sqrt(ref.max()), rel=1e-12) and node == int(np.argmax(ref)) // 3


def test_it_bounds_strained_states_where_the_reference_geometry_bound_does_not():
    """Isochoric stretches of 1 to 2.2 with random activation: the Yeoh C20 term stiffens the
    stretched box beyond the reference bound's slack, never beyond the current-state bound."""
    b = build_model(box("gershgorin_current"))
    m, current = b.model, b.integrator.stable_step.gershgorin
    reference = GershgorinBound(m)
    rng = np.random.default_rng(6)
    missed = 0
    for factor in (1.0, 1.4, 1.8, 2.2):
        ctrl = m.passive_control()
        ctrl.element_scale[:] = rng.uniform(1.0, 5.0, m.n_cells)
        st = m.initial_state()
        st.x = stretched(m, factor)
        A = dense_A(m, st.x, ctrl)
        w_true = float(np.sqrt(np.abs(np.linalg.eigvalsh(0.5 * (A + A.T))).max()))
        assert w_true <= current.frequency(ctrl, st)[0] * (1 + 1e-12), factor
        missed += w_true > reference.frequency(ctrl)[0]
    assert missed >= 1  # the strain stiffening the reference-geometry bound leaves out


def test_at_the_initial_state_it_is_not_above_the_cell_wise_bound():
    """The row sums of the sum of the cells' tangents are at most the sums of the cells' own."""
    b = build_model(box("gershgorin_current"))
    m = b.model
    ctrl = m.passive_control()
    ctrl.element_scale[:] = np.random.default_rng(7).uniform(1.0, 17.0, m.n_cells)
    assert b.integrator.stable_step.gershgorin.frequency(ctrl)[0] <= GershgorinBound(m).frequency(ctrl)[0] * (1 + 1e-12)


def test_the_key_takes_every_formulation_anp_included():
    for mesh in ({"element": "tet4", "tet_formulation": "anp"}, {"formulation": "reduced"}, {"formulation": "full"}):
        b = build_model(box("gershgorin_current", divisions=(3, 2, 2), distortion=0.0, **mesh))
        lim, src, node = b.integrator.stable_dt(b.model.passive_control(), b.model.initial_state())
        assert src == "gershgorin" and np.isfinite(lim) and 0 <= node < b.model.n_nodes, mesh


def test_a_run_under_strong_gravity_is_stable_and_follows_the_strain():
    """The box hanging at 20 g with the paper's damping: the bound re-estimated at the sagged state
    is above the one at the start (strain stiffening), and the run stays finite."""
    sc = box("gershgorin_current")
    sc["gravity"] = {"acceleration": 196.2}
    sc["damping"] = PAPER_DAMPING.copy()
    b = build_model(sc)
    sim = Simulation(b.model, b.integrator, b.settings, duration=0.05)
    sim.run()
    assert np.isfinite(sim.state.x).all() and sim.dt_source == "gershgorin"
    bound, ctrl = b.integrator.stable_step.gershgorin, b.model.passive_control()
    assert bound.frequency(ctrl, sim.state)[0] > bound.frequency(ctrl)[0]


def test_a_fixed_dt_the_strained_state_no_longer_allows_stops_naming_the_bound():
    """The limit at the sagged state falls below a fixed step taken at 0.99 of the initial one: the
    run stops, saying which bound and why, instead of going on past the limit."""
    sc = box("gershgorin_current")
    sc["gravity"] = {"acceleration": 196.2}
    b = build_model(sc)
    lim = b.integrator.stable_dt(b.model.passive_control(), b.model.initial_state())[0]
    sc["time"].update(dt=0.99 * lim, reestimate_every=5)
    b = build_model(sc)
    sim = Simulation(b.model, b.integrator, b.settings, duration=2000 * lim)
    with pytest.raises(SimulationError) as ei:
        sim.run()
    assert ei.value.status == "unstable"
    msg = str(ei.value)
    assert "stability limit fell" in msg and "Gershgorin bound" in msg and "by the strain" in msg, msg
