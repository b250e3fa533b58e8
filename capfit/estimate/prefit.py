"""The search's start moved onto the material tests: a fit that costs no FE run.

The material tests of a calibration (capfit.labtests) are simulated by the material-point driver in
a fraction of a second; the FE blocks (map, press record) cost a run each.  Where the FE data
determine only a combination of the parameters (R + 5 alpha on a pressed part) and the tests
another (R + 7 alpha for a constant-p shear or Brazilian test on the transition arc), the total
chi^2 is a narrow valley whose floor a local search from a far start can leave: on the default ring
with R, alpha and mu free, Gauss-Newton from (0.3, 0.05, 0.12) ran to alpha's lower bound and
stopped at R = 1.35, where the map fits as well as at the truth (0.88, 0.09, 0.17) but the tests'
chi^2 is 10 times larger.

:func:`lab_start` moves the configured start onto the tests: the tests are simulated on a grid over
the box of the parameters they see (about GRID_POINTS points; the others, the wall friction for
instance, stay at their start), and from the grid's best point a least-squares fit of the tests'
residuals (in units of their sigma) plus a weak pull ``(u - u_start) / PULL`` towards the start (coded
units) finds the floor of their valley.  A grid, because a test ending on the shear line does not
move with R or alpha at all: from a start where every test does (the default start), a local fit
sees no gradient.  The FE search then starts on the tests' valley and moves along it.  The start is
kept when the fit gains less than MIN_GAIN.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

#: the pull towards the start: a move of PULL (fraction of each bound range) costs one chi^2 unit
PULL = 1.0
#: least improvement of the tests' chi^2 (in units of their variance) for which the start is moved
MIN_GAIN = 1.0
#: about how many grid points are simulated
GRID_POINTS = 36


def lab_start(names, bounds, start, measured, sigma, simulate_at, seen=None, max_fit_evaluations: int = 40):
    """(start {name: value}, the tests' chi2 at the configured start, at the returned start, number of
    simulations).  ``bounds`` {name: (lower, upper)}; ``measured``, ``sigma`` (n,) the tests' values;
    ``simulate_at(values) -> (n,)`` the simulated tests, raising or returning None where the material
    point cannot follow a test; ``seen``: the names the tests depend on (default: all but the wall
    friction's, solver.fe.case.FRICTION_PARAMETERS);
    ``max_fit_evaluations``: of the local fit's residual (scipy's max_nfev; its difference Jacobians
    come on top)."""
    lo = np.array([bounds[n][0] for n in names], float)
    hi = np.array([bounds[n][1] for n in names], float)
    span = hi - lo
    u0 = (np.array([start[n] for n in names], float) - lo) / span
    meas, sig = np.asarray(measured, float), np.asarray(sigma, float)
    count = [0]

    def lab_chi(u):
        count[0] += 1
        try:
            sim = simulate_at(dict(zip(names, (lo + np.clip(u, 0.0, 1.0) * span).tolist())))
        except Exception:           # a path the material point cannot follow: no fit there
            sim = None
        if sim is None or not np.all(np.isfinite(sim)):
            return None
        return (np.asarray(sim, float) - meas) / sig

    r0 = lab_chi(u0)
    chi0 = np.inf if r0 is None else float(r0 @ r0)
    if seen is None:
        from solver.fe.case import FRICTION_PARAMETERS

        seen = set(names) - set(FRICTION_PARAMETERS)
    dims = [j for j, n in enumerate(names) if n in seen]
    best_u, best = u0, chi0
    if dims:
        per = max(3, int(round(GRID_POINTS ** (1.0 / len(dims)))))
        axes = [np.linspace(0.0, 1.0, per + 2)[1:-1] for _ in dims]   # interior points
        for cell in np.array(np.meshgrid(*axes, indexing="ij")).reshape(len(dims), -1).T:
            u = u0.copy()
            u[dims] = cell
            r = lab_chi(u)
            if r is not None and float(r @ r) < best:
                best_u, best = u, float(r @ r)
    if not np.isfinite(best):
        return dict(start), chi0, chi0, count[0]

    def residual(u):
        r = lab_chi(u)
        r = np.full(meas.size, 1e3) if r is None else r
        return np.concatenate([r, (u - u0) / PULL])

    fit = least_squares(residual, best_u, bounds=(0.0, 1.0), diff_step=1e-3, max_nfev=max_fit_evaluations,
                        xtol=1e-6, ftol=1e-8)
    r1 = lab_chi(fit.x)
    chi1 = np.inf if r1 is None else float(r1 @ r1)
    if chi1 > best:
        fit_u, chi1 = best_u, best
    else:
        fit_u = fit.x
    if not chi0 - chi1 > MIN_GAIN:
        return dict(start), chi0, chi0, count[0]
    x1 = lo + np.clip(fit_u, 0.0, 1.0) * span
    return dict(zip(names, x1.tolist())), chi0, chi1, count[0]
