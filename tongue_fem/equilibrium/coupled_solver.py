"""Solves with the equilibrium's exact Jacobian: a sparse LU plus a low-rank update (Woodbury).

The Jacobian of the steady-state residual is J = K + U W^T: K (n, n) sparse (elements, springs,
fibers, contact, the rigid regions' geometric block), and one rank-one term per muscle whose
activation moves with the forces (U, W (n, k), :mod:`tongue_fem.equilibrium.stiffening`). K is
factorised once (SuperLU, the options of the implicit integrators); then, by the
Sherman-Morrison-Woodbury identity,

    J^-1 b   = y - Z (I + W^T Z)^-1 W^T y,       y = K^-1 b,     Z = K^-1 U
    J^-T b   = y' - Z' (I + U^T Z')^-1 U^T y',   y' = K^-T b,    Z' = K^-T W

(k extra solves with the factors, done once per factorisation and direction), so Newton keeps its
quadratic convergence and the adjoint K^T psi = dJ/dx is exact with the same factors.

The factors of K: K is symmetric at an equilibrium and nearly so along Newton's path (the rigid
regions' geometric block is symmetric only where the forces balance; relative asymmetry 1e-7 to
1e-10 measured on the paper scenes) and positive definite there. So K's symmetric part
S = (K + K^T) / 2 is factorised by a sparse Cholesky (the package's supernodal one, analysed by
node blocks, ``groups``; cholespy on request: :mod:`~tongue_fem.integrators.factorisation`;
on the ICP tongue a solve takes 0.6-0.8 ms against SuperLU's 2.3 ms, the numeric factorisation
~22 ms, one core) when K is symmetric to ``ASYMMETRY_LIMIT`` of its largest entry;
K^-1 b is then S^-1 b refined on K (x <- x + S^-1 (b - K x)) to ``REFINE_RTOL``, exact as the LU
solve is (K symmetric: no refinement). GMRES's preconditioner (:meth:`precondition`) is the exact
inverse of the nearby S + U W^T: the Woodbury identity with S^-1 unrefined, Z_S = S^-1 U (a fixed
linear map near J^-1 is all it needs; one multi-right-hand-side solve where the refined Z = K^-1 U
of :meth:`solve` takes one per refinement step, ~5 on the ICP tongue). Where S is not positive
definite or K too far from symmetric, or where the refinement does not contract, SuperLU
factorises K.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse.linalg as spla

from ..errors import SimulationError
from ..cholesky import NotPositiveDefinite
from ..integrators.factorisation import HAVE_CHOLESKY, _Cholesky, symmetric_part_on_pattern

ASYMMETRY_LIMIT = 1e-4  # |K - K^T|_max / |K|_max below which the Cholesky of S is used
EXACT_SYMMETRY = 1e-14  # below this K is taken as symmetric (no refinement)
REFINE_RTOL = 1e-13  # |b - K x| / |b| of a refined solve
REFINE_STEPS = 12


def _asymmetry_and_symmetric_part(K) -> tuple:
    """(max |K - K^T| / max |K| (NaN with a NaN entry), (K + K^T) / 2 CSC) of a CSC matrix K.

    Where K's pattern is symmetric (a kept-pattern Jacobian), S is kept on K's own pattern, stored
    zeros included (:func:`~tongue_fem.integrators.factorisation.symmetric_part_on_pattern`: the
    values of SciPy's sums), so every S of one pattern shares one analysis; otherwise SciPy's sums,
    which drop exact zeros."""
    on_pattern = symmetric_part_on_pattern(K)
    if on_pattern is not None:
        dmax, amax, nan, S = on_pattern
        return (np.nan if nan else (dmax / amax if (dmax > 0 and amax > 0) else 0.0)), S
    big = float(np.max(np.abs(K.data))) if K.nnz else 0.0
    D = (K - K.T).tocsc()
    asym = float(np.max(np.abs(D.data))) / big if (D.nnz and big > 0) else 0.0
    return asym, ((K + K.T) * 0.5).tocsc()


class CoupledSolver:
    """Solver of (K + U W^T) q = b and of its transpose (module docstring).

    K : (n, n) sparse CSC [N/m]; U, W : (n, k) float64 or None (k = 0: K alone); groups : (n,)
    int64, the node of each dof (DofMap.groups: the supernodal Cholesky's node blocks) or None.
    Raises SimulationError (status "error") when K is singular.
    """

    groups = None  # (the default of a solver pickled before it had groups)
    _pfwd = None  # (and before it kept the preconditioner's Woodbury columns: made at first use)
    _padj = None

    def __init__(self, K, U: np.ndarray | None = None, W: np.ndarray | None = None, groups=None):
        self.groups = groups
        self.n = K.shape[0]
        self.U = np.zeros((self.n, 0)) if U is None else np.asarray(U, float).reshape(self.n, -1)
        self.W = np.zeros((self.n, 0)) if W is None else np.asarray(W, float).reshape(self.n, -1)
        self.k = self.U.shape[1]
        self._K = K.tocsc()  # kept for a checkpoint: the factors are rebuilt from it, bit for bit
        self._lu_only = False  # set when the refinement did not contract (kept by a checkpoint)
        self._setup()
        self._fwd = None  # (Z, C) of J^-1
        self._adj = None  # (Z', C') of J^-T
        self._pfwd = None  # (Z_S, C_S) of the preconditioner (S + U W^T)^-1
        self._padj = None  # (Z'_S, C'_S) of its transpose (S + W U^T)^-1

    def _setup(self) -> None:
        """Factorise K: the Cholesky of its symmetric part where it fits, else SuperLU (module docstring)."""
        self._lu, self._chol, self._asym = None, None, 0.0
        if not self.n:
            return
        K = self._K
        if HAVE_CHOLESKY and not self._lu_only:
            asym, S = _asymmetry_and_symmetric_part(K)
            if asym <= ASYMMETRY_LIMIT:
                try:
                    self._chol = _Cholesky(K if asym == 0.0 else S, self.groups)
                    self._asym = asym
                    return
                except NotPositiveDefinite:  # SuperLU
                    self._chol = None
        self._lu = self._factorise(K)

    @staticmethod
    def _factorise(K):
        try:
            return spla.splu(K, permc_spec="MMD_AT_PLUS_A", options=dict(SymmetricMode=True))
        except RuntimeError as exc:
            raise SimulationError(f"equilibrium: the stiffness matrix is singular ({exc}); is a part of the "
                                  f"model unconstrained (a static solve needs fixed nodes or springs)?",
                                  status="error") from exc

    def __getstate__(self) -> dict:
        """Pickle (restart files) without the factor objects (SuperLU, cholespy), which cannot be pickled."""
        d = dict(self.__dict__)
        d["_lu"] = None
        d["_chol"] = None
        return d

    def __setstate__(self, d: dict) -> None:
        self.__dict__.update(d)
        # the same matrix gives the same factors: a resumed run equals a straight one
        self._setup()

    def _s_solve(self, b):
        """S^-1 b (b (n,) or (n, m)) with the Cholesky factors."""
        return self._chol.solve(b)

    def _k_solve(self, b, trans: str = "N"):
        if self.n == 0:
            return np.zeros_like(b)
        if self._chol is None:
            return self._lu.solve(np.ascontiguousarray(b), trans=trans)
        x = self._s_solve(b)
        if self._asym <= EXACT_SYMMETRY:
            return x
        A = self._K if trans == "N" else self._K.T
        nb = np.linalg.norm(b, axis=0)
        for _ in range(REFINE_STEPS):  # iterative refinement on K (module docstring)
            r = b - A @ x
            if np.all(np.linalg.norm(r, axis=0) <= REFINE_RTOL * nb):
                return x
            x = x + self._s_solve(r)
        # did not contract: SuperLU on K from here on
        self._chol, self._lu_only = None, True
        self._lu = self._factorise(self._K)
        self._fwd = self._adj = None
        return self._lu.solve(np.ascontiguousarray(b), trans=trans)

    def precondition(self, b: np.ndarray) -> np.ndarray:
        """A fixed linear map near (K + U W^T)^-1 for GMRES: (S + U W^T)^-1 b by the Cholesky of S
        unrefined and the Woodbury identity (module docstring); the exact solve where K is symmetric
        or factorised by SuperLU."""
        if self._chol is None or self._asym <= EXACT_SYMMETRY:
            return self.solve(b)
        y = self._s_solve(b)
        if self.k == 0:
            return y
        if self._pfwd is None:
            Z = self._s_solve(self.U)
            self._pfwd = (Z, np.eye(self.k) + self.W.T @ Z)
        Z, C = self._pfwd
        return y - Z @ np.linalg.solve(C, self.W.T @ y)

    def precondition_transpose(self, b: np.ndarray) -> np.ndarray:
        """The transpose's counterpart of :meth:`precondition`."""
        if self._chol is None or self._asym <= EXACT_SYMMETRY:
            return self.solve_transpose(b)
        y = self._s_solve(b)
        if self.k == 0:
            return y
        if self._padj is None:
            Z = self._s_solve(self.W)  # S symmetric: S^-T = S^-1
            self._padj = (Z, np.eye(self.k) + self.U.T @ Z)
        Z, C = self._padj
        return y - Z @ np.linalg.solve(C, self.U.T @ y)

    def _forward(self):
        if self._fwd is None:
            Z = self._k_solve(self.U)
            self._fwd = (Z, np.eye(self.k) + self.W.T @ Z)
        return self._fwd

    def _adjoint(self):
        if self._adj is None:
            Z = self._k_solve(self.W, "T")
            self._adj = (Z, np.eye(self.k) + self.U.T @ Z)
        return self._adj

    def solve(self, b: np.ndarray) -> np.ndarray:
        """(K + U W^T)^-1 b, b (n,)."""
        y = self._k_solve(b)
        if self.k == 0:
            return y
        Z, C = self._forward()
        return y - Z @ np.linalg.solve(C, self.W.T @ y)

    def solve_transpose(self, b: np.ndarray) -> np.ndarray:
        """(K + U W^T)^-T b, b (n,): the adjoint solve."""
        y = self._k_solve(b, "T")
        if self.k == 0:
            return y
        Z, C = self._adjoint()
        return y - Z @ np.linalg.solve(C, self.U.T @ y)

    def matvec(self, q: np.ndarray, K) -> np.ndarray:
        """(K + U W^T) q for the K this solver was made from (a check of the solves)."""
        return K @ q + self.U @ (self.W.T @ q)
