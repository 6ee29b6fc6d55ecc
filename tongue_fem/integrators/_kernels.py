"""Numba kernels of the generalised-coordinate maps (private; wrappers in :mod:`.rigid`).

Each has a plain-NumPy reference in tests/test_speed_paths.py. Rigid node i of a region with
centre of mass c moves with v_i = V + omega x r_i, r_i = x_i - c; the projection of a nodal
force is the force sum and the torque sum r_i x f_i (rigid.py's block B_i = [I | -[r_i]x]).
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _project(r_full, free_dofs, nodes_ptr, nodes, x, com, out):
    """out (n_gen,) = T^T r: r_full (n, 3) at the free dofs, then per region (force, torque sums).

    nodes_ptr (n_regions + 1,), nodes: the regions' nodes in CSR form; com (n_regions, 3) [m].
    """
    rf = r_full.reshape(-1)
    nf = free_dofs.shape[0]
    for i in range(nf):
        out[i] = rf[free_dofs[i]]
    for b in range(nodes_ptr.shape[0] - 1):
        fx = fy = fz = 0.0
        tx = ty = tz = 0.0
        cx, cy, cz = com[b, 0], com[b, 1], com[b, 2]
        for p in range(nodes_ptr[b], nodes_ptr[b + 1]):
            j = nodes[p]
            gx, gy, gz = r_full[j, 0], r_full[j, 1], r_full[j, 2]
            rx, ry, rz = x[j, 0] - cx, x[j, 1] - cy, x[j, 2] - cz
            fx += gx
            fy += gy
            fz += gz
            tx += ry * gz - rz * gy
            ty += rz * gx - rx * gz
            tz += rx * gy - ry * gx
        c0 = nf + 6 * b
        out[c0], out[c0 + 1], out[c0 + 2] = fx, fy, fz
        out[c0 + 3], out[c0 + 4], out[c0 + 5] = tx, ty, tz


@njit(cache=True)
def _expand(q, free_dofs, nodes_ptr, nodes, x, com, out):
    """out (n, 3) = T q: q (n_gen,) at the free dofs, V + omega x r_i at rigid nodes, 0 elsewhere."""
    of = out.reshape(-1)
    of[:] = 0.0
    nf = free_dofs.shape[0]
    for i in range(nf):
        of[free_dofs[i]] = q[i]
    for b in range(nodes_ptr.shape[0] - 1):
        c0 = nf + 6 * b
        vx, vy, vz = q[c0], q[c0 + 1], q[c0 + 2]
        wx, wy, wz = q[c0 + 3], q[c0 + 4], q[c0 + 5]
        cx, cy, cz = com[b, 0], com[b, 1], com[b, 2]
        for p in range(nodes_ptr[b], nodes_ptr[b + 1]):
            j = nodes[p]
            rx, ry, rz = x[j, 0] - cx, x[j, 1] - cy, x[j, 2] - cz
            out[j, 0] = vx + (wy * rz - wz * ry)
            out[j, 1] = vy + (wz * rx - wx * rz)
            out[j, 2] = vz + (wx * ry - wy * rx)


@njit(cache=True)
def _weighted_sq_norm(q, w):
    """sum (w q)^2 for q, w (n,)."""
    s = 0.0
    for i in range(q.shape[0]):
        t = w[i] * q[i]
        s += t * t
    return s


@njit(cache=True)
def _rigid_normal_equations(nodes, mass, x, com, a, M, rhs):
    """M (6, 6) = sum_i m_i B_i^T B_i and rhs (6,) = sum_i m_i B_i^T a_i over the region's nodes,
    B_i = [I | -[r_i]x], r_i = x_i - com (the mass-weighted least squares of a nodal field a)."""
    for p in range(6):
        rhs[p] = 0.0
        for q in range(6):
            M[p, q] = 0.0
    for p in range(nodes.shape[0]):
        j = nodes[p]
        m = mass[j]
        rx, ry, rz = x[j, 0] - com[0], x[j, 1] - com[1], x[j, 2] - com[2]
        ax, ay, az = a[j, 0], a[j, 1], a[j, 2]
        # B^T B = [[I, -[r]x], [[r]x, |r|^2 I - r r^T]]
        M[0, 0] += m
        M[1, 1] += m
        M[2, 2] += m
        M[0, 4] += m * rz
        M[0, 5] -= m * ry
        M[1, 3] -= m * rz
        M[1, 5] += m * rx
        M[2, 3] += m * ry
        M[2, 4] -= m * rx
        r2 = rx * rx + ry * ry + rz * rz
        M[3, 3] += m * (r2 - rx * rx)
        M[4, 4] += m * (r2 - ry * ry)
        M[5, 5] += m * (r2 - rz * rz)
        M[3, 4] -= m * rx * ry
        M[3, 5] -= m * rx * rz
        M[4, 5] -= m * ry * rz
        rhs[0] += m * ax
        rhs[1] += m * ay
        rhs[2] += m * az
        rhs[3] += m * (ry * az - rz * ay)
        rhs[4] += m * (rz * ax - rx * az)
        rhs[5] += m * (rx * ay - ry * ax)
    for p in range(6):
        for q in range(p):
            M[p, q] = M[q, p]


@njit(cache=True)
def _add_free(xf, free_dofs, dq):
    """xf[free_dofs[i]] += dq[i] (xf (3n,) flat positions; free_dofs distinct): ``xf[free_dofs] +=
    dq[:n_free]`` element by element."""
    for i in range(free_dofs.shape[0]):
        d = free_dofs[i]
        xf[d] = xf[d] + dq[i]


@njit(cache=True)
def _free_difference(x1f, x0f, free_dofs, u):
    """u[i] = x1f[free_dofs[i]] - x0f[free_dofs[i]]: ``(x1 - x0).reshape(-1)[free_dofs]`` without
    the full difference (x1f, x0f (3n,) flat)."""
    for i in range(free_dofs.shape[0]):
        d = free_dofs[i]
        u[i] = x1f[d] - x0f[d]


@njit(cache=True)
def _restrict(Ap, Ai, Ax, gen, body, Tv, n_free, n_bodies, out_p, out_i, out_x):
    """J = T^T A T (n_gen, n_gen) as SciPy's ``(T.T @ A @ T)`` computes it, into CSC arrays with
    sorted rows (out_p (n_gen + 1,); out_i, out_x at least
    nnz(A) + 2 nr n_free + nr^2 long, nr = 6 n_bodies);
    returns nnz(J).

    A: CSC (Ap, Ai, Ax; rows sorted) of the nodal operator (3n, 3n); gen (3n,): the generalised
    index of each free dof, -1 elsewhere; body (3n,): the rigid region of each of its nodes' dofs,
    -1 elsewhere; Tv (3n, 6): those dofs' rows of T (B_i = [I | -[r_i]x]). SciPy forms X = T^T A
    first, X[g, j] = sum over the rows i of A's column j in ascending order of A_ij T_ig, then
    J[g, h] = sum over the rows j of T's column h in ascending order of T_jh X[g, j], each sum from
    0.0 and each result that is exactly 0 dropped. A free dof's column of T is one 1.0, so J's free
    block is A's (the products by 1.0 exact) and its rigid rows and columns are those sums, taken
    here in that order; the zero entries of T and of X add only zeros and are skipped (a sum's
    value is the same). The result has the values of SciPy's product bit for bit (tested)."""
    n3 = Ap.shape[0] - 1
    nr = 6 * n_bodies
    Xt = np.zeros((n3, nr))  # X's rigid rows, transposed: Xt[j, g] = X[n_free + g, j]
    for j in range(n3):
        for p in range(Ap[j], Ap[j + 1]):
            i = Ai[p]
            b = body[i]
            if b >= 0:
                a = Ax[p]
                for c in range(6):
                    t = Tv[i, c]
                    if t != 0.0:
                        Xt[j, 6 * b + c] += a * t
    Jf = np.zeros((nr, n_free))  # the rigid columns: Jf[h, g] free rows, Jr[h, g] rigid rows
    Jr = np.zeros((nr, nr))
    for j in range(n3):  # T's rows j ascending, for every rigid column h = 6 b + c
        b = body[j]
        if b < 0:
            continue
        for c in range(6):
            t = Tv[j, c]
            if t == 0.0:
                continue
            h = 6 * b + c
            for p in range(Ap[j], Ap[j + 1]):  # X[g, j] = A[dof(g), j] for free g
                g = gen[Ai[p]]
                if g >= 0 and Ax[p] != 0.0:
                    Jf[h, g] += t * Ax[p]
            for g in range(nr):
                if Xt[j, g] != 0.0:
                    Jr[h, g] += t * Xt[j, g]
    nnz = 0
    out_p[0] = 0
    col = 0
    for j in range(n3):  # the free columns, in generalised order (free dofs ascending)
        if gen[j] < 0:
            continue
        for p in range(Ap[j], Ap[j + 1]):
            g = gen[Ai[p]]
            if g >= 0 and Ax[p] != 0.0:
                out_i[nnz] = g
                out_x[nnz] = Ax[p]
                nnz += 1
        nnz = _append_nonzeros(Xt[j], n_free, out_i, out_x, nnz)
        col += 1
        out_p[col] = nnz
    for h in range(nr):
        nnz = _append_nonzeros(Jf[h], 0, out_i, out_x, nnz)
        nnz = _append_nonzeros(Jr[h], n_free, out_i, out_x, nnz)
        col += 1
        out_p[col] = nnz
    return nnz


@njit(cache=True, inline="always")
def _append_nonzeros(v, row0, out_i, out_x, nnz):
    """Append the nonzero entries of the column part v as rows row0 + k; returns the new count."""
    for k in range(v.shape[0]):
        if v[k] != 0.0:
            out_i[nnz] = row0 + k
            out_x[nnz] = v[k]
            nnz += 1
    return nnz
