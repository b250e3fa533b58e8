"""The 4-node axisymmetric quadrilateral: uniform-strain, one-point element with hourglass control.

Like ABAQUS's CAX4R, each element carries a single material point whose strain
is the *volume average* of the bilinear element's strain field (Flanagan &
Belytschko's uniform-strain operator, here with the axisymmetric weight 2 pi r):

    Bbar_a = (1/V) int B_a dV,   V = int 2 pi r dA,

integrated exactly with 2x2 Gauss points (``gradients``).  Rows of ``Bbar``
are (rr, zz, theta theta, rz engineering); dofs per node (u_r, u_z).

Why this element:
- volumetric locking: one material point per element imposes one volume
  constraint per element, like mean dilatation / B-bar, so nearly
  incompressible plastic flow (the cap's shear branch) does not lock;
- shear locking in bending: a pure bending field has no parasitic shear at a
  single centroidal point; bending is then carried by the hourglass
  stiffness, which is chosen to reproduce the exact pure-bending energy of a
  square element (see ``hourglass``);
- patch test: ``Bbar`` reproduces any linear displacement field's constant
  strain exactly and its internal forces are the exact integrals of a
  constant stress, so the axisymmetric patch test passes on distorted meshes;
- cost: one material call per element, four times fewer than 2x2 Gauss.

Hourglass control (stiffness type): the Flanagan-Belytschko vector
``gamma = h - (h.r) b_r - (h.z) b_z`` (h = (1, -1, 1, -1), b the averaged
gradients) is orthogonal to every linear field, so rigid motions and the
patch-test fields produce no hourglass force.  The generalised hourglass force
``Q_i = Q_i,n + k (gamma . du_i)`` (i = r, z) uses the stiffness
``k = E/(1 - nu^2) / 24 * V * sum_a |b_a|^2`` with E, nu at the element's
start-of-increment density, so it follows the current modulus of the powder
(which grows ~20-fold during pressing).  For a square element of side L this
equals the exact pure-bending stiffness E' t / 12 (t = 2 pi r); elongated
elements are stiffer in their soft mode by (1 + aspect^2)/2.  The hourglass
forces are not rotated with the material (rotations in die compaction are
small; a rigid rotation itself creates none, gamma being orthogonal to it).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

TWO_PI = 2.0 * math.pi
GAUSS = 1.0 / math.sqrt(3.0)
#: natural coordinates of the corners, counter-clockwise
XI = np.array([-1.0, 1.0, 1.0, -1.0])
ETA = np.array([-1.0, -1.0, 1.0, 1.0])
#: hourglass base vector
HG = np.array([1.0, -1.0, 1.0, -1.0])
#: fraction of the square-element pure-bending stiffness used (1 = exact for squares)
HOURGLASS_SCALE = 1.0


@njit(cache=True)
def gauss_point(xe, g, N, dxi, deta):
    """Shape functions N (4,) and their xi, eta derivatives (4,) at 2x2 Gauss point g,
    written in place; returns the Jacobian entries j11, j12, j21, j22 (mm) and r (mm) there."""
    xi = XI[g] * GAUSS
    eta = ETA[g] * GAUSS
    for a in range(4):
        N[a] = 0.25 * (1.0 + XI[a] * xi) * (1.0 + ETA[a] * eta)
        dxi[a] = 0.25 * XI[a] * (1.0 + ETA[a] * eta)
        deta[a] = 0.25 * ETA[a] * (1.0 + XI[a] * xi)
    j11 = j12 = j21 = j22 = r = 0.0
    for a in range(4):
        j11 += dxi[a] * xe[a, 0]
        j12 += dxi[a] * xe[a, 1]
        j21 += deta[a] * xe[a, 0]
        j22 += deta[a] * xe[a, 1]
        r += N[a] * xe[a, 0]
    return j11, j12, j21, j22, r


@njit(cache=True)
def gradients(xe, br, bz, bh):
    """Volume-averaged gradients of one element; returns (V, min det J).

    xe: (4, 2) node coordinates [r, z] mm.  Fills br, bz (4,) 1/mm (averaged
    dN/dr, dN/dz) and bh (4,) 1/mm (averaged N/r).  V: mm3, the 360 degree
    volume; min det J over the 2x2 Gauss points, mm2.
    """
    V = 0.0
    jmin = 1.0e300
    for a in range(4):
        br[a] = 0.0
        bz[a] = 0.0
        bh[a] = 0.0
    dxi = np.empty(4)
    deta = np.empty(4)
    N = np.empty(4)
    for g in range(4):
        j11, j12, j21, j22, r = gauss_point(xe, g, N, dxi, deta)
        det = j11 * j22 - j12 * j21
        jmin = min(jmin, det)
        w = TWO_PI * r * det
        V += w
        for a in range(4):
            # dN/dr = (j22 dxi - j12 deta)/det ; dN/dz = (-j21 dxi + j11 deta)/det
            br[a] += TWO_PI * r * (j22 * dxi[a] - j12 * deta[a])
            bz[a] += TWO_PI * r * (-j21 * dxi[a] + j11 * deta[a])
            bh[a] += TWO_PI * det * N[a]
    for a in range(4):
        br[a] /= V
        bz[a] /= V
        bh[a] /= V
    return V, jmin


@njit(cache=True)
def hourglass(xe, br, bz, V, E, nu, gamma):
    """Hourglass vector gamma (4,) (filled) and stiffness k (N/mm) of one element."""
    hr = 0.0
    hz = 0.0
    for a in range(4):
        hr += HG[a] * xe[a, 0]
        hz += HG[a] * xe[a, 1]
    bb = 0.0
    for a in range(4):
        gamma[a] = HG[a] - hr * br[a] - hz * bz[a]
        bb += br[a] * br[a] + bz[a] * bz[a]
    return HOURGLASS_SCALE * E / (1.0 - nu * nu) / 24.0 * V * bb


@njit(cache=True)
def element_bmatrix(br, bz, bh, B):
    """Fill B (4, 8): strain rows (rr, zz, theta, rz engineering) x dofs (r0, z0, r1, z1, ...)."""
    B[:, :] = 0.0
    for a in range(4):
        B[0, 2 * a] = br[a]
        B[1, 2 * a + 1] = bz[a]
        B[2, 2 * a] = bh[a]
        B[3, 2 * a] = bz[a]
        B[3, 2 * a + 1] = br[a]


@njit(cache=True, inline='always')
def element_nodes(nodes, elements, e, xe):
    """Gather the (r, z) coordinates (mm) of element e's 4 nodes from nodes (n_nodes, 2) into xe (4, 2)."""
    for a in range(4):
        xe[a, 0] = nodes[elements[e, a], 0]
        xe[a, 1] = nodes[elements[e, a], 1]


@njit(cache=True)
def volumes(nodes, elements):
    """Element volumes V (n_el,) mm3 (360 degrees) and min det J (n_el,) mm2 of a configuration."""
    n = elements.shape[0]
    V = np.empty(n)
    jmin = np.empty(n)
    xe = np.empty((4, 2))
    br = np.empty(4)
    bz = np.empty(4)
    bh = np.empty(4)
    for e in range(n):
        element_nodes(nodes, elements, e, xe)
        V[e], jmin[e] = gradients(xe, br, bz, bh)
    return V, jmin


@njit(cache=True)
def jacobians(nodes, elements):
    """det J (n_el, 4) mm2 at the 2x2 Gauss points (for the jacobian_ratio distortion check)."""
    n = elements.shape[0]
    out = np.empty((n, 4))
    xe = np.empty((4, 2))
    N = np.empty(4)
    dxi = np.empty(4)
    deta = np.empty(4)
    for e in range(n):
        element_nodes(nodes, elements, e, xe)
        for g in range(4):
            j11, j12, j21, j22, _ = gauss_point(xe, g, N, dxi, deta)
            out[e, g] = j11 * j22 - j12 * j21
    return out


@njit(cache=True)
def geometric_stiffness(xe, s, Kg):
    """Kg (8, 8) += d(V Bbar^T sigma)/dx at fixed Cauchy stress s (6,) [rr, zz, theta, rz, ., .].

    V Bbar is a quadratic polynomial of the node coordinates (products of
    r_g and the Jacobian entries at each Gauss point), so this derivative is
    exact: it is the initial-stress stiffness of the uniform-strain element,
    including the change of volume and of the gradient operator.
    """
    srr, szz, sth, srz = s[0], s[1], s[2], s[3]
    dxi = np.empty(4)
    deta = np.empty(4)
    N = np.empty(4)
    for g in range(4):
        j11, j12, j21, j22, r = gauss_point(xe, g, N, dxi, deta)
        for a in range(4):
            ar = j22 * dxi[a] - j12 * deta[a]     # (V br_a) / (2 pi r_g) at this point
            az = -j21 * dxi[a] + j11 * deta[a]
            for b in range(4):
                cross = dxi[b] * deta[a] - deta[b] * dxi[a]
                # derivatives w.r.t. r_b
                dAr = N[b] * ar
                dAz = N[b] * az + r * cross
                dAh = N[a] * (dxi[b] * j22 - deta[b] * j12)
                Kg[2 * a, 2 * b] += TWO_PI * (srr * dAr + srz * dAz + sth * dAh)
                Kg[2 * a + 1, 2 * b] += TWO_PI * (srz * dAr + szz * dAz)
                # derivatives w.r.t. z_b
                dAr = -r * cross
                dAh = N[a] * (j11 * deta[b] - j21 * dxi[b])
                Kg[2 * a, 2 * b + 1] += TWO_PI * (srr * dAr + sth * dAh)
                Kg[2 * a + 1, 2 * b + 1] += TWO_PI * (srz * dAr)
