"""Updated-Lagrangian kinematics of one increment: strain increment and incremental rotation.

Midpoint (Hughes & Winget 1980) scheme.  With x_n, x_{n+1} the element's node
coordinates at the start and end of the increment and x_h = (x_n + x_{n+1})/2:

- ``G = sum_a du_a (x) bbar_a(x_h)`` (2x2, the (r, z) gradient of the
  displacement increment w.r.t. the midpoint configuration), ``d_theta =
  sum_a hbar_a(x_h) du_r,a`` (the volume average of du_r / r_h);
  (the hoop term is this volume average rather than ln(r_{n+1}/r_n) at the
  centroid because only the average keeps the patch test exact on distorted
  meshes; for a uniform hoop stretch both give ln(r_{n+1}/r_n) exactly);
- strain increment: the eigenvalues ``d`` of ``sym(G)`` and ``d_theta`` are
  mapped by ``d -> 2 atanh(d/2)``, which turns the midpoint rule's
  ``2 (lambda - 1)/(lambda + 1)`` into ``ln(lambda)`` exactly, so a coaxial
  stretch (closed die, hoop stretch r_{n+1}/r_n) accumulates the exact
  logarithmic strain however large the increments;
- rotation: ``dR = (I - W/2)^-1 (I + W/2)``, W = skew(G); for a rigid
  rotation sym(G) = 0 exactly and dR is exactly that rotation, so stress
  invariants survive any rigid rotation (objectivity);
- the strain increment, which lives in the midpoint configuration, is turned
  through the half rotation to the end configuration; the scheme then
  integrates the Jaumann rate to second order (simple-shear test).

The start-of-increment stress and plastic strain are rotated by dR before the
material update (``rotate``).  Voigt order (rr, zz, theta, rz, -, -) = the
material API's (xx, yy, zz, xy, yz, xz); shear strains are engineering.
"""
from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def log_map(d):
    """Midpoint strain d -> logarithmic strain: ln((2 + d)/(2 - d)) = 2 atanh(d/2)."""
    return math.log((2.0 + d) / (2.0 - d))


@njit(cache=True)
def strain_rotation(G, d_theta, de, dR):
    """Strain increment de (6,) (engineering shear) and rotation dR (2, 2) from G (2, 2), d_theta."""
    a = G[0, 0]
    b = G[1, 1]
    c = 0.5 * (G[0, 1] + G[1, 0])
    w = 0.5 * (G[1, 0] - G[0, 1])     # W = [[0, -w], [w, 0]]
    # eigen-decomposition of the symmetric 2x2 [[a, c], [c, b]]
    m = 0.5 * (a + b)
    h = math.sqrt(0.25 * (a - b) ** 2 + c * c)
    l1 = m + h
    l2 = m - h
    if h > 1e-300:
        cos2 = (a - b) / (2.0 * h)
        sin2 = c / h
    else:
        cos2 = 1.0
        sin2 = 0.0
    f1 = log_map(l1)
    f2 = log_map(l2)
    fm = 0.5 * (f1 + f2)
    fh = 0.5 * (f1 - f2)
    # the strain increment lives in the midpoint configuration: turn it through the
    # half rotation atan(w/2) to the end configuration (second-order accuracy)
    t = 0.5 * w
    ch = 1.0 / math.sqrt(1.0 + t * t)
    sh = t * ch
    c2 = ch * ch - sh * sh
    s2 = 2.0 * ch * sh
    # rotating the deviatoric-in-plane part by phi turns its 2-phi angle: cos2, sin2 -> + 2 phi
    de[0] = fm + fh * (cos2 * c2 - sin2 * s2)
    de[1] = fm - fh * (cos2 * c2 - sin2 * s2)
    de[2] = log_map(d_theta)
    de[3] = 2.0 * fh * (sin2 * c2 + cos2 * s2)
    de[4] = 0.0
    de[5] = 0.0
    # Cayley transform of W/2: rotation by 2 atan(w/2)
    s = 1.0 / (1.0 + t * t)
    dR[0, 0] = (1.0 - t * t) * s
    dR[1, 1] = dR[0, 0]
    dR[1, 0] = 2.0 * t * s
    dR[0, 1] = -dR[1, 0]


@njit(cache=True)
def rotate(dR, v, engineering, out):
    """out = dR v dR^T for the (r, z) block of a Voigt vector v (6,); theta and the rest unchanged.

    ``engineering``: v's shear entries are engineering strains (halved before, doubled after).
    """
    f = 0.5 if engineering else 1.0
    s00 = v[0]
    s11 = v[1]
    s01 = v[3] * f
    r00, r01, r10, r11 = dR[0, 0], dR[0, 1], dR[1, 0], dR[1, 1]
    # T = dR S
    t00 = r00 * s00 + r01 * s01
    t01 = r00 * s01 + r01 * s11
    t10 = r10 * s00 + r11 * s01
    t11 = r10 * s01 + r11 * s11
    out[0] = t00 * r00 + t01 * r01
    out[1] = t10 * r10 + t11 * r11
    out[3] = (t00 * r10 + t01 * r11) / f
    out[2] = v[2]
    out[4] = v[4]
    out[5] = v[5]


@njit(cache=True)
def midpoint_gradient(du, br, bz, bh, G):
    """G (2, 2) = sum_a du_a (x) (br_a, bz_a) and d_theta = sum_a bh_a du_r,a; du (4, 2) mm."""
    G[:, :] = 0.0
    dth = 0.0
    for a in range(4):
        G[0, 0] += du[a, 0] * br[a]
        G[0, 1] += du[a, 0] * bz[a]
        G[1, 0] += du[a, 1] * br[a]
        G[1, 1] += du[a, 1] * bz[a]
        dth += du[a, 0] * bh[a]
    return dth
