"""The Rayleigh damping operator C = alpha M + beta K0, shared by every integrator.

M is the lumped mass, K0 the tangent stiffness at the reference configuration with the passive
control (elements and components, assembled once per model by the scene builder and handed to the
integrator). The operator gives the damping force C v, its dissipation, the nodal matrix
cm M + cc C that enters an integrator's system matrix, and the factorised generalised operator
T^T (M + c C) T of the explicit step (c = dt / 2 for the implicit treatment of the damping).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import SimulationError
from . import _step_kernels as SK
from .factorisation import Factorisation


class Damping:
    """C = alpha M + beta K0.

    Parameters
    ----------
    mass : (n_nodes,) [kg], lumped nodal mass
    alpha : float [1/s]; beta : float [s]
    K0 : (3n, 3n) sparse [N/m] or None, reference stiffness (needed when beta > 0)
    """

    def __init__(self, mass: np.ndarray, alpha: float, beta: float, K0=None):
        self.mass = np.asarray(mass, float)
        self.mass3 = np.repeat(self.mass, 3)
        self.alpha, self.beta = float(alpha), float(beta)
        if self.beta > 0 and K0 is None:
            raise ValueError("stiffness-proportional damping (beta > 0) needs the reference stiffness K0")
        self.K0 = sp.csr_matrix(K0) if self.beta > 0 else None
        self._csr = self._blocks()  # the kernels' view of K0

    def _blocks(self):
        """K0 in 3 x 3 node blocks for the kernels: (block row pointers, block columns, (nb, 3, 3)
        values, whether there is a K0); the CSR matrix is put in sorted order first (the order
        SciPy's product sums in)."""
        n = len(self.mass)
        if self.K0 is None:
            return np.zeros(n + 1, np.int64), np.zeros(0, np.int64), np.zeros((0, 3, 3)), False
        if self.K0.shape != (3 * n, 3 * n):
            raise ValueError(f"K0 must be ({3 * n}, {3 * n}) for {n} nodes, got {self.K0.shape}")
        self.K0.sort_indices()
        B = self.K0.tobsr(blocksize=(3, 3))
        B.sort_indices()
        return (B.indptr.astype(np.int64), B.indices.astype(np.int64), np.ascontiguousarray(B.data, dtype=np.float64),
                True)

    @property
    def kernel_operands(self) -> tuple:
        """(block row pointers, block columns, (nb, 3, 3) values, whether there is a K0): K0 in the
        3 x 3 node blocks the damping kernels read (:mod:`._step_kernels`)."""
        return self._csr

    @classmethod
    def for_model(cls, model) -> "Damping":
        """The model's damping, K0 = model.tangent at the initial state with the passive control."""
        d = model.damping
        K0 = model.tangent(model.initial_state(), model.passive_control()) if d.beta > 0 else None
        return cls(model.mass, d.alpha, d.beta, K0)

    # ------------------------------------------------------------ products
    def force(self, v: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """C v (n, 3) [N] for nodal velocities v (n, 3) [m/s] (into ``out`` when given): the kernel
        of ``(alpha m) v + beta (K0 v)``, the same bits as that NumPy/SciPy expression."""
        v = np.ascontiguousarray(v, dtype=np.float64)
        if out is None:
            out = np.empty_like(v)
        SK._damping_force(*self._csr, self.alpha, self.beta, self.mass, v.reshape(-1), out.reshape(-1))
        return out

    def residual(self, v: np.ndarray, f: np.ndarray, dt: float, Cv: np.ndarray, r: np.ndarray) -> None:
        """Cv = C v and r = (f - C v) dt [N s] in one pass (the explicit step's right-hand side);
        v, f (n, 3) C-contiguous, Cv and r (n, 3) C-contiguous outputs."""
        SK._damped_residual(*self._csr, self.alpha, self.beta, self.mass, v.reshape(-1), f.reshape(-1), float(dt),
                            Cv.reshape(-1), r.reshape(-1))

    def dissipation(self, dt: float, v: np.ndarray, Cv: np.ndarray | None = None) -> float:
        """dt v . C v [J] over a step dt [s] at the velocity v (n, 3) (Cv = C v when already known)."""
        return dt * float(np.sum(v * (self.force(v) if Cv is None else Cv)))

    def subtract_operator(self, r: np.ndarray, dv: np.ndarray, c: float) -> None:
        """r -= (M + c C) dv in place, r and dv (n, 3)."""
        r -= self.mass[:, None] * dv * (1 + c * self.alpha)
        if self.K0 is not None and c > 0:
            r -= c * self.beta * (self.K0 @ dv.reshape(-1)).reshape(-1, 3)

    # ------------------------------------------------------------ matrices
    def matrix(self, cm: float, cc: float, base=None):
        """cm M + cc C (3n, 3n) sparse, added to ``base`` when given (base + diagonal, then beta K0)."""
        D = sp.diags(self.mass3 * (cm + cc * self.alpha))
        A = D if base is None else base + D
        if self.K0 is not None and cc != 0:
            A = A + (cc * self.beta) * self.K0
        return A

    def factorise(self, dofs, state, c: float, key=None, ordering: str | None = None) -> Factorisation:
        """T^T (M + c C) T on the generalised dofs of ``dofs`` at ``state``, factorised.

        A diagonal solve when the operator is diagonal (no beta term or c = 0, no rigid region),
        else the sparse Cholesky of this SPD operator (:mod:`~tongue_fem.integrators.factorisation`;
        SuperLU in symmetric mode with minimum degree on A^T + A where the wheel is absent). ``key``
        is stored with it; ``ordering`` is the Cholesky analysis' fill-reducing ordering
        (:class:`~tongue_fem.integrators.factorisation.Factorisation`). Raises SimulationError when
        it is singular (a free node without mass).
        """
        T = dofs.T(state)
        A = (T.T @ self.matrix(1.0, c) @ T).tocsc()
        rot = [rs.rotation for rs in state.rigid]
        if A.shape[0] == 0:
            return Factorisation(A, "identity", key=key, rotations=rot)
        if (self.K0 is None or c == 0) and not dofs.rigid_bodies:
            return Factorisation(A, "diagonal", key=key, rotations=rot)
        try:
            return Factorisation(A, "cholesky", dict(permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                                               options=dict(SymmetricMode=True)), key=key, rotations=rot,
                                 groups=dofs.groups, ordering=ordering)
        except RuntimeError as exc:
            raise SimulationError(f"the damping operator is singular ({exc}); is a node without mass left free?",
                                  status="error") from exc
