"""What the muscle controllers share: per-muscle commands, activation stiffening, the run's record.

A controller drives the muscles of a :class:`~tongue_fem.control.fibers.MuscleFibers` component.
Its commands are one per muscle (a number or a :class:`~tongue_fem.control.schedule.Schedule`),
given as a sequence or as {bundle or group name: command} (resolved by
:func:`~tongue_fem.anatomy.muscle_names.per_muscle`; a bundle overrides its group). The cells of
muscle m get element_scale = 1 + (s_max - 1) a_m (:func:`~tongue_fem.materials.stiffening_factor`),
the largest over the muscles containing a cell.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..anatomy.muscle_names import per_muscle
from ..materials.activation import incompressible_young_modulus, max_stiffening_factor, stiffening_factor
from ..protocols import ControllerBase
from ._kernels import _command_values
from .schedule import Schedule, evaluate


def _command_table(commands) -> tuple | None:
    """The knots of every command for :func:`~tongue_fem.control._kernels._command_values`:
    (times, values (sum of knots,) float64, start (n + 1,) int64), a constant as one knot; None
    when a command is neither a number nor a :class:`Schedule` (it is then called)."""
    times, values, start = [], [], [0]
    for c in commands:
        if type(c) is Schedule:
            t, v = c.times, c.values
        elif isinstance(c, float):
            t, v = np.zeros(1), np.full(1, c)
        else:
            return None
        times.append(np.asarray(t, np.float64))
        values.append(np.asarray(v, np.float64))
        start.append(start[-1] + len(t))
    if not times:
        return None
    return np.concatenate(times), np.concatenate(values), np.asarray(start, np.int64)


@dataclass
class MuscleRecord:
    """A muscle controller's run entry: its records (sampled every ``record_interval``: times,
    muscle forces [N], activations, commands), the peak and last values per muscle."""

    rec_t: list
    rec_F: list
    rec_a: list
    rec_cmd: list
    last_rec: float
    peak_force: np.ndarray
    peak_activation: np.ndarray
    last_force: np.ndarray
    last_activation: np.ndarray
    last_cmd: np.ndarray


class MuscleController(ControllerBase):
    """Per-muscle commands, stiffening, recording (module docstring). Not used directly.

    s_max : stiffening at full activation; None: E_max / (6 c10), the incompressible limit of a law
        with ``c10`` [Pa] (a scene passes its own law's value, ``max_stiffening_factor(material)``).
    """

    def __init__(self, muscles, fibers, commands, default, s_max, c10, stiffening, record_interval, what: str):
        self.muscles = list(muscles)
        self.fibers = fibers
        if fibers.n_muscles != len(self.muscles):
            raise ValueError(f"fibers were built from {fibers.n_muscles} muscles, controller given {len(self.muscles)}")
        self.names = [m.name for m in self.muscles]
        self.n_muscles = len(self.muscles)
        self.n_fibers = fibers.n_fibers
        self._what = what
        self.commands = [Schedule.from_spec(c) for c in self.per_muscle(commands or {}, default)]
        # stiffening
        self.stiffening = bool(stiffening)
        self.s_max = float(s_max) if s_max is not None else max_stiffening_factor(incompressible_young_modulus(c10))
        self.muscle_cells = [np.asarray(m.cells, dtype=np.int64).ravel() for m in self.muscles]
        pc = [c for c in self.muscle_cells if c.size]
        pm = [np.full(c.size, j, np.int64) for j, c in enumerate(self.muscle_cells) if c.size]
        if pc:
            pc, pm = np.concatenate(pc), np.concatenate(pm)
            order = np.argsort(pc, kind="stable")
            pc, pm = pc[order], pm[order]
            self._all_cells, self._cell_start = np.unique(pc, return_index=True)
            self._pair_muscle = pm
        else:
            self._all_cells = np.zeros(0, np.int64)
            self._cell_start = np.zeros(0, np.int64)
            self._pair_muscle = np.zeros(0, np.int64)
        self._constant_commands = all(not callable(c) for c in self.commands)
        self._const_values = np.array([evaluate(c, 0.0) for c in self.commands]) if self._constant_commands else None
        self._table = _command_table(self.commands)
        self.record_interval = float(record_interval)

    def per_muscle(self, table, default) -> list:
        """One value per muscle from a sequence or {bundle or group name: value} (module docstring)."""
        return per_muscle(self.muscles, table, default)

    # ------------------------------------------------------------ run memory
    def _record_fields(self) -> dict:
        n = self.n_muscles
        return dict(rec_t=[], rec_F=[], rec_a=[], rec_cmd=[], last_rec=-np.inf, peak_force=np.zeros(n),
                    peak_activation=np.zeros(n), last_force=np.zeros(n), last_activation=np.zeros(n),
                    last_cmd=np.array([evaluate(c, 0.0) for c in self.commands]))

    def new_memory(self, model) -> MuscleRecord:
        return MuscleRecord(**self._record_fields())

    # ------------------------------------------------------------ commands
    def command_values(self, t: float) -> np.ndarray:
        """Per-muscle command at time t (n_muscles,)."""
        if self._constant_commands:
            return self._const_values.copy()
        t = float(t)
        if self._table is not None and t == t:  # one kernel for every command (not for NaN)
            out = np.empty(self.n_muscles)
            _command_values(*self._table, t, out)
            return out
        return np.array([evaluate(c, t) for c in self.commands])

    # ------------------------------------------------------------ outputs
    def muscle_forces(self, control) -> np.ndarray:
        """Per-muscle force = sum of its fibers' tensions (n_muscles,) [N]."""
        return np.bincount(self.fibers.fiber_muscle, weights=np.asarray(control.fiber_tension, float),
                           minlength=self.n_muscles)

    def _check_control(self, model, control):
        nf, nm = (self.n_fibers,), (self.n_muscles,)
        for name, shape in (("fiber_tension", nf), ("fiber_activation", nf), ("muscle_activation", nm),
                            ("fiber_length_gain", nf), ("fiber_rate_gain", nf), ("fiber_reflex_rate_gain", nf)):
            v = getattr(control, name)
            if getattr(v, "shape", None) != shape and np.shape(v) != shape:  # (np.shape: lists too)
                setattr(control, name, np.zeros(shape[0]))
        if self._all_cells.size and self.stiffening:
            n = len(control.element_scale)
            if self._all_cells[-1] >= n:
                raise ValueError(f"muscle cell index {int(self._all_cells[-1])} out of range for "
                                 f"control.element_scale of {n} cells")

    def _apply_stiffening(self, control, a: np.ndarray) -> None:
        if not self.stiffening or self._all_cells.size == 0:
            return
        # every cell of a muscle gets the largest factor among the muscles containing it
        s = stiffening_factor(a, self.s_max)
        control.element_scale[self._all_cells] = np.maximum.reduceat(s[self._pair_muscle], self._cell_start)

    def _finish(self, mem, t, forces, a, cmd):
        mem.last_force = forces
        mem.last_activation = a
        mem.last_cmd = cmd
        np.maximum(mem.peak_force, forces, out=mem.peak_force)
        np.maximum(mem.peak_activation, a, out=mem.peak_activation)
        if t >= mem.last_rec + self.record_interval * (1 - 1e-9):
            mem.last_rec = t
            mem.rec_t.append(float(t))
            mem.rec_F.append(forces.copy())
            mem.rec_a.append(a.copy())
            mem.rec_cmd.append(cmd.copy())

    def history(self, memory) -> dict:
        """This frame's per-muscle values (the runner calls it at every output frame):
        ``muscle_force`` (n_muscles,) [N] (sum of fiber tensions), ``muscle_activation``
        (n_muscles,) in [0, 1], ``muscle_<command>`` (n_muscles,) (lambda fraction or excitation),
        all from the run's last ``update``, in ``muscle_names`` order."""
        mem = memory.controller
        return {"muscle_force": mem.last_force.copy(), "muscle_activation": mem.last_activation.copy(),
                f"muscle_{self._what}": mem.last_cmd.copy()}

    def recorded(self, memory) -> dict:
        """The run's record, sampled every ``record_interval`` [s] of update calls: ``time`` (n,)
        [s], ``muscle_force``, ``muscle_activation``, ``muscle_<command>`` (n, n_muscles)."""
        mem = memory.controller
        n = len(mem.rec_t)
        shape = (n, self.n_muscles)
        return {"time": np.asarray(mem.rec_t, float),
                "muscle_force": np.asarray(mem.rec_F, float).reshape(shape),
                "muscle_activation": np.asarray(mem.rec_a, float).reshape(shape),
                f"muscle_{self._what}": np.asarray(mem.rec_cmd, float).reshape(shape)}

    @property
    def muscle_names(self) -> list[str]:
        return list(self.names)

    def _summary_common(self, mem) -> dict:
        return {"muscles": list(self.names),
                "max_muscle_force_N": {n: float(v) for n, v in zip(self.names, mem.peak_force)},
                "final_muscle_force_N": {n: float(v) for n, v in zip(self.names, mem.last_force)},
                "max_muscle_activation": {n: float(v) for n, v in zip(self.names, mem.peak_activation)},
                "stiffening": self.stiffening, "s_max": self.s_max}
