"""numba tangent kernels of the element blocks: d2W/dx2 with the analytic Yeoh tangent.

Conventions as in _kernels.py. Tangent kernels ADD d2W/dx2 into the CSR data array through a
precomputed scatter map: the entry (3 i + r, 3 j + c) of node block b lives at
data[base[b] + r * stride[b] + c]; for the node pair (a, b) of element e, eb[e, a, b] = base[blk]
(blk = emap[e, a, b]) and es[e, a] = the row stride of node a's block row, precomputed per element.

The material tangent A = dP/dF is never formed: its 7 coefficients on F, G = cof(F), M
(materials/_kernels.py, _coeffs_lanes) are contracted with the shape gradients node pair by node pair
(_point_vectors, _pair_blocks), on the upper block triangle b >= a only; the lower triangle is its transpose at the
scatter (the element matrix is exactly symmetric). Replaces the complex-step material tangent and the
dense B^T A B of the pre-issue-16 kernels (tests/legacy_kernels.py): same matrix to ~1e-15 relative,
different rounding (tests/test_kernels_unchanged.py records the difference). J^(1/3) comes from
materials/_kernels.py's _cbrt_lanes, inlined here as in the force kernels (a vectorised iteration since
round 4 of issue 16; numba's cache of this file is invalidated only by an edit of this file, which is
why this sentence names it: a cache compiled with the older libm cube root is not reused).

Parallel variant (_tangent_hex8_par): the elements by colour (no two of a colour share a node), each
colour's elements over threads, each scattering its own matrix: every entry receives its element
contributions in colour order for any thread count (deterministic; the serial kernel sums in element
order, so the two agree to rounding, ~1e-16 relative).
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..materials._kernels import (N_COEFFS, NL, O_C, O_CF, O_F, O_J, O_JI, O_M, _cbrt_lanes,
                                  _coeffs_lanes, _cof_lanes)
from ._kernels import N_SCR, _gather_lanes, _hex8_F_lanes, _onepoint_F_lanes



@njit(cache=True, error_model="numpy")
def _weigh(S, q, c, dj, cw):
    """cw = c * (tangent coefficients of lane q) plus dj d2J/dF2: d2J/dF_iJ dF_kL = (G_iJ G_kL - G_iL G_kJ)/J,
    i.e. cw3 += dj / J, cw4 -= dj / J."""
    for t in range(N_COEFFS):
        cw[t] = c * S[O_CF + NL * t + q]
    if dj != 0.0:
        d = dj * S[O_JI + q]
        cw[3] += d
        cw[4] -= d


O_KB = 200  # element matrix in W: Ke[(a, i), (b, k)] at W[O_KB + 64 (3 i + k) + 8 a + b] (b >= a read)
O_GU = O_KB + 576  # G_ab without weight (c01 terms)
NW = O_GU + 8


@njit(cache=True, error_model="numpy", inline="always")
def _clear_Ke(W, k):
    """Zero the element matrix of a k-node element in W."""
    for m in range(9):
        for a in range(k):
            for b in range(k):
                W[O_KB + 64 * m + 8 * a + b] = 0.0


@njit(cache=True, error_model="numpy", inline="always")
def _point_vectors(dq, S, q, cw, c01, W, k):
    """The node vectors of one point's contribution to Ke[a i, b k] = sum_JL dN_aJ A_iJkL dN_bL, for
    the blocks b >= a (read by the scatter), A at lane q of S; the blocks themselves are
    :func:`_pair_blocks`' (called by :func:`_point_stiffness_hex8` and :func:`_point_stiffness`).

    A = cw0 II + cw1 F(x)F + cw2 (F(x)G + G(x)F) + cw3 G(x)G + cw4 G[x]G + cw5 (M(x)G + G(x)M)
        + cw6 (F[x]F + 1(x)_C + B(x)_1)   (materials/_kernels.py; cw already weighted).
    Contracting each product with dN_a (left) and dN_b (right), u_a = F dN_a, g_a = G dN_a, m_a = M dN_a,
    G_ab = dN_a . dN_b:  II -> d_ik G_ab;  X(x)Y -> x_ai y_bk;  X[x]Y -> x_bi y_ak;  1(x)_C -> d_ik u_a.u_b;
    B(x)_1 -> B_ik G_ab. So the 3x3 block is (cw0 G_ab + cw6 u_a.u_b) I + u_a p_b^T + g_a r_b^T + x_a-swap
    [+ c01 terms] with p = cw1 u + cw2 g, r = cw2 u + cw3 g + cw5 m, x = cw4 g, v = cw5 g, y = cw6 u.
    dq : (3, k), dq[j, b] = dN_b/dX_j; c01 : bool (M, B, F[x]F terms); W : (NW,) work array, the node
    vectors (component c of node b at W[8 c + b]) and the element matrix (O_KB). Everything in one array,
    so the b loops vectorise without run-time alias checks. The node-pair loops (:func:`_pair_blocks`)
    run over whole lanes of b, some blocks b < a included (computed, never read): with the hex8's
    constant k = 8, b = 0..7 for a < 4 (two <4 x double> lanes) and b = 4..7 for a >= 4 (one), 48 of
    the 64 blocks, where the triangle's 8 - a trips had run scalar; for other k, b = 0..k-1. The blocks
    b >= a get the operations they had (the same bits; the ICP tongue's F-bar tangent 3.6-4.0 -> 2.7-3.3
    ms with all 64 blocks in round 9 of issue 16, 2.98-3.15 -> 2.62-2.92 ms with 48 in round 10).
    """
    f00 = S[O_F + q]
    f01 = S[O_F + 8 + q]
    f02 = S[O_F + 16 + q]
    f10 = S[O_F + 24 + q]
    f11 = S[O_F + 32 + q]
    f12 = S[O_F + 40 + q]
    f20 = S[O_F + 48 + q]
    f21 = S[O_F + 56 + q]
    f22 = S[O_F + 64 + q]
    g00 = S[O_C + q]
    g01 = S[O_C + 8 + q]
    g02 = S[O_C + 16 + q]
    g10 = S[O_C + 24 + q]
    g11 = S[O_C + 32 + q]
    g12 = S[O_C + 40 + q]
    g20 = S[O_C + 48 + q]
    g21 = S[O_C + 56 + q]
    g22 = S[O_C + 64 + q]
    w0 = cw[0]
    w1 = cw[1]
    w2 = cw[2]
    w3 = cw[3]
    w4 = cw[4]
    w5 = cw[5]
    w6 = cw[6]
    for b in range(k):
        d0 = dq[0, b]
        d1 = dq[1, b]
        d2 = dq[2, b]
        u0 = f00 * d0 + f01 * d1 + f02 * d2
        u1 = f10 * d0 + f11 * d1 + f12 * d2
        u2 = f20 * d0 + f21 * d1 + f22 * d2
        h0 = g00 * d0 + g01 * d1 + g02 * d2
        h1 = g10 * d0 + g11 * d1 + g12 * d2
        h2 = g20 * d0 + g21 * d1 + g22 * d2
        W[b] = u0
        W[8 + b] = u1
        W[16 + b] = u2
        W[24 + b] = h0
        W[32 + b] = h1
        W[40 + b] = h2
        W[48 + b] = w1 * u0 + w2 * h0
        W[56 + b] = w1 * u1 + w2 * h1
        W[64 + b] = w1 * u2 + w2 * h2
        W[72 + b] = w2 * u0 + w3 * h0
        W[80 + b] = w2 * u1 + w3 * h1
        W[88 + b] = w2 * u2 + w3 * h2
        W[96 + b] = w4 * h0
        W[104 + b] = w4 * h1
        W[112 + b] = w4 * h2
    if c01:
        for i in range(3):
            m0 = S[O_M + 24 * i + q]
            m1 = S[O_M + 24 * i + 8 + q]
            m2 = S[O_M + 24 * i + 16 + q]
            for b in range(k):
                m = m0 * dq[0, b] + m1 * dq[1, b] + m2 * dq[2, b]
                W[72 + 8 * i + b] += w5 * m
                W[120 + 8 * i + b] = m
                W[144 + 8 * i + b] = w5 * W[24 + 8 * i + b]
                W[168 + 8 * i + b] = w6 * W[8 * i + b]


@njit(cache=True, error_model="numpy", inline="always")
def _point_stiffness(dq, S, q, cw, c01, W, k):
    """:func:`_point_stiffness_hex8`'s contribution for any node count k: the pair loops over b =
    0..k-1 for every a (the tet4's). Two functions rather than a branch on k: numba inlines before it
    prunes, so a branch compiled the hex8's eight pair loops into every caller as dead code (the tet4
    tangent's cold compile 15.5-19.5 -> 11.4-15.4 s on a 2.0 GHz core without them)."""
    _point_vectors(dq, S, q, cw, c01, W, k)
    w0 = cw[0]
    w6 = cw[6]
    for a in range(k):
        _pair_blocks(dq, S, q, c01, W, a, 0, k, w0, w6)


@njit(cache=True, error_model="numpy", inline="always")
def _point_stiffness_hex8(dq, S, q, cw, c01, W):
    """:func:`_point_vectors` and :func:`_pair_blocks` of an 8-node element (the hex8's, full, F-bar
    and reduced): the blocks b >= a lie in b >= 0 for a < 4 and in b >= 4 for a >= 4."""
    _point_vectors(dq, S, q, cw, c01, W, 8)
    w0 = cw[0]
    w6 = cw[6]
    for a in range(4):
        _pair_blocks(dq, S, q, c01, W, a, 0, 8, w0, w6)
    for a in range(4, 8):
        _pair_blocks(dq, S, q, c01, W, a, 4, 8, w0, w6)


@njit(cache=True, error_model="numpy", inline="always")
def _pair_blocks(dq, S, q, c01, W, a, b0, k, w0, w6):
    """The blocks (a, b), b0 <= b < k, of one point's contribution (:func:`_point_vectors`, whose
    node vectors it reads from W, and w0 = cw[0], w6 = cw[6] its weighted coefficients): every b
    loop over the lanes b0..k (b0 = 4 for a hex8 node a >= 4: :func:`_point_stiffness_hex8`)."""
    da0 = dq[0, a]
    da1 = dq[1, a]
    da2 = dq[2, a]
    ua0 = W[a]
    ua1 = W[8 + a]
    ua2 = W[16 + a]
    for b in range(b0, k):
        G = da0 * dq[0, b] + da1 * dq[1, b] + da2 * dq[2, b]
        W[O_GU + b] = G
        W[192 + b] = w0 * G
    if c01:
        for b in range(b0, k):
            W[192 + b] += w6 * (ua0 * W[b] + ua1 * W[8 + b] + ua2 * W[16 + b])
    ga0 = W[24 + a]
    ga1 = W[32 + a]
    ga2 = W[40 + a]
    xa0 = W[96 + a]
    xa1 = W[104 + a]
    xa2 = W[112 + a]
    o = O_KB + 8 * a
    for b in range(b0, k):
        pb0 = W[48 + b]
        pb1 = W[56 + b]
        pb2 = W[64 + b]
        rb0 = W[72 + b]
        rb1 = W[80 + b]
        rb2 = W[88 + b]
        gb0 = W[24 + b]
        gb1 = W[32 + b]
        gb2 = W[40 + b]
        dg = W[192 + b]
        W[o + b] += ua0 * pb0 + ga0 * rb0 + gb0 * xa0 + dg
        W[o + 64 + b] += ua0 * pb1 + ga0 * rb1 + gb0 * xa1
        W[o + 128 + b] += ua0 * pb2 + ga0 * rb2 + gb0 * xa2
        W[o + 192 + b] += ua1 * pb0 + ga1 * rb0 + gb1 * xa0
        W[o + 256 + b] += ua1 * pb1 + ga1 * rb1 + gb1 * xa1 + dg
        W[o + 320 + b] += ua1 * pb2 + ga1 * rb2 + gb1 * xa2
        W[o + 384 + b] += ua2 * pb0 + ga2 * rb0 + gb2 * xa0
        W[o + 448 + b] += ua2 * pb1 + ga2 * rb1 + gb2 * xa1
        W[o + 512 + b] += ua2 * pb2 + ga2 * rb2 + gb2 * xa2 + dg
    if c01:
        for i in range(3):
            mai = W[120 + 8 * i + a]
            for kk in range(3):
                yak = W[168 + 8 * kk + a]
                bik = (S[O_F + 24 * i + q] * S[O_F + 24 * kk + q]
                       + S[O_F + 24 * i + 8 + q] * S[O_F + 24 * kk + 8 + q]
                       + S[O_F + 24 * i + 16 + q] * S[O_F + 24 * kk + 16 + q])
                oo = o + 64 * (3 * i + kk)
                for b in range(b0, k):
                    W[oo + b] += mai * W[144 + 8 * kk + b] + W[8 * i + b] * yak + w6 * W[O_GU + b] * bik


@njit(cache=True, error_model="numpy")
def _scatter_Ke_sym(eb, es, e, W, data):
    """data += Ke of element e from its upper block triangle (b >= a): block (b, a) = block (a, b)^T.

    eb (ne, k, k): CSR offset of the block of each node pair (base[emap]); es (ne, k): the row stride of
    the block rows of each node (stride[emap[:, a, a]]; the same for every block of a node row)."""
    k = eb.shape[1]
    for a in range(k):
        sa = es[e, a]
        for b in range(a, k):
            o = eb[e, a, b]
            t = O_KB + 8 * a + b
            for r in range(3):
                for c in range(3):
                    data[o + r * sa + c] += W[t + 64 * (3 * r + c)]
            if b != a:
                o = eb[e, b, a]
                sb = es[e, b]
                for r in range(3):
                    for c in range(3):
                        data[o + r * sb + c] += W[t + 64 * (3 * c + r)]


# ----------------------------------------------------------------------------- hex8 full / F-bar
@njit(cache=True, error_model="numpy", inline="always")
def _hex8_Ke(x, conn, e, dNq, dNt, dNw, w0, V0, prm, s, fbar, S, X, cw, G, W, nq, k):
    """Upper block triangle of the hex8 element matrix into W[O_KB] (zeroed here).

    full: s sum_q w0_q B^T A B. F-bar: s [sum_q w0_q B^T A_iso B + V0 (K dJm dJm^T + U'(Jm) d2Jm)],
    dJm = G / V0 with G_a = sum_q w0_q cof(F_q) dN_aq, d2Jm = (1/V0) sum_q w0_q d2J_q (the d2J_q term
    enters the point coefficients, _weigh). G : (3, 8) scratch. nq, k : the points and nodes (the
    callers pass the 2x2x2 rule's 8 and 8 as constants: LLVM then vectorises the lane loops).
    """
    K = prm[4]
    c01 = prm[1] != 0.0
    _clear_Ke(W, 8)
    _hex8_F_lanes(x, conn, e, dNt, nq, S, X)
    _cof_lanes(S, nq)
    _cbrt_lanes(S, nq)
    _coeffs_lanes(S, prm, not fbar, nq)
    pK = 0.0
    if fbar:
        v = 0.0
        for q in range(nq):
            v += w0[e, q] * S[O_J + q]
        for i in range(3):
            for a in range(8):
                G[i, a] = 0.0
        for q in range(nq):  # G_a = sum_q w0_q cof(F_q) dN_aq, vectorised over the nodes (dNw = w0 dN)
            for i in range(3):
                c0 = S[O_C + 24 * i + q]
                c1 = S[O_C + 24 * i + 8 + q]
                c2 = S[O_C + 24 * i + 16 + q]
                for a in range(k):
                    G[i, a] += c0 * dNw[e, q, 0, a] + c1 * dNw[e, q, 1, a] + c2 * dNw[e, q, 2, a]
        Jm = v / V0[e]
        pK = s * K * (Jm - 1.0)  # s V0 U'(Jm) (1/V0) per w0_q d2J_q
    for q in range(nq):
        w = w0[e, q]
        _weigh(S, q, s * w, pK * w, cw)
        _point_stiffness_hex8(dNq[e, q], S, q, cw, c01, W)
    if fbar:
        c1 = s * K / V0[e]  # s V0 K (G/V0)(G/V0)^T
        for a in range(4):  # the blocks b >= a: in b >= 0 for a < 4, b >= 4 after (as in _point_stiffness_hex8)
            _dilatation_blocks(W, G, c1, a, 0, k)
        for a in range(4, 8):
            _dilatation_blocks(W, G, c1, a, 4, k)


@njit(cache=True, error_model="numpy", inline="always")
def _dilatation_blocks(W, G, c1, a, b0, k):
    """W[(a, i), (b, kk)] += c1 G_ia G_kk,b for b0 <= b < k (the F-bar dilatation term of _hex8_Ke)."""
    for i in range(3):
        ci = c1 * G[i, a]
        for kk in range(3):
            o = O_KB + 64 * (3 * i + kk) + 8 * a
            for b in range(b0, k):
                W[o + b] += ci * G[kk, b]


@njit(cache=True, error_model="numpy")
def _tangent_hex8(x, conn, dNq, dNt, dNw, w0, V0, prm, scale, eb, es, data, fbar):
    """hex8 full / F-bar tangent (_hex8_Ke); dNq (ne, nq, 3, 8) the gradients node-last. The
    elements in order, by :func:`_tangent_hex8_span`, whose compiled code the parallel kernel
    shares."""
    ne = conn.shape[0]
    _tangent_hex8_span(x, conn, dNq, dNt, dNw, w0, V0, prm, scale, eb, es, data, fbar,
                       np.arange(ne), np.int64(0), ne)  # int64, not a literal 0: one compile for both


@njit(cache=True, error_model="numpy")
def _tangent_hex8_span(x, conn, dNq, dNt, dNw, w0, V0, prm, scale, eb, es, data, fbar, order, t0, t1):
    """The hex8 tangent of the elements order[t0:t1], in that order, scattered into data (all of
    them for :func:`_tangent_hex8`, a chunk of one colour for :func:`_tangent_hex8_par`). A
    function of its own, called and not inlined, so that its code (about 60 s to compile cold on a
    2.0 GHz core with _hex8_Ke in it twice, 30 s once) is compiled once for both kernels, and the parallel
    kernel's parfor holds a call, not the element (inlined there, the parfor passes took 115 s)."""
    S = np.empty(N_SCR)
    X = np.empty(24)
    cw = np.empty(N_COEFFS)
    G = np.empty((3, 8))
    W = np.empty(NW)
    if dNt.shape[3] != 8 or conn.shape[1] != 8:
        raise ValueError("the hex8 full / F-bar tangent takes 8 nodes and the 2x2x2 rule's 8 points")
    for t in range(t0, t1):
        e = order[t]
        # the 8 points and 8 nodes as constants (see _hex8_Ke); the one rule the blocks make, so
        # the element is compiled once (a second, general copy doubled the compile time)
        _hex8_Ke(x, conn, e, dNq, dNt, dNw, w0, V0, prm, scale[e], fbar, S, X, cw, G, W, 8, 8)
        _scatter_Ke_sym(eb, es, e, W, data)


@njit(cache=True, error_model="numpy", parallel=True)
def _tangent_hex8_par(x, conn, dNq, dNt, dNw, w0, V0, prm, scale, eb, es, data, fbar, order, cptr):
    """_tangent_hex8 over threads, colour by colour: the elements order[cptr[c]:cptr[c+1]] of colour c
    share no node, so their scatters never touch the same entry and each entry receives its element
    contributions in colour order, whatever the thread count (deterministic)."""
    for c in range(cptr.shape[0] - 1):
        lo = cptr[c]
        nel = cptr[c + 1] - lo
        nchunk = min(nel, 16)
        for ch in prange(nchunk):
            _tangent_hex8_span(x, conn, dNq, dNt, dNw, w0, V0, prm, scale, eb, es, data, fbar, order,
                               lo + ch * nel // nchunk, lo + (ch + 1) * nel // nchunk)


@njit(cache=True)
def _greedy_colouring(conn, n_nodes):
    """Colour the elements so that no two of a colour share a node (greedy, in element order).

    Returns order (ne,) int64, the elements sorted by colour (element order within a colour), and
    cptr (n_colours + 1,) int64 pointers into it."""
    ne, k = conn.shape
    colour = np.empty(ne, np.int64)
    # used[n] = bit mask of the colours already at node n (<= 63 colours; more raise)
    used = np.zeros(n_nodes, np.int64)
    ncol = 0
    for e in range(ne):
        m = np.int64(0)
        for a in range(k):
            m |= used[conn[e, a]]
        c = 0
        while (m >> c) & 1:
            c += 1
        if c >= 63:
            raise ValueError("element colouring needs more than 63 colours")
        colour[e] = c
        if c + 1 > ncol:
            ncol = c + 1
        for a in range(k):
            used[conn[e, a]] |= np.int64(1) << c
    cptr = np.zeros(ncol + 1, np.int64)
    for e in range(ne):
        cptr[colour[e] + 1] += 1
    for c in range(ncol):
        cptr[c + 1] += cptr[c]
    fill = cptr[:-1].copy()
    order = np.empty(ne, np.int64)
    for e in range(ne):
        order[fill[colour[e]]] = e
        fill[colour[e]] += 1
    return order, cptr


# ----------------------------------------------------------------------------- one-point elements
@njit(cache=True, error_model="numpy")
def _tangent_tet4(x, conn, dGq, dGT, w0, prm, scale, eb, es, data):
    """Constant-strain tet4: Ke = s w0 B^T A B (dGq (ne, 3, 4) = dN[:, 0] node-last, dGT the lane copy)."""
    S = np.empty(N_SCR)
    XL = np.empty(12 * NL)
    cw = np.empty(N_COEFFS)
    W = np.empty(NW)
    c01 = prm[1] != 0.0
    ne = conn.shape[0]
    for bt in range(dGT.shape[0]):
        e0 = NL * bt
        nb = min(NL, ne - e0)
        _gather_lanes(x, conn, e0, nb, XL)
        _onepoint_F_lanes(XL, bt, nb, 4, dGT, S)
        _cof_lanes(S, nb)
        _cbrt_lanes(S, nb)
        _coeffs_lanes(S, prm, True, nb)
        for q in range(nb):
            e = e0 + q
            _clear_Ke(W, 4)
            _weigh(S, q, scale[e] * w0[e, 0], 0.0, cw)
            _point_stiffness(dGq[e], S, q, cw, c01, W, 4)
            _scatter_Ke_sym(eb, es, e, W, data)


@njit(cache=True, error_model="numpy")
def _tangent_reduced(x, conn, bgq, bgT, gam, V0, khg, prm, scale, eb, es, data):
    """Ke = s [V0 b^T A b + khg sum_alpha gamma_a,alpha gamma_b,alpha I3]."""
    S = np.empty(N_SCR)
    XL = np.empty(24 * NL)
    cw = np.empty(N_COEFFS)
    W = np.empty(NW)
    c01 = prm[1] != 0.0
    ne = conn.shape[0]
    for bt in range(bgT.shape[0]):
        e0 = NL * bt
        nb = min(NL, ne - e0)
        _gather_lanes(x, conn, e0, nb, XL)
        _onepoint_F_lanes(XL, bt, nb, 8, bgT, S)
        _cof_lanes(S, nb)
        _cbrt_lanes(S, nb)
        _coeffs_lanes(S, prm, True, nb)
        for q in range(nb):
            e = e0 + q
            s = scale[e]
            _clear_Ke(W, 8)
            _weigh(S, q, s * V0[e], 0.0, cw)
            _point_stiffness_hex8(bgq[e], S, q, cw, c01, W)
            k = s * khg[e]
            for a in range(8):
                for b in range(a, 8):
                    h = k * (gam[e, a, 0] * gam[e, b, 0] + gam[e, a, 1] * gam[e, b, 1] + gam[e, a, 2] * gam[e, b, 2]
                             + gam[e, a, 3] * gam[e, b, 3])
                    for i in range(3):
                        W[O_KB + 256 * i + 8 * a + b] += h
            _scatter_Ke_sym(eb, es, e, W, data)


@njit(cache=True, error_model="numpy")
def _tangent_anp(x, conn, dGq, dGT, V0, Vn, prm, scale, eb, es, base, stride, data,
                 ne_ptr, ne_elem, ne_loc, st_ptr, pr_ptr, pr_blk, mn, vn, pn, cofs, Js):
    """d2W = sum_e s_e V0_e B^T A_iso B + sum_e pbar_e V0_e d2J_e
            + sum_a (m_a U''(J_a) / V_a^2) dv_a dv_a^T,   dv_a = sum_{e ni a} dv_e / 4.

    Star of node a: elements ne_elem[ne_ptr[a]:ne_ptr[a+1]], their nodes' local index in the star
    ne_loc (., 4); star pairs (i, j) -> block pr_blk[pr_ptr[a] + i * n_star + j].
    """
    S = np.empty(N_SCR)
    XL = np.empty(12 * NL)
    cw = np.empty(N_COEFFS)
    W = np.empty(NW)
    c01 = prm[1] != 0.0
    K = prm[4]
    ne = conn.shape[0]
    nn = Vn.shape[0]
    mn[:] = 0.0
    vn[:] = 0.0
    for bt in range(dGT.shape[0]):
        e0 = NL * bt
        nb = min(NL, ne - e0)
        _gather_lanes(x, conn, e0, nb, XL)
        _onepoint_F_lanes(XL, bt, nb, 4, dGT, S)
        _cof_lanes(S, nb)
        for q in range(nb):
            e = e0 + q
            for i in range(3):
                for j in range(3):
                    cofs[e, i, j] = S[O_C + 8 * (3 * i + j) + q]
            J = S[O_J + q]
            Js[e] = J
            for a in range(4):
                n = conn[e, a]
                vn[n] += 0.25 * V0[e] * J
                mn[n] += 0.25 * scale[e] * V0[e]
    for n in range(nn):
        if Vn[n] > 0.0:
            pn[n] = mn[n] * K * (vn[n] / Vn[n] - 1.0) / Vn[n]
        else:
            pn[n] = 0.0
    for bt in range(dGT.shape[0]):
        e0 = NL * bt
        nb = min(NL, ne - e0)
        _gather_lanes(x, conn, e0, nb, XL)
        _onepoint_F_lanes(XL, bt, nb, 4, dGT, S)
        _cof_lanes(S, nb)
        _cbrt_lanes(S, nb)
        _coeffs_lanes(S, prm, False, nb)
        for q in range(nb):
            e = e0 + q
            _clear_Ke(W, 4)
            pb = 0.25 * (pn[conn[e, 0]] + pn[conn[e, 1]] + pn[conn[e, 2]] + pn[conn[e, 3]])
            _weigh(S, q, scale[e] * V0[e], pb * V0[e], cw)
            _point_stiffness(dGq[e], S, q, cw, c01, W, 4)
            _scatter_Ke_sym(eb, es, e, W, data)
    maxs = 0
    for n in range(nn):
        m = st_ptr[n + 1] - st_ptr[n]
        if m > maxs:
            maxs = m
    dv = np.empty((maxs, 3))
    for n in range(nn):
        if Vn[n] <= 0.0:
            continue
        ns = st_ptr[n + 1] - st_ptr[n]
        dv[:ns, :] = 0.0
        for t in range(ne_ptr[n], ne_ptr[n + 1]):
            e = ne_elem[t]
            ce = 0.25 * V0[e]
            for a in range(4):
                li = ne_loc[t, a]
                for i in range(3):
                    dv[li, i] += ce * (cofs[e, i, 0] * dGq[e, 0, a] + cofs[e, i, 1] * dGq[e, 1, a]
                                       + cofs[e, i, 2] * dGq[e, 2, a])
        cn = mn[n] * K / (Vn[n] * Vn[n])
        o = pr_ptr[n]
        for i in range(ns):
            for j in range(ns):
                blk = pr_blk[o + i * ns + j]
                ob = base[blk]
                st = stride[blk]
                for r in range(3):
                    for c in range(3):
                        data[ob + r * st + c] += cn * dv[i, r] * dv[j, c]
