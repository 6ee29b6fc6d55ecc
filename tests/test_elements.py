"""Element blocks vs independent plain-NumPy references, finite differences, patch tests, the
uniaxial closed form, mass, stability bound data and input checks."""
import re

import numpy as np
import pytest
from scipy.optimize import brentq

from tongue_fem.elements import ElementBlock
from tongue_fem.materials import Yeoh
from tongue_fem.mesh.generators import box_mesh

CASES = [("hex8", "full"), ("hex8", "fbar"), ("hex8", "reduced"), ("tet4", "standard"), ("tet4", "anp")]
IDS = [f"{c}-{f}" for c, f in CASES]
MAT = Yeoh(1037.0, 486.0, 30.0, bulk_modulus=20 * 1037.0, c01=120.0)
SIZE = (0.02, 0.016, 0.018)


# ============================================================== NumPy reference implementation
SIGNS = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
                  [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], float)


def np_det(F):
    return (F[..., 0, 0] * (F[..., 1, 1] * F[..., 2, 2] - F[..., 1, 2] * F[..., 2, 1])
            - F[..., 0, 1] * (F[..., 1, 0] * F[..., 2, 2] - F[..., 1, 2] * F[..., 2, 0])
            + F[..., 0, 2] * (F[..., 1, 0] * F[..., 2, 1] - F[..., 1, 1] * F[..., 2, 0]))


def np_cof(F):
    """J F^{-T} from cross products of the columns (complex-safe)."""
    c0, c1, c2 = F[..., :, 0], F[..., :, 1], F[..., :, 2]
    return np.stack([np.cross(c1, c2), np.cross(c2, c0), np.cross(c0, c1)], axis=-1)


def np_yeoh(F, mat, vol=True):
    """W (..), P (..,3,3) straight from the invariants, complex-safe."""
    c10, c01, c20, c30 = mat.c10, mat.c01, mat.c20, mat.c30
    K = mat.bulk_modulus if vol else 0.0
    J = np_det(F)
    FiT = np_cof(F) / J[..., None, None]
    C = np.einsum("...ki,...kj->...ij", F, F)
    I1 = np.einsum("...ii->...", C)
    I2 = 0.5 * (I1 ** 2 - np.einsum("...ij,...ji->...", C, C))
    a = J ** (-2.0 / 3.0)
    I1b, I2b = a * I1, a * a * I2
    e = I1b - 3
    W = c10 * e + c01 * (I2b - 3) + c20 * e ** 2 + c30 * e ** 3 + 0.5 * K * (J - 1) ** 2
    W1 = c10 + 2 * c20 * e + 3 * c30 * e ** 2
    dI1b = a[..., None, None] * (2 * F - (2.0 / 3.0) * I1[..., None, None] * FiT)
    dI2 = 2 * (I1[..., None, None] * F - np.einsum("...ik,...kl,...lj->...ij", F, np.swapaxes(F, -1, -2), F))
    dI2b = (a * a)[..., None, None] * (dI2 - (4.0 / 3.0) * I2[..., None, None] * FiT)
    P = W1[..., None, None] * dI1b + c01 * dI2b + (K * (J - 1) * J)[..., None, None] * FiT
    return W, P


def np_gradients(X, conn, ct):
    """dN/dX (ne, nq, k, 3), w0 (ne, nq), shape values N (nq, k)."""
    Xe = X[conn]
    if ct == "hex8":
        gp = SIGNS / np.sqrt(3.0)
        f = 1 + SIGNS[None] * gp[:, None, :]
        N = f.prod(-1) / 8
        dxi = np.stack([SIGNS[None, :, 0] * f[..., 1] * f[..., 2], SIGNS[None, :, 1] * f[..., 0] * f[..., 2],
                        SIGNS[None, :, 2] * f[..., 0] * f[..., 1]], -1) / 8
        wq = np.ones(8)
    else:
        dxi = np.array([[[-1.0, -1, -1], [1, 0, 0], [0, 1, 0], [0, 0, 1]]])
        N = np.full((1, 4), 0.25)
        wq = np.array([1 / 6])
    Jm = np.einsum("eai,qaj->eqij", Xe, dxi)
    dN = np.einsum("qaj,eqji->eqai", dxi, np.linalg.inv(Jm))
    return dN, np.linalg.det(Jm) * wq, N


class Ref:
    """Literal definitions of every formulation's discrete energy and its analytic gradient."""

    def __init__(self, X, conn, ct, fm, mat, hourglass=0.1):
        self.X, self.conn, self.ct, self.fm, self.mat = X, conn, ct, fm, mat
        self.dN, self.w0, self.N = np_gradients(X, conn, ct)
        self.V0 = self.w0.sum(1)
        if fm == "reduced":
            self.b = np.einsum("eq,eqai->eai", self.w0, self.dN) / self.V0[:, None, None]
            G = np.stack([SIGNS[:, 0] * SIGNS[:, 1], SIGNS[:, 1] * SIGNS[:, 2], SIGNS[:, 2] * SIGNS[:, 0],
                          SIGNS.prod(1)], 1)  # (8, 4)
            Xe = X[conn]
            self.gam = G[None] - np.einsum("eai,ej,ejc->eac", self.b, np.ones((len(conn), 1)), np.zeros((len(conn), 1, 4)))
            self.gam = G[None] - np.einsum("eai,eci->eac", self.b, np.einsum("ac,eai->eci", G, Xe))
            self.khg = hourglass * mat.shear_modulus * self.V0 * (self.b ** 2).sum((1, 2)) / 8
        if fm == "anp":
            self.Vn = np.zeros(len(X))
            np.add.at(self.Vn, conn.ravel(), np.repeat(self.V0 / 4, 4))

    def F(self, x):
        return np.einsum("eai,eqaj->eqij", x[self.conn], self.dN)

    def energy(self, x, s):
        mat, fm = self.mat, self.fm
        if fm in ("full", "standard"):
            W, _ = np_yeoh(self.F(x), mat)
            return (s[:, None] * self.w0 * W).sum()
        if fm == "fbar":
            F = self.F(x)
            J = np_det(F)
            Jbar = (self.w0 * J).sum(1) / self.V0
            Fb = ((Jbar[:, None] / J) ** (1.0 / 3.0))[..., None, None] * F  # F_bar = (Jbar/J)^{1/3} F
            W, _ = np_yeoh(Fb, mat)
            return (s[:, None] * self.w0 * W).sum()
        if fm == "reduced":
            xe = x[self.conn]
            F = np.einsum("eai,eaj->eij", xe, self.b)
            W, _ = np_yeoh(F, mat)
            q = np.einsum("eai,eac->eci", xe, self.gam)
            return (s * (self.V0 * W + 0.5 * self.khg * (q ** 2).sum((1, 2)))).sum()
        if fm == "anp":
            F = self.F(x)[:, 0]
            Wi, _ = np_yeoh(F, mat, vol=False)
            vn = np.zeros(len(x), dtype=F.dtype)
            np.add.at(vn, self.conn.ravel(), np.repeat(self.V0 * np_det(F) / 4, 4))
            mn = np.zeros(len(x))
            np.add.at(mn, self.conn.ravel(), np.repeat(s * self.V0 / 4, 4))
            used = self.Vn > 0
            Jn = vn[used] / self.Vn[used]
            return (s * self.V0 * Wi).sum() + (mn[used] * 0.5 * mat.bulk_modulus * (Jn - 1) ** 2).sum()
        raise ValueError(fm)

    def forces(self, x, s):
        """-dW/dx, (n, 3), complex-safe."""
        mat, fm = self.mat, self.fm
        f = np.zeros(x.shape, dtype=x.dtype)
        nd = self.conn.ravel()
        if fm in ("full", "standard"):
            _, P = np_yeoh(self.F(x), mat)
            fe = -np.einsum("e,eq,eqij,eqaj->eai", s, self.w0, P, self.dN)
        elif fm == "fbar":
            F = self.F(x)
            _, P = np_yeoh(F, mat, vol=False)
            J = np_det(F)
            Jbar = (self.w0 * J).sum(1) / self.V0
            dv = np.einsum("eq,eqij,eqaj->eai", self.w0, np_cof(F), self.dN)
            fe = -np.einsum("e,eq,eqij,eqaj->eai", s, self.w0, P, self.dN) \
                - (s * mat.bulk_modulus * (Jbar - 1))[:, None, None] * dv
        elif fm == "reduced":
            xe = x[self.conn]
            F = np.einsum("eai,eaj->eij", xe, self.b)
            _, P = np_yeoh(F, mat)
            q = np.einsum("eai,eac->eci", xe, self.gam)
            fe = -(s * self.V0)[:, None, None] * np.einsum("eij,eaj->eai", P, self.b) \
                - (s * self.khg)[:, None, None] * np.einsum("eci,eac->eai", q, self.gam)
        else:
            F = self.F(x)[:, 0]
            _, P = np_yeoh(F, mat, vol=False)
            dN = self.dN[:, 0]
            vn = np.zeros(len(x), dtype=F.dtype)
            np.add.at(vn, nd, np.repeat(self.V0 * np_det(F) / 4, 4))
            mn = np.zeros(len(x))
            np.add.at(mn, nd, np.repeat(s * self.V0 / 4, 4))
            pn = np.zeros(len(x), dtype=F.dtype)
            u = self.Vn > 0
            pn[u] = mn[u] * mat.bulk_modulus * (vn[u] / self.Vn[u] - 1) / self.Vn[u]
            pbar = pn[self.conn].mean(1)
            fe = -np.einsum("e,eij,eaj->eai", s * self.V0, P, dN) \
                - np.einsum("e,eij,eaj->eai", pbar * self.V0, np_cof(F), dN)
        np.add.at(f, nd, fe.reshape(-1, 3))
        return f


def cs_gradient(fun, x, h=1e-30):
    """Complex-step gradient of a scalar function of x (n, 3)."""
    g = np.zeros(x.shape)
    for i in range(x.shape[0]):
        for k in range(3):
            xc = x.astype(complex)
            xc[i, k] += 1j * h
            g[i, k] = fun(xc).imag / h
    return g


def cs_jacobian(fun, x, h=1e-30):
    """Complex-step Jacobian (3n, 3n) of a vector function (n, 3) -> (n, 3)."""
    n = x.size
    Jac = np.zeros((n, n))
    for c in range(n):
        xc = x.astype(complex).ravel()
        xc[c] += 1j * h
        Jac[:, c] = fun(xc.reshape(x.shape)).imag.ravel() / h
    return Jac


# ============================================================== fixtures
def setup(ct, fm, divisions=(2, 2, 2), seed=0, amp=0.15, mat=MAT, hourglass=0.1):
    mesh = box_mesh(SIZE, divisions, ct, distortion=0.3, seed=seed)
    X = mesh.nodes
    conn = mesh.cells[ct]
    blk = ElementBlock(X, conn, ct, fm, mat, 1000.0, hourglass=hourglass)
    rng = np.random.default_rng(seed + 10)
    A = np.eye(3) + amp * rng.uniform(-1, 1, (3, 3))
    x = X @ A.T + 0.002 * rng.uniform(-1, 1, X.shape) + 0.003
    s = 1.0 + 9.0 * rng.random(blk.n_elements)  # heterogeneous activation stiffening
    return mesh, blk, Ref(X, conn, ct, fm, mat, hourglass), x, s


def rel(a, b):
    return np.abs(np.asarray(a) - np.asarray(b)).max() / np.abs(np.asarray(b)).max()


# ============================================================== kernels vs NumPy reference
@pytest.mark.parametrize("ct,fm", CASES, ids=IDS)
def test_energy_and_forces_match_reference(ct, fm):
    _, blk, ref, x, s = setup(ct, fm)
    f = np.zeros_like(x)
    W = blk.add_internal_forces(x, s, f)
    assert W == pytest.approx(ref.energy(x, s), rel=1e-12)
    assert rel(f, ref.forces(x, s)) <= 1e-12
    # the reference forces are the gradient of the literal discrete energy (complex step)
    assert rel(ref.forces(x, s), -cs_gradient(lambda z: ref.energy(z, s), x)) <= 1e-12
    # add_internal_forces ADDS
    f2 = np.ones_like(x)
    blk.add_internal_forces(x, s, f2)
    assert rel(f2 - 1.0, f) <= 1e-14


@pytest.mark.parametrize("ct,fm", CASES, ids=IDS)
def test_tangent_matches_reference(ct, fm):
    _, blk, ref, x, s = setup(ct, fm, seed=1)
    Kt = blk.tangent(x, s).toarray()
    Kref = -cs_jacobian(lambda z: ref.forces(z, s), x)
    assert rel(Kt, Kref) <= 1e-12


# ============================================================== finite differences
def fd_forces(blk, x, s, h):
    g = np.zeros_like(x)
    for i in range(x.shape[0]):
        for k in range(3):
            xp, xm = x.copy(), x.copy()
            xp[i, k] += h
            xm[i, k] -= h
            g[i, k] = -(blk.strain_energy(xp, s) - blk.strain_energy(xm, s)) / (2 * h)
    return g


@pytest.mark.parametrize("ct,fm", CASES, ids=IDS)
@pytest.mark.parametrize("state", ["reference", "deformed"])
def test_tangent_vs_finite_differences(ct, fm, state):
    _, blk, _, x, s = setup(ct, fm, seed=2)
    if state == "reference":
        x, s = blk.X.copy(), np.ones(blk.n_elements)
    Kt = blk.tangent(x, s).toarray()
    h = 1e-8
    Kfd = np.zeros_like(Kt)
    for c in range(x.size):
        xp, xm = x.ravel().copy(), x.ravel().copy()
        xp[c] += h
        xm[c] -= h
        Kfd[:, c] = -(blk.internal_forces(xp.reshape(x.shape), s)[0]
                      - blk.internal_forces(xm.reshape(x.shape), s)[0]).ravel() / (2 * h)
    assert rel(Kt, Kfd) <= 1e-6
    assert rel(Kt, Kt.T) <= 1e-13


@pytest.mark.parametrize("ct,fm", CASES, ids=IDS)
def test_forces_are_energy_gradient(ct, fm):
    _, blk, _, x, s = setup(ct, fm, seed=3)
    f, _ = blk.internal_forces(x, s)
    assert rel(f, fd_forces(blk, x, s, 1e-8)) <= 1e-6


@pytest.mark.parametrize("ct,fm", CASES, ids=IDS)
def test_rigid_motion_is_force_free(ct, fm):
    _, blk, _, _, s = setup(ct, fm)
    th = 0.7
    R = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1]])
    f, W = blk.internal_forces(blk.X @ R.T + 0.01, s)
    assert abs(W) < 1e-15 and np.abs(f).max() < 1e-12


# ============================================================== patch test
def boundary_faces(X, conn, ct):
    from tongue_fem.mesh.mesh import HEX8_FACES, TET4_FACES
    faces = (HEX8_FACES if ct == "hex8" else TET4_FACES)
    allf = conn[:, faces].reshape(-1, faces.shape[1])
    key = np.sort(allf, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return allf[cnt[inv.ravel()] == 1]


@pytest.mark.parametrize("ct,fm", CASES, ids=IDS)
def test_patch_homogeneous_deformation(ct, fm):
    mesh = box_mesh(SIZE, (3, 3, 3), ct, distortion=0.3, seed=5)
    X, conn = mesh.nodes, mesh.cells[ct]
    blk = ElementBlock(X, conn, ct, fm, MAT, 1000.0)
    Fh = np.array([[1.2, 0.1, -0.05], [0.02, 0.9, 0.1], [0.05, -0.1, 1.05]])
    x = X @ Fh.T + np.array([0.01, -0.02, 0.003])
    s = np.full(blk.n_elements, 3.0)  # uniform scale: the patch test needs a homogeneous material
    f, _ = blk.internal_forces(x, s)
    _, P = np_yeoh(Fh[None], MAT)
    P = 3.0 * P[0]
    # external nodal forces of the traction P N on the (flat, undistorted) boundary faces
    ext = np.zeros_like(X)
    for fc in boundary_faces(X, conn, ct):
        p = X[fc]
        NA = 0.5 * np.cross(p[2] - p[0], p[3] - p[1]) if len(fc) == 4 else 0.5 * np.cross(p[1] - p[0], p[2] - p[0])
        ext[fc] += (P @ NA) / len(fc)
    bnd = np.zeros(len(X), bool)
    bnd[np.unique(boundary_faces(X, conn, ct))] = True
    scale = np.abs(ext).max()
    assert np.abs(f[~bnd]).max() <= 1e-10 * scale
    assert np.abs(f[bnd] + ext[bnd]).max() <= 1e-10 * scale
    np.testing.assert_allclose(blk.jacobians(x), np.linalg.det(Fh), rtol=1e-12)


# ============================================================== uniaxial, single element
@pytest.mark.parametrize("ct,fm", CASES, ids=IDS)
def test_uniaxial_single_element(ct, fm):
    c10, c20 = 1037.0, 486.0
    mat = Yeoh(c10, c20, bulk_modulus=1e4 * c10)
    mesh = box_mesh((1.0, 1.0, 1.0), (1, 1, 1), ct)
    blk = ElementBlock(mesh.nodes, mesh.cells[ct], ct, fm, mat, 1000.0)
    X = mesh.nodes
    ymax, xmax = mesh.node_sets["y_max"], mesh.node_sets["x_max"]
    for lam in np.linspace(0.7, 2.0, 6):
        def lateral(m):
            f, _ = blk.internal_forces(X * np.array([lam, m, m]))
            return f[ymax, 1].sum()
        m = brentq(lateral, 0.5, 1.5, xtol=1e-14)
        f, _ = blk.internal_forces(X * np.array([lam, m, m]))
        P = -f[xmax, 0].sum() / 1.0  # nominal stress = axial force / reference area (1 m^2)
        I1 = lam ** 2 + 2 / lam
        assert P == pytest.approx(2 * (lam - lam ** -2) * (c10 + 2 * c20 * (I1 - 3)), rel=1e-2)


# ============================================================== mass, lengths, frequency, jacobians
@pytest.mark.parametrize("ct", ["hex8", "tet4"])
def test_lumped_mass(ct):
    mesh = box_mesh((0.02, 0.01, 0.03), (2, 1, 3), ct)
    A = np.array([[1.0, 0.3, 0.1], [0.0, 1.1, 0.2], [0.0, 0.0, 0.9]])  # parallelepipeds
    X = mesh.nodes @ A.T
    blk = ElementBlock(X, mesh.cells[ct], ct, None, MAT, 1100.0)
    V = 0.02 * 0.01 * 0.03 * np.linalg.det(A)
    k = 8 if ct == "hex8" else 4
    ref = np.zeros(len(X))
    np.add.at(ref, blk.conn.ravel(), np.repeat(1100.0 * blk.volume0 / k, k))
    np.testing.assert_allclose(blk.lumped_mass(len(X)), ref, rtol=1e-12)
    assert blk.lumped_mass(len(X)).sum() == pytest.approx(1100.0 * V, rel=1e-12)
    blk.density_scale = np.linspace(1, 3, blk.n_elements)
    ref2 = np.zeros(len(X))
    np.add.at(ref2, blk.conn.ravel(), np.repeat(1100.0 * blk.density_scale * blk.volume0 / k, k))
    np.testing.assert_allclose(blk.lumped_mass(len(X)), ref2, rtol=1e-12)
    # distorted hex: consistent-mass row sum, total mass exact
    mesh = box_mesh((0.02, 0.01, 0.03), (2, 2, 2), ct, distortion=0.3)
    blk = ElementBlock(mesh.nodes, mesh.cells[ct], ct, None, MAT, 1100.0)
    assert blk.lumped_mass(mesh.n_nodes).sum() == pytest.approx(1100.0 * 0.02 * 0.01 * 0.03, rel=1e-12)
    if ct == "hex8":
        dN, w0, N = np_gradients(mesh.nodes, mesh.cells[ct], ct)
        ref3 = np.zeros(mesh.n_nodes)
        np.add.at(ref3, blk.conn.ravel(), 1100.0 * np.einsum("eq,qa->ea", w0, N).ravel())
        np.testing.assert_allclose(blk.lumped_mass(mesh.n_nodes), ref3, rtol=1e-12)


@pytest.mark.parametrize("ct,fm", CASES, ids=IDS)
def test_char_length_and_wave_frequency(ct, fm):
    h = 0.004
    mesh = box_mesh((2 * h, 2 * h, 2 * h), (2, 2, 2), ct)
    blk = ElementBlock(mesh.nodes, mesh.cells[ct], ct, fm, MAT, 1000.0)
    if ct == "hex8":
        np.testing.assert_allclose(blk.char_length, h, rtol=1e-12)
    else:
        p = mesh.nodes[blk.conn]
        V = np.abs(np.einsum("ei,ei->e", p[:, 1] - p[:, 0], np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]))) / 6
        faces = [(0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)]
        Amax = np.max([np.linalg.norm(np.cross(p[:, b] - p[:, a], p[:, c] - p[:, a]), axis=1) / 2
                       for a, b, c in faces], axis=0)
        np.testing.assert_allclose(blk.char_length, 3 * V / Amax, rtol=1e-12)
    s = np.linspace(1, 10, blk.n_elements)
    ds = np.linspace(1, 4, blk.n_elements)
    mu, K = 2 * (MAT.c10 + MAT.c01), MAT.bulk_modulus
    np.testing.assert_allclose(blk.wave_frequency(s, ds), 2 * np.sqrt(s * (K + 4 * mu / 3) / (1000.0 * ds))
                               / blk.char_length, rtol=1e-12)


@pytest.mark.parametrize("ct,fm", CASES, ids=IDS)
def test_jacobians_detect_inversion(ct, fm):
    _, blk, ref, x, s = setup(ct, fm)
    J = blk.jacobians(x)
    np.testing.assert_allclose(J, np_det(ref.F(x)).min(1) if ct == "hex8" else np_det(ref.F(x))[:, 0], rtol=1e-12)
    x2 = blk.X.copy()
    x2[blk.conn[3, 0]] = x2[blk.conn[3]].mean(0) + 3 * (x2[blk.conn[3, 1]] - x2[blk.conn[3, 0]])
    assert blk.jacobians(x2)[3] < 0


# ============================================================== input checks
def test_bad_reference_element_raises_with_index():
    mesh = box_mesh(SIZE, (3, 3, 3), "hex8")
    conn = mesh.cells["hex8"].copy()
    conn[17] = conn[17][[4, 5, 6, 7, 0, 1, 2, 3]]  # mirrored: inverted
    with pytest.raises(ValueError, match=r"hex8 element 17 has non-positive reference Jacobian at Gauss point \d"):
        ElementBlock(mesh.nodes, conn, "hex8", "fbar", MAT, 1000.0)
    # only one corner pushed through: a specific Gauss point is named
    X = mesh.nodes.copy()
    conn = mesh.cells["hex8"]
    c = conn[13]
    X[c[6]] = X[c[0]] + 0.05 * (X[c[6]] - X[c[0]])
    with pytest.raises(ValueError, match=r"hex8 element 1[0-9]+ has non-positive reference Jacobian at Gauss point"):
        ElementBlock(X, conn, "hex8", "reduced", MAT, 1000.0)
    tm = box_mesh(SIZE, (2, 2, 2), "tet4")
    tc = tm.cells["tet4"].copy()
    tc[5] = tc[5][[0, 2, 1, 3]]
    with pytest.raises(ValueError, match=r"tet4 element 5 has non-positive reference Jacobian at Gauss point 0"):
        ElementBlock(tm.nodes, tc, "tet4", "anp", MAT, 1000.0)


def test_bad_arguments():
    mesh = box_mesh(SIZE, (1, 1, 1), "hex8")
    with pytest.raises(ValueError, match="formulation"):
        ElementBlock(mesh.nodes, mesh.cells["hex8"], "hex8", "anp", MAT, 1000.0)
    with pytest.raises(ValueError, match="cell type"):
        ElementBlock(mesh.nodes, mesh.cells["hex8"], "wedge6", "full", MAT, 1000.0)
    with pytest.raises(ValueError, match="density"):
        ElementBlock(mesh.nodes, mesh.cells["hex8"], "hex8", "full", MAT, 0.0)
    blk = ElementBlock(mesh.nodes, mesh.cells["hex8"], "hex8", None, MAT, 1000.0)
    assert blk.formulation == "fbar"
    with pytest.raises(ValueError, match="scale"):
        blk.add_internal_forces(mesh.nodes, np.ones(3), np.zeros_like(mesh.nodes))


def test_tangent_pattern_is_fixed_and_anp_couples_stars():
    mesh, blk, _, x, s = setup("tet4", "anp")
    K1 = blk.tangent(x, s)
    K2 = blk.tangent(x * 1.01, s)
    np.testing.assert_array_equal(K1.indices, K2.indices)
    np.testing.assert_array_equal(K1.indptr, K2.indptr)
    K1.check_format(full_check=True)
    ref = K1.toarray()
    K2.data[:] = 0.0
    K2.eliminate_zeros()  # editing a returned matrix must not touch the stored pattern
    assert K1.has_sorted_indices and K1.nnz == blk.tangent(x, s).nnz
    # node 0's row reaches nodes that share no element with it (two-ring coupling of ANP)
    std = ElementBlock(mesh.nodes, mesh.cells["tet4"], "tet4", "standard", MAT, 1000.0).tangent(x, s)
    assert K1.nnz > std.nnz
    np.testing.assert_array_equal(blk.tangent(x, s).toarray(), ref)  # deterministic


def test_hourglass_stiffness_formula():
    mesh = box_mesh((0.01, 0.01, 0.01), (1, 1, 1), "hex8")
    blk = ElementBlock(mesh.nodes, mesh.cells["hex8"], "hex8", "reduced", MAT, 1000.0, hourglass=0.2)
    L = 0.01
    # cube: b_a = +-1/(4L) per component, sum |b|^2 = 3/(2 L^2); khg = h mu V0 sum|b|^2 / 8
    assert blk.khg[0] == pytest.approx(0.2 * MAT.shear_modulus * L ** 3 * 1.5 / L ** 2 / 8, rel=1e-12)
    # an hourglass mode u = d Gamma_1 e_x stores W = khg / 2 |q|^2, q = 8 d (uniform-gradient part is zero)
    d = 1e-5
    G1 = SIGNS[:, 0] * SIGNS[:, 1]
    x = mesh.nodes.copy()
    x[blk.conn[0], 0] += d * G1
    assert blk.strain_energy(x) == pytest.approx(0.5 * blk.khg[0] * (8 * d) ** 2, rel=1e-9)


@pytest.mark.parametrize("ct,fm", CASES, ids=IDS)
def test_energy_conserved_in_free_vibration(ct, fm):
    """Leapfrog on a free, distorted, pre-strained block: total energy bounded (no hourglass drift)."""
    mesh = box_mesh(SIZE, (2, 2, 2), ct, distortion=0.3, seed=7)
    blk = ElementBlock(mesh.nodes, mesh.cells[ct], ct, fm, MAT, 1000.0)
    m = blk.lumped_mass(mesh.n_nodes)[:, None]
    rng = np.random.default_rng(3)
    x = mesh.nodes + 5e-4 * rng.uniform(-1, 1, mesh.nodes.shape)
    s = 1.0 + rng.random(blk.n_elements)
    dt = 0.1 * 2.0 / blk.wave_frequency(s).max()
    f, W = blk.internal_forces(x, s)
    v = np.zeros_like(x) + 0.5 * dt * f / m
    E0 = W
    energies = []
    for _ in range(1500):
        x = x + dt * v
        f, W = blk.internal_forces(x, s)
        v_half_new = v + dt * f / m
        vm = 0.5 * (v + v_half_new)  # velocity at the full step
        energies.append(W + 0.5 * (m * vm ** 2).sum())
        v = v_half_new
    energies = np.array(energies)
    assert np.abs(energies - E0).max() <= 1.5e-2 * E0  # O((omega dt)^2 / 8) ~ 0.5 %


@pytest.mark.parametrize("fm", ["fbar", "full", "reduced"])
def test_min_jacobians_in_lanes_have_the_bits_of_the_point_by_point_kernel(fm):
    from tongue_fem.elements import _kernels as K

    mesh = box_mesh((0.02, 0.01, 0.015), (4, 3, 3), "hex8", distortion=0.3, seed=2)
    blk = ElementBlock(mesh.nodes, mesh.cells["hex8"], "hex8", fm, MAT, 1000.0)
    rng = np.random.default_rng(4)
    x = mesh.nodes + 2e-4 * rng.standard_normal(mesh.nodes.shape)
    ref = np.empty(blk.n_elements)
    K._min_jacobians(x, blk.conn, blk.dN, ref)
    got = blk.jacobians(x)
    np.testing.assert_array_equal(got.view(np.int64), ref.view(np.int64))
    x[mesh.cells["hex8"][3, 0]] += 0.05  # an inverted element is found the same way
    K._min_jacobians(x, blk.conn, blk.dN, ref)
    np.testing.assert_array_equal(blk.jacobians(x), ref)
    assert ref.min() < 0
