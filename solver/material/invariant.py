"""The return in invariant space: one scalar equation in ev_pl and its closed-form tangent.

With the deviatoric direction frozen at that of the trial stress, the
closest-point projection on one regime reduces to (p, t, dlam, ev_pl):

    r_p  = p - p_tr + K_bulk dlam G_p           r_t  = t - t_tr + 3 G dlam G_t
    r_F  = F(p, t, pa(ev_pl))                   r_ev = ev_pl - ev_pl_n - dlam G_p

and, eliminating p, t and dlam, to one equation f(ev_pl) = 0 (``reduced_residual``).
For K = 1 the flow keeps S parallel to S_trial, so this is the exact
backward-Euler return, and the consistent tangent follows from the 4 x 4
Jacobian of the system above (``chain_tangent``), with no tensor-space solve.
For K < 1 the root is the predictor of the tensor-space Newton.

Units: stresses and pressures in MPa, strains dimensionless; Kb, G the bulk and
shear moduli (MPa) at the start of the increment.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .arrays import HARD_EXPONENTIAL, S_HARD_KIND, S_W
from .codes import Surface
from .surfaces import cap_position, surface_terms

CAP = int(Surface.CAP)
TRANSITION = int(Surface.TRANSITION)
#: the transition's regime code as an argument: a Python int global passed to a kernel is typed
#: Literal[int], which compiles the callee a second time beside the int64 the other callers pass
TRANSITION_ARG = np.int64(TRANSITION)

#: the exponential law is refused within this relative distance of W (pb = 27.6 / D there)
EV_W_MARGIN = 1.0e-12
MAX_ROOT_ITERATIONS = 200
ROUND_OFF_WIDTH = 1.0e-15       # a bracket this narrow (relative to ev_pl) is resolved

ROOT_FOUND, NO_BRACKET, PAST_THEORETICAL = 0, 1, 2


@njit(cache=True)
def reduced_residual(regime, ev, pa, dpa, ev_n, p_tr, t_tr, Kb, G3, d, tanb, cosb, R, alpha):
    """Yield function after the frozen-direction return, as a function of ev_pl.

    pa, dpa: the cap's junction pa(ev_pl) (MPa) and d pa / d ev_pl there (MPa).
    p = p_tr - K_bulk (ev - ev_n), t = t_tr / (1 + 3 G B^2 mu) with mu = dlam / G
    from ev - ev_n = dlam dG/dp.  Returns (f, df/d ev_pl, p, t, dlam) in MPa (f, p,
    t) and MPa per unit strain (df).  f decreases through its root on the cap and
    the shear line, so the root can be bracketed; where x = p - pa has the wrong
    sign for the regime it returns the limit t -> 0.
    """
    c = 1.0 + alpha - alpha / cosb
    dev = ev - ev_n
    p = p_tr - Kb * dev
    x = p - pa
    dx = -Kb - dpa
    Y = d + pa * tanb
    dY = tanb * dpa
    if regime == CAP:
        B2 = (R / c) ** 2
        if x <= 0.0:
            return x - R * Y, dx - R * dY, p, 0.0, 0.0
        inv_x = 1.0 / x
        mu = dev * inv_x
        dmu = (1.0 - mu * dx) * inv_x
        inv_den = 1.0 / (1.0 + G3 * B2 * mu)
        t = t_tr * inv_den
        dt = -t * G3 * B2 * dmu * inv_den
        g = math.sqrt(x * x + B2 * t * t)
        return g - R * Y, (x * dx + B2 * t * dt) / g - R * dY, p, t, mu * g
    B2 = 1.0 / (c * c)
    T = tanb * tanb
    if x >= 0.0:
        t = 0.0
        dt = 0.0
        mu = np.inf
    else:
        inv_Tx = 1.0 / (T * x)
        mu = dev * inv_Tx
        dmu = (1.0 - mu * T * dx) * inv_Tx
        inv_den = 1.0 / (1.0 + G3 * B2 * mu)
        t = t_tr * inv_den
        dt = -t * G3 * B2 * dmu * inv_den
    if regime == TRANSITION:
        k0 = 1.0 - alpha / cosb
        u = t - k0 * Y
        h = math.sqrt(x * x + u * u)
        f = h - alpha * Y
        df = (x * dx + u * (dt - k0 * dY)) / max(h, 1.0e-300) - alpha * dY
    else:
        f = t - p * tanb - d
        df = dt + Kb * tanb
    if not math.isfinite(mu):
        return f, df, p, t, 0.0
    return f, df, p, t, mu * math.sqrt(T * x * x + B2 * t * t)


@njit(cache=True)
def reduced_root(regime, ev_n, pa_n, dpa_n, p_tr, t_tr, Kb, G, d, tanb, cosb, R, alpha,
                 scalars, hard_x, hard_y, f_tol):
    """Root of ``reduced_residual`` by Newton safeguarded with bisection in a bracket.

    pa_n, dpa_n: pa and d pa / d ev_pl at ev_pl_n (MPa).  The bracket runs from
    ev_pl_n, where f > 0 for a trial state outside the surface, to where p
    returns to pa_n, capped just below the exponential law's W.  There f <= 0 on
    the cap and the shear line (x = p - pa has changed sign, f = x - R Y or -Y
    with Y = d + pa tan beta > 0), so only the transition and the cap at W are
    evaluated.  The root is located to |f| <= f_tol (MPa) or to a bracket of
    round-off width.  Returns (code, ev_pl, p, t, dlam, f, pa, dpa, ev_inside): code
    ROOT_FOUND, NO_BRACKET (no return with dlam >= 0) or PAST_THEORETICAL (the
    cap would have to pass theoretical density); f the residual left at the
    root, which a bracket of round-off width can leave large (a trial state
    within round-off of pa, or the exponential law's near-vertical end); pa,
    dpa at the root; ev_inside the bracket's end where f <= 0 (the root itself
    or its neighbour in the bracket).
    """
    G3 = 3.0 * G
    failed = (NO_BRACKET, ev_n, p_tr, t_tr, 0.0, np.inf, pa_n, dpa_n, ev_n)
    if t_tr <= 0.0 and regime != CAP:
        return failed
    a = ev_n
    b = ev_n + (p_tr - pa_n) / Kb
    fb = -1.0
    if regime == CAP and scalars[S_HARD_KIND] == HARD_EXPONENTIAL:
        b_max = scalars[S_W] * (1.0 - EV_W_MARGIN)
        if b >= b_max:
            b = b_max
            pb, pa, dpa = cap_position(b, d, tanb, R, scalars, hard_x, hard_y)
            if reduced_residual(regime, b, pa, dpa, ev_n, p_tr, t_tr, Kb, G3, d, tanb, cosb, R,
                                alpha)[0] > 0.0:
                return (PAST_THEORETICAL, ev_n, p_tr, t_tr, 0.0, np.inf, pa_n, dpa_n, ev_n)
    elif regime == TRANSITION:
        pb, pa, dpa = cap_position(b, d, tanb, R, scalars, hard_x, hard_y)
        fb = reduced_residual(regime, b, pa, dpa, ev_n, p_tr, t_tr, Kb, G3, d, tanb, cosb, R, alpha)[0]
    f, df, p, t, dlam = reduced_residual(regime, a, pa_n, dpa_n, ev_n, p_tr, t_tr, Kb, G3, d, tanb, cosb,
                                         R, alpha)
    if not (f > 0.0 and fb <= 0.0):
        return failed
    return bracketed_root(regime, a, b, f, df, p, t, dlam, pa_n, dpa_n, ev_n, p_tr, t_tr, Kb, G3, d,
                          tanb, cosb, R, alpha, scalars, hard_x, hard_y, f_tol)


@njit(cache=True)
def bracketed_root(regime, a, b, f, df, p, t, dlam, pa, dpa, ev_n, p_tr, t_tr, Kb, G3, d, tanb, cosb,
                   R, alpha, scalars, hard_x, hard_y, f_tol):
    """The root of ``reduced_residual`` in the bracket from a (f > 0 there, with its df, p, t,
    dlam, pa, dpa) to b (f <= 0), by Newton safeguarded with bisection; returns as
    ``reduced_root``."""
    ev = a
    f_last = np.inf
    for _ in range(MAX_ROOT_ITERATIONS):
        # a Newton step that leaves the bracket or did not halve |f| last time gives way to bisection
        ev_next = ev - f / df if df != 0.0 else a
        if (ev_next - a) * (ev_next - b) >= 0.0 or abs(f) > 0.5 * f_last:
            ev_next = 0.5 * (a + b)
        f_last = abs(f)
        ev = ev_next
        pb, pa, dpa = cap_position(ev, d, tanb, R, scalars, hard_x, hard_y)
        f, df, p, t, dlam = reduced_residual(regime, ev, pa, dpa, ev_n, p_tr, t_tr, Kb, G3, d, tanb,
                                             cosb, R, alpha)
        if f > 0.0:
            a = ev
        else:
            b = ev
        if abs(f) <= f_tol or abs(b - a) <= ROUND_OFF_WIDTH * (abs(ev) + 1.0e-3):
            break
    return (ROOT_FOUND, ev, p, t, dlam, f, pa, dpa, b)


@njit(cache=True)
def junction_root(ev_n, pa_n, dpa_n, p_tr, t_tr, Kb, G, d, tanb, cosb, R, alpha, scalars, hard_x,
                  hard_y, f_tol):
    """The transition's root where its dilation moves the cap's junction faster than the stress.

    Next to the exponential law's W, dpa/d ev_pl is 1e6-1e12 MPa: a trial state left of pa_n
    dilates, the cap retreats, and x = p - pa reaches 0 at an ev_j only just below ev_pl_n
    (``reduced_root``'s bracket end, where p returns to pa_n, lies beyond it, with f > 0).  On
    [ev_j, ev_pl_n] f is positive at both ends (the trial state; (1 - alpha/cos beta - alpha) Y
    at x = 0) and dips between: a golden-section search for its minimum gives the bracket's
    second end where f <= 0.  Returns as ``reduced_root`` (NO_BRACKET where f stays positive).
    """
    G3 = 3.0 * G
    failed = (NO_BRACKET, ev_n, p_tr, t_tr, 0.0, np.inf, pa_n, dpa_n, ev_n)
    if t_tr <= 0.0 or p_tr >= pa_n:
        return failed
    # ev_j by bisection: x decreases with ev_pl, x(ev_n) < 0, and x > 0 where p returns to pa_n
    lo, hi = ev_n + (p_tr - pa_n) / Kb, ev_n
    for _ in range(MAX_ROOT_ITERATIONS):
        mid = 0.5 * (lo + hi)
        if mid <= lo or mid >= hi:
            break
        if p_tr - Kb * (mid - ev_n) - cap_position(mid, d, tanb, R, scalars, hard_x, hard_y)[1] > 0.0:
            lo = mid
        else:
            hi = mid
    u, v = hi, ev_n
    g = 0.5 * (math.sqrt(5.0) - 1.0)
    c, e = v - g * (v - u), u + g * (v - u)
    fc = _transition_value(c, ev_n, p_tr, t_tr, Kb, G3, d, tanb, cosb, R, alpha, scalars, hard_x, hard_y)
    fe = _transition_value(e, ev_n, p_tr, t_tr, Kb, G3, d, tanb, cosb, R, alpha, scalars, hard_x, hard_y)
    for _ in range(MAX_ROOT_ITERATIONS):
        if fc <= 0.0 or fe <= 0.0 or v - u <= ROUND_OFF_WIDTH * (abs(v) + 1.0e-3):
            break
        if fc < fe:
            v, e, fe = e, c, fc
            c = v - g * (v - u)
            fc = _transition_value(c, ev_n, p_tr, t_tr, Kb, G3, d, tanb, cosb, R, alpha, scalars, hard_x,
                                   hard_y)
        else:
            u, c, fc = c, e, fe
            e = u + g * (v - u)
            fe = _transition_value(e, ev_n, p_tr, t_tr, Kb, G3, d, tanb, cosb, R, alpha, scalars, hard_x,
                                   hard_y)
    if fe > 0.0 and fc > 0.0:
        return failed
    b = e if fe <= 0.0 else c      # e lies nearer ev_n: one crossing between it and ev_n
    f, df, p, t, dlam = reduced_residual(TRANSITION_ARG, ev_n, pa_n, dpa_n, ev_n, p_tr, t_tr, Kb, G3, d, tanb,
                                         cosb, R, alpha)
    if not f > 0.0:
        return failed
    return bracketed_root(TRANSITION_ARG, ev_n, b, f, df, p, t, dlam, pa_n, dpa_n, ev_n, p_tr, t_tr, Kb, G3,
                          d, tanb, cosb, R, alpha, scalars, hard_x, hard_y, f_tol)


@njit(cache=True)
def _transition_value(ev, ev_n, p_tr, t_tr, Kb, G3, d, tanb, cosb, R, alpha, scalars, hard_x, hard_y):
    """The transition's reduced residual f (MPa) at ev_pl."""
    pb, pa, dpa = cap_position(ev, d, tanb, R, scalars, hard_x, hard_y)
    return reduced_residual(TRANSITION_ARG, ev, pa, dpa, ev_n, p_tr, t_tr, Kb, G3, d, tanb, cosb, R, alpha)[0]


@njit(cache=True)
def chain_tangent(regime, p, t, dlam, pa, dpa, sig_tr, p_tr, t_tr, Kb, G, d, tanb, cosb, R, alpha,
                  q_tiny, M, Dn_sub, n_t, S_tr):
    """Chain the K = 1 consistent tangent through one plastic substep, in place.

    M (7, 6): on entry d(sigma_n, ev_pl_n)/d(strain increment) of the substeps
    before this one, on exit the same after it (MPa and 1).  Dn_sub (6, 6) MPa:
    the stiffness over the substep count, d sigma_trial / d strain increment of
    this substep.  (p, t, dlam) is the solution of the return from the trial
    state sig_tr (6,) with invariants (p_tr, t_tr); pa and dpa = d pa / d ev_pl
    at it.  The stress is sigma = -p I + (t / t_tr) S_tr; the derivatives of
    (p, t, ev_pl) with respect to (p_tr, t_tr, ev_pl_n) solve J dz = e with J
    the Jacobian of (r_p, r_t, r_F, r_ev) in z = (p, t, dlam, ev_pl) (module
    docstring), reduced by hand: r_p + K_bulk r_ev is linear, p + K_bulk ev_pl =
    p_tr + K_bulk ev_pl_n, and G_p r_t + 3 G G_t r_ev is free of dlam, which
    leaves 2 x 2 in (t, ev_pl).  Scratch: n_t (6,), S_tr (6,).  Returns False
    when the system is singular.
    """
    F, F_p, F_t, F_pa, G_p, G_t, G_pp, G_pt, G_tt, _ = surface_terms(
        regime, p, t, pa, d, tanb, cosb, R, alpha)
    G3 = 3.0 * G
    a = dpa
    A11 = (1.0 + G3 * dlam * G_tt) * G_p - G3 * dlam * G_t * G_pt
    A12 = G3 * (G_t * (1.0 + dlam * G_pp * (a + Kb)) - dlam * G_pt * (Kb + a) * G_p)
    A21 = F_t
    A22 = F_pa * a - F_p * Kb
    det = A11 * A22 - A12 * A21
    if det == 0.0 or not math.isfinite(det):
        return False
    inv_det = 1.0 / det
    # right-hand sides (b1, b2) of the 2 x 2 system and p + K_bulk ev_pl for unit p_tr, t_tr, ev_pl_n
    b1_p, b2_p, c_p = G3 * dlam * (G_t * G_pp - G_p * G_pt), -F_p, 1.0
    b1_t, b2_t, c_t = G_p, 0.0, 0.0
    b1_e, b2_e, c_e = G3 * (G_t * (1.0 + dlam * G_pp * Kb) - G_p * dlam * G_pt * Kb), -F_p * Kb, Kb
    dt_p = (b1_p * A22 - A12 * b2_p) * inv_det
    dt_t = (b1_t * A22 - A12 * b2_t) * inv_det
    dt_e = (b1_e * A22 - A12 * b2_e) * inv_det
    dev_p = (A11 * b2_p - A21 * b1_p) * inv_det
    dev_t = (A11 * b2_t - A21 * b1_t) * inv_det
    dev_e = (A11 * b2_e - A21 * b1_e) * inv_det
    dp_p, dp_t, dp_e = c_p - Kb * dev_p, c_t - Kb * dev_t, c_e - Kb * dev_e
    deviatoric = t_tr > q_tiny
    inv_t_tr = 1.0 / t_tr if deviatoric else 0.0
    for i in range(6):
        S_tr[i] = sig_tr[i] + p_tr if i < 3 else sig_tr[i]
        # d t_tr / d sigma_tr acting on a Voigt stress (shear entries count twice)
        n_t[i] = (1.5 if i < 3 else 3.0) * S_tr[i] * inv_t_tr
    # t / t_tr, and its limit at a hydrostatic trial state (where S_tr = 0)
    ratio = t * inv_t_tr if deviatoric else 1.0 / (1.0 + G3 * dlam * G_tt)
    for k in range(6):
        dp_tr = 0.0
        dt_tr = 0.0
        for i in range(6):
            ds = M[i, k] + Dn_sub[i, k]
            if i < 3:
                dp_tr -= ds * (1.0 / 3.0)
            dt_tr += n_t[i] * ds
        dev_n = M[6, k]
        dp = dp_p * dp_tr + dp_t * dt_tr + dp_e * dev_n
        dt = dt_p * dp_tr + dt_t * dt_tr + dt_e * dev_n
        dev = dev_p * dp_tr + dev_t * dt_tr + dev_e * dev_n
        w = (dt - ratio * dt_tr) * inv_t_tr
        for i in range(6):
            ds = M[i, k] + Dn_sub[i, k]
            if i < 3:
                M[i, k] = -dp + w * S_tr[i] + ratio * (ds + dp_tr)
            else:
                M[i, k] = w * S_tr[i] + ratio * ds
        M[6, k] = dev
    return True
