"""Confidence regions for calibrated parameters, from stored evaluations only.

Beale-type region (Beale 1960; Bates & Watts 1988, sec. 6.1): for a least-squares
objective S over n residuals and p parameters, the (1 - a) region is

    { theta : S(theta) <= S(theta_hat) * (1 + p / (n - p) * F(p, n - p; 1 - a)) },

evaluated here on the final second-order surface S(x) = b0 + b.x + x'Bx in the
coded units of the last region, which makes it an ellipsoid about the surface's
stationary point xs: (x - xs)' B (x - xs) <= rhs.  For a model linear in the
parameters and Gaussian errors it is exact; the covariance reported alongside
is s^2 B^{-1} with s^2 = S(theta_hat) / (n - p) (because S = S_min + d'J'J d).

When the evaluations carry their simulated maps ('sim') and the measurement is
known, the region is computed instead from per-photo quadratic surrogates of
the map (Gauss-Newton linearisation at the surrogate's least-squares optimum,
Bates & Watts 1988 sec. 2.3): SSR of a curved map is not quadratic over a
final region much wider than the confidence region, the map itself nearly is.

Bootstrap (Efron & Tibshirani 1993): the measurement is resampled -- photos
with replacement, and specimens with replacement for the mean map -- and the
objective recomputed for every stored evaluation of the final design from its
stored simulated map (no new FE runs); the surface is refitted and re-optimised
per resample.  The 95 % region is the ellipsoid of the resampled optima's
covariance at the chi-square quantile, plus percentile intervals.  Photos are
treated as exchangeable, which ignores their spatial correlation (a stated
simplification).
"""
from __future__ import annotations

import numpy as np

from ..workflow_io import to_builtins
from .design import Region
from .model import fit_polynomial
from .surrogate import FACE_TOL, fit_map, map_surrogate, surrogate_optimum

#: smallest/largest curvature eigenvalue ratio below which a direction is reported unidentifiable
IDENTIFIABLE_RATIO = 1e-3


def beale_region(fit, s_hat: float, n: int, region: Region, level: float = 0.95) -> dict:
    """Beale-type region from a second-order fit of S in the coded units of ``region``.

    fit: PolyFit (order 2) of S; s_hat: S at the estimate; n: residual count.
    Returns centre (k,), matrix M (k, k) with region (theta - centre)' M (theta - centre) <= 1,
    covariance and correlation (k, k), half_width (k,) of the region's projection
    on each axis -- all in natural units -- or ``identifiable=False`` when B is not
    positive definite.
    """
    k = fit.k
    if n <= k:
        raise ValueError(f"Beale region needs more residuals than parameters, got n={n}, p={k}")
    B = fit.B
    lam, V = np.linalg.eigh(B)
    out = {"level": level, "n": int(n), "p": k, "eigenvalues": lam.tolist()}
    if lam[0] <= IDENTIFIABLE_RATIO * max(lam[-1], 1e-300):
        return {**out, "method": "quadratic SSR surface", "identifiable": False,
                "flat_direction": V[:, 0] * region.half}
    xs = -0.5 * np.linalg.solve(B, fit.b)
    from scipy import stats  # here, not at the top: its import costs every optimiser step ~0.5 s
    F = stats.f.ppf(level, k, n - k)
    rhs = s_hat * k / (n - k) * F          # S(theta_hat) (1 + p F/(n-p)) minus S(theta_hat)
    Binv = np.linalg.inv(B)
    D = np.diag(region.half)
    cov = D @ (s_hat / (n - k) * Binv) @ D
    sd = np.sqrt(np.diag(cov))
    Dinv = np.diag(1 / region.half)
    with np.errstate(divide="ignore", invalid="ignore"):      # zero residual: a point (matrix None)
        return {**out, "method": "quadratic SSR surface", "identifiable": True, "centre": region.to_natural(xs),
                "F": float(F), "rhs": float(rhs),
                "matrix": Dinv @ B @ Dinv / rhs if rhs > 0 else None, "covariance": cov,
                "correlation": cov / np.outer(sd, sd),
                "half_width": np.sqrt(rhs * np.diag(Binv)) * region.half}


def gauss_newton_region(x, sims, measured_mean, region: Region, z0, level: float = 0.95) -> dict:
    """Linearised (Gauss-Newton) Beale region from per-photo quadratic surrogates of the maps.

    Minimises SSR of the surrogate map against ``measured_mean`` (P,, NaN = unused)
    inside the last region, then uses the surrogate's Jacobian J (P, k) there:
    covariance s^2 (J'J)^{-1}, region (theta - theta_hat)' J'J (theta - theta_hat)
    <= p s^2 F(p, n - p) (coded, converted to natural units).  Unlike a quadratic
    fitted to SSR itself, this stays accurate when the final region is much wider
    than the confidence region (SSR of a curved map is not quadratic there).
    """
    m = np.asarray(measured_mean, dtype=float)
    w = np.isfinite(m).astype(float)
    C = map_surrogate(x, sims)
    z, J, r = fit_map(C, np.where(w > 0, m, 0.0), w, z0)
    J = J[w > 0]
    n, k = int(w.sum()), x.shape[1]
    out = {"level": level, "n": n, "p": k, "method": "map surrogate (Gauss-Newton)"}
    if n <= k:
        raise ValueError(f"Beale region needs more photos than parameters, got n={n}, p={k}")
    JTJ = J.T @ J
    lam, V = np.linalg.eigh(JTJ)
    out["eigenvalues"] = lam.tolist()
    if lam[0] <= IDENTIFIABLE_RATIO * max(lam[-1], 1e-300):
        return {**out, "identifiable": False, "flat_direction": V[:, 0] * region.half}
    s2 = float(r[w > 0] @ r[w > 0]) / (n - k)
    from scipy import stats
    F = stats.f.ppf(level, k, n - k)
    inv = np.linalg.inv(JTJ)
    D, Dinv = np.diag(region.half), np.diag(1 / region.half)
    cov = D @ (s2 * inv) @ D
    sd = np.sqrt(np.diag(cov))
    with np.errstate(divide="ignore", invalid="ignore"):      # zero residual: a point (matrix None)
        return {**out, "identifiable": True, "centre": region.to_natural(z), "F": float(F),
                "rhs": float(k * s2 * F), "matrix": Dinv @ JTJ @ Dinv / (k * s2 * F) if s2 > 0 else None,
                "covariance": cov, "correlation": cov / np.outer(sd, sd),
                "half_width": np.sqrt(k * s2 * F * np.diag(inv)) * region.half,
                "on_region_face": bool(np.any(np.abs(z) >= 1 - FACE_TOL)), "coded": z}


def in_ellipsoid(region: dict, theta) -> np.ndarray:
    """True where natural points theta (..., k) lie in a region with 'centre' and 'matrix'."""
    d = np.asarray(theta, dtype=float) - np.asarray(region["centre"], dtype=float)
    if region.get("matrix") is None:                 # degenerate region: contains nothing
        return np.zeros(d.shape[:-1], dtype=bool)
    return np.einsum("...i,ij,...j->...", d, np.asarray(region["matrix"], dtype=float), d) <= 1.0


def resample_measurement(measured, n_boot: int, seed: int):
    """Bootstrap resamples of a (S, P) measurement (NaN = missing): photos with replacement
    and specimens with replacement.  Returns photo weights (n_boot, P) (counts, 0 where
    the resampled specimens all miss the photo) and resampled mean maps (n_boot, P)."""
    meas = np.asarray(measured, dtype=float)
    S, P = meas.shape
    rng = np.random.default_rng(seed)
    wp = rng.multinomial(P, np.full(P, 1.0 / P), size=n_boot).astype(float)      # photo counts
    ws = rng.multinomial(S, np.full(S, 1.0 / S), size=n_boot).astype(float)      # specimen counts
    ok = np.isfinite(meas)
    den = ws @ ok
    M = np.divide(ws @ np.where(ok, meas, 0.0), den, out=np.zeros_like(den), where=den > 0)
    wp[den == 0] = 0.0
    return wp, M


def resampled_objectives(sims, wp, M) -> dict:
    """Objective values of every evaluation (sims (E, P)) under weighted resamples
    (wp, M of shape (n_boot, P)).  Returns arrays (n_boot, E): 'ssr', 'rmse', 'r', 'bias'."""
    sims = np.asarray(sims, dtype=float)
    W = wp.sum(axis=1, keepdims=True)
    wM = wp * M
    sw = wp @ sims.T                                                            # (n_boot, E)
    ssr = np.maximum((wM * M).sum(axis=1, keepdims=True) - 2 * wM @ sims.T + wp @ (sims ** 2).T, 0.0)
    ms, mm = sw / W, wM.sum(axis=1, keepdims=True) / W
    cov = wM @ sims.T / W - ms * mm
    var_s = wp @ (sims ** 2).T / W - ms ** 2
    var_m = (wM * M).sum(axis=1, keepdims=True) / W - mm ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        r = cov / np.sqrt(np.maximum(var_s, 0) * np.maximum(var_m, 0))
    return {"ssr": ssr, "rmse": np.sqrt(ssr / W), "r": r, "bias": ms - mm}


def _optima(x, sims, wp, M, objective, constraint):
    """Coded optimum (k,) per resample row of (wp, M): the map surrogate's least squares for an
    unconstrained SSR objective, else the quadratic-surface candidate rule of the optimiser."""
    k = x.shape[1]
    out = np.full((len(wp), k), np.nan)
    if objective == "ssr" and not constraint:
        C = map_surrogate(x, sims)
        vals = resampled_objectives(sims, wp, M)["ssr"]
        for i in range(len(wp)):
            out[i] = fit_map(C, M[i], wp[i], x[int(np.argmin(vals[i]))])[0]
        return out
    vals = resampled_objectives(sims, wp, M)
    merit = vals["ssr"] if objective == "ssr" else -vals["r"]
    con = None
    if constraint:
        (ck, cmax), = constraint.items()
        if ck not in vals:
            raise ValueError(f"bootstrap cannot recompute constraint value {ck!r}; allowed {sorted(vals)}")
        con = vals[ck] - cmax
    for i in range(len(wp)):
        if np.all(np.isfinite(merit[i])):
            fit = fit_polynomial(x, merit[i], 2)
            cfit = fit_polynomial(x, con[i], 2) if con is not None else None
            out[i] = surrogate_optimum(fit, cfit).x
    return out


def bootstrap_region(x, sims, measured, objective: str, constraint: dict | None, region: Region,
                     level: float = 0.95, n_boot: int = 1000, seed: int = 0) -> dict:
    """Bootstrap of the calibrated parameters from the final design; x: coded points (E, k),
    sims (E, P) stored maps, measured (S, P).

    objective 'ssr' (minimise; unconstrained: per-photo quadratic map surrogate refitted
    by least squares per resample) or 'r' (maximise; quadratic surface of -r, and of the
    constraint {key: limit}, key one of 'ssr', 'rmse', 'bias', 'r', re-optimised per
    resample).  Returns the estimate on the original data, samples (n_boot, k), mean,
    covariance, correlation, percentile interval (2, k), the ellipsoid ('centre' = the
    estimate, 'matrix' = cov^-1 / chi2(k, level)) and the fraction of resampled optima on
    the region's faces; natural units.
    """
    meas = np.asarray(measured, dtype=float)
    ok = np.isfinite(meas)
    mean = np.divide(np.where(ok, meas, 0).sum(0), ok.sum(0), out=np.zeros(meas.shape[1]), where=ok.sum(0) > 0)
    est = _optima(x, sims, (ok.sum(0) > 0).astype(float)[None], mean[None], objective, constraint)[0]
    wp, M = resample_measurement(meas, n_boot, seed)
    opt = _optima(x, sims, wp, M, objective, constraint)
    opt = opt[np.all(np.isfinite(opt), axis=1)]
    k = x.shape[1]
    on_face = float(np.mean(np.any(np.abs(opt) >= 1 - FACE_TOL, axis=1)))
    theta = region.to_natural(opt)
    cov = np.atleast_2d(np.cov(theta, rowvar=False))
    sd = np.sqrt(np.diag(cov))
    from scipy import stats
    q = stats.chi2.ppf(level, k)
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd, sd)
    a = (1 - level) / 2
    lam = np.linalg.eigvalsh(cov) if len(theta) > k else np.zeros(k)
    # resampled optima (nearly) all on one point or line: no ellipsoid (matrix None)
    degenerate = bool(lam[0] <= 1e-12 * max(lam[-1], 1e-300) or lam[-1] <= 0)
    return {"level": level, "n_boot": int(len(theta)), "seed": seed, "estimate": region.to_natural(est),
            "samples": theta, "mean": theta.mean(axis=0), "covariance": cov, "correlation": corr,
            "degenerate": degenerate, "centre": region.to_natural(est),
            "matrix": None if degenerate else np.linalg.inv(cov) / q,
            "interval": np.quantile(theta, [a, 1 - a], axis=0), "on_region_face": on_face}


def confidence_region(opt, level: float = 0.95, n_boot: int = 1000, seed: int = 0, measurement=None) -> dict:
    """Beale and bootstrap regions about ``opt.best()`` from the last second-order design.

    Returns {'parameters', 'best', 'beale' | None, 'bootstrap' | None, 'warnings': [str]}
    as plain Python data (arrays as nested lists; NaN kept as a float, e.g. an undefined
    correlation, for the caller to compute with), natural units.
    """
    st, names = opt.state, opt.names
    out = {"parameters": names, "level": level, "best": None, "beale": None, "bootstrap": None, "warnings": []}
    warn = out["warnings"].append
    best = opt.best()
    if best is None:
        warn("no successful evaluation: no confidence region")
        return out
    out["best"] = best["point"]
    lo, hi = opt._bounds
    xb = np.array(list(best["point"].values()))
    for n, v, a, b in zip(names, xb, lo, hi):
        if min(v - a, b - v) <= 1e-6 * (b - a):
            warn(f"{n} = {v:g} is on its bound [{a:g}, {b:g}]: the optimum is constrained there and the "
                 "regions below describe the surface's curvature, not a free estimate")
    lf = st["last_fit"]
    if lf is None:
        warn("no second-order model was fitted (the optimiser stopped earlier): no confidence region")
        return to_builtins(out, nonfinite_to_none=False)
    region = Region(np.array(lf["centre"]), np.array(lf["half"]))
    if np.max(np.abs(region.to_coded(xb))) > 1 + 1e-9:
        warn("the best point lies outside the last second-order region (the optimiser stopped before "
             "fitting around it): the regions below describe that earlier region, not the best point")
    evs = [opt._index[k] for k in lf["keys"]]
    x = region.to_coded(np.array([e["point"] for e in evs]))
    s = st["settings"]
    meas = measurement if measurement is not None else st.get("measurement")
    sims = [e["values"].get("sim") for e in evs]
    have_maps = meas is not None and all(v is not None for v in sims)
    if have_maps:
        meas = np.array([[np.nan if v is None else v for v in row] for row in meas], dtype=float)
        sims = np.array(sims, dtype=float)
        if sims.shape[1] != meas.shape[1]:
            raise ValueError(f"stored maps have {sims.shape[1]} photos, the measurement {meas.shape[1]}")
    if s["objective"] == "ssr":
        beale = None
        if have_maps:
            ok = np.isfinite(meas)
            mean = np.where(ok.any(0), np.nansum(meas, 0) / np.maximum(ok.sum(0), 1), np.nan)
            beale = gauss_newton_region(x, sims, mean, region, region.to_coded(xb), level)
            if beale.get("on_region_face"):
                warn("the least-squares optimum of the map surrogate lies on the final region's face: "
                     "the Beale region is centred on a truncated estimate")
        elif best["values"].get("n") is None:
            warn("evaluations carry no photo count 'n' and no stored maps: no Beale region")
        else:
            fit = fit_polynomial(x, [e["values"]["ssr"] for e in evs], 2)
            beale = beale_region(fit, float(best["values"]["ssr"]), int(best["values"]["n"]), region, level)
        if beale is not None:
            if not beale["identifiable"]:
                v = beale["flat_direction"]
                warn("not identifiable: the SSR surface is (nearly) flat along "
                     + ", ".join(f"{nm} {c:+.3g}" for nm, c in zip(names, v / np.max(np.abs(v))))
                     + f" (curvature eigenvalues {np.array(beale['eigenvalues']).round(12).tolist()})")
            else:
                for nm, h, a, b in zip(names, beale["half_width"], lo, hi):
                    if 2 * h > b - a:
                        warn(f"not identifiable within the bounds: the {level:.0%} region for {nm} "
                             f"(+-{h:.3g}) is wider than the bound range {b - a:.3g}")
            out["beale"] = beale
    else:
        warn("Beale region needs the least-squares objective; only the bootstrap is given")
    if not have_maps:
        warn("no measurement by specimen or no stored simulated maps ('sim'): no bootstrap region")
    else:
        boot = bootstrap_region(x, sims, meas, s["objective"], s["constraint"], region, level, n_boot, seed)
        if boot["degenerate"]:
            warn("the bootstrap optima collapse onto a point or a line (typically the final region's face): "
                 "no bootstrap ellipsoid")
        if boot["on_region_face"] > 0.05:
            warn(f"{boot['on_region_face']:.0%} of bootstrap optima lie on the final region's faces: "
                 "the bootstrap region is truncated by the region and understates the uncertainty")
        boot.pop("samples")
        out["bootstrap"] = boot
    return to_builtins(out, nonfinite_to_none=False)
