"""[contact]: the contact component, from the anatomy's surfaces and the scene's own targets."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from ..errors import SceneError
from ..scene import select_nodes


def _scene_target(cfg, s):
    """A [contact.surfaces.NAME] target: plane, sphere or a surface-mesh file."""
    from .. import contact as C

    if s["type"] == "plane":
        return C.Plane(s["point"], s["normal"])
    if s["type"] == "sphere":
        return C.Sphere(s["center"], s["radius"])
    target = C.TriangleSurface.from_file(Path(cfg.base_dir) / s["file"], scale=s.get("scale", 1.0))
    return target.flipped() if s.get("flip", False) else target


def _pair_sources(cfg, mesh, anatomy, targets=None) -> list:
    """[(name, target, contact nodes)] of the [contact] pairs, in order (fixed nodes not removed).

    targets : {pair name: target} memo, filled here with the targets made (None: none kept). The
    targets depend on neither the node positions nor the fixed nodes, so
    :func:`~tongue_fem.build.build_model` passes one dict to :func:`adjust_to_touch` and
    :func:`contact` and each surface is set up once (checks and grid, ~10 ms each).
    """
    from .. import contact as C

    c = cfg["contact"]
    targets = {} if targets is None else targets
    out = []
    for name in c["pairs"]:
        if name in c["surfaces"]:
            if name not in targets:
                targets[name] = _scene_target(cfg, c["surfaces"][name])
            target = targets[name]
            nodes = select_nodes(c["nodes"], mesh, cfg.source, "contact") if c["nodes"] is not None else mesh.boundary_nodes()
        elif anatomy is not None and name in anatomy.surfaces:
            if name not in targets:
                s = anatomy.surfaces[name]
                targets[name] = C.TriangleSurface(s.vertices, s.triangles, name=name)
            target = targets[name]
            nodes = anatomy.contact_nodes[name]
        else:
            known = sorted(c["surfaces"]) + (sorted(anatomy.surfaces) if anatomy is not None else [])
            raise SceneError(f"{cfg.source}: [contact] pairs: unknown pair {name!r}; known: {known}")
        out.append((name, target, np.asarray(nodes, np.int64)))
    return out


def adjust_to_touch(cfg, mesh, anatomy, targets=None):
    """(mesh, anatomy, report) with [contact] initial_penetration = "adjust" applied
    (targets: the memo of :func:`_pair_sources`, None: none kept).

    "adjust" (ANSYS' "adjust to touch"): every contact node that starts inside its pair's target
    (an active contact gap < 0 at the reference positions) is moved onto the target, to its
    closest point, before anything is built from the node positions, so the model starts
    touching, stress-free, instead of with a spurious contact load at t = 0. The fibers' rest
    lengths and weights and the springs' rest lengths are recomputed from the moved nodes.
    "keep" (default) returns the inputs unchanged. ``report``: {pair: {"n_penetrating",
    "max_penetration_m", "n_moved", "max_move_m"}} measured at the reference positions (for
    summary.json and ``info``), empty without [contact].
    """
    if not cfg.has("contact"):
        return mesh, anatomy, {}
    mode = cfg["contact"]["initial_penetration"]
    X = np.array(mesh.nodes, dtype=np.float64, copy=True)
    report = {}
    moved = np.zeros(len(X), bool)
    for name, target, nodes in _pair_sources(cfg, mesh, anatomy, targets):
        q = target.query(X[nodes])
        pen = np.isfinite(q.gap) & (q.gap < 0.0)
        r = {"mode": mode, "n_penetrating": int(pen.sum()),
             "max_penetration_m": float(-q.gap[pen].min()) if pen.any() else 0.0, "n_moved": 0, "max_move_m": 0.0}
        if mode == "adjust" and pen.any():
            idx = nodes[pen]
            X[idx] = q.closest[pen]
            moved[idx] = True
            r.update(n_moved=int(pen.sum()), max_move_m=float(-q.gap[pen].min()))
        report[name] = r
    if not moved.any():
        return mesh, anatomy, report
    new_mesh = replace(mesh, nodes=X)
    if anatomy is None:
        return new_mesh, None, report
    return new_mesh, _anatomy_at(anatomy, new_mesh, moved), report


def _anatomy_at(anatomy, mesh, moved):
    """The anatomy on ``mesh`` (moved nodes): fiber rest lengths, weights (w_i = l_i / the longest
    of the muscle's group, as :func:`~tongue_fem.anatomy.model.build_muscles`) and the springs'
    rest lengths of the moved geometry."""
    from ..anatomy.model import fiber_lengths

    lengths = [fiber_lengths(mesh.nodes, m.fibers) for m in anatomy.muscles]
    longest = {}
    for m, L in zip(anatomy.muscles, lengths):
        if len(L):
            longest[m.group] = max(longest.get(m.group, 0.0), float(np.max(L)))
    muscles = [replace(m, rest_lengths=L, weights=L / longest[m.group] if len(L) else L)
               for m, L in zip(anatomy.muscles, lengths)]
    sp = anatomy.springs
    rest = sp.rest_length.copy()
    other = np.where(sp.other_node >= 0, sp.other_node, 0)
    ends = np.where((sp.other_node >= 0)[:, None], mesh.nodes[other], sp.anchor)
    hit = moved[sp.node] | ((sp.other_node >= 0) & moved[other])
    rest[hit] = np.linalg.norm(mesh.nodes[sp.node[hit]] - ends[hit], axis=1)
    return replace(anatomy, mesh=mesh, muscles=muscles, springs=replace(sp, rest_length=rest))


def contact(cfg, mesh, anatomy, fixed, targets=None):
    """The Contact component of [contact] (None without the section). A pair is a scene surface
    (its nodes: [contact] nodes, default the boundary) or an anatomy surface (its contact nodes);
    fixed nodes are left out. targets: the memo of :func:`_pair_sources` (None: none kept)."""
    if not cfg.has("contact"):
        return None
    from .. import contact as C

    c = cfg["contact"]
    src = cfg.source
    pairs = []
    npairs = len(c["pairs"])
    fkn = c["fkn"] if isinstance(c["fkn"], (list, tuple)) else [c["fkn"]] * npairs
    ftoln = c["ftoln"] if isinstance(c["ftoln"], (list, tuple)) else [c["ftoln"]] * npairs
    for i, (name, target, nodes) in enumerate(_pair_sources(cfg, mesh, anatomy, targets)):
        nodes = nodes[~fixed[nodes]]
        if len(nodes) == 0:
            raise SceneError(f"{src}: [contact] pairs: pair {name!r} has no free contact node (all are fixed)")
        pairs.append(C.ContactPair(name, nodes, target, fkn=fkn[i], ftoln=ftoln[i], friction=c["friction"]))
    return C.Contact(pairs, al_update=c["al_update"], al_relaxation=c["al_relaxation"], gate=c["gate"],
                     al_release=c["al_release"])
