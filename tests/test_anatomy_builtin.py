"""Built-in parametric tongue: geometry, muscles, fibers, symmetry, targets, determinism, file I/O."""
import numpy as np
import pytest

from tongue_fem.anatomy import BUNDLE_NAMES, AnatomyError, builtin_tongue, load_anatomy
from tongue_fem.anatomy.io import anatomy_from_arrays, anatomy_to_arrays
from tongue_fem.anatomy.loader import builtin_file
from reference_geometry import hex_gauss_jacobians

RES = ["coarse", "medium", "fine"]
HEX_COUNTS = {"coarse": (200, 300), "medium": (700, 1000), "fine": (3000, 6000)}


@pytest.fixture(scope="module", params=RES)
def tongue(request):
    return request.param, builtin_tongue(request.param)


def test_counts_and_positive_jacobians(tongue):
    res, an = tongue
    hexc = an.mesh.cells["hex8"]
    lo, hi = HEX_COUNTS[res]
    assert lo <= len(hexc) <= hi
    J = hex_gauss_jacobians(an.mesh.nodes, hexc)
    assert J.min() > 0
    tets = an.mesh.cells["tet4"]
    p = an.mesh.nodes[tets]
    v = np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0]) / 6
    assert v.min() > 0 and 100 <= len(tets) <= 1000


def test_mass_and_dimensions(tongue):
    res, an = tongue
    m = an.tongue_mass()
    assert 0.088 <= m <= 0.100, m
    if res == "medium":
        assert 0.090 <= m <= 0.100
    assert an.hyoid_mass() == pytest.approx(0.005, rel=1e-9)
    X = an.mesh.nodes[an.mesh.node_sets["tongue"]]
    ext = X.max(0) - X.min(0)
    assert 0.065 <= ext[0] <= 0.085 and 0.035 <= ext[1] <= 0.06 and 0.04 <= ext[2] <= 0.065
    assert X[:, 0].min() == pytest.approx(0.058, abs=0.004)
    assert X[:, 0].max() == pytest.approx(0.13, abs=0.007)
    assert X[:, 2].max() == pytest.approx(0.117, abs=0.006)


def test_sets_and_names(tongue):
    _, an = tongue
    m = an.mesh
    for name in ["tongue", "hyoid", "midsagittal", "jaw_attachment", "hyoid_attachment", "tongue_fixed",
                 "hyoid_insertion", "styloid"]:
        assert name in m.node_sets and len(m.node_sets[name]) > 0, name
    assert np.all(np.abs(m.nodes[m.node_sets["midsagittal"], 1]) < 1e-12)
    assert [mu.name for mu in an.muscles] == list(BUNDLE_NAMES)
    for g in ["GGP", "GGM", "GGA", "STY", "GH", "MH", "HG", "VERT", "TRANS", "IL"]:
        assert {mu.name for mu in an.muscles_named(g)} == {g + "_L", g + "_R"}
        assert g in m.cell_sets
    assert [mu.name for mu in an.muscles_named("SL")] == ["SL"]
    assert [mu.name for mu in an.muscles_named("GGP_L")] == ["GGP_L"]
    with pytest.raises(AnatomyError):
        an.muscles_named("XYZ")
    # the rigid region and the fixed nodes
    assert set(m.node_sets["hyoid"]) <= set(an.rigid_nodes)
    assert set(m.node_sets["hyoid_insertion"]) <= set(an.rigid_nodes)
    assert set(m.node_sets["styloid"]) <= set(an.fixed_nodes)
    assert not set(an.fixed_nodes) & set(an.rigid_nodes)
    # styloid nodes have no cells and lie outside the tongue, posterior-superior-lateral
    used = set(m.used_nodes())
    for n in m.node_sets["styloid"]:
        assert n not in used
    sty = m.nodes[m.node_sets["styloid"]]
    assert np.all(sty[:, 0] > 0.135) and np.all(sty[:, 2] > 0.11) and np.all(np.abs(sty[:, 1]) > 0.025)


def test_rho_split(tongue):
    _, an = tongue
    from tongue_fem.anatomy import PAPER_RHO
    for g, rho in PAPER_RHO.items():
        ms = an.muscles_named(g)
        assert sum(mu.rho for mu in ms) == pytest.approx(rho)
        for mu in ms:
            assert mu.fiber_rho.sum() == pytest.approx(mu.rho)
            assert mu.weights.max() <= 1 + 1e-12 and mu.weights.min() > 0
    for g in PAPER_RHO:
        w = np.concatenate([mu.weights for mu in an.muscles_named(g)])
        assert w.max() == pytest.approx(1.0)


def test_fibers_inside_muscles(tongue):
    _, an = tongue
    hexc = an.mesh.cells["hex8"]
    fixed = set(an.fixed_nodes) | set(an.mesh.node_sets["styloid"])
    for mu in an.muscles:
        assert len(mu.cells) > 0 and mu.n_fibers > 0, mu.name
        inside = set(hexc[mu.cells].ravel())
        for f in mu.fibers:
            assert len(f) >= 2
            for n in f:
                assert n in inside or n in fixed, (mu.name, n)
        assert np.allclose(mu.rest_lengths, [np.linalg.norm(np.diff(an.mesh.nodes[f], axis=0), axis=1).sum()
                                             for f in mu.fibers])
        if mu.group == "STY":
            assert all(f[0] in an.mesh.node_sets["styloid"] for f in mu.fibers)
        if mu.group == "HG":
            assert all(f[0] in an.rigid_nodes for f in mu.fibers)
        if mu.group in ("GGP", "GGM", "GGA", "GH"):
            assert all(f[0] in an.fixed_nodes for f in mu.fibers)  # from the genial tubercle


def _mean_dir(an, group):
    X = an.mesh.nodes
    d = []
    for mu in an.muscles_named(group):
        for f in mu.fibers:
            seg = np.diff(X[f], axis=0)
            seg /= np.linalg.norm(seg, axis=1, keepdims=True)
            d.append(seg)
    d = np.concatenate(d)
    return d


def _angle_to_axis(an, group, axis):
    """Mean angle [deg] between the fiber segments of a group and an axis (sign-free)."""
    d = _mean_dir(an, group)
    c = np.abs(d @ np.asarray(axis, float))
    return np.degrees(np.arccos(np.clip(c, 0, 1))).mean()


@pytest.mark.parametrize("group,axis,max_deg", [("TRANS", (0, 1, 0), 25), ("MH", (0, 1, 0), 20),
                                                ("VERT", (0, 0, 1), 35), ("SL", (1, 0, 0), 35),
                                                ("IL", (1, 0, 0), 45), ("GH", (1, 0, 0), 15)])
def test_fiber_directions(group, axis, max_deg):
    an = builtin_tongue("medium")
    assert _angle_to_axis(an, group, axis) < max_deg


def test_fiber_topology_directions():
    an = builtin_tongue("medium")
    X = an.mesh.nodes
    # genioglossus: from the genial tubercle; GGA ends most anterior, GGP most posterior
    ends = {g: np.mean([X[f[-1]] for mu in an.muscles_named(g) for f in mu.fibers], 0) for g in ("GGA", "GGM", "GGP")}
    assert ends["GGA"][0] < ends["GGM"][0] < ends["GGP"][0]
    # HG rises from the hyoid; STY runs forward from the styloid
    for mu in an.muscles_named("HG"):
        for f in mu.fibers:
            assert X[f[-1], 2] > X[f[0], 2]
    for mu in an.muscles_named("STY"):
        for f in mu.fibers:
            assert X[f[-1], 0] < X[f[1], 0] < X[f[0], 0]
    # lateral bundles live on their side
    for mu in an.muscles:
        if mu.side:
            c = X[an.mesh.cells["hex8"][mu.cells]].mean(1)[:, 1]
            assert np.all(c < 0) if mu.side == "L" else np.all(c > 0)


def test_mirror_symmetry(tongue):
    _, an = tongue
    X = an.mesh.nodes
    from scipy.spatial import cKDTree
    Xm = X * [1, -1, 1]
    dist, mirror = cKDTree(X).query(Xm)
    assert dist.max() < 1e-12
    for mu in an.muscles:
        if mu.side != "L":
            continue
        other = an.muscles_named(mu.group + "_R")[0]
        A = sorted(tuple(sorted(mirror[c])) for c in an.mesh.cells["hex8"][mu.cells])
        B = sorted(tuple(sorted(c)) for c in an.mesh.cells["hex8"][other.cells])
        assert A == B, mu.name
        FA = sorted(tuple(mirror[f]) for f in mu.fibers)
        FB = sorted(tuple(f) for f in other.fibers)
        assert FA == FB, mu.name
        assert np.allclose(np.sort(mu.rest_lengths), np.sort(other.rest_lengths))
    sl = an.muscles_named("SL")[0]
    assert sorted(tuple(mirror[f]) for f in sl.fibers) == sorted(tuple(f) for f in sl.fibers)


def test_targets_not_penetrated_and_facing(tongue):
    _, an = tongue
    for pair in ("hard_palate", "soft_palate", "mandible"):
        s = an.surfaces[pair]
        nodes = an.contact_nodes[pair]
        assert len(nodes) > 0 and len(s.triangles) > 0
        d, _ = s.surface().signed_distance(an.mesh.nodes[nodes])
        assert d.min() > 0.0004, pair  # no initial penetration, small gap
        assert np.percentile(d, 5) < 0.003, pair
        # every tongue node near a target is on its positive side (normals toward the tongue)
        dall, _ = s.surface().signed_distance(an.mesh.nodes[an.mesh.node_sets["tongue"]])
        near = np.abs(dall) < 0.005
        assert near.sum() >= len(nodes) // 2 and np.all(dall[near] > 0), pair
    assert an.surfaces["hard_palate"].normals()[:, 2].mean() < -0.5  # points down, to the tongue


def test_springs(tongue):
    _, an = tongue
    s = an.springs
    assert len(s) == 10 and np.all(s.other_node == -1)
    assert np.all(np.isin(s.node, an.mesh.node_sets["hyoid"]))
    assert np.allclose(s.stiffness, 25.0)
    assert np.allclose(s.lengths(an.mesh.nodes), s.rest_length)
    assert len(set(s.names)) == 10


def _same(a, b, atol: float = 0.0):
    """Every array of the two anatomies equal; with ``atol`` > 0, float arrays within atol
    (absolute, in their SI units: [m] for positions, [-] for weights) and the others equal."""
    za, zb = anatomy_to_arrays(a), anatomy_to_arrays(b)
    assert za.keys() == zb.keys()
    for k in za:
        if atol > 0 and np.issubdtype(za[k].dtype, np.floating):
            assert za[k].shape == zb[k].shape, k
            np.testing.assert_allclose(za[k], zb[k], rtol=0, atol=atol, err_msg=k)
        else:
            assert np.array_equal(za[k], zb[k]), k


@pytest.mark.parametrize("res", RES)
def test_deterministic_and_the_generator_reproduces_the_file(res):
    """The generator gives the same bits twice and through the file format; the committed file
    (what every run reads) is what it generates, to 1e-12 m / 1e-12 in the weights. Not bit for
    bit across machines: NumPy picks its SIMD code for sin, cos, exp and the like by the CPU
    (AVX2, AVX-512), so a regeneration on another CPU differs in the last bits (measured on an
    AMD EPYC against the file made on the first CI machine: mandible vertices up to 6.2e-14 m,
    nodes 1.4e-17 m, fiber weights 4.4e-16). Runs read the file, so their results do not."""
    a = builtin_tongue(res)
    _same(a, builtin_tongue(res))
    _same(a, anatomy_from_arrays(anatomy_to_arrays(a)))
    f = builtin_file(res)
    if not f.is_file():
        pytest.skip(f"{f} not generated (run scripts/make_builtin_tongue.py)")
    _same(a, load_anatomy("builtin:tongue", res), atol=1e-12)


def test_load_anatomy_errors(tmp_path):
    with pytest.raises(AnatomyError, match="resolution"):
        load_anatomy("builtin:tongue", "huge")
    with pytest.raises(AnatomyError, match="does not exist"):
        load_anatomy(f"icp:{tmp_path / 'nope'}")
    with pytest.raises(AnatomyError, match="missing file"):
        load_anatomy(f"icp:{tmp_path}")
    with pytest.raises(AnatomyError, match="unknown anatomy source"):
        load_anatomy("foo:bar")
