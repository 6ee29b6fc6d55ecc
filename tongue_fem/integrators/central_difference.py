"""Explicit central-difference time integration with Rayleigh damping.

Scheme (half-step velocities, lumped mass M, Rayleigh C = alpha M + beta K0):

* ``implicit`` damping (default; DESIGN.md section 3): the damping force uses the averaged velocity
  v(n) = (v(n-1/2) + v(n+1/2)) / 2, which gives

      (M + dt/2 C) v(n+1/2) = (M - dt/2 C) v(n-1/2) + dt f(x(n)),

  solved as (M + dt/2 C) dv = dt (f(x(n)) - C v(n-1/2)) with the sparse operator factorised once
  per step size (K0 = stiffness at the reference state). For a linear system the amplification
  matrix then has the undamped limit dt <= 2 / w_max for any alpha, beta >= 0. The next step's
  C v(n+1/2) follows from this step's equation (``_damping_force_split``; the full product every
  ``DAMPING_FORCE_REFRESH`` steps and whenever the next v is not the one it was made for).
* ``explicit`` damping: the damping force uses v(n-1/2); M is diagonal so no solve is needed, but
  the limit drops to dt <= (2 / w)(sqrt(1 + xi^2) - xi), xi = alpha / (2 w) + beta w / 2.

Then x(n+1) = x(n) + dt v(n+1/2). Degrees of freedom: 3 per deformable node and 6 per rigid region
(centre-of-mass velocity and angular velocity, whose mass block is the region's mass and inertia
from the lumped nodal masses); fixed nodes are removed, prescribed nodes follow their motion.
Rigid regions rotate by the exponential map of dt omega; the gyroscopic term omega x I omega is
neglected (the hyoid rotates slowly; the error is second order in omega).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._sums import _same
from ..errors import SimulationError
from ..run_memory import memory_of
from ..stable_step import StableStep, frequency_factor
from . import _step_kernels as SK
from .damping import Damping
from .factorisation import Factorisation
from .rigid import DofMap, rotation_from_vector


@dataclass
class CentralDifferenceMemory:
    """The run entry of a central-difference integrator: ``factor`` (the factorised damping
    operator, key = its dt), ``pending`` ((v(n), dt, step, t) of the last step, whose dissipation
    is completed by the next step's C v(n+1/2)) and the energies at t(n) of the last step."""

    integrator: str = "central_difference"
    factor: Factorisation | None = None
    pending: tuple | None = None
    energies: dict = field(default_factory=dict)
    #: (C v(n+1/2) (n, 3) [N], v(n+1/2) (n, 3) it is of, (step, t) of that state, steps since a full
    #: product, a spare (n, 3) buffer) left by the last step for the next (the damping-force
    #: recursion), or None
    damping_force: tuple | None = None


class CentralDifference:
    """Central difference with Rayleigh damping (see module docstring).

    Parameters
    ----------
    model : Model
    damping_treatment : "implicit" | "explicit", how the beta K0 (and alpha M) terms are treated
        (default: the model's ``damping.treatment``)
    damping : Damping or None, the Rayleigh operator (default: built from the model, assembling K0)
    stable_step : StableStep or None, the step limit (default: calibrated on the model's reference
        element tangent, :func:`~tongue_fem.stable_step.frequency_factor`)
    """

    name = "central_difference"
    Memory = CentralDifferenceMemory
    #: steps between full products C v when the damping-force recursion runs (its rounding, a few
    #: ulps a step that the heavily damped modes carry for ~1/xi steps, is then reset)
    DAMPING_FORCE_REFRESH = 64

    def __init__(self, model, damping_treatment: str | None = None, damping: Damping | None = None,
                 stable_step: StableStep | None = None):
        self.model = model
        d = model.damping
        self.treatment = damping_treatment or d.treatment
        if self.treatment not in ("implicit", "explicit"):
            raise ValueError(f"damping treatment must be 'implicit' or 'explicit', got {self.treatment!r}")
        self.damping = damping if damping is not None else Damping.for_model(model)
        self.alpha, self.beta = self.damping.alpha, self.damping.beta
        if stable_step is None:
            K_el = model.element_tangent(model.X, model.passive_control())
            stable_step = StableStep(model, frequency_factor(model, K_el), self.treatment, self.alpha, self.beta)
        self.stable_step = stable_step
        self.dofs = DofMap(model)
        # force scratch, overwritten at every step
        self._f = np.zeros((model.n_nodes, 3))
        self._fnc = np.zeros((model.n_nodes, 3))
        self._Cv = np.zeros((model.n_nodes, 3))
        self._r = np.zeros((model.n_nodes, 3))
        self._buf = np.zeros(3 * model.n_nodes)
        # nodes held at X (fixed and not prescribed), as an index array for the per-step reset
        fixed_static = model.fixed.copy()
        for p in model.prescribed:
            fixed_static[p.nodes] = False
        self._fixed_static = np.flatnonzero(fixed_static)
        for rb in model.rigid_bodies:  # the kernels read them as they are
            if not (rb.offsets0.flags.c_contiguous and rb.offsets0.dtype == np.float64):
                raise ValueError(f"rigid region {rb.name!r}: offsets0 must be C-contiguous float64")
        self._recursion = self._damping_force_split(model) if self.treatment == "implicit" else None

    def _damping_force_split(self, model):
        """The damping-force recursion's index arrays (:func:`~._step_kernels._damping_force_update`)
        as a dict, or None without a beta K0 term.

        A free dof's row of (M + dt/2 C) T dq = r gives (C T dq)_d, and C (v(n+1/2) - v(n-1/2))
        is C T dq + C e with e the velocity change T dq does not give: at rigid nodes (chord
        velocities with the current rotation; T is the factorised state's) and prescribed nodes.
        So every node whose dofs are all free is updated from the equation (``rec_nodes``), plus
        beta K0 e over its blocks to rigid or prescribed nodes (``corr_rows``, ``corr_blocks``;
        e at ``e_nodes``); the rows of the rigid, prescribed and partly fixed nodes
        (``direct_nodes``) are computed; the dofs of the held nodes (fixed, v = 0) get 0.
        """
        bptr, bcol, _, has_k = self.damping.kernel_operands
        if not has_k:
            return None
        n = model.n_nodes
        gen = np.full(n, -1, np.int64)  # a moved node's region's first generalised index (-1: prescribed)
        moved = np.zeros(n, bool)
        for b, rb in enumerate(model.rigid_bodies):
            moved[rb.nodes] = True
            gen[rb.nodes] = self.dofs.n_free + 6 * b
        for p in model.prescribed:
            moved[p.nodes] = True
        free = np.zeros(3 * n, bool)
        free[self.dofs.free_dofs] = True
        rec = free.reshape(n, 3).all(axis=1) & ~moved
        rows = np.repeat(np.arange(n), np.diff(bptr))
        corr = np.flatnonzero(rec[rows] & moved[bcol]).astype(np.int64)  # blocks (free row, moved column)
        e_nodes = np.unique(bcol[corr]).astype(np.int64)
        slot_of = np.full(n, -1, np.int64)
        slot_of[e_nodes] = np.arange(len(e_nodes))
        direct = ~rec & ~self.dofs.held.all(axis=1)
        held_dofs = np.flatnonzero(self.dofs.held.reshape(-1) & ~np.repeat(direct, 3)).astype(np.int64)
        rec_nodes = np.flatnonzero(rec).astype(np.int64)
        return {"rec_nodes": rec_nodes,
                "rec_gen": np.searchsorted(self.dofs.free_dofs, 3 * rec_nodes).astype(np.int64),  # three consecutive
                "corr_rows": rows[corr].astype(np.int64), "corr_blocks": corr, "slot_of": slot_of,
                "e_nodes": e_nodes, "e_gen": gen[e_nodes], "e": np.empty((len(e_nodes), 3)),
                "direct_nodes": np.flatnonzero(direct).astype(np.int64), "held_dofs": held_dofs}

    def _factor_offsets(self, state) -> np.ndarray:
        """(q, 3) [m] the offsets x - com of the recursion's rigid e_nodes at ``state`` (the T a
        new factorisation is made with), 0 at prescribed ones."""
        rec = self._recursion
        off = np.zeros((len(rec["e_nodes"]), 3))
        for b, (rb, rs) in enumerate(zip(self.model.rigid_bodies, state.rigid)):
            sel = rec["e_gen"] == self.dofs.n_free + 6 * b
            off[sel] = state.x[rec["e_nodes"][sel]] - rs.com
        return off

    # ----------------------------------------------------------- operators
    def damping_force(self, v: np.ndarray) -> np.ndarray:
        """C v (n, 3) [N] for nodal velocities v (n, 3) [m/s]."""
        return self.damping.force(v)

    def new_memory(self) -> CentralDifferenceMemory:
        return CentralDifferenceMemory()

    def _operator(self, mem, dt: float, state):
        """The factorised A = T^T (M + dt/2 C) T (implicit) or T^T M T (explicit) for this step,
        made again when dt changes or a rigid region has turned by more than ~0.05 rad since."""
        f = mem.factor
        if f is None or f.key != dt or f.rotated_since(state):
            # the factor serves thousands of solves: the ordering of least fill, nested dissection
            # included (ICP tongue: 16 % fewer nonzeros, one ~25 ms analysis; cholesky.ordering)
            f = mem.factor = self.damping.factorise(self.dofs, state, dt / 2 if self.treatment == "implicit" else 0.0,
                                                    key=dt, ordering="auto")
            if self._recursion is not None:  # the damping-force recursion's T at this state
                f.damping_offsets = self._factor_offsets(state)
        return f

    def stable_dt(self, control, state=None) -> tuple[float, str, int]:
        """The integrator's stability limit [s] for the model and control, with its source."""
        return self.stable_step.limit(control, state)

    # ---------------------------------------------------------------- step
    def step(self, model, state_in, state_out, control, dt: float) -> None:
        """Advance ``state_in`` (x(n), v(n-1/2)) by ``dt`` [s] into ``state_out`` (x(n+1), v(n+1/2))."""
        mem = memory_of(state_in).integrator_entry(self)
        state_out.memory = state_in.memory
        try:
            op = self._operator(mem, dt, state_in)
        except SimulationError as exc:
            bad = not (np.isfinite(state_in.x).all() and np.isfinite(state_in.v).all())
            raise SimulationError(
                f"step {state_in.step + 1}, t = {state_in.t + dt:.6g} s, dt = {dt:.3g} s: "
                + ("non-finite state (the run diverged)" if bad else str(exc)),
                status="unstable" if bad else exc.status, step=state_in.step + 1, time=state_in.t + dt) from exc
        f = self._f
        W = model.forces(state_in, control, f, self._fnc)
        x, v = state_in.x, state_in.v
        t1 = state_in.t + dt
        nf = self.dofs.n_free
        fd = self.dofs.free_dofs

        # prescribed velocities at n+1/2 and their change
        dvp = None
        if model.prescribed:
            dvp = np.zeros_like(v)
            th = state_in.t + 0.5 * dt
            vps = [p.velocity(th) for p in model.prescribed]
            for p, vp in zip(model.prescribed, vps):
                dvp[p.nodes] = vp[None, :] - v[p.nodes]
        r = self._r
        # Cv = C v(n-1/2): the last step's recursion when it is of this state's v (compared to the
        # bit), else the full product; then r = dt (f - C v)
        rec, kept = self._recursion, mem.damping_force
        offsets = getattr(op, "damping_offsets", None)  # None: a factor made before the recursion kept them
        if offsets is None:
            rec = None
        if (rec is not None and kept is not None and kept[2] == (state_in.step, state_in.t)
                and kept[3] < self.DAMPING_FORCE_REFRESH and _same(v.reshape(-1), kept[1].reshape(-1))):
            Cv, age = kept[0], kept[3]
            SK._scaled_difference(f.reshape(-1), Cv.reshape(-1), float(dt), r.reshape(-1))
        else:
            Cv, age = self._Cv, 0
            self.damping.residual(v, f, dt, Cv, r)  # Cv = C v(n-1/2), r = dt (f - C v) (one kernel)
        if dvp is not None and np.any(dvp):
            self.damping.subtract_operator(r, dvp, dt / 2 if self.treatment == "implicit" else 0.0)
        dq = op.solve(self.dofs.project(r, state_in))

        # v(n+1/2) = v + dq and x(n+1) = x + dt v(n+1/2) at the free dofs (a kernel)
        x_new = state_out.x
        if not (x_new.flags.c_contiguous and x_new.dtype == np.float64):
            state_out.x = x_new = np.ascontiguousarray(x_new, dtype=np.float64)
        v_new = np.empty_like(v)
        SK._advance(x.reshape(-1), v.reshape(-1), dq, fd, dt, x_new.reshape(-1), v_new.reshape(-1))
        if model.prescribed:
            for p, vp in zip(model.prescribed, vps):
                v_new[p.nodes] = vp[None, :]
        rigid_out = []
        for b, (rb, rs) in enumerate(zip(model.rigid_bodies, state_in.rigid)):
            c0 = nf + 6 * b
            V = rs.velocity + dq[c0:c0 + 3]
            om = rs.omega + dq[c0 + 3:c0 + 6]
            com = rs.com + dt * V
            R = rotation_from_vector(dt * om) @ rs.rotation
            # nodes at com + R offsets0; their velocity at n+1/2 the chord velocity of the node over
            # the step (consistent with x(n+1) - x(n) = dt v(n+1/2) for every node)
            SK._place_rigid(rb.nodes, rb.offsets0, com, R, x, dt, x_new, v_new)
            rigid_out.append(type(rs)(com, R, V, om))
        for p in model.prescribed:
            x_new[p.nodes] = model.X[p.nodes] + p.u(t1)
        SK._hold(self._fixed_static, model.X, x_new, v_new)
        if rec is not None:  # C v(n+1/2) for the next step, from this one's equation
            if kept is None or kept[0].shape != v.shape:
                kept = (np.empty_like(v), np.empty_like(v), None, 0, np.empty_like(v))
            Cv_new, spare = (kept[4], kept[0]) if Cv is kept[0] else (kept[0], kept[4])
            bptr, bcol, bval, _ = self.damping.kernel_operands
            SK._damping_force_update(bptr, bcol, bval, self.alpha, self.beta, self.damping.mass, v.reshape(-1),
                                     v_new.reshape(-1), rec["rec_nodes"], rec["rec_gen"], r.reshape(-1), dq, 0.5 * dt,
                                     rec["corr_rows"], rec["corr_blocks"], rec["slot_of"], rec["e_nodes"], rec["e_gen"],
                                     offsets, rec["e"], rec["direct_nodes"], rec["held_dofs"], Cv.reshape(-1),
                                     Cv_new.reshape(-1))
            np.copyto(kept[1], v_new)
            mem.damping_force = (Cv_new, kept[1], (state_in.step + 1, t1), age + 1, spare)

        # energy bookkeeping: damping dissipation with the averaged velocity; work of the
        # non-conservative components (fibers, contact multipliers) and of prescribed nodes
        # implicit: the damping force is C v(n) with v(n) = (v(n-1/2) + v(n+1/2)) / 2, so the power
        # is v(n) . C v(n) = v(n) . (Cv(n-1/2) + Cv(n+1/2)) / 2. C v(n+1/2) is the next step's Cv:
        # the dissipation of a step is completed at the next one (one sparse product per step).
        pend = mem.pending
        if not (self.treatment == "implicit" and pend is not None and pend[2:] == (state_in.step, state_in.t)):
            pend = None  # nothing to continue
        va = np.empty_like(v)
        s_cur, s_prev, work, s_kin, finite = SK._step_sums(
            v.reshape(-1), v_new.reshape(-1), x.reshape(-1), x_new.reshape(-1), model.mass, Cv.reshape(-1),
            self._fnc.reshape(-1), pend[0].reshape(-1) if pend is not None else self._buf, pend is not None,
            va.reshape(-1), self._buf)
        if self.treatment == "implicit":
            diss = (dt * 0.5) * s_cur
            if pend is not None:  # continuing the last step's
                diss += (pend[1] * 0.5) * s_prev
            mem.pending = (va, dt, state_in.step + 1, t1)
        else:
            diss = dt * s_cur
        if model.prescribed:
            # reaction work: the force the prescribed nodes exert (minus their inertia and damping)
            dx = x_new - x
            for p in model.prescribed:
                work -= float(np.sum((f[p.nodes] - Cv[p.nodes]) * dx[p.nodes]))
        if not finite:  # x_new = x + dt (v + dq) (rigid nodes: from dq's rigid part): a non-finite dq shows in it
            bad = np.flatnonzero(~np.isfinite(x_new).all(1))
            node = int(bad[0]) if len(bad) else -1
            raise SimulationError(
                f"non-finite state at step {state_in.step + 1}, t = {t1:.6g} s (node {node}); the step dt = {dt:.3g} s "
                f"is probably above the stability limit", status="unstable", step=state_in.step + 1, time=t1)

        state_out.v = v_new
        state_out.t = t1
        state_out.rigid = rigid_out
        state_out.step = state_in.step + 1
        state_out.dissipated = state_in.dissipated + diss
        state_out.work_external = state_in.work_external + work
        # energies at t(n) = state_in.t: KE_n = 1/2 v(n-1/2) M v(n+1/2) (the form central difference
        # conserves exactly for a linear undamped system); dissipation and work to t(n) by midpoint
        mem.energies = {
            "time": state_in.t,
            "kinetic": 0.5 * s_kin,
            "strain": W,
            "dissipated": state_in.dissipated + 0.5 * diss,
            "work_external": state_in.work_external + 0.5 * work,
        }

    # ------------------------------------------------------------- energies
    def kinetic_energy(self, state) -> float:
        """1/2 v^T M v [J] with the half-step velocities of ``state``."""
        return 0.5 * float(np.sum(self.model.mass[:, None] * state.v ** 2))
