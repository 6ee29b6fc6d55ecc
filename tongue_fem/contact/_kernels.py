"""Numba kernels of the contact component (private): the penalty stiffness of a pair, the normal
forces and the after-step multiplier update of a frictionless pair, the same operations as the
NumPy code of
:class:`~tongue_fem.contact.contact.Contact` (its friction path), bit for bit: element-wise
operations in the same order, and sums by NumPy's own pairwise summation (:func:`tongue_fem._sums._np_sum`).

Mode codes of :func:`_augment`: 0 off, 1 always, 2 quasi_static, 3 pressing (Contact's al_update).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .._sums import _np_sum

MODES = {"off": 0, "always": 1, "quasi_static": 2, "pressing": 3}


@njit(cache=True, inline="always")
def _max0(x):
    """np.maximum(0.0, x): x when x > 0 or NaN, else 0.0."""
    return x if (x > 0.0 or x != x) else 0.0


@njit(cache=True)
def _penalty(rows, cells, e_over_h, count, area, fkn, scale, has_scale, out):
    """out (k,) [N/m] = fkn area (bincount(rows, e_over_h scale[cells]) / count): the penalty
    stiffness of :mod:`~tongue_fem.contact.penalty` (without ``has_scale``: e_over_h unscaled), each
    node's terms added in the order of ``rows`` from 0.0 as ``np.bincount`` adds them. fkn (k,) per
    node (the pair's FKN; several pairs in one call: their rows, cells, ... concatenated, rows offset)."""
    n = out.shape[0]
    for i in range(n):
        out[i] = 0.0
    for j in range(rows.shape[0]):
        out[rows[j]] += e_over_h[j] * scale[cells[j]] if has_scale else e_over_h[j]
    for i in range(n):
        out[i] = (fkn[i] * area[i]) * (out[i] / count[i])


@njit(cache=True)
def _gather_rows(x, nodes, out):
    """out[i] = x[nodes[i]] (x (n, 3), out (k, 3)): x[nodes] into an existing array."""
    for i in range(nodes.shape[0]):
        a = nodes[i]
        out[i, 0] = x[a, 0]
        out[i, 1] = x[a, 1]
        out[i, 2] = x[a, 2]


@njit(cache=True)
def _rows_equal(x, nodes, xs):
    """x[nodes] == xs, every entry (NaN unequal), without gathering x[nodes]; x (n, 3), xs (k, 3)."""
    for i in range(nodes.shape[0]):
        a = nodes[i]
        if not (x[a, 0] == xs[i, 0] and x[a, 1] == xs[i, 1] and x[a, 2] == xs[i, 2]):
            return False
    return True


@njit(cache=True)
def _normal_forces(gap, normal, status, lam, k, nodes, f):
    """f[nodes[i]] += p_i n_i with p_i = max(0, lambda_i - k_i g_i) at active nodes (status 1)."""
    for i in range(nodes.shape[0]):
        if status[i] != 1:
            continue
        p = lam[i] - k[i] * gap[i]
        if p > 0.0:
            a = nodes[i]
            f[a, 0] += p * normal[i, 0]
            f[a, 1] += p * normal[i, 1]
            f[a, 2] += p * normal[i, 2]


@njit(cache=True)
def _augment(mode, gap, normal, status, lam, k, nodes, mass, v, has_v, t, t_prev, has_t_prev, ftoln, gate,
             relax, release, vn_prev, quiet, p, buf, stats):
    """The after-step multiplier update of a frictionless pair (Contact.augment; module docstring).

    Changes lam, vn_prev, quiet (k,) in place; p (k,) and buf (k,) are scratch (p ends as the
    normal force after the update). stats (in/out, float64): [update_energy, n_updates,
    ignored_deep, n_active, pen, force, max_pen, max_force, max_node_force, n_released, held_off,
    max_held_off] (held_off [N]: the normal force on nodes outside the target by more than FTOLN
    after the update). A node
    outside its target by more than FTOLN that a held multiplier still pushes (g > ftoln, p > 0) is
    released when ``release`` (al_release), in every mode but 0: lambda = 0, its -p^2/2k counted in
    update_energy. Returns the
    number of nodes updated.
    """
    n = nodes.shape[0]
    dtt = t - t_prev if has_t_prev else 0.0
    n_upd = 0
    n_cand = 0
    n_on = 0
    n_deep = 0
    n_rel = 0
    pen_max = -np.inf
    for i in range(n):
        act = status[i] == 1
        if status[i] == 3:
            n_deep += 1
        g = gap[i] if act else 0.0
        pi = _max0(lam[i] - k[i] * g) if act else 0.0
        on = pi > 0.0
        vn = 0.0
        if has_v:
            a = nodes[i]
            vn = v[a, 0] * normal[i, 0] + v[a, 1] * normal[i, 1] + v[a, 2] * normal[i, 2]
        pen = -g
        cand = on and pen > ftoln
        if mode == 0:
            cand = False
        elif mode == 2:
            if dtt > 0.0:
                m = mass[nodes[i]]
                w2 = k[i] / m if m > 0.0 else np.inf
                an = (vn - vn_prev[i]) / dtt
                amp = np.sqrt(vn ** 2 / w2 + an ** 2 / w2 ** 2)
                calm = on and amp < gate * ftoln
                quiet[i] = quiet[i] + dtt if calm else 0.0
                cand = cand and quiet[i] >= 2.0 * np.pi / np.sqrt(w2)
            else:
                cand = False
        elif mode == 3:
            cand = cand and vn <= 0.0
        if cand:
            lam_new = lam[i] + relax * (pi - lam[i])
            p_new = _max0(lam_new + k[i] * pen)
            buf[n_cand] = (p_new ** 2 - pi ** 2) / (2.0 * k[i])
            n_cand += 1
            lam[i] = lam_new
            quiet[i] = 0.0
            n_upd += 1
            pi = p_new
        elif release and mode != 0 and on and g > ftoln:
            # released: outside the target by more than FTOLN, yet pushed by a held lambda
            buf[n_cand] = -(pi ** 2) / (2.0 * k[i])
            n_cand += 1
            pi = 0.0
            on = False
            n_rel += 1
        if not on:
            lam[i] = 0.0
        vn_prev[i] = vn if on else 0.0
        p[i] = pi
        if on:
            n_on += 1
            if pen > pen_max:
                pen_max = pen
    if n_cand:
        stats[0] += _np_sum(buf, n_cand)
    stats[1] += n_upd
    stats[2] = n_deep
    stats[3] = n_on
    stats[4] = pen_max if n_on else 0.0
    force = _np_sum(p, n)
    stats[5] = force
    stats[6] = max(stats[6], stats[4])
    stats[7] = max(stats[7], force)
    pmax = -np.inf
    for i in range(n):
        if p[i] > pmax:
            pmax = p[i]
    stats[8] = max(stats[8], pmax if n else 0.0)
    stats[9] += n_rel
    # the force on nodes held off their target by more than FTOLN (a held multiplier's push)
    m_held = 0
    for i in range(n):
        if p[i] > 0.0 and gap[i] > ftoln:
            buf[m_held] = p[i]
            m_held += 1
    held = _np_sum(buf, m_held) if m_held else 0.0
    stats[10] = held
    stats[11] = max(stats[11], held)
    return n_upd
