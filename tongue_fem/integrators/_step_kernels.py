"""Numba kernels of the damping products, the central-difference step's array work and the
implicit dynamic residual's (private; wrappers in :mod:`.damping`, :mod:`.central_difference` and
:mod:`.implicit`).

They do the NumPy code's operations in its order, so the numbers are the same bits: the block
product sums a row's entries in column order as SciPy's csr_matvec does, ``np.sum`` is NumPy's
pairwise sum (:func:`tongue_fem._sums._np_sum`). Arrays are the flat (3 n_nodes,) views of the
(n_nodes, 3) nodal arrays, dof 3 i + k.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .._sums import _np_sum
from ._kernels import _project, _weighted_sq_norm


@njit(cache=True, inline="always")
def _damping_row(bptr, bcol, bval, has_k, alpha, beta, mass, v, i, out):
    """Node i's three rows of C v (:func:`_damping_force`) into out[3 i:3 i + 3]."""
    am = alpha * mass[i]
    c0 = am * v[3 * i]
    c1 = am * v[3 * i + 1]
    c2 = am * v[3 * i + 2]
    if has_k:
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        for b in range(bptr[i], bptr[i + 1]):
            j = 3 * bcol[b]
            v0, v1, v2 = v[j], v[j + 1], v[j + 2]
            s0 += bval[b, 0, 0] * v0
            s0 += bval[b, 0, 1] * v1
            s0 += bval[b, 0, 2] * v2
            s1 += bval[b, 1, 0] * v0
            s1 += bval[b, 1, 1] * v1
            s1 += bval[b, 1, 2] * v2
            s2 += bval[b, 2, 0] * v0
            s2 += bval[b, 2, 1] * v1
            s2 += bval[b, 2, 2] * v2
        c0 = c0 + beta * s0
        c1 = c1 + beta * s1
        c2 = c2 + beta * s2
    out[3 * i] = c0
    out[3 * i + 1] = c1
    out[3 * i + 2] = c2


@njit(cache=True)
def _damping_force(bptr, bcol, bval, has_k, alpha, beta, mass, v, out):
    """out = C v = (alpha m_i) v + beta K0 v (Damping.force), v and out (3n,).

    K0 in 3 x 3 node blocks (block row I: blocks bptr[I]:bptr[I + 1], node columns bcol, values
    bval (nb, 3, 3)): each dof row sums its entries in ascending column order, as SciPy's
    csr_matvec does on the sorted CSR matrix (a block's structural zeros add 0.0, which leaves a
    finite sum unchanged): the same bits with one column index per nine entries.
    """
    for i in range(mass.shape[0]):
        _damping_row(bptr, bcol, bval, has_k, alpha, beta, mass, v, i, out)


@njit(cache=True)
def _scaled_difference(f, Cv, dt, r):
    """r = (f - Cv) dt, all (3n,): the explicit step's right-hand side from its damping force."""
    for d in range(f.shape[0]):
        r[d] = (f[d] - Cv[d]) * dt


@njit(cache=True)
def _damped_residual(bptr, bcol, bval, has_k, alpha, beta, mass, v, f, dt, Cv, r):
    """Cv = C v and r = (f - C v) dt (the explicit step's right-hand side), all (3n,)."""
    _damping_force(bptr, bcol, bval, has_k, alpha, beta, mass, v, Cv)
    _scaled_difference(f, Cv, dt, r)


@njit(cache=True)
def _damping_force_update(bptr, bcol, bval, alpha, beta, mass, v, v_new, rec_nodes, rec_gen, r, dq, c,
                          corr_rows, corr_blocks, slot_of, e_nodes, e_gen, e_off, e, direct_nodes, held_dofs,
                          Cv, Cv_new):
    """Cv_new = C v_new after a central-difference step with the implicit damping, without the full
    product (CentralDifference's damping-force recursion), nodal arrays (3n,) (e_off, e (q, 3)):

    * at the dofs d = 3 i + a of a node i = rec_nodes[k] whose dofs are free (generalised indices
      rec_gen[k] + a), from the step's own equation (M + c C) T dq = r, c = dt / 2, whose row d
      reads m_i dq + c (C T dq)_d = r_d: Cv_new[d] = Cv[d] + (r[d] - m_i dq) / c + (C e)_d, where
      e = (v_new - v) - T dq is the velocity change T dq does not give: at the rigid nodes (the
      chord velocity with the current rotation against T's V + omega x r, r the offsets e_off at
      the factorised state) and prescribed nodes (T dq = 0) that K0 couples d to; e at the moved
      node e_nodes[s] (slot s = slot_of[node], generalised index of its region e_gen[s], -1 for a
      prescribed node), (C e)_d = beta sum K0_dj e_j over the blocks corr_blocks of the rows
      corr_rows (alpha M e is 0 at a free node);
    * at the nodes direct_nodes (rigid, prescribed, partly fixed), the rows of
      :func:`_damping_force` of v_new, its operations in its order;
    * 0 at the held dofs held_dofs (fixed, v = 0: their rows only ever multiply a zero velocity
      in the energy sums, and the generalised dofs do not read them).
    """
    for s in range(e_nodes.shape[0]):
        j = e_nodes[s]
        g = e_gen[s]
        for a in range(3):
            e[s, a] = v_new[3 * j + a] - v[3 * j + a]
        if g >= 0:
            w0, w1, w2 = dq[g + 3], dq[g + 4], dq[g + 5]
            r0, r1, r2 = e_off[s, 0], e_off[s, 1], e_off[s, 2]
            e[s, 0] -= dq[g] + (w1 * r2 - w2 * r1)
            e[s, 1] -= dq[g + 1] + (w2 * r0 - w0 * r2)
            e[s, 2] -= dq[g + 2] + (w0 * r1 - w1 * r0)
    for k in range(held_dofs.shape[0]):
        Cv_new[held_dofs[k]] = 0.0
    for k in range(rec_nodes.shape[0]):
        i = rec_nodes[k]
        m = mass[i]
        g = rec_gen[k]
        for a in range(3):
            d = 3 * i + a
            Cv_new[d] = Cv[d] + (r[d] - m * dq[g + a]) / c
    for p in range(corr_rows.shape[0]):
        i = corr_rows[p]
        b = corr_blocks[p]
        s = slot_of[bcol[b]]
        e0, e1, e2 = e[s, 0], e[s, 1], e[s, 2]
        Cv_new[3 * i] += beta * (bval[b, 0, 0] * e0 + bval[b, 0, 1] * e1 + bval[b, 0, 2] * e2)
        Cv_new[3 * i + 1] += beta * (bval[b, 1, 0] * e0 + bval[b, 1, 1] * e1 + bval[b, 1, 2] * e2)
        Cv_new[3 * i + 2] += beta * (bval[b, 2, 0] * e0 + bval[b, 2, 1] * e1 + bval[b, 2, 2] * e2)
    for p in range(direct_nodes.shape[0]):
        _damping_row(bptr, bcol, bval, True, alpha, beta, mass, v_new, direct_nodes[p], Cv_new)


@njit(cache=True)
def _advance(x, v, dq, free_dofs, dt, x_new, v_new):
    """v_new = v, x_new = x, then at the free dofs v_new += dq and x_new += dt v_new (all (3n,))."""
    for d in range(x.shape[0]):
        v_new[d] = v[d]
        x_new[d] = x[d]
    for j in range(free_dofs.shape[0]):
        d = free_dofs[j]
        v_new[d] = v_new[d] + dq[j]
        x_new[d] = x_new[d] + dt * v_new[d]


@njit(cache=True)
def _place_rigid(nodes, offsets0, com, R, x, dt, x_new, v_new):
    """Nodes of one rigid region at com + R offsets0 (x (n, 3)), their chord velocity
    (x_new - x) / dt, both (n, 3)."""
    for p in range(nodes.shape[0]):
        j = nodes[p]
        for k in range(3):
            o = offsets0[p, 0] * R[k, 0] + offsets0[p, 1] * R[k, 1] + offsets0[p, 2] * R[k, 2]
            x_new[j, k] = com[k] + o
            v_new[j, k] = (x_new[j, k] - x[j, k]) / dt


@njit(cache=True)
def _hold(fixed, X, x_new, v_new):
    """x_new = X and v_new = 0 at the held nodes ``fixed`` (all (n, 3))."""
    for p in range(fixed.shape[0]):
        j = fixed[p]
        for k in range(3):
            x_new[j, k] = X[j, k]
            v_new[j, k] = 0.0


@njit(cache=True)
def _step_sums(v, v_new, x, x_new, mass, Cv, fnc, pva, use_pva, va, buf):
    """The step's energy sums (module docstring), all (3n,) but mass (n,):

    va = (v + v_new) / 2 (written); returns (sum va Cv, sum pva Cv (0 unless use_pva),
    sum fnc (x_new - x), sum (m v) v_new, all finite(x_new)). ``buf`` (3n,) is scratch.
    """
    n3 = v.shape[0]
    s_prev = 0.0
    if use_pva:  # first: pva may be the buffer va is written into
        for d in range(n3):
            buf[d] = pva[d] * Cv[d]
        s_prev = _np_sum(buf, n3)
    for d in range(n3):
        va[d] = 0.5 * (v[d] + v_new[d])
    for d in range(n3):
        buf[d] = va[d] * Cv[d]
    s_cur = _np_sum(buf, n3)
    for d in range(n3):
        buf[d] = fnc[d] * (x_new[d] - x[d])
    s_work = _np_sum(buf, n3)
    for d in range(n3):
        buf[d] = (mass[d // 3] * v[d]) * v_new[d]
    s_kin = _np_sum(buf, n3)
    finite = True
    for d in range(n3):
        if not np.isfinite(x_new[d]):
            finite = False
            break
    return s_cur, s_prev, s_work, s_kin, finite


@njit(cache=True)
def _dynamic_residual(bptr, bcol, bval, has_k, alpha, beta, mass_c, mass, v1, a1, fe, fc, fnc, w1, w0, Cv0, f0,
                      free_dofs, nodes_ptr, nodes, x, coms, weights, Ma, Cv, r, R, buf, out, sq):
    """An implicit dynamic step's residual after its forces (implicit._DynamicStep.residual), in
    the NumPy code's operations and order:

        Cv = C v1 (_damping_force),  Ma = m a1,  r = Ma + w1 (Cv - ((fe + fc) + fnc))
        [+ w0 (Cv0 - f0) when w0 != 0],  R = T^T r,
        sq = the weighted squared norms |T^T z|_w^2 of z = Ma, Cv, fe, fc + fnc (the scale's terms).

    Nodal arrays (n, 3) C-contiguous (Ma, Cv, r, buf written; buf scratch), R and out (n_gen,)
    (out scratch), sq (4,); mass_c (n,) the damping's nodal masses, mass (n,) the model's [kg];
    free_dofs, nodes_ptr, nodes, coms, weights as DofMap.project uses them.
    """
    n = mass.shape[0]
    _damping_force(bptr, bcol, bval, has_k, alpha, beta, mass_c, v1.reshape(-1), Cv.reshape(-1))
    for i in range(n):
        m = mass[i]
        for k in range(3):
            a = m * a1[i, k]
            Ma[i, k] = a
            f = (fe[i, k] + fc[i, k]) + fnc[i, k]
            rr = a + w1 * (Cv[i, k] - f)
            if w0 != 0.0:
                rr = rr + w0 * (Cv0[i, k] - f0[i, k])
            r[i, k] = rr
            buf[i, k] = fc[i, k] + fnc[i, k]
    _project(Ma, free_dofs, nodes_ptr, nodes, x, coms, out)
    sq[0] = _weighted_sq_norm(out, weights)
    _project(Cv, free_dofs, nodes_ptr, nodes, x, coms, out)
    sq[1] = _weighted_sq_norm(out, weights)
    _project(fe, free_dofs, nodes_ptr, nodes, x, coms, out)
    sq[2] = _weighted_sq_norm(out, weights)
    _project(buf, free_dofs, nodes_ptr, nodes, x, coms, out)
    sq[3] = _weighted_sq_norm(out, weights)
    _project(r, free_dofs, nodes_ptr, nodes, x, coms, R)
