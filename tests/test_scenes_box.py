"""Box verification scenes (scenes/box_*.toml) run as they are and checked against analytic physics.

Expected values are computed here from each scene's own parameters (not copied from the comments),
so a change to a scene changes the expectation with it.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tongue_fem import load_scene, run_scene

SCENES = Path(__file__).resolve().parents[1] / "scenes"


def _moduli(cfg):
    m = cfg["material"]
    assert m["model"] == "neo_hookean"
    mu = 2.0 * m["c10"]
    K = m["bulk_modulus"]
    E = 9.0 * K * mu / (3.0 * K + mu)
    return mu, K, E, m["density"]


def _beam(cfg):
    L, b, h = cfg["mesh"]["size"]
    mu, K, E, rho = _moduli(cfg)
    A, I = b * h, b * h**3 / 12.0
    g = cfg["gravity"]["acceleration"]
    return dict(L=L, A=A, I=I, E=E, rho=rho, g=g,
                w_static=rho * g * A * L**4 / (8.0 * E * I),
                omega1=1.8751041**2 * np.sqrt(E * I / (rho * A * L**4)))


def _tip_z(res):
    X = res.model.X
    L = X[:, 0].max()
    tip = np.isclose(X[:, 0], L)
    P = np.asarray(res.history["positions"])
    return (P[:, tip, 2] - X[tip, 2]).mean(axis=1)


def test_cantilever_static_deflection_euler_bernoulli():
    cfg = load_scene(SCENES / "box_cantilever.toml")
    beam = _beam(cfg)
    res = run_scene(cfg, write=False)
    assert res.status == "ok", res.message
    z = _tip_z(res)
    # settled: the last frames agree within 0.5 % and the kinetic energy is negligible
    assert abs(z[-1] - z[-3]) < 5e-3 * abs(z[-1])
    assert res.history["energy_kinetic"][-1] < 1e-4 * abs(res.history["energy_strain"][-1])
    assert -z[-1] == pytest.approx(beam["w_static"], rel=0.05)
    # the clamp holds: fixed nodes did not move
    X = res.model.X
    P = np.asarray(res.history["positions"])
    assert np.abs(P[-1, X[:, 0] <= 0.0] - X[X[:, 0] <= 0.0]).max() == 0.0


def test_free_vibration_period_and_energy_balance():
    cfg = load_scene(SCENES / "box_free_vibration.toml")
    assert cfg["damping"]["alpha"] == 0.0 and cfg["damping"]["beta"] == 0.0
    beam = _beam(cfg)
    T1 = 2.0 * np.pi / beam["omega1"]
    res = run_scene(cfg, write=False)
    assert res.status == "ok", res.message
    t = np.asarray(res.history["time"])
    z = _tip_z(res)
    assert t[-1] == pytest.approx(cfg["scene"]["duration"])
    assert t[-1] > 2.0 * T1
    # period from the downward crossings of the mid-swing level (linear interpolation)
    zc = z - 0.5 * (z.max() + z.min())
    i = np.flatnonzero((zc[1:] < 0) & (zc[:-1] >= 0))
    tc = t[i] - zc[i] * (t[i + 1] - t[i]) / (zc[i + 1] - zc[i])
    assert len(tc) >= 2
    period = float(np.diff(tc).mean())
    assert period == pytest.approx(T1, rel=0.05)
    # released from rest under a suddenly applied load: oscillates about the static deflection,
    # from 0 to about twice it (undamped)
    assert -0.5 * (z.max() + z.min()) == pytest.approx(beam["w_static"], rel=0.05)
    assert z.max() < 0.05 * beam["w_static"]  # higher modes ride on the first
    assert -z.min() == pytest.approx(2.0 * beam["w_static"], rel=0.05)
    # energy balance: the residual stays below 1e-3 of the strain-energy scale, and nothing is dissipated
    H = res.history
    scale = np.abs(H["energy_strain"]).max()
    assert scale > 0
    assert np.abs(H["energy_total"]).max() < 1e-3 * scale
    assert np.abs(H["energy_dissipated"]).max() < 1e-9 * scale
    # no amplitude decay over two periods (undamped): the second trough as deep as the first
    troughs = [z[(t >= k * T1) & (t < (k + 1) * T1)].min() for k in range(2)]
    assert troughs[1] == pytest.approx(troughs[0], rel=0.02)


def test_compression_energy_bounds_quasistatic_growth_and_balance():
    cfg = load_scene(SCENES / "box_compression.toml")
    mu, K, E, rho = _moduli(cfg)
    Lx, Ly, Lz = cfg["mesh"]["size"]
    (p,) = cfg["prescribed"]
    d = abs(p["displacement"][2])
    ramp = p["ramp_time"]
    A = Lx * Ly
    lower = 0.5 * E * A * d**2 / Lz                         # uniaxial stress, lateral faces free
    upper = 0.5 * (K + 4.0 * mu / 3.0) * A * d**2 / Lz      # uniaxial strain, fully confined
    res = run_scene(cfg, write=False)
    assert res.status == "ok", res.message
    H = res.history
    t = np.asarray(H["time"])
    W = np.asarray(H["energy_strain"])
    # the driven face ends where it was sent
    X = res.model.X
    top = np.isclose(X[:, 2], Lz)
    P = np.asarray(H["positions"])
    assert np.allclose(P[-1, top, 2] - X[top, 2], -d, rtol=1e-12, atol=1e-15)
    # stored energy inside the minimum-energy bounds
    assert lower < W[-1] < upper
    # monotone growth during the ramp, quasi-static U(t) = U_final (t / ramp)^2
    during = (t > 0) & (t <= ramp + 1e-12)
    assert np.all(np.diff(W[during]) > 0)
    mid = during & (t >= 0.2 * ramp)
    assert np.allclose(W[mid], W[-1] * (t[mid] / ramp) ** 2, rtol=0.05)
    # energy balance (residual relative to the stored energy; the ramp's kink costs a little)
    assert np.abs(H["energy_total"]).max() < 2e-3 * W[-1]
    # the work the driven face did went into strain energy and damping, and nothing else
    assert H["energy_work_external"][-1] == pytest.approx(W[-1] + H["energy_dissipated"][-1], rel=2e-3)
    # final state static: kinetic energy negligible, strain energy constant over the last frames
    assert abs(H["energy_kinetic"][-1]) < 1e-8 * W[-1]
    assert np.ptp(W[t >= t[-1] - 0.02]) < 1e-6 * W[-1]


def test_auto_dt_default_safety_is_stable_on_thin_beam():
    # the element bound, named: the calibration below is its own (a strict bound follows the
    # state, so its step moves on the 0.9^k grid and dt = 0.9 x the last limit need not hold)
    cfg = load_scene(SCENES / "box_free_vibration.toml",
                     ["time.safety=0.9", "scene.duration=0.03", 'time.stable_step="element"'])
    res = run_scene(cfg, write=False)
    # was unstable while the stable step was the element bound 2 c_d / L alone (before the
    # spectrum calibration): a two-cell-thick beam has modes above it
    assert res.status == "ok", res.message
    assert res.summary["dt"] == pytest.approx(0.9 * res.summary["dt_limit"], rel=1e-6)
    assert np.all(np.isfinite(res.state.x))
    assert np.abs(res.history["energy_kinetic"]).max() < 2.0 * np.abs(res.history["energy_gravity"]).max()


def test_prescribed_ramp_with_a_tiny_step_is_not_flagged_unstable():
    """Regression: the energy-growth check counted the kinetic energy of nodes moved by a
    prescribed ramp as growth (nothing "supplied" yet at the first steps) and stopped a run with
    dt 1000 x below the limit as "unstable"."""
    scene = {"scene": {"duration": 2e-4},
             "mesh": {"source": "builtin:box", "size": [0.02, 0.01, 0.01], "divisions": [2, 1, 1]},
             "material": {"model": "neo_hookean", "c10": 800.0},
             "fixed": [{"nodes": "x <= 0.0"}],
             "prescribed": [{"nodes": "x >= 0.02", "displacement": [0.0, 0.0, -1e-4], "ramp_time": 0.005}],
             "time": {"dt": 1e-6}}
    res = run_scene(scene, write=False)
    assert res.status == "ok", res.message
    assert res.summary["dt_limit"] > 100 * 1e-6
    X = res.model.X
    tip = np.isclose(X[:, 0], 0.02)
    assert np.allclose(res.state.x[tip, 2] - X[tip, 2], -1e-4 * 2e-4 / 0.005)
