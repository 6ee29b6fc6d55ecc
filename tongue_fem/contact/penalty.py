"""The penalty stiffness of a contact pair, ANSYS's FKN logic.

k_i = FKN x A_i x mean_e(s_e E_e / h_e)  [N/m]

with A_i the node's tributary area on the pair's contact surface (a quarter of each boundary quad, a
third of each boundary triangle of ``model.mesh.boundary_faces()`` whose nodes all belong to the
pair; nodes with no such face use mean_e V_e / (4 h_e)), and, over the elements e that contain the
node, E_e the small-strain Young modulus of the element's material
(``material.young_modulus_small_strain``), s_e the control's ``element_scale`` (activation stiffening; ``follow_activation=True``) and
h_e = ``block.char_length`` the element's thickness. For a cube of edge h this is FKN E h, ANSYS's
default for a solid underlying element. ``ContactPair(stiffness=...)`` overrides it [N/m].

The element data of each pair depend on the model only: they are derived at the first use and
kept (not run state).
"""
from __future__ import annotations

import numpy as np

from . import _kernels as CK


class PenaltyStiffness:
    """k_i of every pair of a contact for a control (module docstring).

    pairs : list of ContactPair; follow_activation : bool, k follows ``control.element_scale``.
    """

    def __init__(self, pairs, follow_activation: bool = True):
        self.pairs = pairs
        self.follow_activation = bool(follow_activation)
        self._stiff_data = None
        self._stiff_model = None
        self._bfaces = None
        self._bfaces_model = None
        self._all = None  # the derived pairs' data concatenated (stiffness_all)

    def __setstate__(self, d):
        # one pickled before the per-node fkn (and the concatenated data) derives its data again
        self.__dict__.update(d)
        if any(e is not None and "fkn" not in e for e in self._stiff_data or ()):
            self._stiff_data = None
        if "_all" not in d or self._stiff_data is None:
            self._all = None

    def stiffness(self, model, control, i) -> np.ndarray:
        """(k,) [N/m] of pair i for ``control`` (passive if None)."""
        pair = self.pairs[i]
        if pair.stiffness is not None:
            return pair.stiffness
        self._prepare(model)
        return self._evaluate(self._stiff_data[i], control, (pair.name,))

    def stiffness_all(self, model, control) -> list:
        """[(k_i,) [N/m] of every pair] for ``control`` (passive if None): the values of
        :meth:`stiffness` pair by pair, the derived ones from one kernel call (fresh arrays)."""
        self._prepare(model)
        out = [p.stiffness for p in self.pairs]
        d = self._concatenated()
        if d is not None:
            k = self._evaluate(d, control, tuple(p.name for p in self.pairs if p.stiffness is None))
            for i, (a, b) in d["spans"].items():
                out[i] = k[a:b]
        return out

    def _evaluate(self, d, control, names) -> np.ndarray:
        scale = control.element_scale if (control is not None and self.follow_activation) else None
        has_scale = scale is not None and len(scale) > 0
        if has_scale:
            if not (isinstance(scale, np.ndarray) and scale.dtype == np.float64 and scale.flags.c_contiguous):
                scale = np.ascontiguousarray(scale, dtype=np.float64)
            if len(scale) <= d["max_cell"]:
                j = next(j for j, m in enumerate(d["max_cells"]) if len(scale) <= m)  # the first pair short of cells
                raise IndexError(f"contact pair {names[j]!r}: control.element_scale has {len(scale)} cells, "
                                 f"the pair's elements reach cell {d['max_cells'][j]}")
        else:
            scale = d["e_over_h"]  # not read
        # the kernel of fkn * area * (bincount(rows, e_over_h * scale[cells]) / count)
        k = np.empty(len(d["area"]))
        CK._penalty(d["rows"], d["cells"], d["e_over_h"], d["count"], d["area"], d["fkn"], scale, has_scale, k)
        return k

    def _prepare(self, model):
        if self._stiff_model is model and self._stiff_data is not None:
            return
        data = []
        blocks = model.blocks
        for pair in self.pairs:
            if pair.stiffness is not None:
                data.append(None)
                continue
            if not blocks:
                raise ValueError(f"contact pair {pair.name!r}: no element blocks to derive the penalty from; "
                                 f"give ContactPair(stiffness=...)")
            nodes = pair.nodes
            area_all = self._node_areas(model, nodes)
            nmax = max(int(nodes.max()) + 1, max(int(b.conn.max()) + 1 for b in blocks if len(b.conn)))
            local = np.full(nmax, -1, np.int64)
            local[nodes] = np.arange(len(nodes))
            rows, cells, e_over_h, vol_over_h = [], [], [], []
            for b in blocks:
                conn = np.asarray(b.conn)
                if not len(conn):
                    continue
                loc = local[conn]                   # (ne, npe)
                e_idx, _ = np.nonzero(loc >= 0)
                r = loc[loc >= 0]
                E = float(b.material.young_modulus_small_strain)
                h = np.asarray(b.char_length, float)[e_idx]
                rows.append(r)
                cells.append(int(b.offset) + e_idx)
                e_over_h.append(E / h)
                vol_over_h.append(np.asarray(b.volume0, float)[e_idx] / h)
            rows = np.concatenate(rows)
            cnt = np.bincount(rows, minlength=len(nodes)).astype(float)
            if np.any(cnt == 0):
                bad = int(nodes[np.argmax(cnt == 0)])
                raise ValueError(f"contact pair {pair.name!r}: node {bad} belongs to no element; give "
                                 f"ContactPair(stiffness=...)")
            vol_over_h = np.concatenate(vol_over_h)
            area = area_all[nodes] if area_all is not None else np.zeros(len(nodes))
            fallback = np.bincount(rows, vol_over_h, minlength=len(nodes)) / cnt / 4.0
            area = np.where(area > 0, area, fallback)
            cells = np.ascontiguousarray(np.concatenate(cells), dtype=np.int64)
            data.append({"rows": np.ascontiguousarray(rows, dtype=np.int64), "cells": cells,
                         "e_over_h": np.ascontiguousarray(np.concatenate(e_over_h), dtype=np.float64),
                         "count": cnt, "area": np.ascontiguousarray(area, dtype=np.float64),
                         "fkn": np.full(len(nodes), float(pair.fkn)), "max_cell": int(cells.max()),
                         "max_cells": (int(cells.max()),)})
        self._stiff_data = data
        self._stiff_model = model
        self._all = None

    def _concatenated(self):
        """The derived pairs' data concatenated for one kernel call (rows offset), or None."""
        if self._all is None:
            derived = [(i, d) for i, d in enumerate(self._stiff_data) if d is not None]
            if not derived:
                return None
            spans, start, rows = {}, 0, []
            for i, d in derived:
                spans[i] = (start, start + len(d["area"]))
                rows.append(d["rows"] + start)
                start += len(d["area"])
            cat = {key: np.ascontiguousarray(np.concatenate([d[key] for _, d in derived]))
                   for key in ("cells", "e_over_h", "count", "area", "fkn")}
            self._all = dict(cat, rows=np.concatenate(rows), spans=spans,
                             max_cell=max(d["max_cell"] for _, d in derived),
                             max_cells=tuple(d["max_cell"] for _, d in derived))
        return self._all

    def _node_areas(self, model, nodes):
        """(n_nodes,) tributary areas [m^2] from the boundary faces whose nodes all belong to ``nodes``."""
        mesh = model.mesh
        if mesh is None:
            return None
        if self._bfaces_model is not model:
            self._bfaces = mesh.boundary_faces()
            self._bfaces_model = model
        X = np.asarray(mesh.nodes, float)
        A = np.zeros(len(X))
        member = np.zeros(len(X), bool)
        member[nodes[nodes < len(X)]] = True
        bf = {key: f[np.all(member[f], axis=1)] for key, f in self._bfaces.items() if len(f)}
        q = bf.get("quad", np.zeros((0, 4), np.int64))
        if len(q):
            a, b, c, d = (X[q[:, i]] for i in range(4))
            ar = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1) + 0.5 * np.linalg.norm(np.cross(c - a, d - a), axis=1)
            np.add.at(A, q.ravel(), np.repeat(ar / 4.0, 4))
        t = bf.get("tri", np.zeros((0, 3), np.int64))
        if len(t):
            a, b, c = (X[t[:, i]] for i in range(3))
            ar = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
            np.add.at(A, t.ravel(), np.repeat(ar / 3.0, 3))
        return A
