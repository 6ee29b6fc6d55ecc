"""Generalised coordinates and every rigid-body map the integrators use.

Generalised coordinates q: 3 per free nodal degree of freedom (fixed and prescribed dofs removed),
then 6 per rigid region b (centre-of-mass velocity V_b and angular velocity omega_b, or for a
displacement the centre-of-mass displacement and a spatial rotation vector). A rigid node i of
region b moves with v_i = V_b + omega_b x r_i, r_i = x_i - com_b, i.e. v_i = B_i (V_b, omega_b) with
the one 3x6 block

    B_i = [ I | -[r_i]x ]                                              (:func:`rigid_block`)

which builds the velocity map T (v = T qdot), the mass-weighted least squares of a nodal field
(A = sum_i m_i B_i^T B_i), the consistent initial acceleration and the projection T^T of a nodal
force (force and torque sums). Rotations are updated exactly by the exponential map
(:func:`rotation_from_vector`, Rodrigues); :func:`rotation_vector` is its inverse.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from . import _kernels as K


def skew(r: np.ndarray) -> np.ndarray:
    """[r]x for r (k, 3): (k, 3, 3) with [r]x w = r x w."""
    S = np.zeros(r.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -r[..., 2], r[..., 1]
    S[..., 1, 0], S[..., 1, 2] = r[..., 2], -r[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -r[..., 1], r[..., 0]
    return S


def rotation_from_vector(phi: np.ndarray) -> np.ndarray:
    """Rodrigues: exp([phi]x) (3, 3) for a rotation vector phi (3,) [rad]:
    I + sin(th)/th K + (1 - cos th)/th^2 K^2, K = [phi]x, th = |phi| (I + K below 1e-12 rad)."""
    x, y, z = float(phi[0]), float(phi[1]), float(phi[2])
    th = math.sqrt(x * x + y * y + z * z)
    if th < 1e-12:
        return np.array([[1.0, -z, y], [z, 1.0, -x], [-y, x, 1.0]])
    a = math.sin(th) / th
    b = (1.0 - math.cos(th)) / (th * th)
    # K^2 = phi phi^T - th^2 I
    xx, yy, zz, xy, xz, yz = x * x, y * y, z * z, x * y, x * z, y * z
    return np.array([[1.0 + b * (xx - th * th), -a * z + b * xy, a * y + b * xz],
                     [a * z + b * xy, 1.0 + b * (yy - th * th), -a * x + b * yz],
                     [-a * y + b * xz, a * x + b * yz, 1.0 + b * (zz - th * th)]])


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """Logarithm of a rotation: phi (3,) [rad] with exp([phi]x) = R (3, 3), |phi| <= pi (in
    scalars: a Newton residual of a model with a rigid region takes one per evaluation)."""
    c = min(max(((float(R[0, 0]) + float(R[1, 1]) + float(R[2, 2])) - 1.0) / 2.0, -1.0), 1.0)
    wx, wy, wz = 0.5 * float(R[2, 1] - R[1, 2]), 0.5 * float(R[0, 2] - R[2, 0]), 0.5 * float(R[1, 0] - R[0, 1])
    th = math.acos(c)
    if th < 1e-5:
        f = 1.0 + th * th / 6.0
        return np.array([wx * f, wy * f, wz * f])
    w = np.array([wx, wy, wz])
    if np.pi - th < 1e-4:
        # near pi: axis from the symmetric part, (R + I) / 2 = n n^T
        B = 0.5 * (0.5 * (R + R.T) + np.eye(3))
        k = int(np.argmax(np.diag(B)))
        n = B[:, k] / np.sqrt(max(B[k, k], 1e-300))
        n = n / np.linalg.norm(n)
        if n @ w < 0:
            n = -n
        return th * n
    return th / math.sin(th) * w


def rigid_block(r: np.ndarray) -> np.ndarray:
    """(k, 3, 6) blocks B_i = [I | -[r_i]x] of the nodes at offsets r (k, 3) [m] from the centre of mass."""
    return np.concatenate([np.broadcast_to(np.eye(3), (len(r), 3, 3)), -skew(r)], axis=2)


def _rigid_mass(m: np.ndarray, B: np.ndarray) -> np.ndarray:
    """(6, 6) generalised mass sum_i m_i B_i^T B_i [kg, kg m, kg m^2] of a region."""
    return np.einsum("k,kia,kib->ab", m, B, B)


def norm_of_squares(squares) -> float:
    """sqrt(sum_z |z|^2) [N] from the terms' weighted squared norms (projected_norm's sum: each
    term's norm squared again, as ``sqrt(sum(weighted_norm(z) ** 2))`` does)."""
    total = 0
    for q in squares:
        total += float(np.sqrt(q)) ** 2
    return float(np.sqrt(total))


class DofMap:
    """The generalised coordinates of a model (module docstring) and the maps to and from nodes.

    Attributes
    ----------
    free_dofs : (n_free,) int64, nodal dofs (3 i + k) integrated as such
    n_free, n_gen : int, free nodal dofs, all generalised coordinates (n_free + 6 per region)
    held : (n_nodes, 3) bool, dofs that are neither free, rigid nor prescribed (held at X)
    weights : (n_gen,) residual weights: 1 for forces, 1 / radius of gyration for torques [1/m]
    increment_weights : (n_gen,) 1 / weights: rotations times the radius of gyration [m]
    groups : (n_gen,) int64, the node of each generalised dof (free dofs: their node; a rigid
        region's six: n_nodes + its index), the node blocks a sparse Cholesky analyses
        (:mod:`tongue_fem.cholesky.symbolic`)
    """

    def __init__(self, model):
        self.n_nodes = model.n_nodes
        rigid = model.rigid_mask()
        if np.any(rigid & model.fixed):
            bad = int(np.flatnonzero(rigid & model.fixed)[0])
            raise ValueError(f"node {bad} is both fixed and part of a rigid region")
        fd = np.asarray(model.fixed_dofs, bool) | model.fixed[:, None]
        self.free_nodes = np.flatnonzero(~(rigid | model.fixed))
        free = ~fd & ~rigid[:, None]
        self.free_dofs = np.flatnonzero(free.reshape(-1))
        self.n_free = len(self.free_dofs)
        self.rigid_bodies = model.rigid_bodies
        self.n_gen = self.n_free + 6 * len(model.rigid_bodies)
        self.fixed_nodes = np.flatnonzero(model.fixed)
        self.mass = model.mass
        self.mass3 = np.repeat(model.mass, 3)
        held = np.ones(3 * model.n_nodes, bool)
        held[self.free_dofs] = False
        held = held.reshape(-1, 3)
        for rb in model.rigid_bodies:
            held[rb.nodes] = False
        for p in model.prescribed:
            held[p.nodes] = False
        self.held = held
        w = np.ones(self.n_gen)
        for b, rb in enumerate(model.rigid_bodies):
            L = max(float(np.sqrt(np.trace(rb.inertia0) / (2.0 * rb.mass))), 1e-4)
            c0 = self.n_free + 6 * b
            w[c0 + 3:c0 + 6] = 1.0 / L
        self.weights = w
        self.increment_weights = 1.0 / w
        self.groups = np.concatenate([self.free_dofs // 3, self.n_nodes + np.repeat(
            np.arange(len(model.rigid_bodies), dtype=np.int64), 6)]).astype(np.int64)
        self.groups.setflags(write=False)
        # the regions' nodes in CSR form, for the kernels of project / expand
        self._nodes_ptr = np.zeros(len(model.rigid_bodies) + 1, np.int64)
        self._nodes_ptr[1:] = np.cumsum([len(rb.nodes) for rb in model.rigid_bodies])
        self._nodes = (np.concatenate([rb.nodes for rb in model.rigid_bodies]).astype(np.int64)
                       if model.rigid_bodies else np.zeros(0, np.int64))

    def _coms(self, state) -> np.ndarray:
        """(n_regions, 3) [m] the regions' centres of mass at ``state``."""
        if not self.rigid_bodies:
            return np.zeros((0, 3))
        return np.array([rs.com for rs in state.rigid], dtype=np.float64).reshape(-1, 3)

    def _rigid(self, state):
        """(region index, first generalised index, RigidBody, RigidState, offsets r (k, 3) [m])."""
        for b, (rb, rs) in enumerate(zip(self.rigid_bodies, state.rigid)):
            yield b, self.n_free + 6 * b, rb, rs, state.x[rb.nodes] - rs.com

    # ------------------------------------------------------------ velocity map
    def _rigid_rows(self, state):
        """(region index, first generalised index, its nodes' dofs (3k,), T's rows there (3k, 6)):
        B_i = [I | -[r_i]x] of each node, as T stores them."""
        for b, c0, rb, _, r in self._rigid(state):
            yield b, c0, (3 * rb.nodes[:, None] + np.arange(3)).reshape(-1), rigid_block(r).reshape(-1, 6)

    def T(self, state) -> sp.csr_matrix:
        """(3 n_nodes, n_gen) map of generalised velocities to nodal velocities at ``state``."""
        n3 = 3 * self.n_nodes
        rows = [self.free_dofs]
        cols = [np.arange(self.n_free)]
        vals = [np.ones(self.n_free)]
        for _, c0, dofs, blk in self._rigid_rows(state):
            rows.append(np.repeat(dofs, 6))
            cols.append(np.tile(c0 + np.arange(6), len(dofs)))
            vals.append(blk.reshape(-1))
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n3, self.n_gen))

    def project(self, r_full: np.ndarray, state) -> np.ndarray:
        """T^T r for a nodal vector r (n, 3): free dofs, then (force, torque) per region (n_gen,)."""
        out = np.empty(self.n_gen)
        K._project(np.ascontiguousarray(r_full, dtype=np.float64).reshape(-1, 3), self.free_dofs, self._nodes_ptr,
                   self._nodes, state.x, self._coms(state), out)
        return out

    def expand(self, q: np.ndarray, state, out: np.ndarray | None = None) -> np.ndarray:
        """T q (n, 3) for generalised rates q (n_gen,): q at the free dofs, V + omega x r_i at the
        rigid nodes, zero at held and prescribed dofs (``out`` overwritten when given)."""
        if out is None:
            out = np.empty((self.n_nodes, 3))
        K._expand(np.ascontiguousarray(q, dtype=np.float64), self.free_dofs, self._nodes_ptr, self._nodes, state.x,
                  self._coms(state), out)
        return out

    def projected_norm(self, terms, state) -> float:
        """sqrt(sum_z |T^T z|_w^2) over nodal vectors z (n, 3) [N]: the same numbers as
        ``sqrt(sum(weighted_norm(project(z)) ** 2))``, with the centres of mass and the projection's
        buffer made once for all the terms (a Newton residual's scale takes four)."""
        out = np.empty(self.n_gen)
        coms = self._coms(state)
        squares = []
        for z in terms:
            K._project(np.ascontiguousarray(z, dtype=np.float64).reshape(-1, 3), self.free_dofs, self._nodes_ptr,
                       self._nodes, state.x, coms, out)
            squares.append(K._weighted_sq_norm(out, self.weights))
        return norm_of_squares(squares)

    def weighted_norm(self, q: np.ndarray) -> float:
        """|w q| of a generalised vector q (n_gen,) with the residual weights."""
        return float(np.sqrt(K._weighted_sq_norm(q, self.weights)))

    def restrict(self, A, state):
        """T^T A T (n_gen, n_gen) CSC for a nodal operator A (3n, 3n): a slice without rigid regions,
        else a kernel with the sums of SciPy's ``(T.T @ A @ T)`` in their order (the same values,
        sorted rows; :meth:`restrict_by_products` is that product)."""
        if not self.rigid_bodies:
            fd = self.free_dofs
            return A.tocsr()[fd][:, fd].tocsc()
        Ac = A if sp.isspmatrix_csc(A) else sp.csr_matrix(A).tocsc()  # the conversion SciPy's product makes
        n3 = 3 * self.n_nodes
        gen = np.full(n3, -1, np.int64)
        gen[self.free_dofs] = np.arange(self.n_free)
        body = np.full(n3, -1, np.int64)
        Tv = np.zeros((n3, 6))
        for b, _, dofs, blk in self._rigid_rows(state):
            body[dofs] = b
            Tv[dofs] = blk
        nr = 6 * len(self.rigid_bodies)
        cap = Ac.nnz + 2 * nr * self.n_free + nr * nr
        out_p, out_i, out_x = np.empty(self.n_gen + 1, np.int64), np.empty(cap, np.int64), np.empty(cap)
        nnz = K._restrict(Ac.indptr.astype(np.int64), Ac.indices.astype(np.int64),
                          np.ascontiguousarray(Ac.data, dtype=np.float64), gen, body, Tv, self.n_free,
                          len(self.rigid_bodies), out_p, out_i, out_x)
        idx = np.int32 if max(nnz, self.n_gen) < 2 ** 31 - 1 else np.int64
        J = sp.csc_matrix((out_x[:nnz].copy(), out_i[:nnz].astype(idx), out_p.astype(idx)),
                          shape=(self.n_gen, self.n_gen))
        J.has_sorted_indices = True
        return J

    def restrict_by_products(self, A, state):
        """T^T A T by SciPy's sparse products (the reference of :meth:`restrict`'s kernel)."""
        T = self.T(state)
        return (T.T @ A @ T).tocsc()

    # ------------------------------------------------------------ generalised vectors
    def rates(self, state, v_nodal: np.ndarray, a_nodal: np.ndarray | None = None):
        """(v_g, a_g): generalised velocity (rigid part from the RigidStates) and, when a nodal
        acceleration is given, the generalised acceleration (rigid part by mass-weighted least
        squares on a_i = A + alpha x r_i, exact for rigid fields); a_g is None otherwise."""
        vg = np.zeros(self.n_gen)
        vg[:self.n_free] = v_nodal.reshape(-1)[self.free_dofs]
        for b, rs in enumerate(state.rigid):
            c0 = self.n_free + 6 * b
            vg[c0:c0 + 3] = rs.velocity
            vg[c0 + 3:c0 + 6] = rs.omega
        ag = None
        if a_nodal is not None:
            ag = np.zeros(self.n_gen)
            ag[:self.n_free] = a_nodal.reshape(-1)[self.free_dofs]
            Mg, rhs = np.empty((6, 6)), np.empty(6)
            a_nodal = np.ascontiguousarray(a_nodal, dtype=np.float64)
            for b, (rb, rs) in enumerate(zip(self.rigid_bodies, state.rigid)):
                c0 = self.n_free + 6 * b
                # sum_i m_i B_i^T B_i and sum_i m_i B_i^T a_i (a kernel; _rigid_mass is its reference)
                K._rigid_normal_equations(rb.nodes, self.mass, state.x, np.asarray(rs.com, dtype=np.float64), a_nodal,
                                          Mg, rhs)
                ag[c0:c0 + 6] = np.linalg.solve(Mg, rhs)
        return vg, ag

    def accelerations(self, state, force: np.ndarray) -> np.ndarray:
        """Nodal accelerations (n, 3) [m/s^2] of the generalised system M_g a_g = T^T force (the
        consistent a0 = M^-1 (f - C v) of a run's first implicit step)."""
        rhs = self.project(force, state)
        ag = np.zeros(self.n_gen)
        ag[:self.n_free] = rhs[:self.n_free] / self.mass3[self.free_dofs]
        for _, c0, rb, _, r in self._rigid(state):
            B = rigid_block(r)
            ag[c0:c0 + 6] = np.linalg.solve(_rigid_mass(self.mass[rb.nodes], B), rhs[c0:c0 + 6])
        return (self.T(state) @ ag).reshape(-1, 3)

    # ------------------------------------------------------------ displacements
    def displacement(self, s0, s1) -> np.ndarray:
        """Generalised displacement u (n_gen,) from s0 to s1 (rotation vectors log(R1 R0^T))."""
        u = np.empty(self.n_gen)
        x1, x0 = s1.x, s0.x
        if x1.flags.c_contiguous and x0.flags.c_contiguous and x1.dtype == x0.dtype == np.float64:
            K._free_difference(x1.reshape(-1), x0.reshape(-1), self.free_dofs, u)  # the same numbers
        else:
            u[:self.n_free] = (x1 - x0).reshape(-1)[self.free_dofs]
        for b, (r0, r1) in enumerate(zip(s0.rigid, s1.rigid)):
            c0 = self.n_free + 6 * b
            u[c0:c0 + 3] = r1.com - r0.com
            u[c0 + 3:c0 + 6] = rotation_vector(r1.rotation @ r0.rotation.T)
        return u

    def place(self, s0, s1, u: np.ndarray) -> None:
        """Set s1's free dofs and rigid poses from s0 and a generalised displacement u (exact update)."""
        xf = s1.x.reshape(-1)
        xf[self.free_dofs] = s0.x.reshape(-1)[self.free_dofs] + u[:self.n_free]
        rig = []
        for b, (rb, rs) in enumerate(zip(self.rigid_bodies, s0.rigid)):
            c0 = self.n_free + 6 * b
            com = rs.com + u[c0:c0 + 3]
            R = rotation_from_vector(u[c0 + 3:c0 + 6]) @ rs.rotation
            s1.x[rb.nodes] = com + rb.offsets0 @ R.T
            rig.append(type(rs)(com, R, rs.velocity.copy(), rs.omega.copy()))
        s1.rigid = rig

    def increment(self, s, dq: np.ndarray) -> None:
        """Apply a Newton increment dq (n_gen,) to the iterate s in place (rigid: exponential map)."""
        if s.x.flags.c_contiguous and s.x.dtype == np.float64 and dq.dtype == np.float64:
            K._add_free(s.x.reshape(-1), self.free_dofs, dq)  # the numbers of the line below
        else:
            s.x.reshape(-1)[self.free_dofs] += dq[:self.n_free]
        for b, (rb, rs) in enumerate(zip(self.rigid_bodies, s.rigid)):
            c0 = self.n_free + 6 * b
            rs.com = rs.com + dq[c0:c0 + 3]
            rs.rotation = rotation_from_vector(dq[c0 + 3:c0 + 6]) @ rs.rotation
            s.x[rb.nodes] = rs.com + rb.offsets0 @ rs.rotation.T

    # ------------------------------------------------------------ rigid geometric stiffness
    def rigid_geometric(self, state, g: np.ndarray) -> sp.csc_matrix:
        """Rotation-rotation blocks sum_i [g_i]x [r_i]x (6 per region, n_gen^2 sparse): the change of
        the torque sum r_i x g_i when the region turns by dphi with the nodal residual g (n, 3) held."""
        rows, cols, vals = [], [], []
        for _, c0, rb, _, r in self._rigid(state):
            B = np.einsum("kij,kjl->il", skew(g[rb.nodes]), skew(r))
            ii, jj = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
            rows.append((c0 + 3 + ii).ravel())
            cols.append((c0 + 3 + jj).ravel())
            vals.append(B.ravel())
        return sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(self.n_gen, self.n_gen))
