"""Backward-Euler return mapping of the DPC model (dpc-model.md), numba kernels.

One substep solves the closest-point projection system for the unknowns
y = (sigma (6), dlam, ev_pl) on one active surface:

    r_sigma = sigma - sigma_trial + dlam D n_G(sigma, ev_pl)      (6, MPa)
    r_F     = F(sigma, ev_pl)                                    (MPa)
    r_ev    = K_bulk (ev_pl - ev_pl_n - dlam dG/dp)               (MPa)

with n_G = dG/dsigma (strain-like Voigt), Newton with a backtracking line
search.  The consistent tangent follows from the same Jacobian:
dy = J^-1 (d sigma_trial, 0, K_bulk d ev_pl_n), chained through the substeps.

For K = 1 the flow keeps the deviatoric stress parallel to the trial's, so the
system reduces exactly to one equation in ev_pl (``invariant``): where that
root is bracketed and resolved, it is the return, and its tangent comes from a
4 x 4 invariant-space Jacobian.  The tensor-space Newton above serves K < 1
(started from the same root) and the cases the scalar root cannot take (no
bracket, as on the transition arc, or a bracket of round-off width).

Regimes are chosen from the trial state: p_trial >= pa_n goes to the cap
(associated flow Gc), p_trial < pa_n to the shear line or the transition arc
(flow Gs), whichever the returned point lies on; an inadmissible shear return
(deviatoric stress reversed) goes to the apex, in closed form.  Both
potentials have dG/dp = 0 at p = pa, so a cap return never lands left of pa
and a shear-side return never right of it; the cap/transition junction is
reached only from p_trial = pa_n and is labelled ``corner``.  A substep that
fails is retried with 4x more substeps, down to 1/256 of the increment.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .arrays import HARD_EXPONENTIAL, S_ALPHA, S_EV_MAX, S_HARD_KIND, S_K, S_W
from .codes import Status, Surface
from .invariant import (PAST_THEORETICAL, ROOT_FOUND, ROUND_OFF_WIDTH, chain_tangent, junction_root,
                        reduced_residual, reduced_root)
from .linalg import lu_factor, lu_solve
from .surfaces import (Q_TINY, cap_position, elastic_stiffness, invariants, point_parameters,
                       stress_invariants, surface_terms, yield_value)

ELASTIC = int(Surface.ELASTIC)
SHEAR = int(Surface.SHEAR)
CAP = int(Surface.CAP)
TRANSITION = int(Surface.TRANSITION)
CORNER = int(Surface.CORNER)
APEX = int(Surface.APEX)
OK = int(Status.OK)
NOT_CONVERGED = int(Status.NOT_CONVERGED)
THEORETICAL_DENSITY = int(Status.THEORETICAL_DENSITY)
INVALID_INPUT = int(Status.INVALID_INPUT)

MAX_NEWTON = 40
MAX_HALVINGS = 12
REL_TOL = 1.0e-11          # residual tolerance relative to the stress scale
MAX_SUBSTEPS = 256
#: substep outcomes besides a surface code
FAILED, PAST_DENSITY = -1, -2


# ---------------------------------------------------------------------------
# one regime: residual, Jacobian, Newton
# ---------------------------------------------------------------------------
@njit(cache=True)
def residual(regime, y, sig_tr, ev_n, D, Kb, d, tanb, cosb, R, alpha, K,
             scalars, hard_x, hard_y, r, J, want_jacobian, ws):
    """Residual r (8,) at y = (sigma, dlam, ev_pl) and, if asked, its Jacobian J (8, 8).

    Returns the merit (r.r) or inf where the state is not admissible (ev_pl at W).
    ws: the workspace tuple (see ``workspace``).
    """
    dp, dt, t_d2t, work, vwork = ws[0], ws[1], ws[2], ws[3], ws[4]
    nG, Dn, H, DH = ws[5], ws[6], ws[7], ws[8]
    sig = y[:6]
    dlam = y[6]
    ev = y[7]
    pb, pa, dpa = cap_position(ev, d, tanb, R, scalars, hard_x, hard_y)
    if not math.isfinite(pb):
        return np.inf
    p, q, t = invariants(sig, K, dp, dt, t_d2t, work, vwork)
    F, F_p, F_t, F_pa, G_p, G_t, G_pp, G_pt, G_tt, Gt_t = surface_terms(
        regime, p, t, pa, d, tanb, cosb, R, alpha)
    for i in range(6):
        nG[i] = G_p * dp[i] + G_t * dt[i]
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += D[i, j] * nG[j]
        Dn[i] = s
        r[i] = sig[i] - sig_tr[i] + dlam * s
    r[6] = F
    r[7] = Kb * (ev - ev_n - dlam * G_p)
    merit = 0.0
    for i in range(8):
        merit += r[i] * r[i]
    if not want_jacobian:
        return merit
    # H = d nG / d sigma
    for i in range(6):
        for j in range(6):
            H[i, j] = (G_pp * dp[i] * dp[j] + G_pt * (dp[i] * dt[j] + dt[i] * dp[j])
                       + G_tt * dt[i] * dt[j] + Gt_t * t_d2t[i, j])
    for i in range(6):
        for j in range(6):
            s = 0.0
            for k in range(6):
                s += D[i, k] * H[k, j]
            DH[i, j] = s
    for i in range(6):
        # d nG / d ev = dpa * d nG/d pa = -dpa (G_pp dp + G_pt dt)
        dn_dev = 0.0
        for k in range(6):
            dn_dev += D[i, k] * (-(G_pp * dp[k] + G_pt * dt[k]))
        for j in range(6):
            J[i, j] = dlam * DH[i, j]
        J[i, i] += 1.0
        J[i, 6] = Dn[i]
        J[i, 7] = dlam * dn_dev * dpa
        J[6, i] = F_p * dp[i] + F_t * dt[i]
        J[7, i] = -Kb * dlam * (G_pp * dp[i] + G_pt * dt[i])
    J[6, 6] = 0.0
    J[6, 7] = F_pa * dpa
    J[7, 6] = -Kb * G_p
    J[7, 7] = Kb * (1.0 + dlam * G_pp * dpa)
    return merit


@njit(cache=True)
def radial_return(y, sig_tr, p_tr, t_tr, p, t, dlam, ev):
    """y (8,) = (sigma, dlam, ev_pl) with sigma = -p I + (t / t_tr) S_tr (MPa): the state
    of a return in invariant space, the trial state itself for (p, t, dlam, ev) =
    (p_tr, t_tr, 0, ev_pl_n)."""
    scale = t / t_tr if t_tr > 0.0 else 1.0
    for i in range(3):
        y[i] = (sig_tr[i] + p_tr) * scale - p
        y[i + 3] = sig_tr[i + 3] * scale
    y[6] = dlam
    y[7] = ev


@njit(cache=True)
def newton(regime, y, sig_tr, ev_n, D, Kb, d, tanb, cosb, R, alpha, K, scalars, hard_x, hard_y,
           tol, r, J, piv, dy, ytry, ws):
    """Solve the regime's system from y (in: trial guess, out: solution); J is left LU-factored
    at the solution.  Returns True on convergence."""
    W = scalars[S_W] if scalars[S_HARD_KIND] == HARD_EXPONENTIAL else np.inf
    # runtime flags: literal True/False arguments would make numba compile residual twice
    with_jacobian, without_jacobian = np.bool_(True), np.bool_(False)
    merit = residual(regime, y, sig_tr, ev_n, D, Kb, d, tanb, cosb, R, alpha, K,
                     scalars, hard_x, hard_y, r, J, with_jacobian, ws)
    for it in range(MAX_NEWTON):
        if not math.isfinite(merit):
            return False
        conv = True
        for i in range(8):
            if abs(r[i]) > tol:
                conv = False
                break
        if not lu_factor(J, piv):
            return False
        if conv:
            return True
        for i in range(8):
            dy[i] = -r[i]
        lu_solve(J, piv, dy)
        # round-off floor: where the hardening is nearly vertical (exponential law near W)
        # F changes by many MPa per ulp of ev_pl, so accept a correction at round-off size
        rmax = 0.0
        smax = 0.0
        for i in range(6):
            rmax = max(rmax, abs(r[i]))
            smax = max(smax, abs(dy[i]))
        rmax = max(rmax, abs(r[6]), abs(r[7]))
        if (rmax <= 1.0e4 * tol and smax <= 1.0e-3 * tol
                and abs(dy[7]) <= 4.0e-16 * max(abs(y[7]), 1.0e-3)):
            return True
        step = 1.0
        if y[7] + dy[7] >= W:  # never step onto the law's asymptote
            step = 0.9 * (W - y[7]) / dy[7]
        accepted = False
        for _ in range(MAX_HALVINGS):
            for i in range(8):
                ytry[i] = y[i] + step * dy[i]
            trial_merit = residual(regime, ytry, sig_tr, ev_n, D, Kb, d, tanb, cosb, R, alpha, K,
                                   scalars, hard_x, hard_y, r, J, without_jacobian, ws)
            if trial_merit <= (1.0 - 1.0e-4 * step) * merit or trial_merit <= tol * tol:
                accepted = True
                break
            step *= 0.5
        if not accepted:
            return False
        for i in range(8):
            y[i] = ytry[i]
        merit = residual(regime, y, sig_tr, ev_n, D, Kb, d, tanb, cosb, R, alpha, K,
                         scalars, hard_x, hard_y, r, J, with_jacobian, ws)
    return False


# ---------------------------------------------------------------------------
# one substep and one point
# ---------------------------------------------------------------------------
@njit(cache=True, inline='always')
def substep(sig, ev, de, D, Kb, d, tanb, sinb, cosb, R, alpha, K, scalars, hard_x, hard_y,
            M, Dn_sub, ws, ls):
    """Advance sig (6,) by the strain increment de (6,) in place, from ev_pl = ev; M (7, 6)
    carries d(sig, ev)/d(strain increment) and Dn_sub (6, 6) = D / n_substeps.  Returns
    (surface code, ev_pl), the code FAILED when no regime converges and PAST_DENSITY when
    the point would pass theoretical density."""
    r, J, piv, dy, ytry, y, sig_tr, rhs, n_t, S_tr = ls
    G = D[3, 3]
    for i in range(6):
        s = sig[i]
        for j in range(6):
            s += D[i, j] * de[j]
        sig_tr[i] = s
    pb, pa, dpa = cap_position(ev, d, tanb, R, scalars, hard_x, hard_y)
    p, q, t = stress_invariants(sig_tr, K)
    scale = max(abs(sig_tr[0]) + abs(sig_tr[1]) + abs(sig_tr[2]) + q, pb, d, 1.0)
    tol = REL_TOL * scale
    if yield_value(p, t, pa, d, tanb, sinb, cosb, R, alpha) <= tol:
        for i in range(6):
            sig[i] = sig_tr[i]
            for k in range(6):
                M[i, k] += Dn_sub[i, k]
        return ELASTIC, ev
    ptr = p
    p_apex = -d / tanb
    if q <= Q_TINY * scale and p < p_apex:
        # hydrostatic tension beyond the apex: the only trial states the apex attracts,
        # since the shear-side flow is purely volumetric there (dGs/dt = 0 at t = 0)
        for i in range(3):
            sig[i] = -p_apex
            sig[i + 3] = 0.0
        for k in range(6):
            dptr = 0.0
            for i in range(3):
                dptr -= (M[i, k] + Dn_sub[i, k]) / 3.0
            M[6, k] += dptr / Kb
            for i in range(6):
                M[i, k] = 0.0
        return APEX, ev + (ptr - p_apex) / Kb
    if p >= pa:
        first, second = CAP, -1
    elif alpha > 0.0 and p >= pa - alpha * (d + pa * tanb) * sinb:
        first, second = TRANSITION, SHEAR
    else:
        first, second = SHEAR, (TRANSITION if alpha > 0.0 else -1)
    # a third attempt, after both regimes failed, for K = 1 next to the exponential law's W
    # (1 - ev_pl/W below about 1e-3): the transition's dilation can move the cap's junction faster
    # than the stress, which hides the root from reduced_root's bracket (junction_root finds it)
    third = TRANSITION if K == 1.0 and alpha > 0.0 and p < pa else -1
    for attempt in range(3):
        regime = first if attempt == 0 else second if attempt == 1 else third
        if regime < 0:
            break
        if attempt < 2:
            code, ev_r, p_r, t_r, dlam_r, f_r, pa_r, dpa_r, ev_in = reduced_root(
                regime, ev, pa, dpa, ptr, t, Kb, G, d, tanb, cosb, R, alpha, scalars, hard_x, hard_y,
                0.01 * tol)
        else:
            code, ev_r, p_r, t_r, dlam_r, f_r, pa_r, dpa_r, ev_in = junction_root(
                ev, pa, dpa, ptr, t, Kb, G, d, tanb, cosb, R, alpha, scalars, hard_x, hard_y, 0.01 * tol)
        if code == PAST_THEORETICAL:
            return PAST_DENSITY, ev
        radial_return(y, sig_tr, ptr, t, p_r, t_r, dlam_r, ev_r)
        # for K = 1 an invariant-space root is the exact return; otherwise (K < 1, no bracket as
        # on the transition arc, or a root the bracket could not resolve) the tensor-space
        # Newton starts from it
        exact = K == 1.0 and code == ROOT_FOUND and abs(f_r) <= tol
        if not exact and (attempt == 2 or not newton(regime, y, sig_tr, ev, D, Kb, d, tanb, cosb, R, alpha,
                                                     K, scalars, hard_x, hard_y, tol, r, J, piv, dy, ytry, ws)):
            # next to W F moves by more than tol per double of ev_pl (1 - ev_pl/W below about 1e-6
            # on the ring card), so no stored state meets tol: for K = 1 a bracket resolved to
            # round-off is the return, taken at its end inside the surface (F <= 0, the state
            # stays admissible), provided F's own slope puts the root within that round-off (not
            # a jump, as where the cap's x = p - pa turns 0)
            width = ROUND_OFF_WIDTH * (abs(ev_r) + 1.0e-3)
            if not (K == 1.0 and code == ROOT_FOUND and abs(ev_in - ev_r) <= width):
                continue
            pb_r, pa_r, dpa_r = cap_position(ev_in, d, tanb, R, scalars, hard_x, hard_y)
            f_r, df_r, p_r, t_r, dlam_r = reduced_residual(regime, ev_in, pa_r, dpa_r, ev, ptr, t, Kb,
                                                           3.0 * G, d, tanb, cosb, R, alpha)
            if not (f_r <= 0.0 and -f_r <= abs(df_r) * width):
                continue
            ev_r = ev_in
            exact = True
            radial_return(y, sig_tr, ptr, t, p_r, t_r, dlam_r, ev_r)
        if exact:
            pa1, p1, t1 = pa_r, p_r, t_r
        else:
            pb1, pa1, _ = cap_position(y[7], d, tanb, R, scalars, hard_x, hard_y)
            p1, q1, t1 = stress_invariants(y[:6], K)
        Y1 = d + pa1 * tanb
        if y[6] < 0.0:
            continue    # a root with negative multiplier is no return
        if regime == CAP:
            if p1 < pa1 - tol:
                continue
        else:
            # the returned point must lie on its own segment, with the deviatoric stress unreversed
            dot = 0.0
            for i in range(3):
                dot += (y[i] + p1) * (sig_tr[i] + ptr) + 2.0 * y[i + 3] * sig_tr[i + 3]
            if dot <= 0.0 or p1 > pa1 + tol:
                continue
            p_tan = pa1 - alpha * Y1 * sinb
            if regime == SHEAR and alpha > 0.0 and p1 > p_tan + tol:
                continue
            if regime == TRANSITION and (p1 < p_tan - tol or t1 < (1.0 - alpha / cosb) * Y1):
                continue
        label = regime
        if abs(p1 - pa1) <= 1.0e-9 * max(abs(Y1), 1.0) and regime != SHEAR:
            label = CORNER
        if exact:
            if not chain_tangent(regime, p_r, t_r, dlam_r, pa_r, dpa_r, sig_tr, ptr, t, Kb, G, d, tanb,
                                 cosb, R, alpha, Q_TINY * scale, M, Dn_sub, n_t, S_tr):
                continue
        else:
            # chain the consistent tangent: J is LU-factored at the solution
            for k in range(6):
                for i in range(6):
                    rhs[i] = M[i, k] + Dn_sub[i, k]
                rhs[6] = 0.0
                rhs[7] = Kb * M[6, k]
                lu_solve(J, piv, rhs)
                for i in range(6):
                    M[i, k] = rhs[i]
                M[6, k] = rhs[7]
        for i in range(6):
            sig[i] = y[i]
        return label, y[7]
    return FAILED, ev


@njit(cache=True)
def workspace():
    """Scratch arrays of one point update, allocated once per kernel call:
    0 dp (6,), 1 dt (6,), 2 t_d2t (6, 6), 3 tensor work (4, 3, 3), 4 vector work (5, 6),
    5 nG (6,), 6 D nG (6,), 7 H (6, 6), 8 D H (6, 6), 9 D (6, 6), 10 M (7, 6),
    11 D/n (6, 6), 12 substep strain (6,)."""
    return (np.empty(6), np.empty(6), np.empty((6, 6)), np.empty((4, 3, 3)), np.empty((5, 6)),
            np.empty(6), np.empty(6), np.empty((6, 6)), np.empty((6, 6)),
            np.empty((6, 6)), np.empty((7, 6)), np.empty((6, 6)), np.empty(6))


@njit(cache=True)
def linear_workspace():
    """Scratch of the local Newton: r (8,), J (8, 8), pivots (8,), dy, y_try, y (8,),
    sigma_trial (6,), rhs (8,); of the invariant-space tangent: d t_tr / d sigma (6,),
    S_trial (6,)."""
    return (np.empty(8), np.empty((8, 8)), np.empty(8, np.int64), np.empty(8), np.empty(8),
            np.empty(8), np.empty(6), np.empty(8), np.empty(6), np.empty(6))


@njit(cache=True)
def update_points(scalars, dens_x, dens_y, dens_n, hard_x, hard_y,
                  strain_increment, stress_n, ev_pl_n, eps_pl_n, density_n, substeps,
                  stress, ev_pl, eps_pl, tangent, surface, status, n_substeps):
    """DPC update of n points.

    Inputs: the packed material (see solver.material.arrays); strain_increment
    (n, 6) engineering strain; stress_n (n, 6) MPa; ev_pl_n (n,); eps_pl_n
    (n, 6); density_n (n,) g/cm3; substeps (0 = adaptive: 1, retried with 4x
    more on failure up to MAX_SUBSTEPS).
    Outputs (written): stress (n, 6) MPa, ev_pl (n,), eps_pl (n, 6), tangent
    (n, 6, 6) MPa, surface (n,) int8, status (n,) int8, n_substeps (n,) int32.
    A point that fails keeps its state, with the elastic stiffness as tangent.
    """
    npts = strain_increment.shape[0]
    ws = workspace()
    ls = linear_workspace()
    D, M, Dn_sub, de_sub = ws[9], ws[10], ws[11], ws[12]
    sig = np.empty(6)
    alpha = scalars[S_ALPHA]
    K = scalars[S_K]
    beta_last = np.nan
    tanb = sinb = cosb = 0.0
    for ip in range(npts):
        bad = not math.isfinite(density_n[ip]) or not math.isfinite(ev_pl_n[ip])
        for i in range(6):
            bad = bad or not (math.isfinite(strain_increment[ip, i]) and math.isfinite(stress_n[ip, i]))
        if bad:
            # element-wise copies: a row assigned from an array makes numba compile its shape-mismatch
            # error message (string formatting), seconds of every cold compile
            for i in range(6):
                stress[ip, i] = stress_n[ip, i]
                eps_pl[ip, i] = eps_pl_n[ip, i]
            ev_pl[ip] = ev_pl_n[ip]
            tangent[ip] = 0.0
            surface[ip] = ELASTIC
            status[ip] = INVALID_INPUT
            n_substeps[ip] = 0
            continue
        d, beta, R, E, nu = point_parameters(scalars, dens_x, dens_y, dens_n, density_n[ip])
        if beta != beta_last:     # beta is often constant: skip the trigonometry
            tanb, sinb, cosb = math.tan(beta), math.sin(beta), math.cos(beta)
            beta_last = beta
        Kb, G = elastic_stiffness(E, nu, D)
        n = substeps if substeps > 0 else 1
        while True:
            inv_n = 1.0 / n      # n is a power of 4: the scaled increments are exact
            for i in range(6):
                sig[i] = stress_n[ip, i]
                de_sub[i] = strain_increment[ip, i] * inv_n
                for k in range(6):
                    Dn_sub[i, k] = D[i, k] * inv_n
                    M[i, k] = 0.0
                M[6, i] = 0.0
            ev = ev_pl_n[ip]
            code = ELASTIC
            for _ in range(n):
                code, ev = substep(sig, ev, de_sub, D, Kb, d, tanb, sinb, cosb, R, alpha, K,
                                   scalars, hard_x, hard_y, M, Dn_sub, ws, ls)
                if code < 0:
                    break
            if code >= 0 or code == PAST_DENSITY or substeps > 0 or n >= MAX_SUBSTEPS:
                break
            n *= 4
        n_substeps[ip] = n
        if code >= 0:
            surface[ip] = code
            status[ip] = THEORETICAL_DENSITY if ev > scalars[S_EV_MAX] else OK
            ev_pl[ip] = ev
            for i in range(6):
                stress[ip, i] = sig[i]
                for k in range(6):
                    tangent[ip, i, k] = M[i, k]
        else:
            surface[ip] = ELASTIC
            status[ip] = THEORETICAL_DENSITY if code == PAST_DENSITY else NOT_CONVERGED
            ev_pl[ip] = ev_pl_n[ip]
            for i in range(6):
                stress[ip, i] = stress_n[ip, i]
                for k in range(6):
                    tangent[ip, i, k] = D[i, k]
        # plastic strain increment = total - elastic (D constant over the increment)
        dtr = 0.0
        for i in range(3):
            dtr += stress[ip, i] - stress_n[ip, i]
        inv_E = 1.0 / E
        for i in range(6):
            ds = stress[ip, i] - stress_n[ip, i]
            if i < 3:
                de_el = ((1.0 + nu) * ds - nu * dtr) * inv_E
            else:
                de_el = 2.0 * (1.0 + nu) * ds * inv_E
            eps_pl[ip, i] = eps_pl_n[ip, i] + strain_increment[ip, i] - de_el
    return npts


@njit(cache=True)
def yield_values(scalars, dens_x, dens_y, dens_n, hard_x, hard_y, stress, ev_pl, density, out):
    """Yield value (> 0 outside the elastic domain, MPa) of n states, written to out (n,).

    stress (n, 6) MPa, ev_pl (n,), density (n,) g/cm3 (for the density-dependent parameters).
    """
    for ip in range(stress.shape[0]):
        d, beta, R, E, nu = point_parameters(scalars, dens_x, dens_y, dens_n, density[ip])
        tanb = math.tan(beta)
        pb, pa, _ = cap_position(ev_pl[ip], d, tanb, R, scalars, hard_x, hard_y)
        p, q, t = stress_invariants(stress[ip], scalars[S_K])
        out[ip] = yield_value(p, t, pa, d, tanb, math.sin(beta), math.cos(beta), R, scalars[S_ALPHA])
    return out
