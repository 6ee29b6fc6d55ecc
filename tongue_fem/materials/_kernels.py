"""numba kernels of the Yeoh law (pointwise), shared by the element kernels.

The parameter vector ``prm`` is ``Yeoh.params``: [c10, c01, c20, c30, K] (float64, [Pa]).

Stress (first Piola-Kirchhoff, Holzapfel, Nonlinear Solid Mechanics, 2000, sec. 6.4-6.5):
W = Psi(I1b, I2b) + U(J), Psi = c10 e + c20 e^2 + c30 e^3 + c01 (I2b - 3), e = I1b - 3, U = K/2 (J-1)^2,
I1b = j I1, I2b = j^2 I2, j = J^{-2/3}, H = F^{-T} = cof(F) / J, C = F^T F, B = F F^T,
W1 = dPsi/dI1b = c10 + 2 c20 e + 3 c30 e^2, W11 = d2Psi/dI1b^2 = 2 c20 + 6 c30 e, W2 = c01 (W22 = W12 = 0),
D1 = dI1b/dF = 2 j F - (2/3) I1b H, D2 = dI2b/dF = 2 j^2 M - (4/3) I2b H with M = I1 F - F C,
P = W1 D1 + W2 D2 + U'(J) J H.

Tangent A_iJkL = dP_iJ / dF_kL, analytic (differentiate D1, D2 with dj/dF = -(2/3) j H,
dH_iJ/dF_kL = -H_iL H_kJ, dJ/dF = J H; cf. Holzapfel eq. 6.166-6.168 for the spatial form and
Bonet & Wood, Nonlinear Continuum Mechanics for FEA, 2nd ed. 2008, sec. 6.6, for the isochoric split):
A = W11 D1 (x) D1 + W1 dD1/dF + W2 dD2/dF + U'' J^2 H (x) H + U' J (H (x) H - H [x] H) with
dD1/dF = 2 j II - (4/3) j (F (x) H + H (x) F) + (4/9) I1b H (x) H + (2/3) I1b H [x] H,
dD2/dF = 2 j^2 (I1 II + 2 F (x) F - F [x] F - 1 (x)_C - B (x)_1) - (8/3) j^2 (M (x) H + H (x) M)
         + (16/9) I2b H (x) H + (4/3) I2b H [x] H,
where (X (x) Y)_iJkL = X_iJ Y_kL, (X [x] Y)_iJkL = X_iL Y_kJ, II_iJkL = d_ik d_JL,
(1 (x)_C)_iJkL = d_ik C_JL and (B (x)_1)_iJkL = B_ik d_JL. Collected on the tensors F, G = cof(F) = J H
and M, the coefficients are the 7 numbers of :func:`_yeoh_coeffs`; :func:`_yeoh_tangent` assembles the
(3,3,3,3) tensor from them, the element kernels contract them with the shape gradients directly.
The complex-step tangent this replaces (issue 16) is kept as the reference in tests/legacy_kernels.py.

numba's on-disk cache (cache=True) is invalidated only when a function's own file changes: after editing
this file, delete tongue_fem/elements/__pycache__ too (the element kernels inline these functions).

Lanes. The element kernels evaluate the law at up to NL = 8 points at once (the 8 Gauss points of a hex8,
or 8 one-point elements), stage by stage over a flat float64 scratch array S (offsets O_* below, lane q
of row r of a (9, NL) block at S[O + NL r + q]): _cof_lanes, _cbrt_lanes, then _pk1_lanes and/or
_coeffs_lanes. Each stage is a loop over the lanes with a straight-line body, which LLVM vectorises
(error_model="numpy": a division does not test for a zero divisor, so J = 0 gives inf, not
ZeroDivisionError); every lane does exactly the operations, in the same order, of the one-point code it
replaced, so the results are those of the pre-issue-16 kernels (tests/test_kernels_unchanged.py): bitwise
but for the cube root of _cbrt_lanes (not libm's since round 4 of issue 16: <= 1 ulp, forces within 8e-16)
and, inside the hex8 force kernels, which are compiled with fused multiply-adds (elements/_kernels.py
CONTRACT, round 12), for their single roundings.
"""
from __future__ import annotations

import numpy as np
from numba import njit

C10, C01, C20, C30, KB = 0, 1, 2, 3, 4
N_PARAMS = 5
N_COEFFS = 7  # the tangent coefficients of _yeoh_coeffs


NL = 8  # lanes
# scratch offsets (float64), lane q at O + q (+ NL r for row r of a (9, NL) block, row r = 3 i + j)
O_F = 0  # F (9, NL), input
O_C = 72  # cof(F) (9, NL)
O_P = 144  # P (9, NL)
O_J = 216  # det F
O_T = 224  # J^{1/3}
O_W = 232  # W
O_I1 = 240  # I1 = tr C
O_JM = 248  # J^{-2/3}
O_JI = 256  # 1 / J
O_CF = 264  # tangent coefficients (N_COEFFS, NL)
O_M = 320  # M = I1 F - F C (9, NL), c01 only
N_SCRATCH = 392  # first free offset


@njit(cache=True, error_model="numpy", inline="always")
def _cof_lanes(S, n):
    """cof(F) = J F^{-T} and J = det F at lanes 0..n-1 (S[O_F] -> S[O_C], S[O_J])."""
    for q in range(n):
        f00 = S[O_F + q]
        f01 = S[O_F + 8 + q]
        f02 = S[O_F + 16 + q]
        f10 = S[O_F + 24 + q]
        f11 = S[O_F + 32 + q]
        f12 = S[O_F + 40 + q]
        f20 = S[O_F + 48 + q]
        f21 = S[O_F + 56 + q]
        f22 = S[O_F + 64 + q]
        c00 = f11 * f22 - f12 * f21
        c01 = f12 * f20 - f10 * f22
        c02 = f10 * f21 - f11 * f20
        S[O_C + q] = c00
        S[O_C + 8 + q] = c01
        S[O_C + 16 + q] = c02
        S[O_C + 24 + q] = f02 * f21 - f01 * f22
        S[O_C + 32 + q] = f00 * f22 - f02 * f20
        S[O_C + 40 + q] = f01 * f20 - f00 * f21
        S[O_C + 48 + q] = f01 * f12 - f02 * f11
        S[O_C + 56 + q] = f02 * f10 - f00 * f12
        S[O_C + 64 + q] = f00 * f11 - f01 * f10
        S[O_J + q] = f00 * c00 + f01 * c01 + f02 * c02


# cube root on |J| in [1/2, 2]: a cubic least-squares fit of t = |J|^{1/3} (relative error <= 1.8e-3),
# then one Halley and one Newton step (module :func:`_cbrt_lanes`)
CBRT_LO, CBRT_HI = 0.5, 2.0
CBRT_FIT = (0.4955301867386828, 0.7151746503205991, -0.2541720352686648, 0.0439446827727575)


@njit(cache=True, error_model="numpy", inline="always")
def _cbrt_lanes(S, n):
    """J^{1/3} (real cube root: negative for an inverted point), I1 = |F|^2, J^{-2/3} = J^{1/3} / J, 1/J.

    The cube root, for |J| in [CBRT_LO, CBRT_HI] (every point of a sane mesh): t0 = the cubic fit
    CBRT_FIT of a = |J|, one Halley step t1 = t0 (t0^3 + 2a) / (2 t0^3 + a) (error ~1e-9), one Newton
    step t = t1 - (t1^3 - a) / (3 t1^2) (error below round-off), sign of J. A straight-line lane loop
    that LLVM vectorises, where the libm cbrt it replaces (issue 16) is a scalar call of ~16 ns, a
    quarter of a hex8 force. Measured against a long-double reference on 1e6 points of [1/2, 2]:
    at most 0.96 ulp and correctly rounded at 89 % of them, where libm's cbrt errs by up to 3.1 ulp
    and is correctly rounded at 56 % (tests/test_material_cbrt.py). Other |J| (0, inverted or
    collapsed points, inf, nan) take libm's cbrt, as before."""
    c0, c1, c2, c3 = CBRT_FIT
    for q in range(n):
        J = S[O_J + q]
        a = abs(J)
        t = c0 + a * (c1 + a * (c2 + a * c3))
        t3 = t * t * t
        t = t * (t3 + 2.0 * a) / (2.0 * t3 + a)
        t3 = t * t * t
        t = t - (t3 - a) / (3.0 * t * t)
        S[O_T + q] = t if J >= 0.0 else -t
    for q in range(n):
        a = abs(S[O_J + q])
        if not (a >= CBRT_LO and a <= CBRT_HI):
            S[O_T + q] = np.cbrt(S[O_J + q])
    for q in range(n):
        f00 = S[O_F + q]
        f01 = S[O_F + 8 + q]
        f02 = S[O_F + 16 + q]
        f10 = S[O_F + 24 + q]
        f11 = S[O_F + 32 + q]
        f12 = S[O_F + 40 + q]
        f20 = S[O_F + 48 + q]
        f21 = S[O_F + 56 + q]
        f22 = S[O_F + 64 + q]
        S[O_I1 + q] = (f00 * f00 + f01 * f01 + f02 * f02 + f10 * f10 + f11 * f11
                       + f12 * f12 + f20 * f20 + f21 * f21 + f22 * f22)
        Jinv = 1.0 / S[O_J + q]
        S[O_JI + q] = Jinv
        S[O_JM + q] = S[O_T + q] * Jinv  # J^{-2/3} = J^{1/3} / J (one division)


@njit(cache=True, error_model="numpy", inline="always")
def _pk1_lanes(S, prm, vol, n):
    """First Piola-Kirchhoff stress P [Pa] and energy density W [J/m^3] of the Yeoh law at lanes 0..n-1
    (after _cof_lanes and _cbrt_lanes). prm : (5,) [c10, c01, c20, c30, K] [Pa]; vol : include
    U = K/2 (J-1)^2.

    W = c10 (I1b-3) + c01 (I2b-3) + c20 (I1b-3)^2 + c30 (I1b-3)^3 [+ K/2 (J-1)^2],
    I1b = J^{-2/3} I1, I2b = J^{-4/3} I2, and with W1 = dW/dI1b, W2 = dW/dI2b:
    P = 2 W1 J^{-2/3} F + 2 W2 J^{-4/3} (I1 F - F F^T F)
        + [-(2/3) W1 I1b - (4/3) W2 I2b + K (J-1) J] F^{-T}      (Holzapfel 2000, eq. 6.142 with F^{-T})
    """
    c10 = prm[0]
    c01 = prm[1]
    c20 = prm[2]
    c30 = prm[3]
    K = prm[4]
    for q in range(n):
        J = S[O_J + q]
        Jinv = S[O_JI + q]
        Jm23 = S[O_JM + q]
        I1b = Jm23 * S[O_I1 + q]
        e = I1b - 3.0
        W1 = c10 + 2.0 * c20 * e + 3.0 * c30 * e * e
        W = c10 * e + c20 * e * e + c30 * e * e * e
        a = 2.0 * W1 * Jm23
        pf = -(2.0 / 3.0) * W1 * I1b
        if vol:
            W += 0.5 * K * (J - 1.0) * (J - 1.0)
            pf += K * (J - 1.0) * J
        pf = pf * Jinv  # coefficient of cof(F) = J F^{-T}
        S[O_W + q] = W
        for r in range(9):
            S[O_P + 8 * r + q] = a * S[O_F + 8 * r + q] + pf * S[O_C + 8 * r + q]
    if c01 != 0.0:
        # B = F F^T; I2 = (I1^2 - tr(B^2)) / 2; d I2 / dF = 2 (I1 F - B F)
        for q in range(n):
            f00 = S[O_F + q]
            f01 = S[O_F + 8 + q]
            f02 = S[O_F + 16 + q]
            f10 = S[O_F + 24 + q]
            f11 = S[O_F + 32 + q]
            f12 = S[O_F + 40 + q]
            f20 = S[O_F + 48 + q]
            f21 = S[O_F + 56 + q]
            f22 = S[O_F + 64 + q]
            b00 = f00 * f00 + f01 * f01 + f02 * f02
            b01 = f00 * f10 + f01 * f11 + f02 * f12
            b02 = f00 * f20 + f01 * f21 + f02 * f22
            b11 = f10 * f10 + f11 * f11 + f12 * f12
            b12 = f10 * f20 + f11 * f21 + f12 * f22
            b22 = f20 * f20 + f21 * f21 + f22 * f22
            I1 = S[O_I1 + q]
            Jm23 = S[O_JM + q]
            Jm43 = Jm23 * Jm23
            trB2 = (b00 * b00 + b01 * b01 + b02 * b02 + b01 * b01 + b11 * b11 + b12 * b12
                    + b02 * b02 + b12 * b12 + b22 * b22)
            I2 = 0.5 * (I1 * I1 - trB2)
            I2b = Jm43 * I2
            S[O_W + q] += c01 * (I2b - 3.0)
            b2 = 2.0 * c01 * Jm43
            qc = -(4.0 / 3.0) * c01 * I2b * S[O_JI + q]
            # (B F)_ij = b_i0 F_0j + b_i1 F_1j + b_i2 F_2j
            S[O_P + q] += b2 * (I1 * f00 - (b00 * f00 + b01 * f10 + b02 * f20)) + qc * S[O_C + q]
            S[O_P + 8 + q] += b2 * (I1 * f01 - (b00 * f01 + b01 * f11 + b02 * f21)) + qc * S[O_C + 8 + q]
            S[O_P + 16 + q] += b2 * (I1 * f02 - (b00 * f02 + b01 * f12 + b02 * f22)) + qc * S[O_C + 16 + q]
            S[O_P + 24 + q] += b2 * (I1 * f10 - (b01 * f00 + b11 * f10 + b12 * f20)) + qc * S[O_C + 24 + q]
            S[O_P + 32 + q] += b2 * (I1 * f11 - (b01 * f01 + b11 * f11 + b12 * f21)) + qc * S[O_C + 32 + q]
            S[O_P + 40 + q] += b2 * (I1 * f12 - (b01 * f02 + b11 * f12 + b12 * f22)) + qc * S[O_C + 40 + q]
            S[O_P + 48 + q] += b2 * (I1 * f20 - (b02 * f00 + b12 * f10 + b22 * f20)) + qc * S[O_C + 48 + q]
            S[O_P + 56 + q] += b2 * (I1 * f21 - (b02 * f01 + b12 * f11 + b22 * f21)) + qc * S[O_C + 56 + q]
            S[O_P + 64 + q] += b2 * (I1 * f22 - (b02 * f02 + b12 * f12 + b22 * f22)) + qc * S[O_C + 64 + q]


@njit(cache=True, error_model="numpy", inline="always")
def _coeffs_lanes(S, prm, vol, n):
    """The 7 coefficients of the analytic tangent (module docstring) at lanes 0..n-1, on G = cof(F):
    A = cf0 II + cf1 F(x)F + cf2 (F(x)G + G(x)F) + cf3 G(x)G + cf4 G[x]G + cf5 (M(x)G + G(x)M)
        + cf6 (F[x]F + 1(x)_C + B(x)_1)       -> S[O_CF + NL t + q], and M -> S[O_M] when c01 != 0.
    (after _cof_lanes and _cbrt_lanes)."""
    c10 = prm[0]
    c01 = prm[1]
    c20 = prm[2]
    c30 = prm[3]
    K = prm[4]
    for q in range(n):
        J = S[O_J + q]
        Jinv = S[O_JI + q]
        j = S[O_JM + q]
        I1b = j * S[O_I1 + q]
        e = I1b - 3.0
        W1 = c10 + 2.0 * c20 * e + 3.0 * c30 * e * e
        W11 = 2.0 * c20 + 6.0 * c30 * e
        # coefficients on F and H = F^{-T} (module docstring)
        cI = 2.0 * j * W1
        cFF = 4.0 * j * j * W11
        cFH = -(4.0 / 3.0) * j * (I1b * W11 + W1)
        cHH = (4.0 / 9.0) * I1b * (I1b * W11 + W1)
        cX = (2.0 / 3.0) * I1b * W1
        if vol:
            cHH += K * J * (2.0 * J - 1.0)
            cX -= K * (J - 1.0) * J
        # on G = J H
        S[O_CF + q] = cI
        S[O_CF + 8 + q] = cFF
        S[O_CF + 16 + q] = cFH * Jinv
        S[O_CF + 24 + q] = cHH * Jinv * Jinv
        S[O_CF + 32 + q] = cX * Jinv * Jinv
        S[O_CF + 40 + q] = 0.0
        S[O_CF + 48 + q] = 0.0
    if c01 != 0.0:
        for q in range(n):
            f00 = S[O_F + q]
            f01 = S[O_F + 8 + q]
            f02 = S[O_F + 16 + q]
            f10 = S[O_F + 24 + q]
            f11 = S[O_F + 32 + q]
            f12 = S[O_F + 40 + q]
            f20 = S[O_F + 48 + q]
            f21 = S[O_F + 56 + q]
            f22 = S[O_F + 64 + q]
            b00 = f00 * f00 + f01 * f01 + f02 * f02
            b01 = f00 * f10 + f01 * f11 + f02 * f12
            b02 = f00 * f20 + f01 * f21 + f02 * f22
            b11 = f10 * f10 + f11 * f11 + f12 * f12
            b12 = f10 * f20 + f11 * f21 + f12 * f22
            b22 = f20 * f20 + f21 * f21 + f22 * f22
            I1 = S[O_I1 + q]
            j2 = S[O_JM + q] * S[O_JM + q]
            trB2 = (b00 * b00 + b01 * b01 + b02 * b02 + b01 * b01 + b11 * b11 + b12 * b12
                    + b02 * b02 + b12 * b12 + b22 * b22)
            I2b = j2 * 0.5 * (I1 * I1 - trB2)
            Jinv = S[O_JI + q]
            S[O_CF + q] += 2.0 * j2 * c01 * I1
            S[O_CF + 8 + q] += 4.0 * j2 * c01
            S[O_CF + 24 + q] += (16.0 / 9.0) * I2b * c01 * Jinv * Jinv
            S[O_CF + 32 + q] += (4.0 / 3.0) * I2b * c01 * Jinv * Jinv
            S[O_CF + 40 + q] = -(8.0 / 3.0) * j2 * c01 * Jinv
            S[O_CF + 48 + q] = -2.0 * j2 * c01
            # M = I1 F - B F
            S[O_M + q] = I1 * f00 - (b00 * f00 + b01 * f10 + b02 * f20)
            S[O_M + 8 + q] = I1 * f01 - (b00 * f01 + b01 * f11 + b02 * f21)
            S[O_M + 16 + q] = I1 * f02 - (b00 * f02 + b01 * f12 + b02 * f22)
            S[O_M + 24 + q] = I1 * f10 - (b01 * f00 + b11 * f10 + b12 * f20)
            S[O_M + 32 + q] = I1 * f11 - (b01 * f01 + b11 * f11 + b12 * f21)
            S[O_M + 40 + q] = I1 * f12 - (b01 * f02 + b11 * f12 + b12 * f22)
            S[O_M + 48 + q] = I1 * f20 - (b02 * f00 + b12 * f10 + b22 * f20)
            S[O_M + 56 + q] = I1 * f21 - (b02 * f01 + b12 * f11 + b22 * f21)
            S[O_M + 64 + q] = I1 * f22 - (b02 * f02 + b12 * f12 + b22 * f22)


# ----------------------------------------------------------------------------- pointwise API (yeoh.py)
@njit(cache=True, error_model="numpy")
def _load_lanes(F, n0, S):
    """S[O_F] <- F[n0 : n0 + NL] (fewer at the end); returns the lane count."""
    n = min(NL, F.shape[0] - n0)
    for q in range(n):
        for i in range(3):
            for j in range(3):
                S[O_F + 8 * (3 * i + j) + q] = F[n0 + q, i, j]
    return n


@njit(cache=True, error_model="numpy")
def _batch_pk1(F, prm, P, W):
    """Pointwise P (n,3,3) [Pa] and W (n,) [J/m^3] for F (n,3,3), volumetric part included."""
    S = np.empty(N_SCRATCH)
    for n0 in range(0, F.shape[0], NL):
        n = _load_lanes(F, n0, S)
        _cof_lanes(S, n)
        _cbrt_lanes(S, n)
        _pk1_lanes(S, prm, True, n)
        for q in range(n):
            W[n0 + q] = S[O_W + q]
            for i in range(3):
                for j in range(3):
                    P[n0 + q, i, j] = S[O_P + 8 * (3 * i + j) + q]


@njit(cache=True, error_model="numpy")
def _batch_tangent(F, prm, A):
    """Pointwise dP/dF (n,3,3,3,3) [Pa], A[n, i, J, k, L] = dP_iJ / dF_kL, from the 7 coefficients."""
    S = np.empty(N_SCRATCH)
    c01 = prm[1] != 0.0
    for n0 in range(0, F.shape[0], NL):
        n = _load_lanes(F, n0, S)
        _cof_lanes(S, n)
        _cbrt_lanes(S, n)
        _coeffs_lanes(S, prm, True, n)
        for q in range(n):
            Fm = F[n0 + q]
            cf = S[O_CF + q: O_CF + 7 * NL: NL]
            for i in range(3):
                for jj in range(3):
                    Fij = Fm[i, jj]
                    Gij = S[O_C + 8 * (3 * i + jj) + q]
                    for k in range(3):
                        for ll in range(3):
                            Fkl = Fm[k, ll]
                            Gkl = S[O_C + 8 * (3 * k + ll) + q]
                            Gil = S[O_C + 8 * (3 * i + ll) + q]
                            Gkj = S[O_C + 8 * (3 * k + jj) + q]
                            v = (cf[1] * Fij * Fkl + cf[2] * (Fij * Gkl + Gij * Fkl) + cf[3] * Gij * Gkl
                                 + cf[4] * Gil * Gkj)
                            if i == k and jj == ll:
                                v += cf[0]
                            if c01:
                                Mij = S[O_M + 8 * (3 * i + jj) + q]
                                Mkl = S[O_M + 8 * (3 * k + ll) + q]
                                v += cf[5] * (Mij * Gkl + Gij * Mkl) + cf[6] * Fm[i, ll] * Fm[k, jj]
                                if i == k:  # d_ik C_JL
                                    v += cf[6] * (Fm[0, jj] * Fm[0, ll] + Fm[1, jj] * Fm[1, ll]
                                                  + Fm[2, jj] * Fm[2, ll])
                                if jj == ll:  # B_ik d_JL
                                    v += cf[6] * (Fm[i, 0] * Fm[k, 0] + Fm[i, 1] * Fm[k, 1] + Fm[i, 2] * Fm[k, 2])
                            A[n0 + q, i, jj, k, ll] = v
