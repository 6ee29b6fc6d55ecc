"""The tongue as tetrahedra (mesh.element = "tet4"): 6 tets per hex, the same volume, mass and
muscles, and a short run under gravity that sags like the hex tongue."""
import numpy as np
import pytest

import tongue_fem
from tongue_fem.anatomy import load_anatomy, to_tet4
from tongue_fem.run import run_scene


def test_split_keeps_volume_sets_and_muscles():
    an = load_anatomy("builtin:tongue", "coarse")
    tt = to_tet4(an)
    n_hex = an.mesh.n_cells("hex8")
    assert tt.mesh.n_cells("hex8") == 0
    assert tt.mesh.n_cells("tet4") == 6 * n_hex + an.mesh.n_cells("tet4")
    for m0, m1 in zip(an.muscles, tt.muscles):
        assert len(m1.cells) == 6 * len(m0.cells)
        assert all(np.array_equal(a, b) for a, b in zip(m0.fibers, m1.fibers))
    assert len(tt.mesh.global_cell_index("tongue")) == 6 * n_hex
    # the hyoid keeps its tets, after the tongue's
    assert np.array_equal(tt.mesh.cells["tet4"][tt.mesh.cell_sets["hyoid"]["tet4"]],
                          an.mesh.cells["tet4"][an.mesh.cell_sets["hyoid"]["tet4"]])
    hexinfo = tongue_fem.info({"mesh": {"source": "builtin:tongue", "resolution": "coarse"}})
    tetinfo = tongue_fem.info({"mesh": {"source": "builtin:tongue", "resolution": "coarse", "element": "tet4"}})
    # equal up to the warp of non-planar hex faces (trilinear vs piecewise-linear volume)
    assert tetinfo["volume_m3"] == pytest.approx(hexinfo["volume_m3"], rel=1e-3)
    assert tetinfo["mass_kg"] == pytest.approx(hexinfo["mass_kg"], rel=1e-3)


def test_tet_tongue_sags_like_the_hex_tongue():
    base = {"scene": {"duration": 0.05}, "gravity": {}, "damping": {"alpha": 10.0, "beta": 0.7},
            "output": {"every": 0.05}}
    u = {}
    for el in ("hex8", "tet4"):
        sc = dict(base, mesh={"source": "builtin:tongue", "resolution": "coarse", "element": el,
                              "formulation": "fbar", "tet_formulation": "anp"})
        r = run_scene(sc, write=False)
        assert r.status == "ok", r.message
        m = r.model
        free = ~m.fixed
        u[el] = ((r.state.x - m.X)[free] * m.mass[free, None]).sum(0) / m.mass[free].sum()
    assert u["tet4"][2] < 0 and u["hex8"][2] < 0
    # same direction, similar size (anp tets are a little stiffer on this coarse mesh)
    cos = u["tet4"] @ u["hex8"] / np.linalg.norm(u["tet4"]) / np.linalg.norm(u["hex8"])
    assert cos > 0.95
    assert 0.5 < np.linalg.norm(u["tet4"]) / np.linalg.norm(u["hex8"]) < 1.2
