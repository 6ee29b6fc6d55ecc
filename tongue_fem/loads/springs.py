"""Linear axial springs between a node and a fixed point or between two nodes.

The hyoid's springs (anterior and posterior digastric, sternohyoid, omohyoid, thyrohyoid; 25 N/m
each in the paper) tie it to fixed points and to the jaw.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..protocols import Component


@njit(cache=True)
def _spring_forces(x, node, other, anchor, k, l0, f):
    """f += spring forces; returns the stored energy sum 1/2 k (l - l0)^2 [J].

    x (n,3) [m]; node, other (m,) int64 (other = -1: the far end is anchor[s] (3,)); k (m,) [N/m];
    l0 (m,) [m]; f (n,3) [N].
    """
    E = 0.0
    for s in range(node.shape[0]):
        a = node[s]
        d0 = 0.0
        d = np.empty(3)
        for c in range(3):
            pb = x[other[s], c] if other[s] >= 0 else anchor[s, c]
            d[c] = pb - x[a, c]
            d0 += d[c] * d[c]
        l = np.sqrt(d0)
        if l < 1e-300:
            continue
        T = k[s] * (l - l0[s])  # tension > 0 pulls a toward b
        E += 0.5 * k[s] * (l - l0[s]) ** 2
        for c in range(3):
            fc = T * d[c] / l
            f[a, c] += fc
            if other[s] >= 0:
                f[other[s], c] -= fc
    return E


@njit(cache=True)
def _spring_tangent(d, l, node, other, k, l0, rows, cols, vals):
    """COO triplets of the springs' tangent stiffness; returns how many were written.

    d (m, 3) [m]: far end - node; l (m,) [m] their lengths (|d|, as np.linalg.norm gives them);
    node, other (m,) int64; k (m,) [N/m]; l0 (m,) [m]; rows, cols (36 m,) int64, vals (36 m,)
    [N/m] filled from the start. Per spring with l >= 1e-300, n = d / l and
    K = k n n^T + (k (1 - l0 / l)) (I - n n^T), each entry by those operations in that order; the
    blocks (a, a), (a, b), (b, a), (b, b) (b the other node, if any) with signs +, -, -, +, each
    3 x 3 row-major: the order and bits of the former per-spring NumPy expression."""
    t = 0
    Kb = np.empty((3, 3))
    ends = np.empty(2, np.int64)
    sg = np.empty(2)
    for s in range(node.shape[0]):
        ls = l[s]
        if ls < 1e-300:
            continue
        n0, n1, n2 = d[s, 0] / ls, d[s, 1] / ls, d[s, 2] / ls
        nv = (n0, n1, n2)
        c = k[s] * (1.0 - l0[s] / ls)
        for i in range(3):
            for j in range(3):
                nn = nv[i] * nv[j]
                e = 1.0 if i == j else 0.0
                Kb[i, j] = k[s] * nn + c * (e - nn)
        ne = 1
        ends[0], sg[0] = node[s], 1.0
        if other[s] >= 0:
            ends[1], sg[1] = other[s], -1.0
            ne = 2
        for p in range(ne):
            for q in range(ne):
                sij = sg[p] * sg[q]
                for i in range(3):
                    for j in range(3):
                        rows[t] = 3 * ends[p] + i
                        cols[t] = 3 * ends[q] + j
                        vals[t] = sij * Kb[i, j]
                        t += 1
    return t


class Springs(Component):
    """Axial springs.

    Parameters
    ----------
    node : (m,) int64, first end (a mesh node)
    other_node : (m,) int64, second end node, or -1 where the second end is ``anchor``
    anchor : (m, 3) float64 [m], fixed far ends (ignored where other_node >= 0)
    stiffness : (m,) float64 [N/m]
    rest_length : (m,) float64 [m]
    names : list of str
    """

    name = "springs"
    conservative = True

    def __init__(self, node, other_node, anchor, stiffness, rest_length, names=None):
        self.node = np.ascontiguousarray(node, np.int64)
        m = len(self.node)
        self.other = np.ascontiguousarray(other_node if other_node is not None else -np.ones(m), np.int64)
        self.anchor = np.ascontiguousarray(anchor if anchor is not None else np.zeros((m, 3)), np.float64).reshape(m, 3)
        self.k = np.ascontiguousarray(np.broadcast_to(np.asarray(stiffness, float), (m,)), np.float64)
        self.l0 = np.ascontiguousarray(rest_length, np.float64).reshape(m)
        if np.any(self.k < 0):
            raise ValueError("spring stiffness must be >= 0 N/m")
        self.names = list(names) if names is not None else [f"spring_{i}" for i in range(m)]

    def lengths(self, x) -> np.ndarray:
        far = np.where(self.other[:, None] >= 0, x[np.maximum(self.other, 0)], self.anchor)
        return np.linalg.norm(far - x[self.node], axis=1)

    def add_forces(self, model, state, control, f):
        _spring_forces(state.x, self.node, self.other, self.anchor, self.k, self.l0, f)

    def potential_energy(self, model, state) -> float:
        return float((0.5 * self.k * (self.lengths(state.x) - self.l0) ** 2).sum())

    def max_frequency(self, model, control, state=None) -> float:
        """Bound from k / m_eff on each end; a rigid-region end uses the region's mass and inertia."""
        if len(self.node) == 0:
            return 0.0
        meff = model.mass.copy()
        for rb in model.rigid_bodies:
            meff[rb.nodes] = rb.mass
        ksum = np.zeros(model.n_nodes)
        np.add.at(ksum, self.node, self.k)
        o = self.other >= 0
        np.add.at(ksum, self.other[o], self.k[o])
        with np.errstate(divide="ignore"):
            w2 = np.where(meff > 0, ksum / np.maximum(meff, 1e-300), 0.0)
        for rb in model.rigid_bodies:  # a rigid-region end turns the region: k r^2 / I_min
            Imin = float(np.linalg.eigvalsh(rb.inertia0)[0])
            r2 = np.sum(rb.offsets0 ** 2, axis=1)
            w2[rb.nodes] = np.maximum(w2[rb.nodes], ksum[rb.nodes] * r2 / max(Imin, 1e-300))
        w2[model.fixed] = 0.0
        return float(np.sqrt(w2.max()))

    def add_tangent(self, model, state, control, rows, cols, vals):
        """Append the COO triplets of the springs' stiffness k n n^T + k (1 - l0/l) (I - n n^T)
        (:func:`_spring_tangent`) to rows, cols, vals: one array each."""
        m = len(self.node)
        if m == 0:
            return
        x = state.x
        far = np.where(self.other[:, None] >= 0, x[np.maximum(self.other, 0)], self.anchor)
        d = far - x[self.node]
        # |d| per spring by np.linalg.norm's own product (d.dot(d), then the square root): its bits
        l = np.array([math.sqrt(d[s].dot(d[s])) for s in range(m)])
        r = np.empty(36 * m, np.int64)
        c = np.empty(36 * m, np.int64)
        v = np.empty(36 * m)
        t = _spring_tangent(d, l, self.node, self.other, self.k, self.l0, r, c, v)
        if t:
            rows.append(r[:t])
            cols.append(c[:t])
            vals.append(v[:t])

    def summary(self, memory=None) -> dict:
        return {"n_springs": int(len(self.node)), "stiffness_N_m": self.k.tolist()}
