"""Macro-fibers: the muscle tension applied along chains of mesh nodes.

Each muscle bundle has macro-fibers, each a chain of mesh nodes (n0, n1, ..., nk). The fiber's
tension T [N] (``control.fiber_tension[i]``, written by a controller) acts along every segment of
its chain: a segment (a, b) pulls its two end nodes toward each other with force T,

    f_a += T n,   f_b -= T n,   n = (x_b - x_a) / |x_b - x_a|,

so an interior node gets the resultant of the two adjacent segment directions and an end node is
pulled toward its neighbour (the force distribution of Payan & Perrier 1997). The forces of one
fiber sum to zero (internal to the body; an end node that is fixed or part of the hyoid passes
the reaction on).

The fiber length is the chain length l = sum |x_b - x_a| [m]; its rate dl/dt = sum n . (v_b - v_a).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ..protocols import Component
from ._fiber_tangent import _geometric_tangent


# --------------------------------------------------------------------------- kernels
@njit(cache=True)
def _fiber_lengths(x, seg, seg_fiber, out):
    out[:] = 0.0
    for s in range(seg.shape[0]):
        a = seg[s, 0]
        b = seg[s, 1]
        d0 = x[b, 0] - x[a, 0]
        d1 = x[b, 1] - x[a, 1]
        d2 = x[b, 2] - x[a, 2]
        out[seg_fiber[s]] += np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)


@njit(cache=True)
def _segment_lengths(x, seg, out):
    for s in range(seg.shape[0]):
        a = seg[s, 0]
        b = seg[s, 1]
        d0 = x[b, 0] - x[a, 0]
        d1 = x[b, 1] - x[a, 1]
        d2 = x[b, 2] - x[a, 2]
        out[s] = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)


@njit(cache=True)
def _fiber_rates(x, v, seg, seg_fiber, out):
    out[:] = 0.0
    for s in range(seg.shape[0]):
        a = seg[s, 0]
        b = seg[s, 1]
        d0 = x[b, 0] - x[a, 0]
        d1 = x[b, 1] - x[a, 1]
        d2 = x[b, 2] - x[a, 2]
        L = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        if L > 0.0:
            out[seg_fiber[s]] += (d0 * (v[b, 0] - v[a, 0]) + d1 * (v[b, 1] - v[a, 1])
                                  + d2 * (v[b, 2] - v[a, 2])) / L


@njit(cache=True)
def _fiber_forces(x, seg, seg_fiber, tension, f, seg_len):
    """Add the segment pulls T n / -T n to f (n, 3); store the segment lengths in seg_len."""
    for s in range(seg.shape[0]):
        a = seg[s, 0]
        b = seg[s, 1]
        d0 = x[b, 0] - x[a, 0]
        d1 = x[b, 1] - x[a, 1]
        d2 = x[b, 2] - x[a, 2]
        L = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        seg_len[s] = L
        T = tension[seg_fiber[s]]
        if T == 0.0 or L <= 0.0:
            continue
        k = T / L
        f[a, 0] += k * d0
        f[a, 1] += k * d1
        f[a, 2] += k * d2
        f[b, 0] -= k * d0
        f[b, 1] -= k * d1
        f[b, 2] -= k * d2


@njit(cache=True)
def _node_geometric_stiffness(seg, seg_fiber, tension, seg_len, out):
    """Gershgorin row bound of the geometric stiffness per node: sum over segments of 2 T / l."""
    out[:] = 0.0
    for s in range(seg.shape[0]):
        T = tension[seg_fiber[s]]
        L = seg_len[s]
        if T <= 0.0 or L <= 0.0:
            continue
        k = 2.0 * T / L
        out[seg[s, 0]] += k
        out[seg[s, 1]] += k


@njit(cache=True)
def _rate_damping_bound(x, seg, seg_fiber, gain, inv_mass, n_fibers, g, lam_f, out):
    """Per node: sum over its fibers of lambda_f = b_f sum_j |dl_f/dx_j|^2 / m_j [1/s].

    g (n_nodes, 3) is scratch (kept zero between calls); lam_f (n_fibers,) scratch."""
    lam_f[:] = 0.0
    out[:] = 0.0
    s0 = 0
    nseg = seg.shape[0]
    while s0 < nseg:
        fib = seg_fiber[s0]
        s1 = s0
        while s1 < nseg and seg_fiber[s1] == fib:
            s1 += 1
        if gain[fib] > 0.0:
            for s in range(s0, s1):           # gradient of the chain length, node by node
                a = seg[s, 0]
                b = seg[s, 1]
                d0 = x[b, 0] - x[a, 0]
                d1 = x[b, 1] - x[a, 1]
                d2 = x[b, 2] - x[a, 2]
                L = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                if L > 0.0:
                    g[a, 0] -= d0 / L
                    g[a, 1] -= d1 / L
                    g[a, 2] -= d2 / L
                    g[b, 0] += d0 / L
                    g[b, 1] += d1 / L
                    g[b, 2] += d2 / L
            acc = 0.0
            for s in range(s0, s1):
                for e in range(2):
                    j = seg[s, e]
                    gg = g[j, 0] * g[j, 0] + g[j, 1] * g[j, 1] + g[j, 2] * g[j, 2]
                    acc += gg * inv_mass[j]
                    g[j, 0] = 0.0                 # count each node once, and clean the scratch
                    g[j, 1] = 0.0
                    g[j, 2] = 0.0
            lam_f[fib] = gain[fib] * acc
            for s in range(s0, s1):
                out[seg[s, 0]] += lam_f[fib]
                if s == s1 - 1:
                    out[seg[s, 1]] += lam_f[fib]
        s0 = s1


# --------------------------------------------------------------------------- component
@dataclass
class FiberMemory:
    """The fibers' run entry: the segment lengths (n_seg,) [m] and positions (n, 3) [m] of the
    last force evaluation (None before the first), which the stable-step bound uses."""

    seg_len: np.ndarray
    x_last: np.ndarray | None = None


class MuscleFibers(Component):
    """Force component applying ``control.fiber_tension`` along every macro-fiber's node chain.

    Parameters
    ----------
    muscles : sequence of objects with ``name``, ``group``, ``side``, ``cells``, ``fibers`` (list of
        (k,) int node chains, k >= 2), ``rest_lengths`` (n_f,) [m] (None: computed from ``X``),
        ``weights`` (n_f,), ``rho`` [N] (the anatomy's ``Muscle``; any object with these works)
    X : (n_nodes, 3) [m], reference positions (to compute missing rest lengths and the initial
        segment lengths for the stable-step bound; optional)

    Attributes
    ----------
    n_fibers, n_muscles, n_segments : int
    seg : (n_seg, 2) int64, segment end nodes
    seg_fiber : (n_seg,) int64, fiber of each segment
    fiber_muscle : (n_fibers,) int64, muscle (index into ``muscles``) of each fiber
    muscle_fibers : list of (n_f,) int64, the global fiber indices of each muscle
    fiber_first_node, fiber_last_node : (n_fibers,) int64, chain ends
    rest_lengths : (n_fibers,) [m]; weights : (n_fibers,); muscle_names : list of str
    """

    name = "fibers"
    conservative = False

    def __init__(self, muscles, X: np.ndarray | None = None):
        self.muscles = list(muscles)
        seg, seg_fiber, fib_muscle, rest, weights = [], [], [], [], []
        first, last, muscle_fibers = [], [], []
        i_fib = 0
        for m_idx, m in enumerate(self.muscles):
            chains = [np.asarray(c, dtype=np.int64).ravel() for c in m.fibers]
            rl = m.rest_lengths
            ids = []
            for j, c in enumerate(chains):
                if c.size < 2:
                    raise ValueError(f"muscle {m.name!r}: fiber {j} has {c.size} node(s); a fiber needs >= 2")
                pairs = np.stack([c[:-1], c[1:]], axis=1)
                seg.append(pairs)
                seg_fiber.append(np.full(len(pairs), i_fib, np.int64))
                fib_muscle.append(m_idx)
                first.append(c[0])
                last.append(c[-1])
                ids.append(i_fib)
                i_fib += 1
            muscle_fibers.append(np.asarray(ids, dtype=np.int64))
            if rl is None:
                if X is None:
                    raise ValueError(f"muscle {m.name!r} has no rest_lengths and no reference X was given")
                rl = [float(np.linalg.norm(np.diff(np.asarray(X)[c], axis=0), axis=1).sum()) for c in chains]
            rl = np.asarray(rl, dtype=np.float64).ravel()
            if rl.size != len(chains):
                raise ValueError(f"muscle {m.name!r}: {rl.size} rest lengths for {len(chains)} fibers")
            if np.any(rl <= 0):
                raise ValueError(f"muscle {m.name!r}: rest lengths must be > 0")
            rest.append(rl)
            w = m.weights
            w = rl / rl.max() if w is None else np.asarray(w, dtype=np.float64).ravel()
            if w.size != len(chains):
                raise ValueError(f"muscle {m.name!r}: {w.size} weights for {len(chains)} fibers")
            weights.append(w)
        self.seg = np.ascontiguousarray(np.concatenate(seg) if seg else np.zeros((0, 2), np.int64))
        self.seg_fiber = np.concatenate(seg_fiber) if seg_fiber else np.zeros(0, np.int64)
        self.fiber_muscle = np.asarray(fib_muscle, dtype=np.int64)
        self.fiber_first_node = np.asarray(first, dtype=np.int64)
        self.fiber_last_node = np.asarray(last, dtype=np.int64)
        self.muscle_fibers = muscle_fibers
        self.rest_lengths = np.concatenate(rest) if rest else np.zeros(0)
        self.weights = np.concatenate(weights) if weights else np.zeros(0)
        self.muscle_names = [m.name for m in self.muscles]
        self.n_fibers = int(i_fib)
        self.n_muscles = len(self.muscles)
        self.n_segments = int(self.seg.shape[0])
        if self.n_segments and X is not None and self.seg.max() >= len(X):
            raise ValueError(f"fiber node index {int(self.seg.max())} out of range for {len(X)} nodes")
        # reference segment lengths: the stable-step bound's until a run's first force evaluation
        self.seg_len0 = np.zeros(self.n_segments)
        if self.n_segments:
            if X is not None:
                _segment_lengths(np.ascontiguousarray(X, dtype=np.float64), self.seg, self.seg_len0)
            else:
                # an even split of the rest length until the first force evaluation
                counts = np.bincount(self.seg_fiber, minlength=self.n_fibers)
                self.seg_len0[:] = (self.rest_lengths / counts)[self.seg_fiber]
        self._node_k = None  # scratch of max_frequency

    def new_memory(self, model) -> FiberMemory:
        return FiberMemory(self.seg_len0.copy())

    # ------------------------------------------------------------- geometry
    def fiber_lengths(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Chain lengths (n_fibers,) [m] at positions x (n_nodes, 3)."""
        if out is None:
            out = np.empty(self.n_fibers)
        _fiber_lengths(x, self.seg, self.seg_fiber, out)
        return out

    def fiber_rates(self, x: np.ndarray, v: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Length rates dl/dt (n_fibers,) [m/s] at positions x and velocities v (n_nodes, 3)."""
        if out is None:
            out = np.empty(self.n_fibers)
        _fiber_rates(x, v, self.seg, self.seg_fiber, out)
        return out

    def segment_lengths(self, x: np.ndarray) -> np.ndarray:
        out = np.empty(self.n_segments)
        _segment_lengths(x, self.seg, out)
        return out

    # ------------------------------------------------------------- protocol
    def add_forces(self, model, state, control, f: np.ndarray) -> None:
        """Add the fiber pulls [N] for ``control.fiber_tension`` (n_fibers,) into f (n_nodes, 3)."""
        if self.n_segments == 0:
            return
        T = np.ascontiguousarray(control.fiber_tension, dtype=np.float64)
        if T.shape != (self.n_fibers,):
            raise ValueError(f"control.fiber_tension has shape {T.shape}, expected ({self.n_fibers},)")
        mem = self.entry(state)
        _fiber_forces(state.x, self.seg, self.seg_fiber, T, f, mem.seg_len)
        mem.x_last = state.x

    def potential_energy(self, model, state) -> float:
        """0: the fiber tension is an active, non-conservative load (its work is external work)."""
        return 0.0

    def max_frequency(self, model, control, state=None) -> float:
        """Bound [rad/s] of what the fibers add to the highest frequency of an explicit step.

        Two parts, combined in quadrature:

        * the tension's geometric stiffness: omega^2 <= max_i (sum over segments at node i of
          2 T / l_seg) / m_i (Gershgorin); small next to the elements (T / l ~ 1 N / 5 mm);
        * the tension's dependence on the current rate dl/dt (force-velocity factor), an
          explicitly integrated damper b_i = dT_i/d(dl_i/dt) (``control.fiber_rate_gain``, written
          by the controller) along each fiber: with lambda = max over nodes of the sum over its
          fibers of b_f sum_j |dl_f/dx_j|^2 / m_j [1/s], an unfiltered damper needs dt <= 2 / lambda;
          seen through a first-order filter of time constant tau (``control.fiber_rate_time_constant``) the mode
          s^2 + s / tau + lambda / tau = 0 gives |s| = sqrt(lambda / tau) (oscillatory, 4 lambda tau > 1)
          or (1 - sqrt(1 - 4 lambda tau)) / (2 tau). On light nodes this, not the geometric part,
          is what the fibers add;
        * an undelayed reflex (delay 0): its spring k_f = ``control.fiber_length_gain`` (added to
          omega^2 as sum_f k_f |dl_f/dx_j|^2 / m_j) and its damper mu k_f =
          ``control.fiber_reflex_rate_gain``, which acts on the unfiltered rate: its lambda adds
          to the filtered damper's frequency (omega = lambda, dt <= 2 / lambda).

        Only deformable nodes count (fixed and rigid-region nodes skipped); segment lengths and
        positions of the run's last force evaluation (``state``'s run memory; reference lengths
        and positions before it, or without a state).
        """
        if self.n_segments == 0:
            return 0.0
        T = np.ascontiguousarray(control.fiber_tension, dtype=np.float64)
        if T.size != self.n_fibers:
            return 0.0
        mem = self.entry(state) if state is not None else None
        seg_len = mem.seg_len if mem is not None else self.seg_len0
        x_last = mem.x_last if mem is not None else None
        n = len(model.mass)
        free = model.free_mask()
        m = np.asarray(model.mass, dtype=np.float64)
        ok = free & (m > 0)
        om2 = 0.0
        if np.any(T > 0):
            if self._node_k is None or len(self._node_k) != n:
                self._node_k = np.zeros(n)
            _node_geometric_stiffness(self.seg, self.seg_fiber, T, seg_len, self._node_k)
            okk = ok & (self._node_k > 0)
            if np.any(okk):
                om2 += float(np.max(self._node_k[okk] / m[okk]))
        inv_m = np.where(ok, 1.0 / np.where(m > 0, m, 1.0), 0.0)
        if np.any(control.fiber_length_gain > 0):
            # an undelayed reflex spring k_f along fiber f: omega^2 <= sum_f k_f |dl_f/dx_j|^2 / m_j
            om2 += self._chain_bound(control.fiber_length_gain, model, inv_m, x_last)
        om_rate = 0.0
        if np.any(control.fiber_rate_gain > 0):
            lam = self._chain_bound(control.fiber_rate_gain, model, inv_m, x_last)
            tau = float(control.fiber_rate_time_constant)
            if lam > 0:
                if tau <= 0:
                    om_rate = lam
                elif 4.0 * lam * tau > 1.0:
                    om_rate = np.sqrt(lam / tau)
                else:
                    om_rate = (1.0 - np.sqrt(1.0 - 4.0 * lam * tau)) / (2.0 * tau)
        reflex = np.asarray(control.fiber_reflex_rate_gain, dtype=np.float64)
        if reflex.size == self.n_fibers and np.any(reflex > 0):
            # an undelayed reflex's damper mu k acts on the unfiltered rate: dt <= 2 / lambda
            om_rate += self._chain_bound(reflex, model, inv_m, x_last)
        om2 += om_rate * om_rate
        return float(np.sqrt(om2))

    def _chain_bound(self, gain, model, inv_m, x) -> float:
        """max over nodes of sum over fibers of gain_f |dl_f/dx_j|^2 / m_j at the positions x (the
        last force evaluation's; the reference positions when None)."""
        n = len(inv_m)
        if x is None:
            x = np.asarray(model.X, dtype=np.float64)
        out = np.zeros(n)
        _rate_damping_bound(np.ascontiguousarray(x), self.seg, self.seg_fiber,
                            np.ascontiguousarray(gain, dtype=np.float64), inv_m, self.n_fibers,
                            np.zeros((n, 3)), np.zeros(self.n_fibers), out)
        return float(out.max())

    def add_tangent(self, model, state, control, rows: list, cols: list, vals: list) -> None:
        """Append the geometric stiffness -df/dx of the fiber pulls as COO triplets.

        Per segment with tension T and unit direction n: K_s = (T/l) (I - n n^T) on the blocks
        [[+, -], [-, +]] of its two end nodes (dof 3 i + k). The dependence of T on the fiber
        length through the controller (dT/dl n n^T, and the feedback delay) is treated explicitly:
        the tension is frozen over the step and this tangent holds only its geometric part.
        """
        if self.n_segments == 0:
            return
        m = 36 * self.n_segments
        r, c, v = np.empty(m, np.int64), np.empty(m, np.int64), np.empty(m)
        ns, n_on = _geometric_tangent(np.ascontiguousarray(state.x, np.float64), self.seg,
                                np.ascontiguousarray(control.fiber_tension, np.float64), self.seg_fiber, r, c, v)
        for q in range(4 if n_on else 0):  # the four blocks (a, a), (b, b), (a, b), (b, a), one array each
            rows.append(r[9 * ns * q:9 * ns * (q + 1)])
            cols.append(c[9 * ns * q:9 * ns * (q + 1)])
            vals.append(v[9 * ns * q:9 * ns * (q + 1)])

    def summary(self, memory=None) -> dict:
        return {"n_fibers": self.n_fibers, "n_segments": self.n_segments, "n_muscles": self.n_muscles}
