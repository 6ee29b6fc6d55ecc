"""A rigid sphere pressed into an elastic block: force-indentation against Hertz.

F = 4/3 E* sqrt(R) d^{3/2}, E* = E / (1 - nu^2) (rigid indenter). Quarter model (symmetry planes
x = 0 and y = 0), graded hex8 mesh, static solve by Newton with ElementBlock.tangent + the contact
tangent, augmented-Lagrangian iterations (``Contact.augment``) between equilibrium solves.
"""
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.sparse as sp

elements = pytest.importorskip("tongue_fem.elements")
materials = pytest.importorskip("tongue_fem.materials")

from tongue_fem.cholesky import SupernodalCholesky  # noqa: E402
from tongue_fem.contact import Contact, ContactPair, Sphere  # noqa: E402
from tongue_fem.run_memory import RunMemory  # noqa: E402


def graded(h0, n_fine, ratio, length):
    xs = [0.0]
    h = h0
    while xs[-1] < length - 1e-12:
        xs.append(min(xs[-1] + h, length))
        if len(xs) > n_fine:
            h *= ratio
    return np.array(xs)


def grid_hex(xs, ys, zs):
    X, Y, Z = np.meshgrid(xs, ys, zs, indexing="ij")
    nodes = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    nx, ny, nz = len(xs), len(ys), len(zs)

    def nid(i, j, k):
        return (i * ny + j) * nz + k
    i, j, k = np.meshgrid(np.arange(nx - 1), np.arange(ny - 1), np.arange(nz - 1), indexing="ij")
    i, j, k = i.ravel(), j.ravel(), k.ravel()
    conn = np.stack([nid(i, j, k), nid(i + 1, j, k), nid(i + 1, j + 1, k), nid(i, j + 1, k),
                     nid(i, j, k + 1), nid(i + 1, j, k + 1), nid(i + 1, j + 1, k + 1), nid(i, j + 1, k + 1)], 1)
    return nodes, conn


def test_sphere_into_block_matches_hertz():
    from tongue_fem.mesh import Mesh
    E, nu, R = 1.0e4, 0.3, 0.01
    mat = materials.NeoHookean(shear_modulus=E / (2 * (1 + nu)), bulk_modulus=E / (3 * (1 - 2 * nu)))
    L = 0.024
    xs = graded(2e-4, 6, 1.7, L)
    zs = -graded(2e-4, 6, 1.7, L)[::-1]
    nodes, conn = grid_hex(xs, xs, zs)
    mesh = Mesh(nodes, {"hex8": conn})
    block = elements.ElementBlock(nodes, conn, "hex8", "full", mat, 1000.0)
    n = len(nodes)
    model = SimpleNamespace(mesh=mesh, blocks=[block], mass=block.lumped_mass(n))
    top = np.flatnonzero(np.isclose(nodes[:, 2], 0.0) & (nodes[:, 0] < 0.004) & (nodes[:, 1] < 0.004))
    fixed = np.zeros((n, 3), bool)
    fixed[np.isclose(nodes[:, 0], 0.0), 0] = True
    fixed[np.isclose(nodes[:, 1], 0.0), 1] = True
    fixed[np.isclose(nodes[:, 2], -L), :] = True
    free = np.flatnonzero(~fixed.ravel())
    scale = np.ones(block.n_elements)
    center = np.flatnonzero(np.all(np.isclose(nodes, 0.0), axis=1))[0]
    results = []
    for d in (0.05e-3, 0.1e-3):
        sphere = Sphere((0.0, 0.0, R - d), R)
        c = Contact([ContactPair("ball", top, sphere, fkn=1.0, ftoln=0.01 * d)], al_update="always")
        state = SimpleNamespace(t=0.0, x=nodes.copy(), v=None, memory=RunMemory.for_parts(model, [c]))
        for al_iter in range(30):
            for it in range(30):
                f = np.zeros((n, 3))
                block.add_internal_forces(state.x, scale, f)
                c.add_forces(model, state, None, f)
                rows, cols, vals = [], [], []
                c.add_tangent(model, state, None, rows, cols, vals)
                Kc = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                                   shape=(3 * n, 3 * n)).tocsr() if rows else 0
                Kt = (block.tangent(state.x, scale) + Kc).tocsr()[free][:, free]
                r = f.ravel()[free]
                du = SupernodalCholesky(Kt, ordering="nd").solve(r)  # SPD; SuperLU (COLAMD) took 3 s a solve here
                state.x.ravel()[free] += du
                if np.max(np.abs(du)) < 1e-4 * d:
                    break
            assert it < 29, "Newton did not converge"
            if c.augment(model, state, mode="always") == 0:
                break
        assert al_iter < 29
        f = np.zeros((n, 3))
        c.add_forces(model, state, None, f)
        F = -4.0 * f[top, 2].sum()  # quarter model; the block is pushed down
        pen = c.summary(state.memory)["ball"]["final_penetration_m"]
        assert pen <= 0.01 * d
        results.append((d, F, -(state.x[center, 2] - nodes[center, 2])))
    Es = E / (1 - nu ** 2)
    for d, F, dc in results:
        F_hertz = 4.0 / 3.0 * Es * np.sqrt(R) * d ** 1.5
        assert F == pytest.approx(F_hertz, rel=0.10), (d, F, F_hertz)
        assert dc == pytest.approx(d, rel=0.02)   # the surface follows the sphere (penetration <= 1 %)
    # exponent 3/2 from the two indentations
    expo = np.log(results[1][1] / results[0][1]) / np.log(results[1][0] / results[0][0])
    assert expo == pytest.approx(1.5, abs=0.1)
