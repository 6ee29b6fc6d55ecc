"""Plane sections of meshes: areas against analytic cuts, closed loops, orientation, cell sets."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial import ConvexHull

from tongue_fem.mesh import Mesh
from tongue_fem.mesh.generators import box_mesh
from tongue_fem.mesh.slicing import (as_plane, in_plane_coords, is_closed, plane_basis, polyline_area,
                                     section_area, slice_mesh, slice_triangles)


def centred_box(size=(0.04, 0.02, 0.03), divisions=(4, 4, 4), cell_type="hex8", distortion=0.0):
    size = np.asarray(size, float)
    return box_mesh(size, divisions, cell_type, origin=-size / 2, distortion=distortion, seed=1)


def cylinder_mesh(radius=0.01, height=0.03, n=16, nz=4):
    """Hex cylinder along z: a square grid mapped to the disk (elliptical grid mapping).

    The square's border maps onto the circle, so the boundary is a 4n-gon prism inscribed in the
    cylinder; z in [-height/2, height/2].
    """
    m = box_mesh((2.0, 2.0, height), (n, n, nz), "hex8", origin=(-1.0, -1.0, -height / 2))
    u, v = m.nodes[:, 0].copy(), m.nodes[:, 1].copy()
    m.nodes[:, 0] = radius * u * np.sqrt(1 - v ** 2 / 2)
    m.nodes[:, 1] = radius * v * np.sqrt(1 - u ** 2 / 2)
    return m


def polygon_area_inscribed(radius, n_sides):
    """Area of the polygon through the boundary nodes of cylinder_mesh's disk."""
    mm = cylinder_mesh(radius, 0.01, n_sides // 4, 1)
    b = mm.nodes[np.abs(np.hypot(mm.nodes[:, 0], mm.nodes[:, 1]) - radius) < 1e-12 * radius]
    b = b[b[:, 2] == b[:, 2].min()]
    ang = np.arctan2(b[:, 1], b[:, 0])
    P = b[np.argsort(ang)][:, :2]
    return polyline_area(np.vstack([P, P[:1]]))


# --------------------------------------------------------------------------- box
@pytest.mark.parametrize("cell_type", ["hex8", "tet4"])
def test_box_midsagittal_area_and_closed(cell_type):
    size = (0.04, 0.02, 0.03)
    m = centred_box(size, (4, 3, 5), cell_type)  # 3 divisions in y: no node layer on y = 0
    loops = slice_mesh(m, m.nodes)
    assert len(loops) == 1
    c = loops[0]
    assert is_closed(c) and c.shape[1] == 3
    assert np.allclose(c[:, 1], 0.0, atol=1e-15)
    assert polyline_area(c, (0, 1, 0)) == pytest.approx(size[0] * size[2], rel=1e-12)


@pytest.mark.parametrize("cell_type", ["hex8", "tet4"])
def test_box_cut_through_node_layer(cell_type):
    """The plane passes exactly through a layer of nodes (the midline of a symmetric mesh)."""
    size = (0.04, 0.02, 0.03)
    m = centred_box(size, (4, 4, 4), cell_type, distortion=0.2)
    assert np.any(m.nodes[:, 1] == 0.0)
    loops = slice_mesh(m, m.nodes)
    assert len(loops) == 1
    c = loops[0]
    assert is_closed(c)
    # no zero-length pieces remain
    assert np.all(np.linalg.norm(np.diff(c, axis=0), axis=1) > 0)
    assert section_area(loops, (0, 1, 0)) == pytest.approx(size[0] * size[2], rel=1e-12)
    # the contour goes through the midline boundary nodes: 4*4 boundary nodes on the midline
    assert len(c) - 1 == 16


@pytest.mark.parametrize("cell_type", ["hex8", "tet4"])
def test_box_oblique_planes(cell_type):
    a, b, c = 0.02, 0.01, 0.015
    m = centred_box((2 * a, 2 * b, 2 * c), (5, 3, 3), cell_type, distortion=0.3)
    # plane through the centre tilted about x: parallelogram of area 4ab / cos(theta)
    th = np.deg2rad(25.0)
    n = np.array([0.0, np.cos(th), np.sin(th)])
    assert b * np.tan(th) < c
    area = section_area(slice_mesh(m, m.nodes, (0, 0, 0), n), n)
    assert area == pytest.approx(4 * a * c / np.cos(th), rel=1e-10)
    # cube cut by the (1,1,1) plane through its centre: a regular hexagon, area 3 sqrt(3) s^2 / 4
    s = 0.02
    cube = centred_box((s, s, s), (3, 3, 3), cell_type)
    n = np.ones(3)
    loops = slice_mesh(cube, cube.nodes, (0, 0, 0), n)
    assert len(loops) == 1
    assert section_area(loops, n) == pytest.approx(3 * np.sqrt(3) * s ** 2 / 4, rel=1e-10)


def _box_section_area(lo, hi, p, n):
    """Analytic area of a box cut by a plane: convex hull of the plane's crossings of the 12 edges."""
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    pts = []
    for i in range(8):
        for j in range(i + 1, 8):
            if np.sum(corners[i] != corners[j]) != 1:
                continue
            di, dj = (corners[i] - p) @ n, (corners[j] - p) @ n
            if di * dj < 0:
                pts.append(corners[i] + di / (di - dj) * (corners[j] - corners[i]))
    if len(pts) < 3:
        return 0.0
    uv = in_plane_coords(np.array(pts), (p, n))
    return ConvexHull(uv).volume


@settings(max_examples=40, deadline=None)
@given(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1), st.floats(-0.4, 0.4), st.floats(-0.4, 0.4),
       st.floats(-0.4, 0.4))
def test_box_random_planes(nx, ny, nz, px, py, pz):
    n = np.array([nx, ny, nz])
    if np.linalg.norm(n) < 0.1:
        n = np.array([0.3, 1.0, -0.2])
    size = np.array([0.04, 0.02, 0.03])
    p = np.array([px, py, pz]) * size
    m = MESHES["tet"]
    expected = _box_section_area(-size / 2, size / 2, p, n / np.linalg.norm(n))
    got = section_area(slice_mesh(m, m.nodes, p, n), n)
    assert got == pytest.approx(expected, rel=1e-9, abs=1e-14)


MESHES = {"tet": centred_box((0.04, 0.02, 0.03), (3, 2, 3), "tet4", distortion=0.3)}


def test_deformed_positions_are_used():
    m = centred_box((0.04, 0.02, 0.03), (4, 3, 4))
    x = m.nodes * np.array([2.0, 1.0, 0.5])  # stretch x by 2, squash z by 2: same area
    x = x + np.array([0.01, 0.0, 0.0])
    loops = slice_mesh(m, x)
    assert section_area(loops) == pytest.approx(0.04 * 0.03, rel=1e-12)
    uv = in_plane_coords(loops[0])
    assert uv[:, 0].min() == pytest.approx(-0.04 + 0.01) and uv[:, 0].max() == pytest.approx(0.05)
    assert uv[:, 1].min() == pytest.approx(-0.0075)


def test_face_in_plane_rule():
    """d == 0 counts as positive: a box lying on the positive side of its face plane gives nothing;
    a box on the negative side gives its face."""
    m = box_mesh((0.04, 0.02, 0.03), (2, 2, 2))  # y in [0, 0.02]
    assert slice_mesh(m, m.nodes) == []
    loops = slice_mesh(m, m.nodes, (0, 0.02, 0), (0, 1, 0))
    assert len(loops) == 1 and section_area(loops) == pytest.approx(0.04 * 0.03, rel=1e-12)


def test_plane_missing_the_mesh():
    m = centred_box()
    assert slice_mesh(m, m.nodes, (0, 1.0, 0), (0, 1, 0)) == []


# --------------------------------------------------------------------------- cylinder
def test_cylinder_cross_section_within_one_percent():
    R, H = 0.01, 0.03
    m = cylinder_mesh(R, H, 16, 4)
    for zc in (0.0, 0.0041):
        loops = slice_mesh(m, m.nodes, (0, 0, zc), (0, 0, 1))
        assert len(loops) == 1 and is_closed(loops[0])
        A = section_area(loops, (0, 0, 1))
        assert A == pytest.approx(np.pi * R ** 2, rel=0.01)
        assert A == pytest.approx(polygon_area_inscribed(R, 64), rel=1e-10)
        r = np.hypot(loops[0][:, 0], loops[0][:, 1])
        # on the boundary facets: between the inscribed polygon's apothem and the circle
        assert np.all(r <= R * (1 + 1e-12)) and np.all(r >= R * np.cos(np.pi / 64) * 0.999)


def test_cylinder_oblique_ellipse_within_one_percent():
    R, H = 0.01, 0.04
    m = cylinder_mesh(R, H, 16, 6)
    for th_deg in (20.0, 45.0):
        th = np.deg2rad(th_deg)
        n = np.array([np.sin(th), 0.0, np.cos(th)])
        assert R * np.tan(th) < H / 2
        loops = slice_mesh(m, m.nodes, (0, 0, 0.001), n)
        assert len(loops) == 1
        A = section_area(loops, n)
        assert A == pytest.approx(np.pi * R ** 2 / np.cos(th), rel=0.01)
        # a prism's section is its base polygon divided by cos(theta), exactly
        assert A == pytest.approx(polygon_area_inscribed(R, 64) / np.cos(th), rel=1e-9)


def test_cylinder_axial_cut_is_rectangle():
    R, H = 0.01, 0.03
    m = cylinder_mesh(R, H, 16, 4)
    loops = slice_mesh(m, m.nodes)  # y = 0 through the axis: 2R x H
    assert len(loops) == 1
    assert section_area(loops) == pytest.approx(2 * R * H, rel=1e-12)


# --------------------------------------------------------------------------- orientation, holes, sets
def ring_box():
    """A 5x5x1 box (x, z plate of thickness in y) with the central 3x3 block of cells in a set
    'frame' that excludes the middle cell, plus a cell set 'left' of the cells with x < 0."""
    m = box_mesh((0.05, 0.01, 0.05), (5, 1, 5), "hex8", origin=(-0.025, -0.005, -0.025))
    c = m.nodes[m.cells["hex8"]].mean(1)
    centre = (np.abs(c[:, 0]) < 0.005) & (np.abs(c[:, 2]) < 0.005)
    sets = dict(m.cell_sets)
    sets["frame"] = {"hex8": np.flatnonzero(~centre)}
    sets["left"] = {"hex8": np.flatnonzero(c[:, 0] < -0.001)}
    return Mesh(m.nodes, m.cells, m.node_sets, sets)


def test_hole_orientation_and_cell_set():
    m = ring_box()
    loops = slice_mesh(m, m.nodes, cell_set="frame")
    assert len(loops) == 2
    areas = sorted(polyline_area(c, (0, 1, 0)) for c in loops)
    assert areas[0] == pytest.approx(-0.01 ** 2, rel=1e-12)  # the hole runs clockwise
    assert areas[1] == pytest.approx(0.05 ** 2, rel=1e-12)
    assert section_area(loops) == pytest.approx(0.05 ** 2 - 0.01 ** 2, rel=1e-12)
    # whole mesh: no hole
    whole = slice_mesh(m, m.nodes)
    assert len(whole) == 1 and section_area(whole) == pytest.approx(0.05 ** 2, rel=1e-12)
    left = slice_mesh(m, m.nodes, cell_set="left")
    assert section_area(left) == pytest.approx(0.02 * 0.05, rel=1e-12)
    # outer loops are counter-clockwise about the normal: in (x, z) coordinates they turn clockwise
    outer = max(loops, key=lambda c: polyline_area(c, (0, 1, 0)))
    assert polyline_area(in_plane_coords(outer)) == pytest.approx(-0.05 ** 2, rel=1e-12)


def test_precomputed_triangles_and_pair_forms():
    m = centred_box((0.04, 0.02, 0.03), (4, 3, 4))
    tri = m.boundary_triangles()
    a = section_area(slice_mesh(tri, m.nodes))
    b = section_area(slice_mesh((m.nodes, tri)))
    c = section_area(slice_mesh(m, plane=((0, 0, 0), (0, 2.0, 0))))
    assert a == pytest.approx(b) and b == pytest.approx(c) and c == pytest.approx(0.04 * 0.03)
    with pytest.raises(ValueError):
        slice_mesh(tri)


def test_touching_cells_nonmanifold():
    """Two cubes sharing only one edge: the midsagittal cut gives two loops (or one figure-8)
    whose total area is right."""
    a = box_mesh((0.01, 0.01, 0.01), (1, 1, 1), origin=(0, -0.005, 0))
    b = box_mesh((0.01, 0.01, 0.01), (1, 1, 1), origin=(0.01, -0.005, 0.01))
    nodes = np.vstack([a.nodes, b.nodes])
    cells = np.vstack([a.cells["hex8"], b.cells["hex8"] + len(a.nodes)])
    # merge duplicate nodes (the shared edge)
    uniq, inv = np.unique(np.round(nodes, 12), axis=0, return_inverse=True)
    m = Mesh(uniq, {"hex8": np.asarray(inv).reshape(-1)[cells]})
    loops = slice_mesh(m, m.nodes)
    assert all(is_closed(c) for c in loops)
    assert section_area(loops) == pytest.approx(2e-4, rel=1e-12)


# --------------------------------------------------------------------------- open surfaces
def test_slice_triangles_open_surface():
    # a flat square sheet in the plane z = 0, spanning x, y in [-1, 1], cut by y = 0: one open line
    g = np.linspace(-1, 1, 5)
    X, Y = np.meshgrid(g, g, indexing="ij")
    V = np.stack([X.ravel(), Y.ravel() + 0.1, np.zeros(X.size)], axis=1)
    tris = []
    for i in range(4):
        for j in range(4):
            a, b, c, d = i * 5 + j, (i + 1) * 5 + j, (i + 1) * 5 + j + 1, i * 5 + j + 1
            tris += [[a, b, c], [a, c, d]] if (i + j) % 2 else [[a, c, b], [a, d, c]]  # mixed orientation
    polys = slice_triangles(V, np.array(tris))
    assert len(polys) == 1
    P = polys[0]
    assert not is_closed(P)
    assert np.allclose(P[:, 1], 0) and np.allclose(P[:, 2], 0)
    assert sorted([P[0, 0], P[-1, 0]]) == pytest.approx([-1, 1])
    assert np.sum(np.linalg.norm(np.diff(P, axis=0), axis=1)) == pytest.approx(2.0)


def test_slice_triangles_closed_surface():
    m = cylinder_mesh(0.01, 0.03, 8, 2)
    polys = slice_triangles(m.nodes, m.boundary_triangles(), ((0, 0, 0.002), (0, 0, 1)))
    assert len(polys) == 1 and is_closed(polys[0])
    assert section_area(polys, (0, 0, 1)) == pytest.approx(np.pi * 0.01 ** 2, rel=0.02)


# --------------------------------------------------------------------------- helpers
def test_plane_helpers():
    p, n = as_plane(None)
    assert np.allclose(n, (0, 1, 0)) and np.allclose(p, 0)
    p, n = as_plane({"point": (1, 2, 3), "normal": (0, 0, 2)})
    assert np.allclose(n, (0, 0, 1))
    with pytest.raises(ValueError):
        as_plane(((0, 0, 0), (0, 0, 0)))
    u, v = plane_basis((0, 1, 0))
    assert np.allclose(u, (1, 0, 0)) and np.allclose(v, (0, 0, 1))
    u, v = plane_basis((0, 0, 1))
    assert abs(u @ v) < 1e-15 and np.allclose(np.cross(u, v), (0, 0, -1))
    uv = in_plane_coords(np.array([[1.0, 5.0, 2.0]]))
    assert np.allclose(uv, [[1.0, 2.0]])
    sq = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 0]], float)
    assert polyline_area(sq, (0, 0, 1)) == pytest.approx(1.0)
    assert polyline_area(sq[:-1], (0, 0, 1)) == pytest.approx(1.0)  # open: closed by its chord
    assert polyline_area(sq[:, :2]) == pytest.approx(1.0)


def test_nan_positions_raise():
    m = centred_box()
    x = m.nodes.copy()
    x[m.boundary_nodes()[0]] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        slice_mesh(m, x)
