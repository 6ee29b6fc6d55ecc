"""Reference-element data: shape functions, quadrature, hourglass base vectors (VTK node orders)."""
from __future__ import annotations

import numpy as np

# hex8 natural coordinates of the nodes, VTK order
HEX8_XI = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
                    [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], dtype=np.float64)
# 2x2x2 Gauss points, point q sits next to node q (so "Gauss point 3" is the one nearest node 3)
HEX8_GAUSS = HEX8_XI / np.sqrt(3.0)
HEX8_GAUSS_W = np.ones(8)
# Flanagan-Belytschko hourglass base vectors Gamma (8, 4): xi*eta, eta*zeta, zeta*xi, xi*eta*zeta
HEX8_GAMMA = np.stack([HEX8_XI[:, 0] * HEX8_XI[:, 1], HEX8_XI[:, 1] * HEX8_XI[:, 2],
                       HEX8_XI[:, 2] * HEX8_XI[:, 0], HEX8_XI[:, 0] * HEX8_XI[:, 1] * HEX8_XI[:, 2]], axis=1)


def hex8_shape(xi: np.ndarray):
    """N (nq, 8) and dN/dxi (nq, 8, 3) of the trilinear hex at natural points xi (nq, 3)."""
    xi = np.atleast_2d(xi)
    s = HEX8_XI[None]  # (1, 8, 3)
    f = 1.0 + s * xi[:, None, :]  # (nq, 8, 3)
    N = 0.125 * f.prod(axis=2)
    dN = np.empty((len(xi), 8, 3))
    dN[:, :, 0] = 0.125 * s[..., 0] * f[..., 1] * f[..., 2]
    dN[:, :, 1] = 0.125 * s[..., 1] * f[..., 0] * f[..., 2]
    dN[:, :, 2] = 0.125 * s[..., 2] * f[..., 0] * f[..., 1]
    return N, dN


# tet4 (VTK): N = (1 - xi - eta - zeta, xi, eta, zeta)
TET4_DN = np.array([[-1.0, -1.0, -1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])


def reference_gradients(X: np.ndarray, conn: np.ndarray, cell_type: str):
    """Reference shape-function gradients dN/dX and Jacobian determinants at the quadrature points.

    X : (n_nodes, 3) [m]; conn : (ne, k).
    Returns dN_dX (ne, nq, k, 3) [1/m], detJ (ne, nq) [m^3 per unit natural volume], w (nq,) weights.
    """
    Xe = X[conn]  # (ne, k, 3)
    if cell_type == "hex8":
        _, dxi = hex8_shape(HEX8_GAUSS)  # (nq, 8, 3)
        w = HEX8_GAUSS_W
    else:
        dxi = TET4_DN[None]
        w = np.array([1.0 / 6.0])
    Jm = np.einsum("eai,qaj->eqij", Xe, dxi)  # dX_i / dxi_j
    detJ = np.linalg.det(Jm)
    return Jm, dxi, detJ, w


def finish_gradients(Jm, dxi):
    """dN/dX (ne, nq, k, 3) = dN/dxi J^{-1} (only call after the Jacobians were checked)."""
    Jinv = np.linalg.inv(Jm)  # (ne, nq, 3, 3): dxi_j / dX_i
    return np.ascontiguousarray(np.einsum("qaj,eqji->eqai", dxi, Jinv))
