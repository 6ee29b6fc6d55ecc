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

from ._simd import dot8, dot8x4


@njit(cache=True)
def _column_of(n, Cp):
    """The column of each stored entry of a CSC matrix with column pointers Cp (Cp[n],) int64."""
    colof = np.empty(Cp[n], np.int64)
    for j in range(n):
        for q in range(Cp[j], Cp[j + 1]):
            colof[q] = j
    return colof


@njit(cache=True)
def _sort_ints(a):
    """Sort a (m,) int64 in place (heapsort). The kernels copy and sort by loops of their own, not
    by np.sort or an array-to-array slice assignment: numba compiles those two once in every
    process that meets them, about 4 s and 6 s on a 2.0 GHz core, and only these kernels did
    (integers sort to the same order by any method)."""
    m = len(a)
    for i in range(m // 2 - 1, -1, -1):
        _sift_down(a, i, m)
    for end in range(m - 1, 0, -1):
        v = a[0]
        a[0] = a[end]
        a[end] = v
        _sift_down(a, 0, end)


@njit(cache=True, inline="always")
def _sift_down(a, i, m):
    """Move a[i] down the max-heap a[:m] to its place."""
    v = a[i]
    while True:
        c = 2 * i + 1
        if c >= m:
            break
        if c + 1 < m and a[c + 1] > a[c]:
            c += 1
        if a[c] <= v:
            break
        a[i] = a[c]
        i = c
    a[i] = v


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
def _transpose(n, Ap, Ai):
    """The pattern of A^T (CSC (Ap, Ai) with sorted rows): (Tp, Ti), rows sorted in each column,
    by a stable counting sort of A's entries by row (column i of A^T holds the columns of A's row i
    in order)."""
    Tp, by_row = _bucket(Ai[:Ap[n]], n)
    return Tp, _column_of(n, Ap)[by_row]


@njit(cache=True)
def _permuted_upper(n, Pp, Pi, perm, iperm):
    """The upper triangle of a symmetric pattern (Pp, Pi: CSC, both triangles) permuted, P[perm][:,
    perm] (iperm the inverse of perm): (Up, Ui) CSC with sorted rows, by two stable counting sorts
    (the lower triangle bucketed by row while the new columns run in order, then by column)."""
    cnt = np.zeros(n + 1, np.int64)
    for q in range(Pp[n]):
        cnt[iperm[Pi[q]] + 1] += 1  # an upper bound of each new row's entries
    rp = np.cumsum(cnt)
    cols = np.empty(rp[n], np.int64)
    fill = rp[:n].copy()
    for b in range(n):  # new columns in order: each row's columns come out ascending
        j = perm[b]
        for q in range(Pp[j], Pp[j + 1]):
            a = iperm[Pi[q]]
            if a <= b:
                cols[fill[a]] = b
                fill[a] += 1
    cnt[:] = 0
    for a in range(n):
        for e in range(rp[a], fill[a]):
            cnt[cols[e] + 1] += 1
    Up = np.cumsum(cnt)
    Ui = np.empty(Up[n], np.int64)
    put = Up[:n].copy()
    for a in range(n):  # rows in order: each column's rows come out ascending
        for e in range(rp[a], fill[a]):
            b = cols[e]
            Ui[put[b]] = a
            put[b] += 1
    return Up, Ui


@njit(cache=True)
def _block_closure(n, Ap, Ai, g, ng):
    """The pattern of the CSC pattern (Ap, Ai) closed under node blocks: g (n,) the group of each
    row/column in [0, ng); entry (i, j) for every i of group a and j of group b where some entry
    of A lies in block (a, b). Returns (Cp, Ci) CSC, rows sorted in each column."""
    gp, members = _bucket(g, ng)  # the members of group a: members[gp[a]:gp[a + 1]], ascending
    mark = np.full(ng, -1, np.int64)
    blocks = np.empty(ng, np.int64)
    cnt = np.zeros(n + 1, np.int64)
    rows_of = []  # per group b: the rows of each of its columns
    for b in range(ng):
        nb = 0
        for e in range(gp[b], gp[b + 1]):
            j = members[e]
            for q in range(Ap[j], Ap[j + 1]):
                a = g[Ai[q]]
                if mark[a] != b:
                    mark[a] = b
                    blocks[nb] = a
                    nb += 1
        m = 0
        for t in range(nb):
            m += gp[blocks[t] + 1] - gp[blocks[t]]
        rows = np.empty(m, np.int64)
        m = 0
        for t in range(nb):
            a = blocks[t]
            for e in range(gp[a], gp[a + 1]):
                rows[m] = members[e]
                m += 1
        _sort_ints(rows)
        rows_of.append(rows)
        for e in range(gp[b], gp[b + 1]):
            cnt[members[e] + 1] = m
    Cp = np.cumsum(cnt)
    Ci = np.empty(Cp[n], np.int64)
    for b in range(ng):
        for e in range(gp[b], gp[b + 1]):
            j = members[e]
            rb = rows_of[b]
            for t in range(Cp[j + 1] - Cp[j]):
                Ci[Cp[j] + t] = rb[t]
    return Cp, Ci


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
    lp, li = _transpose(n, Ap, Ai)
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
        r = buf[:m].copy()
        _sort_ints(r)
        chunks.append(r)
        sizes[s] = m
    rp = np.zeros(ns + 1, np.int64)
    for s in range(ns):
        rp[s + 1] = rp[s] + sizes[s]
    ri = np.empty(rp[ns], np.int64)
    for s in range(ns):
        cs = chunks[s]
        for t in range(sizes[s]):
            ri[rp[s] + t] = cs[t]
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
def _symmetric_runs(n, Ap, Ai, g, ng, close):
    """The symmetric pattern the analysis reads, and its column runs: the pattern of A + A^T (Ap,
    Ai: CSC, sorted), closed under node blocks when ``close`` (g (n,) the group of each row/column
    in [0, ng): :func:`_block_closure`), with :func:`_column_runs` of it and the runs' quotient
    graph (:func:`_quotient`, the graph the ordering reads). Returns (Pp, Pi, runs, Qp, Qi);
    one compiled entry for the steps before the ordering (each entry costs a cache load at a
    process's first factorisation)."""
    tp, ti = _transpose(n, Ap, Ai)
    buf = np.empty(2 * Ap[n], np.int64)  # column j's union at buf[Ap[j] + tp[j]:], compacted below
    cnt = np.zeros(n + 1, np.int64)
    for j in range(n):  # the merge of column j of A and of A^T (both sorted)
        a, ae, b, be = Ap[j], Ap[j + 1], tp[j], tp[j + 1]
        o0 = Ap[j] + tp[j]
        o = o0
        while a < ae or b < be:
            if b >= be or (a < ae and Ai[a] < ti[b]):
                buf[o] = Ai[a]
                a += 1
            elif a >= ae or ti[b] < Ai[a]:
                buf[o] = ti[b]
                b += 1
            else:
                buf[o] = Ai[a]
                a += 1
                b += 1
            o += 1
        cnt[j + 1] = o - o0
    Sp = np.cumsum(cnt)
    Si = np.empty(Sp[n], np.int64)
    for j in range(n):
        o = Ap[j] + tp[j]
        for t in range(cnt[j + 1]):
            Si[Sp[j] + t] = buf[o + t]
    if close:
        Sp, Si = _block_closure(n, Sp, Si, g, ng)
    runs = _column_runs(n, Sp, Si)
    Qp, Qi = _quotient(n, Sp, Si, runs)
    return Sp, Si, runs, Qp, Qi


@njit(cache=True, inline="always")
def _quotient(n, Sp, Si, runs):
    """The pattern of the quotient graph of the runs (CSC, sorted): group h's column lists the
    groups of the rows of its first column (every column of a run has that pattern; runs are
    consecutive, so the groups of a sorted column come sorted). The pattern of SciPy's
    G S G^T with G the (groups x columns) incidence matrix of ``runs``."""
    ng = runs[n - 1] + 1 if n else 0
    Qp = np.zeros(ng + 1, np.int64)
    Qi = np.empty(Sp[n], np.int64)
    nq = 0
    h = -1
    for j in range(n):
        if runs[j] == h:
            continue
        h = runs[j]
        last = -1
        for p in range(Sp[j], Sp[j + 1]):
            r = runs[Si[p]]
            if r != last:
                Qi[nq] = r
                nq += 1
                last = r
        Qp[h + 1] = nq
    return Qp, Qi[:nq].copy()


@njit(cache=True)
def _supernodes(parent, count, relax_cols, relax_zero):
    """Fundamental supernodes, relaxed (Liu, Ng & Peyton 1993; the amalgamation of CHOLMOD's
    nrelax / zrelax): column j + 1 joins j's supernode when j + 1 is j's parent, its only child, and
    its column has one entry fewer; then supernode s absorbs the one numbered just before it when
    that is its child and the merged supernode keeps few explicit zeros (k <= relax_cols[r] and
    zeros <= relax_zero[r] x its entries for some r). Returns the first column of each, (ns + 1,)."""
    n = len(parent)
    nchild = np.zeros(n, np.int64)
    for j in range(n):
        if parent[j] >= 0:
            nchild[parent[j]] += 1
    first = np.empty(n + 1, np.int64)
    ns = 0
    if n:
        first[0] = 0
        ns = 1
    for j in range(1, n):
        if not (parent[j - 1] == j and count[j - 1] == count[j] + 1 and nchild[j] == 1):
            first[ns] = j
            ns += 1
    first[ns] = n
    cols = np.empty(ns, np.int64)
    rows = np.empty(ns, np.int64)
    zeros = np.zeros(ns, np.int64)
    keep = np.ones(ns, np.bool_)
    prev = np.empty(ns, np.int64)
    for s in range(ns):
        cols[s] = first[s + 1] - first[s]
        rows[s] = count[first[s]]
        prev[s] = s - 1
    for s in range(1, ns):
        c = prev[s]
        if c < 0:
            continue
        last_c = first[s] - 1
        if parent[last_c] < first[s] or parent[last_c] >= first[s] + cols[s]:
            continue  # not the child of s
        k = cols[c] + cols[s]
        m = cols[c] + rows[s]
        z = zeros[c] + zeros[s] + cols[c] * (m - rows[c])
        total = k * m - k * (k - 1) // 2
        merge = False
        for r in range(len(relax_cols)):
            if k <= relax_cols[r] and z <= relax_zero[r] * total:
                merge = True
        if merge:
            keep[c] = False
            cols[s] = k
            rows[s] = m
            zeros[s] = z
            prev[s] = prev[c]
    out = np.empty(ns + 1, np.int64)
    t = 0
    for s in range(ns):
        if keep[s]:
            out[t] = first[s] - (cols[s] - (first[s + 1] - first[s]))
            t += 1
    out[t] = n
    return out[:t + 1].copy()


@njit(cache=True)
def _inverse(perm):
    iperm = np.empty(len(perm), np.int64)
    for i in range(len(perm)):
        iperm[perm[i]] = i
    return iperm


@njit(cache=True)
def _fill(n, Pp, Pi, perm):
    """Nonzeros of the Cholesky factor (diagonal included) of the symmetric pattern (Pp, Pi: CSC,
    both triangles) in the order perm (new -> old): the column counts of the permuted pattern's
    elimination tree (:mod:`~tongue_fem.cholesky.ordering` compares candidate orderings by it)."""
    Up, Ui = _permuted_upper(n, Pp, Pi, perm, _inverse(perm))
    return np.sum(_column_counts(n, Up, Ui, _etree(n, Up, Ui)))


@njit(cache=True)
def _symbolic(n, Pp, Pi, perm0, Ap, Ai, relax_cols, relax_zero):
    """Steps 2-4 of the analysis (:mod:`~tongue_fem.cholesky.symbolic`) in one compiled entry: the
    elimination tree of the symmetric pattern (Pp, Pi) in the fill-reducing order perm0, its
    postorder composed into perm, the tree and column counts in that order, the relaxed
    supernodes, their row structures, the panel offsets and the assembly map of the CSC pattern
    (Ap, Ai) (a pattern inside (Pp, Pi)). Returns (perm, iperm, first, snode, rp, ri, px, amap)."""
    Up, Ui = _permuted_upper(n, Pp, Pi, perm0, _inverse(perm0))
    post = _postorder(n, _etree(n, Up, Ui))
    perm = perm0[post]
    iperm = _inverse(perm)
    Up, Ui = _permuted_upper(n, Pp, Pi, perm, iperm)
    parent = _etree(n, Up, Ui)
    count = _column_counts(n, Up, Ui, parent)
    first = _supernodes(parent, count, relax_cols, relax_zero)
    ns = len(first) - 1
    snode = np.empty(n, np.int64)
    for s in range(ns):
        snode[first[s]:first[s + 1]] = s
    sparent = np.full(ns, -1, np.int64)
    for s in range(ns):
        pl = parent[first[s + 1] - 1]
        if pl >= 0:
            sparent[s] = snode[pl]
    rp, ri = _structures(n, Up, Ui, first, snode, sparent)
    px = np.zeros(ns + 1, np.int64)
    for s in range(ns):
        px[s + 1] = px[s] + (first[s + 1] - first[s]) * (rp[s + 1] - rp[s])
    amap = _assembly_map(n, Ap, Ai, iperm, first, snode, rp, ri, px)
    return perm, iperm, first, snode, rp, ri, px, amap


@njit(cache=True, inline="always")
def _panel(Lx, base, m, k):
    """The Cholesky of one panel (m x k column-major at Lx[base]) by blocks of four columns: the
    block's columns right-looking among themselves, then each later column updated by the block's
    four in ascending order, in one expression (the order of a column-by-column right-looking loop,
    rounded term by term: the same bits, with a quarter of the passes over the panel). Returns -1,
    or the local column whose pivot was not positive."""
    for j0 in range(0, k, 4):
        nb = min(4, k - j0)
        for j in range(j0, j0 + nb):
            cj = Lx[base + j * m:base + (j + 1) * m]
            d = cj[j]
            if not d > 0.0:
                return j
            d = np.sqrt(d)
            cj[j] = d
            for i in range(j + 1, m):
                cj[i] /= d
            for jj in range(j + 1, j0 + nb):
                w = cj[jj]
                cjj = Lx[base + jj * m:base + (jj + 1) * m]
                for i in range(jj, m):
                    cjj[i] -= cj[i] * w
        if nb < 4:  # the last block: nothing after it
            continue
        jj = j0 + 4
        while jj + 4 <= k:  # four later columns at a time, sharing the block's loads
            _panel_tile(Lx, base, m, j0, jj)
            jj += 4
        while jj < k:
            c0 = Lx[base + j0 * m + jj:base + (j0 + 1) * m]
            c1 = Lx[base + (j0 + 1) * m + jj:base + (j0 + 2) * m]
            c2 = Lx[base + (j0 + 2) * m + jj:base + (j0 + 3) * m]
            c3 = Lx[base + (j0 + 3) * m + jj:base + (j0 + 4) * m]
            w0, w1, w2, w3 = c0[0], c1[0], c2[0], c3[0]
            cjj = Lx[base + jj * m + jj:base + (jj + 1) * m]
            for i in range(m - jj):
                cjj[i] = (((cjj[i] - c0[i] * w0) - c1[i] * w1) - c2[i] * w2) - c3[i] * w3
            jj += 1
    return -1


@njit(cache=True, inline="always")
def _panel_tile(Lx, base, m, j0, jj):
    """Columns jj..jj + 3 of a panel updated by its block j0..j0 + 3 (:func:`_panel`): each entry
    the expression of the column-at-a-time loop, cjj[i] = (((cjj[i] - c0 w0) - c1 w1) - c2 w2) - c3 w3
    (the same bits); the three top rows where the four columns' triangles differ first, then the
    rows below jj + 3 of all four in one pass over the block's columns."""
    o0, o1, o2, o3 = base + j0 * m, base + (j0 + 1) * m, base + (j0 + 2) * m, base + (j0 + 3) * m
    for t in range(3):  # column jj + t, rows jj + t .. jj + 2
        c = jj + t
        w0, w1, w2, w3 = Lx[o0 + c], Lx[o1 + c], Lx[o2 + c], Lx[o3 + c]
        oc = base + c * m
        for i in range(c, jj + 3):
            Lx[oc + i] = (((Lx[oc + i] - Lx[o0 + i] * w0) - Lx[o1 + i] * w1) - Lx[o2 + i] * w2) - Lx[o3 + i] * w3
    r = jj + 3
    c0 = Lx[o0 + r:o0 + m]
    c1 = Lx[o1 + r:o1 + m]
    c2 = Lx[o2 + r:o2 + m]
    c3 = Lx[o3 + r:o3 + m]
    d0 = Lx[base + jj * m + r:base + (jj + 1) * m]
    d1 = Lx[base + (jj + 1) * m + r:base + (jj + 2) * m]
    d2 = Lx[base + (jj + 2) * m + r:base + (jj + 3) * m]
    d3 = Lx[base + (jj + 3) * m + r:base + (jj + 4) * m]
    a0, a1, a2, a3 = Lx[o0 + jj], Lx[o1 + jj], Lx[o2 + jj], Lx[o3 + jj]
    b0, b1, b2, b3 = Lx[o0 + jj + 1], Lx[o1 + jj + 1], Lx[o2 + jj + 1], Lx[o3 + jj + 1]
    e0, e1, e2, e3 = Lx[o0 + jj + 2], Lx[o1 + jj + 2], Lx[o2 + jj + 2], Lx[o3 + jj + 2]
    g0, g1, g2, g3 = Lx[o0 + jj + 3], Lx[o1 + jj + 3], Lx[o2 + jj + 3], Lx[o3 + jj + 3]
    for i in range(m - r):
        y0, y1, y2, y3 = c0[i], c1[i], c2[i], c3[i]
        d0[i] = (((d0[i] - y0 * a0) - y1 * a1) - y2 * a2) - y3 * a3
        d1[i] = (((d1[i] - y0 * b0) - y1 * b1) - y2 * b2) - y3 * b3
        d2[i] = (((d2[i] - y0 * e0) - y1 * e1) - y2 * e2) - y3 * e3
        d3[i] = (((d3[i] - y0 * g0) - y1 * g1) - y2 * g2) - y3 * g3


@njit(cache=True, inline="always")
def _update(P, m, k, W):
    """The lower triangle of W = L21 L21^T (q x q column-major, q = m - k) of one factorised panel P
    (m x k column-major; L21 its rows k..m): W[i, a] = sum_p L21[i, p] L21[a, p] with p ascending
    (the sum of a column-by-column loop: the same bits), by blocks of four columns of W updated by
    four columns of L21 at a time, each entry's four terms in one expression (a register tile:
    the block's columns and four L21 columns per pass over the rows)."""
    q = m - k
    for a0 in range(0, q, 4):
        nb = min(4, q - a0)
        W[a0 * q:(a0 + nb) * q] = 0.0
        p = 0
        if nb == 4:
            W0 = W[a0 * q + a0:(a0 + 1) * q]
            W1 = W[(a0 + 1) * q + a0:(a0 + 2) * q]
            W2 = W[(a0 + 2) * q + a0:(a0 + 3) * q]
            W3 = W[(a0 + 3) * q + a0:(a0 + 4) * q]
            while p + 4 <= k:
                x0 = P[p * m + k + a0:(p + 1) * m]
                x1 = P[(p + 1) * m + k + a0:(p + 2) * m]
                x2 = P[(p + 2) * m + k + a0:(p + 3) * m]
                x3 = P[(p + 3) * m + k + a0:(p + 4) * m]
                u00, u01, u02, u03 = x0[0], x1[0], x2[0], x3[0]
                u10, u11, u12, u13 = x0[1], x1[1], x2[1], x3[1]
                u20, u21, u22, u23 = x0[2], x1[2], x2[2], x3[2]
                u30, u31, u32, u33 = x0[3], x1[3], x2[3], x3[3]
                for i in range(q - a0):
                    y0, y1, y2, y3 = x0[i], x1[i], x2[i], x3[i]
                    W0[i] = (((W0[i] + y0 * u00) + y1 * u01) + y2 * u02) + y3 * u03
                    W1[i] = (((W1[i] + y0 * u10) + y1 * u11) + y2 * u12) + y3 * u13
                    W2[i] = (((W2[i] + y0 * u20) + y1 * u21) + y2 * u22) + y3 * u23
                    W3[i] = (((W3[i] + y0 * u30) + y1 * u31) + y2 * u32) + y3 * u33
                p += 4
        while p < k:  # the columns of L21 left over (and the last, narrower block of W)
            x0 = P[p * m + k + a0:(p + 1) * m]
            for j in range(nb):
                w0 = x0[j]
                Wj = W[(a0 + j) * q + a0:(a0 + j + 1) * q]
                for i in range(q - a0):
                    Wj[i] += x0[i] * w0
            p += 1


@njit(cache=True)
def _factorise(n, Ax, amap, first, snode, rp, ri, px, Lx, W):
    """The numeric factorisation into Lx (right-looking by supernodes): assemble A, then for each
    supernode in order the Cholesky of its panel (:func:`_panel`), the update W = L21 L21^T (:func:`_update`; W a work array of at least
    max (m - k)^2 values) and its scatter into the ancestors' columns, L_anc -= W by row
    positions. Returns -1, or the permuted column whose pivot was not positive (A not positive
    definite). Every entry's sums run in the order of the plain column-by-column loop (the bits of
    the kernel before blocking; tests/test_supernodal_cholesky.py). Columns are taken as slice
    views, whose non-negative indices let the inner loops vectorise."""
    Lx[:] = 0.0
    for q in range(len(Ax)):
        if amap[q] >= 0:
            Lx[amap[q]] += Ax[q]
    ns = len(first) - 1
    rowpos = np.full(n, -1, np.int64)
    for s in range(ns):
        f, k = first[s], first[s + 1] - first[s]
        m, base = rp[s + 1] - rp[s], px[s]
        R = ri[rp[s]:rp[s + 1]]
        bad = _panel(Lx, base, m, k)
        if bad >= 0:
            return f + bad
        q = m - k
        if q == 0:
            continue
        _update(Lx[base:base + m * k], m, k, W)
        t_cur = -1
        for a in range(q):  # column R[k + a] of an ancestor t, rows R[k + a:]: L[i, c] -= W[i, a]
            c = R[k + a]
            t = snode[c]
            if t != t_cur:
                t_cur = t
                for e in range(rp[t], rp[t + 1]):
                    rowpos[ri[e]] = e - rp[t]
            mt = rp[t + 1] - rp[t]
            o = px[t] + (c - first[t]) * mt
            tcol = Lx[o:o + mt]
            Ra = R[k + a:m]
            Wa = W[a * q + a:(a + 1) * q]
            p0 = rowpos[Ra[0]]
            if rowpos[Ra[q - a - 1]] - p0 == q - a - 1:  # the rows are consecutive in t's structure
                tc = tcol[p0:p0 + q - a]
                for i in range(q - a):
                    tc[i] -= Wa[i]
            else:
                for i in range(q - a):
                    tcol[rowpos[Ra[i]]] -= Wa[i]
    return -1


@njit(cache=True, inline="always")
def _forward4(Lx, o0, m, j, ts):
    """Columns j..j+3 of a panel (column j at Lx[o0], column length m) in the forward substitution
    of :func:`_solve`: the 4 x 4 triangle row by row as the column loop orders it, then every row i
    below, ts[i] = (((ts[i] - L[i, j] x_j) - L[i, j+1] x_j+1) - L[i, j+2] x_j+2) - L[i, j+3] x_j+3:
    the column loop's four updates of that entry in its order (the same bits)."""
    o1 = o0 + m
    o2 = o1 + m
    o3 = o2 + m
    x0 = ts[j] / Lx[o0 + j]
    ts[j] = x0
    ts[j + 1] -= Lx[o0 + j + 1] * x0
    ts[j + 2] -= Lx[o0 + j + 2] * x0
    ts[j + 3] -= Lx[o0 + j + 3] * x0
    x1 = ts[j + 1] / Lx[o1 + j + 1]
    ts[j + 1] = x1
    ts[j + 2] -= Lx[o1 + j + 2] * x1
    ts[j + 3] -= Lx[o1 + j + 3] * x1
    x2 = ts[j + 2] / Lx[o2 + j + 2]
    ts[j + 2] = x2
    ts[j + 3] -= Lx[o2 + j + 3] * x2
    x3 = ts[j + 3] / Lx[o3 + j + 3]
    ts[j + 3] = x3
    r = j + 4
    c0 = Lx[o0 + r:o0 + m]
    c1 = Lx[o1 + r:o1 + m]
    c2 = Lx[o2 + r:o2 + m]
    c3 = Lx[o3 + r:o3 + m]
    tr = ts[r:m]
    for i in range(m - r):
        tr[i] = (((tr[i] - c0[i] * x0) - c1[i] * x1) - c2[i] * x2) - c3[i] * x3


@njit(cache=True)
def _solve(first, rp, ri, px, Lx, perm, B, X):
    """X[:, r] = A^-1 B[:, r] for each right-hand side r: y = B[perm], L y' = y, L^T z = y',
    X[perm] = z, both substitutions by the column-major panels Lx. For supernode s (columns
    f..f+k, rows R_s) a contiguous buffer t (m,) holds [y_s; the update of the rows below]:
    forward, column j of the panel is an axpy into t (t[j+1:] -= L[j+1:, j] x_j); backward, t holds
    [z_s; z gathered at the rows below]: first y'_j - L21[:, j] . t[k:] for the columns in memory
    order (a dot over the contiguous column in a fixed order, vectorised:
    :func:`~tongue_fem.cholesky._simd.dot8`), then the triangle L11^T from the last column,
    z_j = (that - L11[j+1:, j] . z[j+1:]) / L[j, j]. One pass over the factor per right-hand side,
    which reads each stored value once, forward within each panel (as the hardware prefetches).

    Four columns at a time where a panel has them (the same operations on every entry, so the
    same bits as the column-at-a-time loops: tests/test_cholesky_simd.py): forward,
    :func:`_forward4` updates the rows below the block by its four columns in one pass over t;
    backward, :func:`~tongue_fem.cholesky._simd.dot8x4` gives the block's four L21 dots in one pass
    over the buffer. B, X (n, nrhs) float64."""
    n, nrhs = B.shape
    ns = len(first) - 1
    y = np.empty(n)
    t = np.empty(n)
    for r in range(nrhs):
        for i in range(n):
            y[i] = B[perm[i], r]
        for s in range(ns):  # forward: L y' = y
            f, k = first[s], first[s + 1] - first[s]
            m, base = rp[s + 1] - rp[s], px[s]
            Rb = ri[rp[s] + k:rp[s + 1]]
            ts = t[:m]
            for i in range(k):
                ts[i] = y[f + i]
            ts[k:] = 0.0
            j = 0
            while j + 4 <= k:
                _forward4(Lx, base + j * m, m, j, ts)
                j += 4
            while j < k:
                cj = Lx[base + j * m + j:base + (j + 1) * m]
                xj = ts[j] / cj[0]
                ts[j] = xj
                tj = t[j + 1:m]
                cb = cj[1:]
                for i in range(m - j - 1):
                    tj[i] -= cb[i] * xj
                j += 1
            for i in range(k):
                y[f + i] = ts[i]
            tb = ts[k:]
            for i in range(m - k):
                y[Rb[i]] += tb[i]
        for s in range(ns - 1, -1, -1):  # backward: L^T z = y'
            f, k = first[s], first[s + 1] - first[s]
            m, base = rp[s + 1] - rp[s], px[s]
            Rb = ri[rp[s] + k:rp[s + 1]]
            ts = t[:m]
            tb = ts[k:]
            for i in range(m - k):
                tb[i] = y[Rb[i]]
            j = 0  # y'_j - L21[:, j] . z_below, the columns in memory order, four at a time
            while j + 4 <= k:
                o = base + j * m + k
                d0, d1, d2, d3 = dot8x4(Lx, o, o + m, o + 2 * m, o + 3 * m, m - k, tb)
                ts[j] = y[f + j] - d0
                ts[j + 1] = y[f + j + 1] - d1
                ts[j + 2] = y[f + j + 2] - d2
                ts[j + 3] = y[f + j + 3] - d3
                j += 4
            while j < k:
                ts[j] = y[f + j] - dot8(Lx[base + j * m + k:base + (j + 1) * m], tb)
                j += 1
            for j in range(k - 1, -1, -1):  # L11^T z = that, from the last column
                cj = Lx[base + j * m + j:base + j * m + k]
                ts[j] = (ts[j] - dot8(cj[1:], t[j + 1:k])) / cj[0]
            for i in range(k):
                y[f + i] = ts[i]
        for i in range(n):
            X[perm[i], r] = y[i]


@njit(cache=True)
def _solve_many(first, rp, ri, px, Lx, perm, B, X):
    """:func:`_solve` for several right-hand sides in one pass over the factor: each column of a
    panel, read once, serves every right-hand side in turn with :func:`_solve`'s operations in its
    order (the same bits as solving them one by one). The right-hand sides are rows of Y, T
    (nrhs, n), so each one's vectors stay contiguous. B, X (n, nrhs) float64."""
    n, nrhs = B.shape
    ns = len(first) - 1
    Y = np.empty((nrhs, n))
    T = np.empty((nrhs, n))
    for r in range(nrhs):
        for i in range(n):
            Y[r, i] = B[perm[i], r]
    for s in range(ns):  # forward: L Y' = Y
        f, k = first[s], first[s + 1] - first[s]
        m, base = rp[s + 1] - rp[s], px[s]
        Rb = ri[rp[s] + k:rp[s + 1]]
        for r in range(nrhs):
            for i in range(k):
                T[r, i] = Y[r, f + i]
            T[r, k:m] = 0.0
        for j in range(k):
            cj = Lx[base + j * m + j:base + (j + 1) * m]
            cb = cj[1:]
            for r in range(nrhs):
                tr = T[r]
                xj = tr[j] / cj[0]
                tr[j] = xj
                tj = tr[j + 1:m]
                for i in range(m - j - 1):
                    tj[i] -= cb[i] * xj
        for r in range(nrhs):
            yr, tr = Y[r], T[r]
            for i in range(k):
                yr[f + i] = tr[i]
            for i in range(m - k):
                yr[Rb[i]] += tr[k + i]
    for s in range(ns - 1, -1, -1):  # backward: L^T Z = Y'
        f, k = first[s], first[s + 1] - first[s]
        m, base = rp[s + 1] - rp[s], px[s]
        Rb = ri[rp[s] + k:rp[s + 1]]
        for r in range(nrhs):
            yr, tr = Y[r], T[r]
            for i in range(m - k):
                tr[k + i] = yr[Rb[i]]
        for j in range(k):
            cb = Lx[base + j * m + k:base + (j + 1) * m]
            for r in range(nrhs):
                tr = T[r]
                tr[j] = Y[r, f + j] - dot8(cb, tr[k:m])
        for j in range(k - 1, -1, -1):
            cj = Lx[base + j * m + j:base + j * m + k]
            cb = cj[1:]
            for r in range(nrhs):
                tr = T[r]
                tr[j] = (tr[j] - dot8(cb, tr[j + 1:k])) / cj[0]
        for r in range(nrhs):
            for i in range(k):
                Y[r, f + i] = T[r, i]
    for r in range(nrhs):
        for i in range(n):
            X[perm[i], r] = Y[r, i]
