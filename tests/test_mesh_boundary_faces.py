"""Mesh.boundary_faces (NumPy keys) against the plain-Python loop it replaced: the same faces in
the same order (the contact penalty sums tributary areas over them in that order), on hexahedra,
tetrahedra, a mixed mesh with collapsed (wedge-like) hexahedra, and cell sets."""
import numpy as np
import pytest

from tongue_fem.mesh.generators import box_mesh
from tongue_fem.mesh.mesh import HEX8_FACES, TET4_FACES, Mesh


def _reference(mesh, cell_set=None):
    faces = []
    for ctype, conn in mesh.cells.items():
        sel = conn
        if cell_set is not None:
            idx = mesh.cell_sets.get(cell_set, {}).get(ctype)
            if idx is None:
                continue
            sel = conn[idx]
        for f in (HEX8_FACES if ctype == "hex8" else TET4_FACES):
            faces.extend(map(tuple, sel[:, f]))
    counts = {}
    for face in faces:
        counts.setdefault(tuple(sorted(set(face))), []).append(face)
    quads, tris = [], []
    for key, lst in counts.items():
        if len(lst) != 1 or len(key) < 3:
            continue
        uniq = []
        for n in lst[0]:
            if n not in uniq:
                uniq.append(n)
        (quads if len(uniq) == 4 else tris).append(uniq[:4] if len(uniq) == 4 else uniq[:3])
    return np.array(quads, np.int64).reshape(-1, 4), np.array(tris, np.int64).reshape(-1, 3)


def _mixed():
    hexm = box_mesh((0.03, 0.02, 0.02), (3, 2, 2), "hex8")
    tetm = box_mesh((0.03, 0.02, 0.02), (3, 2, 2), "tet4")
    conn = hexm.cells["hex8"].copy()
    conn[1, 5], conn[1, 6] = conn[1, 4], conn[1, 7]  # a collapsed hex: two faces lose a node
    conn[4, 1] = conn[4, 0]
    tets = tetm.cells["tet4"] + len(hexm.nodes)  # a second, separate body
    m = Mesh(np.concatenate([hexm.nodes, tetm.nodes + 0.1]), {"hex8": conn, "tet4": tets})
    m.cell_sets["part"] = {"hex8": np.array([0, 1, 2, 5]), "tet4": np.arange(0, len(tets), 3)}
    return m


@pytest.mark.parametrize("make", [lambda: box_mesh((0.02, 0.01, 0.01), (4, 2, 3), "hex8"),
                                  lambda: box_mesh((0.02, 0.01, 0.01), (2, 2, 2), "tet4"), _mixed])
def test_boundary_faces_are_those_of_the_python_loop_in_its_order(make):
    mesh = make()
    for cs in [None] + list(mesh.cell_sets):
        q, t = _reference(mesh, cs)
        got = mesh.boundary_faces(cs)
        np.testing.assert_array_equal(got["quad"], q)
        np.testing.assert_array_equal(got["tri"], t)
        assert got["quad"].dtype == np.int64 and got["tri"].dtype == np.int64
