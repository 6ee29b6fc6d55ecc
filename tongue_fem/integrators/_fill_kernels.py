"""numba kernels that fill the kept Newton-matrix pattern's values (private; the wrappers are
:class:`~.newton_matrix.NewtonMatrix`'s ``nodal_values`` and ``restrict``; each kernel is checked
bit for bit against the NumPy / SciPy expression it replaced in
tests/test_newton_matrix_kernels_match_numpy_bits.py).

Every entry gets the floating-point operations of the replaced expression in their order, with no
reassociation and no fused multiply-add (numba's default: no fastmath), so the values are the same
bits. Notation: P the nodal pattern (nnz_P,), J the generalised matrix's CSC values (nnz_J,), m the
rigid columns (6 per rigid region).
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _same_ints(a, b):
    """np.array_equal(a, b) for two 1-D integer arrays (without the comparison array; by chunks
    of 4096, each an OR reduction that the compiler vectorises)."""
    n = a.shape[0]
    if b.shape[0] != n:
        return False
    for s in range(0, n, 4096):
        differ = False
        for i in range(s, min(n, s + 4096)):
            differ |= a[i] != b[i]
        if differ:
            return False
    return True


@njit(cache=True)
def _same_keys(rows, cols, n, keys):
    """np.array_equal(rows * n + cols, keys) for int64 arrays, without forming the keys (chunks
    of 4096 as in :func:`_same_ints`)."""
    m = rows.shape[0]
    if cols.shape[0] != m or keys.shape[0] != m:
        return False
    for s in range(0, m, 4096):
        differ = False
        for i in range(s, min(m, s + 4096)):
            differ |= rows[i] * n + cols[i] != keys[i]
        if differ:
            return False
    return True


@njit(cache=True)
def _add_at(data, pos, vals):
    """data[pos] += vals for distinct positions pos (int64, (k,)); data (nnz_P,), vals (k,) [N/m]:
    NumPy's ``data[pos] += vals`` (a gather, an add and a scatter: one add per entry)."""
    for p in range(pos.shape[0]):
        data[pos[p]] += vals[p]


@njit(cache=True)
def _nodal_fill(data, rest0, pos0, vals0, kpos, w, tmp, ck, diag, mass3, sd, k0pos, k0vals, c0):
    """A = cm M + cc C + ck (Ke + Kc) on P, in place on data (nnz_P,) [N/m]. NumPy's (with
    s = np.bincount(kpos, weights=w, minlength=nnz_P))

        data = zeros; data[pos0] += vals0; data += s; data *= ck; data[diag] += mass3 * sd;
        data[k0pos] += c0 * k0vals

    Here data arrives uninitialised: its entries outside pos0 (rest0, int64) are set to 0.0 and
    those at pos0 (distinct, int64) to 0.0 + vals0 (the first element block's values [N/m]). With
    more blocks the caller passes data = their NumPy sum (zeros, then :func:`_add_at` per block) and
    rest0, pos0 empty. kpos (t,) int64: the component triplets' positions in P, w (t,) [N/m] their
    values; tmp (nnz_P,) all +0.0 (a kept scratch, left all +0.0 again): bincount's sums, each
    position's weights added from 0.0 in input order. Each sum is added to data at the first
    triplet naming its position; a later one adds the reset 0.0, and data + 0.0 is data bit for
    bit, as on every position no triplet names: data is a sum begun at +0.0 (and then with a sum
    begun at +0.0), never -0.0, the one value that + 0.0 changes. ck = 1.0 skips the product
    (x * 1.0 = x exactly). diag (3n,) int64, mass3 (3n,) [kg], sd = cm + cc alpha; k0pos (k,)
    int64, k0vals (k,) [N/m], c0 = cc beta (k = 0: no K0 term).
    """
    for j in range(rest0.shape[0]):
        data[rest0[j]] = 0.0
    for p in range(pos0.shape[0]):
        data[pos0[p]] = 0.0 + vals0[p]
    for q in range(w.shape[0]):
        tmp[kpos[q]] += w[q]
    for q in range(w.shape[0]):
        j = kpos[q]
        data[j] += tmp[j]
        tmp[j] = 0.0
    if ck != 1.0:
        for j in range(data.shape[0]):
            data[j] *= ck
    for i in range(diag.shape[0]):
        data[diag[i]] += mass3[i] * sd
    for p in range(k0pos.shape[0]):
        data[k0pos[p]] += c0 * k0vals[p]


@njit(cache=True)
def _gather(out, dst, a):
    """out[dst[j]] = a[j] where dst[j] >= 0 (dst (nnz_P,) int64: each entry of P's place in J,
    -1 for none): J's free-free entries, T being the identity there (NumPy: out[d] = a[s])."""
    for j in range(dst.shape[0]):
        d = dst[j]
        if d >= 0:
            out[d] = a[j]


@njit(cache=True)
def _rows_times(ptr, col, src, a, B, rows, dst, out):
    """out[dst[t m + k]] = (S @ B)[rows[t], k] for S the CSR matrix (ptr, col, a[src]) and B (nc, m)
    C-ordered: each as SciPy's ``csr_matvecs`` forms it, 0.0 + the products a_jj B[col_jj, k]
    added in the row's stored order (its loop too: the row's entries outside, the m columns inside)."""
    m = B.shape[1]
    acc = np.empty(m)
    for t in range(rows.shape[0]):
        i = rows[t]
        for k in range(m):
            acc[k] = 0.0
        for jj in range(ptr[i], ptr[i + 1]):
            v = a[src[jj]]
            c = col[jj]
            for k in range(m):
                acc[k] += v * B[c, k]
        for k in range(m):
            out[dst[t * m + k]] = acc[k]


@njit(cache=True)
def _rigid_rows(r, B, row0, col0):
    """B[row0 + 3 i + a, col0:col0 + 6] = [I | -[r_i]x] row a, the entries of
    :func:`~.rigid.rigid_block` (the skew part negated: its diagonal -0.0), for r (k, 3) [m]."""
    for i in range(r.shape[0]):
        x, y, z = r[i, 0], r[i, 1], r[i, 2]
        q = row0 + 3 * i
        for a in range(3):
            for c in range(3):
                B[q + a, col0 + c] = 1.0 if a == c else 0.0
        B[q, col0 + 3], B[q, col0 + 4], B[q, col0 + 5] = -0.0, -(-z), -y
        B[q + 1, col0 + 3], B[q + 1, col0 + 4], B[q + 1, col0 + 5] = -z, -0.0, -(-x)
        B[q + 2, col0 + 3], B[q + 2, col0 + 4], B[q + 2, col0 + 5] = -(-y), -x, -0.0


@njit(cache=True)
def _skew_into(v, S):
    """S (k, 3, 3) = [v_i]x for v (k, 3): :func:`~.rigid.skew`'s entries (its zeros +0.0)."""
    for i in range(v.shape[0]):
        x, y, z = v[i, 0], v[i, 1], v[i, 2]
        S[i, 0, 0], S[i, 0, 1], S[i, 0, 2] = 0.0, -z, y
        S[i, 1, 0], S[i, 1, 1], S[i, 1, 2] = z, 0.0, -x
        S[i, 2, 0], S[i, 2, 1], S[i, 2, 2] = -y, x, 0.0


@njit(cache=True)
def _rigid_geometric(g, r, G, q0):
    """G[q0:q0 + 3, q0:q0 + 3] = sum_k [g_k]x [r_k]x for g, r (k, 3) (nodal residual [N], offsets
    [m]): the sums of ``np.einsum("kij,kjl->il", skew(g), skew(r))`` in its order, from 0.0 over
    the nodes k and, inside, j (every product, the skews' zeros included)."""
    k = g.shape[0]
    Sg = np.empty((k, 3, 3))
    Sr = np.empty((k, 3, 3))
    _skew_into(g, Sg)
    _skew_into(r, Sr)
    for i in range(3):
        for m in range(3):
            acc = 0.0
            for p in range(k):
                for j in range(3):
                    acc += Sg[p, i, j] * Sr[p, j, m]
            G[q0 + i, q0 + m] = acc


@njit(cache=True)
def _rigid_body(r, g, B, row0, col0, G, q0):
    """One rigid region's B rows (:func:`_rigid_rows`) and geometric block (:func:`_rigid_geometric`)."""
    _rigid_rows(r, B, row0, col0)
    _rigid_geometric(g, r, G, q0)


@njit(cache=True)
def _restrict_fill(data, a, dst_ff, B, yp, yc, ys, y_free, dst_fr, zp, zc, zs, z_all, dst_rf, y_rigid, Yrr):
    """J's values (nnz_J,) from A's on P (a, (nnz_P,)): the free-free gather (:func:`_gather`),
    then with rigid columns (B (n_R, m), m > 0) Y's free rows and Z into J and Y's rigid rows into
    Yrr (n_R * m,) (:func:`_rows_times`; (yp, yc, ys), (zp, zc, zs) the sub-matrices' CSR with
    their gather maps, y_free, z_all, y_rigid the rows, dst_fr, dst_rf J's places)."""
    _gather(data, dst_ff, a)
    if B.shape[1] > 0:
        _rows_times(yp, yc, ys, a, B, y_free, dst_fr, data)
        _rows_times(zp, zc, zs, a, B, z_all, dst_rf, data)
        _rows_times(yp, yc, ys, a, B, y_rigid, np.arange(y_rigid.shape[0] * B.shape[1]), Yrr)
