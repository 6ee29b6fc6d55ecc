"""What the implicit integrators share: settings, the force split, prescribed motion, the Newton
matrix, the run-memory entry. The schemes themselves are in :mod:`tongue_fem.integrators.implicit`.

Newton matrix J = T^T (cm M + cc C + ck K(x)) T (+ the rigid regions' geometric block), with
K = ``model.tangent`` (elements and components) at the iterate and C the model's Rayleigh operator.
"""
from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import numpy as np

from ..stable_step import implicit_step
from .damping import Damping
from .newton import NewtonMemory, NewtonSettings
from .newton_matrix import NewtonMatrix
from .rigid import DofMap

DEFAULT_DT = 0.01  # s


@dataclass
class Forces:
    """The forces of one evaluation (n, 3) [N]: elastic, conservative components (gravity, loads,
    springs), non-conservative components (fibers, contact; their work is booked); W the strain
    energy [J]."""

    elastic: np.ndarray
    conservative: np.ndarray
    nonconservative: np.ndarray
    W: float

    def total(self) -> np.ndarray:
        return self.elastic + self.conservative + self.nonconservative


@dataclass
class ImplicitMemory(NewtonMemory):
    """An implicit integrator's run entry: Newton's (factorisation, statistics, log) plus the
    non-conservative force at the end of the last step (``fnc_end`` at ``t_end`` [s], the
    trapezoidal work of the next step), whether a static run has reached its first equilibrium
    (``solved_once``), the last static step's (load factor, iterations) and the last step's
    energies (``energies``: time, kinetic, strain, dissipated, work_external), what the predictor
    keeps of the last step (``predictor``: (t_end [s], generalised start acceleration, dt [s],
    the order of the guess to use next));
    ``integrator`` names the integrator the entry belongs to."""

    integrator: str = ""
    fnc_end: np.ndarray | None = None
    t_end: float | None = None
    solved_once: bool = False
    increment_log: list = field(default_factory=list)
    energies: dict = field(default_factory=dict)
    predictor: tuple | None = None


class ImplicitBase:
    """Settings and shared pieces of the implicit schemes.

    Parameters
    ----------
    model : Model
    time_cfg : the scene's [time] table (tolerance, increment_tolerance, max_iterations,
        max_step_cuts, load_steps, newton, contraction, safety, dt, default_dt, hht_alpha, newmark_beta,
        newmark_gamma); keywords override it
    damping : Damping or None (default: built from the model, assembling K0 when beta > 0)
    """

    name = "implicit"
    default_newton = "modified"
    #: the Newton matrix on a kept pattern (NewtonMatrix) or (False) by SciPy's sums and products per
    #: call; None: kept with full Newton (a matrix per iteration: the pattern's build, ~4-10 matrices'
    #: worth, pays), rebuilt with modified Newton (a few matrices per run: it would not pay)
    fixed_pattern = None
    _newton_matrix = None
    Memory = ImplicitMemory

    def __init__(self, model, time_cfg: dict | None = None, damping: Damping | None = None, **kw):
        tc = dict(time_cfg or {})
        tc.update(kw)
        self.model = model
        newton = str(tc.get("newton") or self.default_newton)
        if newton not in ("modified", "full"):
            raise ValueError(f"newton must be 'modified' or 'full', got {newton!r}")
        X = model.X
        self.settings = NewtonSettings(
            tolerance=float(tc.get("tolerance", 1e-6)),
            increment_tolerance=float(tc.get("increment_tolerance") or 1e-8),
            max_iterations=int(tc.get("max_iterations", 25)),
            mode=newton,
            contraction=float(tc.get("contraction", 0.5)),
            # absolute floor: a residual below 1e-10 of the model's weight is round-off (an unloaded
            # model has |f| ~ 0 and no meaningful relative residual)
            force_floor=1e-10 * 9.81 * float(model.mass.sum()),
            length=float(np.max(X.max(0) - X.min(0))) if len(X) else 1.0)
        self.load_steps = int(tc.get("load_steps", 10))
        self.max_step_cuts = int(tc.get("max_step_cuts", 4))
        if self.max_step_cuts < 0:
            raise ValueError(f"max_step_cuts must be >= 0, got {self.max_step_cuts}")
        self.safety = float(tc.get("safety", 0.9))
        dt = tc.get("dt", "auto")
        self.default_dt = float(dt) if isinstance(dt, (int, float)) and not isinstance(dt, bool) else \
            float(tc.get("default_dt", DEFAULT_DT))
        self.damping = damping if damping is not None else Damping.for_model(model)
        self.dofs = DofMap(model)

    @property
    def tolerance(self) -> float:
        return self.settings.tolerance

    @property
    def newton(self) -> str:
        return self.settings.mode

    # ------------------------------------------------------------ protocol
    def new_memory(self) -> ImplicitMemory:
        return ImplicitMemory(integrator=self.name)

    def stable_dt(self, control, state=None) -> tuple[float, str, int]:
        """No stability limit: (default_dt / safety, "implicit", -1) so dt = "auto" gives default_dt [s]."""
        return implicit_step(self.default_dt, self.safety)

    def kinetic_energy(self, state) -> float:
        """1/2 v^T M v [J] with the state's (end-of-step) nodal velocities."""
        return 0.5 * float(np.sum(self.model.mass[:, None] * state.v ** 2))

    def damping_force(self, v: np.ndarray) -> np.ndarray:
        """C v (n, 3) [N] for nodal velocities v (n, 3) [m/s], C = alpha M + beta K0."""
        return self.damping.force(v)

    # ------------------------------------------------------------ pieces
    def forces(self, model, state, control, stats: dict) -> Forces:
        """The force split at ``state`` (see :class:`Forces`)."""
        n = model.n_nodes
        fe, fc, fnc = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
        W = model.elastic_forces(state.x, control, fe)
        for c in model.components:
            c.add_forces(model, state, control, fc if c.conservative else fnc)
        stats["force_evaluations"] += 1
        return Forces(fe, fc, fnc, W)

    def jacobian(self, model, state, control, key: tuple, nodal: np.ndarray, stats: dict):
        """J = T^T (cm M + cc C + ck K) T at the iterate (+ the rigid geometric block of the nodal
        residual ``nodal``), CSC (n_gen, n_gen); key = (cm, cc, ck)."""
        t0 = _time.perf_counter()
        fixed = self.fixed_pattern if self.fixed_pattern is not None else self.settings.mode == "full"
        if fixed:  # the same matrix on a kept pattern (newton_matrix.py)
            if self._newton_matrix is None or self._newton_matrix.dofs is not self.dofs:
                self._newton_matrix = NewtonMatrix(self.dofs, self.damping)
            J = self._newton_matrix.assemble(model, state, control, key, nodal)
            stats["time_tangent"] += _time.perf_counter() - t0
            return J
        cm, cc, ck = key
        K = model.tangent(state, control)
        stats["time_tangent"] += _time.perf_counter() - t0
        # ck K: backward Euler's ck is 1 (K * 1.0 is K, the same bits, without a copy of the matrix)
        J = self.dofs.restrict(self.damping.matrix(cm, cc, base=K if ck == 1.0 else ck * K), state)
        if model.rigid_bodies:
            J = (J + self.dofs.rigid_geometric(state, nodal)).tocsc()
        return J

    @staticmethod
    def prescribe(model, state, t, v_out, a_out=None, v0=None, dt=None) -> None:
        """Prescribed nodes at time t [s]: positions X + u(t) into state.x; with dt, the chord
        velocity (u(t) - u(t - dt)) / dt into v_out and (v - v0) / dt into a_out (zero without dt)."""
        for p in model.prescribed:
            state.x[p.nodes] = model.X[p.nodes] + p.u(t)
            vp = (p.u(t) - p.u(t - dt)) / dt if dt else np.zeros(3)
            v_out[p.nodes] = vp
            if a_out is not None:
                a_out[p.nodes] = (vp - v0[p.nodes]) / dt if (dt and v0 is not None) else 0.0

    def scale(self, state, *terms) -> float:
        """sqrt(sum |T^T term|_w^2) [N]: the residual's force scale from its separate terms (n, 3)."""
        return self.dofs.projected_norm(terms, state)
