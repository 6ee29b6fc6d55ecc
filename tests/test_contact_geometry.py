"""Contact targets: closest-point kernel, grid search, signs, open surfaces, orientation checks, I/O."""
import numpy as np
import pytest

from tongue_fem.contact import OrientationError, Plane, Sphere, TriangleSurface
from tongue_fem.mesh import _surface_kernels as K


# ----------------------------------------------------------------- helpers (plain NumPy references)
def np_closest_on_triangle(p, a, b, c):
    """Reference: plane projection if inside, else the best of the three clamped segment projections."""
    n = np.cross(b - a, c - a)
    n = n / np.linalg.norm(n)
    q = p - np.dot(p - a, n) * n
    # barycentric of q
    v0, v1, v2 = b - a, c - a, q - a
    d00, d01, d11 = v0 @ v0, v0 @ v1, v1 @ v1
    d20, d21 = v2 @ v0, v2 @ v1
    den = d00 * d11 - d01 * d01
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    if v >= 0 and w >= 0 and v + w <= 1:
        return q
    best, bq = np.inf, None
    for s0, s1 in ((a, b), (b, c), (c, a)):
        d = s1 - s0
        t = np.clip(np.dot(p - s0, d) / np.dot(d, d), 0.0, 1.0)
        cand = s0 + t * d
        dist = np.linalg.norm(p - cand)
        if dist < best:
            best, bq = dist, cand
    return bq


def np_closest_on_triangles(p, a, b, c):
    """:func:`np_closest_on_triangle` over rows: p, a, b, c (m, 3) or broadcastable to it (one point
    against many triangles, or a point per triangle) -> (m, 3); the same steps, row-wise."""
    p, a, b, c = np.broadcast_arrays(*(np.asarray(v, float) for v in (p, a, b, c)))
    dot = lambda u, w: np.einsum("ij,ij->i", u, w)
    n = np.cross(b - a, c - a)
    n = n / np.linalg.norm(n, axis=1)[:, None]
    q = p - dot(p - a, n)[:, None] * n
    v0, v1, v2 = b - a, c - a, q - a
    d00, d01, d11 = dot(v0, v0), dot(v0, v1), dot(v1, v1)
    d20, d21 = dot(v2, v0), dot(v2, v1)
    den = d00 * d11 - d01 * d01
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    inside = (v >= 0) & (w >= 0) & (v + w <= 1)
    best = np.full(len(p), np.inf)
    bq = np.empty_like(p)
    for s0, s1 in ((a, b), (b, c), (c, a)):
        d = s1 - s0
        t = np.clip(dot(p - s0, d) / dot(d, d), 0.0, 1.0)
        cand = s0 + t[:, None] * d
        dist = np.linalg.norm(p - cand, axis=1)
        better = dist < best
        best = np.where(better, dist, best)
        bq[better] = cand[better]
    return np.where(inside[:, None], q, bq)


def dome(n=25, size=0.05, height=0.012, z0=0.0):
    """Palate-like open dome: grid over [-size/2, size/2]^2, z = height (1 - r^2), normals down (-z side allowed)."""
    xs = np.linspace(-size / 2, size / 2, n)
    X, Y = np.meshgrid(xs, xs, indexing="ij")
    Z = z0 + height * (1 - (X ** 2 + Y ** 2) / (size / 2) ** 2 / 2)
    V = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    T = np.concatenate([np.column_stack([a, c, b]), np.column_stack([a, d, c])])  # normals -z
    return V, T


def dome_height(x, y, size=0.05, height=0.012):
    return height * (1 - (x ** 2 + y ** 2) / (size / 2) ** 2 / 2)


def icosphere(radius=1.0, center=(0, 0, 0), subdiv=2):
    t = (1 + 5 ** 0.5) / 2
    V = [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
         [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]]
    F = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6],
         [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
         [8, 6, 7], [9, 8, 1]]
    V = [np.array(v, float) / np.linalg.norm(v) for v in V]
    for _ in range(subdiv):
        cache, F2 = {}, []

        def mid(i, j):
            key = (min(i, j), max(i, j))
            if key not in cache:
                m = V[i] + V[j]
                V.append(m / np.linalg.norm(m))
                cache[key] = len(V) - 1
            return cache[key]
        for a, b, c in F:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            F2 += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
        F = F2
    return np.array(V) * radius + np.asarray(center, float), np.array(F, np.int64)


# ----------------------------------------------------------------- (e) kernels vs NumPy
def test_closest_point_kernel_matches_numpy():
    rng = np.random.default_rng(0)
    nt = 400
    V = rng.normal(size=(3 * nt, 3))
    T = np.arange(3 * nt).reshape(nt, 3)
    P = rng.normal(size=(nt, 3)) * 2.0
    # also points exactly at vertices / on edges / in the plane
    P[:20] = V[T[:20, 0]]
    P[20:40] = 0.5 * (V[T[20:40, 1]] + V[T[20:40, 2]])
    closest = np.empty((nt, 3))
    feat = np.empty(nt, np.int64)
    K._closest_points(P, V, T, np.arange(nt), closest, feat)
    ref = np.array([np_closest_on_triangle(P[i], *V[T[i]]) for i in range(nt)])
    assert np.max(np.abs(closest - ref)) < 1e-12
    # the row-wise reference (the brute force below uses it) is the same reference
    assert np.max(np.abs(np_closest_on_triangles(P, *(V[T[:, j]] for j in range(3))) - ref)) < 1e-12
    assert set(np.unique(feat)) <= set(range(7))
    # every region is exercised
    assert len(np.unique(feat)) == 7


def test_grid_matches_brute_force_and_numpy():
    V, T = dome()
    surf = TriangleSurface(V, T, "dome", cutoff=3e-3, max_depth=2e-3)
    rng = np.random.default_rng(1)
    xy = rng.uniform(-0.03, 0.03, (2000, 2))
    z = dome_height(xy[:, 0], xy[:, 1]) + rng.uniform(-4e-3, 4e-3, 2000)
    P = np.column_stack([xy, z])
    qg = surf.query(P, method="grid")
    qb = surf.query(P, method="brute")
    assert np.array_equal(qg.status, qb.status)
    fin = np.isfinite(qb.gap)
    assert fin.sum() > 700
    assert np.array_equal(np.isfinite(qg.gap), fin)
    assert np.max(np.abs(qg.gap[fin] - qb.gap[fin])) < 1e-12
    assert np.max(np.abs(qg.normal[fin] - qb.normal[fin])) < 1e-12
    assert np.max(np.abs(qg.closest[fin] - qb.closest[fin])) < 1e-12
    # unsigned distance and closest point against a NumPy brute force, at every point in range
    for i in np.flatnonzero(fin):
        cands = np_closest_on_triangles(P[i], V[T[:, 0]], V[T[:, 1]], V[T[:, 2]])
        d = np.linalg.norm(cands - P[i], axis=1)
        assert abs(abs(qg.gap[i]) - d.min()) < 1e-12
        assert np.linalg.norm(qg.closest[i] - cands[np.argmin(d)]) < 1e-12
    # sign: allowed side is below the dome (normals -z); deep enough points have an unambiguous sign
    below = fin & (P[:, 2] < dome_height(P[:, 0], P[:, 1]) - 1e-4)
    above = fin & (P[:, 2] > dome_height(P[:, 0], P[:, 1]) + 1e-4)
    assert np.all(qg.gap[below] > 0) and np.all(qg.gap[above] < 0)
    # the normal is the gradient of the gap: finite differences
    i = np.flatnonzero(below)[:20]
    h = 1e-7
    for a in range(3):
        dP = P[i].copy()
        dP[:, a] += h
        g2 = surf.query(dP).gap
        assert np.allclose((g2 - qg.gap[i]) / h, qg.normal[i, a], atol=1e-5)


def test_cutoff_depth_and_footprint():
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.]]) * 0.01
    T = np.array([[0, 1, 2], [0, 2, 3]])
    s = TriangleSurface(V, T, "sq", cutoff=3e-3, max_depth=2e-3)
    P = np.array([[0.005, 0.004, 0.001],    # active, above
                  [0.005, 0.004, -0.001],   # active, penetrating 1 mm
                  [0.005, 0.004, 0.0045],   # beyond cutoff
                  [0.005, 0.004, -0.0025],  # deeper than max_depth: ignored
                  [0.0105, 0.005, -0.0001],  # outside the footprint (closest on boundary edge)
                  [0.5, 0.5, 0.5]])         # outside the grid
    q = s.query(P)
    assert list(q.status) == [1, 1, 0, 3, 2, 0]
    assert q.gap[0] == pytest.approx(1e-3) and q.gap[1] == pytest.approx(-1e-3)
    assert np.all(np.isinf(q.gap[2:]))
    assert np.allclose(q.normal[1], [0, 0, 1])


def test_closed_surface_sign_matches_sphere():
    R = 0.01
    V, T = icosphere(R, (0.001, 0.002, 0.003), subdiv=3)
    surf = TriangleSurface(V, T, "ball", cutoff=2e-3, max_depth=2e-3)
    assert surf.closed and surf.volume() > 0
    ball = Sphere((0.001, 0.002, 0.003), R)
    rng = np.random.default_rng(3)
    d = rng.normal(size=(500, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    P = ball.center + d * (R + rng.uniform(-1.5e-3, 1.5e-3, 500)[:, None])
    g_tri = surf.gap(P)[0]
    g_sph = ball.gap(P)[0]
    ok = np.abs(g_sph) > 2e-4  # the facets deviate from the sphere by < 1e-4
    assert np.all(np.sign(g_tri[ok]) == np.sign(g_sph[ok]))
    assert np.max(np.abs(g_tri - g_sph)) < 2e-4


def test_plane_and_sphere():
    pl = Plane((0, 0, 1.0), (0, 0, 2.0))
    g, n, c = pl.gap(np.array([[1.0, 2, 3], [0, 0, 0]]))
    assert np.allclose(g, [2, -1]) and np.allclose(n, [0, 0, 1]) and np.allclose(c[:, 2], 1)
    sp = Sphere((0, 0, 0), 2.0)
    g, n, c = sp.gap(np.array([[3.0, 0, 0], [0, 1, 0]]))
    assert np.allclose(g, [1, -1]) and np.allclose(n, [[1, 0, 0], [0, 1, 0]]) and np.allclose(c, [[2, 0, 0], [0, 2, 0]])


# ----------------------------------------------------------------- (f) orientation checks
def test_flipped_triangle_is_named():
    V, T = icosphere(0.01, subdiv=1)
    TriangleSurface(V, T, "ok")
    T2 = T.copy()
    T2[17] = T2[17, ::-1]
    with pytest.raises(OrientationError, match="triangle 17") as e:
        TriangleSurface(V, T2, "bad")
    assert e.value.triangle == 17
    Vd, Td = dome(9)
    Td2 = Td.copy()
    Td2[40] = Td2[40, [0, 2, 1]]
    with pytest.raises(OrientationError, match="triangle 40"):
        TriangleSurface(Vd, Td2, "bad_dome")


def test_moebius_strip_is_not_orientable():
    # consistent surfaces skip the orientation walk (no shared edge used the same way twice); a
    # Moebius strip always has such an edge, so the walk runs and names the loop
    n = 12
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    V = []
    for a in ang:
        for w in (-0.3, 0.3):
            r = 1 + w * np.cos(a / 2)
            V.append([r * np.cos(a), r * np.sin(a), w * np.sin(a / 2)])
    V = np.array(V)
    T = []
    for k in range(n):
        a0, b0 = 2 * k, 2 * k + 1
        a1, b1 = (2 * k + 2, 2 * k + 3) if k < n - 1 else (1, 0)  # the half twist
        T += [[a0, b0, b1], [a0, b1, a1]]
    with pytest.raises(OrientationError, match="not orientable"):
        TriangleSurface(V, np.array(T), "moebius")
    TriangleSurface(V, np.array(T[:-2]), "strip")  # cut open: orientable and consistent


def test_inward_closed_surface_and_wrong_side_points():
    V, T = icosphere(0.01, subdiv=1)
    with pytest.raises(OrientationError, match="inward"):
        TriangleSurface(V, T[:, ::-1], "inward")
    Vd, Td = dome(9)
    s = TriangleSurface(Vd, Td, "palate")
    below = np.array([[0.0, 0.0, 0.0], [0.005, -0.003, 0.002]])
    s.check_orientation(below)
    with pytest.raises(OrientationError, match="behind"):
        s.flipped().check_orientation(below)


def test_non_manifold_and_bad_input():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1.]])
    T = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    with pytest.raises(OrientationError, match="non-manifold"):
        TriangleSurface(V, T)
    with pytest.raises(ValueError, match="degenerate"):
        TriangleSurface(V, np.array([[0, 1, 1]]))
    with pytest.raises(ValueError, match="outside"):
        TriangleSurface(V, np.array([[0, 1, 9]]))


@pytest.mark.parametrize("ext", ["stl", "vtk", "obj"])
def test_from_file_roundtrip(tmp_path, ext):
    meshio = pytest.importorskip("meshio")
    V, T = dome(7)
    path = tmp_path / f"palate.{ext}"
    meshio.write_points_cells(str(path), V * 1e3, [("triangle", T)])
    s = TriangleSurface.from_file(path, scale=1e-3)
    assert s.name == "palate" and s.n_faces == len(T)
    P = np.array([[0.0, 0.0, 0.011], [0.0, 0.0, 0.013]])
    ref = TriangleSurface(V, T).gap(P)[0]
    assert np.allclose(s.gap(P)[0], ref, atol=1e-9)
