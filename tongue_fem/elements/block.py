"""Element blocks: one cell type, one formulation, one material (total Lagrangian).

hex8 formulations
    ``full``    2x2x2 Gauss quadrature of W(F). Locks when nearly incompressible.
    ``fbar``    (default) F-bar / mean dilatation: F_bar_q = (Jm / J_q)^{1/3} F_q, Jm = v / V0 the
                element's volume-averaged J. With the split law W(F_bar) = W_iso(F) + U(Jm), so the
                discrete energy is W_e = s [sum_q w0_q W_iso(F_q) + V0 U(Jm)]; forces and tangent are
                its exact first and second derivatives.
    ``reduced`` one point (uniform-gradient F = sum_a x_a (x) b_a, b_a = (1/V0) int dN_a/dX dV) plus
                Flanagan-Belytschko (1981) stiffness hourglass control: q_alpha = sum_a x_a gamma_a,alpha,
                gamma = Gamma - b (Gamma . X), W_hg = s khg / 2 sum_alpha |q_alpha|^2 with
                khg = hourglass * mu * V0 * sum_a |b_a|^2 / 8 [N/m], mu = 2 (c10 + c01). A conservative
                (energy) term: the hourglass force is its exact gradient, constant stiffness, objective.
tet4 formulations
    ``standard`` constant-strain tetrahedron.
    ``anp``      averaged nodal pressure (Bonet & Burton 1998; NiftySim T4ANP): J_a = v_a / V_a with
                 nodal volumes from a quarter of each adjacent element; W = sum_e s_e V_e W_iso(F_e)
                 + sum_a m_a U(J_a), m_a = sum_{e ni a} s_e V_e / 4. This couples the elements around each
                 node: the tangent has node blocks between every pair of nodes of a node's star.

Every block is its energy: ``add_internal_forces`` adds -dW/dx and returns W, ``tangent`` is d2W/dx2.

Inverted elements (J <= 0) do not produce NaN (J^{-1/3} uses a real cube root): check ``jacobians``.
The ``anp`` block keeps per-node scratch arrays: one block must not be evaluated from two threads at once.

Threads: with ``parallel=True`` (or the environment variable TONGUE_FEM_PARALLEL=1 when the argument is
left at None) the hex8 full / F-bar forces and tangents run their element loop over numba's threads
(numba.set_num_threads). Forces go through per-element buffers scattered afterwards in element order
(bitwise the serial forces); the tangent goes colour by colour (elements of a colour share no node) and
sums each entry in colour order (equal to the serial tangent to rounding). Both are deterministic: the
same numbers for any thread count. Off by default.
"""
from __future__ import annotations

import copy
import os

import numpy as np
import scipy.sparse as sp

from .._sets import unique
from ..materials._kernels import NL
from ..mesh.mesh import HEX8_FACES, TET4_FACES
from . import _kernels as K
from . import _tangent_kernels as KT
from ._shape import HEX8_GAMMA, HEX8_GAUSS, HEX8_GAUSS_W, finish_gradients, hex8_shape, reference_gradients
from ._sparse import BlockPattern


def _lanes(a):
    """(ne, ...) -> (ceil(ne / NL), ..., NL): element e at [e // NL, ..., e % NL], zero-padded (the lane
    layout of the one-point kernels)."""
    ne = a.shape[0]
    nb = -(-ne // NL)
    pad = np.zeros((nb * NL,) + a.shape[1:])
    pad[:ne] = a
    return np.ascontiguousarray(np.moveaxis(pad.reshape((nb, NL) + a.shape[1:]), 1, -1))


FORMULATIONS = {"hex8": ("fbar", "full", "reduced"), "tet4": ("standard", "anp")}
DEFAULT_FORMULATION = {"hex8": "fbar", "tet4": "standard"}


class ElementBlock:
    """A block of cells of one type with one formulation and one material.

    Parameters
    ----------
    nodes : (n_nodes, 3) float64 [m], reference coordinates of the whole model (the block's conn
        indexes into it; forces and tangents are sized by n_nodes)
    conn : (ne, k) int64, k = 8 (hex8, VTK order) or 4 (tet4, VTK order)
    cell_type : "hex8" | "tet4"
    formulation : see the module docstring (None -> "fbar" for hex8, "standard" for tet4)
    material : a :class:`tongue_fem.materials.Yeoh`
    density : float [kg/m^3]
    offset : int, index of the block's first cell in the model-wide cell numbering
    hourglass : float [-], hourglass coefficient of the ``reduced`` hex8 (ignored otherwise)
    parallel : bool or None, thread the hex8 full / F-bar element loops (module docstring); None reads
        the environment variable TONGUE_FEM_PARALLEL ("1" = on). Settable later as ``block.parallel``.

    Attributes
    ----------
    n_elements, volume0 (ne,) [m^3], char_length (ne,) [m] (reference smallest height:
    hex8 V / largest face area, tet4 3 V / largest face area), density_scale (ne,) [-] (mass scaling,
    ones by default; :meth:`with_density_scale` makes a scaled copy).
    """

    def __init__(self, nodes, conn, cell_type, formulation, material, density, offset=0, hourglass=0.1,
                 parallel=None):
        if cell_type not in FORMULATIONS:
            raise ValueError(f"unknown cell type {cell_type!r}; expected 'hex8' or 'tet4'")
        if formulation is None:
            formulation = DEFAULT_FORMULATION[cell_type]
        if formulation not in FORMULATIONS[cell_type]:
            raise ValueError(f"unknown {cell_type} formulation {formulation!r}; expected one of "
                             f"{FORMULATIONS[cell_type]}")
        if not density > 0:
            raise ValueError(f"density must be > 0, got {density!r}")
        if hourglass < 0:
            raise ValueError(f"hourglass must be >= 0, got {hourglass!r}")
        X = np.ascontiguousarray(nodes, dtype=np.float64)
        k = 8 if cell_type == "hex8" else 4
        conn = np.ascontiguousarray(conn, dtype=np.int64).reshape(-1, k)
        if conn.size and (conn.min() < 0 or conn.max() >= len(X)):
            raise ValueError(f"{cell_type} connectivity references nodes outside 0..{len(X) - 1}")
        self.cell_type = cell_type
        self.formulation = formulation
        self.conn = conn
        self.n_elements = len(conn)
        self.n_nodes = len(X)
        self.offset = int(offset)
        self.material = material
        self.density = float(density)
        self.hourglass = float(hourglass)
        self.density_scale = np.ones(self.n_elements)
        self.X = X
        self._prm = np.ascontiguousarray(material.params, dtype=np.float64)

        Jm, dxi, detJ, w = reference_gradients(X, conn, cell_type)
        bad = np.argwhere(~(detJ > 0.0))
        if len(bad):
            e, q = (int(v) for v in bad[0])
            raise ValueError(f"{cell_type} element {e} has non-positive reference Jacobian at Gauss point {q} "
                             f"(det = {detJ[e, q]:.3e}, model cell {self.offset + e})")
        self.dN = finish_gradients(Jm, dxi)  # (ne, nq, k, 3)
        self.w0 = np.ascontiguousarray(detJ * w[None, :])  # (ne, nq) [m^3]
        self.volume0 = self.w0.sum(axis=1)
        if parallel is None:
            parallel = os.environ.get("TONGUE_FEM_PARALLEL", "0") == "1"
        self.parallel = bool(parallel)
        if cell_type == "hex8" and formulation in ("full", "fbar"):
            self._dNt = np.ascontiguousarray(self.dN.transpose(0, 2, 3, 1))  # (ne, 8, 3, nq): lanes = points
            # (ne, nq, 3, 8) w0 dN: the stress terms, lanes = nodes (the products as the old kernels formed them)
            self._dNw = np.ascontiguousarray((self.dN * self.w0[:, :, None, None]).transpose(0, 1, 3, 2))
            self._dNq = np.ascontiguousarray(self.dN.transpose(0, 1, 3, 2))  # (ne, nq, 3, 8): tangent, node-last
        else:
            self._dG = np.ascontiguousarray(self.dN[:, 0])  # (ne, k, 3): one-point gradient
            self._dGT = _lanes(self._dG)
            self._dGq = np.ascontiguousarray(self._dG.transpose(0, 2, 1))  # (ne, 3, k): tangent, node-last
        self._par_buf = None
        self._colours = None

        Xe = X[conn]
        if cell_type == "hex8":
            fx = Xe[:, HEX8_FACES]  # (ne, 6, 4, 3)
            area = 0.5 * np.linalg.norm(np.cross(fx[:, :, 2] - fx[:, :, 0], fx[:, :, 3] - fx[:, :, 1]), axis=2)
            self.char_length = self.volume0 / area.max(axis=1)
            N, _ = hex8_shape(HEX8_GAUSS)  # (nq, 8)
            self._mass_w = np.einsum("eq,qa->ea", self.w0, N)  # int N_a dV, consistent-mass row sum / rho
        else:
            fx = Xe[:, TET4_FACES]
            area = 0.5 * np.linalg.norm(np.cross(fx[:, :, 1] - fx[:, :, 0], fx[:, :, 2] - fx[:, :, 0]), axis=2)
            self.char_length = 3.0 * self.volume0 / area.max(axis=1)
            self._mass_w = np.repeat(self.volume0[:, None] / 4.0, 4, axis=1)

        if formulation == "reduced":
            self.bgrad = np.ascontiguousarray(np.einsum("eq,eqai->eai", self.w0, self.dN) / self.volume0[:, None, None])
            GX = np.einsum("ac,eai->eci", HEX8_GAMMA, Xe)  # (ne, 4, 3): Gamma_alpha . X_i
            self.gamma = np.ascontiguousarray(HEX8_GAMMA[None] - np.einsum("eai,eci->eac", self.bgrad, GX))
            self.khg = self.hourglass * material.shear_modulus * self.volume0 * (self.bgrad ** 2).sum(axis=(1, 2)) / 8.0
            self._bgT = _lanes(self.bgrad)
            self._bgq = np.ascontiguousarray(self.bgrad.transpose(0, 2, 1))
            self._gamT = _lanes(self.gamma)
        if formulation == "anp":
            self._Vn = np.zeros(self.n_nodes)
            np.add.at(self._Vn, conn.ravel(), np.repeat(self.volume0 / 4.0, 4))
            self._vn = np.zeros(self.n_nodes)
            self._mn = np.zeros(self.n_nodes)
            self._pn = np.zeros(self.n_nodes)
            self._cofs = np.zeros((self.n_elements, 3, 3))
            self._Js = np.zeros(self.n_elements)
        self._pattern = None

    def with_density_scale(self, density_scale) -> "ElementBlock":
        """A copy of the block with its density raised element by element by ``density_scale``
        (ne,) [-] >= 1 (selective mass scaling); the copy shares the reference geometry."""
        ds = np.asarray(density_scale, dtype=np.float64).reshape(self.n_elements).copy()
        out = copy.copy(self)
        out.density_scale = ds
        return out

    # ------------------------------------------------------------------ checks
    def _check(self, x, scale):
        x = np.ascontiguousarray(x, dtype=np.float64)
        if x.shape != (self.n_nodes, 3):
            raise ValueError(f"x must have shape ({self.n_nodes}, 3), got {x.shape}")
        if scale is None:
            scale = np.ones(self.n_elements)
        scale = np.ascontiguousarray(scale, dtype=np.float64)
        if scale.shape != (self.n_elements,):
            raise ValueError(f"scale must have shape ({self.n_elements},), got {scale.shape}")
        return x, scale

    # ------------------------------------------------------------------ mass and stability
    def lumped_mass(self, n_nodes: int | None = None) -> np.ndarray:
        """(n_nodes,) [kg] row-sum lumped mass: m_a = sum_e rho ds_e int N_a dV (rho V / 8 per node of a
        parallelepiped hex8, rho V / 4 for tet4)."""
        n = self.n_nodes if n_nodes is None else int(n_nodes)
        m = np.zeros(n)
        np.add.at(m, self.conn.ravel(), (self.density * self.density_scale[:, None] * self._mass_w).ravel())
        return m

    def wave_frequency(self, scale=None, density_scale=None) -> np.ndarray:
        """(ne,) [rad/s] element frequency bound 2 c_d / L, c_d = sqrt(s (K + 4/3 mu) / (rho ds)).

        Uses the small-strain moduli of the material and the reference char_length L. This is the usual
        element estimate, not a strict bound: a lone free cube (hex8, any formulation) has
        omega_max = sqrt(3) x this value, a lone tet ~1.35 x; inside meshes the measured ratio
        omega_max(K, M) / max(wave_frequency) was 0.75-0.83 (hex8, distorted 10x8x9 box, K = 10-100 c10)
        and 0.53-0.70 (tet4), up to ~1.0 on a small 3x3x3 hex box. Keep a safety factor <= 0.9.
        """
        s = np.ones(self.n_elements) if scale is None else np.asarray(scale, dtype=np.float64)
        ds = self.density_scale if density_scale is None else np.asarray(density_scale, dtype=np.float64)
        mu = self.material.shear_modulus
        cd = np.sqrt(s * (self.material.bulk_modulus + 4.0 / 3.0 * mu) / (self.density * ds))
        return 2.0 * cd / self.char_length

    def jacobians(self, x) -> np.ndarray:
        """(ne,) smallest det F over the element's points (hex8: the 2x2x2 Gauss points for every
        formulation, reduced included; tet4: its single value)."""
        x, _ = self._check(x, None)
        out = np.empty(self.n_elements)
        dNt = getattr(self, "_dNt", None)
        if dNt is not None and self.conn.shape[1] == 8 and dNt.shape[1:] == (8, 3, 8):
            K._min_jacobians_hex8(x, self.conn, dNt, out)  # the same numbers, F in lanes
        else:
            K._min_jacobians(x, self.conn, self.dN, out)
        return out

    # ------------------------------------------------------------------ forces
    def add_internal_forces(self, x, scale, f) -> float:
        """Add the elastic nodal forces -dW/dx [N] into f (n_nodes, 3); return W [J].

        x : (n_nodes, 3) float64 [m]; scale : (ne,) float64 [-] (None -> ones), multiplies each
        element's energy density; f : (n_nodes, 3) float64 C-contiguous [N], modified in place.
        For ``anp`` the nodal volumetric energy uses m_a = sum_e s_e V_e / 4.
        """
        x, scale = self._check(x, scale)
        if f.shape != (self.n_nodes, 3) or f.dtype != np.float64 or not f.flags.c_contiguous:
            raise ValueError(f"f must be a C-contiguous float64 array of shape ({self.n_nodes}, 3)")
        fm = self.formulation
        if fm in ("fbar", "full"):
            fbar = fm == "fbar"
            if self.parallel:
                fe, We = self._buffers()
                return K._forces_hex8_par(x, self.conn, self._dNt, self._dNw, self.w0, self.volume0, self._prm,
                                          scale, f, fbar, fe, We)
            return K._forces_hex8(x, self.conn, self._dNt, self._dNw, self.w0, self.volume0, self._prm, scale, f,
                                  fbar)
        if fm == "reduced":
            return K._forces_reduced(x, self.conn, self._bgT, self._gamT, self.volume0, self.khg, self._prm,
                                     scale, f)
        if fm == "anp":
            return K._forces_anp(x, self.conn, self._dGT, self.volume0, self._Vn, self._prm, scale, f,
                                 self._vn, self._mn, self._pn, self._cofs, self._Js)
        return K._forces_tet4(x, self.conn, self._dGT, self.w0, self._prm, scale, f)

    def _buffers(self):
        """Per-element force and energy buffers of the threaded force kernel (allocated on first use)."""
        if self._par_buf is None:
            self._par_buf = (np.empty((self.n_elements, 8, 3)), np.empty((self.n_elements, self.w0.shape[1])))
        return self._par_buf

    def internal_forces(self, x, scale=None):
        """Convenience: (f (n_nodes, 3) [N], W [J]) with f = -dW/dx."""
        f = np.zeros((self.n_nodes, 3))
        W = self.add_internal_forces(x, scale, f)
        return f, W

    def strain_energy(self, x, scale=None) -> float:
        """W [J] (computes the forces too)."""
        return self.internal_forces(x, scale)[1]

    # ------------------------------------------------------------------ tangent
    def _build_pattern(self):
        n = self.n_nodes
        k = self.conn.shape[1]
        r = np.repeat(self.conn, k, axis=1).ravel()
        c = np.tile(self.conn, (1, k)).ravel()
        rows, cols = [r], [c]
        if self.formulation == "anp":
            # node -> elements and stars
            order = np.argsort(self.conn.ravel(), kind="stable")
            en = np.repeat(np.arange(self.n_elements), 4)[order]
            counts = np.bincount(self.conn.ravel(), minlength=n)
            ne_ptr = np.zeros(n + 1, np.int64)
            np.cumsum(counts, out=ne_ptr[1:])
            ne_elem = en.astype(np.int64)
            ne_loc = np.empty((len(ne_elem), 4), np.int64)
            st_ptr = np.zeros(n + 1, np.int64)
            stars = []
            for a in range(n):
                es = ne_elem[ne_ptr[a]:ne_ptr[a + 1]]
                if len(es) == 0:
                    stars.append(np.zeros(0, np.int64))
                    continue
                star = unique(self.conn[es])
                stars.append(star)
                ne_loc[ne_ptr[a]:ne_ptr[a + 1]] = np.searchsorted(star, self.conn[es])
                rows.append(np.repeat(star, len(star)))
                cols.append(np.tile(star, len(star)))
            st_ptr[1:] = np.cumsum([len(s) for s in stars])
        pat = BlockPattern(n, np.concatenate(rows), np.concatenate(cols))
        self._emap = pat.block_index(r, c).reshape(self.n_elements, k, k)
        # per element: (ne, k, k) CSR offset of each node pair's block, (ne, k) row stride of each node's
        # block row (int32 while the matrix allows: half the index traffic of the scatter)
        itype = np.int32 if pat.nnz < 2 ** 31 - 1 else np.int64
        self._eb = np.ascontiguousarray(pat.base[self._emap], dtype=itype)
        self._es = np.ascontiguousarray(pat.stride[self._emap[:, np.arange(k), np.arange(k)]], dtype=itype)
        if self.formulation == "anp":
            pr_ptr = np.zeros(n + 1, np.int64)
            pr_ptr[1:] = np.cumsum([len(s) ** 2 for s in stars])
            blk = [pat.block_index(np.repeat(s, len(s)), np.tile(s, len(s))) for s in stars if len(s)]
            self._star = (ne_ptr, ne_elem, ne_loc, st_ptr, pr_ptr,
                          np.concatenate(blk) if blk else np.zeros(0, np.int64))
        self._pattern = pat

    def tangent(self, x, scale=None) -> sp.csr_matrix:
        """Consistent stiffness d2W/dx2 = -df/dx, scipy.sparse.csr_matrix (3 n_nodes, 3 n_nodes) [N/m],
        dof order node-major (3 i + k). Exact second derivative of the discrete energy for every
        formulation (analytic material tangent and geometric terms). The sparsity pattern
        is fixed (built on the first call, with the scatter maps); later calls only fill the data array.
        Each call returns a new matrix (its own copies of indices/indptr; sorted, no duplicates).
        """
        x, scale = self._check(x, scale)
        if self._pattern is None:
            self._build_pattern()
        pat = self._pattern
        data = np.zeros(pat.nnz)
        fm = self.formulation
        args = (self._eb, self._es, data)
        if fm in ("fbar", "full"):
            fbar = fm == "fbar"
            if self.parallel:
                if self._colours is None:
                    self._colours = KT._greedy_colouring(self.conn, self.n_nodes)
                KT._tangent_hex8_par(x, self.conn, self._dNq, self._dNt, self._dNw, self.w0, self.volume0,
                                     self._prm, scale, *args, fbar, *self._colours)
            else:
                KT._tangent_hex8(x, self.conn, self._dNq, self._dNt, self._dNw, self.w0, self.volume0, self._prm,
                                 scale, *args, fbar)
        elif fm == "reduced":
            KT._tangent_reduced(x, self.conn, self._bgq, self._bgT, self.gamma, self.volume0, self.khg, self._prm,
                                scale, *args)
        elif fm == "anp":
            KT._tangent_anp(x, self.conn, self._dGq, self._dGT, self.volume0, self._Vn, self._prm, scale, self._eb,
                            self._es, pat.base, pat.stride, data, *self._star, self._mn, self._vn, self._pn,
                            self._cofs, self._Js)
        else:
            KT._tangent_tet4(x, self.conn, self._dGq, self._dGT, self.w0, self._prm, scale, *args)
        n3 = 3 * self.n_nodes
        # assemble the matrix object directly (no format checks); the index arrays are copied (a memcpy)
        # so that in-place edits of the returned matrix (eliminate_zeros, ...) cannot corrupt the pattern
        Kt = sp.csr_matrix((n3, n3))
        Kt.data = data
        Kt.indices = pat.indices.copy()
        Kt.indptr = pat.indptr.copy()
        Kt.has_sorted_indices = True
        return Kt
