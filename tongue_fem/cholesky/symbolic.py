"""The symbolic analysis of a supernodal Cholesky: ordering, elimination tree, supernodes and the
row structures of the factor, made once per sparsity pattern and kept.

Steps (Davis, "Direct Methods for Sparse Linear Systems", SIAM 2006, ch. 4 and 7; Liu, Ng & Peyton,
SIAM J. Matrix Anal. Appl. 14, 1993, for supernodes):

1. a fill-reducing ordering of the quotient graph of runs of columns with one pattern (a node's
   degrees of freedom): the better of SuperLU's multiple minimum degree on A^T + A and METIS's
   nested dissection by the fill they give (:mod:`~tongue_fem.cholesky.ordering`;
   ``TONGUE_FEM_ORDERING`` picks one);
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

Compiled entries: the kernels run as two of them, :func:`~tongue_fem.cholesky._kernels._symmetric_runs`
(the pattern of A + A^T, closed, its column runs and their quotient graph) before the ordering and
:func:`~tongue_fem.cholesky._kernels._symbolic` (steps 2-4) after it: each compiled entry costs a
numba cache load at a process's first factorisation (3-17 ms each here; ten entries made the first
analysis ~90 ms slower than the next).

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
from . import ordering as _ord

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
    ordering: str = "mmd"

    @property
    def n_supernodes(self) -> int:
        return len(self.first) - 1


def pattern_key(A) -> bytes:
    """A digest of the CSC pattern of A (shape, indptr, indices): equal patterns with equal index
    dtypes, equal keys (an int32 and an int64 copy of one pattern are two keys of one analysis).
    SHA-256 (OpenSSL's, with the processors' SHA instructions: ~1.5 GB/s here against BLAKE2b's
    ~0.55 GB/s; a new pattern's two digests took ~4 ms)."""
    h = hashlib.sha256()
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


def analyse(A, groups: np.ndarray | None = None, ordering: str | None = None) -> Analysis:
    """The symbolic analysis of the CSC matrix A (sorted indices), kept per pattern (a small LRU:
    a run refactorises the same pattern many times). groups : (n,) int64, the node of each row and
    column, or None: the analysis of A's pattern closed under node blocks (module docstring), with
    the assembly map of A's own pattern. ordering : "mmd", "nd", "auto" or None ("mmd"; the
    environment's ``TONGUE_FEM_ORDERING`` overrides it: :func:`.ordering.method`)."""
    A = sp.csc_matrix(A)
    if not A.has_sorted_indices:
        A = A.sorted_indices()
    n = A.shape[0]
    if groups is not None:
        groups = np.ascontiguousarray(groups, np.int64)
        if groups.shape != (n,):
            raise ValueError(f"groups: expected ({n},), got {groups.shape}")
    how = _ord.method(ordering)
    digest = _last_digest(A, groups, how)
    if digest is None:
        h = hashlib.sha256(pattern_key(A))
        if groups is not None:
            h.update(groups.tobytes())
        h.update(how.encode())
        digest = h.digest()
        _remember(A, groups, how, digest)

    def make() -> Analysis:
        Ap, Ai = A.indptr.astype(np.int64), A.indices.astype(np.int64)
        if groups is None:
            g, ng = np.zeros(n, np.int64), 1
        else:
            _, g = np.unique(groups, return_inverse=True)
            g, ng = g.astype(np.int64), int(g.max()) + 1 if n else 0
        Pp, Pi, runs, Qp, Qi = K._symmetric_runs(n, Ap, Ai, g, ng, groups is not None)
        hp = hashlib.sha256()
        hp.update(memoryview(Pp).cast("B"))
        hp.update(memoryview(Pi).cast("B"))
        hp.update(how.encode())
        first_map = []  # the assembly map comes with the analysis of the pattern's first matrix

        def base() -> Analysis:
            an = _analyse(n, Pp, Pi, runs, Ap, Ai, (Qp, Qi), how)
            first_map.append(True)
            return an

        an = _cached(b"P" + hp.digest(), base)
        if first_map:
            return an
        amap = K._assembly_map(n, Ap, Ai, an.iperm, an.first, an.snode, an.rp, an.ri, an.px)
        amap.setflags(write=False)
        return replace(an, amap=amap)

    return _cached(digest, make)


_LAST: list = []  # [(indptr, indices, groups, ordering, digest)] of the last pattern hashed (copies)


def _last_digest(A, groups, how: str) -> bytes | None:
    """The digest of A's pattern, ``groups`` and the ordering method when they equal the last ones
    hashed (a run's refactorisations: comparing the arrays costs ~0.1 ms where hashing them cost
    ~1 ms), else None."""
    with _LOCK:
        if not _LAST:
            return None
        p, i, g, h, digest = _LAST[0]
    same = (h == how and A.indptr.dtype == p.dtype and A.indices.dtype == i.dtype and len(A.indptr) == len(p)
            and len(A.indices) == len(i) and (g is None) == (groups is None)
            and np.array_equal(A.indptr, p) and np.array_equal(A.indices, i)
            and (g is None or np.array_equal(groups, g)))
    return digest if same else None


def _remember(A, groups, how: str, digest: bytes) -> None:
    with _LOCK:
        _LAST[:] = [(A.indptr.copy(), A.indices.copy(), None if groups is None else groups.copy(), how, digest)]


def quotient_matrix(n, Pp, Pi, group, quotient=None) -> sp.csc_matrix:
    """The matrix the ordering reads (:func:`.ordering.choose`: SuperLU's MMD orders it, METIS its
    off-diagonal graph): the quotient graph of the runs ``group`` of the pattern (Pp, Pi),
    -1 off the diagonal and (its largest column count + 1) on it (diagonally dominant: no pivoting),
    CSC with sorted indices. ``quotient`` (Qp, Qi): its pattern from the analysis kernel
    (:func:`~tongue_fem.cholesky._kernels._quotient`); None: SciPy's G P G^T (the reference)."""
    ng = int(group[-1]) + 1 if n else 0
    if quotient is None:
        P = sp.csc_matrix((np.ones(len(Pi)), Pi, Pp), shape=(n, n))
        G = sp.csc_matrix((np.ones(n), group, np.arange(n + 1)), shape=(ng, n))  # group x column
        Q = (G @ P @ G.T).tocsc()
        Q.data[:] = -1.0
        Q = (Q + sp.diags(np.full(ng, float(Q.getnnz(axis=0).max() + 2)))).tocsc()
        Q.sort_indices()
        return Q
    Qp, Qi = quotient
    col = np.repeat(np.arange(ng), np.diff(Qp))
    diag = Qi == col
    if np.count_nonzero(diag) != ng:  # a group without its diagonal: SciPy's sum adds one
        return quotient_matrix(n, Pp, Pi, group)
    data = np.full(len(Qi), -1.0)
    data[diag] += float(np.diff(Qp).max() + 2)  # -1 + (count + 2): the sum SciPy's makes
    idx = np.int32 if len(Qi) < 2 ** 31 - 1 else np.int64
    Q = sp.csc_matrix((data, Qi.astype(idx), Qp.astype(idx)), shape=(ng, ng))
    Q.has_sorted_indices = True
    return Q


def _ordering(n, Pp, Pi, group, quotient=None, how: str | None = None) -> tuple[np.ndarray, str]:
    """The fill-reducing ordering of step 1 as perm (new -> old) and its name: the order of the
    quotient graph of the column runs with identical patterns (``group``: a node's degrees of
    freedom, about ten times fewer entries; :func:`quotient_matrix`) by
    :func:`.ordering.choose` (``how``: "auto", "mmd" or "nd"; None: ``TONGUE_FEM_ORDERING``),
    expanded run by run."""
    ng = int(group[-1]) + 1 if n else 0
    order, name = _ord.choose(quotient_matrix(n, Pp, Pi, group, quotient), how)
    rank = np.empty(ng, np.int64)
    rank[order] = np.arange(ng, dtype=np.int64)
    return np.argsort(rank[group], kind="stable").astype(np.int64), name


def _analyse(n, Pp, Pi, runs, Ap, Ai, quotient=None, how: str | None = None) -> Analysis:
    """Steps 1-4 on the symmetric pattern (Pp, Pi) with its column runs (and their quotient
    graph's pattern, when known): the ordering (``how``, :func:`_ordering`), then one compiled kernel
    (:func:`~tongue_fem.cholesky._kernels._symbolic`), the assembly map being that of the CSC
    pattern (Ap, Ai)."""
    perm0, name = _ordering(n, Pp, Pi, runs, quotient, how)
    rc = np.array([c for c, _ in RELAX], np.int64)
    rz = np.array([z for _, z in RELAX], np.float64)
    perm, iperm, first, snode, rp, ri, px, amap = K._symbolic(n, Pp, Pi, perm0, Ap, Ai, rc, rz)
    k = np.diff(first)
    m = np.diff(rp)
    nnz_L = int(np.sum(k * m - k * (k - 1) // 2))
    for a in (perm, iperm, first, snode, rp, ri, px, amap):
        a.setflags(write=False)
    return Analysis(n, perm, iperm, first, snode, rp, ri, px, amap, nnz_L, name)
