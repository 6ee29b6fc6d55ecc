"""The muscle fibers at steady state: tensions of the current lengths, with their exact derivatives.

At equilibrium the lambda model's delayed length is the current length and every rate is zero
(paper eq. 1-2, DESIGN.md section 7), so fiber i of muscle m pulls with

    A_i = [l_i(x) - lambda_i]^+,   lambda_i = w_i p_m L_m                         [m]
    T_i = rho_i (exp(c A_i) - 1) f_v(0)                                            [N]

(f_v(0) the force-velocity factor at zero rate: 1.0030 with the GEPPETO constants, exactly what a
long dynamic run settles to; 1 without force-velocity; the controller's ``max_tension`` cap kept).
With g_i = dl_i/dx (per chain node: n_(j-1) - n_j, the unit vectors of the segments before and
after it) the fiber force is f = -sum_i T_i g_i, and

    dT_i/dl_i = k_i = c rho_i exp(c A_i) f_v(0)   (A_i > 0, below the cap; else 0)
    dT_i/dp_m = -k_i w_i L_m                       (the command's derivative)

so the exact stiffness of the fibers is sum_i k_i g_i g_i^T (here, :meth:`SteadyFibers.add_tangent`)
plus the geometric part (T/l)(I - n n^T) per segment (``MuscleFibers.add_tangent``, which the
model's tangent already holds).

A direct-activation controller (``ActivationController``) has constant tensions e_m F_max_m / n_f:
k_i = 0 and the commands are excitations.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .._sets import unique
from ..control.lambda_model import LambdaController


@njit(cache=True)
def _length_tangent(k, pair_fiber, pair_i, pair_j, g, chain_node, rows, cols, vals):
    """COO triplets of sum_i k_i g_i g_i^T; returns how many were written.

    k (n_fibers,) [N/m]; pair_fiber, pair_i, pair_j (n_pairs,) int64: every ordered pair of chain
    positions of one fiber; g (n_chain, 3) [-]; chain_node (n_chain,) int64; rows, cols (9 n_pairs,)
    int64, vals (9 n_pairs,) [N/m] filled from the start. Per pair with k > 0 (in pair order) the
    3 x 3 block row-major, entry (a, b) = (k g[i, a]) g[j, b] at (3 node_i + a, 3 node_j + b): the
    order and bits of the former NumPy expression kk[:, None, None] * g[pi][:, :, None] * g[pj][:, None, :]."""
    t = 0
    for q in range(pair_i.shape[0]):
        kq = k[pair_fiber[q]]
        if not kq > 0:
            continue
        i, j = pair_i[q], pair_j[q]
        ri, cj = 3 * chain_node[i], 3 * chain_node[j]
        for a in range(3):
            ka = kq * g[i, a]
            for b in range(3):
                rows[t] = ri + a
                cols[t] = cj + b
                vals[t] = ka * g[j, b]
                t += 1
    return t


@dataclass
class FiberState:
    """The fibers at one configuration: lengths l (n_fibers,) [m], thresholds lam (n_fibers,) [m],
    activations A (n_fibers,) [m], tensions T (n_fibers,) [N], stiffnesses k = dT/dl (n_fibers,)
    [N/m], chain-node gradients g (n_chain_nodes, 3) [-] (dl_i/dx at every node of every chain)."""

    l: np.ndarray
    lam: np.ndarray
    A: np.ndarray
    T: np.ndarray
    k: np.ndarray
    g: np.ndarray


class SteadyFibers:
    """Steady-state tensions of a model's fibers and their derivatives (module docstring).

    Parameters
    ----------
    fibers : MuscleFibers (the model's ``fibers`` component)
    controller : LambdaController or ActivationController (the model's controller)
    """

    def __init__(self, fibers, controller):
        self.fibers = fibers
        self.controller = controller
        self.is_lambda = isinstance(controller, LambdaController)
        self.n_fibers = fibers.n_fibers
        self.n_muscles = fibers.n_muscles
        self.fiber_muscle = fibers.fiber_muscle
        seg, sf = fibers.seg, fibers.seg_fiber
        if len(sf) and np.any(np.diff(sf) < 0):
            raise ValueError("fiber segments must be ordered by fiber")
        # chain nodes: fiber f's chain occupies positions [start_f, start_f + n_seg_f]; segment s of
        # fiber f runs from chain position s + f to s + f + 1
        self.seg_pos = np.arange(len(sf), dtype=np.int64) + sf
        n_pos = len(sf) + self.n_fibers
        self.chain_node = np.zeros(n_pos, np.int64)
        self.chain_node[self.seg_pos] = seg[:, 0]
        self.chain_node[self.seg_pos + 1] = seg[:, 1]
        self.chain_fiber = np.zeros(n_pos, np.int64)
        self.chain_fiber[self.seg_pos] = sf
        self.chain_fiber[self.seg_pos + 1] = sf
        # every ordered pair of chain positions of one fiber (the blocks of k g g^T)
        pi, pj = [], []
        starts = np.flatnonzero(np.r_[True, np.diff(self.chain_fiber) != 0]) if n_pos else np.zeros(0, np.int64)
        ends = np.r_[starts[1:], n_pos] if n_pos else np.zeros(0, np.int64)
        for s0, s1 in zip(starts, ends):
            r = np.arange(s0, s1)
            pi.append(np.repeat(r, len(r)))
            pj.append(np.tile(r, len(r)))
        self.pair_i = np.concatenate(pi) if pi else np.zeros(0, np.int64)
        self.pair_j = np.concatenate(pj) if pj else np.zeros(0, np.int64)
        self.pair_fiber = self.chain_fiber[self.pair_i]
        c = controller
        if self.is_lambda:
            L = c.longest_rest_length
            self.lambda_scale = fibers.weights * L[self.fiber_muscle]  # lambda_i / p_m [m]
            self.fv0 = (np.asarray(c.fv(np.zeros(self.n_fibers), fibers.rest_lengths), float)
                        if c.fv is not None else np.ones(self.n_fibers))
        else:
            self.lambda_scale = np.zeros(self.n_fibers)
            self.fv0 = np.ones(self.n_fibers)

    # ------------------------------------------------------------ evaluation
    def evaluate(self, x: np.ndarray, commands: np.ndarray) -> FiberState:
        """The fibers at positions x (n_nodes, 3) [m] under per-muscle commands (n_muscles,)
        (lambda fractions p_m, or excitations for a direct-activation controller)."""
        fb, c = self.fibers, self.controller
        cmd = np.asarray(commands, float)
        l = fb.fiber_lengths(x)
        if self.is_lambda:
            lam = self.lambda_scale * cmd[self.fiber_muscle]
            A = c.activation(l, np.zeros(self.n_fibers), lam)
            T = c.rho_fiber * np.expm1(c.c * A) * self.fv0
            k = np.where(A > 0, c.c * c.rho_fiber * np.exp(c.c * A) * self.fv0, 0.0)
            if c.max_tension is not None:
                capped = T >= c.max_tension
                T = np.minimum(T, c.max_tension)
                k = np.where(capped, 0.0, k)
        else:
            lam = np.zeros(self.n_fibers)
            e = np.clip(cmd, 0.0, 1.0)[self.fiber_muscle]
            A = e
            T = e * c.fiber_max_force
            k = np.zeros(self.n_fibers)
        return FiberState(l, lam, A, T, k, self.gradients(x))

    def gradients(self, x: np.ndarray) -> np.ndarray:
        """dl_i/dx at every chain node (n_chain_nodes, 3) [-]."""
        seg = self.fibers.seg
        d = x[seg[:, 1]] - x[seg[:, 0]]
        L = np.linalg.norm(d, axis=1)
        n = d / np.where(L > 0, L, 1.0)[:, None]
        g = np.zeros((len(self.chain_node), 3))
        g[self.seg_pos] -= n
        g[self.seg_pos + 1] += n
        return g

    def muscle_forces(self, fs: FiberState) -> np.ndarray:
        """F_m = sum of the muscle's fiber tensions (n_muscles,) [N]."""
        return np.bincount(self.fiber_muscle, weights=fs.T, minlength=self.n_muscles)

    def nodal(self, fs: FiberState, weights: np.ndarray, n_nodes: int) -> np.ndarray:
        """sum_i weights_i g_i as a nodal field (n_nodes, 3): with weights = k_i / F_ref, the
        gradient of a muscle's normalised activation; with T_i, minus the fiber force."""
        wg = weights[self.chain_fiber][:, None] * fs.g
        # np.bincount sums each node's terms in their order, as np.add.at does (the same bits; ICP: 22 against 101 us)
        return np.stack([np.bincount(self.chain_node, weights=wg[:, k], minlength=n_nodes) for k in range(3)], axis=1)

    def muscle_gradients(self, fs: FiberState, muscles, n_nodes: int) -> list:
        """[dF_m/dx (n_nodes, 3) [N/m] for m in muscles]: sum over the muscle's fibers of k_i g_i."""
        out = []
        for m in muscles:
            w = np.where(self.fiber_muscle == m, fs.k, 0.0)
            out.append(self.nodal(fs, w, n_nodes))
        return out

    # ------------------------------------------------------------ stiffness
    def tangent_keys(self, n_dofs: int) -> np.ndarray:
        """row * n_dofs + col (int64, sorted, unique) of every entry :meth:`add_tangent` can make
        (every fiber pair, whatever its stiffness): the pattern a kept-pattern assembly reserves."""
        a = np.arange(3)
        r = 3 * self.chain_node[self.pair_i][:, None, None] + a[None, :, None] + 0 * a[None, None, :]
        c = 3 * self.chain_node[self.pair_j][:, None, None] + 0 * a[None, :, None] + a[None, None, :]
        return unique(r.ravel().astype(np.int64) * n_dofs + c.ravel().astype(np.int64))

    def add_tangent(self, fs: FiberState, rows: list, cols: list, vals: list) -> None:
        """Append COO triplets of sum_i k_i g_i g_i^T (dof 3 i + a): the length stiffness of the
        steady-state tensions (the geometric part is the fibers component's)."""
        n = len(self.pair_i)
        r = np.empty(9 * n, np.int64)
        c = np.empty(9 * n, np.int64)
        v = np.empty(9 * n)
        t = _length_tangent(np.ascontiguousarray(fs.k, np.float64), self.pair_fiber, self.pair_i, self.pair_j,
                            np.ascontiguousarray(fs.g, np.float64), self.chain_node, r, c, v)
        if t:
            rows.append(r[:t])
            cols.append(c[:t])
            vals.append(v[:t])

    def tension_command_derivative(self, fs: FiberState) -> np.ndarray:
        """dT_i/dp_m(i) (n_fibers,) [N]: -k_i lambda_i / p_m (0 for direct activation, whose
        excitation enters linearly: see :meth:`excitation_derivative`)."""
        if self.is_lambda:
            return -fs.k * self.lambda_scale
        return self.excitation_derivative(fs)

    def excitation_derivative(self, fs: FiberState) -> np.ndarray:
        """dT_i/de_m(i) (n_fibers,) [N] of a direct-activation controller (inside 0 < e < 1)."""
        if self.is_lambda:
            return np.zeros(self.n_fibers)
        e = fs.A
        return np.where((e > 0) & (e < 1), self.controller.fiber_max_force, 0.0)
