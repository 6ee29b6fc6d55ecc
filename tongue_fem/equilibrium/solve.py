"""``solve_equilibrium``: the steady state of a model under constant commands.

The equilibrium of gravity, the hyoid (a rigid body on springs), the springs, the contact and the
lambda model at steady state (delayed length = current length, rate 0; DESIGN.md section 7),
with the activation stiffening following the forces it produces.

How it is solved:

1. continuation from the start state (rest by default): the residual homotopy
   R(x; p(mu)) - (1 - mu) R(x_0; p_0) = 0, p(mu) = p_0 + mu (p - p_0), mu from 0 to 1. From rest
   (p_0 = 1: reflex only) this raises gravity and shifts the commands together; from an earlier
   equilibrium (``start_commands`` = its commands) it shifts the commands alone. A start from rest
   takes ``continuation_steps`` increments, a warm start tries the whole change at once; a failed
   increment is halved (up to ``max_cuts`` times), an easy one doubles the next;
2. Newton with the exact coupled Jacobian at each increment (:mod:`.coupled_newton`);
3. contact at every increment: augmented-Lagrangian rounds, lambda <- p for every pressing node
   outside the band |gap| <= FTOLN of its pair (penetrating more than FTOLN, or held off the target
   by more than FTOLN by an earlier multiplier: :mod:`.contact_rounds`), each followed by a Newton
   solve, until no node is (``contact_rounds`` at most). Rounds at every increment, not only at the
   full load, keep the penetrations near FTOLN along the path, as the dynamic runs' updates do: a
   pure penalty (FKN 0.1 is soft next to the tissue) would let a falling tongue sink past the
   targets' ``max_depth``, where the contact force switches off.

A solve that cannot converge raises :class:`~tongue_fem.errors.SimulationError` with the iteration
log (or returns the result with ``converged = False`` and the best state reached).
"""
from __future__ import annotations

import copy
import time as _time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..anatomy.muscle_names import per_muscle
from ..errors import SimulationError
from ..run_memory import RunMemory
from ..state import Control, State
from .contact_rounds import update_multipliers
from .coupled_newton import EquilibriumSettings, Linearisation, SolveLog, newton
from .problem import EquilibriumProblem, SteadyEvaluation


@dataclass
class EquilibriumResult:
    """What :func:`solve_equilibrium` returns.

    state : State at equilibrium (x (n_nodes, 3) [m], rigid poses; v = a = 0), with its own run
        memory (the contact multipliers it converged with)
    control : Control of the steady state (fiber tensions [N], activations, element_scale)
    commands : (n_muscles,) the commands solved for (lambda fractions or excitations)
    muscle_forces : (n_muscles,) [N], sum of each bundle's fiber tensions
    activation : (n_muscles,) normalised activations a_m
    converged : bool; message : str (why not, when not)
    log : SolveLog (iteration lines, counters)
    residual_rel : |R|_w / scale at the returned state
    contact_rounds : augmented-Lagrangian rounds taken
    max_penetration_m : {pair: largest penetration [m]} at the returned state
    wall_s : float [s]
    problem : the EquilibriumProblem (derivatives for adjoints); evaluation : its SteadyEvaluation
        at the returned state
    kept : the factorisation Newton kept last (a Linearisation of a state near the returned
        one): pass it as ``linearisation`` to a nearby solve
    """

    state: State
    control: Control
    commands: np.ndarray
    muscle_forces: np.ndarray
    activation: np.ndarray
    converged: bool
    message: str
    log: SolveLog
    residual_rel: float
    contact_rounds: int
    max_penetration_m: dict
    wall_s: float
    problem: EquilibriumProblem
    evaluation: SteadyEvaluation
    kept: object = None
    _linearised: tuple | None = None

    def jacobian(self):
        """(CoupledSolver, K_q, U, W) of the exact Jacobian at the returned state (made once)."""
        if self._linearised is None:
            self._linearised = self.problem.linearise(self.state, self.evaluation, True)
        return self._linearised

    def linearisation(self):
        """The exact Jacobian at the returned state as a Linearisation (factorised here)."""
        solver, _, U, _ = self.jacobian()
        return Linearisation(solver, U.shape[1])

    def solve_adjoint(self, rhs: np.ndarray, settings: EquilibriumSettings | None = None,
                      rtol: float = 1e-9) -> np.ndarray:
        """psi (n_gen,) with J^T psi = rhs, J the exact Jacobian at the returned state: GMRES
        preconditioned by the kept factorisation, or a factorisation made here (then kept)."""
        from .coupled_newton import exact_direction

        settings = settings or EquilibriumSettings()
        psi, self.kept, _ = exact_direction(self.problem, self.state, self.evaluation, settings, self.kept,
                                            self.log, rtol, transpose=True, rhs=rhs)
        return psi


def resolve_commands(problem: EquilibriumProblem, commands, time: float) -> np.ndarray:
    """Per-muscle commands (n_muscles,) from None (the controller's at ``time``), a {bundle or group:
    value} mapping (others at rest: lambda 1, excitation 0) or a sequence of n_muscles values."""
    n = problem.n_muscles
    if commands is None:
        return problem.commands_at(time)
    if isinstance(commands, Mapping):
        vals = per_muscle(problem.model.muscles, dict(commands), list(problem.rest_commands()))
        return np.asarray(vals, float)
    c = np.asarray(commands, float).reshape(-1)
    if c.size != n:
        raise ValueError(f"{c.size} commands for {n} muscles")
    return c.copy()


def _penetrations(model, state) -> dict:
    ct = model.component("contact")
    if ct is None:
        return {}
    out = {}
    for pair in ct.pairs:
        q = pair.target.query(state.x[pair.nodes])
        act = q.status == 1
        out[pair.name] = float(max(0.0, np.max(-q.gap[act]))) if act.any() else 0.0
    return out


def _working_memory(model, memory) -> RunMemory:
    """A run memory for the solve: copies of the components' entries (contact multipliers), the
    controller's and integrator's entries shared (the solve does not touch them)."""
    if memory is None:
        return model.new_memory()
    return RunMemory(copy.deepcopy(memory.components), memory.controller, memory.integrator)


def _at_rest(model, state) -> bool:
    return bool(np.array_equal(state.x, model.X))


def solve_equilibrium(model, state: State | None = None, commands=None, *, time: float | None = None,
                      start_commands=None, settings: EquilibriumSettings | None = None,
                      problem: EquilibriumProblem | None = None, raise_on_fail: bool = True,
                      linearisation=None) -> EquilibriumResult:
    """The steady-state equilibrium of ``model`` (module docstring).

    Parameters
    ----------
    model : Model (a scene's ``build_model(...).model``)
    state : start State (warm start; default ``model.initial_state()``, the rest state at X); not
        changed: the solve works on a copy with copies of its run memory's component entries
        (the contact multipliers); the result's state has them
    commands : None (the controller's commands at ``time``), {bundle or group name: value} (the
        others at rest) or (n_muscles,) values: lambda fractions of the muscles' longest rest
        lengths (LambdaController) or excitations (ActivationController)
    time : [s] for the commands and prescribed motion (default: their final values)
    start_commands : the commands ``state`` is an equilibrium of (default: rest commands when the
        state is at X, else ``commands``): the start of the command continuation
    settings : EquilibriumSettings
    problem : an EquilibriumProblem of ``model`` to reuse (it keeps nothing between solves)
    raise_on_fail : raise SimulationError (with the log) when it cannot converge; else return
        the result with ``converged`` False
    linearisation : a factorised Jacobian of a nearby state to start Newton with (an earlier
        result's ``linearisation()``; reused while it contracts, see ``EquilibriumSettings.reuse``)

    Returns
    -------
    EquilibriumResult
    """
    wall0 = _time.perf_counter()
    settings = settings or EquilibriumSettings()
    problem = problem or EquilibriumProblem(model)
    problem.begin_solve()
    t = np.inf if time is None else float(time)
    target = resolve_commands(problem, commands, t)
    s = (state if state is not None else model.initial_state()).copy()
    s.memory = _working_memory(model, s.memory)
    if start_commands is not None:
        c0 = resolve_commands(problem, start_commands, t)
    else:
        c0 = problem.rest_commands() if _at_rest(model, s) else target
    for p in model.prescribed:
        s.x[p.nodes] = model.X[p.nodes] + p.u(t)
    log = SolveLog()
    g0 = problem.evaluate(s, c0).R
    log.evaluations += 1
    contact = model.component("contact")
    counts = {"rounds": 0}
    kept = {"lin": linearisation}

    def increment(mu, c_mu, label):
        """Newton at load mu, then contact rounds until no node penetrates beyond FTOLN:
        (ok, evaluation, why)."""
        ok, ev, kept["lin"] = newton(problem, s, c_mu, settings, log, label, g0, mu, kept["lin"])
        if not ok:
            return False, ev, "Newton failed"
        if contact is None or settings.contact_rounds <= 0:  # no contact, or multipliers held
            return True, ev, ""
        for rnd in range(1, settings.contact_rounds + 1):
            updated = update_multipliers(model, s, settings.contact_band)
            if updated == 0:
                return True, ev, ""
            counts["rounds"] += 1
            pen = _penetrations(model, s)
            log.add(f"{label}: contact round {rnd}: {updated} multiplier(s) updated; penetration "
                    + ", ".join(f"{k} {1e3 * v:.3f} mm" for k, v in pen.items()))
            ok, ev, kept["lin"] = newton(problem, s, c_mu, settings, log, f"{label}, contact round {rnd}", g0, mu,
                                         kept["lin"])
            if not ok:
                return False, ev, f"Newton failed after the contact multiplier update of round {rnd}"
        return False, ev, (f"the contact multipliers did not converge in {settings.contact_rounds} rounds "
                           f"(some node still penetrates more than its FTOLN)")

    n0 = settings.continuation_steps if _at_rest(model, s) else 1
    mu_done, step, cuts = 0.0, 1.0 / max(n0, 1), 0
    ev = None
    failure = ""
    mem_save = _working_memory(model, s.memory)
    while mu_done < 1.0:
        mu = min(1.0, mu_done + step)
        x_save, rig_save = s.x.copy(), [rs.copy() for rs in s.rigid]
        c_mu = c0 + mu * (target - c0)
        n_it = log.iterations
        ok, ev, why = increment(mu, c_mu, f"load {mu:.4g}")
        if ok:
            J, e = model.min_jacobian(s.x)
            if not J > 0:
                ok, why = False, f"inverted element {e} (J = {J:.3g})"
                log.add(f"load {mu:.4g}: inverted element {e} (J = {J:.3g}) at the solution: rejected")
        if ok:
            mu_done = mu
            mem_save = _working_memory(model, s.memory)
            if log.iterations - n_it <= 4:
                step = min(1.0, 2.0 * step)
            continue
        s.x[:] = x_save
        s.rigid = rig_save
        s.memory = _working_memory(model, mem_save)
        cuts += 1
        if cuts > settings.max_cuts:
            failure = (f"the load continuation failed after {settings.max_cuts} step cuts (reached load "
                       f"{mu_done:.4g}; last: {why})")
            break
        step = 0.5 * (mu - mu_done)
        log.add(f"cut ({why}): next load step {step:.4g}")
    rounds = counts["rounds"]
    if ev is None:
        ev = problem.evaluate(s, target)
    if not failure:
        ev = problem.evaluate(s, target)
        log.evaluations += 1
        if not (ev.rel <= 100 * settings.tolerance or ev.norm <= problem.force_floor):
            failure = f"the final residual |R|/scale = {ev.rel:.3g} is above the tolerance"
    s.v = np.zeros_like(s.x)
    s.a = np.zeros_like(s.x)
    for rs in s.rigid:
        rs.velocity = np.zeros(3)
        rs.omega = np.zeros(3)
    if np.isfinite(t):
        s.t = t
    res = EquilibriumResult(s, ev.control, target, ev.forces.copy(), ev.activation.copy(), not failure, failure,
                            log, ev.rel, rounds, _penetrations(model, s), _time.perf_counter() - wall0, problem, ev,
                            kept["lin"])
    if failure and raise_on_fail:
        raise SimulationError(f"equilibrium: {failure}.\n{log.text()}", status="unstable",
                              time=None if not np.isfinite(t) else t)
    return res
