"""Activation stiffening at steady state, and its derivatives (the rank-one coupling terms).

The muscle controller stiffens the cells of an active muscle (``MuscleController``):

    a_m = min(1, F_m / F_ref_m),   F_ref_m = activation_ref rho_m
    s_e = max over the muscles m containing cell e of 1 + (s_max - 1) a_m      (1 for other cells)

The elastic energy is linear in every s_e (W = sum_e s_e W_e(x), every formulation), and so is
the contact penalty k_i = FKN A_i mean_e(s_e E_e / h_e) (``follow_activation``). Hence the force's
derivative with respect to one muscle's activation is a nodal vector

    u_m = df/da_m = (s_max - 1) [f_el(x; 1_m) + df_contact/dk . k(1_m)]

with 1_m the indicator of the cells whose largest factor is muscle m's (the first muscle on a tie,
as in the controller), and the activation's gradient is w_m = (1 / F_ref_m) dF_m/dx for
0 < F_m < F_ref_m (zero when saturated or slack). The equilibrium's exact Jacobian is then the
sparse stiffness plus sum_m (-u_m) w_m^T: one rank-one term per active muscle
(:mod:`tongue_fem.equilibrium.coupled_solver`).
"""
from __future__ import annotations

import numpy as np

from ..state import Control


class Stiffening:
    """The steady-state stiffening of a model's muscle controller (module docstring).

    Parameters
    ----------
    model : Model (its ``controller`` gives s_max, activation_ref, rho and the muscles' cells)
    """

    def __init__(self, model):
        c = model.controller
        self.model = model
        self.enabled = bool(getattr(c, "stiffening", False)) and c is not None
        self.n_cells = model.n_cells
        self.n_muscles = c.n_muscles if c is not None else 0
        self.s_max = float(c.s_max) if c is not None else 1.0
        rho = getattr(c, "rho_muscle", None)
        if rho is None:  # direct activation: a = e, no dependence on the forces
            rho = np.array([m.rho for m in model.muscles], float)
        self.ref = float(getattr(c, "activation_ref", 1.0)) * np.asarray(rho, float)
        self.muscle_cells = [np.asarray(mc, np.int64) for mc in (c.muscle_cells if c is not None else [])]
        self.contact = next((comp for comp in model.components if comp.name == "contact"), None)
        self._sub = None  # per muscle: [(sub-block, the model-wide cells it holds)] (made at first use)

    def _sub_blocks(self):
        """Per muscle, its cells as small element blocks (element-local formulations), so that its
        elastic derivative costs its own cells, not the whole mesh; None for a muscle with cells in
        a block whose elements are coupled (tet4 ``anp``: nodal volumes) -- the whole block then."""
        from ..elements.block import ElementBlock

        if self._sub is not None:
            return self._sub
        out = []
        for cells in self.muscle_cells:
            parts = []
            for b in self.model.blocks:
                loc = cells[(cells >= b.offset) & (cells < b.offset + b.n_elements)] - b.offset
                if not len(loc):
                    continue
                if b.formulation == "anp":
                    parts = None
                    break
                sub = ElementBlock(b.X, b.conn[loc], b.cell_type, b.formulation, b.material, b.density,
                                   hourglass=b.hourglass)
                parts.append((sub, b.offset + loc))
            out.append(parts)
        self._sub = out
        return out

    # ------------------------------------------------------------ activation
    def activation(self, F: np.ndarray) -> np.ndarray:
        """a_m = clip(F_m / F_ref_m, 0, 1) (n_muscles,)."""
        return np.clip(np.where(self.ref > 0, F / np.where(self.ref > 0, self.ref, 1.0), 0.0), 0.0, 1.0)

    def activation_slope(self, F: np.ndarray) -> np.ndarray:
        """da_m/dF_m (n_muscles,) [1/N]: 1 / F_ref inside 0 < F < F_ref, else 0."""
        inside = (F > 0) & (F < self.ref) & (self.ref > 0)
        return np.where(inside, 1.0 / np.where(self.ref > 0, self.ref, 1.0), 0.0)

    def scale(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(element_scale (n_cells,), owner (n_cells,) int: the muscle giving each cell its factor,
        -1 for cells of no muscle or without stiffening)."""
        s = np.ones(self.n_cells)
        owner = np.full(self.n_cells, -1, np.int64)
        if not self.enabled:
            return s, owner
        fac = 1.0 + (self.s_max - 1.0) * np.clip(a, 0.0, 1.0)
        for m, cells in enumerate(self.muscle_cells):
            if not cells.size:
                continue
            better = fac[m] > s[cells]
            first = owner[cells] < 0  # a muscle with a = 0 still owns its cells (derivative at 0+)
            take = better | (first & (fac[m] >= s[cells]))
            s[cells[take]] = np.maximum(s[cells[take]], fac[m])
            owner[cells[take]] = m
        return s, owner

    def control(self, n_fibers: int, T, A, a) -> Control:
        """The Control of a steady state: element_scale from a, fiber tensions T and activations A."""
        s, _ = self.scale(a)
        return Control(s, np.asarray(T, float).copy(), np.asarray(A, float).copy(), np.asarray(a, float).copy())

    # ------------------------------------------------------------ coupling vectors
    def pressing(self, state, control: Control) -> list:
        """Per contact pair, what :meth:`force_derivative` needs of it at ``state`` whatever the
        muscle: None for a pair whose penalty does not follow the activation, else (pressing mask
        (k,), their nodes, gaps [m] and normals (., 3)): nodes active with p = lambda - k g > 0 for
        the control's stiffness k (a muscle's solve computes it once instead of once per muscle)."""
        ct = self.contact
        out = []
        if ct is None or not ct.follow_activation:
            return out
        model = self.model
        mem = ct.entry(state)
        for i, pair in enumerate(ct.pairs):
            if pair.stiffness is not None or pair.friction > 0:
                out.append(None)
                continue
            k = ct.penalty.stiffness(model, control, i)
            # the contact component's query at this state if it made one (a fresh query's bits)
            q = ct.query_at(i, state.x, mem.pairs[i])
            if q is None:
                q = pair.target.query(state.x[pair.nodes])
            act = q.status == 1
            lam = mem.pairs[i].lam
            p = np.where(act, lam - k * np.where(act, q.gap, 0.0), 0.0)
            on = act & (p > 0)
            out.append((on, pair.nodes[on], q.gap[on], q.normal[on]))
        return out

    def force_derivative(self, state, control: Control, owner: np.ndarray, m: int,
                         pressing: list | None = None) -> np.ndarray:
        """u_m = df/da_m (n_nodes, 3) [N] at ``state`` (module docstring): the elastic part and the
        contact penalty's (nodes in contact, fixed multipliers; ``pressing``: :meth:`pressing` at
        this state and control, made here when None)."""
        model = self.model
        ind = np.where(owner == m, self.s_max - 1.0, 0.0)
        u = np.zeros((model.n_nodes, 3))
        if not np.any(ind):
            return u
        parts = self._sub_blocks()[m] if m < len(self.muscle_cells) else None
        if parts is None:
            model.elastic_forces(state.x, Control(ind), u)
        else:
            for sub, cells in parts:
                sub.add_internal_forces(state.x, ind[cells], u)
        ct = self.contact
        if ct is not None and ct.follow_activation:
            dctrl = Control(ind)
            terms = self.pressing(state, control) if pressing is None else pressing
            for i, term in enumerate(terms):
                if term is None:
                    continue
                on, nodes, gap, normal = term
                if not on.any():
                    continue
                dk = ct.penalty.stiffness(model, dctrl, i)
                if not np.any(dk):
                    continue
                # p = lambda - k g: dp/dk = -g on pressing nodes
                u[nodes] += (-gap * dk[on])[:, None] * normal
        return u
