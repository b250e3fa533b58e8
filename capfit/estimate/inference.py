"""Uncertainty of a Gauss-Newton estimate: covariance, 95 % intervals, identifiability.

At the estimate x with weighted residuals r (n,) and sensitivities J (n, k) (bias
profiled out, :mod:`.observables`), the residual variance is s^2 = |r|^2 / (n - k - m)
(m nuisance parameters) and the covariance s^2 (J^T J)^-1.  The 95 % intervals are
x_i +- t(0.975, n - k - m) SE_i: the linearised (Wald) interval, which is the profile-
likelihood interval of the model linearised at x; the estimate is its centre by
construction.  A parameter is identifiable when its interval lies inside its bounds, its
half-width is at most ``precision[name]`` (when given), and it is not strongly correlated with a
parameter whose estimate sits on a bound or whose interval reaches past one (a constrained
optimum, or a confidence region cut by the bound, where the linearisation of the others is
conditional on that bound).  The eigen-directions of the
covariance give the combinations the data do determine.
"""
from __future__ import annotations

import numpy as np

#: eigenvalues of J^T J below this fraction of the largest count as zero (no information)
RANK_TOL = 1e-12
#: a parameter correlated more than this with one whose estimate is on a bound is not identifiable
CORRELATION_AT_BOUND = 0.5


#: coefficients of a determined combination below this (relative to its leading 1) are left out
SHOWN_COEFFICIENT = 5e-3


def _combination_text(names, c, value, half) -> str:
    terms = []
    for i, (n, v) in enumerate(zip(names, c)):
        if abs(v) < SHOWN_COEFFICIENT:
            continue
        mag = "" if abs(abs(v) - 1) < 5e-4 else f"{abs(v):.3g} "
        sign = ("-" if v < 0 else "") if not terms else (" - " if v < 0 else " + ")
        terms.append(f"{sign}{mag}{n}")
    return f"the data determine {''.join(terms)} = {value:.4g} ± {half:.3g}"


def summarise(x, residual, jacobian, names, bounds, precision=None, level=0.95,
              n_nuisance=1, offset_info=None, systematic=None, s2=None, dof=None, profile=None) -> dict:
    """Inference at the estimate.

    x (k,) natural units; residual (n,); jacobian (n, k) d residual / d x; bounds [(lo, hi)]*k;
    precision {name: largest acceptable 95 % half-width}; offset_info (weights (n,),
    raw sensitivities (n, k), bias, map variance) to report the profiled bias with its standard
    error; s2, dof: a known residual variance (residuals already in units of their noise: 1) and
    the degrees of freedom of the t quantile, instead of |r|^2 / (n - k - m) and n - k - m;
    systematic (k,): a 95 % allowance for a systematic error (the FE discretisation), combined
    with the statistical half-width in quadrature, signed as the error it bounds (a combination c
    of the parameters gets |c . systematic|); profile: a callable (tq^2, wald half-widths) ->
    :func:`.profile.profile_intervals`'s answer, whose intervals then replace the linearised ones
    (each side combined with the allowance in quadrature).
    """
    x = np.asarray(x, float)
    r = np.asarray(residual, float)
    J = np.asarray(jacobian, float).reshape(r.size, -1)
    k = x.size
    precision = dict(precision or {})
    dof = r.size - k - n_nuisance if dof is None else int(dof)
    out = {"names": list(names), "n": int(r.size), "dof": int(dof), "chi2": float(r @ r), "level": level}
    if dof <= 0:
        out["warning"] = f"{r.size} residuals leave no degrees of freedom for {k} parameters"
        out["identifiable"] = {n: False for n in names}
        return out
    s2 = float(r @ r) / dof if s2 is None else float(s2)
    from scipy import stats  # here, not at the top: its import costs every optimiser step ~0.5 s
    tq = float(stats.t.ppf(0.5 + level / 2, dof))
    lam, V = np.linalg.eigh(J.T @ J)
    null = lam <= RANK_TOL * max(lam.max(), 1e-300)
    inv = np.where(null, np.inf, 1.0 / np.where(null, 1.0, lam))
    with np.errstate(invalid="ignore"):
        var = np.array([np.sum(np.where(np.abs(V[i]) > 1e-9, V[i] ** 2 * inv, 0.0)) for i in range(k)]) * s2
        cov = (V * np.where(null, 0.0, inv)) @ V.T * s2
    se = np.sqrt(var)
    half_stat = tq * se
    sys_signed = np.zeros(k) if systematic is None else np.asarray(systematic, float)
    sys_half = np.abs(sys_signed)
    half = np.sqrt(half_stat ** 2 + sys_half ** 2)
    lo, hi = np.array([b[0] for b in bounds], float), np.array([b[1] for b in bounds], float)
    out.update(residual_variance=s2, t_quantile=tq, estimate=dict(zip(names, x.tolist())),
               se=dict(zip(names, se.tolist())),
               statistical_half_width=dict(zip(names, half_stat.tolist())))
    lo_i, hi_i = x - half, x + half
    reaches = (x - half < lo) | (x + half > hi)
    if profile is not None:
        prof = profile(tq ** 2, half_stat)
        p_lo = np.array([a for a, _ in prof["interval"]], float)
        p_hi = np.array([b for _, b in prof["interval"]], float)
        out["profile_interval"] = {n: [float(p_lo[i]), float(p_hi[i])] for i, n in enumerate(names)}
        lo_i = x - np.sqrt((x - p_lo) ** 2 + sys_half ** 2)
        hi_i = x + np.sqrt((p_hi - x) ** 2 + sys_half ** 2)
        # the profile ran to a bound, or the allowance carries the interval past one: cut there
        reaches = np.array([a or b for a, b in prof["at_bound"]]) | (lo_i < lo) | (hi_i > hi)
        lo_i, hi_i = np.maximum(lo_i, lo), np.minimum(hi_i, hi)
        out["linearised_interval"] = {n: [float(x[i] - half[i]), float(x[i] + half[i])] for i, n in enumerate(names)}
        out["profile"] = {"lower": prof["lower"], "material_point_runs": prof["material_point_runs"],
                          "reference_chi2": prof["reference"], "ends": prof.get("ends"),
                          "checked": prof.get("checked"), "checks": prof.get("checks", []),
                          "lower_refuted": prof.get("lower_refuted")}
        half = np.maximum(x - lo_i, hi_i - x)
    out["interval"] = {n: [float(lo_i[i]), float(hi_i[i])] for i, n in enumerate(names)}
    out["interval_method"] = "profile" if profile is not None else "linearised"
    finite = np.isfinite(se)
    d = np.where(finite, se, 1.0)
    out["correlation"] = (cov / np.outer(d, d)).tolist() if finite.all() else None
    out["covariance"] = cov.tolist() if finite.all() else None
    ident, reasons = {}, {}
    for i, n in enumerate(names):
        if not finite[i]:
            ident[n], reasons[n] = False, "the data carry no information on it (a flat direction of the fit)"
        elif reaches[i]:
            ident[n], reasons[n] = False, (f"its 95 % interval [{lo_i[i]:.4g}, {hi_i[i]:.4g}] "
                                           + ("reaches" if profile is not None else "leaves")
                                           + f" the bounds [{lo[i]:g}, {hi[i]:g}]")
        elif n in precision and half[i] > precision[n]:
            ident[n], reasons[n] = False, (f"its 95 % half-width {half[i]:.3g} exceeds the required "
                                           f"precision {precision[n]:g}")
        else:
            ident[n], reasons[n] = True, None
    # an estimate on a bound is a constrained optimum: the linearised intervals of the parameters
    # correlated with it are conditional on that bound and not to be trusted (on the virtual lab,
    # alpha stuck at its lower bound took R's interval off the truth in 3 of 40 replicates)
    # and so are they where a correlated parameter's interval reaches past a bound: the confidence
    # region is cut by the bound there, not the ellipse the linearisation assumes (on the virtual lab,
    # alpha at 0.0103 with the interval [-0.026, 0.047] left R's [0.86, 1.19] off its truth 0.74)
    span_all = hi - lo
    at_bound = [j for j in range(k) if finite[j] and (min(x[j] - lo[j], hi[j] - x[j]) <= 1e-9 * span_all[j]
                                                      or reaches[j])]
    corr = out["correlation"]
    if profile is not None and prof["curvature"]:
        # the profiles minimise inside the bounds, so their intervals are conditional on them already,
        # where the FE model along the least determined direction was measured by FE runs; without
        # those the profile follows the finite differences' slope along the valley, which sees the FE
        # outputs' roughness (on the virtual lab, alpha on its bound without a probe left R's profile
        # interval [0.851, 1.048] off its truth 0.738): the rule stays
        at_bound = []
    for i, n in enumerate(names):
        for j in at_bound:
            if j != i and corr is not None and abs(corr[i][j]) > CORRELATION_AT_BOUND:
                where = "at its bound" if min(x[j] - lo[j], hi[j] - x[j]) <= 1e-9 * span_all[j] else \
                    "whose interval reaches past a bound"
                why = (f"its interval is conditional on {names[j]} {where} ({x[j]:g}), with which it is "
                       f"correlated ({corr[i][j]:+.2f}): it may lie outside it")
                ident[n], reasons[n] = False, why if ident[n] else f"{reasons[n]}; {why}"
    if profile is not None and prof["lower"] is not None:
        # the merit is lower elsewhere along a profile: the search stopped in a local minimum (of the
        # FE blocks linearised and the material tests exact), so no interval is to be trusted
        low = prof["lower"]
        at = ", ".join(f"{n} {v:.4g}" for n, v in zip(names, low["point"]))
        why = (f"a profile found chi2 {low['chi2']:.4g} at {at}, below the estimate's "
               f"{prof['reference']:.4g}: the search may have ended in a local minimum")
        for n in names:
            ident[n], reasons[n] = False, why if ident[n] else f"{reasons[n]}; {why}"
    out["identifiable"], out["reason"] = ident, reasons
    # combinations: eigen-directions of the information, scaled to the bound ranges for choosing
    # the leading parameter, best determined first; each with its value at the estimate and its 95 %
    # half-width, the discretisation allowance projected onto it joined in quadrature (without it,
    # a map-only calibration's combination missed its truth by 3 half-widths)
    span = hi - lo
    combos = []
    region = prof.get("region", []) if profile is not None else []
    if k > 1:
        for j in np.argsort(-lam):
            if null[j]:
                continue
            v = V[:, j]
            lead = int(np.argmax(np.abs(v) * span))
            c = v / v[lead]
            # the terms the text leaves out are left out of the value too (a combination printed as
            # "mu = 0.0915" had a value with -0.0036 alpha in it, where mu's estimate was 0.0879)
            c = np.where(np.abs(c) < SHOWN_COEFFICIENT, 0.0, c)
            h_lin = tq * (np.sqrt(max(float(c @ cov @ c), 0.0)) if finite.all() else np.sqrt(s2 / lam[j]) / abs(v[lead]))
            # points of the 95 % confidence region that the FE runs at the profiles' ends found
            # (:mod:`.profile_check`): the combination's interval holds its value at each of them, and
            # where the merit is not quadratic that reaches past the linearised half-width (on the ring
            # at R 0.45, alpha 0.03 the linearised one missed the truth by two half-widths)
            h_stat = max([h_lin] + [abs(float(c @ (np.asarray(e, float) - x))) for e in region])
            h_sys = abs(float(c @ sys_signed))
            h = float(np.hypot(h_stat, h_sys))
            value = float(c @ x)
            combos.append({"coefficients": dict(zip(names, c.tolist())), "value": value,
                           "half_width_95": h, "statistical_half_width": float(h_stat),
                           "linearised_half_width": float(h_lin),
                           "text": _combination_text(names, c, value, h)})
    out["determined"] = combos
    if offset_info is not None:
        w, raw, bias, s2_map = offset_info
        w = np.asarray(w, float)
        g = -(w[:, None] * np.asarray(raw, float)).sum(axis=0) / w.sum()
        vb = s2_map / w.sum() + (float(g @ cov @ g) if finite.all() else np.inf)
        out["offset"] = {"value": float(bias), "se": float(np.sqrt(vb))}
    return out
