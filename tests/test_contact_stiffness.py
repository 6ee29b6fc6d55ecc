"""Element-based penalty stiffness (ANSYS FKN logic), activation scaling, stable-step bound."""
from types import SimpleNamespace

import numpy as np
import pytest

from tongue_fem.contact import Contact, ContactPair, Plane
from tongue_fem.mesh.generators import box_mesh
from tongue_fem.run_memory import RunMemory
from tongue_fem.stable_step import max_frequency


def fake_model(h=0.002, n=4, E=3000.0):
    mesh = box_mesh(size=(n * h,) * 3, divisions=(n, n, n))
    conn = mesh.cells["hex8"]
    ne = len(conn)
    block = SimpleNamespace(conn=conn, offset=0, n_elements=ne, material=SimpleNamespace(young_modulus_small_strain=E),
                            volume0=np.full(ne, h ** 3), char_length=np.full(ne, h))
    mass = np.zeros(mesh.n_nodes)
    np.add.at(mass, conn.ravel(), 1000.0 * h ** 3 / 8)
    return SimpleNamespace(mesh=mesh, blocks=[block], mass=mass), mesh


def test_fkn_times_E_h_on_a_cube_grid():
    h, E = 0.002, 3000.0
    model, mesh = fake_model(h, E=E)
    top = mesh.node_sets["z_max"]
    c = Contact([ContactPair("lid", top, Plane((0, 0, 1.0), (0, 0, -1)), fkn=0.1)])
    k = c.stiffness(model)["lid"]
    X = mesh.nodes[top]
    L = 4 * h
    on_x = np.isclose(X[:, 0], 0) | np.isclose(X[:, 0], L)
    on_y = np.isclose(X[:, 1], 0) | np.isclose(X[:, 1], L)
    inner = ~on_x & ~on_y
    corner = on_x & on_y
    edge = on_x ^ on_y
    # interior node: A = h^2, mean E / h = E / h -> FKN E h; edges half, corners a quarter
    assert np.allclose(k[inner], 0.1 * E * h)
    assert np.allclose(k[edge], 0.1 * E * h / 2)
    assert np.allclose(k[corner], 0.1 * E * h / 4)
    # activation stiffening scales the underlying modulus
    ctrl = SimpleNamespace(element_scale=np.full(model.blocks[0].n_elements, 3.0))
    assert np.allclose(c.stiffness(model, ctrl)["lid"], 3 * k)
    # stable-step bound sqrt(k / m)
    om = c.max_frequency(model, None)
    assert om == pytest.approx(np.sqrt(np.max(k / model.mass[top])))
    # override
    c2 = Contact([ContactPair("lid", top, Plane((0, 0, 1.0), (0, 0, -1)), stiffness=7.0)])
    assert np.all(c2.stiffness(model)["lid"] == 7.0)


def test_missing_blocks_or_orphan_node_raise():
    c = Contact([ContactPair("p", [0, 1], Plane((0, 0, 0), (0, 0, 1)))])
    with pytest.raises(ValueError, match="stiffness"):
        c.stiffness(SimpleNamespace(blocks=[], mass=np.ones(2)))
    model, mesh = fake_model()
    c = Contact([ContactPair("p", [mesh.n_nodes + 3], Plane((0, 0, 0), (0, 0, 1)))])
    with pytest.raises(ValueError, match="belongs to no element"):
        c.stiffness(model)
    with pytest.raises(ValueError, match="repeat"):
        ContactPair("p", [1, 1], Plane((0, 0, 0), (0, 0, 1)))


def test_with_real_element_block_and_model():
    eb = pytest.importorskip("tongue_fem.elements")
    mats = pytest.importorskip("tongue_fem.materials")
    from tongue_fem.model import Model
    h = 0.002
    mesh = box_mesh(size=(4 * h,) * 3, divisions=(4, 4, 4))
    mat = mats.NeoHookean(shear_modulus=1000.0, bulk_modulus=10000.0)
    block = eb.ElementBlock(mesh.nodes, mesh.cells["hex8"], "hex8", None, mat, 1000.0)
    mass = block.lumped_mass(mesh.n_nodes)
    top = mesh.node_sets["z_max"]
    c = Contact([ContactPair("lid", top, Plane((0, 0, 4 * h), (0, 0, -1)), fkn=0.1)])
    model = Model(mesh, [block], mass, np.zeros(mesh.n_nodes, bool), components=[c])
    E = mat.young_modulus_small_strain
    k = c.stiffness(model)["lid"]
    assert np.max(k) == pytest.approx(0.1 * E * h, rel=1e-6)
    om, src, _ = max_frequency(model, model.passive_control())
    assert om > c.max_frequency(model, model.passive_control()) > 0
    # protocol: forces push penetrating nodes out of the plane
    st = model.initial_state()
    st.x[top, 2] += 1e-4
    f = np.zeros_like(st.x)
    c.add_forces(model, st, model.passive_control(), f)
    assert np.allclose(f[top, 2], -k * 1e-4)
    assert c.stored_energy(model, st) == pytest.approx(np.sum(0.5 * k * 1e-8))
    assert not c.conservative and c.potential_energy(model, st) == 0.0


def test_palate_pair_from_surface_data_pushes_out_and_reports():
    from tongue_fem.contact.targets import TriangleSurface
    h = 0.002
    model, mesh = fake_model(h)
    top = mesh.node_sets["z_max"]
    zt = mesh.nodes[:, 2].max()
    V = np.array([[-0.01, -0.01, zt + 1e-3], [0.02, -0.01, zt + 1e-3], [0.02, 0.02, zt + 1e-3], [-0.01, 0.02, zt + 1e-3]])
    up = np.array([[0, 1, 2], [0, 2, 3]])  # normal +z: the block below is on the forbidden side
    palate = TriangleSurface(V, up, "hard_palate").flipped()
    mandible = TriangleSurface(V - [0, 0, 0.012], up[:, ::-1], "mandible")
    c = Contact([ContactPair("hard_palate", top, palate, fkn=0.1, ftoln=2e-4),
                 ContactPair("mandible", mesh.node_sets["z_min"], mandible, fkn=0.1, ftoln=3e-4)])
    assert [p.name for p in c.pairs] == ["hard_palate", "mandible"]
    # flipped: the block's top nodes are on the allowed side (gap +1 mm)
    assert np.allclose(c.pairs[0].target.gap(mesh.nodes[top])[0], 1e-3)
    # the mandible plane is 12 mm below z_min: out of reach (gap +inf) but on the allowed side
    q = c.pairs[1].target.query(mesh.nodes[mesh.node_sets["z_min"]], method="brute", radius=np.inf)
    assert np.all(q.gap > 0)
    f = np.zeros_like(mesh.nodes)
    state = SimpleNamespace(t=0.0, x=mesh.nodes.copy(), v=np.zeros_like(mesh.nodes), memory=RunMemory.for_parts(model, [c]))
    state.x[top, 2] += 1.5e-3  # push the top through the palate by 0.5 mm
    c.add_forces(model, state, None, f)
    assert np.all(f[top, 2] < 0)
    c.after_step(model, state)
    s = c.summary(state.memory)
    assert s["hard_palate"]["n_faces"] == 2 and s["hard_palate"]["max_penetration_m"] == pytest.approx(5e-4)
    hist = c.history(state.memory)
    assert hist["contact_force_hard_palate"] == pytest.approx(-f[top, 2].sum()) and hist["contact_force_mandible"] == 0


def test_penalty_kernel_has_the_bits_of_the_numpy_expression():
    """contact._kernels._penalty against fkn * area * (bincount(rows, e_over_h * scale[cells]) / count)."""
    model, mesh = fake_model()
    top = mesh.node_sets["z_max"]
    c = Contact([ContactPair("lid", top, Plane((0, 0, 1.0), (0, 0, -1)), fkn=0.1)])
    c.stiffness(model)
    d = c.penalty._stiff_data[0]
    ne = model.blocks[0].n_elements
    rng = np.random.default_rng(2)
    for scale in (None, rng.uniform(1.0, 17.0, ne), np.zeros(0)):
        ctrl = None if scale is None else SimpleNamespace(element_scale=scale)
        w = d["e_over_h"] if scale is None or not len(scale) else d["e_over_h"] * scale[d["cells"]]
        ref = 0.1 * d["area"] * (np.bincount(d["rows"], w, minlength=len(top)) / d["count"])
        np.testing.assert_array_equal(c.stiffness(model, ctrl)["lid"], ref)


def test_penalty_with_too_few_cells_in_the_control_names_the_pair():
    model, mesh = fake_model()
    c = Contact([ContactPair("lid", mesh.node_sets["z_max"], Plane((0, 0, 1.0), (0, 0, -1)))])
    with pytest.raises(IndexError, match="'lid'.*element_scale has 3 cells"):
        c.stiffness(model, SimpleNamespace(element_scale=np.ones(3)))


def test_query_cache_compares_positions_without_the_gather():
    from tongue_fem.contact import _kernels as CK

    rng = np.random.default_rng(0)
    x = rng.standard_normal((20, 3))
    nodes = np.array([3, 7, 11, 19], np.int64)
    xs = x[nodes].copy()
    assert CK._rows_equal(x, nodes, xs)
    xs[2, 1] = np.nextafter(xs[2, 1], np.inf)  # one ulp counts
    assert not CK._rows_equal(x, nodes, xs)
    xs = x[nodes].copy()
    x[7, 0] = np.nan  # NaN is unequal, as in np.array_equal
    xs[1, 0] = np.nan
    assert not CK._rows_equal(x, nodes, xs)
    x[7, 0], xs[1, 0] = -0.0, 0.0  # -0.0 == 0.0, as in np.array_equal
    assert CK._rows_equal(x, nodes, xs) == np.array_equal(x[nodes], xs)
