"""A rigid triangulated surface with closest-point queries: :class:`TriangleSurface`.

The package's one closest-point code: the contact targets (``tongue_fem.contact``) and the anatomy
(orienting the ICP shells, measuring penetrations) use it. ``query(points)`` gives, per point, the
signed gap [m] (positive on the allowed side, ``+inf`` out of reach), the unit gradient of the gap
(``normal``), the closest point, a ``status`` (0 far / out of reach, 1 active, 2 outside the
footprint of an open surface, 3 deeper than ``max_depth`` behind the surface) and the closest
triangle; ``signed_distance(points)`` the plain signed distance to the whole surface.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from . import _surface_kernels as K


class OrientationError(InputError):
    """A triangle surface is not consistently oriented; ``triangle`` names the offending triangle."""

    def __init__(self, message: str, triangle: int = -1):
        super().__init__(message)
        self.triangle = triangle


@dataclass
class Query:
    """Result of a target query for k points (see the module docstring)."""

    gap: np.ndarray       # (k,) [m]
    normal: np.ndarray    # (k, 3)
    closest: np.ndarray   # (k, 3) [m]
    status: np.ndarray    # (k,) int64
    triangle: np.ndarray  # (k,) int64


class QueryCache:
    """Per-point memory of the last full grid search of k points (see ``TriangleSurface.query``):
    position p0 (k, 3) [m], grid cell (k,) (-1: none yet), the ``keep`` closest triangles of the
    cell (k, keep) (-1 padded) and their distances (k, keep) [m], the distance of the next closest
    one (k,) [m]; ``stats`` (2,) int64
    counts the queries answered from it and the full searches. Plain arrays: a run memory copies
    and pickles it."""

    def __init__(self, k: int, keep: int = 8):
        self.p0 = np.zeros((k, 3))
        self.cell = np.full(k, -1, np.int64)
        self.triangle = np.full((k, int(keep)), -1, np.int64)
        self.distance = np.full((k, int(keep)), np.inf)  # theirs at p0 [m], ascending
        self.next = np.zeros(k)
        self.stats = np.zeros(2, np.int64)

    def __len__(self) -> int:
        return len(self.cell)


def as_points(points) -> np.ndarray:
    p = np.ascontiguousarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (k, 3), got {p.shape}")
    return p


class TriangleSurface:
    """A rigid triangulated surface (closed or open shell); the side its normals point to is allowed.

    Parameters
    ----------
    vertices : (nv, 3) [m]
    triangles : (nt, 3) int64, right-hand normals point to the allowed side (for a closed surface:
        outward, so the outside is allowed)
    name : str
    cutoff : float [m], search radius on the allowed side: points farther than this get gap = +inf
        (status 0). Default 3 mm.
    max_depth : float [m], penetrations deeper than this are ignored (gap = +inf, status 3): a node
        that far behind a thin shell (the palate) is taken to be on the other side of it, not in
        contact. Default 2 mm; must not exceed ``cutoff``.
    cell_size : float [m] or None, edge of the cubic grid cells (default: max(cutoff, median edge
        length), raised so the grid has at most 2e6 cells)
    check : bool, check that the triangles are consistently oriented across shared edges (raises
        :class:`OrientationError` naming a triangle) and, for a closed surface, that the enclosed
        volume is positive (outward normals)

    Notes
    -----
    *Sign.* The closest point is found with Ericson's closest-point-on-triangle test; the sign of
    the gap is that of (p - q) . n_feature with n_feature the angle-weighted pseudo-normal of the
    closest feature (face normal inside a face, mean of the two face normals on an edge,
    angle-weighted vertex normal at a vertex; Baerentzen & Aanaes 2005), which gives the right sign
    at edges and vertices too and does not depend on which of several equally close triangles is
    picked.

    *Open surfaces.* A point is active only when its closest point lies inside the surface (not on a
    boundary edge or vertex: status 2, gap = +inf otherwise), within ``cutoff`` on the allowed
    side, and no deeper than ``max_depth`` behind it (status 3 otherwise). So a node behind a thin
    shell is pushed out toward the allowed side only if it is less than ``max_depth`` behind it.

    *Search.* A uniform grid of cubic cells is built once over the surface's bounding box grown by
    ``radius = max(cutoff, max_depth)``; each triangle is listed in every cell its bounding box,
    grown by ``radius``, overlaps. A query locates the point's cell (O(1); outside the grid: +inf at
    once) and evaluates the closest point to the m_c triangles listed in that cell only: cost
    O(m_c), m_c ~ (cell_size + 2 radius + edge length)^2 / triangle area, independent of the
    number of triangles. Results equal the brute-force search for every point within ``radius``.
    """

    def __init__(self, vertices, triangles, name: str = "surface", cutoff: float = 3e-3,
                 max_depth: float = 2e-3, cell_size: float | None = None, check: bool = True):
        self.vertices = np.ascontiguousarray(vertices, dtype=np.float64)
        self.triangles = np.ascontiguousarray(triangles, dtype=np.int64)
        self.name = name
        if self.vertices.ndim != 2 or self.vertices.shape[1] != 3:
            raise ValueError(f"surface {name!r}: vertices must have shape (nv, 3), got {self.vertices.shape}")
        if self.triangles.ndim != 2 or self.triangles.shape[1] != 3 or len(self.triangles) == 0:
            raise ValueError(f"surface {name!r}: triangles must have shape (nt, 3), nt > 0, got {self.triangles.shape}")
        nv = len(self.vertices)
        if self.triangles.min() < 0 or self.triangles.max() >= nv:
            bad = int(np.argmax((self.triangles < 0).any(1) | (self.triangles >= nv).any(1)))
            raise ValueError(f"surface {name!r}: triangle {bad} references a vertex outside 0..{nv - 1}")
        self.cutoff = float(cutoff)
        self.max_depth = float(max_depth)
        if not (self.cutoff > 0 and 0 <= self.max_depth <= self.cutoff):
            raise ValueError(f"surface {name!r}: need cutoff > 0 and 0 <= max_depth <= cutoff, got "
                             f"cutoff={cutoff}, max_depth={max_depth}")
        self._geometry()
        if check:
            self.check_consistency()
            if self.closed and self.volume() <= 0:
                raise OrientationError(f"surface {name!r} is closed but its normals point inward (volume "
                                       f"{self.volume():.3e} m^3 <= 0); use .flipped()", 0)
        self._build_grid(cell_size)

    # ------------------------------------------------------------ construction
    @classmethod
    def from_file(cls, path, scale: float = 1.0, name: str | None = None, **kwargs) -> "TriangleSurface":
        """Read any surface file meshio can read (triangles; quads are split in two).

        scale : factor applied to the coordinates (e.g. 1e-3 for files in mm).
        """
        from .mesh import MeshError, read_meshio

        m = read_meshio(path, "surface")
        tris = []
        for block in m.cells:
            if block.type == "triangle":
                tris.append(np.asarray(block.data, np.int64))
            elif block.type == "quad":
                q = np.asarray(block.data, np.int64)
                tris.append(np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]]))
        if not tris:
            raise MeshError(f"surface file {path} holds no triangle or quad cells")
        pts = np.asarray(m.points, np.float64)
        if pts.shape[1] == 2:
            pts = np.column_stack([pts, np.zeros(len(pts))])
        return cls(pts * float(scale), np.concatenate(tris), name or Path(path).stem, **kwargs)

    @classmethod
    def from_target(cls, target, name: str, **kwargs) -> "TriangleSurface":
        """From any object with ``vertices`` (nv, 3) and ``triangles`` (nt, 3) (anatomy's TargetSurface)."""
        return cls(target.vertices, target.triangles, name, **kwargs)

    def flipped(self) -> "TriangleSurface":
        """The same surface with every triangle reversed (the other side allowed)."""
        return TriangleSurface(self.vertices, self.triangles[:, ::-1], self.name, self.cutoff, self.max_depth,
                               self.cell_size)

    @property
    def n_faces(self) -> int:
        return int(len(self.triangles))

    def _geometry(self):
        V, T = self.vertices, self.triangles
        a, b, c = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
        cr = np.cross(b - a, c - a)
        area2 = np.linalg.norm(cr, axis=1)
        if np.any(area2 <= 0):
            bad = int(np.argmax(area2 <= 0))
            raise ValueError(f"surface {self.name!r}: triangle {bad} is degenerate (zero area)")
        self.face_normals = cr / area2[:, None]
        self.areas = 0.5 * area2
        # edges: (nt, 3, 2) vertex pairs, edge e = (T[e], T[(e+1)%3])
        E = np.stack([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]], axis=1)
        key = np.sort(E.reshape(-1, 2), axis=1)
        uniq, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
        inv = inv.ravel()
        if np.any(cnt > 2):
            e = int(np.flatnonzero(cnt > 2)[0])
            t = int(np.flatnonzero(inv == e)[0] // 3)
            raise OrientationError(f"surface {self.name!r}: edge {tuple(uniq[e])} is shared by {cnt[e]} "
                                   f"triangles (non-manifold), e.g. triangle {t}", t)
        self._edge_id = inv.reshape(-1, 3)
        self._edges_directed = E
        self._edge_count = cnt
        en = np.zeros((len(uniq), 3))
        np.add.at(en, inv, np.repeat(self.face_normals, 3, axis=0))
        en /= np.maximum(np.linalg.norm(en, axis=1), 1e-300)[:, None]
        self.edge_normals = np.ascontiguousarray(en[self._edge_id])          # (nt, 3, 3)
        self.edge_boundary = np.ascontiguousarray(cnt[self._edge_id] == 1)   # (nt, 3)
        # angle-weighted vertex pseudo-normals
        vn = np.zeros_like(V)
        for k in range(3):
            u = V[T[:, (k + 1) % 3]] - V[T[:, k]]
            w = V[T[:, (k + 2) % 3]] - V[T[:, k]]
            cosang = np.einsum("ij,ij->i", u, w) / (np.linalg.norm(u, axis=1) * np.linalg.norm(w, axis=1))
            ang = np.arccos(np.clip(cosang, -1.0, 1.0))
            np.add.at(vn, T[:, k], ang[:, None] * self.face_normals)
        vn /= np.maximum(np.linalg.norm(vn, axis=1), 1e-300)[:, None]
        self.vertex_normals = np.ascontiguousarray(vn)
        vb = np.zeros(len(V), bool)
        bnd_edges = uniq[cnt == 1]
        vb[bnd_edges.ravel()] = True
        self.vertex_boundary = vb
        self.closed = bool(np.all(cnt == 2))
        lens = np.linalg.norm(V[E[:, :, 1]] - V[E[:, :, 0]], axis=2)
        self.median_edge = float(np.median(lens))

    def _build_grid(self, cell_size):
        r = max(self.cutoff, self.max_depth)
        self.radius = r
        lo = self.vertices.min(0) - r * (1 + 1e-9)
        hi = self.vertices.max(0) + r * (1 + 1e-9)
        h = float(cell_size) if cell_size else max(r, self.median_edge)
        while np.prod(np.ceil((hi - lo) / h)) > 2e6:
            h *= 1.25
        dims = np.maximum(np.ceil((hi - lo) / h).astype(np.int64), 1)
        counts = np.zeros(int(np.prod(dims)), np.int64)
        K._grid_count(self.vertices, self.triangles, lo, h, dims, r, counts)
        start = np.zeros(len(counts) + 1, np.int64)
        np.cumsum(counts, out=start[1:])
        items = np.empty(int(start[-1]), np.int64)
        K._grid_fill(self.vertices, self.triangles, lo, h, dims, r, start, items)
        self.cell_size, self.grid_origin, self.grid_dims = h, lo, dims
        self._start, self._items = start, items
        nonempty = counts[counts > 0]
        self.grid_stats = {"cells": int(len(counts)), "entries": int(len(items)),
                           "mean_tris_per_nonempty_cell": float(nonempty.mean()) if len(nonempty) else 0.0,
                           "max_tris_per_cell": int(counts.max()) if len(counts) else 0}

    # ------------------------------------------------------------ checks
    def check_consistency(self) -> None:
        """Raise :class:`OrientationError` unless every shared edge is traversed in opposite directions.

        The triangles of each connected piece are compared with the orientation of the piece's
        majority; the message names the (first) triangle that disagrees.
        """
        T = self.triangles
        nt = len(T)
        E = self._edges_directed.reshape(-1, 2)
        eid = self._edge_id.ravel()
        order = np.argsort(eid, kind="stable")
        se = eid[order]
        # an edge has at most two uses (_geometry); when no shared edge runs the same way in both,
        # the walk below flips nothing and raises nothing: skip it (the usual, consistent case)
        twin = np.flatnonzero(se[1:] == se[:-1])
        if not np.any(E[order[twin], 0] == E[order[twin + 1], 0]):
            return
        pair_start = np.flatnonzero(np.r_[True, se[1:] != se[:-1]])
        # neighbours through interior edges, with "same direction" flag (inconsistent pair)
        nbr = [[] for _ in range(nt)]
        for s in pair_start:
            if s + 1 < len(se) and se[s + 1] == se[s]:
                i, j = order[s], order[s + 1]
                ti, tj = i // 3, j // 3
                same = bool(E[i, 0] == E[j, 0])
                nbr[ti].append((tj, same))
                nbr[tj].append((ti, same))
        flip = np.full(nt, -1, np.int64)
        for seed in range(nt):
            if flip[seed] >= 0:
                continue
            flip[seed] = 0
            comp = [seed]
            stack = [seed]
            while stack:
                t = stack.pop()
                for u, same in nbr[t]:
                    want = flip[t] ^ int(same)
                    if flip[u] < 0:
                        flip[u] = want
                        comp.append(u)
                        stack.append(u)
                    elif flip[u] != want:
                        raise OrientationError(f"surface {self.name!r} is not orientable (a Moebius-like "
                                               f"loop through triangles {t} and {u})", int(u))
            comp = np.asarray(comp)
            f = flip[comp]
            if f.any() and not f.all():
                minority = comp[f == (1 if f.sum() * 2 <= len(f) else 0)]
                bad = int(minority.min())
                raise OrientationError(
                    f"surface {self.name!r}: triangle {bad} is flipped relative to its neighbours "
                    f"({len(minority)} of {len(comp)} triangles of its piece disagree with the others)", bad)

    def check_orientation(self, points_on_allowed_side) -> None:
        """Raise :class:`OrientationError` if any of the given points lies on the forbidden side.

        points_on_allowed_side : (k, 3) [m], points known to be on the allowed side (e.g. tongue
        nodes at rest for a palate); the test uses the exact signed distance (no cutoff), the
        triangle named is the closest one to the first wrong point.
        """
        p = as_points(points_on_allowed_side)
        q = self.query(p, method="brute", radius=np.inf, max_depth=np.inf)
        bad = np.flatnonzero((q.status == K.ACTIVE) & (q.gap < 0))
        if len(bad):
            i = int(bad[0])
            raise OrientationError(
                f"surface {self.name!r}: {len(bad)} point(s) meant to be on the allowed side are behind it, "
                f"e.g. point {i} at gap {q.gap[i]:.3e} m from triangle {q.triangle[i]} (normals reversed? "
                f"use .flipped())", int(q.triangle[i]))

    def volume(self) -> float:
        """Signed enclosed volume [m^3] (positive for a closed surface with outward normals)."""
        V, T = self.vertices, self.triangles
        return float(np.einsum("ij,ij->i", V[T[:, 0]], np.cross(V[T[:, 1]], V[T[:, 2]])).sum() / 6.0)

    # ------------------------------------------------------------ queries
    def query(self, points, method: str = "grid", radius: float | None = None,
              max_depth: float | None = None, cache: QueryCache | None = None, out: Query | None = None) -> Query:
        """Closest point, signed gap, normal, status and triangle for every point (see class notes).

        method : "grid" (default, accelerated; uses the surface's own radius) or "brute" (every
        triangle; ``radius`` and ``max_depth`` may then be overridden, e.g. ``np.inf``).
        cache : a :class:`QueryCache` of len(points) (grid search with the surface's own radius
            only), the memory of the last full search of each point: while a point stays in its grid
            cell and within the distance margin its last search left (to the closest triangle it did
            not keep), only the few triangles it kept are evaluated. The results are those of the
            uncached search, bit for bit (the kernel's docstring gives the bound); a contact pair
            keeps one per run for its nodes (the tongue moves ~1 um per explicit step).
        out : a Query of len(points) to write the results into (and return) instead of new arrays
        """
        p = as_points(points)
        k = len(p)
        if out is not None and len(out.gap) == k:
            gap, normal, closest, tri, status = out.gap, out.normal, out.closest, out.triangle, out.status
        else:
            out = None
            gap = np.empty(k)
            normal = np.empty((k, 3))
            closest = np.empty((k, 3))
            tri = np.empty(k, np.int64)
            status = np.empty(k, np.int64)
        md = self.max_depth if max_depth is None else float(max_depth)
        if method == "grid":
            if radius is not None and radius > self.radius:
                raise ValueError(f"grid search radius is {self.radius} m; use method='brute' for more")
            r = self.radius if radius is None else float(radius)
            md = min(md, r)
            rc = self.cutoff if radius is None else r
            if cache is not None:
                if radius is not None or max_depth is not None:
                    raise ValueError("a query cache serves the surface's own radius and max_depth only")
                if len(cache) != k:
                    raise ValueError(f"query cache holds {len(cache)} points, got {k}")
                K._query_grid_cached(p, self.vertices, self.triangles, self.face_normals, self.edge_normals,
                                     self.edge_boundary, self.vertex_normals, self.vertex_boundary, r, md, rc,
                                     self.grid_origin, self.cell_size, self.grid_dims, self._start, self._items,
                                     cache.p0, cache.cell, cache.triangle, cache.distance, cache.next, cache.stats,
                                     gap, normal, closest, tri, status)
            else:
                K._query_grid(p, self.vertices, self.triangles, self.face_normals, self.edge_normals,
                              self.edge_boundary, self.vertex_normals, self.vertex_boundary, r, md, rc,
                              self.grid_origin, self.cell_size, self.grid_dims, self._start, self._items,
                              gap, normal, closest, tri, status)
        elif method == "brute":
            rc = self.cutoff if radius is None else float(radius)
            r = max(rc, md)
            K._query_brute(p, self.vertices, self.triangles, self.face_normals, self.edge_normals,
                           self.edge_boundary, self.vertex_normals, self.vertex_boundary, r, md, rc,
                           gap, normal, closest, tri, status)
        else:
            raise ValueError(f"method must be 'grid' or 'brute', got {method!r}")
        # the search radius covers max_depth behind the surface; on the allowed side only cutoff:
        # the kernels mark an active point with gap > rc FAR (gap inf, normal 0, triangle -1)
        return out if out is not None else Query(gap, normal, closest, status, tri)

    def query_cached_into(self, points: np.ndarray, cache: QueryCache, out: Query) -> Query:
        """:meth:`query` with ``cache`` and ``out`` and the surface's own radius and max_depth (the
        same results, written into ``out``), for a caller that holds them for these points and has
        checked them once: points (k, 3) C-contiguous float64, ``cache`` and ``out`` of length k
        (a contact pair's search at every step, without the argument handling of :meth:`query`)."""
        ops = self.__dict__.get("_grid_operands")
        if ops is None:  # the kernel's surface operands, as query() passes them without radius / max_depth
            r = self.radius
            ops = self._grid_operands = (
                self.vertices, self.triangles, self.face_normals, self.edge_normals, self.edge_boundary,
                self.vertex_normals, self.vertex_boundary, r, min(self.max_depth, r), self.cutoff, self.grid_origin,
                self.cell_size, self.grid_dims, self._start, self._items)
        K._query_grid_cached(points, *ops, cache.p0, cache.cell, cache.triangle, cache.distance, cache.next,
                             cache.stats, out.gap, out.normal, out.closest, out.triangle, out.status)
        return out

    def gap(self, points):
        q = self.query(points)
        return q.gap, q.normal, q.closest

    def signed_distance(self, points) -> tuple[np.ndarray, np.ndarray]:
        """(d (k,) [m], triangle (k,) int64): the distance of each point to the closest triangle
        (brute force, no cutoff), positive on the allowed side by the pseudo-normal of the closest
        feature, an open surface's boundary included; for set-up and checks, not the time loop."""
        p = as_points(points)
        d = np.empty(len(p))
        tri = np.empty(len(p), np.int64)
        K._signed_distance(p, self.vertices, self.triangles, self.face_normals, self.edge_normals,
                           self.edge_boundary, self.vertex_normals, self.vertex_boundary, d, tri)
        return d, tri
