"""The steady-state equilibrium of a model: residual, exact Jacobian, derivatives in the commands.

Unknowns: the generalised coordinates q of :class:`~tongue_fem.integrators.rigid.DofMap` (free nodal
dofs, 6 per rigid region). At positions x(q) and per-muscle commands p (n_muscles,):

    fibers:   T_i(x, p) steady-state tensions (:mod:`~tongue_fem.equilibrium.steady_fibers`)
    muscles:  F_m = sum_i T_i,  a_m = min(1, F_m / F_ref_m),  s_e(a) (:mod:`~tongue_fem.equilibrium.stiffening`)
    residual: R(q) = -T^T f(x; s, T) - (1 - mu) g0                                          (n_gen,)

f the model's total force (elements at the scale s, gravity, springs, fibers, contact at the run's
multipliers); the offset (1 - mu) g0 is the load homotopy of the continuation (mu = 1: none). The
exact Jacobian dR/dq = T^T (K + sum_i k_i g_i g_i^T + K_edges) T + the rigid geometric block + sum_m
(-T^T u_m)(T^T w_m)^T (K_edges: the contact normal turning at the targets' edges and vertices,
:mod:`~tongue_fem.equilibrium.contact_curvature`), solved by :class:`~tongue_fem.equilibrium.coupled_solver.CoupledSolver`.
Convergence is measured on |R|_w / scale, scale = sqrt(|T^T f_el|_w^2 + |T^T f_ext|_w^2) [N], the
weights w as in Newton (torques over the region's radius of gyration).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..control.lambda_model import LambdaController
from ..integrators.damping import Damping
from ..integrators.newton_matrix import NewtonMatrix
from ..integrators.rigid import DofMap
from ..state import Control
from .contact_curvature import add_curvature_tangent
from .coupled_solver import CoupledSolver
from .steady_fibers import FiberState, SteadyFibers
from .stiffening import Stiffening


_KEPT: dict = {}  # id(model) -> NewtonMatrix (dropped with the model)


def _same_dofs(a: DofMap, b: DofMap) -> bool:
    return (a.n_gen == b.n_gen and np.array_equal(a.free_dofs, b.free_dofs)
            and len(a.rigid_bodies) == len(b.rigid_bodies)
            and all(np.array_equal(p.nodes, q.nodes) for p, q in zip(a.rigid_bodies, b.rigid_bodies)))


def _kept_matrix(model, dofs: DofMap, fibers) -> NewtonMatrix:
    """K_q's assembly on a kept pattern (the implicit integrators' NewtonMatrix with cm = cc = 0,
    ck = 1), every fiber pair's entries reserved (the fibers with k_i > 0 change along the path),
    grown when a contact entry falls outside it. The pattern is the model's: the problems of one
    model share it (a solve after the first skips the pattern build, ~0.1 s), as long as their
    free dofs and rigid regions are the same; the values never depend on it (module docstring of
    :mod:`~tongue_fem.integrators.newton_matrix`: exact zeros dropped, sums in the same order)."""
    import weakref

    nm = _KEPT.get(id(model))
    if nm is not None and _same_dofs(nm.dofs, dofs):
        nm.dofs = dofs
        return nm
    nm = NewtonMatrix(dofs, Damping(model.mass, 0.0, 0.0))
    if fibers is not None:
        nm._extra = fibers.tangent_keys(3 * model.n_nodes)
    if id(model) not in _KEPT:
        weakref.finalize(model, _KEPT.pop, id(model), None)
    _KEPT[id(model)] = nm
    return nm


@dataclass
class SteadyEvaluation:
    """One evaluation of the steady-state residual.

    R (n_gen,) [N, N m]; norm = |R|_w [N]; scale [N]; rel = norm / scale; f (n_nodes, 3) the total
    force [N]; control: the steady-state Control (tensions, activations, element_scale); fibers:
    FiberState or None; forces (n_muscles,) [N]; activation (n_muscles,); owner (n_cells,) int,
    the muscle whose factor each cell has (-1: none); energy W [J] (strain).
    """

    R: np.ndarray
    norm: float
    scale: float
    rel: float
    f: np.ndarray
    control: Control
    fibers: FiberState | None
    forces: np.ndarray
    activation: np.ndarray
    owner: np.ndarray
    energy: float


class EquilibriumProblem:
    """The steady-state residual of ``model`` and everything derived from it (module docstring).

    Parameters
    ----------
    model : Model; its controller (LambdaController, ActivationController or None) gives the
        muscles' law at steady state
    """

    _tangents = None  # (the defaults of a problem pickled before tangent reuse)
    shortest_element = 0.0

    def __init__(self, model):
        self.model = model
        self.dofs = DofMap(model)
        ctrl = model.controller
        fib = model.component("fibers")
        self.fibers = SteadyFibers(fib, ctrl) if (fib is not None and ctrl is not None) else None
        self.stiffening = Stiffening(model) if ctrl is not None else None
        self.n_muscles = ctrl.n_muscles if ctrl is not None else 0
        self.is_lambda = isinstance(ctrl, LambdaController)
        self.coupled = bool(self.is_lambda and self.stiffening is not None and self.stiffening.enabled)
        # a residual below this is round-off (1e-10 of the model's weight), as in Newton
        self.force_floor = 1e-10 * 9.81 * float(model.mass.sum())
        X = model.X
        self.length = float(np.max(X.max(0) - X.min(0))) if len(X) else 1.0
        self._matrix = _kept_matrix(model, self.dofs, self.fibers)
        # the element tangents' shortest length [m] (the scale of tangent reuse) and the solve's
        # last element tangents (:meth:`stiffness`; emptied by :meth:`begin_solve`)
        lengths = [np.asarray(b.char_length, float) for b in model.blocks if b.n_elements]
        self.shortest_element = float(min(h.min() for h in lengths)) if lengths else 0.0
        self._tangents = None

    def begin_solve(self) -> None:
        """Forget the element tangents kept by :meth:`stiffness` (a solve starts with none, so its
        numbers do not depend on what the problem solved before)."""
        self._tangents = None

    # ------------------------------------------------------------ commands
    def rest_commands(self) -> np.ndarray:
        """The commands of a muscle at rest: lambda fraction 1 (reflex only) or excitation 0."""
        return np.ones(self.n_muscles) if self.is_lambda else np.zeros(self.n_muscles)

    def commands_at(self, t: float) -> np.ndarray:
        """The controller's own per-muscle commands at time t [s] (their last value for t = inf)."""
        if self.model.controller is None:
            return np.zeros(0)
        return np.asarray(self.model.controller.command_values(float(t)), float)

    # ------------------------------------------------------------ residual
    def steady_control(self, x: np.ndarray, commands: np.ndarray):
        """(Control, FiberState or None, F (n_muscles,), a (n_muscles,), owner (n_cells,)) at x."""
        model = self.model
        if self.fibers is None:
            c = model.passive_control()
            return c, None, np.zeros(self.n_muscles), np.zeros(self.n_muscles), np.full(model.n_cells, -1)
        fs = self.fibers.evaluate(x, commands)
        F = self.fibers.muscle_forces(fs)
        if self.is_lambda:
            a = self.stiffening.activation(F)
        else:
            a = np.clip(np.asarray(commands, float), 0.0, 1.0)
        s, owner = self.stiffening.scale(a)
        control = Control(s, fs.T.copy(), fs.A.copy(), a.copy())
        return control, fs, F, a, owner

    def evaluate(self, state, commands, g0: np.ndarray | None = None, mu: float = 1.0) -> SteadyEvaluation:
        """The residual at ``state`` (positions and rigid poses; its run memory holds the contact
        multipliers) for per-muscle ``commands`` (n_muscles,), with the homotopy offset (1 - mu) g0."""
        model, d = self.model, self.dofs
        control, fs, F, a, owner = self.steady_control(state.x, commands)
        n = model.n_nodes
        fe = np.zeros((n, 3))
        W = model.elastic_forces(state.x, control, fe)
        fx = np.zeros((n, 3))
        for c in model.components:
            c.add_forces(model, state, control, fx)
        f = fe + fx
        w = d.weights
        R = -d.project(f, state)
        scale = float(np.hypot(np.linalg.norm(w * d.project(fe, state)), np.linalg.norm(w * d.project(fx, state))))
        if g0 is not None and mu != 1.0:
            R = R - (1.0 - mu) * g0
            scale = max(scale, (1.0 - mu) * float(np.linalg.norm(w * g0)))
        norm = float(np.linalg.norm(w * R))
        rel = norm / scale if scale > 0 else (0.0 if norm == 0 else np.inf)
        return SteadyEvaluation(R, norm, scale, rel, f, control, fs, F, a, owner, float(W))

    # ------------------------------------------------------------ Jacobian
    def _triplets(self, state, ev: SteadyEvaluation):
        """(rows, cols, vals) of the components', fibers' and contact curvature's tangent entries."""
        model = self.model
        rows, cols, vals = [], [], []
        for c in model.components:
            c.add_tangent(model, state, ev.control, rows, cols, vals)
        if ev.fibers is not None and np.any(ev.fibers.k > 0):
            self.fibers.add_tangent(ev.fibers, rows, cols, vals)
        add_curvature_tangent(model, state, ev.control, rows, cols, vals)
        return rows, cols, vals

    def stiffness(self, state, ev: SteadyEvaluation, reuse_strain: float = 0.0):
        """The sparse part K_q (n_gen, n_gen) CSC of the Jacobian at ``state`` (module docstring),
        assembled on a kept pattern (:class:`~tongue_fem.integrators.newton_matrix.NewtonMatrix`:
        the values of :meth:`stiffness_by_sums` up to the summation order's round-off), its zeros
        kept: the entries of every fiber pair are reserved, so every Jacobian of the model has one
        pattern and its factorisations share one analysis (on the ICP tongue five patterns per
        Figure 5 solve before, as fibers and contact nodes switch on, at ~18 ms an analysis).

        reuse_strain > 0 (Newton's directions, never an adjoint): the element tangents are those
        made at the solve's last such call when the element scales are the same bit for bit and
        no node coordinate has moved by more than reuse_strain x the shortest element since (the
        largest component, as Newton's increments are measured: a strain change of about
        reuse_strain, so the tangents change by about as much relative, inside Newton's forcing
        term; the springs, fibers and contact are made at ``state`` as always).
        """
        model = self.model
        rows, cols, vals = self._triplets(state, ev)
        cat = (lambda z, t: np.concatenate(z).astype(t, copy=False) if z else np.zeros(0, t))  # noqa: E731
        blocks = self._element_tangents(state.x, ev.control.element_scale, reuse_strain)
        a = self._matrix.nodal_values(blocks, cat(rows, np.int64), cat(cols, np.int64), cat(vals, np.float64),
                                      0.0, 0.0, 1.0)
        return self._matrix.restrict(a, state, -ev.f, keep_zeros=True)

    def _element_tangents(self, x, scale, reuse_strain: float) -> list:
        """The element blocks' tangents at x for the element scales ``scale`` (n_cells,), or the
        kept ones (:meth:`stiffness`)."""
        kept = self._tangents
        if (reuse_strain > 0 and kept is not None and kept[1].shape == scale.shape and np.array_equal(kept[1], scale)
                and kept[0].shape == x.shape and float(np.max(np.abs(x - kept[0]))) <= reuse_strain * self.shortest_element):
            return kept[2]
        blocks = [b.tangent(x, scale[b.offset:b.offset + b.n_elements]) for b in self.model.blocks]
        if reuse_strain > 0:
            self._tangents = (np.array(x, dtype=float), np.array(scale, dtype=float), blocks)
        return blocks

    def stiffness_by_sums(self, state, ev: SteadyEvaluation):
        """K_q by SciPy's sparse sums and the triple product T^T K T (the reference of :meth:`stiffness`)."""
        model, d = self.model, self.dofs
        K = model.element_tangent(state.x, ev.control)
        rows, cols, vals = self._triplets(state, ev)
        if rows:
            n3 = 3 * model.n_nodes
            K = K + sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                                  shape=(n3, n3)).tocsr()
        Kq = d.restrict(K, state)
        if model.rigid_bodies:
            Kq = (Kq + d.rigid_geometric(state, -ev.f)).tocsc()
        return Kq

    def coupled_muscles(self, ev: SteadyEvaluation) -> list:
        """The muscles whose activation moves with the forces (0 < F_m < F_ref_m)."""
        if not self.coupled:
            return []
        slope = self.stiffening.activation_slope(ev.forces)
        return [m for m in range(self.n_muscles) if slope[m] > 0]

    def coupling(self, state, ev: SteadyEvaluation, muscles=None):
        """(U, W) (n_gen, k): the rank-one terms -T^T u_m and T^T w_m of the coupled muscles."""
        muscles = self.coupled_muscles(ev) if muscles is None else list(muscles)
        d, n = self.dofs, self.model.n_nodes
        if not muscles:
            return np.zeros((d.n_gen, 0)), np.zeros((d.n_gen, 0))
        slope = self.stiffening.activation_slope(ev.forces)
        grads = self.fibers.muscle_gradients(ev.fibers, muscles, n)
        U = np.empty((d.n_gen, len(muscles)))
        Wm = np.empty((d.n_gen, len(muscles)))
        pressing = self.stiffening.pressing(state, ev.control)
        for j, m in enumerate(muscles):
            u = self.stiffening.force_derivative(state, ev.control, ev.owner, m, pressing)
            U[:, j] = -d.project(u, state)
            Wm[:, j] = slope[m] * d.project(grads[j], state)
        return U, Wm

    def jacobian_parts(self, state, ev: SteadyEvaluation, coupled: bool = True, reuse_strain: float = 0.0):
        """(K_q (n_gen, n_gen) CSC, U, W (n_gen, k)): the exact Jacobian K_q + U W^T at ``state``;
        with ``coupled`` False the rank-one terms are left out (k = 0: the fixed-point fallback);
        reuse_strain > 0: the element tangents may be the solve's last ones (:meth:`stiffness`)."""
        Kq = self.stiffness(state, ev, reuse_strain)
        if coupled:
            U, Wm = self.coupling(state, ev)
        else:
            U, Wm = np.zeros((self.dofs.n_gen, 0)), np.zeros((self.dofs.n_gen, 0))
        return Kq, U, Wm

    def linearise(self, state, ev: SteadyEvaluation, coupled: bool = True):
        """(CoupledSolver of the exact Jacobian, K_q, U, W) at ``state`` (factorised here)."""
        Kq, U, Wm = self.jacobian_parts(state, ev, coupled)
        return CoupledSolver(Kq, U, Wm, self.dofs.groups), Kq, U, Wm

    # ------------------------------------------------------------ derivatives in the commands
    def command_jacobian(self, state, ev: SteadyEvaluation, muscles) -> np.ndarray:
        """dR/dp_m (n_gen, len(muscles)) for the listed muscles' commands (fixed x).

        df/dp_m = -sum_{i in m} (dT_i/dp_m) g_i + u_m da_m/dp_m, da_m/dp_m = slope_m sum_i dT_i/dp_m.
        """
        d, n = self.dofs, self.model.n_nodes
        out = np.zeros((d.n_gen, len(muscles)))
        if self.fibers is None:
            return out
        fs = ev.fibers
        dT = self.fibers.tension_command_derivative(fs)
        slope = self.stiffening.activation_slope(ev.forces) if self.coupled else np.zeros(self.n_muscles)
        pressing = None
        for j, m in enumerate(muscles):
            sel = self.fibers.fiber_muscle == m
            wts = np.where(sel, dT, 0.0)
            df = -self.fibers.nodal(fs, wts, n)
            if self.is_lambda:
                dadp = slope[m] * float(wts.sum())
            else:  # direct activation: a = e
                e = float(np.asarray(ev.activation)[m])
                dadp = 1.0 if 0.0 < e < 1.0 else 0.0
            if dadp != 0.0 and self.stiffening.enabled:
                if pressing is None:
                    pressing = self.stiffening.pressing(state, ev.control)
                df = df + dadp * self.stiffening.force_derivative(state, ev.control, ev.owner, m, pressing)
            out[:, j] = -d.project(df, state)
        return out

    def force_gradients(self, state, ev: SteadyEvaluation):
        """(dF/dq (n_muscles, n_gen), dF/dp (n_muscles,)): each muscle force's gradient in the
        generalised coordinates and its derivative in its own command (fixed x)."""
        d, n = self.dofs, self.model.n_nodes
        G = np.zeros((self.n_muscles, d.n_gen))
        dp = np.zeros(self.n_muscles)
        if self.fibers is None:
            return G, dp
        fs = ev.fibers
        grads = self.fibers.muscle_gradients(fs, range(self.n_muscles), n)
        dT = self.fibers.tension_command_derivative(fs)
        for m in range(self.n_muscles):
            G[m] = d.project(grads[m], state)
            dp[m] = float(dT[self.fibers.fiber_muscle == m].sum())
        return G, dp
