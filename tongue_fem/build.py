"""Scene config -> Model, integrator and run settings, building only what the scene names.

One pure builder per scene section returns its piece (:mod:`tongue_fem.builders`: ``mesh``: the
mesh, anatomy, material and element blocks; ``mass``: the lumped mass and the hyoid's rigid body;
``constraints``: fixed and prescribed nodes; ``loads``: gravity, nodal loads, the hyoid's springs;
``contact`` also moves initially penetrating contact nodes onto their targets ([contact]
initial_penetration = "adjust", reported in ``Built.report``);
``muscles``: fibers and controller; ``contact``; ``integrator``: the integrator and the run
settings); :func:`build_model` puts them together with a single ``Model(...)``, which nothing
changes afterwards. A stress-free reference ([mesh] reference, :mod:`tongue_fem.prestress`) goes
to the element blocks, the springs and the fibers; the mesh's positions stay the initial ones.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .build_errors import scene_keys
from .builders import constraints as _constraints
from .builders import contact as _contact
from .builders import loads as _loads
from .builders import mass as _mass
from .builders import mesh as _mesh
from .builders import muscles as _muscles
from .builders.integrator import make_integrator, run_settings
from .errors import SceneError
from .model import Model, RayleighDamping
from .scene import SceneConfig, load_scene
from .simulation import RunSettings

__all__ = ["Built", "build_model", "make_integrator", "run_settings"]


@dataclass
class Built:
    """What a scene builds: the model, its integrator, the run settings and the anatomy (if any)."""

    config: SceneConfig
    model: Model
    integrator: object
    anatomy: object = None
    settings: RunSettings = None
    tongue_cell_set: str | None = None
    report: dict = field(default_factory=dict)  # what the build changed: {"initial_penetration": {pair: ...}}


def load_geometry(config, overrides=None):
    """(mesh, anatomy) of a scene as :func:`build_model` makes them: loaded, then [contact]
    initial_penetration applied (adjust to touch); for callers that build one scene many times
    (the unloading), whose imaged positions are then those the runs start from."""
    cfg = load_scene(config, overrides)
    mesh, anatomy = _mesh.load_mesh(cfg)
    with scene_keys(cfg.source, "contact"):
        mesh, anatomy, _ = _contact.adjust_to_touch(cfg, mesh, anatomy)
    return mesh, anatomy


def build_model(config, overrides=None, *, reference=None, geometry=None) -> Built:
    """Build the Model, integrator and settings for a scene (path, dict or SceneConfig).

    reference : (n_nodes, 3) [m] stress-free positions replacing the scene's [mesh] reference
        (:mod:`tongue_fem.prestress`; None: the key's file, else the mesh's positions)
    geometry : (mesh, anatomy) already made for this scene by :func:`load_geometry` (the
        unloading iterations rebuild the model from it without reading the files again), used as
        given; None: loaded here (and adjusted to touch when [contact] says so)
    """
    cfg = load_scene(config, overrides)
    targets = {}  # the contact targets, made once for adjust_to_touch and contact
    if geometry is None:
        mesh, anatomy = _mesh.load_mesh(cfg)
        with scene_keys(cfg.source, "contact"):
            mesh, anatomy, penetration = _contact.adjust_to_touch(cfg, mesh, anatomy, targets)
    else:  # as the caller made it: load_geometry (loaded and adjusted to touch once)
        (mesh, anatomy), penetration = geometry, {}
    if cfg.has("hyoid") and anatomy is None:
        raise SceneError(f"{cfg.source}: [hyoid] needs an anatomical mesh source (builtin:tongue or icp:<dir>)")
    if reference is None:
        X0 = _mesh.stress_free_positions(cfg, mesh)
        ref_where = f"{cfg.source}: [mesh] reference = {cfg['mesh']['reference']!r}"
    else:
        X0 = np.ascontiguousarray(reference, np.float64)
        ref_where = f"{cfg.source}: the stress-free positions given to build_model"
        if X0.shape != (mesh.n_nodes, 3) or not np.isfinite(X0).all():
            raise ValueError(f"{ref_where} must be finite, shape ({mesh.n_nodes}, 3); got {X0.shape}")
    law = _mesh.material(cfg)
    blocks, added = _mesh.element_blocks(cfg, mesh, anatomy, law, X0)
    with scene_keys(cfg.source, "hyoid"):
        mass, rigid_bodies = _mass.hyoid_body(cfg, mesh, anatomy, _mass.lumped_mass(blocks, mesh.n_nodes))
    fixed, fixed_dofs, prescribed = _constraints.constraints(cfg, mesh, anatomy, mass, rigid_bodies)
    if X0 is not None:
        from .prestress.reference import check_constraints

        check_constraints(X0, mesh.nodes, fixed_dofs, rigid_bodies, ref_where)
    g = _loads.gravity_vector(cfg)
    components = _loads.hyoid_springs(cfg, mesh, anatomy, X0)
    if g is not None:
        from .loads import Gravity

        components.append(Gravity(g))
    components += _loads.nodal_loads(cfg, mesh, mass)
    with scene_keys(cfg.source, "muscles"):
        muscles, fibers, controller = _muscles.muscles(cfg, anatomy, mesh.nodes, law, X0)
    if fibers is not None:
        components.append(fibers)
    with scene_keys(cfg.source, "contact"):
        contact = _contact.contact(cfg, mesh, anatomy, fixed, targets)
    if contact is not None:
        components.append(contact)
    d = cfg["damping"]
    model = Model(mesh=mesh, blocks=blocks, mass=mass, fixed=fixed, components=components, rigid_bodies=rigid_bodies,
                  damping=RayleighDamping(d["alpha"], d["beta"], d["beta_treatment"]),
                  gravity=g if g is not None else np.zeros(3),
                  muscles=muscles, controller=controller, added_mass=added,
                  n_fibers=fibers.n_fibers if fibers is not None else 0, prescribed=prescribed, fixed_dofs=fixed_dofs,
                  reference=X0)
    with scene_keys(cfg.source, "fixed", "prescribed", "hyoid", "time"):  # e.g. a node both fixed and rigid
        integrator = make_integrator(cfg, model)
    tongue_set = "tongue" if "tongue" in mesh.cell_sets else None
    return Built(cfg, model, integrator, anatomy, run_settings(cfg), tongue_set, {"initial_penetration": penetration})
