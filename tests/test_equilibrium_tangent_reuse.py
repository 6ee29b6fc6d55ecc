"""Newton's directions may take the element tangents of the solve's last direction (issue 16, round 12).

Claims, written before the runs:
- the kept tangents are taken only while the element scales are the same bit for bit and no node
  coordinate has moved by more than ``reuse_strain`` x the shortest element; a solve starts with
  none; a call without reuse (adjoints, ``linearise``) neither takes nor keeps them;
- on the built-in tongue's supine Figure 3 scene (28 contact rounds) the solve with reuse makes
  fewer element tangents than the one without, with the same Newton iterations, and its answer
  is the other's within 1e-9 of the sag (target 4 of issue 16; measured: 1.6e-14).
"""
from pathlib import Path

import numpy as np

import tongue_fem.elements.block as block_module
from tongue_fem.build import build_model
from tongue_fem.equilibrium import solve_equilibrium
from tongue_fem.equilibrium.coupled_newton import EquilibriumSettings
from tongue_fem.equilibrium.problem import EquilibriumProblem

ROOT = Path(__file__).resolve().parents[1]


def test_kept_element_tangents_are_taken_only_within_the_strain_bound():
    model = build_model(ROOT / "scenes" / "paper" / "fig5_upright.toml", ["mesh.resolution='coarse'"]).model
    p = EquilibriumProblem(model)
    h = p.shortest_element
    assert h > 0
    x0 = model.X.copy()
    s0 = np.ones(model.n_cells)
    first = p._element_tangents(x0, s0, 1e-4)
    moved = x0.copy()
    moved[3, 1] += 0.9e-4 * h
    assert p._element_tangents(moved, s0, 1e-4) is first  # within the bound: the kept ones
    far = x0.copy()
    far[3, 1] += 1.1e-4 * h
    again = p._element_tangents(far, s0, 1e-4)
    assert again is not first  # beyond it: made at far, and kept from here on
    assert p._element_tangents(far, s0, 1e-4) is again
    s1 = s0.copy()
    s1[0] = np.nextafter(1.0, 2.0)
    assert p._element_tangents(far, s1, 1e-4) is not again  # another element scale, by one ulp
    kept = p._tangents
    plain = p._element_tangents(far, s1, 0.0)  # no reuse: made here, the kept ones left alone
    assert plain is not kept[2] and p._tangents is kept
    for a, b in zip(plain, kept[2]):
        np.testing.assert_array_equal(a.toarray(), b.toarray())
    p.begin_solve()
    assert p._tangents is None


def test_reuse_on_the_supine_scene_makes_fewer_tangents_and_the_same_answer():
    counts = []
    original = block_module.ElementBlock.tangent

    def counting(self, *args, **kwargs):
        counts[-1] += 1
        return original(self, *args, **kwargs)

    results = {}
    block_module.ElementBlock.tangent = counting
    try:
        for strain in (0.0, 1e-4):
            counts.append(0)
            b = build_model(ROOT / "scenes" / "paper" / "fig3_supine.toml")
            eq = solve_equilibrium(b.model, settings=EquilibriumSettings(tangent_reuse_strain=strain))
            results[strain] = (eq, b.model.X)
    finally:
        block_module.ElementBlock.tangent = original
    (plain, X), (reused, _) = results[0.0], results[1e-4]
    assert plain.converged and reused.converged and plain.contact_rounds > 0
    assert counts[1] < counts[0], counts
    assert reused.log.iterations == plain.log.iterations
    sag = float(np.max(np.linalg.norm(plain.state.x - X, axis=1)))
    diff = float(np.max(np.linalg.norm(reused.state.x - plain.state.x, axis=1)))
    assert diff <= 1e-9 * sag, (diff, sag)
