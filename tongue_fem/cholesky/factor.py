"""The numeric supernodal Cholesky factor A = P^T L L^T P of a sparse SPD matrix, and its solves.

The symbolic analysis (:mod:`~tongue_fem.cholesky.symbolic`) is kept per sparsity pattern, so a
run that refactorises the same pattern (the damping operator at a new step, the Newton matrix at
new coefficients, the equilibrium's stiffness at a new iterate) pays only the numeric part: the
assembly of A's values into the panels by a kept map and the right-looking factorisation by
supernodes. The solve runs the supernodal forward and backward substitutions. Every loop has a
fixed order (no BLAS, no threads): the same matrix gives the same bits on any machine setting.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from . import _kernels as K
from .symbolic import Analysis, analyse


class NotPositiveDefinite(ValueError):
    """A pivot of the factorisation was not positive: the matrix is not (numerically) SPD."""


class SupernodalCholesky:
    """The Cholesky factor of a symmetric positive definite sparse matrix.

    Parameters
    ----------
    A : (n, n) sparse, symmetric (both triangles stored, or either: only the entries on or below
        the diagonal of the permuted matrix are read, which for a symmetric matrix is one copy of
        each pair)

    groups : (n,) int64, the node of each row and column (:meth:`DofMap.groups
        <tongue_fem.integrators.rigid.DofMap.groups>`), or None: the analysis of the pattern closed
        under node blocks, which the matrices of one mesh share (:mod:`~tongue_fem.cholesky.symbolic`)

    ordering : "mmd", "nd", "auto" or None ("mmd"), the fill-reducing ordering of the analysis
        (:mod:`~tongue_fem.cholesky.ordering`; ``TONGUE_FEM_ORDERING`` overrides it)

    Raises NotPositiveDefinite (a ValueError) naming the original row/column of the failed pivot.
    """

    def __init__(self, A, groups=None, ordering: str | None = None):
        A = sp.csc_matrix(A)
        if A.shape[0] != A.shape[1]:
            raise ValueError(f"the Cholesky factor needs a square matrix, got {A.shape}")
        if not A.has_sorted_indices:
            A = A.sorted_indices()
        self.n = A.shape[0]
        self.analysis: Analysis = analyse(A, groups, ordering)
        an = self.analysis
        self.Lx = np.empty(int(an.px[-1]))  # panels, column-major
        q = np.diff(an.rp) - np.diff(an.first)  # rows below each supernode's columns
        W = np.empty(int(np.max(q * q)) if len(q) else 0)  # the update of one supernode (q x q)
        bad = K._factorise(an.n, np.ascontiguousarray(A.data, dtype=np.float64), an.amap, an.first, an.snode,
                           an.rp, an.ri, an.px, self.Lx, W)
        if bad >= 0:
            raise NotPositiveDefinite(f"the matrix is not positive definite (pivot of row {int(an.perm[bad])} "
                                      f"is not positive)")

    @property
    def nnz(self) -> int:
        """Nonzeros of L (stored explicit zeros of relaxed supernodes included)."""
        return self.analysis.nnz_L

    def solve(self, b: np.ndarray) -> np.ndarray:
        """A^-1 b for b (n,) or (n, m) float64; a new array of b's shape."""
        b = np.asarray(b, dtype=np.float64)
        B = b.reshape(self.n, -1)
        X = np.empty_like(B)
        an = self.analysis
        if B.shape[1] == 1:
            K._solve(an.first, an.rp, an.ri, an.px, self.Lx, an.perm, B, X)
        else:
            K._solve_many(an.first, an.rp, an.ri, an.px, self.Lx, an.perm, np.ascontiguousarray(B), X)
        return X.reshape(b.shape)
