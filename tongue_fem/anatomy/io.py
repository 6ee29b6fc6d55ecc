"""Save / load an :class:`Anatomy` as one compressed ``.npz`` (the built-in tongue files in ``data/``)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..mesh import Mesh
from .model import Anatomy, AnatomyError, Muscle, SpringSet, TargetSurface

FORMAT = "tongue_fem.anatomy/1"


def anatomy_to_arrays(an: Anatomy) -> dict:
    """Flat dict of arrays (npz keys) describing ``an`` exactly."""
    m = an.mesh
    out = {"format": np.array(FORMAT), "nodes": m.nodes, "source": np.array(an.source),
           "info": np.array(json.dumps(an.info, sort_keys=True)),
           "tissue_density": np.array(an.tissue_density), "hyoid_density": np.array(an.hyoid_density),
           "rigid_nodes": an.rigid_nodes, "fixed_nodes": an.fixed_nodes}
    for c, conn in m.cells.items():
        out[f"cells/{c}"] = conn
    for k, v in m.node_sets.items():
        out[f"node_sets/{k}"] = v
    for k, d in m.cell_sets.items():
        for c, v in d.items():
            out[f"cell_sets/{k}/{c}"] = v
    out["muscle_names"] = np.array([mu.name for mu in an.muscles])
    for mu in an.muscles:
        p = f"muscles/{mu.name}/"
        out[p + "meta"] = np.array(json.dumps({"group": mu.group, "side": mu.side, "rho": mu.rho}))
        out[p + "cells"] = mu.cells
        out[p + "fiber_nodes"] = np.concatenate(mu.fibers) if mu.fibers else np.zeros(0, np.int64)
        out[p + "fiber_offsets"] = np.cumsum([0] + [len(f) for f in mu.fibers]).astype(np.int64)
        out[p + "rest_lengths"] = mu.rest_lengths
        out[p + "weights"] = mu.weights
    s = an.springs
    out.update({"springs/node": s.node, "springs/anchor": s.anchor, "springs/other_node": s.other_node,
                "springs/stiffness": s.stiffness, "springs/rest_length": s.rest_length,
                "springs/names": np.array(s.names)})
    for k, t in an.surfaces.items():
        out[f"surfaces/{k}/vertices"] = t.vertices
        out[f"surfaces/{k}/triangles"] = t.triangles
    for k, v in an.contact_nodes.items():
        out[f"contact_nodes/{k}"] = v
    return out


def anatomy_from_arrays(z) -> Anatomy:
    """Inverse of :func:`anatomy_to_arrays` (z: a mapping of npz keys to arrays)."""
    if str(z["format"]) != FORMAT:
        raise AnatomyError(f"unknown anatomy file format {z['format']!r}, expected {FORMAT}")
    keys = list(z.keys())
    cells = {k.split("/")[1]: z[k] for k in keys if k.startswith("cells/")}
    node_sets = {k.split("/", 1)[1]: z[k] for k in keys if k.startswith("node_sets/")}
    cell_sets: dict = {}
    for k in keys:
        if k.startswith("cell_sets/"):
            _, name, c = k.split("/")
            cell_sets.setdefault(name, {})[c] = z[k]
    mesh = Mesh(z["nodes"], cells, node_sets=node_sets, cell_sets=cell_sets)
    muscles = []
    for name in [str(n) for n in z["muscle_names"]]:
        p = f"muscles/{name}/"
        meta = json.loads(str(z[p + "meta"]))
        fn, off = z[p + "fiber_nodes"], z[p + "fiber_offsets"]
        fibers = [fn[off[i]:off[i + 1]] for i in range(len(off) - 1)]
        muscles.append(Muscle(name, meta["group"], meta["side"], z[p + "cells"], fibers, z[p + "rest_lengths"],
                              z[p + "weights"], float(meta["rho"])))
    springs = SpringSet(z["springs/node"], z["springs/anchor"], z["springs/other_node"], z["springs/stiffness"],
                        z["springs/rest_length"], [str(n) for n in z["springs/names"]])
    surfaces = {}
    for k in keys:
        if k.startswith("surfaces/") and k.endswith("/vertices"):
            name = k.split("/")[1]
            surfaces[name] = TargetSurface(name, z[k], z[f"surfaces/{name}/triangles"])
    contact = {k.split("/", 1)[1]: z[k] for k in keys if k.startswith("contact_nodes/")}
    return Anatomy(mesh, muscles, springs, surfaces, contact, z["rigid_nodes"], z["fixed_nodes"],
                   float(z["tissue_density"]), float(z["hyoid_density"]), str(z["source"]), json.loads(str(z["info"])))


def save_anatomy(an: Anatomy, path) -> None:
    """Write ``an`` to a compressed ``.npz`` file."""
    np.savez_compressed(str(path), **anatomy_to_arrays(an))


def read_anatomy(path) -> Anatomy:
    """Read an ``.npz`` written by :func:`save_anatomy`."""
    try:
        with np.load(str(path), allow_pickle=False) as z:
            return anatomy_from_arrays({k: z[k] for k in z.files})
    except (OSError, KeyError, ValueError) as exc:
        raise AnatomyError(f"cannot read anatomy file {path}: {exc}") from exc
