"""The :class:`Model`: everything that stays fixed during a run.

A model is a mesh, its element blocks (one per cell type, each with a formulation and a
material), the lumped mass, the fixed nodes, the rigid regions, the Rayleigh damping constants,
the force components and the muscle controller. Only the components a scene names are built
(``model.components``), so a scene without contact runs no contact code. The components and the
controller follow the protocols of :mod:`tongue_fem.protocols`; what a run accumulates lives in the
run's :class:`~tongue_fem.run_memory.RunMemory` (``model.new_memory()``), never on the Model, so
one Model serves any number of runs.

:meth:`Model.forces` and :meth:`Model.tangent` are the total force and its stiffness
K = -df/dx (elements and components) that every integrator and solver uses.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ._sets import unique
from .errors import SimulationError  # noqa: F401  (re-exported: tongue_fem.model.SimulationError)
from .mesh import Mesh
from .run_memory import RunMemory
from .state import Control, RigidState, State


@dataclass
class RayleighDamping:
    """C = alpha M + beta K0.

    alpha : float [1/s]; beta : float [s]; treatment : "implicit" (beta term solved with averaged
    velocities, stable at the undamped step) or "explicit".
    """

    alpha: float = 0.0
    beta: float = 0.0
    treatment: str = "implicit"


@dataclass
class RigidBody:
    """A set of nodes that moves as one rigid body (the hyoid and the tongue's insertion nodes).

    nodes : (k,) int64; mass : float [kg]; com0 : (3,) [m]; inertia0 : (3, 3) [kg m^2] about com0
    (reference configuration); offsets0 : (k, 3) [m] node positions relative to com0.
    """

    name: str
    nodes: np.ndarray
    mass: float
    com0: np.ndarray
    inertia0: np.ndarray
    offsets0: np.ndarray

    @classmethod
    def from_nodes(cls, name: str, nodes: np.ndarray, X: np.ndarray, nodal_mass: np.ndarray) -> "RigidBody":
        nodes = unique(np.asarray(nodes, np.int64))
        m = nodal_mass[nodes]
        M = float(m.sum())
        if M <= 0:
            raise ValueError(f"rigid region {name!r} has no mass (its nodes belong to no element)")
        com = (m[:, None] * X[nodes]).sum(0) / M
        r = X[nodes] - com
        inertia = np.einsum("k,kij->ij", m, (r ** 2).sum(1)[:, None, None] * np.eye(3) - r[:, :, None] * r[:, None, :])
        # a body of collinear nodes has a singular inertia: regularise with a tiny isotropic part
        tr = np.trace(inertia)
        inertia = inertia + 1e-9 * max(tr, M * 1e-6) * np.eye(3)
        return cls(name, nodes, M, com, inertia, r)

    def initial_state(self) -> RigidState:
        return RigidState(self.com0.copy(), np.eye(3), np.zeros(3), np.zeros(3))


@dataclass
class PrescribedMotion:
    """Nodes driven to ``displacement`` (3,) [m] along a linear ramp of ``ramp_time`` [s], then held.

    The nodes are part of the model's fixed set; their position is X + u(t).
    """

    nodes: np.ndarray
    displacement: np.ndarray
    ramp_time: float = 0.0

    def u(self, t: float) -> np.ndarray:
        s = 1.0 if self.ramp_time <= 0 else min(max(t / self.ramp_time, 0.0), 1.0)
        return s * self.displacement

    def velocity(self, t: float) -> np.ndarray:
        if self.ramp_time <= 0 or t >= self.ramp_time or t < 0:
            return np.zeros(3)
        return self.displacement / self.ramp_time


@dataclass
class Model:
    """Everything fixed during a run, complete when constructed (the scene builder makes every
    piece first, then this one call; nothing in the package changes a Model afterwards).

    Attributes
    ----------
    mesh : Mesh, its positions X = mesh.nodes (n_nodes, 3) [m] are the run's initial positions (the
        imaged shape): x(0) = X, fixed nodes are held there and displacements are measured from
        there; X is also the stress-free configuration unless ``reference`` is given
    blocks : list of ElementBlock, the solid cells (hex8 block first, then tet4), each with its
        ``offset`` into the model-wide cell numbering
    mass : (n_nodes,) float64 [kg], lumped nodal mass (row sum), mass scaling included
    fixed : (n_nodes,) bool, nodes held at their reference position
    components : list of force components (gravity, springs, fibers, contact, ...;
        :class:`~tongue_fem.protocols.ForceComponent`, names unique)
    rigid_bodies : list of RigidBody
    damping : RayleighDamping
    gravity : (3,) float64 [m/s^2]
    muscles : list, the muscle bundles of the anatomy (empty for passive scenes)
    controller : :class:`~tongue_fem.protocols.Controller` or None, writes the Control before each
        step (``update(model, state, control)``) and records the accepted state (``after_step``)
    added_mass : float [kg], mass added by selective mass scaling
    n_fibers : int, number of macro-fibers (length of Control.fiber_tension)
    prescribed : list of PrescribedMotion (their nodes are also in ``fixed``)
    fixed_dofs : (n_nodes, 3) bool or None, per-component constraints (symmetry planes, rollers);
        a node with all three fixed is in ``fixed``; None means ``fixed`` alone
    reference : (n_nodes, 3) float64 [m] or None, the stress-free positions X0 of the element
        blocks, fibers and springs when they differ from X (a pre-stressed imaged mesh, scene key
        [mesh] reference, :mod:`tongue_fem.prestress`); None: X is stress-free. The pieces are
        built from it by the builders; the Model only records it
    """

    mesh: Mesh
    blocks: list
    mass: np.ndarray
    fixed: np.ndarray
    components: list = field(default_factory=list)
    rigid_bodies: list = field(default_factory=list)
    damping: RayleighDamping = field(default_factory=RayleighDamping)
    gravity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    muscles: list = field(default_factory=list)
    controller: object = None
    added_mass: float = 0.0
    n_fibers: int = 0
    prescribed: list = field(default_factory=list)
    fixed_dofs: np.ndarray | None = None
    info: dict = field(default_factory=dict)
    reference: np.ndarray | None = None

    def __post_init__(self):
        self.fixed = np.asarray(self.fixed, bool)
        if self.fixed_dofs is None:
            self.fixed_dofs = np.repeat(self.fixed[:, None], 3, axis=1)
        else:
            self.fixed_dofs = np.asarray(self.fixed_dofs, bool) | self.fixed[:, None]
            self.fixed = self.fixed_dofs.all(1)

    # --------------------------------------------------------------- sizes
    @property
    def n_nodes(self) -> int:
        return self.mesh.n_nodes

    @property
    def n_cells(self) -> int:
        return int(sum(b.n_elements for b in self.blocks))

    @property
    def X(self) -> np.ndarray:
        """The initial (imaged) positions (n_nodes, 3) [m]."""
        return self.mesh.nodes

    @property
    def stress_free_positions(self) -> np.ndarray:
        """The stress-free configuration X0 (n_nodes, 3) [m]: ``reference``, else X."""
        return self.X if self.reference is None else self.reference

    def component(self, name: str):
        """The force component called ``name`` ("contact", "fibers", "springs", ...), or None."""
        return next((c for c in self.components if c.name == name), None)

    def total_mass(self) -> float:
        return float(self.mass.sum())

    def rigid_mask(self) -> np.ndarray:
        mask = np.zeros(self.n_nodes, bool)
        for rb in self.rigid_bodies:
            mask[rb.nodes] = True
        return mask

    def free_mask(self) -> np.ndarray:
        """Nodes integrated as deformable nodes: neither fixed nor part of a rigid region."""
        return ~(self.fixed | self.rigid_mask())

    # ------------------------------------------------------------- states
    def new_memory(self) -> RunMemory:
        """A fresh run memory: an entry per stateful component and the controller's (module
        :mod:`tongue_fem.run_memory`); the integrator adds its own at its first step."""
        return RunMemory.for_parts(self, self.components, self.controller)

    def initial_state(self) -> State:
        """The rest state at X (the initial, imaged positions: x = X, v = 0, also with a stress-free
        ``reference``), starting a new run (with a fresh run memory)."""
        return State.at_rest(self.X, [rb.initial_state() for rb in self.rigid_bodies], memory=self.new_memory())

    def passive_control(self) -> Control:
        return Control.passive(self.n_cells, self.n_fibers, len(self.muscles))

    # ------------------------------------------------------------- forces
    def elastic_forces(self, x: np.ndarray, control: Control, f: np.ndarray) -> float:
        """Add the elastic nodal forces -dW/dx [N] of every block into ``f``; return W [J]."""
        W = 0.0
        for b in self.blocks:
            W += b.add_internal_forces(x, control.element_scale[b.offset:b.offset + b.n_elements], f)
        return W

    def forces(self, state: State, control: Control, f: np.ndarray, f_nc: np.ndarray | None = None) -> float:
        """Total nodal force (elastic + every component, damping excluded) into ``f`` (zeroed here).

        When ``f_nc`` (n_nodes, 3) is given, it receives (zeroed first) the part of the force from
        non-conservative components (those without ``conservative = True``: fibers, contact), whose
        work the integrators account for. Returns the strain energy [J].
        """
        f[:] = 0.0
        W = self.elastic_forces(state.x, control, f)
        if f_nc is not None:
            f_nc[:] = 0.0
        for c in self.components:
            if f_nc is not None and not c.conservative:
                c.add_forces(self, state, control, f_nc)
            else:
                c.add_forces(self, state, control, f)
        if f_nc is not None:
            f += f_nc
        return W

    def potential_energy(self, state: State) -> dict:
        return {c.name: float(c.potential_energy(self, state)) for c in self.components}

    # ------------------------------------------------------------ tangent
    def element_tangent(self, x: np.ndarray, control: Control) -> sp.csr_matrix:
        """The element blocks' stiffness d^2W/dx^2 (3n, 3n) [N/m] at positions x (n, 3), node-major dofs."""
        n3 = 3 * self.n_nodes
        K = None  # the first block's matrix itself (a sum with an empty one gave its entries unchanged)
        for b in self.blocks:
            Kb = b.tangent(x, control.element_scale[b.offset:b.offset + b.n_elements])
            K = Kb if K is None else K + Kb
        return sp.csr_matrix((n3, n3)) if K is None else K.tocsr()

    def component_tangent(self, state: State, control: Control) -> sp.csr_matrix:
        """The force components' stiffness -df/dx (3n, 3n) [N/m] (elements excluded)."""
        n3 = 3 * self.n_nodes
        rows, cols, vals = [], [], []
        for c in self.components:
            c.add_tangent(self, state, control, rows, cols, vals)
        if not rows:
            return sp.csr_matrix((n3, n3))
        return sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(n3, n3)).tocsr()

    def tangent(self, state: State, control: Control) -> sp.csr_matrix:
        """Tangent stiffness K = -df/dx (3n, 3n) [N/m] of :meth:`forces` at ``state``: the element
        blocks plus every component's ``add_tangent`` (springs, fibers, contact); dof 3 i + k."""
        return (self.element_tangent(state.x, control) + self.component_tangent(state, control)).tocsr()

    def min_jacobian(self, x: np.ndarray) -> tuple[float, int]:
        """Smallest J = det F over every block's quadrature points and its model-wide cell index."""
        best, idx = np.inf, -1
        for b in self.blocks:
            J = b.jacobians(x)  # (ne,) minimum J per element
            if len(J):
                i = int(np.argmin(J))
                if J[i] < best:
                    best, idx = float(J[i]), b.offset + i
        return best, idx
