"""Newton-Raphson on the generalised coordinates: line search, factorisation reuse, iteration log.

:func:`solve` drives a *problem* (any object with ``residual(s) -> Evaluation`` and
``jacobian(s, nodal) -> (n_gen, n_gen) CSC``) on the iterate ``s`` (a State, changed in place
through the problem's DofMap: ``dofs.increment``). Everything a solve keeps between calls lives in
a :class:`NewtonMemory` (the run's integrator entry): the factorisation with the Jacobian
coefficients it was made for, the statistics and the last iteration log.

Convergence when ||r|| <= tolerance x scale (scale: the norm of the individual force terms,
torques divided by the region's radius of gyration) or below the round-off floor (1e-10 of the
model's weight); a stall with a tiny increment near the tolerance counts as converged too (see
:func:`solve`). Each iteration uses a backtracking line search on the residual when the
factorisation is fresh; a stale (reused) factorisation that fails to reduce the residual is
refreshed instead. Modified Newton (``mode = "modified"``) keeps the factorisation (sparse
Cholesky of the symmetric (part of the) Jacobian, else SuperLU: :func:`_factorise`) across
iterations and steps while the residual contracts by at least ``contraction`` per iteration;
``"full"`` refactorises at every iteration.
"""
from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field

import numpy as np

from ..errors import SimulationError
from .factorisation import HAVE_CHOLESKY, Factorisation, symmetrised


@dataclass(frozen=True)
class NewtonSettings:
    """tolerance on |r| / scale; increment_tolerance [m] (the stall criterion); max_iterations;
    mode "modified" | "full"; contraction (modified Newton refactorises above this residual
    ratio); force_floor [N] (round-off floor of |r|); length [m] (model size, for tiny increments)."""

    tolerance: float = 1e-6
    increment_tolerance: float = 1e-8
    max_iterations: int = 25
    mode: str = "modified"
    contraction: float = 0.5
    force_floor: float = 0.0
    length: float = 1.0


@dataclass
class Evaluation:
    """One residual evaluation: R (n_gen,) generalised residual [N, N m], scale [N], nodal (n, 3)
    nodal residual [N] (for the rigid regions' geometric stiffness), data: what the problem
    wants back from its last evaluation (forces, rates)."""

    R: np.ndarray
    scale: float
    nodal: np.ndarray
    data: object = None


class NewtonLog:
    """Iteration record of one Newton solve: relative residuals, line-search factors, refactorisations."""

    def __init__(self, label: str):
        self.label = label
        self.inc = []      # largest nodal increment [m] of each accepted iteration
        self.rel = []      # relative residual ||r|| / ||scale|| at each iterate (first = predictor)
        self.abs = []      # ||r|| [N]
        self.alpha = []    # accepted line-search factor per iteration
        self.fresh = []    # True when the iteration used a factorisation made at its own iterate
        self.converged = False

    def text(self) -> str:
        lines = [f"  iter {k:2d}: |r| = {a:.3e} N, |r|/|f| = {r:.3e}" for k, (a, r) in enumerate(zip(self.abs, self.rel))]
        for k, (al, fr) in enumerate(zip(self.alpha, self.fresh)):
            lines[k] += f"  -> step {al:.3g}{' (new tangent)' if fr else ''}"
            if k < len(self.inc):
                lines[k] += f", max increment {self.inc[k]:.2e} m"
        return "\n".join(lines)


def new_stats() -> dict:
    return {"steps": 0, "iterations": 0, "factorizations": 0, "force_evaluations": 0, "line_search_cuts": 0,
            "stale_rejections": 0, "step_cuts": 0, "time_factorize": 0.0, "time_tangent": 0.0}


@dataclass
class NewtonMemory:
    """What Newton keeps between solves of one run: ``factor`` (Factorisation, key = the Jacobian
    coefficients (cm, cc, ck)), ``stats`` (counters and timings), ``log`` (the last solve's
    NewtonLog) and ``residual_history`` (its relative residuals)."""

    factor: Factorisation | None = None
    stats: dict = field(default_factory=new_stats)
    log: NewtonLog | None = None
    residual_history: list = field(default_factory=list)


@dataclass(frozen=True)
class Where:
    """Who solves and where, for the error message: integrator name, step, time [s]."""

    name: str
    step: int | None = None
    time: float | None = None


def fail(log: NewtonLog, why: str, settings: NewtonSettings, memory: NewtonMemory, where: Where,
         raise_on_fail: bool = True) -> NewtonLog:
    """Record a failed solve; raise SimulationError with the iteration log (or return the log)."""
    memory.residual_history = list(log.rel)
    log.converged = False
    if not raise_on_fail:
        return log
    msg = (f"{where.name}: Newton failed ({why}) {log.label}; tolerance {settings.tolerance:g} on |r|/|f|.\n"
           f"{log.text()}\nreduce dt (or raise max_iterations / load_steps, or loosen tolerance)")
    raise SimulationError(msg, status="unstable", step=where.step, time=where.time)


def _factorise(problem, s, key, nodal, memory: NewtonMemory, where: Where, mode: str = "modified") -> None:
    """Factorise the problem's Jacobian at the iterate s, stored in memory.factor with its key.

    A symmetric Jacobian gets the sparse Cholesky (LU when it is not positive definite or the
    wheel is absent, :mod:`~tongue_fem.integrators.factorisation`). A nonsymmetric one (the rigid
    regions' geometric block sum [g]x [r]x of the nodal residual g: ~1e-4 of the rotation block at
    a step's first iterate, ~1e-7 later) is factorised by LU in full Newton; modified Newton, whose
    matrix is an approximation anyway (its convergence is measured on the true residual), uses its
    symmetric part (J + J^T) / 2.
    """
    J = problem.jacobian(s, nodal)
    t1 = _time.perf_counter()
    rot = [rs.rotation for rs in s.rigid]
    if J.shape[0] == 0:
        memory.factor = Factorisation(J, "identity", key=key, rotations=rot)
    else:
        kind = "lu"
        symmetric, S = symmetrised(J)  # one pass: the verdict of is_symmetric and (J + J^T) / 2
        if symmetric:
            kind = "cholesky"
        elif mode == "modified" and HAVE_CHOLESKY:
            J, kind = S, "cholesky"
        try:
            memory.factor = Factorisation(J, kind, dict(permc_spec="MMD_AT_PLUS_A", options=dict(SymmetricMode=True)),
                                          key=key, rotations=rot, groups=problem.dofs.groups)
        except RuntimeError as exc:
            raise SimulationError(
                f"{where.name}: the Newton matrix is singular ({exc}); is a part of the model unconstrained "
                f"(a static solve needs fixed nodes or springs)?", status="error") from exc
    memory.stats["factorizations"] += 1
    memory.stats["time_factorize"] += _time.perf_counter() - t1


def _reusable(memory: NewtonMemory, key, s, settings: NewtonSettings) -> bool:
    f = memory.factor
    if f is None or settings.mode == "full":
        return False
    if not _same_key(f.key, key):
        return False
    return not f.rotated_since(s)


def _same_key(a, b, rtol: float = 1e-12) -> bool:
    """np.allclose(a, b, rtol, atol=0) for two short tuples of floats, in scalars (it runs once a
    step; np.allclose's array machinery cost ~30 us of a ~6 ms preview step)."""
    if a is None or len(a) != len(b):
        return False
    for x, y in zip(a, b):
        x, y = float(x), float(y)
        # NaN: False and inf only equal to itself, as np.allclose
        if x != y and not (math.isfinite(x) and math.isfinite(y) and abs(x - y) <= rtol * abs(y)):
            return False
    return True


def solve(problem, s, key: tuple, settings: NewtonSettings, memory: NewtonMemory, label: str, where: Where,
          raise_on_fail: bool = True) -> tuple[NewtonLog, Evaluation]:
    """Solve problem.residual(s) = 0 in place on the iterate ``s``.

    key = (cm, cc, ck), the Jacobian coefficients of M, C and K (a factorisation is reused only
    for the same key). Returns (log, the last Evaluation made: at the accepted iterate when
    converged); raises SimulationError on failure (or returns the log with converged False when
    raise_on_fail is False).
    """
    dofs = problem.dofs
    w, winc = dofs.weights, dofs.increment_weights

    def norm(R) -> float:
        return float(np.linalg.norm(w * R))

    log = NewtonLog(label)
    memory.log = log
    stats = memory.stats
    tol = settings.tolerance
    last = problem.residual(s)
    R, scale = last.R, last.scale
    rn = norm(R)
    log.abs.append(rn)
    log.rel.append(rn / scale if scale > 0 else (0.0 if rn == 0 else np.inf))
    if not np.isfinite(rn):
        return fail(log, "non-finite residual at the predictor", settings, memory, where, raise_on_fail), last
    fresh_needed = not _reusable(memory, key, s, settings)
    floor = settings.force_floor
    for _it in range(settings.max_iterations):
        rel = log.rel[-1]
        if rel <= tol or log.abs[-1] <= floor:
            log.converged = True
            break
        if fresh_needed or memory.factor is None:
            # the nodal residual of the last evaluation (the rigid regions' geometric stiffness)
            _factorise(problem, s, key, last.nodal, memory, where, settings.mode)
            fresh = True
        else:
            fresh = False
        dq = -memory.factor.solve(R)
        if not np.all(np.isfinite(dq)):
            return fail(log, "the linear solve gave non-finite values", settings, memory, where, raise_on_fail), last
        accepted, alpha, ev_new, rn_new, last = _line_search(problem, s, R, rn, dq, fresh, norm, stats, last)
        stats["iterations"] += 1
        if not accepted:
            if not fresh:
                # the reused factorisation does not reduce the residual: refresh it here
                fresh_needed = True
                stats["stale_rejections"] += 1
                continue
            # round-off floor: residual cannot drop further but is near the tolerance
            last = problem.residual(s)  # evaluate again at the iterate (what the caller reads)
            if rel <= 1e4 * tol and float(np.max(np.abs(winc * dq))) <= 1e-12 * settings.length:
                log.converged = True
                break
            return fail(log, "the line search found no residual decrease", settings, memory, where, raise_on_fail), last
        log.alpha.append(alpha)
        log.fresh.append(fresh)
        ratio = rn_new / rn if rn > 0 else 0.0
        R, rn, scale = ev_new.R, rn_new, ev_new.scale
        log.abs.append(rn)
        log.rel.append(rn / scale if scale > 0 else 0.0)
        fresh_needed = settings.mode == "full" or ratio > settings.contraction
        inc = float(np.max(np.abs(winc * alpha * dq)))
        log.inc.append(inc)
        if not log.rel[-1] <= tol and inc <= 1e-14 * settings.length and log.rel[-1] <= 1e4 * tol:
            log.converged = True
            break
        # dual criterion: the iterate no longer moves (increment below increment_tolerance [m])
        # and the residual is within 100 x tolerance. Stalls of this kind come from contact on
        # faceted targets (the normal turns at triangle edges, a term the tangent omits) and
        # leave |r| at ~1e-6 N, far below any physical force of the model.
        if (not log.rel[-1] <= tol and inc <= settings.increment_tolerance and log.rel[-1] <= 100 * tol
                and ratio > 0.5):  # a stall, not a solve still converging fast
            log.converged = True
            stats["increment_converged"] = stats.get("increment_converged", 0) + 1
            break
    else:
        if log.rel[-1] <= tol:
            log.converged = True
    if not log.converged:
        why = f"no convergence in {settings.max_iterations} iterations"
        return fail(log, why, settings, memory, where, raise_on_fail), last
    memory.residual_history = list(log.rel)
    return log, last


def _line_search(problem, s, R, rn, dq, fresh, norm, stats, last):
    """Step s by alpha dq; returns (accepted, alpha, accepted Evaluation, its |R|, last Evaluation made).

    Accepts alpha when the residual norm drops (Armijo, 1e-4) or when the residual's work along
    the direction, g(alpha) = dq . r(x + alpha dq), has fallen to half of g(0) (Crisfield's line
    search, Non-linear Finite Element Analysis of Solids and Structures, 1991, section 9.3):
    slender parts (the cantilever, the tongue tip) make ||r|| rise on a full step that is
    nevertheless good, since geometric terms of O(rotation^2) show up in the stiff directions. A
    full step that leaves g(1) < 0 (energy still decreasing) is accepted too. Otherwise alpha is
    the secant root of g (bounded to [0.1, 0.9] x the previous alpha), or halves when the trial
    gives non-finite forces; 8 trials. With a stale factorisation only alpha = 1 is tried.
    """
    x_save = s.x.copy()
    rig_save = [rs.copy() for rs in s.rigid]
    g0 = float(dq @ R)
    alpha, a_prev, g_prev = 1.0, 0.0, g0
    for _ls in range(8):
        problem.dofs.increment(s, alpha * dq)
        last = problem.residual(s)
        rn_new = norm(last.R)
        if np.isfinite(rn_new):
            ga = float(dq @ last.R)
            if rn_new <= (1.0 - 1e-4 * alpha) * rn or abs(ga) <= 0.5 * abs(g0) or (alpha == 1.0 and ga <= 0.0 < -g0):
                return True, alpha, last, rn_new, last
        s.x[:] = x_save
        s.rigid = [rs.copy() for rs in rig_save]
        if not fresh:
            break
        stats["line_search_cuts"] += 1
        if np.isfinite(rn_new) and ga != g_prev:
            a_new = alpha - ga * (alpha - a_prev) / (ga - g_prev)
            a_new = min(max(a_new, 0.1 * alpha), 0.9 * alpha)
            a_prev, g_prev = alpha, ga
            alpha = a_new
        else:
            alpha *= 0.5
    return False, alpha, None, rn, last
