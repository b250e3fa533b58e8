"""The 8-node hexahedron: uniform-strain, one-point element with hourglass control.

The 3-D counterpart of :mod:`solver.fe.element` (ABAQUS's C3D8R).  Each
element carries one material point whose strain is the *volume average* of the
trilinear element's strain field (Flanagan & Belytschko's uniform-strain
operator):

    b_a = (1/V) int dN_a/dx dV,   V = int dV,

integrated exactly with 2x2x2 Gauss points (``gradients``): det J and the
cofactors of J that make up det J dN/dx have degree <= 2 in each natural
coordinate, and the 2-point rule is exact to degree 3.  Node order
VTK_HEXAHEDRON (0-3 the bottom face counter-clockwise seen from +z, 4-7 above
them); dofs per node (u_x, u_y, u_z), element dof 3a + c; strain rows
(xx, yy, zz, xy, yz, xz) with engineering shear, as the material API.  Units:
mm, N, MPa.

Why this element (as in 2-D): one volume constraint per element (no
volumetric locking of the plastic flow), no parasitic shear at the single
centroidal point (bending carried by the hourglass stiffness), the patch test
passes on distorted meshes (b reproduces a linear field's constant strain, and
V b_a are the exact integrals, so a constant stress is in equilibrium), and one
material call per element.

Hourglass control (stiffness type): the four base vectors of the hex, the
products of the corners' natural coordinates h1 = eta zeta, h2 = xi zeta,
h3 = xi eta, h4 = xi eta zeta, made orthogonal to every linear field by
Flanagan & Belytschko's ``gamma_alpha = h_alpha - (h_alpha . x_i) b_i``
(because sum_a x_a (x) b_a = I and sum_a b_a = 0), so rigid motions and the
patch-test fields produce no hourglass force.  The generalised hourglass force
``Q_alpha,i = Q_alpha,i,n + k (gamma_alpha . du_i)`` uses

    k = E/(1 - nu^2) / 72 * V * sum_a |b_a|^2,

with E, nu at the element's start-of-increment density, so it follows the
powder's modulus as it compacts.  Derivation: for a cube of side L,
b_a = (xi_a, eta_a, zeta_a)/(4 L), gamma = h, V sum |b_a|^2 = 3 L/2.  Its
bending mode u_x = a xi eta (nodal values a h3) has zero centroid strain;
pure bending of the same field, eps_xx = (2 a / L) eta, stores
(1/2) E' int eps_xx^2 dV = (2/3) E' a^2 L, and the hourglass stores
(1/2) k (gamma . u)^2 = 32 k a^2, hence k = E' L / 48 = E'/72 V sum|b|^2.
The six bending modes of the cube (u_x with h2, h3; u_y with h1, h3; u_z with
h1, h2) all get that exact energy.  Why E' = E/(1 - nu^2), the plane-strain
(wide-plate) bending modulus: it is the 2-D element's choice, so a cube here
and a square there carry the same hourglass stiffness per unit thickness; it
lies between the slender-beam value E (9 % lower at nu = 0.29) and the
laterally constrained lambda + 2 mu, which would lock as nu -> 1/2 (E' stays
<= 4E/3).  The other six modes get the same k: the twist modes (u_x with h1
...) are then 1/(1 - nu) times stiffer than their shear energy, the h4 modes
(no bending counterpart, pure spurious modes) 3 times stiffer than their
normal-strain energy, which only helps suppress them.  An elongated box
(sides L_x, L_y, L_z) is stiffer in the mode that bends along x by
(1 + (L_x/L_y)^2 + (L_x/L_z)^2)/3, the counterpart of 2-D's (1 + aspect^2)/2.
As in 2-D the hourglass forces are not rotated with the material (a rigid
rotation itself creates none, gamma being orthogonal to it).  Unlike the 2-D
element's k gamma gamma^T, the hourglass tangent here is the exact derivative
of the hourglass force (``hourglass_stiffness``).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

GAUSS = 1.0 / math.sqrt(3.0)
#: natural coordinates of the corners, VTK_HEXAHEDRON order
XI = np.array([-1.0, 1.0, 1.0, -1.0, -1.0, 1.0, 1.0, -1.0])
ETA = np.array([-1.0, -1.0, 1.0, 1.0, -1.0, -1.0, 1.0, 1.0])
ZETA = np.array([-1.0, -1.0, -1.0, -1.0, 1.0, 1.0, 1.0, 1.0])
#: hourglass base vectors h1..h4 (4, 8)
HG = np.array([ETA * ZETA, XI * ZETA, XI * ETA, XI * ETA * ZETA])
#: fraction of the cube's pure-bending stiffness used (1 = exact for cubes)
HOURGLASS_SCALE = 1.0


def _tables():
    """Shape functions N (8 points, 8 nodes), their natural derivatives DN (8, 8, 3) at the
    2x2x2 Gauss points (point g next to corner g), and the constant tensor T (8, 8, 8),
    T[a, b, d] = sum_g DN_d . (DN_a x DN_b), such that d(V b_a)/dx_b = e_c x (sum_d T[a, b, d] x_d)."""
    nat = np.column_stack([XI, ETA, ZETA])
    N = np.empty((8, 8))
    DN = np.empty((8, 8, 3))
    for g in range(8):
        p = nat[g] * GAUSS
        f = 1.0 + nat * p                      # (8, 3): 1 + xi_a xi etc.
        N[g] = 0.125 * f.prod(axis=1)
        DN[g, :, 0] = 0.125 * nat[:, 0] * f[:, 1] * f[:, 2]
        DN[g, :, 1] = 0.125 * nat[:, 1] * f[:, 0] * f[:, 2]
        DN[g, :, 2] = 0.125 * nat[:, 2] * f[:, 0] * f[:, 1]
    T = np.einsum("gdi,gaj,gbk,ijk->abd", DN, DN, DN, _LEVI)
    return N, DN, T


_LEVI = np.zeros((3, 3, 3))
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _LEVI[_i, _j, _k] = 1.0
    _LEVI[_i, _k, _j] = -1.0
SHAPE, DSHAPE, TRIPLE = _tables()


@njit(cache=True)
def jacobian(xe, g, J):
    """J (3, 3) at Gauss point g, rows d x / d xi, d x / d eta, d x / d zeta (mm); returns det J (mm3)."""
    for i in range(3):
        for c in range(3):
            s = 0.0
            for a in range(8):
                s += DSHAPE[g, a, i] * xe[a, c]
            J[i, c] = s
    return (J[0, 0] * (J[1, 1] * J[2, 2] - J[1, 2] * J[2, 1])
            - J[0, 1] * (J[1, 0] * J[2, 2] - J[1, 2] * J[2, 0])
            + J[0, 2] * (J[1, 0] * J[2, 1] - J[1, 1] * J[2, 0]))


@njit(cache=True)
def gradients(xe, b):
    """Volume-averaged gradients of one element; returns (V mm3, min det J mm3 over the Gauss points).

    xe: (8, 3) node coordinates mm.  Fills b (3, 8) 1/mm, b[i, a] = (1/V) int dN_a/dx_i dV.
    det J dN_a/dx = (t2 x t3) N_a,xi + (t3 x t1) N_a,eta + (t1 x t2) N_a,zeta, t_i the rows of J.
    """
    J = np.empty((3, 3))
    C = np.empty((3, 3))
    for c in range(3):
        for a in range(8):
            b[c, a] = 0.0
    V = 0.0
    jmin = 1.0e300
    for g in range(8):
        det = jacobian(xe, g, J)
        jmin = min(jmin, det)
        V += det
        # C[i] = t_j x t_k for (i, j, k) cyclic: det J times the dual basis vectors
        for i in range(3):
            j = (i + 1) % 3
            k = (i + 2) % 3
            C[i, 0] = J[j, 1] * J[k, 2] - J[j, 2] * J[k, 1]
            C[i, 1] = J[j, 2] * J[k, 0] - J[j, 0] * J[k, 2]
            C[i, 2] = J[j, 0] * J[k, 1] - J[j, 1] * J[k, 0]
        for a in range(8):
            d0 = DSHAPE[g, a, 0]
            d1 = DSHAPE[g, a, 1]
            d2 = DSHAPE[g, a, 2]
            for c in range(3):
                b[c, a] += C[0, c] * d0 + C[1, c] * d1 + C[2, c] * d2
    for c in range(3):
        for a in range(8):
            b[c, a] /= V
    return V, jmin


@njit(cache=True)
def hourglass(xe, b, V, E, nu, gamma):
    """Hourglass vectors gamma (4, 8) (filled, dimensionless) and stiffness k (N/mm) of one element.

    xe (8, 3) mm, b (3, 8) 1/mm the element's averaged gradients, V mm3, E MPa, nu.
    """
    bb = 0.0
    for c in range(3):
        for a in range(8):
            bb += b[c, a] * b[c, a]
    for al in range(4):
        h0 = 0.0
        h1 = 0.0
        h2 = 0.0
        for a in range(8):
            h0 += HG[al, a] * xe[a, 0]
            h1 += HG[al, a] * xe[a, 1]
            h2 += HG[al, a] * xe[a, 2]
        for a in range(8):
            gamma[al, a] = HG[al, a] - h0 * b[0, a] - h1 * b[1, a] - h2 * b[2, a]
    return HOURGLASS_SCALE * E / (1.0 - nu * nu) / 72.0 * V * bb


@njit(cache=True, inline='always')
def element_nodes(nodes, elements, e, xe):
    """Gather the coordinates (mm) of element e's 8 nodes from nodes (n_nodes, 3) into xe (8, 3)."""
    for a in range(8):
        i = elements[e, a]
        xe[a, 0] = nodes[i, 0]
        xe[a, 1] = nodes[i, 1]
        xe[a, 2] = nodes[i, 2]


@njit(cache=True)
def volumes(nodes, elements):
    """Element volumes V (n_el,) mm3 and min det J (n_el,) mm3 of a configuration.

    nodes (n_nodes, 3) mm, elements (n_el, 8) int, VTK_HEXAHEDRON order.
    """
    n = elements.shape[0]
    V = np.empty(n)
    jmin = np.empty(n)
    xe = np.empty((8, 3))
    b = np.empty((3, 8))
    for e in range(n):
        element_nodes(nodes, elements, e, xe)
        V[e], jmin[e] = gradients(xe, b)
    return V, jmin


@njit(cache=True)
def jacobians(nodes, elements):
    """det J (n_el, 8) mm3 at the 2x2x2 Gauss points (point g next to corner g; distortion checks).

    The volume is 1 x the sum over the points (unit weights): a cube of side L has det J = L^3/8.
    """
    n = elements.shape[0]
    out = np.empty((n, 8))
    xe = np.empty((8, 3))
    J = np.empty((3, 3))
    for e in range(n):
        element_nodes(nodes, elements, e, xe)
        for g in range(8):
            out[e, g] = jacobian(xe, g, J)
    return out


@njit(cache=True)
def pair_vectors(xe, w):
    """w (8, 8, 3) mm2: w[a, b] = sum_d TRIPLE[a, b, d] x_d, so that d(V b_a)/dx_(b, c) = e_c x w[a, b].

    Antisymmetric in (a, b); with it V b_a = (1/2) sum_b x_b x w[a, b] and dV/dx_b = V b_b.
    """
    for a in range(8):
        w[a, a, 0] = 0.0
        w[a, a, 1] = 0.0
        w[a, a, 2] = 0.0
        for b in range(a + 1, 8):
            w0 = 0.0
            w1 = 0.0
            w2 = 0.0
            for d in range(8):
                t = TRIPLE[a, b, d]
                if t != 0.0:
                    w0 += t * xe[d, 0]
                    w1 += t * xe[d, 1]
                    w2 += t * xe[d, 2]
            w[a, b, 0] = w0
            w[a, b, 1] = w1
            w[a, b, 2] = w2
            w[b, a, 0] = -w0
            w[b, a, 1] = -w1
            w[b, a, 2] = -w2


@njit(cache=True)
def geometric_stiffness(xe, s, Kg):
    """Kg (24, 24) N/mm += d(V Bbar^T sigma)/dx at fixed Cauchy stress s (6,) MPa [xx, yy, zz, xy, yz, xz].

    The internal force of node a is f_a = sigma (V b_a), and V b_a is a quadratic
    polynomial of the node coordinates.  Differentiating the Gauss-point form
    of ``gradients`` exactly gives d(V b_a)/dx_(b, c) = e_c x w_ab with
    w_ab = sum_g J_g^T (DN_a x DN_b) = sum_d T[a, b, d] x_d (T = ``TRIPLE``,
    the Gauss sums of the natural derivatives' triple products, a constant),
    antisymmetric in (a, b).  So the block (a, b) is -sigma [w_ab]_x: the exact
    initial-stress stiffness of the uniform-strain element, including the change
    of volume and of the gradient operator.
    """
    w = np.empty((8, 8, 3))
    pair_vectors(xe, w)
    geometric_from_pairs(w, s, Kg)


@njit(cache=True)
def geometric_from_pairs(w, s, Kg):
    """``geometric_stiffness`` from the pair vectors w (8, 8, 3) of ``pair_vectors``."""
    s00 = s[0]
    s11 = s[1]
    s22 = s[2]
    s01 = s[3]
    s12 = s[4]
    s02 = s[5]
    P = np.empty((3, 3))
    for a in range(8):
        for b in range(a + 1, 8):
            w0 = w[a, b, 0]
            w1 = w[a, b, 1]
            w2 = w[a, b, 2]
            # P = sigma [w]_x, [w]_x = [[0, -w2, w1], [w2, 0, -w0], [-w1, w0, 0]]
            P[0, 0] = s01 * w2 - s02 * w1
            P[0, 1] = -s00 * w2 + s02 * w0
            P[0, 2] = s00 * w1 - s01 * w0
            P[1, 0] = s11 * w2 - s12 * w1
            P[1, 1] = -s01 * w2 + s12 * w0
            P[1, 2] = s01 * w1 - s11 * w0
            P[2, 0] = s12 * w2 - s22 * w1
            P[2, 1] = -s02 * w2 + s22 * w0
            P[2, 2] = s02 * w1 - s12 * w0
            for i in range(3):
                for c in range(3):
                    Kg[3 * a + i, 3 * b + c] -= P[i, c]
                    Kg[3 * b + i, 3 * a + c] += P[i, c]


@njit(cache=True)
def hourglass_stiffness(xe, b, V, khg, gamma, w, du, Q, Ke):
    """Ke (24, 24) N/mm += the exact derivative of the hourglass force f_a = sum_alpha Q_alpha gamma_alpha,a.

    Q_alpha = Q_alpha,n + k q_alpha, q_alpha = sum_a gamma_alpha,a du_a.  xe (8, 3) mm the end
    configuration, b (3, 8) its averaged gradients, V mm3, khg, gamma from ``hourglass``, w (8, 8, 3)
    from ``pair_vectors``, du (8, 3) mm the increment's displacement, Q (4, 3) N the new hourglass
    forces.  With H_alpha = sum_d h_alpha,d x_d and db_a/dx_b = (e_c x w_ab - V b_a b_c,b)/V:

        d gamma_alpha,a / dx_(b, c) = -h_alpha,b b_c,a + (H_alpha . b_a) b_c,b - (w_ab x H_alpha)_c / V,
        d k / dx_(b, c) = k/(V beta) (2 sum_a (w_ab x b_a)_c - V beta b_c,b),  beta = sum_a |b_a|^2,

    so the tangent is k gamma gamma^T (per direction) + Q d gamma/dx + gamma (dk/dx q + k d gamma/dx . du).
    The 2-D element keeps only the first term; in 3-D the others matter: a finite rigid rotation in the
    increment makes d gamma/dx . du of the order of the angle (a 30 degree turn left a relative tangent
    error of 0.1 without them), and Q accumulates over the increments.
    """
    H = np.empty((4, 3))
    HB = np.empty((4, 8))
    for al in range(4):
        for c in range(3):
            t = 0.0
            for a in range(8):
                t += HG[al, a] * xe[a, c]
            H[al, c] = t
        for a in range(8):
            HB[al, a] = H[al, 0] * b[0, a] + H[al, 1] * b[1, a] + H[al, 2] * b[2, a]
    beta = 0.0
    for c in range(3):
        for a in range(8):
            beta += b[c, a] * b[c, a]
    kap = khg / (V * beta)
    iV = 1.0 / V
    # q = gamma du; L = sum_d du_d (x) b_d (end configuration); Z_alpha = L H_alpha
    q = np.empty((4, 3))
    L = np.empty((3, 3))
    Z = np.empty((4, 3))
    for i in range(3):
        for al in range(4):
            t = 0.0
            for a in range(8):
                t += gamma[al, a] * du[a, i]
            q[al, i] = t
        for c in range(3):
            t = 0.0
            for d in range(8):
                t += du[d, i] * b[c, d]
            L[i, c] = t
    for al in range(4):
        for i in range(3):
            Z[al, i] = L[i, 0] * H[al, 0] + L[i, 1] * H[al, 1] + L[i, 2] * H[al, 2]
    # sums over the four modes: P[i, b] = sum Q_i h_b, R[i, a] = sum Q_i (H . b_a), M[i] = sum Q_i H
    P = np.zeros((3, 8))
    R = np.zeros((3, 8))
    M = np.zeros((3, 3))
    for al in range(4):
        for i in range(3):
            Qi = Q[al, i]
            for a in range(8):
                P[i, a] += Qi * HG[al, a]
                R[i, a] += Qi * HB[al, a]
            for j in range(3):
                M[i, j] += Qi * H[al, j]
    # Y[i, b] = sum_d du_d,i w_db; dk (24,) = d k / dx
    Y = np.zeros((3, 8, 3))
    dk = np.empty(24)
    for bb in range(8):
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        for d in range(8):
            w0 = w[d, bb, 0]
            w1 = w[d, bb, 1]
            w2 = w[d, bb, 2]
            for i in range(3):
                u = du[d, i]
                Y[i, bb, 0] += u * w0
                Y[i, bb, 1] += u * w1
                Y[i, bb, 2] += u * w2
            # (w_db x b_d)
            s0 += w1 * b[2, d] - w2 * b[1, d]
            s1 += w2 * b[0, d] - w0 * b[2, d]
            s2 += w0 * b[1, d] - w1 * b[0, d]
        dk[3 * bb] = kap * (2.0 * s0 - V * beta * b[0, bb])
        dk[3 * bb + 1] = kap * (2.0 * s1 - V * beta * b[1, bb])
        dk[3 * bb + 2] = kap * (2.0 * s2 - V * beta * b[2, bb])
    # dQ[alpha, i, (b, c)] = dk q + k (gamma_b delta_ic + sum_d d gamma_d / dx_(b, c) du_d,i)
    dQ = np.empty((4, 3, 24))
    for al in range(4):
        h0 = H[al, 0]
        h1 = H[al, 1]
        h2 = H[al, 2]
        for i in range(3):
            qa = q[al, i]
            za = Z[al, i]
            for bb in range(8):
                hb = HG[al, bb]
                y0 = Y[i, bb, 0]
                y1 = Y[i, bb, 1]
                y2 = Y[i, bb, 2]
                dQ[al, i, 3 * bb] = dk[3 * bb] * qa + khg * (-hb * L[i, 0] + b[0, bb] * za
                                                             - iV * (y1 * h2 - y2 * h1))
                dQ[al, i, 3 * bb + 1] = dk[3 * bb + 1] * qa + khg * (-hb * L[i, 1] + b[1, bb] * za
                                                                     - iV * (y2 * h0 - y0 * h2))
                dQ[al, i, 3 * bb + 2] = dk[3 * bb + 2] * qa + khg * (-hb * L[i, 2] + b[2, bb] * za
                                                                     - iV * (y0 * h1 - y1 * h0))
                dQ[al, i, 3 * bb + i] += khg * gamma[al, bb]
    # Ke[(a, i), :] += sum_alpha gamma_alpha,a dQ[alpha, i, :]  (rows of 24: vectorises)
    for a in range(8):
        for i in range(3):
            r = 3 * a + i
            for al in range(4):
                g = gamma[al, a]
                for col in range(24):
                    Ke[r, col] += g * dQ[al, i, col]
    # + Q d gamma / dx: -b_c,a P_i,b + b_c,b R_i,a - (w_ab x M_i)_c / V
    for a in range(8):
        for bb in range(8):
            wx = w[a, bb, 0]
            wy = w[a, bb, 1]
            wz = w[a, bb, 2]
            for i in range(3):
                m0 = M[i, 0]
                m1 = M[i, 1]
                m2 = M[i, 2]
                pb = P[i, bb]
                ra = R[i, a]
                r = 3 * a + i
                Ke[r, 3 * bb] += -b[0, a] * pb + b[0, bb] * ra - iV * (wy * m2 - wz * m1)
                Ke[r, 3 * bb + 1] += -b[1, a] * pb + b[1, bb] * ra - iV * (wz * m0 - wx * m2)
                Ke[r, 3 * bb + 2] += -b[2, a] * pb + b[2, bb] * ra - iV * (wx * m1 - wy * m0)
