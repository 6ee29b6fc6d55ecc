"""numba kernels of the Yeoh law (pointwise), shared by the element kernels.

The parameter vector ``prm`` is ``Yeoh.params``: [c10, c01, c20, c30, K] (float64, [Pa]).
Every kernel is generic in the dtype of F (float64 or complex128), so the material tangent
dP/dF is obtained by the complex-step method from the very same stress code (exact to round-off).

numba's on-disk cache (cache=True) is invalidated only when a function's own file changes: after editing
this file, delete tongue_fem/elements/__pycache__ too (the element kernels inline these functions).
"""
from __future__ import annotations

import numpy as np
from numba import njit, types
from numba.extending import overload

C10, C01, C20, C30, KB = 0, 1, 2, 3, 4
N_PARAMS = 5
CSTEP = 1e-30  # complex-step size (relative to F ~ 1)


def _cbrt(x):  # pragma: no cover - replaced by the overload inside numba
    return np.cbrt(x)


@overload(_cbrt)
def _cbrt_ol(x):
    if isinstance(x, types.Complex):
        return lambda x: x ** (1.0 / 3.0)
    return lambda x: np.cbrt(x)


@njit(cache=True)
def _cof(F, C):
    """C = cof(F) = J F^{-T} (3,3); returns J = det F."""
    C[0, 0] = F[1, 1] * F[2, 2] - F[1, 2] * F[2, 1]
    C[0, 1] = F[1, 2] * F[2, 0] - F[1, 0] * F[2, 2]
    C[0, 2] = F[1, 0] * F[2, 1] - F[1, 1] * F[2, 0]
    C[1, 0] = F[0, 2] * F[2, 1] - F[0, 1] * F[2, 2]
    C[1, 1] = F[0, 0] * F[2, 2] - F[0, 2] * F[2, 0]
    C[1, 2] = F[0, 1] * F[2, 0] - F[0, 0] * F[2, 1]
    C[2, 0] = F[0, 1] * F[1, 2] - F[0, 2] * F[1, 1]
    C[2, 1] = F[0, 2] * F[1, 0] - F[0, 0] * F[1, 2]
    C[2, 2] = F[0, 0] * F[1, 1] - F[0, 1] * F[1, 0]
    return F[0, 0] * C[0, 0] + F[0, 1] * C[0, 1] + F[0, 2] * C[0, 2]


@njit(cache=True)
def _yeoh_pk1(F, prm, vol, P, Cf):
    """First Piola-Kirchhoff stress of the Yeoh law at one point.

    F : (3,3) deformation gradient; prm : (5,) [c10, c01, c20, c30, K] [Pa]; vol : bool, include
    the volumetric part U = K/2 (J-1)^2; P : (3,3) output [Pa]; Cf : (3,3) scratch, returns cof(F).
    Returns the strain-energy density W [J/m^3].

    W = c10 (I1b-3) + c01 (I2b-3) + c20 (I1b-3)^2 + c30 (I1b-3)^3 [+ K/2 (J-1)^2],
    I1b = J^{-2/3} I1, I2b = J^{-4/3} I2, and with W1 = dW/dI1b, W2 = dW/dI2b:
    P = 2 W1 J^{-2/3} F + 2 W2 J^{-4/3} (I1 F - F F^T F)
        + [-(2/3) W1 I1b - (4/3) W2 I2b + K (J-1) J] F^{-T}
    """
    J = _cof(F, Cf)
    I1 = (F[0, 0] * F[0, 0] + F[0, 1] * F[0, 1] + F[0, 2] * F[0, 2] + F[1, 0] * F[1, 0] + F[1, 1] * F[1, 1]
          + F[1, 2] * F[1, 2] + F[2, 0] * F[2, 0] + F[2, 1] * F[2, 1] + F[2, 2] * F[2, 2])
    t = _cbrt(J)
    Jinv = 1.0 / J
    Jm23 = t * Jinv  # J^{-2/3} = J^{1/3} / J (one division)
    I1b = Jm23 * I1
    e = I1b - 3.0
    c10 = prm[0]
    c01 = prm[1]
    c20 = prm[2]
    c30 = prm[3]
    W1 = c10 + 2.0 * c20 * e + 3.0 * c30 * e * e
    W = c10 * e + c20 * e * e + c30 * e * e * e
    a = 2.0 * W1 * Jm23
    pf = -(2.0 / 3.0) * W1 * I1b
    if vol:
        K = prm[4]
        W += 0.5 * K * (J - 1.0) * (J - 1.0)
        pf += K * (J - 1.0) * J
    pf = pf * Jinv  # coefficient of cof(F) = J F^{-T}
    for i in range(3):
        for j in range(3):
            P[i, j] = a * F[i, j] + pf * Cf[i, j]
    if c01 != 0.0:
        # B = F F^T; I2 = (I1^2 - tr(B^2)) / 2; d I2 / dF = 2 (I1 F - B F)
        Jm43 = Jm23 * Jm23
        trB2 = 0.0 * I1
        for i in range(3):
            for j in range(3):
                bij = F[i, 0] * F[j, 0] + F[i, 1] * F[j, 1] + F[i, 2] * F[j, 2]
                trB2 += bij * bij
        I2 = 0.5 * (I1 * I1 - trB2)
        I2b = Jm43 * I2
        W += c01 * (I2b - 3.0)
        b2 = 2.0 * c01 * Jm43
        q = -(4.0 / 3.0) * c01 * I2b * Jinv
        for i in range(3):
            for j in range(3):
                BF = 0.0 * I1
                for k in range(3):
                    bik = F[i, 0] * F[k, 0] + F[i, 1] * F[k, 1] + F[i, 2] * F[k, 2]
                    BF += bik * F[k, j]
                P[i, j] += b2 * (I1 * F[i, j] - BF) + q * Cf[i, j]
    return W


@njit(cache=True)
def _yeoh_tangent(F, prm, vol, A, Fc, Pc, Cc):
    """Material tangent A[i,j,k,l] = dP_ij / dF_kl (3,3,3,3) [Pa] by complex step.

    Fc, Pc, Cc : (3,3) complex128 scratch.
    """
    for k in range(3):
        for l in range(3):
            for i in range(3):
                for j in range(3):
                    Fc[i, j] = F[i, j] + 0.0j
            Fc[k, l] += 1j * CSTEP
            _yeoh_pk1(Fc, prm, vol, Pc, Cc)
            for i in range(3):
                for j in range(3):
                    A[i, j, k, l] = Pc[i, j].imag / CSTEP


@njit(cache=True)
def _batch_pk1(F, prm, P, W):
    """Pointwise P (n,3,3) and W (n,) for F (n,3,3)."""
    Cf = np.empty((3, 3))
    for n in range(F.shape[0]):
        W[n] = _yeoh_pk1(F[n], prm, True, P[n], Cf)


@njit(cache=True)
def _batch_tangent(F, prm, A):
    """Pointwise dP/dF (n,3,3,3,3)."""
    Fc = np.empty((3, 3), np.complex128)
    Pc = np.empty((3, 3), np.complex128)
    Cc = np.empty((3, 3), np.complex128)
    for n in range(F.shape[0]):
        _yeoh_tangent(F[n], prm, True, A[n], Fc, Pc, Cc)
