"""numba kernels of the supernodal sparse Cholesky (private; the wrappers in
:mod:`~tongue_fem.cholesky.symbolic` and :mod:`~tongue_fem.cholesky.factor` only unpack).

Notation (Davis, "Direct Methods for Sparse Linear Systems", SIAM 2006, ch. 4): A (n, n) symmetric
in the permuted order, given by its upper triangle in CSC form (Ap, Ai: the rows i <= j of each
column j, sorted); L its Cholesky factor (A = L L^T); parent[j] the elimination tree. A supernode s
is a run of columns [f_s, f_s + k_s) sharing one row structure R_s (m_s sorted rows, the first k_s
being the columns themselves); its panel is column-major, m_s x k_s, at offset px[s] of one value
array Lx (zeros of relaxed supernodes stored). Every loop runs in a fixed order: the same matrix
gives the same bits.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _column_of(n, Cp):
    """The column of each stored entry of a CSC matrix with column pointers Cp (Cp[n],) int64."""
    colof = np.empty(Cp[n], np.int64)
    for j in range(n):
        for q in range(Cp[j], Cp[j + 1]):
            colof[q] = j
    return colof


@njit(cache=True)
def _bucket(keys, nb):
    """Stable counting sort of the indices q by keys[q] in [0, nb) (keys < 0: left out): returns
    (ptr (nb + 1,), order), the indices with key b being order[ptr[b]:ptr[b + 1]], ascending."""
    cnt = np.zeros(nb + 1, np.int64)
    for q in range(len(keys)):
        if keys[q] >= 0:
            cnt[keys[q] + 1] += 1
    ptr = np.cumsum(cnt)
    order = np.empty(ptr[nb], np.int64)
    fill = ptr[:nb].copy()
    for q in range(len(keys)):
        b = keys[q]
        if b >= 0:
            order[fill[b]] = q
            fill[b] += 1
    return ptr, order


@njit(cache=True)
def _column_runs(n, Ap, Ai):
    """Group of each column: runs of consecutive columns with identical row patterns (the degrees
    of freedom of one node of a finite-element matrix) share a group. Returns (n,) int64 group ids,
    numbered from 0 in column order."""
    group = np.empty(n, np.int64)
    g = 0
    for j in range(n):
        if j > 0:
            same = Ap[j + 1] - Ap[j] == Ap[j] - Ap[j - 1]
            if same:
                a, b = Ap[j - 1], Ap[j]
                for q in range(Ap[j + 1] - Ap[j]):
                    if Ai[a + q] != Ai[b + q]:
                        same = False
                        break
            if not same:
                g += 1
        group[j] = g
    return group


@njit(cache=True)
def _etree(n, Ap, Ai):
    """Elimination tree of A (Liu's algorithm with path compression, Davis 4.1): parent (n,) int64,
    -1 at roots."""
    parent = np.full(n, -1, np.int64)
    ancestor = np.full(n, -1, np.int64)
    for k in range(n):
        for p in range(Ap[k], Ap[k + 1]):
            i = Ai[p]
            while i != -1 and i < k:
                inext = ancestor[i]
                ancestor[i] = k
                if inext == -1:
                    parent[i] = k
                i = inext
    return parent


@njit(cache=True)
def _children(parent):
    """Children lists of the forest ``parent`` (-1 at roots) as linked lists in increasing order:
    the first child of node j is head[j], the next sibling of node c is nxt[c] (-1: none)."""
    n = len(parent)
    head = np.full(n, -1, np.int64)
    nxt = np.full(n, -1, np.int64)
    for j in range(n - 1, -1, -1):
        if parent[j] != -1:
            nxt[j] = head[parent[j]]
            head[parent[j]] = j
    return head, nxt


@njit(cache=True)
def _postorder(n, parent):
    """A postorder of the forest ``parent`` (children in increasing order, Davis 4.3): post (n,),
    post[k] = the node numbered k."""
    head, nxt = _children(parent)
    post = np.empty(n, np.int64)
    stack = np.empty(n, np.int64)
    k = 0
    for j in range(n):
        if parent[j] != -1:
            continue
        top = 0
        stack[0] = j
        while top >= 0:
            p = stack[top]
            i = head[p]
            if i == -1:
                top -= 1
                post[k] = p
                k += 1
            else:
                head[p] = nxt[i]
                top += 1
                stack[top] = i
    return post


@njit(cache=True)
def _column_counts(n, Ap, Ai, parent):
    """Nonzeros per column of L (diagonal included) by the row subtrees of the etree: row k of L
    is the set of nodes reached from the rows i < k of A's column k up the tree to k (Davis 4.4).
    O(nnz(L))."""
    count = np.ones(n, np.int64)
    mark = np.full(n, -1, np.int64)
    for k in range(n):
        mark[k] = k
        for p in range(Ap[k], Ap[k + 1]):
            i = Ai[p]
            while i < k and mark[i] != k:
                count[i] += 1
                mark[i] = k
                i = parent[i]
    return count


@njit(cache=True, inline="always")
def _add_rows(rows, s, mark, buf, m):
    """Append to buf[m:] the rows not yet marked for supernode s, marking them; returns the new m."""
    for i in rows:
        if mark[i] != s:
            mark[i] = s
            buf[m] = i
            m += 1
    return m


@njit(cache=True)
def _structures(n, Ap, Ai, first, snode, sparent):
    """Row structures R_s of the supernodes (postordered, columns [first[s], first[s+1])): the
    columns of s, the rows of A below them and the rows of the children's structures below their
    own columns (Davis 4.5 by supernodes). Returns (rp, ri): R_s = ri[rp[s]:rp[s + 1]], sorted."""
    ns = len(first) - 1
    head, nxt = _children(sparent)  # children precede their parent in a postorder
    mark = np.full(n, -1, np.int64)
    # A's lower rows by column: row i of the upper triangle of column j is row j of column i
    # (entries bucketed by their row, in column order: column i of the lower triangle, rows j >= i)
    lp, by_row = _bucket(Ai[:Ap[n]], n)
    li = _column_of(n, Ap)[by_row]
    sizes = np.empty(ns, np.int64)
    buf = np.empty(n, np.int64)
    chunks = []
    for s in range(ns):
        f, l = first[s], first[s + 1]
        m = 0
        for j in range(f, l):
            mark[j] = s
            buf[m] = j
            m += 1
        for j in range(f, l):
            m = _add_rows(li[lp[j]:lp[j + 1]], s, mark, buf, m)
        c = head[s]
        while c != -1:
            m = _add_rows(chunks[c][first[c + 1] - first[c]:], s, mark, buf, m)  # below the child's columns
            c = nxt[c]
        r = np.sort(buf[:m])
        chunks.append(r)
        sizes[s] = m
    rp = np.zeros(ns + 1, np.int64)
    for s in range(ns):
        rp[s + 1] = rp[s] + sizes[s]
    ri = np.empty(rp[ns], np.int64)
    for s in range(ns):
        ri[rp[s]:rp[s + 1]] = chunks[s]
    return rp, ri


@njit(cache=True)
def _assembly_map(n, Cp, Ci, iperm, first, snode, rp, ri, px):
    """Position in Lx of each stored entry (i, j) of the original CSC matrix (Cp, Ci) whose
    permuted position (iperm[i], iperm[j]) is on or below the diagonal; -1 for the others (the
    upper copies of a symmetric matrix)."""
    rowpos = np.full(n, -1, np.int64)
    nnz = Cp[n]
    amap = np.full(nnz, -1, np.int64)
    colof = _column_of(n, Cp)
    # entries on or below the permuted diagonal, grouped by the supernode of their permuted column
    ns = len(first) - 1
    key = np.full(nnz, -1, np.int64)
    for q in range(nnz):
        a, b = iperm[Ci[q]], iperm[colof[q]]
        if a >= b:
            key[q] = snode[b]
    start, order = _bucket(key, ns)
    for s in range(ns):
        m = rp[s + 1] - rp[s]
        for t in range(m):
            rowpos[ri[rp[s] + t]] = t
        for e in range(start[s], start[s + 1]):
            q = order[e]
            a, b = iperm[Ci[q]], iperm[colof[q]]
            amap[q] = px[s] + (b - first[s]) * m + rowpos[a]
    return amap


@njit(cache=True)
def _factorise(n, Ax, amap, first, snode, rp, ri, px, Lx, LT):
    """The numeric factorisation into Lx (right-looking by supernodes): assemble A, then for each
    supernode in order the column Cholesky of its panel, its row-major copy into LT (the backward
    solve's layout) and the update of its ancestors, L_anc -= L21 L21^T scattered by row positions. Returns -1, or the permuted column whose pivot
    was not positive (A not positive definite). Columns are taken as slice views, whose
    non-negative indices let the inner loops vectorise."""
    Lx[:] = 0.0
    for q in range(len(Ax)):
        if amap[q] >= 0:
            Lx[amap[q]] += Ax[q]
    ns = len(first) - 1
    rowpos = np.full(n, -1, np.int64)
    tmp = np.empty(n)
    for s in range(ns):
        f, k = first[s], first[s + 1] - first[s]
        m, base = rp[s + 1] - rp[s], px[s]
        R = ri[rp[s]:rp[s + 1]]
        for j in range(k):  # column Cholesky inside the panel
            cj = Lx[base + j * m:base + (j + 1) * m]
            d = cj[j]
            if not d > 0.0:
                return f + j
            d = np.sqrt(d)
            cj[j] = d
            for i in range(j + 1, m):
                cj[i] /= d
            for jj in range(j + 1, k):
                w = cj[jj]
                cjj = Lx[base + jj * m:base + (jj + 1) * m]
                for i in range(jj, m):
                    cjj[i] -= cj[i] * w
        for a in range(m):  # the final panel, row-major (panels are final once factorised)
            row = LT[base + a * k:base + (a + 1) * k]
            for j in range(min(a + 1, k)):
                row[j] = Lx[base + j * m + a]
        t_cur = -1
        for a in range(k, m):  # column R[a] of an ancestor: L[i, c] -= sum_p L[i, p] L[c, p]
            c = R[a]
            t = snode[c]
            if t != t_cur:
                t_cur = t
                for q in range(rp[t], rp[t + 1]):
                    rowpos[ri[q]] = q - rp[t]
            mt = rp[t + 1] - rp[t]
            o = px[t] + (c - first[t]) * mt
            tcol = Lx[o:o + mt]
            u = tmp[a:m]
            u[:] = 0.0
            for p in range(k):
                cp = Lx[base + p * m + a:base + (p + 1) * m]
                w = cp[0]
                for i in range(m - a):
                    u[i] += cp[i] * w
            Ra = R[a:m]
            for i in range(m - a):
                tcol[rowpos[Ra[i]]] -= u[i]
    return -1


@njit(cache=True)
def _solve(first, rp, ri, px, Lx, LT, perm, B, X):
    """X[:, r] = A^-1 B[:, r] for each right-hand side r: y = B[perm], L y' = y (by the
    column-major panels Lx), L^T z = y' (by the row-major copy LT: axpy over a panel's columns),
    X[perm] = z. B, X (n, nrhs) float64 (one right-hand side at a time: :func:`_solve_many` runs
    several in one pass)."""
    n, nrhs = B.shape
    ns = len(first) - 1
    y = np.empty(n)
    tmp = np.empty(n)
    acc_buf = np.empty(n)
    for r in range(nrhs):
        for i in range(n):
            y[i] = B[perm[i], r]
        for s in range(ns):  # forward: L y' = y
            f, k = first[s], first[s + 1] - first[s]
            m, base = rp[s + 1] - rp[s], px[s]
            R = ri[rp[s]:rp[s + 1]]
            ys = y[f:f + k]
            u = tmp[:m - k]
            u[:] = 0.0
            for j in range(k):
                cj = Lx[base + j * m:base + (j + 1) * m]
                xj = ys[j] / cj[j]
                ys[j] = xj
                for i in range(j + 1, k):
                    ys[i] -= cj[i] * xj
                cb = cj[k:]
                for i in range(m - k):
                    u[i] += cb[i] * xj
            Rb = R[k:]
            for i in range(m - k):
                y[Rb[i]] -= u[i]
        for s in range(ns - 1, -1, -1):  # backward: L^T z = y', by rows of the row-major copy
            f, k = first[s], first[s + 1] - first[s]
            m, base = rp[s + 1] - rp[s], px[s]
            Rb = ri[rp[s] + k:rp[s + 1]]
            acc = acc_buf[:k]
            ys = y[f:f + k]
            acc[:] = ys
            for i in range(m - k):  # acc -= L21^T g, row by row (axpy over the k columns)
                gi = y[Rb[i]]
                row = LT[base + (k + i) * k:base + (k + i + 1) * k]
                for j in range(k):
                    acc[j] -= row[j] * gi
            for j in range(k - 1, -1, -1):  # L11^T z = acc, column j of L11^T = row j of L11
                row = LT[base + j * k:base + j * k + j + 1]
                zj = acc[j] / row[j]
                acc[j] = zj
                for i in range(j):
                    acc[i] -= row[i] * zj
            ys[:] = acc
        for i in range(n):
            X[perm[i], r] = y[i]


@njit(cache=True)
def _solve_many(first, rp, ri, px, Lx, LT, perm, B, X):
    """:func:`_solve` for several right-hand sides in one pass over the factor: the inner loops
    run over the right-hand sides (rows of Y (n, nrhs), contiguous). B, X (n, nrhs) float64."""
    n, nrhs = B.shape
    ns = len(first) - 1
    Y = np.empty((n, nrhs))
    T = np.empty((n, nrhs))
    xj = np.empty(nrhs)
    for i in range(n):
        Y[i, :] = B[perm[i], :]
    for s in range(ns):  # forward: L Y' = Y
        f, k = first[s], first[s + 1] - first[s]
        m, base = rp[s + 1] - rp[s], px[s]
        Rb = ri[rp[s] + k:rp[s + 1]]
        U = T[:m - k]
        U[:, :] = 0.0
        for j in range(k):
            cj = Lx[base + j * m:base + (j + 1) * m]
            d = cj[j]
            yj = Y[f + j]
            for r in range(nrhs):
                xj[r] = yj[r] / d
                yj[r] = xj[r]
            for i in range(j + 1, k):
                w = cj[i]
                yi = Y[f + i]
                for r in range(nrhs):
                    yi[r] -= w * xj[r]
            for i in range(m - k):
                w = cj[k + i]
                ui = U[i]
                for r in range(nrhs):
                    ui[r] += w * xj[r]
        for i in range(m - k):
            yi = Y[Rb[i]]
            ui = U[i]
            for r in range(nrhs):
                yi[r] -= ui[r]
    for s in range(ns - 1, -1, -1):  # backward: L^T Z = Y', by rows of the row-major copy
        f, k = first[s], first[s + 1] - first[s]
        m, base = rp[s + 1] - rp[s], px[s]
        Rb = ri[rp[s] + k:rp[s + 1]]
        A = T[:k]
        A[:, :] = Y[f:f + k, :]
        for i in range(m - k):
            g = Y[Rb[i]]
            row = LT[base + (k + i) * k:base + (k + i + 1) * k]
            for j in range(k):
                w = row[j]
                aj = A[j]
                for r in range(nrhs):
                    aj[r] -= w * g[r]
        for j in range(k - 1, -1, -1):
            row = LT[base + j * k:base + j * k + j + 1]
            aj = A[j]
            for r in range(nrhs):
                aj[r] /= row[j]
            for i in range(j):
                w = row[i]
                ai = A[i]
                for r in range(nrhs):
                    ai[r] -= w * aj[r]
        Y[f:f + k, :] = A
    for i in range(n):
        X[perm[i], :] = Y[i, :]
