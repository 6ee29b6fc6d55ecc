"""The symbolic analysis of a supernodal Cholesky: ordering, elimination tree, supernodes and the
row structures of the factor, made once per sparsity pattern and kept.

Steps (Davis, "Direct Methods for Sparse Linear Systems", SIAM 2006, ch. 4 and 7; Liu, Ng & Peyton,
SIAM J. Matrix Anal. Appl. 14, 1993, for supernodes):

1. a fill-reducing ordering: SuperLU's multiple minimum degree on A^T + A (``MMD_AT_PLUS_A``,
   the same ordering the SciPy fallback uses) of the quotient graph of runs of columns with one
   pattern (a node's degrees of freedom), taken from a factorisation of a diagonally dominant
   matrix of that graph (so that it needs no pivoting);
2. the elimination tree of the permuted matrix and its postorder (which makes every supernode a
   run of consecutive columns); the ordering is the composition;
3. column counts of L from the row subtrees; fundamental supernodes (column j + 1 joins j's when
   j + 1 is j's parent, its only child, and its column has one entry fewer), then relaxed
   amalgamation: a supernode is merged with the child numbered just before it while the merged
   supernode keeps few explicit zeros (``RELAX``: (columns, largest zero fraction) pairs as in
   CHOLMOD's nrelax / zrelax defaults);
4. the row structure of each supernode, the panel offsets and the map from A's stored entries to
   the panel values.

With ``groups`` (the node of each degree of freedom, :meth:`DofMap.groups
<tongue_fem.integrators.rigid.DofMap.groups>`) steps 1-4 run on the pattern closed under node
blocks (every entry of a block (a, b) stored once one is): the matrices of one mesh then share one
analysis however their exact zeros fall (SciPy's sums drop them: a Newton matrix's first step
misses 16 entries of the ICP tongue's 169,920 that later steps have), and the factor of a matrix
depends on its node-block pattern alone (not on which pattern a run met first). Only the map of
step 4 is made per stored pattern.

Array conventions: the pattern is that of a CSC matrix A (n, n) with sorted indices; ``perm`` (n,)
maps permuted positions to original ones (A_perm = A[perm][:, perm]), ``iperm`` its inverse.
"""
from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from . import _kernels as K

RELAX = ((4, 1.0), (16, 0.8), (48, 0.1))  # merge while columns <= c and zero fraction <= z
_CACHE: "OrderedDict[bytes, Analysis]" = OrderedDict()
_CACHE_SIZE = 8
_LOCK = threading.Lock()


@dataclass(frozen=True)
class Analysis:
    """The kept symbolic factorisation of one pattern (module docstring).

    n : order; perm, iperm : (n,) int64; first : (ns + 1,) first column of each supernode;
    snode : (n,) supernode of each permuted column; rp, ri : row structures (ri[rp[s]:rp[s + 1]]);
    px : (ns + 1,) panel offsets in Lx (px[ns] = its length); amap : (nnz,) position in Lx of each
    stored entry of A (-1: an upper copy, not read); nnz_L : nonzeros of L (the lower trapezoids of
    the panels).
    """

    n: int
    perm: np.ndarray
    iperm: np.ndarray
    first: np.ndarray
    snode: np.ndarray
    rp: np.ndarray
    ri: np.ndarray
    px: np.ndarray
    amap: np.ndarray
    nnz_L: int

    @property
    def n_supernodes(self) -> int:
        return len(self.first) - 1


def pattern_key(A) -> bytes:
    """A digest of the CSC pattern of A (shape, indptr, indices): equal patterns with equal index
    dtypes, equal keys (an int32 and an int64 copy of one pattern are two keys of one analysis)."""
    h = hashlib.blake2b(digest_size=20)
    h.update(np.asarray(A.shape, np.int64).tobytes())
    for a in (A.indptr, A.indices):  # hashed as stored (no int64 copy), their dtype with them
        a = np.ascontiguousarray(a)
        if a.dtype not in (np.int32, np.int64):
            a = a.astype(np.int64)
        h.update(a.dtype.str.encode())
        h.update(memoryview(a).cast("B"))
    return h.digest()


def _cached(key: bytes, make) -> Analysis:
    """The kept analysis under ``key``, else ``make()`` kept (a small LRU)."""
    with _LOCK:
        hit = _CACHE.get(key)
        if hit is not None:
            _CACHE.move_to_end(key)
            return hit
    an = make()
    with _LOCK:
        _CACHE[key] = an
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    return an


def analyse(A, groups: np.ndarray | None = None) -> Analysis:
    """The symbolic analysis of the CSC matrix A (sorted indices), kept per pattern (a small LRU:
    a run refactorises the same pattern many times). groups : (n,) int64, the node of each row and
    column, or None: the analysis of A's pattern closed under node blocks (module docstring), with
    the assembly map of A's own pattern."""
    if groups is None:
        return _cached(pattern_key(A), lambda: _analyse(A))
    groups = np.ascontiguousarray(groups, np.int64)
    if groups.shape != (A.shape[0],):
        raise ValueError(f"groups: expected ({A.shape[0]},), got {groups.shape}")
    h = hashlib.blake2b(pattern_key(A), digest_size=20)
    h.update(groups.tobytes())

    def make() -> Analysis:
        C = _block_closure(A, groups)
        base = _cached(pattern_key(C), lambda: _analyse(C))
        if C.nnz == A.nnz:  # A's pattern is closed already: the same map
            return base
        amap = K._assembly_map(base.n, A.indptr.astype(np.int64), A.indices.astype(np.int64), base.iperm,
                               base.first, base.snode, base.rp, base.ri, base.px)
        amap.setflags(write=False)
        return replace(base, amap=amap)

    return _cached(h.digest(), make)


def _block_closure(A, groups: np.ndarray) -> sp.csc_matrix:
    """The pattern of A closed under node blocks (ones, CSC, sorted): entry (i, j) for every i of
    group a and j of group b where A has an entry in block (a, b)."""
    n = A.shape[0]
    _, g = np.unique(groups, return_inverse=True)
    Cp, Ci = K._block_closure(n, A.indptr.astype(np.int64), A.indices.astype(np.int64), g.astype(np.int64),
                              int(g.max()) + 1 if n else 0)
    return sp.csc_matrix((np.ones(len(Ci)), Ci, Cp), shape=A.shape)


def _symmetric_pattern(A) -> sp.csc_matrix:
    """The pattern of A + A^T as a CSC matrix of ones-or-twos, sorted (steps 1 and 2 read it)."""
    P = sp.csc_matrix((np.ones(A.nnz), A.indices, A.indptr), shape=A.shape)
    P = (P + P.T).tocsc()
    P.sort_indices()
    return P


def _ordering(P) -> np.ndarray:
    """SuperLU's MMD ordering on A^T + A (step 1; P its pattern, :func:`_symmetric_pattern`), as
    perm (new -> old), computed on the quotient graph of the column runs with identical patterns
    (a node's three degrees of freedom: about ten times fewer entries) and expanded run by run.
    SuperLU's perm_c gives the new position of each column, so the group order is its inverse."""
    import scipy.sparse.linalg as spla

    n = P.shape[0]
    group = K._column_runs(n, P.indptr.astype(np.int64), P.indices.astype(np.int64))
    ng = int(group[-1]) + 1 if n else 0
    G = sp.csc_matrix((np.ones(n), group, np.arange(n + 1)), shape=(ng, n))  # group x column
    Q = (G @ P @ G.T).tocsc()
    Q.data[:] = -1.0
    Q = (Q + sp.diags(np.full(ng, float(Q.getnnz(axis=0).max() + 2)))).tocsc()
    lu = spla.splu(Q, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
    order = np.argsort(np.asarray(lu.perm_c, np.int64))
    rank = np.empty(ng, np.int64)
    rank[order] = np.arange(ng, dtype=np.int64)
    return np.argsort(rank[group], kind="stable").astype(np.int64)


def _upper(P, perm):
    """The upper triangle of the symmetric pattern P permuted (P[perm][:, perm]) in CSC form,
    sorted (the kernels' input): (indptr, indices) int64."""
    n = P.shape[0]
    iperm = np.empty(n, np.int64)
    iperm[perm] = np.arange(n, dtype=np.int64)
    return K._permuted_upper(n, P.indptr.astype(np.int64), P.indices.astype(np.int64),
                             np.ascontiguousarray(perm, np.int64), iperm)


def _supernodes(parent: np.ndarray, count: np.ndarray) -> np.ndarray:
    """Fundamental supernodes, relaxed (step 3): the first column of each, as (ns + 1,) int64."""
    n = len(parent)
    nchild = np.bincount(parent[parent >= 0], minlength=n)
    starts = [0]
    for j in range(1, n):
        if not (parent[j - 1] == j and count[j - 1] == count[j] + 1 and nchild[j] == 1):
            starts.append(j)
    first = np.asarray(starts + [n], np.int64)
    # relaxed amalgamation: supernode s absorbs s - 1 when s - 1 is its child (adjacent in the postorder)
    ns = len(first) - 1
    cols = list(np.diff(first))
    rows = [int(count[first[s]]) for s in range(ns)]  # m_s: the count of the first column
    zeros = [0] * ns
    keep = [True] * ns
    prev = [s - 1 for s in range(ns)]  # the live supernode before s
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
        if any(k <= kc and z <= zc * total for kc, zc in RELAX):
            keep[c] = False
            cols[s], rows[s], zeros[s] = k, m, z
            prev[s] = prev[c]
    firsts = [int(first[s]) - (cols[s] - int(first[s + 1] - first[s])) for s in range(ns) if keep[s]]
    return np.asarray(firsts + [n], np.int64)


def _analyse(A) -> Analysis:
    A = sp.csc_matrix(A)
    A.sort_indices()
    n = A.shape[0]
    P = _symmetric_pattern(A)
    perm0 = _ordering(P)
    Ap, Ai = _upper(P, perm0)
    parent = K._etree(n, Ap, Ai)
    post = K._postorder(n, parent)
    perm = perm0[post]
    Ap, Ai = _upper(P, perm)
    parent = K._etree(n, Ap, Ai)
    count = K._column_counts(n, Ap, Ai, parent)
    first = _supernodes(parent, count)
    ns = len(first) - 1
    snode = np.repeat(np.arange(ns, dtype=np.int64), np.diff(first))
    last = first[1:] - 1
    sparent = np.where(parent[last] >= 0, snode[np.maximum(parent[last], 0)], -1).astype(np.int64)
    rp, ri = K._structures(n, Ap, Ai, first, snode, sparent)
    k = np.diff(first)
    m = np.diff(rp)
    px = np.zeros(ns + 1, np.int64)
    np.cumsum(k * m, out=px[1:])
    iperm = np.empty(n, np.int64)
    iperm[perm] = np.arange(n, dtype=np.int64)
    amap = K._assembly_map(n, A.indptr.astype(np.int64), A.indices.astype(np.int64), iperm, first, snode, rp, ri, px)
    nnz_L = int(np.sum(k * m - k * (k - 1) // 2))
    for a in (perm, iperm, first, snode, rp, ri, px, amap):
        a.setflags(write=False)
    return Analysis(n, perm, iperm, first, snode, rp, ri, px, amap, nnz_L)
