"""Pieces shared by the integrators: degree-of-freedom maps, the stiffness matrix, stable steps."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def stiffness_matrix(model, state, control, components: bool = True) -> sp.csr_matrix:
    """Tangent stiffness K = -df/dx (3n, 3n) [N/m] at ``state``: element blocks plus (when
    ``components``) the components that provide ``add_tangent`` (springs, fibers, contact).
    Node-major dof order (3 i + k)."""
    n3 = 3 * model.n_nodes
    K = sp.csr_matrix((n3, n3))
    for b in model.blocks:
        K = K + b.tangent(state.x, control.element_scale[b.offset:b.offset + b.n_elements])
    if components:
        K = K + component_stiffness(model, state, control)
    return K.tocsr()


def component_stiffness(model, state, control) -> sp.csr_matrix:
    """The force components' part of the tangent stiffness (3n, 3n) [N/m] (elements excluded)."""
    n3 = 3 * model.n_nodes
    rows, cols, vals = [], [], []
    for c in model.components:
        if hasattr(c, "add_tangent"):
            c.add_tangent(model, state, control, rows, cols, vals)
    if not rows:
        return sp.csr_matrix((n3, n3))
    return sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(n3, n3)).tocsr()


def skew(r: np.ndarray) -> np.ndarray:
    """[r]x for r (k, 3): (k, 3, 3) with [r]x w = r x w."""
    S = np.zeros(r.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -r[..., 2], r[..., 1]
    S[..., 1, 0], S[..., 1, 2] = r[..., 2], -r[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -r[..., 1], r[..., 0]
    return S


def rotation_from_vector(phi: np.ndarray) -> np.ndarray:
    """Rodrigues: exp([phi]x) (3, 3) for a rotation vector phi (3,) [rad]."""
    th = float(np.linalg.norm(phi))
    K = skew(phi[None])[0]
    if th < 1e-12:
        return np.eye(3) + K
    return np.eye(3) + np.sin(th) / th * K + (1 - np.cos(th)) / th ** 2 * (K @ K)


class DofMap:
    """Generalised coordinates: 3 per deformable (free) node, then 6 per rigid region (V, omega).

    ``T(state)`` maps generalised velocities to nodal velocities: v = T qdot (+ prescribed part).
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

    def T(self, state) -> sp.csr_matrix:
        n3 = 3 * self.n_nodes
        rows = [self.free_dofs]
        cols = [np.arange(self.n_free)]
        vals = [np.ones(self.n_free)]
        for b, (rb, rs) in enumerate(zip(self.rigid_bodies, state.rigid)):
            c0 = self.n_free + 6 * b
            r = state.x[rb.nodes] - rs.com  # (k,3)
            blk = np.concatenate([np.broadcast_to(np.eye(3), (len(r), 3, 3)), -skew(r)], axis=2)  # (k,3,6)
            rr = np.repeat((3 * rb.nodes[:, None] + np.arange(3)), 6, axis=1).ravel()
            cc = np.tile(c0 + np.arange(6), 3 * len(r))
            rows.append(rr)
            cols.append(cc)
            vals.append(blk.reshape(-1))
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n3, self.n_gen))

    def project(self, r_full: np.ndarray, state) -> np.ndarray:
        """T^T r for a nodal vector r (n, 3): free dofs, then (force, torque) per rigid region."""
        out = np.empty(self.n_gen)
        out[:self.n_free] = r_full.reshape(-1)[self.free_dofs]
        for b, (rb, rs) in enumerate(zip(self.rigid_bodies, state.rigid)):
            c0 = self.n_free + 6 * b
            fr = r_full[rb.nodes]
            out[c0:c0 + 3] = fr.sum(0)
            out[c0 + 3:c0 + 6] = np.cross(state.x[rb.nodes] - rs.com, fr).sum(0)
        return out
