"""The lumped mass, and [hyoid]'s rigid body (the hyoid and the tongue's insertion nodes)."""
from __future__ import annotations

import numpy as np

from .._sets import unique
from ..model import RigidBody
from .mesh import hyoid_cells


def lumped_mass(blocks, n_nodes: int) -> np.ndarray:
    """(n_nodes,) [kg], the blocks' row-sum lumped mass (mass scaling included)."""
    mass = np.zeros(n_nodes)
    for b in blocks:
        mass += b.lumped_mass(n_nodes)
    return mass


def hyoid_body(cfg, mesh, anatomy, mass) -> tuple[np.ndarray, list]:
    """(mass with the hyoid's, rigid bodies): with [hyoid], the hyoid's tet4 cells get the
    scene's hyoid mass (spread by volume) and, with the insertion nodes, form one rigid body."""
    cells = hyoid_cells(mesh, anatomy)
    if not (cfg.has("hyoid") and anatomy is not None and len(cells)):
        return mass, []
    from ..anatomy.geometry import tet4_volumes

    mass = mass.copy()
    tets = mesh.cells["tet4"][cells]
    vol = tet4_volumes(mesh.nodes, tets)
    dens = cfg["hyoid"]["mass"] / vol.sum()
    np.add.at(mass, tets.ravel(), np.repeat(dens * vol / 4.0, 4))
    rigid = unique(np.concatenate([anatomy.rigid_nodes, mesh.node_sets.get("hyoid", np.zeros(0, np.int64))]))
    return mass, [RigidBody.from_nodes("hyoid", rigid, mesh.nodes, mass)]
