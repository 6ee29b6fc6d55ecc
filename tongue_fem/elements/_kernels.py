"""numba force kernels of the element blocks (total Lagrangian); the tangents are in _tangent_kernels.py.

Conventions: x (n_nodes, 3) current positions [m]; conn (ne, k) int64; dN (ne, nq, k, 3) reference
gradients dN_a/dX [1/m]; dNt (ne, k, 3, nq) the same, Gauss point last (hex8 lanes), dNw (ne, nq, 3, k)
= w0 dN (node last); w0 (ne, nq) =
Gauss weight x det(dX/dxi) [m^3]; scale (ne,) energy factor s; prm = Yeoh.params. Force kernels ADD
-dW/dx into f (n_nodes, 3) and return W [J].

The material law is evaluated at NL = 8 lanes at a time (materials/_kernels.py): the 8 Gauss points of a
hex8, or 8 consecutive one-point elements (tet4, reduced hex8). Every lane repeats the operations of the
one-point code of the pre-issue-16 kernels in the same order (sums over nodes and Gauss points in index
order, the node scatter in element order), so forces and energies are those of
tests/legacy_kernels.py but for the cube root J^(1/3) (materials/_kernels.py: no longer libm's; within
1 ulp, the forces within 8e-16 relative; bitwise before that change) and, in the hex8 kernels, for
the fused multiply-adds (CONTRACT below, round 12 of issue 16: the forces within ~1e-13 of the
largest).

Parallel variants (suffix _par, numba parallel=True): the element loop runs over threads and writes
each element's nodal forces and energy into per-element buffers fe (ne, k, 3), We (ne,); the scatter into
f and the energy sum are done after, serially in element order, so the result is bitwise the serial one
for any thread count (deterministic).
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..materials._kernels import (N_SCRATCH, NL, O_C, O_F, O_J, O_P, O_W, _cbrt_lanes, _cof_lanes,
                                  _pk1_lanes)

# The hex8 force kernels let LLVM fuse a product and the sum it enters into one fused multiply-add
# (fastmath "contract" alone: no reassociation, no approximate functions, NaN and inf kept): one
# rounding where there were two. ICP tongue F-bar forces per element (one core, the two kernels
# alternating in one process): 0.41 -> 0.39 us in quiet spells, 0.48 -> 0.37 us in a loaded one; the
# forces move by up to ~1e-13 of the largest (their terms cancel: the volumetric and the isochoric
# stress), the energy by ~1e-15. Nothing else in them changes. The tangent, the solves and the
# factorisation gained too little from it to change their bits (docs/ARCHITECTURE.md).
CONTRACT = {"contract"}

O_TF = N_SCRATCH  # (3, NL): sum_q P_q dN_aq w_q, lane = node a
O_TG = N_SCRATCH + 24  # (3, NL): sum_q cof(F_q) dN_aq w_q (F-bar dv/dx)
N_SCR = N_SCRATCH + 48


# ----------------------------------------------------------------------------- helpers
@njit(cache=True, error_model="numpy")
def _grad(x, conn, e, dNq, F):
    """F_ij = sum_a x_ai dN_a/dX_j (deformation gradient at one point)."""
    for i in range(3):
        for j in range(3):
            F[i, j] = 0.0
    for a in range(dNq.shape[0]):
        n = conn[e, a]
        x0 = x[n, 0]
        x1 = x[n, 1]
        x2 = x[n, 2]
        for j in range(3):
            d = dNq[a, j]
            F[0, j] += x0 * d
            F[1, j] += x1 * d
            F[2, j] += x2 * d


@njit(cache=True, error_model="numpy")
def _min_jacobians(x, conn, dN, out):
    """out[e] = min_q det F_q (ne,)."""
    F = np.empty((3, 3))
    for e in range(conn.shape[0]):
        m = np.inf
        for q in range(dN.shape[1]):
            _grad(x, conn, e, dN[e, q], F)
            J = (F[0, 0] * (F[1, 1] * F[2, 2] - F[1, 2] * F[2, 1]) + F[0, 1] * (F[1, 2] * F[2, 0] - F[1, 0] * F[2, 2])
                 + F[0, 2] * (F[1, 0] * F[2, 1] - F[1, 1] * F[2, 0]))
            if J < m:
                m = J
        out[e] = m


@njit(cache=True, error_model="numpy", inline="always")
def _hex8_F_lanes(x, conn, e, dNt, nq, S, X):
    """F at the nq Gauss points of hex8 e -> S[O_F] (lane = Gauss point), sums over nodes in order.

    The node coordinates are gathered into X (24,) first, so that the lane loop reads only X and dNt and
    writes only S (it then vectorises; a trip count known at compile time would be unrolled instead)."""
    k = conn.shape[1]
    for a in range(k):
        n = conn[e, a]
        X[3 * a] = x[n, 0]
        X[3 * a + 1] = x[n, 1]
        X[3 * a + 2] = x[n, 2]
    for q in range(nq):
        f00 = 0.0
        f01 = 0.0
        f02 = 0.0
        f10 = 0.0
        f11 = 0.0
        f12 = 0.0
        f20 = 0.0
        f21 = 0.0
        f22 = 0.0
        for a in range(8):
            x0 = X[3 * a]
            x1 = X[3 * a + 1]
            x2 = X[3 * a + 2]
            d0 = dNt[e, a, 0, q]
            d1 = dNt[e, a, 1, q]
            d2 = dNt[e, a, 2, q]
            f00 += x0 * d0
            f01 += x0 * d1
            f02 += x0 * d2
            f10 += x1 * d0
            f11 += x1 * d1
            f12 += x1 * d2
            f20 += x2 * d0
            f21 += x2 * d1
            f22 += x2 * d2
        S[O_F + q] = f00
        S[O_F + 8 + q] = f01
        S[O_F + 16 + q] = f02
        S[O_F + 24 + q] = f10
        S[O_F + 32 + q] = f11
        S[O_F + 40 + q] = f12
        S[O_F + 48 + q] = f20
        S[O_F + 56 + q] = f21
        S[O_F + 64 + q] = f22


@njit(cache=True, error_model="numpy")
def _min_jacobians_hex8(x, conn, dNt, out):
    """out[e] = min_q det F_q (ne,) of hex8 elements: :func:`_min_jacobians` (the same F sums and
    determinant, the same bits) with F of the eight points in lanes (:func:`_hex8_F_lanes`)."""
    S = np.empty(N_SCR)
    X = np.empty(24)
    nq = dNt.shape[3]
    for e in range(conn.shape[0]):
        _hex8_F_lanes(x, conn, e, dNt, nq, S, X)
        m = np.inf
        for q in range(nq):
            f00, f01, f02 = S[O_F + q], S[O_F + 8 + q], S[O_F + 16 + q]
            f10, f11, f12 = S[O_F + 24 + q], S[O_F + 32 + q], S[O_F + 40 + q]
            f20, f21, f22 = S[O_F + 48 + q], S[O_F + 56 + q], S[O_F + 64 + q]
            J = (f00 * (f11 * f22 - f12 * f21) + f01 * (f12 * f20 - f10 * f22)
                 + f02 * (f10 * f21 - f11 * f20))
            if J < m:
                m = J
        out[e] = m


@njit(cache=True, error_model="numpy", inline="always")
def _hex8_terms(e, dNw, nq, k, S, with_G):
    """S[O_TF + NL i + a] = sum_q (P_q dNw_qa)_i, and (with_G) S[O_TG + NL i + a] = sum_q (cof(F_q) dNw_qa)_i,
    dNw (ne, nq, 3, k) = w0_q dN_a/dX (the Gauss weight included); q summed in order, lanes = nodes a."""
    for i in range(3):
        for a in range(k):
            S[O_TF + NL * i + a] = 0.0
            S[O_TG + NL * i + a] = 0.0
    for q in range(nq):
        p00 = S[O_P + q]
        p01 = S[O_P + 8 + q]
        p02 = S[O_P + 16 + q]
        p10 = S[O_P + 24 + q]
        p11 = S[O_P + 32 + q]
        p12 = S[O_P + 40 + q]
        p20 = S[O_P + 48 + q]
        p21 = S[O_P + 56 + q]
        p22 = S[O_P + 64 + q]
        if with_G:
            c00 = S[O_C + q]
            c01 = S[O_C + 8 + q]
            c02 = S[O_C + 16 + q]
            c10 = S[O_C + 24 + q]
            c11 = S[O_C + 32 + q]
            c12 = S[O_C + 40 + q]
            c20 = S[O_C + 48 + q]
            c21 = S[O_C + 56 + q]
            c22 = S[O_C + 64 + q]
            for a in range(k):
                d0 = dNw[e, q, 0, a]
                d1 = dNw[e, q, 1, a]
                d2 = dNw[e, q, 2, a]
                S[O_TF + a] += p00 * d0 + p01 * d1 + p02 * d2
                S[O_TF + NL + a] += p10 * d0 + p11 * d1 + p12 * d2
                S[O_TF + 2 * NL + a] += p20 * d0 + p21 * d1 + p22 * d2
                S[O_TG + a] += c00 * d0 + c01 * d1 + c02 * d2
                S[O_TG + NL + a] += c10 * d0 + c11 * d1 + c12 * d2
                S[O_TG + 2 * NL + a] += c20 * d0 + c21 * d1 + c22 * d2
        else:
            for a in range(k):
                d0 = dNw[e, q, 0, a]
                d1 = dNw[e, q, 1, a]
                d2 = dNw[e, q, 2, a]
                S[O_TF + a] += p00 * d0 + p01 * d1 + p02 * d2
                S[O_TF + NL + a] += p10 * d0 + p11 * d1 + p12 * d2
                S[O_TF + 2 * NL + a] += p20 * d0 + p21 * d1 + p22 * d2


# ----------------------------------------------------------------------------- hex8 full / F-bar
@njit(cache=True, error_model="numpy", inline="always")
def _hex8_element(x, conn, e, dNt, dNw, w0, V0, prm, s, fbar, S, X, fe):
    """Element forces fe (8, 3) = dW_e/dx_a (to be subtracted) and W_e [J] of hex8 e.

    full: W_e = s sum_q w0_q W(F_q), dW_e/dx_a = s sum_q w0_q P_q dN_aq.
    F-bar / mean dilatation: F_bar_q = (Jm/J_q)^{1/3} F_q, Jm = (1/V0) sum_q w0_q J_q = v/V0. With the
    split law W(F_bar_q) = W_iso(F_q) + U(Jm) exactly, so W_e = s [sum_q w0_q W_iso(F_q) + V0 U(Jm)] and
    dW_e/dx_a = s [sum_q w0_q P_iso,q dN_aq + U'(Jm) sum_q w0_q cof(F_q) dN_aq].
    """
    nq = dNt.shape[3]
    K = prm[4]
    _hex8_F_lanes(x, conn, e, dNt, nq, S, X)
    _cof_lanes(S, nq)
    _cbrt_lanes(S, nq)
    _pk1_lanes(S, prm, not fbar, nq)
    _hex8_terms(e, dNw, nq, conn.shape[1], S, fbar)
    if fbar:
        v = 0.0
        Wi = 0.0
        for q in range(nq):
            w = w0[e, q]
            v += w * S[O_J + q]
            Wi += w * S[O_W + q]
        Jm = v / V0[e]
        We = s * (Wi + V0[e] * 0.5 * K * (Jm - 1.0) * (Jm - 1.0))
        p = K * (Jm - 1.0)  # U'(Jm); d Jm / dx_a = G_a / V0, times V0
        for a in range(8):
            for i in range(3):
                fe[a, i] = s * (S[O_TF + NL * i + a] + p * S[O_TG + NL * i + a])
        return We
    for a in range(8):
        for i in range(3):
            fe[a, i] = s * S[O_TF + NL * i + a]
    return 0.0


@njit(cache=True, error_model="numpy", fastmath=CONTRACT)
def _forces_hex8(x, conn, dNt, dNw, w0, V0, prm, scale, f, fbar):
    """hex8 full (fbar False) or F-bar forces, f -= dW/dx; returns W (see _hex8_element)."""
    S = np.empty(N_SCR)
    X = np.empty(24)
    fe = np.empty((8, 3))
    nq = dNt.shape[3]
    Wt = 0.0
    for e in range(conn.shape[0]):
        s = scale[e]
        We = _hex8_element(x, conn, e, dNt, dNw, w0, V0, prm, s, fbar, S, X, fe)
        if fbar:
            Wt += We
        else:
            for q in range(nq):  # the energy summed point by point, in order
                Wt += s * w0[e, q] * S[O_W + q]
        for a in range(8):
            n = conn[e, a]
            for i in range(3):
                f[n, i] -= fe[a, i]
    return Wt


@njit(cache=True, error_model="numpy", fastmath=CONTRACT)
def _forces_hex8_span(x, conn, dNt, dNw, w0, V0, prm, scale, fbar, fe, We, e0, e1):
    """The element forces fe[e] and energies We[e] of the elements e0 <= e < e1 (a chunk of
    _forces_hex8_par). A function of its own, called and not inlined, so that the parallel kernel's
    parfor holds a call and not the element's code (inlined there, it took about twice the serial
    kernel's compile time cold)."""
    nq = dNt.shape[3]
    S = np.empty(N_SCR)
    X = np.empty(24)
    for e in range(e0, e1):
        s = scale[e]
        W = _hex8_element(x, conn, e, dNt, dNw, w0, V0, prm, s, fbar, S, X, fe[e])
        if fbar:
            We[e, 0] = W
        else:
            for q in range(nq):
                We[e, q] = s * w0[e, q] * S[O_W + q]


@njit(cache=True, error_model="numpy", parallel=True, fastmath=CONTRACT)
def _forces_hex8_par(x, conn, dNt, dNw, w0, V0, prm, scale, f, fbar, fe, We):
    """_forces_hex8 with the element loop over threads; fe (ne, 8, 3), We (ne, nq) buffers."""
    ne = conn.shape[0]
    nq = dNt.shape[3]
    nchunk = min(ne, 64)
    for c in prange(nchunk):
        _forces_hex8_span(x, conn, dNt, dNw, w0, V0, prm, scale, fbar, fe, We, c * ne // nchunk, (c + 1) * ne // nchunk)
    Wt = 0.0
    for e in range(ne):
        if fbar:
            Wt += We[e, 0]
        else:
            for q in range(nq):
                Wt += We[e, q]
        for a in range(8):
            n = conn[e, a]
            for i in range(3):
                f[n, i] -= fe[e, a, i]
    return Wt


# ----------------------------------------------------------------------------- one-point elements in lanes
@njit(cache=True, error_model="numpy", inline="always")
def _gather_lanes(x, conn, e0, nb, XL):
    """XL[NL (3 a + i) + q] = x[conn[e0 + q, a], i] for lanes q < nb (node coordinates, lane = element)."""
    k = conn.shape[1]
    for q in range(nb):
        e = e0 + q
        for a in range(k):
            n = conn[e, a]
            XL[NL * (3 * a) + q] = x[n, 0]
            XL[NL * (3 * a + 1) + q] = x[n, 1]
            XL[NL * (3 * a + 2) + q] = x[n, 2]


@njit(cache=True, error_model="numpy", inline="always")
def _onepoint_F_lanes(XL, bt, nb, k, dGT, S):
    """F of the elements of lane batch bt -> S[O_F]: F_ij = sum_a x_ai dG_aj, nodes summed in order.

    dGT (n_batches, k, 3, NL): the one-point gradients (tet4 dN, reduced-hex8 b) lane-last, zero-padded."""
    for q in range(nb):
        f00 = 0.0
        f01 = 0.0
        f02 = 0.0
        f10 = 0.0
        f11 = 0.0
        f12 = 0.0
        f20 = 0.0
        f21 = 0.0
        f22 = 0.0
        for a in range(k):
            x0 = XL[NL * (3 * a) + q]
            x1 = XL[NL * (3 * a + 1) + q]
            x2 = XL[NL * (3 * a + 2) + q]
            d0 = dGT[bt, a, 0, q]
            d1 = dGT[bt, a, 1, q]
            d2 = dGT[bt, a, 2, q]
            f00 += x0 * d0
            f01 += x0 * d1
            f02 += x0 * d2
            f10 += x1 * d0
            f11 += x1 * d1
            f12 += x1 * d2
            f20 += x2 * d0
            f21 += x2 * d1
            f22 += x2 * d2
        S[O_F + q] = f00
        S[O_F + 8 + q] = f01
        S[O_F + 16 + q] = f02
        S[O_F + 24 + q] = f10
        S[O_F + 32 + q] = f11
        S[O_F + 40 + q] = f12
        S[O_F + 48 + q] = f20
        S[O_F + 56 + q] = f21
        S[O_F + 64 + q] = f22


@njit(cache=True, error_model="numpy", inline="always")
def _onepoint_stress_terms(S, bt, nb, k, dGT, c, FE):
    """FE[NL (3 a + i) + q] = c_q (P_q dG_a)_i with c (NL,) per-lane factors (the old d = dN w products
    when c holds w, see callers)."""
    for a in range(k):
        for q in range(nb):
            d0 = dGT[bt, a, 0, q] * c[q]
            d1 = dGT[bt, a, 1, q] * c[q]
            d2 = dGT[bt, a, 2, q] * c[q]
            FE[NL * (3 * a) + q] = S[O_P + q] * d0 + S[O_P + 8 + q] * d1 + S[O_P + 16 + q] * d2
            FE[NL * (3 * a + 1) + q] = S[O_P + 24 + q] * d0 + S[O_P + 32 + q] * d1 + S[O_P + 40 + q] * d2
            FE[NL * (3 * a + 2) + q] = S[O_P + 48 + q] * d0 + S[O_P + 56 + q] * d1 + S[O_P + 64 + q] * d2


@njit(cache=True, error_model="numpy")
def _forces_tet4(x, conn, dGT, w0, prm, scale, f):
    """Constant-strain tet4: W = sum_e s_e w0_e W(F_e); f -= dW/dx (dGT: _onepoint_F_lanes)."""
    S = np.empty(N_SCR)
    XL = np.empty(12 * NL)
    FE = np.empty(12 * NL)
    wl = np.empty(NL)
    ne = conn.shape[0]
    Wt = 0.0
    for bt in range(dGT.shape[0]):
        e0 = NL * bt
        nb = min(NL, ne - e0)
        _gather_lanes(x, conn, e0, nb, XL)
        _onepoint_F_lanes(XL, bt, nb, 4, dGT, S)
        _cof_lanes(S, nb)
        _cbrt_lanes(S, nb)
        _pk1_lanes(S, prm, True, nb)
        for q in range(nb):
            wl[q] = w0[e0 + q, 0]
        _onepoint_stress_terms(S, bt, nb, 4, dGT, wl, FE)  # P (dN w), as the old fe
        for q in range(nb):
            e = e0 + q
            s = scale[e]
            Wt += s * wl[q] * S[O_W + q]
            for a in range(4):
                n = conn[e, a]
                f[n, 0] -= s * FE[NL * (3 * a) + q]
                f[n, 1] -= s * FE[NL * (3 * a + 1) + q]
                f[n, 2] -= s * FE[NL * (3 * a + 2) + q]
    return Wt


@njit(cache=True, error_model="numpy")
def _forces_reduced(x, conn, bgT, gamT, V0, khg, prm, scale, f):
    """One-point hex8 with Flanagan-Belytschko stiffness hourglass control.

    F = sum_a x_a (x) b_a with b_a = (1/V0) int dN_a/dX dV (uniform gradient, FB 1981 eq. 14);
    hourglass modes q_alpha = sum_a x_a gamma_a,alpha, gamma = Gamma - b (Gamma . X) (FB eq. 42);
    W_e = s [V0 W(F) + khg/2 sum_alpha |q_alpha|^2], khg = hourglass mu V0 sum_a |b_a|^2 / 8.
    bgT (n_batches, 8, 3, NL), gamT (n_batches, 8, 4, NL): b and gamma lane-last.
    """
    S = np.empty(N_SCR)
    XL = np.empty(24 * NL)
    FE = np.empty(24 * NL)
    QH = np.empty(12 * NL)
    cl = np.empty(NL)
    kl = np.empty(NL)
    El = np.empty(NL)
    ne = conn.shape[0]
    Wt = 0.0
    for bt in range(bgT.shape[0]):
        e0 = NL * bt
        nb = min(NL, ne - e0)
        _gather_lanes(x, conn, e0, nb, XL)
        _onepoint_F_lanes(XL, bt, nb, 8, bgT, S)
        _cof_lanes(S, nb)
        _cbrt_lanes(S, nb)
        _pk1_lanes(S, prm, True, nb)
        for al in range(4):
            for i in range(3):
                for q in range(nb):
                    acc = 0.0
                    for a in range(8):
                        acc += XL[NL * (3 * a + i) + q] * gamT[bt, a, al, q]
                    QH[NL * (3 * al + i) + q] = acc
        for q in range(nb):
            s = scale[e0 + q]
            c = s * V0[e0 + q]
            k = s * khg[e0 + q]
            cl[q] = c
            kl[q] = k
            hq = 0.0
            for r in range(12):
                hq += QH[NL * r + q] * QH[NL * r + q]
            El[q] = c * S[O_W + q] + 0.5 * k * hq
        for a in range(8):
            for i in range(3):
                for q in range(nb):
                    r = O_P + 24 * i + q
                    FE[NL * (3 * a + i) + q] = (
                        cl[q] * (S[r] * bgT[bt, a, 0, q] + S[r + 8] * bgT[bt, a, 1, q] + S[r + 16] * bgT[bt, a, 2, q])
                        + kl[q] * (QH[NL * i + q] * gamT[bt, a, 0, q] + QH[NL * (3 + i) + q] * gamT[bt, a, 1, q]
                                   + QH[NL * (6 + i) + q] * gamT[bt, a, 2, q]
                                   + QH[NL * (9 + i) + q] * gamT[bt, a, 3, q]))
        for q in range(nb):
            e = e0 + q
            Wt += El[q]
            for a in range(8):
                n = conn[e, a]
                f[n, 0] -= FE[NL * (3 * a) + q]
                f[n, 1] -= FE[NL * (3 * a + 1) + q]
                f[n, 2] -= FE[NL * (3 * a + 2) + q]
    return Wt


@njit(cache=True, error_model="numpy")
def _forces_anp(x, conn, dGT, V0, Vn, prm, scale, f, vn, mn, pn, cofs, Js):
    """tet4 averaged nodal pressure (Bonet & Burton 1998; NiftySim T4ANP).

    Nodal volumes V_a = sum_{e ni a} V0_e / 4 (precomputed, Vn), v_a = sum_e v_e / 4, J_a = v_a / V_a.
    W = sum_e s_e V0_e W_iso(F_e) + sum_a m_a U(J_a), m_a = sum_{e ni a} s_e V0_e / 4 (so a uniform
    s multiplies everything). dW/dx_b = ... + sum_e pbar_e dv_e/dx_b, pbar_e = (1/4) sum_{a in e} p_a,
    p_a = m_a U'(J_a) / V_a, dv_e/dx_b = V0_e cof(F_e) dN_b.
    vn, mn, pn : (n_nodes,) scratch; cofs : (ne, 3, 3), Js : (ne,) scratch (cof(F_e), J_e).
    """
    S = np.empty(N_SCR)
    XL = np.empty(12 * NL)
    FE = np.empty(12 * NL)
    one = np.ones(NL)
    K = prm[4]
    ne = conn.shape[0]
    nn = Vn.shape[0]
    vn[:] = 0.0
    mn[:] = 0.0
    Wt = 0.0
    for bt in range(dGT.shape[0]):
        e0 = NL * bt
        nb = min(NL, ne - e0)
        _gather_lanes(x, conn, e0, nb, XL)
        _onepoint_F_lanes(XL, bt, nb, 4, dGT, S)
        _cof_lanes(S, nb)
        _cbrt_lanes(S, nb)
        _pk1_lanes(S, prm, False, nb)
        _onepoint_stress_terms(S, bt, nb, 4, dGT, one, FE)  # P dN (x 1.0: exact)
        for q in range(nb):
            e = e0 + q
            for i in range(3):
                for j in range(3):
                    cofs[e, i, j] = S[O_C + 8 * (3 * i + j) + q]
            J = S[O_J + q]
            Js[e] = J
            c = scale[e] * V0[e]
            Wt += c * S[O_W + q]
            for a in range(4):
                n = conn[e, a]
                f[n, 0] -= c * FE[NL * (3 * a) + q]
                f[n, 1] -= c * FE[NL * (3 * a + 1) + q]
                f[n, 2] -= c * FE[NL * (3 * a + 2) + q]
                vn[n] += 0.25 * V0[e] * J
                mn[n] += 0.25 * c
    for n in range(nn):
        if Vn[n] > 0.0:
            Ja = vn[n] / Vn[n]
            Wt += mn[n] * 0.5 * K * (Ja - 1.0) * (Ja - 1.0)
            pn[n] = mn[n] * K * (Ja - 1.0) / Vn[n]
        else:
            pn[n] = 0.0
    for e in range(ne):
        pb = 0.25 * (pn[conn[e, 0]] + pn[conn[e, 1]] + pn[conn[e, 2]] + pn[conn[e, 3]]) * V0[e]
        bt = e // NL
        q = e - NL * bt
        for a in range(4):
            n = conn[e, a]
            d0 = dGT[bt, a, 0, q]
            d1 = dGT[bt, a, 1, q]
            d2 = dGT[bt, a, 2, q]
            for i in range(3):
                f[n, i] -= pb * (cofs[e, i, 0] * d0 + cofs[e, i, 1] * d1 + cofs[e, i, 2] * d2)
    return Wt
