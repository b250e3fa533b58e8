"""Updated-Lagrangian kinematics of one increment in 3-D: strain increment and incremental rotation.

The 3-D counterpart of :mod:`solver.fe.kinematics` (Hughes & Winget's midpoint
scheme).  With x_n, x_{n+1} the element's node coordinates at the start and end
of the increment and x_h = (x_n + x_{n+1})/2:

- ``G = sum_a du_a (x) b_a(x_h)`` (3x3, G[i, j] = d du_i / d x_h,j, the
  gradient of the displacement increment w.r.t. the midpoint configuration);
- strain increment: the eigenvalues ``d`` of ``sym(G)`` (cyclic Jacobi, to
  round-off) are mapped by ``d -> 2 atanh(d/2)``, which turns the midpoint
  rule's ``2 (lambda - 1)/(lambda + 1)`` into ``ln(lambda)`` exactly, so a
  coaxial stretch along any axis accumulates the exact logarithmic strain
  however large the increments;
- rotation: ``dR = (I - W/2)^-1 (I + W/2)``, W = skew(G); for a rigid
  rotation sym(G) = 0 exactly and dR is exactly that rotation (G is then the
  inverse Cayley transform of it), so stress invariants survive any rigid
  rotation (objectivity);
- the strain increment, which lives in the midpoint configuration, is turned
  through the half rotation (the same axis, half the angle) to the end
  configuration; the scheme then integrates the Jaumann rate to second order.

In Gibbs-vector form, with w the axial vector of W (W v = w x v) and
s = w/2: dR = I + 2/(1 + s.s) ([s]x + [s]x^2) (angle 2 atan|s|), and the half
rotation is I + c [s]x + c^2/(1 + c) [s]x^2 with c = 1/sqrt(1 + s.s) (angle
atan|s|); in 2-D both reduce to the 2-D module's formulas.

The start-of-increment stress and plastic strain are rotated by dR before the
material update (``rotate``).  Voigt order (xx, yy, zz, xy, yz, xz), shear
strains engineering, as the material API.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Voigt index pairs (xx, yy, zz, xy, yz, xz)
VI = np.array([0, 1, 2, 0, 1, 0])
VJ = np.array([0, 1, 2, 1, 2, 2])
#: sweep cap of the Jacobi eigensolver (3x3 converges to round-off in <= ~6)
JACOBI_SWEEPS = 50


@njit(cache=True)
def log_map(d):
    """Midpoint strain d -> logarithmic strain: ln((2 + d)/(2 - d)) = 2 atanh(d/2)."""
    return math.log((2.0 + d) / (2.0 - d))


@njit(cache=True)
def symmetric_eigen(A, lam, Q):
    """Eigen-decomposition of a symmetric A (3, 3) by cyclic Jacobi: A = Q diag(lam) Q^T.

    Fills lam (3,) and Q (3, 3) (orthonormal columns); A is not changed.
    Deterministic (fixed sweep order, Rutishauser's stable rotation); an
    off-diagonal entry negligible against both diagonal entries is dropped
    after four sweeps, so the loop ends with the off-diagonal exactly zero.
    """
    a = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            a[i, j] = 0.5 * (A[i, j] + A[j, i])
            Q[i, j] = 1.0 if i == j else 0.0
    for sweep in range(JACOBI_SWEEPS):
        if a[0, 1] == 0.0 and a[0, 2] == 0.0 and a[1, 2] == 0.0:
            break
        for pq in range(3):
            p = 0 if pq < 2 else 1
            q = 1 if pq == 0 else 2
            r = 3 - p - q
            apq = a[p, q]
            if apq == 0.0:
                continue
            g = 100.0 * abs(apq)
            if sweep > 3 and abs(a[p, p]) + g == abs(a[p, p]) and abs(a[q, q]) + g == abs(a[q, q]):
                a[p, q] = 0.0
                a[q, p] = 0.0
                continue
            h = a[q, q] - a[p, p]
            if abs(h) + g == abs(h):
                t = apq / h
            else:
                theta = 0.5 * h / apq
                t = 1.0 / (abs(theta) + math.sqrt(1.0 + theta * theta))
                if theta < 0.0:
                    t = -t
            c = 1.0 / math.sqrt(1.0 + t * t)
            s = t * c
            tau = s / (1.0 + c)
            h = t * apq
            a[p, p] -= h
            a[q, q] += h
            a[p, q] = 0.0
            a[q, p] = 0.0
            arp = a[r, p]
            arq = a[r, q]
            a[r, p] = arp - s * (arq + arp * tau)
            a[p, r] = a[r, p]
            a[r, q] = arq + s * (arp - arq * tau)
            a[q, r] = a[r, q]
            for k in range(3):
                qkp = Q[k, p]
                qkq = Q[k, q]
                Q[k, p] = qkp - s * (qkq + qkp * tau)
                Q[k, q] = qkq + s * (qkp - qkq * tau)
    for i in range(3):
        lam[i] = a[i, i]


@njit(cache=True)
def half_rotation(G, Rh):
    """Rh (3, 3): the half of the increment's rotation (same axis, half the angle of dR) from G (3, 3)."""
    s0 = 0.25 * (G[2, 1] - G[1, 2])
    s1 = 0.25 * (G[0, 2] - G[2, 0])
    s2 = 0.25 * (G[1, 0] - G[0, 1])
    ss = s0 * s0 + s1 * s1 + s2 * s2
    c = 1.0 / math.sqrt(1.0 + ss)
    f = c * c / (1.0 + c)
    # I + c [s]x + f [s]x^2, [s]x^2 = s s^T - ss I
    Rh[0, 0] = 1.0 + f * (s0 * s0 - ss)
    Rh[1, 1] = 1.0 + f * (s1 * s1 - ss)
    Rh[2, 2] = 1.0 + f * (s2 * s2 - ss)
    Rh[0, 1] = -c * s2 + f * s0 * s1
    Rh[1, 0] = c * s2 + f * s0 * s1
    Rh[0, 2] = c * s1 + f * s0 * s2
    Rh[2, 0] = -c * s1 + f * s0 * s2
    Rh[1, 2] = -c * s0 + f * s1 * s2
    Rh[2, 1] = c * s0 + f * s1 * s2


@njit(cache=True)
def strain_rotation(G, de, dR):
    """Strain increment de (6,) (engineering shear, log strain) and rotation dR (3, 3) from G (3, 3).

    de = Rh Q diag(2 atanh(d/2)) Q^T Rh^T with sym(G) = Q diag(d) Q^T and Rh the half rotation;
    dR = (I - W/2)^-1 (I + W/2), W = skew(G).
    """
    lam = np.empty(3)
    Q = np.empty((3, 3))
    Rh = np.empty((3, 3))
    symmetric_eigen(G, lam, Q)
    half_rotation(G, Rh)
    f0 = log_map(lam[0])
    f1 = log_map(lam[1])
    f2 = log_map(lam[2])
    # P = Rh Q: the eigenvectors turned to the end configuration
    P = np.empty((3, 3))
    for i in range(3):
        for k in range(3):
            P[i, k] = Rh[i, 0] * Q[0, k] + Rh[i, 1] * Q[1, k] + Rh[i, 2] * Q[2, k]
    for v in range(6):
        i = VI[v]
        j = VJ[v]
        e = P[i, 0] * f0 * P[j, 0] + P[i, 1] * f1 * P[j, 1] + P[i, 2] * f2 * P[j, 2]
        de[v] = e if v < 3 else 2.0 * e
    # Cayley transform of W/2 (Gibbs vector s = w/2): rotation by 2 atan|s| about w
    s0 = 0.25 * (G[2, 1] - G[1, 2])
    s1 = 0.25 * (G[0, 2] - G[2, 0])
    s2 = 0.25 * (G[1, 0] - G[0, 1])
    ss = s0 * s0 + s1 * s1 + s2 * s2
    f = 2.0 / (1.0 + ss)
    dR[0, 0] = 1.0 + f * (s0 * s0 - ss)
    dR[1, 1] = 1.0 + f * (s1 * s1 - ss)
    dR[2, 2] = 1.0 + f * (s2 * s2 - ss)
    dR[0, 1] = f * (-s2 + s0 * s1)
    dR[1, 0] = f * (s2 + s0 * s1)
    dR[0, 2] = f * (s1 + s0 * s2)
    dR[2, 0] = f * (-s1 + s0 * s2)
    dR[1, 2] = f * (-s0 + s1 * s2)
    dR[2, 1] = f * (s0 + s1 * s2)


@njit(cache=True)
def rotate(dR, v, engineering, out):
    """out (6,) = dR S dR^T in Voigt form, S the symmetric tensor of v (6,) [xx, yy, zz, xy, yz, xz].

    ``engineering``: v's shear entries are engineering strains (halved before, doubled after).
    out may not be v.
    """
    f = 0.5 if engineering else 1.0
    S = np.empty((3, 3))
    S[0, 0] = v[0]
    S[1, 1] = v[1]
    S[2, 2] = v[2]
    S[0, 1] = S[1, 0] = f * v[3]
    S[1, 2] = S[2, 1] = f * v[4]
    S[0, 2] = S[2, 0] = f * v[5]
    T = np.empty((3, 3))
    for i in range(3):
        for k in range(3):
            T[i, k] = dR[i, 0] * S[0, k] + dR[i, 1] * S[1, k] + dR[i, 2] * S[2, k]
    for k in range(6):
        i = VI[k]
        j = VJ[k]
        o = T[i, 0] * dR[j, 0] + T[i, 1] * dR[j, 1] + T[i, 2] * dR[j, 2]
        out[k] = o if k < 3 else o / f


@njit(cache=True)
def midpoint_gradient(du, b, G):
    """G (3, 3), G[i, j] = sum_a du[a, i] b[j, a]; du (8, 3) mm, b (3, 8) 1/mm at the midpoint."""
    for i in range(3):
        for j in range(3):
            s = 0.0
            for a in range(8):
                s += du[a, i] * b[j, a]
            G[i, j] = s
