"""Point functions of the DPC model: parameters, hardening, invariants, surfaces, potentials.

All functions are numba ``njit(cache=True)`` and take scalars or small arrays.
Voigt vectors (6,) are ordered xx, yy, zz, xy, yz, xz.  Gradients with respect
to the stress are "strain-like" Voigt vectors: the shear entries are
derivatives with respect to the Voigt shear stress, i.e. twice the tensor
derivative, so that ``D @ grad`` is a stress and ``grad`` an engineering strain.

Invariants (dpc-model.md): p = -tr(sigma)/3, S = sigma + p I, J2 = S:S/2,
J3 = det S, q = sqrt(3 J2), (r/q)^3 = 27 J3 / (2 q^3),
t = q/2 [1 + 1/K - (1 - 1/K)(r/q)^3] = a q - c J3/J2 with a = (1 + 1/K)/2,
c = 4.5 (1 - 1/K)/2.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .codes import Surface
from .arrays import (E_EXPONENTIAL, HARD_EXPONENTIAL, P_BETA, P_D, P_E, P_NU, P_R,
                     S_D, S_E_A, S_E_B, S_E_KIND, S_HARD_KIND, S_PB_FLOOR, S_RHO_TH, S_W)

CAP = int(Surface.CAP)
TRANSITION = int(Surface.TRANSITION)

#: q below this fraction of the stress scale counts as hydrostatic (t and its gradient vanish).
Q_TINY = 1.0e-13


@njit(cache=True)
def table_value(x, xs, ys, n):
    """Linear interpolation in (xs[:n], ys[:n]), held constant outside; returns (y, dy/dx)."""
    if n == 1 or x <= xs[0]:
        return ys[0], 0.0
    if x >= xs[n - 1]:
        return ys[n - 1], 0.0
    i = 1
    while xs[i] < x:
        i += 1
    slope = (ys[i] - ys[i - 1]) / (xs[i] - xs[i - 1])
    return ys[i - 1] + slope * (x - xs[i - 1]), slope


@njit(cache=True)
def elastic_parameters(scalars, dens_x, dens_y, dens_n, density):
    """E (MPa), nu at density (g/cm3); tables clamped at their ends, exponential E capped at
    theoretical density."""
    rho_th = scalars[S_RHO_TH]
    rel = min(density / rho_th, 1.0)
    if scalars[S_E_KIND] == E_EXPONENTIAL:
        E = scalars[S_E_A] * math.exp(scalars[S_E_B] * min(density, rho_th))
    else:
        E = table_value(rel, dens_x[P_E], dens_y[P_E], dens_n[P_E])[0]
    nu = table_value(rel, dens_x[P_NU], dens_y[P_NU], dens_n[P_NU])[0]
    return E, nu


@njit(cache=True)
def point_parameters(scalars, dens_x, dens_y, dens_n, density):
    """d (MPa), beta (rad), R, E (MPa), nu at density (g/cm3), tables clamped at their ends."""
    rel = min(density / scalars[S_RHO_TH], 1.0)
    d = table_value(rel, dens_x[P_D], dens_y[P_D], dens_n[P_D])[0]
    beta = table_value(rel, dens_x[P_BETA], dens_y[P_BETA], dens_n[P_BETA])[0]
    R = table_value(rel, dens_x[P_R], dens_y[P_R], dens_n[P_R])[0]
    E, nu = elastic_parameters(scalars, dens_x, dens_y, dens_n, density)
    return d, beta, R, E, nu


@njit(cache=True, inline='always')
def hardening(ev, scalars, hard_x, hard_y):
    """Cap position pb (MPa) and dpb/d ev_pl at the volumetric inelastic strain ev.

    Table: piecewise linear, constant outside.  Exponential law
    ev = W (1 - exp(-D pb)): pb = -ln(1 - ev/W)/D, floored at a small positive
    pb under dilatant softening; at or beyond W it returns (inf, inf).
    """
    if scalars[S_HARD_KIND] == HARD_EXPONENTIAL:
        W = scalars[S_W]
        D = scalars[S_D]
        if ev >= W:
            return np.inf, np.inf
        # reciprocals of the constants keep the divisions off the chain that depends on ev,
        # which return-mapping iterations traverse once per iteration
        inv_D = 1.0 / D
        pb = -math.log1p(ev * (-1.0 / W)) * inv_D
        floor = scalars[S_PB_FLOOR]
        if pb <= floor:
            return floor, 0.0
        return pb, inv_D / (W - ev)
    return table_value(ev, hard_x, hard_y, hard_x.shape[0])


@njit(cache=True)
def elastic_stiffness(E, nu, D):
    """Isotropic stiffness in Voigt form with engineering shear, written into D (6, 6), MPa."""
    lam = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    mu = E / (2.0 * (1.0 + nu))
    D[:, :] = 0.0
    for i in range(3):
        for j in range(3):
            D[i, j] = lam
        D[i, i] = lam + 2.0 * mu
        D[i + 3, i + 3] = mu
    return lam + 2.0 * mu / 3.0, mu


@njit(cache=True)
def _to_tensor(v, T):
    T[0, 0], T[1, 1], T[2, 2] = v[0], v[1], v[2]
    T[0, 1] = T[1, 0] = v[3]
    T[1, 2] = T[2, 1] = v[4]
    T[0, 2] = T[2, 0] = v[5]


@njit(cache=True)
def _to_strain_like(T, v):
    v[0], v[1], v[2] = T[0, 0], T[1, 1], T[2, 2]
    v[3] = 2.0 * T[0, 1]
    v[4] = 2.0 * T[1, 2]
    v[5] = 2.0 * T[0, 2]


@njit(cache=True)
def stress_invariants(sigma, K):
    """(p, q, t) of sigma (6,) MPa, without derivatives."""
    p = -(sigma[0] + sigma[1] + sigma[2]) / 3.0
    s0, s1, s2 = sigma[0] + p, sigma[1] + p, sigma[2] + p
    s3, s4, s5 = sigma[3], sigma[4], sigma[5]
    J2 = 0.5 * (s0 * s0 + s1 * s1 + s2 * s2) + s3 * s3 + s4 * s4 + s5 * s5
    q = math.sqrt(3.0 * J2)
    if K == 1.0 or q <= Q_TINY * (abs(p) + q + 1.0e-300):
        return p, q, q if K == 1.0 else 0.0
    J3 = s0 * (s1 * s2 - s4 * s4) - s3 * (s3 * s2 - s4 * s5) + s5 * (s3 * s4 - s1 * s5)
    return p, q, 0.5 * (1.0 + 1.0 / K) * q - 2.25 * (1.0 - 1.0 / K) * J3 / J2


@njit(cache=True)
def invariants(sigma, K, dp, dt, t_d2t, work, vwork):
    """Invariants of sigma (6,) and derivatives of t with respect to sigma.

    Returns (p, q, t).  Writes dp (6,) = d p / d sigma, dt (6,) = d t / d sigma
    and t_d2t (6, 6) = t * d^2 t / d sigma^2 (bounded at q -> 0, where the
    Hessian itself is not; at q = 0 exactly the isotropic limit is used).
    ``work`` (4, 3, 3) and ``vwork`` (5, 6) are scratch.
    """
    p = -(sigma[0] + sigma[1] + sigma[2]) / 3.0
    for i in range(3):
        dp[i] = -1.0 / 3.0
        dp[i + 3] = 0.0
    S = work[0]
    _to_tensor(sigma, S)
    for i in range(3):
        S[i, i] += p
    J2 = 0.5 * (S[0, 0] ** 2 + S[1, 1] ** 2 + S[2, 2] ** 2) + S[0, 1] ** 2 + S[1, 2] ** 2 + S[0, 2] ** 2
    q = math.sqrt(3.0 * J2)
    scale = abs(p) + q + 1.0e-300
    # Hessian of J2 in strain-like Voigt form: deviatoric projector with shear 2.
    if q <= Q_TINY * scale:
        dt[:] = 0.0
        t_d2t[:, :] = 0.0
        # isotropic limit of t d2t for K = 1: (3/2) d2J2 (see module docstring)
        for i in range(3):
            for j in range(3):
                t_d2t[i, j] = 1.5 * ((1.0 if i == j else 0.0) - 1.0 / 3.0)
            t_d2t[i + 3, i + 3] = 3.0
        return p, 0.0, 0.0
    if K == 1.0:
        # t = q: t d2t = (3/2) d2J2 - (9 / (4 q^2)) dJ2 x dJ2, dJ2 = S strain-like
        g = vwork[0]
        _to_strain_like(S, g)
        f = 1.5 / q
        c2 = 2.25 / (q * q)
        for i in range(6):
            dt[i] = f * g[i]
            for j in range(6):
                t_d2t[i, j] = -c2 * g[i] * g[j]
        for i in range(3):
            for j in range(3):
                t_d2t[i, j] += 1.5 * ((1.0 if i == j else 0.0) - 1.0 / 3.0)
            t_d2t[i + 3, i + 3] += 3.0
        return p, q, q
    a = 0.5 * (1.0 + 1.0 / K)
    c = 2.25 * (1.0 - 1.0 / K)
    S2 = work[1]
    for i in range(3):
        for j in range(3):
            S2[i, j] = S[i, 0] * S[0, j] + S[i, 1] * S[1, j] + S[i, 2] * S[2, j]
    J3 = (S[0, 0] * (S[1, 1] * S[2, 2] - S[1, 2] * S[2, 1])
          - S[0, 1] * (S[1, 0] * S[2, 2] - S[1, 2] * S[2, 0])
          + S[0, 2] * (S[1, 0] * S[2, 1] - S[1, 1] * S[2, 0]))
    t = a * q - c * J3 / J2
    # first derivatives: dJ2 = S, dJ3 = dev(S.S) (strain-like)
    dJ2 = vwork[0]
    dJ3 = vwork[1]
    _to_strain_like(S, dJ2)
    T = work[2]
    for i in range(3):
        for j in range(3):
            T[i, j] = S2[i, j] - (2.0 / 3.0) * J2 * (1.0 if i == j else 0.0)
    _to_strain_like(T, dJ3)
    f1 = a * 1.5 / q               # d(a q)/dJ2
    for k in range(6):
        dt[k] = f1 * dJ2[k] - c * (dJ3[k] / J2 - J3 * dJ2[k] / (J2 * J2))
    # second derivatives, column by column of a unit Voigt stress perturbation
    E = work[3]
    dS = work[1]  # S2 no longer needed
    col = vwork[2]
    unit = vwork[3]
    d2J2 = vwork[4]
    for k in range(6):
        unit[:] = 0.0
        unit[k] = 1.0
        _to_tensor(unit, E)
        tr = (E[0, 0] + E[1, 1] + E[2, 2]) / 3.0
        for i in range(3):
            E[i, i] -= tr
        # d2J2 column = dev(unit) strain-like; d2J3 column = dev(dS S + S dS) strain-like
        dJ2k = dJ2[k]  # = S : dev(unit)
        for i in range(3):
            for j in range(3):
                dS[i, j] = (E[i, 0] * S[0, j] + E[i, 1] * S[1, j] + E[i, 2] * S[2, j]
                            + S[i, 0] * E[0, j] + S[i, 1] * E[1, j] + S[i, 2] * E[2, j])
        trd = (dS[0, 0] + dS[1, 1] + dS[2, 2]) / 3.0
        for i in range(3):
            dS[i, i] -= trd
        _to_strain_like(dS, col)  # d2J3[:, k]
        _to_strain_like(E, d2J2)  # d2J2[:, k]
        for m in range(6):
            h = (f1 * d2J2[m] - f1 / (2.0 * J2) * dJ2[m] * dJ2k
                 - c * (col[m] / J2 - (dJ3[m] * dJ2k + dJ2[m] * dJ3[k]) / (J2 * J2)
                        - J3 * d2J2[m] / (J2 * J2) + 2.0 * J3 * dJ2[m] * dJ2k / (J2 * J2 * J2)))
            t_d2t[m, k] = t * h
    return p, q, t


@njit(cache=True)
def ellipse(x, u, A, B):
    """g = sqrt(A^2 x^2 + B^2 u^2) and its first and second partials (g, gx, gu, gxx, gxu, guu)."""
    g = math.sqrt(A * A * x * x + B * B * u * u)
    if g == 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    gx = A * A * x / g
    gu = B * B * u / g
    g3 = g * g * g
    ab = A * A * B * B
    return g, gx, gu, ab * u * u / g3, -ab * x * u / g3, ab * x * x / g3


# ---------------------------------------------------------------------------
# surfaces in the p-t plane
# ---------------------------------------------------------------------------
@njit(cache=True, inline='always')
def cap_position(ev, d, tanb, R, scalars, hard_x, hard_y):
    """(pb, pa, dpa/d ev_pl); pa = (pb - R d) / (1 + R tan beta)."""
    pb, dpb = hardening(ev, scalars, hard_x, hard_y)
    inv_s = 1.0 / (1.0 + R * tanb)
    return pb, (pb - R * d) * inv_s, dpb * inv_s


@njit(cache=True)
def yield_value(p, t, pa, d, tanb, sinb, cosb, R, alpha):
    """> 0 outside the elastic domain (MPa): cap right of pa, arc or shear line left of it."""
    Y = d + pa * tanb
    if p >= pa:
        c = 1.0 + alpha - alpha / cosb
        x = p - pa
        u = R * t / c
        return math.sqrt(x * x + u * u) - R * Y
    if alpha > 0.0:
        rad = alpha * Y
        if p >= pa - rad * sinb:
            tc = (1.0 - alpha / cosb) * Y
            x = p - pa
            return t - (tc + math.sqrt(max(rad * rad - x * x, 0.0)))
    return t - p * tanb - d


@njit(cache=True)
def surface_terms(regime, p, t, pa, d, tanb, cosb, R, alpha):
    """Yield function and flow potential of a regime, with the partials the Newton needs.

    Returns F, F_p, F_t, F_pa, G_p, G_t, G_pp, G_pt, G_tt, G_t/t (all in the
    p-t plane; G_t/t multiplies t d2t/dsigma2).
    """
    c = 1.0 + alpha - alpha / cosb
    Y = d + pa * tanb
    x = p - pa
    if regime == CAP:
        B = R / c
        g, gx, gu, gxx, gxu, guu = ellipse(x, t, 1.0, B)
        return g - R * Y, gx, gu, -gx - R * tanb, gx, gu, gxx, gxu, guu, B * B / g
    B = 1.0 / c
    g, gx, gu, gxx, gxu, guu = ellipse(x, t, tanb, B)
    if regime == TRANSITION:
        k0 = 1.0 - alpha / cosb
        h, hx, hu, _, _, _ = ellipse(x, t - k0 * Y, 1.0, 1.0)
        F = h - alpha * Y
        F_pa = -hx - hu * k0 * tanb - alpha * tanb
        return F, hx, hu, F_pa, gx, gu, gxx, gxu, guu, B * B / g
    return t - p * tanb - d, -tanb, 1.0, 0.0, gx, gu, gxx, gxu, guu, B * B / g
