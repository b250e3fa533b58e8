"""Global assembly: CSR pattern built once per mesh, element passes in numba.

Dof numbering: node i has dofs 2i (u_r) and 2i+1 (u_z), so the rows of a
node's two dofs share one column pattern (contact.py relies on this).

``pattern(elements, n_nodes)`` returns the CSR ``indptr``, ``indices``, the
per-element position map ``pos`` (n_el, 8, 8) and the diagonal positions
``diag`` (n_dof,): element matrices are added straight into
``data[pos[e, a, b]]`` every iteration (no COO -> CSR conversion).

Two passes per Newton iteration, around the material update:

1. ``kinematics_pass``: midpoint strain increment, incremental rotation of the
   start-of-increment stress and plastic strain, and the uniform-strain
   gradients at the midpoint and end configurations (see element.py,
   kinematics.py);
2. ``assemble``: internal force ``f = sum_e V Bbar^T sigma + hourglass`` and
   tangent (material, initial-stress, stress-rotation and hourglass parts,
   see ``assemble``), with C the material's consistent (non-symmetric) tangent.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .element import element_bmatrix, element_nodes, geometric_stiffness, gradients, hourglass
from .kinematics import midpoint_gradient, rotate, strain_rotation


@njit(cache=True)
def _positions(elements, indptr, indices):
    n_el = elements.shape[0]
    pos = np.empty((n_el, 8, 8), dtype=np.int64)
    for e in range(n_el):
        for a in range(8):
            row = 2 * elements[e, a // 2] + a % 2
            lo = indptr[row]
            hi = indptr[row + 1]
            for b in range(8):
                col = 2 * elements[e, b // 2] + b % 2
                pos[e, a, b] = lo + np.searchsorted(indices[lo:hi], col)
    return pos


def pattern(elements: np.ndarray, n_nodes: int):
    """CSR pattern of the 2-dof-per-node stiffness: (indptr, indices, pos (n_el, 8, 8), diag (n_dof,))."""
    import scipy.sparse as sp

    elements = np.ascontiguousarray(elements, dtype=np.int64)
    dofs = np.empty((elements.shape[0], 8), dtype=np.int64)
    dofs[:, 0::2] = 2 * elements
    dofs[:, 1::2] = 2 * elements + 1
    rows = np.repeat(dofs, 8, axis=1).ravel()
    cols = np.tile(dofs, (1, 8)).ravel()
    n = 2 * n_nodes
    m = sp.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n))
    m.sum_duplicates()
    m.sort_indices()
    indptr = m.indptr.astype(np.int64)
    indices = m.indices.astype(np.int64)
    pos = _positions(elements, indptr, indices)
    diag = np.array([indptr[i] + np.searchsorted(indices[indptr[i]:indptr[i + 1]], i) for i in range(n)],
                    dtype=np.int64)
    return indptr, indices, pos, diag


@njit(cache=True)
def kinematics_pass(x_n, x_1, elements, stress_n, eps_pl_n, de, stress_rot, eps_rot, b_end, b_mid, V_end, grad):
    """Strain increments and rotated start states of all elements.

    x_n, x_1: (n_nodes, 2) mm; stress_n, eps_pl_n: (n_el, 6).  Fills de,
    stress_rot, eps_rot (n_el, 6), b_end, b_mid (n_el, 3, 4) (rows br, bz, bh,
    1/mm), V_end (n_el,) mm3 and grad (n_el, 5): the midpoint gradient G (rr, rz,
    zr, zz) and d_theta.
    """
    xe = np.empty((4, 2))
    du = np.empty((4, 2))
    G = np.empty((2, 2))
    dR = np.empty((2, 2))
    # runtime flags: literal True/False arguments would make numba compile rotate twice
    tensor_shear, engineering_shear = np.bool_(False), np.bool_(True)
    for e in range(elements.shape[0]):
        for a in range(4):
            i = elements[e, a]
            for c in range(2):
                du[a, c] = x_1[i, c] - x_n[i, c]
                xe[a, c] = 0.5 * (x_1[i, c] + x_n[i, c])
        gradients(xe, b_mid[e, 0], b_mid[e, 1], b_mid[e, 2])
        dth = midpoint_gradient(du, b_mid[e, 0], b_mid[e, 1], b_mid[e, 2], G)
        grad[e, 0], grad[e, 1], grad[e, 2], grad[e, 3], grad[e, 4] = G[0, 0], G[0, 1], G[1, 0], G[1, 1], dth
        strain_rotation(G, dth, de[e], dR)
        rotate(dR, stress_n[e], tensor_shear, stress_rot[e])
        rotate(dR, eps_pl_n[e], engineering_shear, eps_rot[e])
        element_nodes(x_1, elements, e, xe)
        V_end[e], _ = gradients(xe, b_end[e, 0], b_end[e, 1], b_end[e, 2])


@njit(cache=True)
def assemble(x_n, x_1, elements, b_end, b_mid, V_end, grad, stress, tangent, stress_rot, Q_n, E_n, nu_n, pos,
             f, data, Q_new, with_matrix):
    """Internal force f (n_dof,) N and, if with_matrix, tangent data (nnz,) N/mm.

    stress (n_el, 6) MPa, tangent (n_el, 6, 6) MPa from the material update;
    Q_n (n_el, 2) hourglass forces at the start of the increment (N), E_n,
    nu_n (n_el,) the start-of-increment elasticity; stress_rot (n_el, 6) the
    rotated start-of-increment stress; fills Q_new (n_el, 2).

    Tangent = material (V Bbar_{n+1}^T C Bbar_h) + initial stress (exact
    derivative of V Bbar^T sigma, element.geometric_stiffness) + the
    linearised stress rotation (dW sigma_n - sigma_n dW, with d sigma/d
    sigma_n taken as the identity) + hourglass.  The midpoint gradient G
    changes with x_{n+1} as dG = (I - G/2) dH, dH = sum_b dx_b (x) bbar_b (the
    pointwise identity, applied to the averages; likewise (1 - d_theta/2) for
    the hoop term); the log map's and the half rotation's derivatives (relative
    size ~ strain increment squared) are left out.
    """
    f[:] = 0.0
    if with_matrix:
        data[:] = 0.0
    B1 = np.empty((4, 8))
    Bh = np.empty((4, 8))
    CB = np.empty((4, 8))
    xe = np.empty((4, 2))
    gam = np.empty(4)
    fe = np.empty(8)
    Ke = np.empty((8, 8))
    dS = np.empty(4)
    for e in range(elements.shape[0]):
        element_bmatrix(b_end[e, 0], b_end[e, 1], b_end[e, 2], B1)
        V = V_end[e]
        for a in range(8):
            s = 0.0
            for k in range(4):
                s += B1[k, a] * stress[e, k]
            fe[a] = V * s
        element_nodes(x_1, elements, e, xe)
        khg = hourglass(xe, b_end[e, 0], b_end[e, 1], V, E_n[e], nu_n[e], gam)
        for c in range(2):
            q = 0.0
            for a in range(4):
                i = elements[e, a]
                q += gam[a] * (x_1[i, c] - x_n[i, c])
            Q_new[e, c] = Q_n[e, c] + khg * q
            for a in range(4):
                fe[2 * a + c] += Q_new[e, c] * gam[a]
        for a in range(4):
            i = elements[e, a]
            f[2 * i] += fe[2 * a]
            f[2 * i + 1] += fe[2 * a + 1]
        if not with_matrix:
            continue
        # d(strain increment)/d(x_{n+1}): sym((I - G/2) dH) and (1 - d_theta/2) hbar
        g00 = 1.0 - 0.5 * grad[e, 0]
        g01 = -0.5 * grad[e, 1]
        g10 = -0.5 * grad[e, 2]
        g11 = 1.0 - 0.5 * grad[e, 3]
        fth = 1.0 - 0.5 * grad[e, 4]
        for b in range(4):
            br = b_mid[e, 0, b]
            bz = b_mid[e, 1, b]
            # dx_b = e_r: dG = (g00, g10)^T (x) (br, bz);  dx_b = e_z: (g01, g11)^T (x) (br, bz)
            Bh[0, 2 * b] = g00 * br
            Bh[1, 2 * b] = g10 * bz
            Bh[2, 2 * b] = fth * b_mid[e, 2, b]
            Bh[3, 2 * b] = g00 * bz + g10 * br
            Bh[0, 2 * b + 1] = g01 * br
            Bh[1, 2 * b + 1] = g11 * bz
            Bh[2, 2 * b + 1] = 0.0
            Bh[3, 2 * b + 1] = g01 * bz + g11 * br
        for k in range(4):
            for b in range(8):
                s = 0.0
                for m in range(4):
                    s += tangent[e, k, m] * Bh[m, b]
                CB[k, b] = s
        # stress rotation: column (b, c) of d sigma = dW S - S dW, dW = skew(e_c (x) bbar_mid,b)
        srr, szz, srz = stress_rot[e, 0], stress_rot[e, 1], stress_rot[e, 3]
        for b in range(4):
            for c in range(2):
                # dW = w [[0, -1], [1, 0]] with w = (dG_zr - dG_rz)/2
                if c == 0:
                    w = 0.5 * (g10 * b_mid[e, 0, b] - g00 * b_mid[e, 1, b])
                else:
                    w = 0.5 * (g11 * b_mid[e, 0, b] - g01 * b_mid[e, 1, b])
                dS[0] = -2.0 * w * srz
                dS[1] = 2.0 * w * srz
                dS[2] = 0.0
                dS[3] = w * (srr - szz)
                for k in range(4):
                    CB[k, 2 * b + c] += dS[k]
        Ke[:, :] = 0.0
        for a in range(8):
            for b in range(8):
                s = 0.0
                for k in range(4):
                    s += B1[k, a] * CB[k, b]
                Ke[a, b] = V * s
        geometric_stiffness(xe, stress[e], Ke)
        for a in range(4):
            for b in range(4):
                kab = khg * gam[a] * gam[b]
                Ke[2 * a, 2 * b] += kab
                Ke[2 * a + 1, 2 * b + 1] += kab
        for a in range(8):
            for b in range(8):
                data[pos[e, a, b]] += Ke[a, b]
