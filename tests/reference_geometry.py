"""Plain-NumPy geometry references shared by the anatomy tests (independent of the package)."""
import numpy as np


def hex_gauss_jacobians(X, conn):
    """Own NumPy reference: det(dx/dxi) at the 2x2x2 Gauss points of VTK hex8 cells, (ne, 8)."""
    c = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
                  [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], float)
    g = 1 / np.sqrt(3)
    out = []
    for q in [(i, j, k) for i in (-g, g) for j in (-g, g) for k in (-g, g)]:
        q = np.array(q)
        f = 1 + c * q
        dN = np.stack([c[:, 0] * f[:, 1] * f[:, 2], c[:, 1] * f[:, 0] * f[:, 2], c[:, 2] * f[:, 0] * f[:, 1]], 1) / 8
        out.append(np.linalg.det(np.einsum("eai,aj->eij", X[conn], dN)))
    return np.stack(out, 1)
