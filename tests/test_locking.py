"""Volumetric locking: a nearly incompressible (K = 1e3 mu) cantilever under a tip load.

Fully integrated hex8 (``full``) locks: its tip deflection is far too small and creeps up slowly
with refinement. ``fbar`` and ``reduced`` (hex8) and ``anp`` (tet4) converge with refinement to one
answer, near Euler-Bernoulli with E = 3 mu (nu -> 1/2) plus the Timoshenko shear term.

Measured tip deflections [mm] (beam theory 0.451) for divisions 8x2x2 / 16x4x4 / 24x6x6 / 32x8x8:
fbar 0.406 / 0.419 / 0.423 / 0.425; reduced 0.493 / 0.441 / 0.434 / 0.431 (both -> ~0.428);
anp (tet4, 6 per hex) 0.200 / 0.342 / 0.384 / 0.400 (-> the same answer, O(h) from below);
full 0.091 / 0.158 / 0.202 / 0.235 (locked); tet4 standard 0.028 / 0.035 (locked harder).
The test runs the first two meshes (the finer ones take minutes).
"""
import numpy as np
import pytest

from tongue_fem.build import build_model
from tongue_fem.simulation import Simulation

L, H = 0.04, 0.01
MU = 2.0e4
P = 1.0e-3  # N, tip load: deflection ~1 % of L (small strain)


def tip_deflection(formulation, div, element="hex8"):
    scene = {
        "mesh": {"source": "builtin:box", "size": [L, H, H], "divisions": list(div), "element": element,
                 ("tet_formulation" if element == "tet4" else "formulation"): formulation},
        "material": {"model": "neo_hookean", "c10": MU / 2, "bulk_modulus": 1e3 * MU},
        "fixed": [{"nodes": "x <= 0.0"}],
        "load": [{"nodes": "x_max", "total_force": [0.0, 0.0, -P]}],
        "time": {"integrator": "static", "dt": 1.0, "load_steps": 2, "tolerance": 1e-9},
        "scene": {"duration": 1.0},
    }
    b = build_model(scene)
    sim = Simulation(b.model, b.integrator, duration=1.0, dt=1.0, output_every=1.0)
    sim.run()
    tip = np.flatnonzero(np.isclose(b.model.X[:, 0], L))
    return -float((sim.state.x - b.model.X)[tip, 2].mean())


def beam_reference():
    E = 3 * MU                    # incompressible limit
    I = H ** 4 / 12
    w_b = P * L ** 3 / (3 * E * I)
    w_s = P * L / (5.0 / 6.0 * MU * H * H)   # Timoshenko shear correction
    return w_b + w_s


@pytest.fixture(scope="module")
def deflections():
    out = {}
    for name, form, el in (("full", "full", "hex8"), ("fbar", "fbar", "hex8"), ("reduced", "reduced", "hex8"),
                           ("anp", "anp", "tet4"), ("tet_standard", "standard", "tet4")):
        out[name] = [tip_deflection(form, d, el) for d in ((8, 2, 2), (16, 4, 4))]
    return out


def test_full_integration_and_standard_tets_lock(deflections):
    w_ref = beam_reference()
    assert deflections["full"][1] < 0.5 * w_ref, deflections["full"]            # locked
    assert deflections["full"][1] < 0.6 * deflections["fbar"][1]
    assert deflections["tet_standard"][1] < 0.15 * w_ref, deflections["tet_standard"]


def test_fbar_and_reduced_converge_to_one_answer(deflections):
    w_ref = beam_reference()
    (fc, ff), (rc, rf) = deflections["fbar"], deflections["reduced"]
    assert abs(ff - rf) / ff < 0.06, (ff, rf)                # agree on the fine mesh
    assert abs(ff - rf) < abs(fc - rc)                       # and closer than on the coarse one
    assert fc < ff < rf < rc                                 # bracketing from both sides
    for w in (ff, rf):
        assert abs(w / w_ref - 1) < 0.1, (w, w_ref)          # near the beam answer


def test_anp_tets_do_not_lock_and_converge_toward_the_same_answer(deflections):
    ac, af = deflections["anp"]
    sc, sf = deflections["tet_standard"]
    ff = deflections["fbar"][1]
    assert af > 5 * sf                                       # unlike standard tets
    assert af > 1.5 * ac                                     # converging from below ...
    assert 0.7 * ff < af < ff                                # ... toward the hex answer
