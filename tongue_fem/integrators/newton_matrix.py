"""The Newton matrix J = T^T (cm M + cc C + ck K) T (+ the rigid geometric block) on a fixed pattern.

:meth:`ImplicitBase.jacobian <tongue_fem.integrators.implicit_base.ImplicitBase.jacobian>` built J
with SciPy's sparse sums and the triple product T^T A T at every call, each of which makes a new
pattern. The pattern does not change between calls: the nodal matrix A has the element blocks'
pattern (fixed, :meth:`ElementBlock.tangent`), the diagonal, K0's pattern and the components'
entries (springs, fibers, contact: a few 3 x 3 blocks, mostly inside the element pattern), and T
(free dofs: identity; rigid nodes: B_i = [I | -[r_i]x], state-dependent values, fixed pattern).
:class:`NewtonMatrix` keeps the nodal pattern P and J's CSC pattern with the maps between them,
and per call only fills value arrays:

* A's values on P: element data at their fixed positions, component triplets summed into P by a
  kept position map (``np.bincount``), times ck, + the diagonal (cm + cc alpha) m, + cc beta K0 --
  the same operations in the same order as ``damping.matrix(cm, cc, base=ck * K)``;
* J's free-free entries: a gather of A's values (T is the identity there: the same bits);
* the rigid columns Y = A[:, R] B and rows (A[R, :])^T B by sparse-dense products, the rigid block
  B^T A_RR B plus sum_i [g_i]x [r_i]x of the nodal residual g (different summation order from
  SciPy's triple product: round-off, checked against it in tests/test_newton_matrix.py).

The values are filled by the numba kernels of :mod:`._fill_kernels` with the operations of the
NumPy / SciPy expressions above in their order (the same bits, checked in
tests/test_newton_matrix_kernels_match_numpy_bits.py); the rigid block's B^T Y_RR stays NumPy's
product.

A component entry outside P (a contact pair touching a new node pair) rebuilds the pattern and
the maps once and goes on. The build costs several matrices' worth (ICP tongue: ~0.14 s against
14.3 -> 8.9 ms per matrix), so ImplicitBase uses it with full Newton only (a matrix per
iteration), not with modified Newton's few matrices per run. Arrays: dofs node-major (3 i + k), n_gen generalised dofs (free dofs,
then 6 per rigid region).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .._sets import unique
from . import _fill_kernels as FK
from ._pattern_kernels import _positions


def _keys(indptr: np.ndarray, indices: np.ndarray, n: int) -> np.ndarray:
    """row * n + col of each stored entry of a CSR matrix with n columns (int64, CSR order)."""
    rows = np.repeat(np.arange(len(indptr) - 1, dtype=np.int64), np.diff(indptr))
    return rows * n + indices.astype(np.int64)


class NewtonMatrix:
    """J on a fixed pattern for one integrator's DofMap and Damping (module docstring)."""

    def __init__(self, dofs, damping):
        self.dofs, self.damping = dofs, damping
        self.n3 = 3 * dofs.n_nodes
        self._P = None           # nodal pattern keys (sorted int64)
        self._blocks = None      # per element block: its (indptr, indices) and positions in P
        self._extra = np.zeros(0, np.int64)  # component keys added to P when they fell outside it
        self._kc_keys = None     # the last component triplets' keys and their positions in P
        self.rebuilds = 0

    # ------------------------------------------------------------ patterns
    def _build(self, block_mats, kc_keys) -> None:
        n3, d = self.n3, self.dofs
        parts = [np.arange(n3, dtype=np.int64) * (n3 + 1), self._extra, kc_keys]
        parts += [_keys(K.indptr, K.indices, n3) for K in block_mats]
        K0 = self.damping.K0
        if K0 is not None:
            parts.append(_keys(K0.indptr, K0.indices, n3))
        P = unique(np.concatenate(parts))
        self._P = P
        self._row_ptr = np.searchsorted(P, np.arange(n3 + 1, dtype=np.int64) * n3)  # each row's keys in P
        self._blocks = [(K.indptr.copy(), K.indices.copy(), np.searchsorted(P, _keys(K.indptr, K.indices, n3)))
                        for K in block_mats]
        self._diag = np.searchsorted(P, np.arange(n3, dtype=np.int64) * (n3 + 1))
        self._k0 = np.searchsorted(P, _keys(K0.indptr, K0.indices, n3)) if K0 is not None else None
        self._kc_keys = None
        self._sums = np.zeros(len(P))  # nodal_values' scratch of the triplets' sums (kept all +0.0)
        rows, cols = P // n3, P % n3
        # generalised index of each nodal dof: free -> its place; rigid -> -1; held/prescribed -> -2
        gi = np.full(n3, -2, np.int64)
        gi[d.free_dofs] = np.arange(d.n_free)
        R = (np.concatenate([3 * rb.nodes[:, None] + np.arange(3) for rb in d.rigid_bodies]).ravel()
             if d.rigid_bodies else np.zeros(0, np.int64))
        gi[R] = -1
        rl = np.full(n3, -1, np.int64)  # local index of a rigid dof in R
        rl[R] = np.arange(len(R))
        self._R, self._nr, self._nrg = R, len(R), 6 * len(d.rigid_bodies)
        gr, gc = gi[rows], gi[cols]
        ff = (gr >= 0) & (gc >= 0)
        self._src_ff = np.flatnonzero(ff)
        # A[:, R] over the rows that are free or rigid: (rows_y, nr) CSR with its gather map
        colR = (gc == -1) & (gr >= -1)
        self._ycol, self._yrows = self._sub(np.flatnonzero(colR), rows[colR], rl[cols[colR]])
        # (A[R, :])^T over the free columns: (cols_z, nr) CSR with its gather map
        rowR = (gr == -1) & (gc >= 0)
        self._zcol, self._zrows = self._sub(np.flatnonzero(rowR), cols[rowR], rl[rows[rowR]])
        ng, nf, nrg = d.n_gen, d.n_free, self._nrg
        y_free = self._yrows[gi[self._yrows] >= 0]
        self._y_free_local = np.flatnonzero(gi[self._yrows] >= 0)
        self._y_rigid_local = np.searchsorted(self._yrows, R) if len(R) else np.zeros(0, np.int64)
        rg = nf + np.arange(nrg, dtype=np.int64)
        # J's entries (row, col) in the order the values are produced, CSC keys col * ng + row
        ff_r, ff_c = gr[ff], gc[ff]
        fr_r = np.repeat(gi[y_free], nrg)
        fr_c = np.tile(rg, len(y_free))
        zc = self._zrows
        rf_r = np.tile(rg, len(zc))
        rf_c = np.repeat(gi[zc], nrg)
        rr_r = np.repeat(rg, nrg)
        rr_c = np.tile(rg, nrg)
        jr = np.concatenate([ff_r, fr_r, rf_r, rr_r])
        jc = np.concatenate([ff_c, fr_c, rf_c, rr_c])
        jk = jc * ng + jr
        uk, pos = np.unique(jk, return_inverse=True)
        if len(uk) != len(jk):
            raise AssertionError("NewtonMatrix: a J entry produced twice")  # by construction never
        self._jpos = pos
        self._jidx = (uk % ng).astype(np.int32)
        self._jptr = np.searchsorted(uk // ng, np.arange(ng + 1)).astype(np.int32)
        # where each produced part lands in J's values (the kernels write there directly)
        o1, o2, o3 = len(ff_r), len(ff_r) + len(fr_r), len(ff_r) + len(fr_r) + len(rf_r)
        self._dst_ff, self._dst_fr, self._dst_rf, self._dst_rr = pos[:o1], pos[o1:o2], pos[o2:o3], pos[o3:]
        self._z_all = np.arange(len(zc), dtype=np.int64)
        self._ff_map = np.full(len(P), -1, np.int64)  # each entry of P's place in J (free-free), or -1
        self._ff_map[self._src_ff] = self._dst_ff
        # the entries of P outside the first block's (zeroed by the kernel; the block's written over)
        outside = np.ones(len(P), bool)
        if self._blocks:
            outside[self._blocks[0][2]] = False
        self._rest0 = np.flatnonzero(outside)
        # the kernels add at distinct positions, as NumPy's data[pos] += v does (a repeated position
        # would be added once there): checked, else nodal_values keeps the NumPy expressions
        distinct = (lambda p: bool(np.all(p[1:] > p[:-1])) or len(unique(p)) == len(p))  # noqa: E731
        self._distinct = all(distinct(p) for _, _, p in self._blocks) and (self._k0 is None or distinct(self._k0))
        self.rebuilds += 1

    def _sub(self, src, r, c):
        """A sub-matrix of A's entries ``src`` at local rows (the distinct r) and columns c:
        (CSR structure with the value gather map, the distinct nodal rows)."""
        urows, rloc = np.unique(r, return_inverse=True)
        order = np.lexsort((c, rloc))
        ptr = np.searchsorted(rloc[order], np.arange(len(urows) + 1))
        return (ptr, c[order], src[order]), urows

    # ------------------------------------------------------------ assembly
    def nodal_values(self, block_mats, kc_rows, kc_cols, kc_vals, cm, cc, ck) -> np.ndarray:
        """A = cm M + cc C + ck (Ke + Kc) on the kept pattern P: its values (nnz_P,) [N/m].

        block_mats: the element blocks' tangents (CSR, (3n, 3n)); kc_rows, kc_cols (t,) int64,
        kc_vals (t,) [N/m]: the components' COO triplets; cm, cc, ck the coefficients. The values
        are those of NumPy's ``data = zeros; data[pos] += K.data (each block); data +=
        bincount(kpos, kc_vals); data *= ck; data[diag] += mass3 (cm + cc alpha); data[k0] +=
        (cc beta) K0.data`` (:func:`_nodal_values_numpy`), bit for bit, filled by the kernels of
        :mod:`._fill_kernels`."""
        n3 = self.n3
        kr, kc = kc_rows.astype(np.int64, copy=False), kc_cols.astype(np.int64, copy=False)
        if self._P is None or len(self._blocks) != len(block_mats) or any(
                not (FK._same_ints(K.indptr, p) and FK._same_ints(K.indices, i))
                for K, (p, i, _) in zip(block_mats, self._blocks)):
            self._build(block_mats, kr * n3 + kc)
        if self._kc_keys is None or not FK._same_keys(kr, kc, n3, self._kc_keys[0]):
            kk = kr * n3 + kc
            pos = _positions(self._P, self._row_ptr, n3, kk)
            if np.any(pos < 0):  # entries outside the pattern: grow it once
                self._extra = np.union1d(self._extra, kk)
                self._build(block_mats, kk)
                pos = _positions(self._P, self._row_ptr, n3, kk)
            self._kc_keys = (kk, pos)
        if not self._distinct or any(K.data.dtype != np.float64 for K in block_mats) or (
                self.damping.K0 is not None and self.damping.K0.data.dtype != np.float64):
            return self._nodal_values_numpy(block_mats, self._kc_keys[0], kc_vals, cm, cc, ck)
        if len(block_mats) == 1:  # the kernel zeroes data outside the block and writes 0.0 + K.data in it
            data = np.empty(len(self._P))
            rest0, pos0, vals0 = self._rest0, self._blocks[0][2], block_mats[0].data
        else:
            data = np.zeros(len(self._P))
            for K, (_, _, pos) in zip(block_mats, self._blocks):
                FK._add_at(data, pos, K.data)
            rest0 = pos0 = self._none
            vals0 = self._no_vals
        dm = self.damping
        k0 = dm.K0 is not None and cc != 0
        FK._nodal_fill(data, rest0, pos0, vals0, self._kc_keys[1], np.ascontiguousarray(kc_vals, np.float64),
                       self._sums, float(ck), self._diag, dm.mass3,
                       float(cm + cc * dm.alpha), self._k0 if k0 else self._none,
                       dm.K0.data if k0 else self._no_vals, float(cc * dm.beta) if k0 else 0.0)
        return data

    _none = np.zeros(0, np.int64)
    _no_vals = np.zeros(0)

    def _nodal_values_numpy(self, block_mats, kk, kc_vals, cm, cc, ck) -> np.ndarray:
        """:meth:`nodal_values`'s values by NumPy (the kernels' reference; the path of a pattern
        with a repeated position)."""
        data = np.zeros(len(self._P))
        for K, (_, _, pos) in zip(block_mats, self._blocks):
            data[pos] += K.data
        if len(kk):
            data += np.bincount(self._kc_keys[1], weights=kc_vals, minlength=len(self._P))
        data *= ck
        dm = self.damping
        data[self._diag] += dm.mass3 * (cm + cc * dm.alpha)
        if dm.K0 is not None and cc != 0:
            data[self._k0] += (cc * dm.beta) * dm.K0.data
        return data

    def assemble(self, model, state, control, key: tuple, nodal: np.ndarray) -> sp.csc_matrix:
        """J (n_gen, n_gen) CSC at ``state`` for key = (cm, cc, ck) and the nodal residual ``nodal`` (n, 3)."""
        cm, cc, ck = key
        block_mats = [b.tangent(state.x, control.element_scale[b.offset:b.offset + b.n_elements])
                      for b in model.blocks]
        rows, cols, vals = [], [], []
        for c in model.components:
            c.add_tangent(model, state, control, rows, cols, vals)
        cat = (lambda z, t: np.concatenate(z).astype(t, copy=False) if z else np.zeros(0, t))  # noqa: E731
        a = self.nodal_values(block_mats, cat(rows, np.int64), cat(cols, np.int64), cat(vals, np.float64), cm, cc, ck)
        return self.restrict(a, state, nodal)

    def restrict(self, a: np.ndarray, state, nodal: np.ndarray, keep_zeros: bool = False) -> sp.csc_matrix:
        """T^T A T + the rigid geometric block for A's values ``a`` on P (a CSC matrix); with
        ``keep_zeros`` its exact zeros stay as stored entries (every matrix of P the same pattern)."""
        d = self.dofs
        a = np.ascontiguousarray(a, np.float64)
        data = np.empty(len(self._jidx))
        nr, m = self._nr, self._nrg
        # Y = A[rows_y, R] B and Z = A[R, cols_z]^T B as SciPy's sparse-dense products sum them,
        # written into J; the rigid block B^T Y_RR + G by NumPy's product as before
        B = np.zeros((nr, m))
        G = np.zeros((m, m))
        k0 = 0
        for b, c0, rb, _, r in d._rigid(state):
            FK._rigid_body(np.ascontiguousarray(r, np.float64), np.ascontiguousarray(nodal[rb.nodes], np.float64),
                           B, k0, 6 * b, G, 6 * b + 3)
            k0 += 3 * len(r)
        Yrr = np.empty((len(self._y_rigid_local), m))
        (yp, yc, ys), (zp, zc, zs) = self._ycol, self._zcol
        FK._restrict_fill(data, a, self._ff_map, B, yp, yc, ys, self._y_free_local, self._dst_fr,
                          zp, zc, zs, self._z_all, self._dst_rf, self._y_rigid_local, Yrr.reshape(-1))
        if m:
            data[self._dst_rr] = (B.T @ Yrr + G).ravel()
        ng = d.n_gen
        J = sp.csc_matrix((ng, ng))
        # copies of the kept index arrays (edits of the returned matrix cannot reach the pattern);
        # exact zeros dropped as SciPy's sums and products drop them, so that the factorisation sees
        # the pattern (and makes the fill-reducing ordering) the rebuilt matrix gives it
        J.data, J.indices, J.indptr = data, self._jidx.copy(), self._jptr.copy()
        J.has_sorted_indices = True
        if not keep_zeros:
            J.eliminate_zeros()
        return J
