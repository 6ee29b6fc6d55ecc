"""Numba kernels of the muscle controllers (private): the lambda controller's update (wrapper
``LambdaController.update``) and the commands' values at a time (``MuscleController.command_values``).

One pass does what the NumPy code of :meth:`LambdaController.update` does for a delayed reflex
with the central-difference delayed rate (``rate_window`` None): read the delay buffer at t - D
(:class:`~tongue_fem.control.delay_buffer.DelayBuffer`'s interpolation and rates, its arrays
read as they are), the activation A = [l - lambda + mu dl/dt]^+ (eq. 1), the filtered current
rate, the force-velocity factor and its derivative, the tension T = rho (exp(c A) - 1) f_v
(eq. 2), the muscle forces, the normalised activations and the stiffening factors. The same
operations in the same order as the NumPy code; the elementary functions (expm1, arctan) are the
C library's, which NumPy's AVX-512 versions differ from by 1 ulp in ~1-10 % of the arguments.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .fibers import _fiber_rates


@njit(cache=True)
def _command_values(times, values, start, t, out):
    """out[c] = command c at time t [s] for piecewise-linear commands with knots times, values
    [start[c]:start[c + 1]] (a constant: one knot), the operations of ``Schedule.__call__``: the
    first value up to the first knot, the last from the last one, else y0 + (y1 - y0) (t - t0) /
    (t1 - t0) on the knot interval t0 <= t < t1 found as ``np.searchsorted(times, t, "right")``
    finds it (t not NaN)."""
    for c in range(out.shape[0]):
        lo, hi = start[c], start[c + 1]
        if t <= times[lo]:
            out[c] = values[lo]
        elif t >= times[hi - 1]:
            out[c] = values[hi - 1]
        else:
            a, b = lo, hi  # the first knot after t: times[a - 1] <= t < times[a]
            while a < b:
                mid = (a + b) >> 1
                if times[mid] <= t:
                    a = mid + 1
                else:
                    b = mid
            t0, t1 = times[a - 1], times[a]
            y0, y1 = values[a - 1], values[a]
            out[c] = y0 + (y1 - y0) * (t - t0) / (t1 - t0)


@njit(cache=True, inline="always")
def _phys(start, cap, i):
    return (start + i) % cap


@njit(cache=True)
def _rate_plan(bt, start, cap, n, overwritten, i):
    """What DelayBuffer._node_rate at stored sample i needs besides the channel's values, the same
    for every channel: (kind, j0, j1, j2, a, b, den) with kind 0 a zero rate, 1 the three-point
    rate (a bv[j2] - b bv[j0] + (b - a) bv[j1]) / den (a = h1^2, b = h2^2, den = h1 h2 (h1 + h2)),
    2 the two-point rate (bv[j1] - bv[j0]) / den; physical rows j (the ring's modulo once per call,
    not per channel)."""
    if n < 2:
        return 0, 0, 0, 0, 0.0, 0.0, 1.0
    if 0 < i < n - 1:
        jm, j0, jp = _phys(start, cap, i - 1), _phys(start, cap, i), _phys(start, cap, i + 1)
        h1 = bt[j0] - bt[jm]
        h2 = bt[jp] - bt[j0]
        return 1, jm, j0, jp, h1 * h1, h2 * h2, h1 * h2 * (h1 + h2)
    if i == n - 1:
        j0, jm = _phys(start, cap, i), _phys(start, cap, i - 1)
        return 2, jm, j0, 0, 0.0, 0.0, bt[j0] - bt[jm]
    if not overwritten:
        return 0, 0, 0, 0, 0.0, 0.0, 1.0
    j0, j1 = _phys(start, cap, 0), _phys(start, cap, 1)
    return 2, j0, j1, 0, 0.0, 0.0, bt[j1] - bt[j0]


@njit(cache=True, inline="always")
def _node_rate(bv, kind, j0, j1, j2, a, b, den, c):
    """DelayBuffer._node_rate of channel c at the sample of the plan (:func:`_rate_plan`), its
    operations in its order."""
    if kind == 0:
        return 0.0
    if kind == 1:
        return (a * bv[j2, c] - b * bv[j0, c] + (b - a) * bv[j1, c]) / den
    return (bv[j1, c] - bv[j0, c]) / den


@njit(cache=True)
def _lambda_update(bt, bv, start, count, overwritten, td, lam, mu, c, rho, rest, has_fv, f1, f2, f3, f4, f5,
                   normalize, isometric, x, v, seg, seg_fiber, filt_mode, g, rate_f, r_now, max_tension, has_max,
                   fiber_muscle, ref, s_max, stiffening, all_cells, cell_start, pair_muscle,
                   l_del, rate_del, A, T, rate_gain, F, a, element_scale):
    """The update (module docstring). Returns False when td is older than the buffer holds (the
    NumPy path then raises its DelayBufferError). filt_mode: 0 rate_f = r, 1 rate_f += g (r -
    rate_f), 2 keep rate_f (t not after the last filter time)."""
    cap = bt.shape[0]
    n = count
    nf = lam.shape[0]
    # DelayBuffer._locate(td)
    i0 = 0
    w = 0.0
    t0 = bt[_phys(start, cap, 0)]
    tn = bt[_phys(start, cap, n - 1)]
    if td < t0:
        if overwritten:
            return False
        i0 = -1
    elif td >= tn:
        i0 = n - 1
    else:
        lo, hi = 0, n - 1
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if bt[_phys(start, cap, mid)] <= td:
                lo = mid
            else:
                hi = mid
        ta = bt[_phys(start, cap, lo)]
        tb = bt[_phys(start, cap, hi)]
        i0 = lo
        w = (td - ta) / (tb - ta)
    # sample and rate at td (the rows and the rates' time steps found once for all fibers)
    if i0 < 0:
        q0 = _phys(start, cap, 0)
        for k in range(nf):
            l_del[k] = bv[q0, k]
            rate_del[k] = 0.0
    elif w == 0.0:
        q0 = _phys(start, cap, i0)
        ka, a0, a1, a2, aa, ab, ad = _rate_plan(bt, start, cap, n, overwritten, i0)
        for k in range(nf):
            l_del[k] = bv[q0, k]
            rate_del[k] = _node_rate(bv, ka, a0, a1, a2, aa, ab, ad, k)
    else:
        q0, q1 = _phys(start, cap, i0), _phys(start, cap, i0 + 1)
        ka, a0, a1, a2, aa, ab, ad = _rate_plan(bt, start, cap, n, overwritten, i0)
        kb, b0, b1, b2, ba, bb, bd = _rate_plan(bt, start, cap, n, overwritten, i0 + 1)
        for k in range(nf):
            pa = bv[q0, k]
            pb = bv[q1, k]
            l_del[k] = pa + w * (pb - pa)
            ra = _node_rate(bv, ka, a0, a1, a2, aa, ab, ad, k)
            rb = _node_rate(bv, kb, b0, b1, b2, ba, bb, bd, k)
            rate_del[k] = ra + w * (rb - ra)
    # eq. 1
    for k in range(nf):
        y = l_del[k] - lam[k] + mu * rate_del[k]
        A[k] = y if (y > 0.0 or y != y) else 0.0
    # the filtered current rate, f_v and its derivative, eq. 2
    if has_fv:
        _fiber_rates(x, v, seg, seg_fiber, r_now)
        for k in range(nf):
            if filt_mode == 0:
                rate_f[k] = r_now[k]
            elif filt_mode == 1:
                rate_f[k] += g * (r_now[k] - rate_f[k])
    for k in range(nf):
        M = rho[k] * np.expm1(c * A[k])
        Tk = M
        if has_fv:
            rr = rate_f[k] / rest[k]
            u = f3 + f4 * rr
            fv = f1 + f2 * np.arctan(u) + f5 * rr
            d = (f2 * f4 / (1.0 + u * u) + f5) / rest[k]
            if normalize:
                d = d / isometric
            rate_gain[k] = M * (d if fv > 0.0 else 0.0)
            fvn = fv / isometric if normalize else fv
            Tk = M * (fvn if (fvn > 0.0 or fvn != fvn) else 0.0)
        if has_max:
            Tk = min(Tk, max_tension)
        T[k] = Tk
    # muscle forces (np.bincount: in fiber order), normalised activations, stiffening
    nm = F.shape[0]
    for j in range(nm):
        F[j] = 0.0
    for k in range(nf):
        F[fiber_muscle[k]] += T[k]
    for j in range(nm):
        y = F[j] / ref[j] if ref[j] > 0 else 0.0
        a[j] = min(max(y, 0.0), 1.0)
    if stiffening:
        for q in range(all_cells.shape[0]):
            hi = cell_start[q + 1] if q + 1 < cell_start.shape[0] else pair_muscle.shape[0]
            best = -np.inf
            for p in range(cell_start[q], hi):
                aj = min(max(a[pair_muscle[p]], 0.0), 1.0)
                s = 1.0 + (s_max - 1.0) * aj
                if s > best:
                    best = s
            element_scale[all_cells[q]] = best
    return True
