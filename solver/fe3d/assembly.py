"""Global assembly of the hexahedral mesh: CSR pattern built once, element passes in numba.

The 3-D counterpart of :mod:`solver.fe.assembly`.  Dof numbering: node i has
dofs 3i + c (c = 0, 1, 2 for u_x, u_y, u_z).  The three rows of a node share
one column pattern, and every (node, node) block is a dense 3x3 block of
consecutive columns (columns 3j, 3j+1, 3j+2 at consecutive positions of each
of the rows 3i, 3i+1, 3i+2), so a nodal block can be rotated in place
(``rotate_blocks``; the contact code expresses wall nodes in local axes).

``pattern(elements, n_nodes)`` returns the CSR ``indptr``, ``indices``, the
per-element position map ``pos`` (n_el, 24, 24) and the diagonal positions
``diag`` (n_dof,): element matrices are added straight into
``data[pos[e, a, b]]`` every iteration.

Two passes per Newton iteration, around the material update:

1. ``kinematics_pass``: midpoint strain increment, incremental rotation of the
   start-of-increment stress and plastic strain, and the uniform-strain
   gradients at the midpoint and end configurations (element.py, kinematics.py);
2. ``assemble``: internal force ``f = sum_e V Bbar^T sigma + hourglass`` and
   the tangent (material, initial-stress, stress-rotation and hourglass parts).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .element import element_nodes, geometric_from_pairs, gradients, hourglass, hourglass_stiffness, pair_vectors
from .kinematics import half_rotation, midpoint_gradient, rotate, strain_rotation


@njit(cache=True)
def _expand(nptr, nidx):
    """Dof-level CSR (indptr, indices, diag) of the node graph (nptr, nidx; sorted, with the diagonal)."""
    n = nptr.shape[0] - 1
    nnz = 9 * nptr[n]
    indptr = np.empty(3 * n + 1, dtype=np.int64)
    indices = np.empty(nnz, dtype=np.int64)
    diag = np.empty(3 * n, dtype=np.int64)
    for i in range(n):
        lo = nptr[i]
        deg = nptr[i + 1] - lo
        kii = -1
        for k in range(deg):
            if nidx[lo + k] == i:
                kii = k
        for c in range(3):
            start = 9 * lo + 3 * deg * c
            indptr[3 * i + c] = start
            for k in range(deg):
                j = nidx[lo + k]
                for d in range(3):
                    indices[start + 3 * k + d] = 3 * j + d
            diag[3 * i + c] = start + 3 * kii + c
    indptr[3 * n] = nnz
    return indptr, indices, diag


@njit(cache=True)
def _positions(elements, nptr, nidx, indptr):
    n_el = elements.shape[0]
    pos = np.empty((n_el, 24, 24), dtype=np.int64)
    for e in range(n_el):
        for a in range(8):
            i = elements[e, a]
            lo = nptr[i]
            hi = nptr[i + 1]
            for b in range(8):
                k = np.searchsorted(nidx[lo:hi], elements[e, b])
                for c in range(3):
                    base = indptr[3 * i + c] + 3 * k
                    for d in range(3):
                        pos[e, 3 * a + c, 3 * b + d] = base + d
    return pos


def pattern(elements: np.ndarray, n_nodes: int):
    """CSR pattern of the 3-dof-per-node stiffness.

    elements (n_el, 8) int; returns (indptr (3 n_nodes + 1,), indices (nnz,),
    pos (n_el, 24, 24), diag (3 n_nodes,)), all int64.  Every node has its
    diagonal block, also a node in no element (its rows are then zero).
    """
    import scipy.sparse as sp

    elements = np.ascontiguousarray(elements, dtype=np.int64)
    rows = np.concatenate([np.repeat(elements, 8, axis=1).ravel(), np.arange(n_nodes)])
    cols = np.concatenate([np.tile(elements, (1, 8)).ravel(), np.arange(n_nodes)])
    m = sp.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(n_nodes, n_nodes))
    m.sum_duplicates()
    m.sort_indices()
    nptr = m.indptr.astype(np.int64)
    nidx = m.indices.astype(np.int64)
    indptr, indices, diag = _expand(nptr, nidx)
    pos = _positions(elements, nptr, nidx, indptr)
    return indptr, indices, pos, diag


@njit(cache=True)
def kinematics_pass(x_n, x_1, elements, stress_n, eps_pl_n, de, stress_rot, eps_rot, b_end, b_mid, V_end, grad):
    """Strain increments and rotated start states of all elements.

    x_n, x_1: (n_nodes, 3) mm, start and end of the increment; elements (n_el, 8);
    stress_n (n_el, 6) MPa, eps_pl_n (n_el, 6).  Fills de (n_el, 6) (log strain
    increment, engineering shear), stress_rot, eps_rot (n_el, 6) (rotated by
    dR), b_end, b_mid (n_el, 3, 8) 1/mm (averaged gradients at x_1 and at the
    midpoint), V_end (n_el,) mm3 and grad (n_el, 9): the midpoint gradient G
    row-major (G[i, j] = d du_i / d x_h,j).
    """
    xe = np.empty((8, 3))
    du = np.empty((8, 3))
    G = np.empty((3, 3))
    dR = np.empty((3, 3))
    # runtime flags: literal True/False arguments would make numba compile rotate twice
    tensor_shear, engineering_shear = np.bool_(False), np.bool_(True)
    for e in range(elements.shape[0]):
        for a in range(8):
            i = elements[e, a]
            for c in range(3):
                du[a, c] = x_1[i, c] - x_n[i, c]
                xe[a, c] = 0.5 * (x_1[i, c] + x_n[i, c])
        gradients(xe, b_mid[e])
        midpoint_gradient(du, b_mid[e], G)
        for i in range(3):
            for j in range(3):
                grad[e, 3 * i + j] = G[i, j]
        strain_rotation(G, de[e], dR)
        rotate(dR, stress_n[e], tensor_shear, stress_rot[e])
        rotate(dR, eps_pl_n[e], engineering_shear, eps_rot[e])
        element_nodes(x_1, elements, e, xe)
        V_end[e], _ = gradients(xe, b_end[e])


@njit(cache=True)
def assemble(x_n, x_1, elements, b_end, b_mid, V_end, grad, stress, tangent, stress_rot, Q_n, E_n, nu_n, pos,
             f, data, Q_new, with_matrix):
    """Internal force f (n_dof,) N and, if with_matrix, tangent data (nnz,) N/mm.

    x_n, x_1 (n_nodes, 3) mm; b_end, b_mid (n_el, 3, 8), V_end (n_el,), grad
    (n_el, 9) from ``kinematics_pass``; stress (n_el, 6) MPa, tangent
    (n_el, 6, 6) MPa from the material update; stress_rot (n_el, 6) MPa the
    rotated start-of-increment stress; Q_n (n_el, 4, 3) N the hourglass forces
    at the start of the increment, E_n (n_el,) MPa, nu_n (n_el,) the
    start-of-increment elasticity; pos from ``pattern``.  Fills Q_new
    (n_el, 4, 3) N.  f and data are overwritten.

    Tangent = material (V Bbar_{n+1}^T C Bh) + initial stress (exact derivative
    of V Bbar^T sigma at fixed sigma, element.geometric_stiffness) + the
    linearised stress rotation (d(dR sigma_n dR^T) = Omega S - S Omega,
    Omega = d(dR) dR^T = (I - W/2)^-1 dW (I + W/2)^-1 exactly, S the rotated
    start stress, d sigma / d S taken as the identity, exact for elastic
    points) + hourglass (the exact derivative of the hourglass force, including
    the change of gamma and k with x: element.hourglass_stiffness).  The
    midpoint gradient changes with x_{n+1} as dG = (I - G/2) dH, dH = sum_b
    dx_b (x) b_mid,b (the pointwise identity, applied to the averages);
    Bh = sym(Rh dG Rh^T), Rh the half rotation held fixed.  Left out, as in
    2-D: the log map's derivative (relative size ~ d^2/4, d the strain
    increment) and the half rotation's derivative (relative ~ |de|).  (The
    2-D tangent also leaves out Rh in Bh, an error of relative size ~ the
    rotation increment, uses dW for Omega and k gamma gamma^T for the
    hourglass, which in 3-D gave relative errors ~ 0.1 for a 30 degree rotation
    in the increment.)
    """
    for k in range(f.shape[0]):
        f[k] = 0.0
    if with_matrix:
        for k in range(data.shape[0]):
            data[k] = 0.0
    xe = np.empty((8, 3))
    du = np.empty((8, 3))
    gam = np.empty((4, 8))
    fe = np.empty(24)
    Ke = np.empty((24, 24))
    CB = np.empty((6, 24))
    Rh = np.empty((3, 3))
    G = np.empty((3, 3))
    Mr = np.empty((3, 3))
    br = np.empty((3, 8))
    om = np.empty(3)
    OS = np.empty((3, 3))
    de = np.empty(6)
    wp = np.empty((8, 8, 3))
    for e in range(elements.shape[0]):
        V = V_end[e]
        s00 = stress[e, 0]
        s11 = stress[e, 1]
        s22 = stress[e, 2]
        s01 = stress[e, 3]
        s12 = stress[e, 4]
        s02 = stress[e, 5]
        for a in range(8):
            b0 = b_end[e, 0, a]
            b1 = b_end[e, 1, a]
            b2 = b_end[e, 2, a]
            fe[3 * a] = V * (s00 * b0 + s01 * b1 + s02 * b2)
            fe[3 * a + 1] = V * (s01 * b0 + s11 * b1 + s12 * b2)
            fe[3 * a + 2] = V * (s02 * b0 + s12 * b1 + s22 * b2)
        for a in range(8):
            i = elements[e, a]
            for c in range(3):
                xe[a, c] = x_1[i, c]
                du[a, c] = x_1[i, c] - x_n[i, c]
        khg = hourglass(xe, b_end[e], V, E_n[e], nu_n[e], gam)
        for al in range(4):
            for c in range(3):
                q = 0.0
                for a in range(8):
                    q += gam[al, a] * du[a, c]
                Q_new[e, al, c] = Q_n[e, al, c] + khg * q
        for a in range(8):
            for c in range(3):
                s = 0.0
                for al in range(4):
                    s += Q_new[e, al, c] * gam[al, a]
                fe[3 * a + c] += s
        for a in range(8):
            i = elements[e, a]
            f[3 * i] += fe[3 * a]
            f[3 * i + 1] += fe[3 * a + 1]
            f[3 * i + 2] += fe[3 * a + 2]
        if not with_matrix:
            continue
        for i in range(3):
            for j in range(3):
                G[i, j] = grad[e, 3 * i + j]
        half_rotation(G, Rh)
        # Mr = Rh (I - G/2): column c is the rotated dG direction of dx_b = e_c
        for i in range(3):
            for c in range(3):
                Mr[i, c] = Rh[i, c] - 0.5 * (Rh[i, 0] * G[0, c] + Rh[i, 1] * G[1, c] + Rh[i, 2] * G[2, c])
        for b in range(8):
            for i in range(3):
                br[i, b] = Rh[i, 0] * b_mid[e, 0, b] + Rh[i, 1] * b_mid[e, 1, b] + Rh[i, 2] * b_mid[e, 2, b]
        # axial vector w of W = skew(G); Omega = [(dw + w x dw / 2) / (1 + |w|^2 / 4)]_x for dW = [dw]_x
        w0 = 0.5 * (G[2, 1] - G[1, 2])
        w1 = 0.5 * (G[0, 2] - G[2, 0])
        w2 = 0.5 * (G[1, 0] - G[0, 1])
        cw = 1.0 / (1.0 + 0.25 * (w0 * w0 + w1 * w1 + w2 * w2))
        S00 = stress_rot[e, 0]
        S11 = stress_rot[e, 1]
        S22 = stress_rot[e, 2]
        S01 = stress_rot[e, 3]
        S12 = stress_rot[e, 4]
        S02 = stress_rot[e, 5]
        for b in range(8):
            m0 = b_mid[e, 0, b]
            m1 = b_mid[e, 1, b]
            m2 = b_mid[e, 2, b]
            r0 = br[0, b]
            r1 = br[1, b]
            r2 = br[2, b]
            for c in range(3):
                col = 3 * b + c
                g0 = Mr[0, c]
                g1 = Mr[1, c]
                g2 = Mr[2, c]
                de[0] = g0 * r0
                de[1] = g1 * r1
                de[2] = g2 * r2
                de[3] = g0 * r1 + g1 * r0
                de[4] = g1 * r2 + g2 * r1
                de[5] = g0 * r2 + g2 * r0
                for k in range(6):
                    s = 0.0
                    for m in range(6):
                        s += tangent[e, k, m] * de[m]
                    CB[k, col] = s
                # dG = u (x) m, u the unrotated column c of I - G/2; dw = (m x u) / 2
                u0 = (1.0 if c == 0 else 0.0) - 0.5 * G[0, c]
                u1 = (1.0 if c == 1 else 0.0) - 0.5 * G[1, c]
                u2 = (1.0 if c == 2 else 0.0) - 0.5 * G[2, c]
                d0 = 0.5 * (m1 * u2 - m2 * u1)
                d1 = 0.5 * (m2 * u0 - m0 * u2)
                d2 = 0.5 * (m0 * u1 - m1 * u0)
                om[0] = cw * (d0 + 0.5 * (w1 * d2 - w2 * d1))
                om[1] = cw * (d1 + 0.5 * (w2 * d0 - w0 * d2))
                om[2] = cw * (d2 + 0.5 * (w0 * d1 - w1 * d0))
                # OS = [om]_x S; d sigma = OS + OS^T
                OS[0, 0] = -om[2] * S01 + om[1] * S02
                OS[0, 1] = -om[2] * S11 + om[1] * S12
                OS[0, 2] = -om[2] * S12 + om[1] * S22
                OS[1, 0] = om[2] * S00 - om[0] * S02
                OS[1, 1] = om[2] * S01 - om[0] * S12
                OS[1, 2] = om[2] * S02 - om[0] * S22
                OS[2, 0] = -om[1] * S00 + om[0] * S01
                OS[2, 1] = -om[1] * S01 + om[0] * S11
                OS[2, 2] = -om[1] * S02 + om[0] * S12
                CB[0, col] += 2.0 * OS[0, 0]
                CB[1, col] += 2.0 * OS[1, 1]
                CB[2, col] += 2.0 * OS[2, 2]
                CB[3, col] += OS[0, 1] + OS[1, 0]
                CB[4, col] += OS[1, 2] + OS[2, 1]
                CB[5, col] += OS[0, 2] + OS[2, 0]
        # Ke = V Bbar_{n+1}^T CB: row (a, i) of column col is V sum_j dsigma_ij b_j,a
        for col in range(24):
            t00 = V * CB[0, col]
            t11 = V * CB[1, col]
            t22 = V * CB[2, col]
            t01 = V * CB[3, col]
            t12 = V * CB[4, col]
            t02 = V * CB[5, col]
            for a in range(8):
                b0 = b_end[e, 0, a]
                b1 = b_end[e, 1, a]
                b2 = b_end[e, 2, a]
                Ke[3 * a, col] = t00 * b0 + t01 * b1 + t02 * b2
                Ke[3 * a + 1, col] = t01 * b0 + t11 * b1 + t12 * b2
                Ke[3 * a + 2, col] = t02 * b0 + t12 * b1 + t22 * b2
        pair_vectors(xe, wp)
        geometric_from_pairs(wp, stress[e], Ke)
        hourglass_stiffness(xe, b_end[e], V, khg, gam, wp, du, Q_new[e], Ke)
        for r in range(24):
            for col in range(24):
                data[pos[e, r, col]] += Ke[r, col]


@njit(cache=True)
def hourglass_work(x_n, x_1, elements, b_end, Q_n, Q_1, out):
    """Work of the hourglass forces over an increment, per element: out (n_el,) N mm.

    x_n, x_1 (n_nodes, 3) mm the start and end coordinates, b_end (n_el, 3, 8) 1/mm the end
    gradients, Q_n, Q_1 (n_el, 4, 3) N the hourglass forces at the start and end; the trapezoidal
    rule on the hourglass displacements q = gamma du (gamma at the end, as ``assemble`` uses them),
    i.e. the hourglass share of the internal work 1/2 (f_n + f_1) . du.
    """
    xe = np.empty((8, 3))
    x0 = np.empty((8, 3))
    gam = np.empty((4, 8))
    for e in range(elements.shape[0]):
        element_nodes(x_1, elements, e, xe)
        element_nodes(x_n, elements, e, x0)
        hourglass(xe, b_end[e], 1.0, 1.0, 0.0, gam)      # gamma only: V, E, nu set k alone
        w = 0.0
        for al in range(4):
            for c in range(3):
                q = 0.0
                for a in range(8):
                    q += gam[al, a] * (xe[a, c] - x0[a, c])
                w += 0.5 * (Q_n[e, al, c] + Q_1[e, al, c]) * q
        out[e] = w


@njit(cache=True)
def rotate_blocks(indptr, indices, data, T, rows_mask):
    """In place K -> T K T^T on the nodes where rows_mask is True (rows and columns).

    indptr, indices, data: a CSR matrix with the layout of ``pattern`` (3 dofs
    per node, dense 3x3 nodal blocks of consecutive columns); T (n_nodes, 3, 3)
    the nodes' rotations (row i of T_k = local axis i of node k in global
    components, so the local dofs are T_k u_k); rows_mask (n_nodes,) bool.
    Block (i, j) becomes T_i K_ij T_j^T, with T_j = I where rows_mask is
    False.  Raises ValueError if the matrix does not have that layout.
    """
    n = T.shape[0]
    B = np.empty((3, 3))
    C = np.empty((3, 3))
    for i in range(n):
        p0 = indptr[3 * i]
        w = indptr[3 * i + 1] - p0
        if indptr[3 * i + 2] - indptr[3 * i + 1] != w or indptr[3 * i + 3] - indptr[3 * i + 2] != w or w % 3 != 0:
            raise ValueError("rotate_blocks: the three rows of a node must share one column pattern")
        mi = rows_mask[i]
        for p in range(0, w, 3):
            col = indices[p0 + p]
            if col % 3 != 0 or indices[p0 + p + 2] != col + 2:
                raise ValueError("rotate_blocks: nodal blocks must be 3 consecutive columns 3j, 3j+1, 3j+2")
            j = col // 3
            mj = rows_mask[j]
            if not (mi or mj):
                continue
            for r in range(3):
                q = indptr[3 * i + r] + p
                for s in range(3):
                    B[r, s] = data[q + s]
            for r in range(3):
                for s in range(3):
                    C[r, s] = (T[i, r, 0] * B[0, s] + T[i, r, 1] * B[1, s] + T[i, r, 2] * B[2, s]) if mi else B[r, s]
            for r in range(3):
                for s in range(3):
                    B[r, s] = (C[r, 0] * T[j, s, 0] + C[r, 1] * T[j, s, 1] + C[r, 2] * T[j, s, 2]) if mj else C[r, s]
            for r in range(3):
                q = indptr[3 * i + r] + p
                for s in range(3):
                    data[q + s] = B[r, s]
