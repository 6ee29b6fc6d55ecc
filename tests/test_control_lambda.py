"""Lambda and direct-activation controllers against closed forms."""
import types

import numpy as np
import pytest

from tongue_fem.control import (ActivationController, DelayBufferError, LambdaController, MuscleFibers, Schedule,
                                force_velocity)
from tongue_fem.materials import incompressible_young_modulus, max_stiffening_factor, stiffening_factor
from tongue_fem.run_memory import RunMemory
from tongue_fem.state import Control, State


def straight_muscles():
    """Fibers as straight chains along x (so uniform x-scaling stretches them uniformly)."""
    nodes, muscles = [], []
    def chain(x0, length, k, y, z):
        start = len(nodes)
        for j in range(k):
            nodes.append([x0 + length * j / (k - 1), y, z])
        return np.arange(start, start + k)
    spec = [("GGP_L", "GGP", "L", [0.05, 0.04, 0.03], -0.01, [0, 1, 2], 29.0),
            ("GGP_R", "GGP", "R", [0.05, 0.045], 0.01, [2, 3], 29.0),
            ("MH", "MH", "", [0.06, 0.035, 0.02, 0.05], 0.0, [4], 39.0)]
    for name, g, side, lens, y, cells, rho in spec:
        fibs = [chain(0.01, L, 3 + i, y, 0.002 * i) for i, L in enumerate(lens)]
        rl = np.array(lens)
        muscles.append(types.SimpleNamespace(name=name, group=g, side=side, cells=np.array(cells), fibers=fibs,
                                             rest_lengths=rl, weights=rl / rl.max(), rho=rho))
    X = np.array(nodes, float)
    return X, muscles


def model_for(X):
    return types.SimpleNamespace(mass=np.ones(len(X)), fixed=np.zeros(len(X), bool), X=X, n_cells=6)


def test_lambda_per_fiber_and_name_resolution():
    X, mus = straight_muscles()
    fib = MuscleFibers(mus, X)
    ctl = LambdaController(mus, fib, commands={"GGP": 0.97, "GGP_R": 0.9})
    lam = ctl.fiber_lambda(0.0)
    # GGP_L: w_i x 0.97 x 0.05 = 0.97 x rest length; GGP_R overridden to 0.9; MH absent -> 1.0
    np.testing.assert_allclose(lam[:3], 0.97 * np.array([0.05, 0.04, 0.03]), rtol=1e-14)
    np.testing.assert_allclose(lam[3:5], 0.9 * np.array([0.05, 0.045]), rtol=1e-14)
    np.testing.assert_allclose(lam[5:], fib.rest_lengths[5:], rtol=1e-14)
    np.testing.assert_allclose(ctl.muscle_lambda(0.0), [0.97 * 0.05, 0.9 * 0.05, 0.06])
    with pytest.raises(ValueError) as e:
        LambdaController(mus, fib, commands={"GGX": 0.9})
    assert "GGP_L" in str(e.value) and "MH" in str(e.value) and "GGP" in str(e.value)
    # rho split evenly: sum over fibers = rho_m (override by group)
    ctl2 = LambdaController(mus, fib, rho_override={"MH": 10.0})
    np.testing.assert_allclose(np.bincount(fib.fiber_muscle, ctl2.rho_fiber), [29.0, 29.0, 10.0])


def test_rest_reflex_only_gives_zero_force():
    X, mus = straight_muscles()
    fib = MuscleFibers(mus, X)
    ctl = LambdaController(mus, fib)
    c = Control.passive(6, fib.n_fibers, 3)
    st = State.at_rest(X, memory=RunMemory.for_parts(model_for(X), [fib], ctl))
    ctl.update(model_for(X), st, c)
    # fraction 1: lambda_i = rest length, at threshold (up to rounding of the chain length)
    np.testing.assert_allclose(c.fiber_tension, 0.0, atol=1e-12)
    np.testing.assert_allclose(c.fiber_activation, 0.0, atol=1e-15)
    np.testing.assert_allclose(c.element_scale, 1.0, rtol=1e-12)


def test_activation_and_tension_closed_form_with_delay():
    """Uniform stretch l_i(t) = l_r (1 + a t): A = l_r (1 + a (t - D)) - lambda_i + mu l_r a."""
    X, mus = straight_muscles()
    fib = MuscleFibers(mus, X)
    D, dt, a, c, mu = 0.015, 1e-3, 0.8, 40.0, 0.01
    frac = {"GGP": 0.95, "MH": 0.9}
    ctl = LambdaController(mus, fib, c=c, mu=mu, delay=D, commands=frac, dt_hint=dt)
    model = model_for(X)
    ctrl = Control.passive(6, fib.n_fibers, 3)
    st = State.at_rest(X, memory=RunMemory.for_parts(model, [fib], ctl))
    x0 = X[:, 0].min()
    lr = fib.rest_lengths
    lam = ctl.fiber_lambda(0.0)
    rho_i = ctl.rho_fiber
    for k in range(60):
        t = k * dt
        st.t = t
        st.x = X.copy(); st.x[:, 0] = x0 + (X[:, 0] - x0) * (1 + a * t)
        st.v = np.zeros_like(X); st.v[:, 0] = (X[:, 0] - x0) * a
        ctl.update(model, st, ctrl)
        td = max(t - D, 0.0)
        # delayed rate: 0 before the history starts (rest); the central difference of a linear signal is exact
        rate_d = lr * a if t - D > 1e-12 else (0.0 if t - D < -1e-12 else lr * a * 0.5)
        if abs(t - D) > 1e-12:
            A = np.maximum(0.0, lr * (1 + a * td) - lam + mu * rate_d)
            np.testing.assert_allclose(ctrl.fiber_activation, A, rtol=1e-9, atol=1e-13)
            T = rho_i * np.expm1(c * A) * force_velocity(lr * a, lr)
            np.testing.assert_allclose(ctrl.fiber_tension, T, rtol=1e-9, atol=1e-12)
        ctl.after_step(model, st)
    F = ctl.muscle_forces(ctrl)
    np.testing.assert_allclose(F, np.bincount(fib.fiber_muscle, ctrl.fiber_tension))
    a_m = np.clip(F / np.array([29.0, 29.0, 39.0]), 0, 1)
    np.testing.assert_allclose(ctrl.muscle_activation, a_m)
    # stiffening: cells 0,1 (GGP_L), 2 (GGP_L and GGP_R: max), 3 (GGP_R), 4 (MH), 5 untouched
    s = stiffening_factor(a_m, ctl.s_max)
    np.testing.assert_allclose(ctrl.element_scale, [s[0], s[0], max(s[0], s[1]), s[1], s[2], 1.0])
    assert ctl.s_max == pytest.approx(110e3 / (6 * 1037.0))
    h = ctl.recorded(st.memory)
    assert h["muscle_force"].shape == (len(h["time"]), 3) and len(h["time"]) == 60
    np.testing.assert_allclose(h["muscle_force"][-1], F)
    fr = ctl.history(st.memory)              # this frame's values
    np.testing.assert_allclose(fr["muscle_force"], F)
    np.testing.assert_allclose(fr["muscle_activation"], a_m)
    np.testing.assert_allclose(fr["muscle_lambda_fraction"], [0.95, 0.95, 0.9])
    assert set(ctl.summary(st.memory)["max_muscle_force_N"]) == {"GGP_L", "GGP_R", "MH"}


def test_delayed_length_is_the_length_D_ago():
    X, mus = straight_muscles()
    fib = MuscleFibers(mus, X)
    D = 0.0123          # not a multiple of dt
    ctl = LambdaController(mus, fib, delay=D, force_velocity=False, dt_hint=1e-3, commands={"GGP": 0.5, "MH": 0.5})
    model, ctrl = model_for(X), Control.passive(6, fib.n_fibers, 3)
    st = State.at_rest(X, memory=RunMemory.for_parts(model, [fib], ctl))
    x0 = X[:, 0].min()
    lr = fib.rest_lengths
    stretch = lambda t: 1 + 0.3 * np.sin(40 * t)
    dts = [1e-3] * 20 + [4e-4] * 30 + [1.5e-3] * 20
    t = 0.0
    for dt in dts:
        st.t = t
        st.x = X.copy(); st.x[:, 0] = x0 + (X[:, 0] - x0) * stretch(t)
        ctl.update(model, st, ctrl)
        if t > D + 2e-3:
            # piecewise-linear interpolation of the pushed history, compared with the exact signal
            np.testing.assert_allclose(st.memory.controller.last_lengths_delayed, lr * stretch(t - D), rtol=0, atol=2e-5)
        ctl.after_step(model, st)
        t += dt


def test_auto_grow_and_overflow_error():
    X, mus = straight_muscles()
    fib = MuscleFibers(mus, X)
    model, st = model_for(X), State.at_rest(X)
    for grow in (True, False):
        ctl = LambdaController(mus, fib, delay=0.015, dt_hint=1e-3, auto_grow=grow)
        ctrl = Control.passive(6, fib.n_fibers, 3)
        st.memory = RunMemory.for_parts(model, [fib], ctl)
        def run():
            for k in range(400):     # dt = 1e-4, ten times smaller than the hint
                st.t = k * 1e-4
                ctl.update(model, st, ctrl)
                ctl.after_step(model, st)
        if grow:
            run()
            assert st.memory.controller.buffer.capacity >= 150
        else:
            with pytest.raises(DelayBufferError, match="delay 0.015"):
                run()


def test_schedule_commands():
    X, mus = straight_muscles()
    fib = MuscleFibers(mus, X)
    ctl = LambdaController(mus, fib, commands={"GGP_L": Schedule([(0.0, 1.0), (0.1, 0.9), (0.3, 0.9)]),
                                               "MH": {"points": [(0.05, 0.8)], "rate": 1.0, "initial": 1.0}})
    assert ctl.command_values(0.05)[0] == pytest.approx(0.95)
    assert ctl.command_values(0.2)[0] == pytest.approx(0.9)
    assert ctl.command_values(0.2)[1] == 1.0
    mh = [ctl.command_values(t)[2] for t in (0.0, 0.05, 0.15, 0.25, 1.0)]
    np.testing.assert_allclose(mh, [1.0, 1.0, 0.9, 0.8, 0.8])


def test_command_values_kernel_has_the_bits_of_each_schedule_called():
    """MuscleController.command_values (one kernel for every command) against Schedule.__call__ /
    the constant of each command, at knots, inside intervals, at a jump, before and after."""
    X, mus = straight_muscles()
    fib = MuscleFibers(mus, X)
    cmds = {"GGP_L": Schedule([(0.0, 1.0), (0.1, 0.9), (0.1, 0.7), (0.3, 0.95)]),  # a jump at 0.1
            "GGP_R": 0.85,
            "MH": {"points": [(0.05, 0.8), (0.2, 1.1)], "rate": 1.7, "initial": 1.0}}
    ctl = LambdaController(mus, fib, commands=cmds)
    assert ctl._table is not None  # the kernel path is the one tested
    ts = np.concatenate([[-np.inf, -1.0, 0.0, 0.05, 0.1, 0.3, np.inf], np.random.default_rng(0).uniform(-0.1, 0.5, 400),
                         np.nextafter(0.1, [-1.0, 1.0])])
    for t in ts:
        ref = np.array([c(t) if callable(c) else c for c in ctl.commands])
        np.testing.assert_array_equal(ctl.command_values(t), ref)


def test_schedule_rate_mode_turns_before_reaching():
    s = Schedule([(0.0, 0.5), (0.1, 1.0)], rate=2.0, initial=1.0)  # heads to 0.5, turns back at 0.1
    np.testing.assert_allclose([s(0.05), s(0.1), s(0.15), s(0.2), s(0.3)], [0.9, 0.8, 0.9, 1.0, 1.0])


def test_activation_controller():
    X, mus = straight_muscles()
    fib = MuscleFibers(mus, X)
    ctl = ActivationController(mus, fib, excitations={"GGP": Schedule([(0, 0), (0.1, 0.5)]), "MH": 0.2},
                               max_force={"MH": 10.0})
    ctrl = Control.passive(6, fib.n_fibers, 3)
    st = State.at_rest(X, memory=RunMemory.for_parts(model_for(X), [fib], ctl))
    st.t = 0.05
    ctl.update(model_for(X), st, ctrl)
    n_f = np.bincount(fib.fiber_muscle)
    Fmax = np.array([29.0, 29.0, 10.0])
    e = np.array([0.25, 0.25, 0.2])
    np.testing.assert_allclose(ctrl.fiber_tension, (e * Fmax / n_f)[fib.fiber_muscle])
    np.testing.assert_allclose(ctl.muscle_forces(ctrl), e * Fmax)
    np.testing.assert_allclose(ctrl.muscle_activation, e)
    assert ctrl.element_scale[4] == pytest.approx(1 + (ctl.s_max - 1) * 0.2)
    with pytest.raises(ValueError, match="known"):
        ActivationController(mus, fib, excitations={"XX": 1.0})


def test_stiffening_factor():
    assert stiffening_factor(0.0, 10.0) == 1.0
    assert stiffening_factor(1.0, 10.0) == 10.0
    assert stiffening_factor(0.5, 10.0) == 5.5
    assert stiffening_factor(2.0, 10.0) == 10.0
    assert max_stiffening_factor(incompressible_young_modulus(1037.0)) == pytest.approx(17.68, abs=0.01)


def test_force_velocity_rate_filter_and_rate_gain():
    X, mus = straight_muscles()
    fib = MuscleFibers(mus, X)
    tau = 2e-3
    ctl = LambdaController(mus, fib, commands={"GGP": 0.9, "MH": 0.9}, delay=0.0, fv_time_constant=tau)
    model, ctrl = model_for(X), Control.passive(6, fib.n_fibers, 3)
    st = State.at_rest(X, memory=RunMemory.for_parts(model, [fib], ctl))
    x0 = X[:, 0].min()
    lr = fib.rest_lengths
    ctl.update(model, st, ctrl)                      # at rest: filtered rate 0
    st.v = np.zeros_like(X); st.v[:, 0] = (X[:, 0] - x0) * 0.5   # a step in the rate: 0.5 l_r / s
    for k in range(1, 6):
        st.t = k * 1e-3
        ctl.update(model, st, ctrl)
        np.testing.assert_allclose(st.memory.controller.rate_f, 0.5 * lr * (1 - np.exp(-st.t / tau)), rtol=1e-12)
    A = ctrl.fiber_activation
    M = ctl.rho_fiber * np.expm1(40.0 * A)
    np.testing.assert_allclose(ctrl.fiber_tension, M * force_velocity(st.memory.controller.rate_f, lr), rtol=1e-12)
    from tongue_fem.control import LABOISSIERE_1996
    # delay = 0: the undelayed reflex adds its spring k = rho c exp(c A) and its damper mu k, the
    # latter apart from the filtered force-velocity damper (it acts on the unfiltered rate)
    k = ctl.rho_fiber * 40.0 * np.exp(40.0 * A) * (A > 0)
    np.testing.assert_allclose(ctrl.fiber_length_gain, k, rtol=1e-12)
    np.testing.assert_allclose(ctrl.fiber_rate_gain, M * LABOISSIERE_1996.derivative(st.memory.controller.rate_f, lr), rtol=1e-12)
    np.testing.assert_allclose(ctrl.fiber_reflex_rate_gain, 0.01 * k, rtol=1e-12)
    assert ctrl.fiber_rate_time_constant == tau
