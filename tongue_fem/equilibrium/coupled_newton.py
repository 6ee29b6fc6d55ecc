"""Newton-Raphson on the steady-state residual with the exact (coupled) Jacobian.

Every direction is a Newton direction with the Jacobian at the iterate assembled (sparse part and
the rank-one activation terms; the element tangents those of the last direction where no node
coordinate has moved by more than ``tangent_reuse_strain`` of the shortest element since) and
either factorised there (a sparse Cholesky of the sparse part's symmetric part, or SuperLU;
+ Woodbury: :mod:`.coupled_solver`) or, when a factorisation of
a nearby state is kept (``reuse``), preconditioned with it; either way solved by GMRES
(:mod:`.krylov`) to a relative accuracy that follows the residual (1e-2 |R|/scale, within [1e-11,
1e-3]); GMRES failing within ``krylov_iterations``, or its last solve taking more than
``refactor_after`` iterations, refactorises.
A factorisation costs as much as ~70 preconditioned GMRES iterations on the ICP tongue (~33 ms, its
Woodbury columns included, against ~0.46 ms; the fibers' k g g^T blocks fill it), so the
convergence stays quadratic at a fraction of full Newton's cost. The step gets a backtracking line
search on |R|_w (Armijo, 1e-4; halving, 10 trials). Converged when |R|_w <= tolerance x
scale, or below the round-off floor, or when the iterate stops moving (largest increment below
``increment_tolerance`` [m]) with |R|_w / scale within 100 x tolerance. Where the force law is
discontinuous (a contact node sliding off an open target's edge loses its force at once) no step
decreases |R|; the full Newton step is then taken anyway (``max_jumps`` times per solve, each at
most ``jump_length``) and Newton goes on from the other side. Every iteration is logged.
The library prints nothing: the log is returned (and put in the error of a failed solve).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .coupled_solver import CoupledSolver
from .krylov import gmres


@dataclass(frozen=True)
class EquilibriumSettings:
    """How an equilibrium is solved.

    tolerance : relative residual |R|_w / scale of convergence [-]
    increment_tolerance : [m], the stall criterion (with |R|/scale <= 100 x tolerance)
    max_iterations : Newton iterations per solve
    reuse : keep a factorisation as the preconditioner of GMRES on the exact Jacobian (across
        iterations, continuation increments, contact rounds and warm-started solves), refactorising
        when GMRES needs more than ``krylov_iterations``; False: factorise at every iteration
    refactor_after : refactorise at the next direction when the last GMRES solve with the kept
        factorisation took more than this many iterations (0: only when GMRES fails): the count
        grows as the iterate moves away from the factorised state, and a new factorisation brings
        it back to one or two (the 16 paper scenes on both tongues: 46 -> 96 factorisations,
        6,161 -> 2,885 GMRES iterations, 12 to 24 % less CPU time; scripts/compare_static.py)
    coupled : use the exact activation coupling (Woodbury); False: a fixed point on the
        activation (the coupling left out of the Jacobian, linear convergence)
    continuation_steps : load increments of a start from rest (gravity and commands together);
        later solves try the whole change at once
    max_cuts : halvings of a continuation step before giving up
    contact_rounds : augmented-Lagrangian rounds (multiplier updates between Newton solves) per
        continuation increment; 0: the start state's multipliers are held (a smooth problem in
        the commands: what the inverse solve's inner iterations use)
    contact_band : a round is needed while a pressing node's gap is outside +-contact_band x its
        pair's FTOLN (:mod:`.contact_rounds`)
    max_jumps : full Newton steps a solve may take although |R| does not decrease (the force law
        jumps where a contact node leaves an open target's footprint: no step decreases |R| across
        it); jump_length [m] bounds such a step
    tangent_reuse_strain : a direction takes the element tangents of the solve's last direction
        when no node coordinate has moved by more than this x the shortest element since and the element
        scales are the same (0: never). 1e-4 changes the tangents by ~1e-4 relative, below the
        forcing term where it applies: a contact round's first iteration (the last solve ended
        ~1e-8-1e-7 m away) and a solve's last (the built-in fig3_supine: 129 -> 96 element
        tangents, the same iterations, the answer within 2e-14 of the sag)
    """

    tolerance: float = 1e-9
    increment_tolerance: float = 1e-10
    max_iterations: int = 40
    reuse: bool = True
    krylov_iterations: int = 25
    refactor_after: int = 8
    coupled: bool = True
    continuation_steps: int = 4
    max_cuts: int = 8
    contact_rounds: int = 60
    contact_band: float = 1.0
    max_jumps: int = 3
    jump_length: float = 1e-3
    tangent_reuse_strain: float = 1e-4


@dataclass
class SolveLog:
    """The record of one equilibrium solve: text lines and counters."""

    lines: list = field(default_factory=list)
    iterations: int = 0
    factorizations: int = 0
    evaluations: int = 0
    krylov: int = 0

    def add(self, line: str) -> None:
        self.lines.append(line)

    def text(self, last: int | None = 60) -> str:
        lines = self.lines if last is None or len(self.lines) <= last else ["  ..."] + self.lines[-last:]
        return "\n".join(lines)


class Linearisation:
    """A factorised Jacobian kept between Newton iterations and solves: ``solver`` (CoupledSolver),
    ``k`` (how many coupled muscles it holds), ``last_krylov`` (the iterations of the last GMRES
    solve it preconditioned; 0 when new)."""

    last_krylov = 0  # (the default of one pickled before it counted them)

    def __init__(self, solver, k: int):
        self.solver, self.k = solver, k
        self.last_krylov = 0


def exact_direction(problem, state, ev, settings: EquilibriumSettings, lin: Linearisation | None,
                    log: SolveLog, rtol: float, transpose: bool = False, rhs=None):
    """Solve J dq = -R (or J^T psi = rhs with ``transpose``) with the exact Jacobian J at ``state``.

    With a kept factorisation ``lin`` (``settings.reuse``) it preconditions GMRES on the exact J
    (:mod:`.krylov`) to the relative residual ``rtol``; without one, when its last GMRES solve took
    more than ``settings.refactor_after`` iterations, or when GMRES does not converge in
    ``settings.krylov_iterations``, J is factorised at ``state``. A direction (not a transposed
    solve) with the new factorisation is GMRES preconditioned by it too (one or two iterations:
    it is S + U W^T, S the symmetric part of J's sparse part), which spares the refined Woodbury
    columns of the exact solve; the exact solve where that GMRES does not converge. Returns
    (solution, the Linearisation now kept, whether it was factorised here).
    """
    reuse = 0.0 if transpose or rhs is not None else settings.tangent_reuse_strain  # never an adjoint's
    Kq, U, W = problem.jacobian_parts(state, ev, settings.coupled, reuse)
    b = -ev.R if rhs is None else np.asarray(rhs, float)
    if transpose:
        KqT = Kq.T.tocsr()
        apply_J = lambda v: KqT @ v + W @ (U.T @ v)  # noqa: E731
    else:
        apply_J = lambda v: Kq @ v + U @ (W.T @ v)  # noqa: E731
    stale = lin is not None and 0 < settings.refactor_after < lin.last_krylov
    if lin is not None and settings.reuse and not stale:
        M = lin.solver.precondition_transpose if transpose else lin.solver.precondition
        x, ok, nk, rel = gmres(apply_J, b, M, rtol, settings.krylov_iterations)
        log.krylov += nk
        lin.last_krylov = nk
        if ok and np.all(np.isfinite(x)):
            return x, lin, False
    lin = Linearisation(CoupledSolver(Kq, U, W, problem.dofs.groups), U.shape[1])
    log.factorizations += 1
    if not transpose:
        x, ok, nk, rel = gmres(apply_J, b, lin.solver.precondition, rtol, settings.krylov_iterations)
        log.krylov += nk
        if ok and np.all(np.isfinite(x)):
            return x, lin, True
    x = lin.solver.solve_transpose(b) if transpose else lin.solver.solve(b)
    return x, lin, True


def newton(problem, state, commands, settings: EquilibriumSettings, log: SolveLog, label: str,
           g0=None, mu: float = 1.0, lin: Linearisation | None = None):
    """Solve R(state) = 0 in place on ``state``; returns (converged, last evaluation at the iterate,
    the Linearisation kept).

    Every direction is an exact Newton direction (module docstring): factorised at the iterate, or
    GMRES on the exact Jacobian preconditioned by ``lin`` (a factorisation of a nearby state: an
    earlier iterate, increment or solve). Failures (no convergence, no decrease, non-finite)
    return converged False with the state at the last accepted iterate; the log says why.
    """
    d = problem.dofs
    w_inc = d.increment_weights
    ev = problem.evaluate(state, commands, g0, mu)
    log.evaluations += 1
    log.add(f"{label}: iter  0 |R| = {ev.norm:.3e} N, |R|/scale = {ev.rel:.3e}")
    if not np.isfinite(ev.norm):
        log.add(f"{label}: non-finite residual at the start")
        return False, ev, lin
    tol = settings.tolerance
    jumps = 0
    for it in range(1, settings.max_iterations + 1):
        if ev.rel <= tol or ev.norm <= problem.force_floor:
            return True, ev, lin
        # forcing term: the linear solve's relative accuracy follows the residual (superlinear)
        rtol = float(np.clip(1e-2 * ev.rel, 1e-11, 1e-3))
        k0 = log.krylov
        dq, lin, fresh = exact_direction(problem, state, ev, settings, lin, log, rtol)
        how = "factorised" if fresh else f"{log.krylov - k0} GMRES"
        if not np.all(np.isfinite(dq)):
            log.add(f"{label}: the linear solve gave non-finite values")
            return False, ev, lin
        x_save, rig_save = state.x.copy(), [rs.copy() for rs in state.rigid]
        alpha, accepted, new = 1.0, False, None
        for _ls in range(10):
            d.increment(state, alpha * dq)
            new = problem.evaluate(state, commands, g0, mu)
            log.evaluations += 1
            if np.isfinite(new.norm) and new.norm <= (1.0 - 1e-4 * alpha) * ev.norm:
                accepted = True
                break
            state.x[:] = x_save
            state.rigid = [rs.copy() for rs in rig_save]
            alpha *= 0.5
        log.iterations += 1
        inc = float(np.max(np.abs(w_inc * alpha * dq))) if len(dq) else 0.0
        if not accepted:
            ev = problem.evaluate(state, commands, g0, mu)  # back at the iterate (the caller reads it)
            log.evaluations += 1
            if ev.rel <= 100 * tol and inc <= settings.increment_tolerance * 1e3:
                log.add(f"{label}: iter {it:2d} no decrease at the round-off level: accepted")
                return True, ev, lin
            full = float(np.max(np.abs(w_inc * dq))) if len(dq) else 0.0
            if jumps < settings.max_jumps and full <= settings.jump_length and np.isfinite(full):
                # the force law is discontinuous (a contact node leaving an open target's footprint
                # or passing max_depth): no decrease exists across the jump, so take the full step
                # once and let Newton find the equilibrium on the other side
                jumps += 1
                d.increment(state, dq)
                ev = problem.evaluate(state, commands, g0, mu)
                log.evaluations += 1
                log.add(f"{label}: iter {it:2d} no decrease of |R| along the Newton step: full step taken "
                        f"across a discontinuity ({jumps}/{settings.max_jumps}), |R| = {ev.norm:.3e} N, "
                        f"max increment {full:.2e} m")
                continue
            log.add(f"{label}: iter {it:2d} the line search found no decrease of |R| (coupled muscles {lin.k})")
            return False, ev, lin
        ratio = new.norm / ev.norm if ev.norm > 0 else 0.0
        ev = new
        log.add(f"{label}: iter {it:2d} |R| = {ev.norm:.3e} N, |R|/scale = {ev.rel:.3e}, step {alpha:.3g}, "
                f"max increment {inc:.2e} m, coupled muscles {lin.k}, {how}")
        if ev.rel > tol and inc <= settings.increment_tolerance and ev.rel <= 100 * tol and ratio > 0.5:
            log.add(f"{label}: stalled below the increment tolerance: accepted")
            return True, ev, lin
    if ev.rel <= tol or ev.norm <= problem.force_floor:
        return True, ev, lin
    log.add(f"{label}: no convergence in {settings.max_iterations} iterations")
    return False, ev, lin
