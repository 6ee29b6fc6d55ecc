"""The Gershgorin bound of the elements' highest natural frequency, for the explicit stable step
(``[time] stable_step = "gershgorin"``; :class:`~tongue_fem.stable_step.StableStep`).

On the free degrees of freedom (not fixed, not in a rigid region, with mass m_i > 0) the squared
frequencies of the elements' lumped-mass system are the eigenvalues of A = D K D, D = M^-1/2, and
Gershgorin's theorem bounds them by the largest absolute row sum (A symmetric):

    w_max^2 <= max_i sum_j |A_ij|.

K(s) = sum_e s_e K_e is linear in the cells' activation scales s_e (the stiffening multiplies each
cell's energy; tests/test_gershgorin_stable_step.py checks it), so by the triangle inequality

    sum_j |A_ij| <= G_i(s) = sum_e |s_e| R_ei,   R_ei = sum_j |K_e,ij| / sqrt(m_i m_j),

with R (n_cells, 3 k) the cells' own row sums at unit scale, computed once per model at its
initial positions X (where the element bound is calibrated; with a stress-free ``[mesh]
reference`` the tangent there includes the prestress). Cells of one colour share no node (the
tangent kernels' greedy colouring), so the tangent of one colour at unit scale holds each of its
cells' entries alone and its row sums are theirs: one tangent per colour (14 on the ICP tongue,
~0.09 s). A re-estimate is then one weighted count per block (``np.bincount``, ~0.1 ms).

The bound holds at the initial geometry for every activation field, the assumption the element
bound 2 c_d / L makes too (:mod:`tongue_fem.stable_step`); unlike it, it needs no calibration and
is never below the assembly's highest frequency there. On the ICP tongue it is
8065 rad/s against 15846 for the element bound and 5848 for the assembly's highest frequency
(Lanczos). It needs cells whose stiffness couples only their own nodes: the tet4 ``anp``
formulation (averaged nodal pressure over node stars) is refused.

:class:`CurrentGershgorinBound` (``[time] stable_step = "gershgorin_current"``) takes the same
theorem on the assembled elements' tangent at the state of each re-estimate instead: one assembly
and its row sums (5.8 ms on the ICP tongue) every ``reestimate_every`` steps, strict at that state, so the strain
stiffening the bound above leaves out is in it (round 15 of issue 16: at 20 g supine the ICP
tongue's highest frequency rises to 1.42x the reference-geometry bound and that run goes unstable;
scripts/bench_gershgorin_extremes.py), and any formulation.
"""
from __future__ import annotations

import numpy as np


class GershgorinBound:
    """The cells' Gershgorin row sums of a model (module docstring).

    model : a Model with ``blocks``, ``mass`` (n_nodes,) [kg], ``fixed_dofs`` (n_nodes, 3) and
        ``rigid_mask()``; its initial positions ``X`` (n_nodes, 3) [m] are where the tangents are
        taken. Raises ValueError naming the block for a formulation that is not cell-local.

    Attributes: ``key`` the ``[time] stable_step`` value ("gershgorin"); ``rows`` a list per block
    of (offset (its first cell), n_cells, dofs (n_cells, 3 k) int64, R (n_cells, 3 k) float64
    [1/s^2]); ``n_dofs`` = 3 n_nodes; ``n_colours`` the tangents taken.
    """

    key = "gershgorin"

    def __init__(self, model):
        import scipy.sparse as sp

        from .elements._tangent_kernels import _greedy_colouring

        n3 = 3 * model.n_nodes
        D = sp.diags(_inverse_sqrt_mass(model))
        self.n_dofs = n3
        self.rows = []
        self.n_colours = 0
        for j, b in enumerate(model.blocks):
            if b.formulation == "anp":
                raise ValueError(f"time.stable_step = \"gershgorin\": element block {j} (cells {b.offset}.."
                                 f"{b.offset + b.n_elements - 1}) uses the tet4 'anp' formulation, "
                                 "whose stiffness couples node stars, not cells; use stable_step = \"element\"")
            ne, k = b.conn.shape
            dofs = (3 * np.asarray(b.conn, np.int64)[:, :, None] + np.arange(3)).reshape(ne, 3 * k)
            R = np.zeros((ne, 3 * k))
            if ne:
                order, cptr = _greedy_colouring(np.ascontiguousarray(b.conn, np.int64), model.n_nodes)
                for c in range(len(cptr) - 1):
                    cells = order[cptr[c]:cptr[c + 1]]
                    scale = np.zeros(ne)
                    scale[cells] = 1.0
                    A = D @ abs(b.tangent(model.X, scale)) @ D
                    r = np.asarray(A.sum(axis=1)).ravel()
                    R[cells] = r[dofs[cells]]
                    self.n_colours += 1
            self.rows.append((b.offset, ne, dofs, R))

    def row_sums(self, control) -> np.ndarray:
        """G (3 n_nodes,) [1/s^2]: sum_e |s_e| R_ei at every dof for the cells' scales
        ``control.element_scale`` (n_cells,); 0 at the dofs that are not free."""
        scale = np.asarray(control.element_scale, dtype=np.float64)
        G = np.zeros(self.n_dofs)
        for offset, ne, dofs, R in self.rows:
            if ne:
                s = np.abs(scale[offset:offset + ne])
                G += np.bincount(dofs.ravel(), weights=(s[:, None] * R).ravel(), minlength=self.n_dofs)
        return G

    def frequency(self, control, state=None) -> tuple[float, int]:
        """(w [rad/s], node): the bound sqrt(max_i G_i) and the node of the dof that sets it (-1
        when no dof is free); ``state`` is not used (the bound is taken at the initial positions)."""
        return _largest(self.row_sums(control))


def _inverse_sqrt_mass(model) -> np.ndarray:
    """d (3 n_nodes,) [kg^-1/2]: M^-1/2 on the free dofs (stable_step.free_dofs), 0 elsewhere."""
    from .stable_step import free_dofs

    m3 = np.repeat(np.asarray(model.mass, dtype=np.float64), 3)
    free = free_dofs(model)
    d = np.zeros(3 * model.n_nodes)
    d[free] = 1.0 / np.sqrt(m3[free])
    return d


def _largest(G) -> tuple[float, int]:
    """(sqrt(max G) [rad/s], the node of that dof), (0.0, -1) when no row sum is positive."""
    if not len(G) or not G.max() > 0:
        return 0.0, -1
    i = int(np.argmax(G))
    return float(np.sqrt(G[i])), i // 3


class CurrentGershgorinBound:
    """The Gershgorin bound of the elements' assembled tangent at the state it is asked at
    (``[time] stable_step = "gershgorin_current"``): w_max^2 <= max_i sum_j |A_ij|, A = D K(x, s) D,
    D = M^-1/2 on the free dofs, K the elements' tangent at the state's positions x and the cells'
    activation scales s (one assembly and its row sums, 5.8 ms on the ICP tongue, at every stable-step
    re-estimate: 134 of them, 0.78 s, in the ~7.7 s loop of a 1 s Figure 5 run).

    Unlike :class:`GershgorinBound` it is taken where the tongue is, so the stiffening a large strain
    brings is in it (at 20 g supine the ICP tongue's highest frequency is 1.42x the reference-geometry
    bound: scripts/bench_gershgorin_extremes.py), and the row sums of the sum K are never above the
    sums of the cells' own (the triangle inequality): it is the tighter of the two at the initial
    geometry. Any formulation (tet4 ``anp`` included: the assembled matrix needs no cell-local
    stiffness). Between re-estimates (``[time] reestimate_every`` steps) the state moves on; the
    safety factor covers that drift, as for every bound here.

    model : a Model with ``mass`` (n_nodes,) [kg], ``fixed_dofs``, ``rigid_mask()``, ``X`` and
        ``element_tangent(x, control)``. Attributes: ``key`` the ``[time] stable_step`` value
        ("gershgorin_current"), ``d`` (3 n_nodes,) [kg^-1/2] M^-1/2 on the free dofs, 0 elsewhere.
    """

    key = "gershgorin_current"

    def __init__(self, model):
        self.model = model
        self.d = _inverse_sqrt_mass(model)

    def row_sums(self, control, state=None) -> np.ndarray:
        """G (3 n_nodes,) [1/s^2]: d_i sum_j |K_ij| d_j of the elements' tangent at ``state``'s
        positions (the initial ones when None) for ``control``; 0 at the dofs that are not free."""
        m = self.model
        K = m.element_tangent(m.X if state is None else state.x, control).tocsr()
        K.data = np.abs(K.data)
        return self.d * (K @ self.d)

    def frequency(self, control, state=None) -> tuple[float, int]:
        """(w [rad/s], node) at ``state`` (None: the initial positions), as
        :meth:`GershgorinBound.frequency`."""
        return _largest(self.row_sums(control, state))
