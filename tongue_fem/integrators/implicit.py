"""Implicit integrators: backward Euler, Newmark (average acceleration, optional HHT-alpha) and
quasi-static equilibrium, all solved by Newton-Raphson (:mod:`~tongue_fem.integrators.newton`) on
the generalised coordinates of :class:`~tongue_fem.integrators.rigid.DofMap`.

Unknowns: the free nodal dofs and 6 per rigid region (centre-of-mass displacement, spatial
rotation vector); a Newton increment moves free dofs by dq and rigid regions by com += dq_c,
R <- exp([dq_phi]x) R, x_rigid = com + R offsets0. A step's rigid kinematic quantities are the
generalised displacement u = (x1 - x0 free, com1 - com0, log(R1 R0^T)) and its rates; the
gyroscopic term omega x I omega is neglected as in the explicit path.

Equations (lumped mass M, Rayleigh damping C = alpha M + beta K0, f(x) the total force, K = -df/dx
the consistent tangent ``model.tangent``):

* backward Euler (first order, L-stable, numerically dissipative):

      v1 = (x1 - x0) / dt,   a1 = (v1 - v0) / dt,   r(x1) = T^T [M a1 + C v1 - f(x1)] = 0,

  J = T^T (M / dt^2 + C / dt + K) T. For the undamped oscillator of frequency w the amplification
  has |lambda| = 1 / sqrt(1 + w^2 dt^2) per step (Hughes, The Finite Element Method, 2000, 9.1).
* Newmark (Newmark 1959; Hughes 9.1), defaults beta = 1/4, gamma = 1/2 (average acceleration,
  second order, energy-conserving for linear undamped systems); with HHT-alpha (Hilber, Hughes &
  Taylor 1977), alpha_h in [-1/3, 0], beta = (1 - alpha_h)^2 / 4, gamma = 1/2 - alpha_h:

      a1 = (u - dt v0 - dt^2 (1/2 - beta) a0) / (beta dt^2),   v1 = v0 + dt ((1 - gamma) a0 + gamma a1),
      r = T^T [M a1 + (1 + alpha_h) (C v1 - f(x1)) - alpha_h (C v0 - f(x0))] = 0,

  J = T^T (M / (beta dt^2) + (1 + alpha_h) (gamma / (beta dt) C + K)) T. ``state.a`` holds a(n);
  the first step of a run (step 0 with a = 0) computes the consistent a0 = M^-1 (f - C v).
* static: r(x) = -T^T f(x) = 0 at the step's control and time (velocities and accelerations
  returned as zero). The run's first step applies the load by a residual homotopy
  r(x) - (1 - mu) r(x_prev) = 0, mu = k / load_steps (for constant loads exactly
  f_int(x) + mu f_ext = 0); later steps try mu = 1 at once and bisect on failure (up to 6 times).

Step size: no stability limit; ``stable_dt`` returns (default_dt / safety, "implicit", -1), so
dt = "auto" gives ``default_dt`` (the time config's numeric ``dt``, else 10 ms).

Energies (the run memory's ``energies``) are those at the END of the step: kinetic 1/2 v1 M v1,
strain W(x1), dissipated += dt vbar C vbar (vbar = v1 for BE, (v0 + v1)/2 for Newmark),
work_external += the non-conservative components' work over dx (f at the step end for BE,
trapezoidal for Newmark) and the prescribed nodes' reaction work. BE's numerical damping is not
counted as dissipation (the balance shows it as a deficit).
"""
from __future__ import annotations

import numpy as np

from ..errors import SimulationError
from ..run_memory import memory_of
from . import _step_kernels as SK
from . import newton
from .implicit_base import ImplicitBase
from .newton import Evaluation, Where
from .rigid import norm_of_squares


def _c(a: np.ndarray) -> np.ndarray:
    """a as a C-contiguous float64 array (itself when it is one)."""
    return np.ascontiguousarray(a, dtype=np.float64)


class _DynamicStep:
    """The Newton problem of one dynamic step from s0 (rates from the scheme's formulas)."""

    def __init__(self, integ, model, s0, control, dt, vg0, ag0, f0, Cv0, stats):
        self.integ, self.model, self.s0, self.control, self.dt = integ, model, s0, control, dt
        self.t1 = s0.t + dt
        self.vg0, self.ag0, self.f0, self.Cv0, self.stats = vg0, ag0, f0, Cv0, stats
        self.dofs = integ.dofs
        self.w1, self.w0 = integ.force_weights()
        self._mass = np.ascontiguousarray(model.mass, dtype=np.float64)

    def residual(self, s) -> Evaluation:
        integ, model, d = self.integ, self.model, self.dofs
        u = d.displacement(self.s0, s)
        vg, ag = integ.rates(u, self.vg0, self.ag0, self.dt)
        v1 = d.expand(vg, s)  # T vg at the iterate (zero at held and prescribed dofs)
        a1 = d.expand(ag, s)
        integ.prescribe(model, s, self.t1, v1, a1, self.s0.v, self.dt)
        F = integ.forces(model, s, self.control, self.stats)
        # one kernel (the NumPy code's operations in its order, tests/test_speed_paths.py):
        #   Cv = C v1, Ma = m a1, r = Ma + w1 (Cv - f) [+ w0 (Cv0 - f0)], R = T^T r and the squared
        #   norms of the scale's terms T^T Ma, T^T Cv, T^T f_elastic, T^T (f_conservative + f_nc)
        n = model.n_nodes
        Ma, Cv, r, buf = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
        R, out, sq = np.empty(d.n_gen), np.empty(d.n_gen), np.empty(4)
        dm = integ.damping
        w0 = self.w0 != 0.0
        SK._dynamic_residual(*dm.kernel_operands, dm.alpha, dm.beta, dm.mass, self._mass, _c(v1), _c(a1), _c(F.elastic),
                             _c(F.conservative), _c(F.nonconservative), float(self.w1), float(self.w0),
                             _c(self.Cv0) if w0 else v1, _c(self.f0) if w0 else v1, d.free_dofs, d._nodes_ptr,
                             d._nodes, s.x, d._coms(s), d.weights, Ma, Cv, r, R, buf, out, sq)
        return Evaluation(R, norm_of_squares(sq), r, (F, vg, ag, v1, a1, Cv))

    def jacobian(self, s, nodal):
        return self.integ.jacobian(self.model, s, self.control, self.integ.coefficients(self.dt), nodal, self.stats)


class _Dynamic(ImplicitBase):
    """x1, v1, a1 from the generalised displacement u; subclasses give the rate formulas."""

    trapezoid = False
    needs_a0 = False
    end_velocity = False  # the step's average velocity is v1 (backward Euler)

    def predictor(self, mem, s0, vg0, ag0, dt):
        """(the first iterate's generalised displacement from s0, what ``learn`` needs of it)."""
        return self.predict(vg0, ag0, dt), None

    def learn(self, mem, u, guesses) -> None:
        """Record, after the step converged to the generalised displacement u, what the predictor
        keeps for the next step (nothing by default)."""

    def force_weights(self):
        """(w1, w0): residual force terms w1 (C v1 - f1) + w0 (C v0 - f0)."""
        return 1.0, 0.0

    def step(self, model, state_in, state_out, control, dt: float) -> None:
        """Advance (x, v, a)(t_n) in ``state_in`` by ``dt`` [s] into ``state_out`` (t_n+1).

        When Newton fails (a SimulationError of status "unstable"), the step is taken again as two
        steps of dt / 2 with the same control (the control is held over a step in any case), and so
        on down to dt / 2^max_step_cuts; the last failure is raised, naming the cuts. A step that
        converges is never cut, so runs that converge give the same numbers as without cuts. The
        run memory counts the cut steps (``stats["step_cuts"]``)."""
        self._cut_step(model, state_in, state_out, control, dt, 0)

    def _cut_step(self, model, s0, s1, control, dt: float, depth: int) -> None:
        try:
            self._step(model, s0, s1, control, dt)
            return
        except SimulationError as exc:
            if exc.status != "unstable" or depth >= self.max_step_cuts:
                if depth:
                    exc.args = (f"{exc.args[0]}\n(after {depth} automatic step cut{'s' if depth > 1 else ''} "
                                f"to dt = {dt:.3g} s)",) + exc.args[1:]
                raise
        mem = memory_of(s0).integrator_entry(self)
        mem.stats["step_cuts"] = mem.stats.get("step_cuts", 0) + 1  # (a memory restored from an older checkpoint)
        mid = s0.copy()
        self._cut_step(model, s0, mid, control, 0.5 * dt, depth + 1)
        mid.step = s0.step  # both halves belong to step s0.step + 1 (also in their error messages)
        self._cut_step(model, mid, s1, control, 0.5 * dt, depth + 1)
        # the uncut step's end time (t + dt/2 + dt/2 may differ from t + dt in the last bit), also
        # where the memory keeps it for the next step
        s1.t = mem.t_end = s0.t + dt
        if mem.energies:
            mem.energies["time"] = s1.t

    def _step(self, model, state_in, state_out, control, dt: float) -> None:
        """One step of ``dt`` [s] (see :meth:`step`)."""
        s0, s1 = state_in, state_out
        if s1.x is s0.x:
            raise ValueError("state_out must not share arrays with state_in")
        mem = memory_of(s0).integrator_entry(self)
        s1.memory = s0.memory
        t1 = s0.t + dt
        m = model.mass[:, None]
        d = self.dofs
        # start-of-step quantities
        a0 = s0.a
        need_a0 = s0.step == 0 and not np.any(s0.a) and self.needs_a0
        w1, w0 = self.force_weights()
        f0 = fnc0 = None
        if need_a0 or w0 != 0.0:
            F0 = self.forces(model, s0, control, mem.stats)
            f0, fnc0 = F0.total(), F0.nonconservative
        if need_a0:
            a0 = d.accelerations(s0, f0 - self.damping.force(s0.v))
        vg0, ag0 = d.rates(s0, s0.v, a0)
        Cv0 = self.damping.force(s0.v) if w0 != 0.0 else None
        fnc_prev = mem.fnc_end
        if fnc_prev is None or mem.t_end != s0.t:
            fnc_prev = fnc0

        # predictor and iterate
        s1.x[:] = s0.x
        s1.t = t1
        u0, guesses = self.predictor(mem, s0, vg0, ag0, dt)
        d.place(s0, s1, u0)
        problem = _DynamicStep(self, model, s0, control, dt, vg0, ag0, f0, Cv0, mem.stats)
        _, last = newton.solve(problem, s1, self.coefficients(dt), self.settings, mem,
                               f"at step {s0.step + 1}, t = {t1:.6g} s, dt = {dt:.3g} s", Where(self.name, s0.step + 1, t1))
        # the last residual evaluation was at the accepted iterate
        F, vg, ag, v1, a1, Cv1 = last.data
        if guesses is not None:
            self.learn(mem, vg * dt, guesses)
        held = d.held
        v1[held] = 0.0
        a1[held] = 0.0
        for b, rs in enumerate(s1.rigid):
            c0 = d.n_free + 6 * b
            rs.velocity = vg[c0:c0 + 3].copy()
            rs.omega = vg[c0 + 3:c0 + 6].copy()
        s1.v = v1.copy()
        s1.a = a1.copy()
        s1.step = s0.step + 1
        # energy bookkeeping
        dx = s1.x - s0.x
        vbar = self.average_velocity(s0.v, s1.v)
        # backward Euler's vbar is v1: its C v1 is the accepted residual's (the same numbers)
        diss = self.damping.dissipation(dt, vbar, Cv1 if self.end_velocity else None)
        fnc1 = F.nonconservative
        fnc_mid = fnc1 if fnc_prev is None or not self.trapezoid else 0.5 * (fnc_prev + fnc1)
        work = float(np.sum(fnc_mid * dx))
        if model.prescribed:
            fres = F.total() - self.damping.force(s1.v) - m * s1.a
            for p in model.prescribed:
                work -= float(np.sum(fres[p.nodes] * dx[p.nodes]))
        mem.fnc_end = fnc1.copy()
        mem.t_end = t1
        s1.dissipated = s0.dissipated + diss
        s1.work_external = s0.work_external + work
        mem.stats["steps"] += 1
        mem.energies = {"time": t1, "kinetic": self.kinetic_energy(s1), "strain": F.W,
                        "dissipated": s1.dissipated, "work_external": s1.work_external}


class BackwardEuler(_Dynamic):
    """Backward (implicit) Euler: v1 = (x1 - x0)/dt, M (v1 - v0)/dt = f(x1) - C v1 (see module docstring)."""

    name = "backward_euler"
    end_velocity = True

    def predictor(self, mem, s0, vg0, ag0, dt):
        """The first iterate's generalised displacement dt v1, with v1 one of three guesses:
        v0 (order 0), v0 + dt a0 (order 1: a0 = (v0 - v_-1) / dt, the last step's acceleration)
        and v0 + dt (2 a0 - a_-1) (order 2: the acceleration extrapolated linearly from the last
        two steps). After each step ``learn`` measures which of the three came nearest to the
        converged displacement, and the next step uses that one (order 0 at a run's first two
        steps, after a change of dt and after any gap in the run). Smooth motions pick order 2, a
        step too long for an oscillation order 0. Measured on the ICP Figure 5 preview (1 s, 10 ms
        steps; scripts/bench_speed.py): modified Newton takes 2.7 iterations a step from order 0
        alone, 1.6 with the choice. The converged step depends on the predictor only within the
        Newton tolerance."""
        prev = mem.predictor
        guesses = [vg0]
        order = 0
        if prev is not None and prev[0] == s0.t and prev[2] == dt and len(prev[1]) == len(ag0):
            guesses.append(vg0 + dt * ag0)
            if s0.step >= 2:
                guesses.append(vg0 + dt * (2.0 * ag0 - prev[1]))
            order = min(prev[3], len(guesses) - 1)
        mem.predictor = (s0.t + dt, ag0.copy(), dt, 0)
        return dt * guesses[order], guesses

    def learn(self, mem, u, guesses) -> None:
        t_end, ag0, dt, _ = mem.predictor
        w = self.dofs.weights
        err = [float(np.linalg.norm(w * (u - dt * g))) for g in guesses]
        mem.predictor = (t_end, ag0, dt, int(np.argmin(err)))

    def rates(self, u, vg0, ag0, dt):
        vg = u / dt
        return vg, (vg - vg0) / dt

    def coefficients(self, dt):
        return (1.0 / dt ** 2, 1.0 / dt, 1.0)

    def average_velocity(self, v0, v1):
        return v1


class Newmark(_Dynamic):
    """Newmark-beta (default average acceleration beta = 1/4, gamma = 1/2) with optional HHT-alpha.

    Parameters (time config keys or keywords): ``hht_alpha`` in [-1/3, 0] (0: plain Newmark; then
    ``newmark_beta``, ``newmark_gamma`` may be given).
    """

    name = "newmark"
    trapezoid = True
    needs_a0 = True

    def __init__(self, model, time_cfg=None, damping=None, **kw):
        super().__init__(model, time_cfg, damping, **kw)
        tc = dict(time_cfg or {})
        tc.update(kw)
        self.hht_alpha = float(tc.get("hht_alpha", 0.0))
        if not -1.0 / 3.0 - 1e-12 <= self.hht_alpha <= 0.0:
            raise ValueError(f"hht_alpha must be in [-1/3, 0], got {self.hht_alpha}")
        if self.hht_alpha != 0.0:
            self.nb = (1.0 - self.hht_alpha) ** 2 / 4.0
            self.ng = 0.5 - self.hht_alpha
        else:
            self.nb = float(tc.get("newmark_beta", 0.25))
            self.ng = float(tc.get("newmark_gamma", 0.5))

    def force_weights(self):
        return 1.0 + self.hht_alpha, -self.hht_alpha

    def predict(self, vg0, ag0, dt):
        return dt * vg0 + 0.5 * dt * dt * ag0

    def rates(self, u, vg0, ag0, dt):
        b, g = self.nb, self.ng
        ag = (u - dt * vg0 - dt * dt * (0.5 - b) * ag0) / (b * dt * dt)
        vg = vg0 + dt * ((1.0 - g) * ag0 + g * ag)
        return vg, ag

    def coefficients(self, dt):
        b, g, w = self.nb, self.ng, 1.0 + self.hht_alpha
        return (1.0 / (b * dt * dt), w * g / (b * dt), w)

    def average_velocity(self, v0, v1):
        return 0.5 * (v0 + v1)


class _StaticIncrement:
    """The Newton problem of one load increment: -T^T f(x) - (1 - mu) g0 = 0."""

    def __init__(self, integ, model, control, mu, g0, stats):
        self.integ, self.model, self.control, self.mu, self.g0, self.stats = integ, model, control, mu, g0, stats
        self.dofs = integ.dofs

    def equilibrium(self, s) -> Evaluation:
        """-T^T f(s) and its scale, without the homotopy offset."""
        F = self.integ.forces(self.model, s, self.control, self.stats)
        f = F.total()
        return Evaluation(-self.dofs.project(f, s), self.integ.scale(s, F.elastic, F.conservative + F.nonconservative),
                          -f, F)

    def residual(self, s) -> Evaluation:
        ev = self.equilibrium(s)
        g0n = float(np.linalg.norm(self.dofs.weights * self.g0))
        return Evaluation(ev.R - (1.0 - self.mu) * self.g0, max(ev.scale, (1.0 - self.mu) * g0n), ev.nodal, ev.data)

    def jacobian(self, s, nodal):
        return self.integ.jacobian(self.model, s, self.control, (0.0, 0.0, 1.0), nodal, self.stats)


class Static(ImplicitBase):
    """Equilibrium -f(x) = 0 at each step's control and time (quasi-static), with load stepping.

    The run's first step applies the load in ``load_steps`` homotopy increments (module
    docstring); later steps start from the previous equilibrium and bisect on failure. The run
    memory's ``residual_history`` holds the relative residuals of the last Newton solve,
    ``increment_log`` the (mu, iterations) of each increment of the last step. Velocities and
    accelerations are set to zero.
    """

    name = "static"
    default_newton = "full"
    max_cutbacks = 6

    def step(self, model, state_in, state_out, control, dt: float) -> None:
        s0, s1 = state_in, state_out
        mem = memory_of(s0).integrator_entry(self)
        s1.memory = s0.memory
        t1 = s0.t + dt
        where = Where(self.name, s0.step + 1, t1)
        s1.x[:] = s0.x
        s1.t = t1
        s1.rigid = [rs.copy() for rs in s0.rigid]
        self.prescribe(model, s1, t1, np.zeros_like(s1.x))
        # the homotopy offset: residual of the start configuration at the new control/time
        g0 = _StaticIncrement(self, model, control, 1.0, None, mem.stats).equilibrium(s1).R
        n_inc = 1 if mem.solved_once else self.load_steps
        targets = [k / n_inc for k in range(1, n_inc + 1)]
        mu_done = 0.0
        mem.increment_log = []
        cutbacks = 0
        while targets:
            mu = targets[0]
            x_save, rig_save = s1.x.copy(), [rs.copy() for rs in s1.rigid]
            last = (mu == 1.0)
            problem = _StaticIncrement(self, model, control, mu, g0, mem.stats)
            log, _ = newton.solve(problem, s1, (0.0, 0.0, 1.0), self.settings, mem,
                                  f"at step {s0.step + 1}, t = {t1:.6g} s, load factor {mu:.4g}", where,
                                  raise_on_fail=last and cutbacks >= self.max_cutbacks)
            if log.converged:
                mem.increment_log.append((mu, len(log.rel) - 1))
                mu_done = mu
                targets.pop(0)
                continue
            cutbacks += 1
            s1.x[:] = x_save
            s1.rigid = rig_save
            if cutbacks > self.max_cutbacks:
                newton.fail(log, f"after {self.max_cutbacks} load cutbacks", self.settings, mem, where)
            targets.insert(0, 0.5 * (mu_done + mu))
        if not mem.increment_log or mem.increment_log[-1][0] != 1.0:
            raise SimulationError(f"{self.name}: load stepping did not reach the full load", status="unstable",
                                  step=s0.step + 1, time=t1)
        # the forces at the accepted iterate
        F = _StaticIncrement(self, model, control, 1.0, None, mem.stats).equilibrium(s1).data
        mem.solved_once = True
        s1.v = np.zeros_like(s1.x)
        s1.a = np.zeros_like(s1.x)
        for rs in s1.rigid:
            rs.velocity = np.zeros(3)
            rs.omega = np.zeros(3)
        dx = s1.x - s0.x
        work = float(np.sum(F.nonconservative * dx))
        s1.step = s0.step + 1
        s1.dissipated = s0.dissipated
        s1.work_external = s0.work_external + work
        mem.stats["steps"] += 1
        mem.energies = {"time": t1, "kinetic": 0.0, "strain": F.W, "dissipated": s1.dissipated,
                        "work_external": s1.work_external}

    def solve(self, model, state, control=None) -> None:
        """Equilibrium in place on ``state`` (a convenience: one step of zero length)."""
        control = control or model.passive_control()
        out = state.copy()
        self.step(model, state, out, control, 0.0)
        state.x[:] = out.x
        state.rigid = out.rigid
        state.v[:] = 0.0
        state.a[:] = 0.0


INTEGRATORS = {"backward_euler": BackwardEuler, "newmark": Newmark, "static": Static}


def make(name: str, model, time_cfg: dict | None = None, damping=None, **kw):
    """The implicit integrator ``name`` (backward_euler | newmark | static) for ``model``.

    time_cfg : the scene's [time] table (tolerance, max_iterations, load_steps, dt, safety) plus the
    optional keys newton ("modified" | "full"), contraction, default_dt [s], hht_alpha,
    newmark_beta, newmark_gamma; keywords override it. damping : the model's Damping (default:
    built from the model).
    """
    try:
        cls = INTEGRATORS[name]
    except KeyError:
        raise ValueError(f"unknown implicit integrator {name!r}; choose from {sorted(INTEGRATORS)}") from None
    return cls(model, time_cfg, damping=damping, **kw)
