"""The time loop: one step in a fixed order, health checks, callbacks and output.

Order of one step (DESIGN.md section 2):

1. the controller reads delayed fiber lengths and writes the Control (fiber tensions, element
   stiffness factors);
2. the integrator computes the forces (elastic, fibers, gravity, springs, contact, damping) and
   advances positions and velocities (rigid regions as one body, fixed nodes held);
3. components and controller record the accepted state (contact multipliers, delay buffer);
4. health checks (non-finite values, J <= 0, energy growth), re-estimate of the stable step,
   callbacks and output.
"""
from __future__ import annotations

import time as _time
from dataclasses import dataclass, replace

import numpy as np

from ._sums import _max_distance, _max_ratio
from .errors import SimulationError
from .reversal import find_carriers


@dataclass
class Result:
    """What a run returns.

    status : "ok" | "unstable" | "inverted" | "error" | "interrupted" | "terminated" (SIGTERM, SIGHUP)
    message : str
    summary : dict (the content of summary.json)
    history : dict of arrays (time (F,), positions (F, n, 3) [m], energy_* (F,), muscle_force ...)
    state : final State; model : Model; directory : output folder or None
    """

    status: str
    message: str
    summary: dict
    history: dict
    state: object
    model: object
    directory: object = None

    @property
    def ok(self) -> bool:
        return self.status == "ok"


@dataclass(frozen=True)
class RunSettings:
    """How a run is driven (the scene's [time] and [output] keys of the time loop).

    duration : float [s], simulated time
    dt : float [s] or None for the stable step (safety x limit), re-estimated as activation changes
    safety : float, fraction of the stable step used when dt is automatic
    allow_unstable : bool, accept a user dt above the stability limit
    output_every : float [s] between recorded frames
    check_every : int, steps between J <= 0 and energy checks (non-finite values are checked each step)
    reestimate_every : int, steps between re-estimates of the stable step (0: never)
    keep_positions : bool, keep every frame's positions in ``history["positions"]``
    """

    duration: float
    dt: float | None = None
    safety: float = 0.9
    allow_unstable: bool = False
    output_every: float = 0.01
    check_every: int = 1
    reestimate_every: int = 50
    keep_positions: bool = True


class Simulation:
    """A run of ``model`` with ``integrator`` as ``settings`` say.

    Parameters
    ----------
    model, integrator : the Model and an integrator (:class:`~tongue_fem.protocols.Integrator`)
    settings : RunSettings, or None to make one from the keywords; keywords named as its fields
        replace its values (``Simulation(model, integ, duration=0.1)``, ``Simulation(model, integ,
        built.settings, duration=0.1)``)
    writer : OutputWriter or None (frames are also kept in memory in ``history``)
    callbacks : list of callables ``cb(sim, state) -> None | False``; False stops the run (status
        "ok", message "stopped by callback"); an exception stops it with status "error"
    state : the start State (default: ``model.initial_state()``); a state at t = 0 (step 0) or
        without a run memory gets a fresh one, a later state continues its run
    control : the Control the controller writes into (default: the passive control)
    stop : a ``threading.Event`` or :class:`~tongue_fem.signals.StopRequest` (anything with
        ``is_set()``) read at the end of every step: once set, the run records a frame at the
        step it completed (unless one was due there) and returns with ``stopped`` True
    step_end : list of callables ``hook(sim, state)`` called at the end of every step, after the
        re-estimate, where the loop's state is complete (``stopping`` says whether the run stops
        there): a checkpoint taken there continues exactly (:mod:`tongue_fem.checkpoint`)
    counters : dict of :data:`LOOP_COUNTERS` (``loop_counters()`` of a run stopped at ``state``):
        the run continues from them, with ``state`` and ``control`` as they were, instead of
        starting (no controller update, step choice or initial frame)
    """

    #: what the loop accumulates besides the State, the Control and the run memory (a checkpoint
    #: keeps these; a new counter of the loop belongs here)
    LOOP_COUNTERS = ("dt", "dt_limit", "dt_source", "dt_index", "dt_min", "dt_max", "dt_initial", "auto_dt",
                     "reestimate_every",
                     "_scale_estimated", "steps_taken", "wall_time", "max_displacement", "energy_scale",
                     "_initial_energy", "_flips", "_next_frame", "history")

    def __init__(self, model, integrator, settings: RunSettings | None = None, *, writer=None, callbacks=None,
                 state=None, control=None, stop=None, step_end=None, counters=None, **changes):
        settings = RunSettings(**changes) if settings is None else replace(settings, **changes)
        self.settings = settings
        self.model, self.integrator = model, integrator
        self.duration, self.dt, self.safety = settings.duration, settings.dt, settings.safety
        self.allow_unstable, self.output_every = settings.allow_unstable, settings.output_every
        self.check_every, self.reestimate_every = settings.check_every, settings.reestimate_every
        self.keep_positions = settings.keep_positions
        self.writer = writer
        self.callbacks = list(callbacks or [])
        self.stop, self.step_end = stop, list(step_end or [])
        self.stopping = self.stopped = False
        self.stopped_by_callback = False
        self.state, self.control = state, control
        self.resumed = counters is not None
        if self.resumed:  # a run continued from a checkpoint: its state, control and counters as they were
            if state is None or control is None or state.memory is None:
                raise ValueError("a run resumed from counters needs its state (with its run memory) and control")
            if "dt_max" not in counters:  # a checkpoint written before dt_max was counted
                counters = dict(counters, dt_max=max(counters["dt"], counters["dt_initial"]))
            for k in self.LOOP_COUNTERS:
                setattr(self, k, counters[k])
            return
        m = self.model
        if self.state is None:
            self.state = m.initial_state()
        if (self.state.t == 0 and self.state.step == 0) or self.state.memory is None:
            # a run from the start gets a fresh run memory (delay history, contact multipliers,
            # integrator caches), so one Model serves several runs
            self.state.memory = m.new_memory()
        if self.control is None:
            self.control = m.passive_control()
        if m.controller is not None:
            m.controller.update(m, self.state, self.control)
        self.dt_limit, self.dt_source, self.dt_index = self.integrator.stable_dt(self.control, self.state)
        self._scale_estimated = self.control.element_scale.copy()
        if m.controller is not None and m.controller.reestimate_each_step:
            # an undelayed reflex is a stiffness that changes as fast as exp(c A): re-estimate each step
            self.reestimate_every = 1
        self.auto_dt = self.dt is None
        if self.auto_dt:
            if not np.isfinite(self.dt_limit):
                raise SimulationError("the model has no stiffness to set a stable step: give [time] dt")
            self.dt = self.safety * self.dt_limit
        elif self.dt <= 0:
            raise SimulationError(f"dt must be > 0 s, got {self.dt}")
        elif self.dt > self.dt_limit and not self.allow_unstable and self.dt_source != "implicit":
            raise SimulationError(
                f"dt = {self.dt:.4g} s is above the stability limit {self.dt_limit:.4g} s "
                f"(set by {self._source_text()}); use dt <= {self.dt_limit:.4g} s, dt = \"auto\", or allow_unstable = true",
                status="error")
        self.history = {"time": []}
        self.steps_taken = 0
        self.wall_time = 0.0
        self.max_displacement = 0.0
        self.energy_scale = 0.0
        self._initial_energy = 0.0   # [J] the initial state's own kinetic + strain energy
        self._flips = 0              # consecutive checks with velocities reversing every step
        self.dt_min = self.dt_max = self.dt   # [s] the smallest and largest full step taken
        self.dt_initial = self.dt
        self._next_frame = 0.0
        self.stopped_by_callback = False

    def loop_counters(self) -> dict:
        """The loop's :data:`LOOP_COUNTERS` (references: pickle or copy them to keep them)."""
        return {k: getattr(self, k) for k in self.LOOP_COUNTERS}

    @property
    def dt_set_by(self) -> str:
        """What sets the stable step now: ``"element N"``, ``"the elements' Gershgorin bound at node
        N"`` or ``"component 'NAME'"``."""
        return self._source_text()

    def _source_text(self, src: str | None = None, idx: int | None = None) -> str:
        """What sets the stable step (the loop's, or ``src`` and ``idx`` as the bound gave them)."""
        src, idx = (self.dt_source, self.dt_index) if src is None else (src, idx)
        if src == "element":
            return f"element {idx}"
        if src == "gershgorin":
            return f"the elements' Gershgorin bound at node {idx}"
        if src == "implicit":
            return "the implicit integrator (no stability limit)"
        if src == "none":
            return "nothing (no deformable cell)"
        return f"component {src!r}"

    # -------------------------------------------------------------- energies
    def step_energies(self) -> dict:
        """The integrator's energies of the run's last step ({} before the first step)."""
        entry = self.state.memory.integrator
        return entry.energies if entry is not None else {}

    def energies(self) -> dict:
        """Energies [J] at the last completed step's start time (the integrator's step energies)."""
        e = dict(self.step_energies())
        if not e:
            st = self.state
            e = {"time": st.t, "kinetic": self.integrator.kinetic_energy(st), "strain": 0.0,
                 "dissipated": st.dissipated, "work_external": st.work_external}
        return e

    def _record(self, state, energies: dict, previous=None) -> None:
        """Record a frame at ``state``. The integrator's energies may refer to the start of the last
        step (central difference: t(n), since KE(n) needs v(n+1/2)); the potential energies are then
        taken at ``previous`` (the state at t(n)) so that the balance adds terms of one instant."""
        m = self.model
        series = {}
        for k, val in energies.items():
            if k != "time":
                series[f"energy_{k}"] = float(val)
        pot_state = state
        if previous is not None and "time" in energies and abs(energies["time"] - previous.t) < abs(energies["time"] - state.t):
            pot_state = previous
        series["energy_time"] = float(energies.get("time", state.t))
        pot = m.potential_energy(pot_state)
        for k, val in pot.items():
            series[f"energy_{k}"] = val
        series["energy_total"] = (series.get("energy_kinetic", 0.0) + series.get("energy_strain", 0.0)
                                  + sum(pot.values()) + series.get("energy_dissipated", 0.0)
                                  - series.get("energy_work_external", 0.0))
        for c in list(m.components) + ([m.controller] if m.controller is not None else []):
            for k, val in c.history(state.memory).items():
                series[k] = val
        if m.controller is not None:
            series["muscle_force"] = np.asarray(m.controller.muscle_forces(self.control), float)
        self.history["time"].append(state.t)
        for k, val in series.items():
            self.history.setdefault(k, []).append(val)
        if self.keep_positions:
            self.history.setdefault("positions", []).append(state.x.copy())
        if self.writer is not None:
            self.writer.write_frame(state.t, state.x, series)

    # ------------------------------------------------------------------ loop
    def run(self, progress=None) -> "Simulation":
        """Run to ``duration``. ``progress(t, duration, steps, wall)`` is called about 10 times a second.

        Raises SimulationError (status unstable / inverted / error) with step, time and element;
        everything recorded before stays in ``history`` (and in the writer's files).
        """
        m, integ = self.model, self.integrator
        s0 = self.state
        s1 = s0.copy()
        t_end = self.duration
        eps = 1e-12 * max(t_end, 1.0)
        if not self.resumed:
            self._record(s0, self.energies())
            self._next_frame = self.output_every
        wall0 = _time.perf_counter()
        last_prog = wall0
        controller = m.controller
        after = list(m.components)
        X = np.ascontiguousarray(m.X, dtype=np.float64)
        try:
            while s0.t < t_end - eps:
                if controller is not None:
                    controller.update(m, s0, self.control)
                    # activation stiffening can raise a cell's stiffness 17-fold within a few
                    # steps: re-estimate the stable step at once when any cell stiffened by > 5 %
                    # since the last estimate (a cheap max over cells each step)
                    sc, se = self.control.element_scale, self._scale_estimated
                    if self.reestimate_every and (_max_ratio(sc, se) if sc.shape == se.shape else np.max(sc / se)) > 1.05:
                        self._reestimate()
                dt = min(self.dt, t_end - s0.t)
                integ.step(m, s0, s1, self.control, dt)
                for c in after:
                    c.after_step(m, s1)
                if controller is not None:
                    controller.after_step(m, s1)
                self.steps_taken += 1
                n = s1.step
                if self.check_every and n % self.check_every == 0:
                    self._check(s1, integ, previous=s0)
                s0, s1 = s1, s0
                self.state = s0
                recorded = s0.t >= self._next_frame - eps or s0.t >= t_end - eps
                if recorded:
                    far = float(_max_distance(np.ascontiguousarray(s0.x, dtype=np.float64), X))
                    self.max_displacement = max(self.max_displacement, far)
                    self._record(s0, self.energies(), previous=s1)
                    while self._next_frame <= s0.t + eps:
                        self._next_frame += self.output_every
                for cb in self.callbacks:
                    if cb(self, s0) is False:
                        self.stopped_by_callback = True
                        return self
                if self.reestimate_every and n % self.reestimate_every == 0:
                    self._reestimate()
                if progress is not None:
                    now = _time.perf_counter()
                    if now - last_prog > 0.1:
                        progress(s0.t, t_end, self.steps_taken, now - wall0)
                        last_prog = now
                # the end of the step: the loop's state is complete (checkpoints are taken here)
                self.stopping = self.stop is not None and self.stop.is_set() and s0.t < t_end - eps
                for hook in self.step_end:
                    hook(self, s0)
                if self.stopping:  # the history ends where the run stopped (frames after the checkpoint's)
                    if not recorded:
                        self._record(s0, self.energies(), previous=s1)
                    self.stopped = True
                    break
        finally:
            self.state = s0
            self.wall_time += _time.perf_counter() - wall0
        if progress is not None:
            progress(s0.t, t_end, self.steps_taken, self.wall_time)
        return self

    def _reestimate(self) -> None:
        self._scale_estimated = self.control.element_scale.copy()
        lim, src, idx = self.integrator.stable_dt(self.control, self.state)
        if not (lim > 1e-4 * self.dt_initial):
            # NaN, 0 or a collapse by 4 orders of magnitude: a stiffness blew up (e.g. a reflex
            # loop gone unstable drives exp(c A) up); continuing would only crawl
            st = self.state
            raise SimulationError(
                f"at step {st.step}, t = {st.t:.6g} s the stable step became {lim:.3g} s (set by "
                f"{self._source_text(src, idx)}): the model's stiffness diverged",
                status="unstable", step=st.step, time=st.t, element=idx if src == "element" else None)
        self.dt_limit, self.dt_source, self.dt_index = lim, src, idx
        if self.auto_dt:
            new = self.safety * lim
            # steps live on a geometric grid dt0 x 0.9^k: a change of step refactorises the damping
            # operator (~40 ms for the tongue), so small drifts of the limit must not change it.
            # Shrink at once to the grid value below the new limit; grow back only by >= 2 grid steps.
            k = int(np.ceil(np.log(new / self.dt_initial) / np.log(0.9) - 1e-9))
            grid = self.dt_initial * 0.9 ** k
            if grid < self.dt or grid >= self.dt / 0.81:
                self.dt = grid
                self.dt_min = min(self.dt_min, grid)
                self.dt_max = max(self.dt_max, grid)
        elif self.dt > lim and not self.allow_unstable and src != "implicit":
            st = self.state
            raise SimulationError(
                f"at step {st.step}, t = {st.t:.6g} s the stability limit fell to {lim:.4g} s "
                f"(set by {self._source_text()}, e.g. by muscle stiffening{self._strain_note()}) below the fixed dt = "
                f"{self.dt:.4g} s; "
                "use dt = \"auto\"", status="unstable", step=st.step, time=st.t, element=idx if src == "element" else None)

    def _strain_note(self) -> str:
        """The words ', or by the strain' when the step limit follows the state
        (``stable_step = "gershgorin_current"``), else nothing."""
        ss = getattr(self.integrator, "stable_step", None)
        return ", or by the strain" if getattr(ss, "bound", None) == "gershgorin_current" else ""

    def _check(self, s, integ, previous=None) -> None:
        m = self.model
        J, e = m.min_jacobian(s.x)
        if not J > 0:
            raise SimulationError(
                f"inverted element {e} (J = {J:.3g}) at step {s.step}, t = {s.t:.6g} s; reduce dt or the load, "
                f"or use a softer setting", status="inverted", step=s.step, time=s.t, element=e)
        en = self.step_energies()
        if en:
            # energy balance: KE + W + V + D - W_ext = 0 for a stable run, so the kinetic energy can
            # never exceed what the loads supplied, |V| + |W_ext| (W, D >= 0). A central-difference
            # instability grows it exponentially past that bound.
            supplied = abs(sum(c.potential_energy(m, s) for c in m.components)) + abs(en["work_external"])
            for p in m.prescribed:  # imposed motion: its kinetic energy is supplied, not grown
                supplied += 0.5 * float(m.mass[p.nodes].sum()) * float(np.dot(p.velocity(s.t), p.velocity(s.t)))
            # en["kinetic"] is v(n-1/2).M v(n+1/2): for the sign-alternating mode of a central-difference
            # instability it is negative, so the half-step 1/2 v.M v (>= 0) is used as well
            half = integ.kinetic_energy(s)
            ke = max(en["kinetic"], half)
            if s.step <= 2:  # the initial state's own energy (initial velocity or deformation)
                self._initial_energy = max(self._initial_energy, ke + en["strain"])
            self.energy_scale = max(self.energy_scale, supplied + self._initial_energy)
            if ke > 2.0 * self.energy_scale + 1e-9 and s.step > 2:
                raise SimulationError(
                    f"energy growth at step {s.step}, t = {s.t:.6g} s: kinetic energy {ke:.3g} J exceeds twice the "
                    f"energy the loads supplied ({self.energy_scale:.3g} J); dt = {self.dt:.3g} s is unstable for this model",
                    status="unstable", step=s.step, time=s.t)
            # a saturated (nonlinear) step instability does not grow but leaves the velocities
            # flipping sign every step: v(n-1/2).M v(n+1/2) < 0 for many checks in a row. A physical
            # oscillation is at a turning point (where that product is briefly negative) for one step.
            if en["kinetic"] < -0.1 * half and half > 1e-9 * max(self.energy_scale, 1e-12):
                self._flips += 1
                if self._flips >= 8:
                    carriers = None if previous is None else find_carriers(m, previous.v, s.v)
                    at = (f"at dt = {self.dt:.3g} s" if carriers is not None and carriers.contact_chatter
                          else f"dt = {self.dt:.3g} s is unstable for this model")
                    raise SimulationError(
                        f"step-to-step velocity reversal at step {s.step}, t = {s.t:.6g} s: the velocities have "
                        f"flipped sign every step for {self._flips} checks in a row (a period-2 numerical "
                        f"oscillation); {at}" + ("" if carriers is None else carriers.clause()), status="unstable",
                        step=s.step, time=s.t)
            else:
                self._flips = 0
