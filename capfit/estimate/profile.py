"""Profile-likelihood 95 % intervals of a Gauss-Newton estimate.

The merit is the stacked chi^2 of the blocks in units of their noise (:mod:`.gauss_newton`),

    S(theta) = |r_FE + J_FE d + c (g . d)^2 / 2|^2 + |e(theta)|^2,    d = theta - x,

with the FE observables (map, press record) expanded at the estimate x -- linear, plus their
curvature c along the least determined direction g, which two FE runs at the ends of its
linearised 95 % interval measure (beyond them the quadratic term is continued linearly) (:mod:`.gauss_newton`, ``curvature_probe``; the map flattens as
R grows, so the linearisation overstates how fast the merit rises along the valley the map leaves
open: on the coarse ring at R 0.6 it put 24.97 where the FE gave 23.8) -- and the material tests
``e`` evaluated exactly by the material-point driver, which costs a fraction of a second.  The profile of parameter i is
S_i(v) = min S over the other parameters (inside their bounds) with theta_i = v, and its 95 %
interval is the set of v with S_i(v) - S(x) <= t^2, t the quantile of the linearised interval
(:mod:`.inference`).  Without material tests, and away from the bounds, this is the linearised
(Wald) interval exactly; with them it follows the tests' nonlinearity: where a test's path
moves from the shear line onto the transition arc as the parameters change, its information
changes along the valley the map leaves open, which a linearisation at x cannot see (on the
coarse ring at R = 0.6, alpha = 0.06 it put the truth 1.3 half-widths outside the linearised
interval of R).

Each side is found by marching from x in steps of the linearised half-width (doubling) until the
profile passes t^2 or the bound is reached, then by secant steps on sqrt(S_i - S(x)), which is
linear in v for a linear model (so a linear problem ends after one profile point per side).
A profile point lower than S(x) by more than one unit says the search ended in a local
minimum of the merit: it is reported (``lower``), not hidden.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares, lsq_linear

#: a profile point this much below S(x) (chi^2 units) is reported as a lower minimum
LOWER_BY = 1.0
#: relative resolution of an interval end (fraction of its distance from the estimate)
RTOL = 0.05
#: largest number of profile points per side
MAX_POINTS = 16
#: residual of a point whose material tests cannot be simulated (noise units, per test)
FAILED_RESIDUAL = 1e3


def _bend(t, a):
    """(q, dq/dt): t^2 / 2 within the probed distance a, continued linearly beyond it (a quadratic
    extrapolated past its data turns back on itself)."""
    if abs(t) <= a:
        return 0.5 * t * t, t
    return a * abs(t) - 0.5 * a * a, a * np.sign(t)


class _Merit:
    """S(theta) and its profile; theta in natural units."""

    def __init__(self, x, r_fe, J_fe, bounds, exact, curvature=None, exact_sensitive=None):
        self.x = np.asarray(x, float)
        self.curvature = curvature
        # parameters the exact block depends on (a wall friction does not move a material test)
        self.sensitive = np.ones(self.x.size, bool) if exact_sensitive is None else np.asarray(exact_sensitive, bool)
        self._memo = {}
        self.r_fe, self.J_fe = np.asarray(r_fe, float), np.asarray(J_fe, float).reshape(len(r_fe), -1)
        self.lo = np.array([b[0] for b in bounds], float)
        self.hi = np.array([b[1] for b in bounds], float)
        self.exact = exact
        self.n_exact = 0 if exact is None else len(exact(self.x))
        self.calls = 0
        self.lower = None         # (S, theta) of the lowest point seen below S(x) - LOWER_BY

    def residual(self, theta):
        fe = self._fe(theta)
        if self.exact is None:
            return fe
        return np.concatenate([fe, self._exact(theta)])

    def _fe(self, theta):
        d = theta - self.x
        fe = self.r_fe + self.J_fe @ d
        if self.curvature is not None:
            g, c, a = self.curvature
            fe = fe + c * _bend(float(g @ d), a)[0]
        return fe

    def _exact(self, theta):
        """The exact block at theta (memoised: the profiles revisit points)."""
        key = tuple(np.round(theta, 12))
        if key not in self._memo:
            self.calls += 1
            e = self.exact(np.asarray(theta, float))
            self._memo[key] = np.full(self.n_exact, FAILED_RESIDUAL) if e is None else np.asarray(e, float)
        return self._memo[key]

    def _jacobian(self, theta, free, span):
        """d residual / d u_free: the FE blocks' analytically, the exact block's by forward differences
        in the parameters it depends on only."""
        d = theta - self.x
        jf = self.J_fe[:, free] * span[free]
        if self.curvature is not None:
            g, c, a = self.curvature
            jf = jf + np.outer(c * _bend(float(g @ d), a)[1], g[free] * span[free])
        if self.exact is None:
            return jf
        je = np.zeros((self.n_exact, len(free)))
        e0 = self._exact(theta)
        for col, j in enumerate(free):
            if self.sensitive[j]:
                h = 1e-3 if theta[j] + 1e-3 * span[j] <= self.hi[j] else -1e-3
                t = theta.copy()
                t[j] += h * span[j]
                je[:, col] = (self._exact(t) - e0) / h
        return np.vstack([jf, je])

    def profile(self, i, v, guess):
        """(S_i(v), theta at the minimum) with theta_i = v, from the guess (k,) of the others."""
        k = self.x.size
        free = [j for j in range(k) if j != i]
        theta = np.array(guess, float)
        theta[i] = v
        if not free:
            r = self.residual(theta)
            return float(r @ r), theta
        span = self.hi - self.lo
        if self.exact is None and self.curvature is None:
            # linear: the box-constrained least squares over the others, exactly
            A = self.J_fe[:, free] * span[free]
            b = -(self.r_fe + self.J_fe[:, i] * (v - self.x[i]) + self.J_fe[:, free] @ (self.lo[free] - self.x[free]))
            u = lsq_linear(A, b, bounds=(0.0, 1.0), method="bvls").x
            theta[free] = self.lo[free] + u * span[free]
        else:
            def point(u):
                t = theta.copy()
                t[free] = self.lo[free] + u * span[free]
                return t

            def jac(u):
                return self._jacobian(point(u), free, span)

            u0 = np.clip((theta[free] - self.lo[free]) / span[free], 0.0, 1.0)
            sol = least_squares(lambda u: self.residual(point(u)), u0, jac=jac, bounds=(0.0, 1.0), method="trf",
                                xtol=1e-3, ftol=1e-3, max_nfev=8)
            theta[free] = self.lo[free] + sol.x * span[free]
        r = self.residual(theta)
        s = float(r @ r)
        return s, theta


def profile_about(theta, r_fe, J_fe, bounds, i, exact=None, exact_sensitive=None):
    """(S, theta*): the merit minimised over the parameters other than i within ``bounds``, the FE
    blocks expanded about the run at theta (its residual r_fe (n,), the sensitivities J_fe (n, k))
    and the exact block evaluated there (:mod:`.profile_check`)."""
    m = _Merit(theta, r_fe, J_fe, bounds, exact, exact_sensitive=exact_sensitive)
    return m.profile(i, float(theta[i]), np.asarray(theta, float))


def _side(at, w, room, threshold, look_beyond=True):
    """The distance from the estimate at which a profile leaves the interval on one side, or None
    when it does not before the bound (``room`` away); at(t): sqrt(S_i - S(x)) - sqrt(threshold),
    w: the first step.  After a crossing the profile is looked at 0.5 w and 1.5 w further
    (``look_beyond``: with material tests): a test moving between the shear line and the transition
    arc makes it bumpy, and where it comes back below the threshold the interval goes on (the
    convex hull of the confidence set)."""
    sq = np.sqrt(threshold)
    tol = RTOL * sq
    t_in, h_in = 0.0, -sq
    t, n = min(w, room), 0
    while n < MAX_POINTS:
        h = at(t)
        n += 1
        if h < -tol:                         # inside: march on
            t_in, h_in = t, h
            if t >= room:
                return None
            t = min(2.0 * t, room)
            continue
        t_out, h_out = t, h
        while abs(h_out) > tol and t_out - t_in > RTOL * t_out and n < MAX_POINTS:
            # bracketed between t_in (inside) and t_out (outside): secant on the linear-in-t root
            t_new = t_in + (t_out - t_in) * (-h_in) / (h_out - h_in)
            t_new = min(max(t_new, t_in + 0.1 * (t_out - t_in)), t_out - 0.1 * (t_out - t_in))
            h_new = at(t_new)
            n += 1
            if h_new < -tol:
                t_in, h_in = t_new, h_new
            else:
                t_out, h_out = t_new, h_new
        back = None
        for extra in (0.5 * w, 1.5 * w) if look_beyond else ():
            tp = min(t_out + extra, room)
            hp = at(tp)
            n += 1
            if hp < -tol:
                back = (tp, hp)
                break
            if tp >= room:
                break
        if back is None:
            return t_out
        t_in, h_in = back                   # back inside: march on from there
        if t_in >= room:
            return None
        t = min(t_in + w, room)
    return None


def profile_intervals(x, r_fe, J_fe, bounds, threshold, wald_half, slope_jacobian, exact=None,
                      curvature=None, exact_sensitive=None) -> dict:
    """Profile-likelihood intervals at the estimate x (k,).

    r_fe (n,), J_fe (n, k): the FE blocks' residuals and sensitivities in noise units (natural
    parameter units); exact: theta (k,) -> the material tests' residuals in noise units (m,), or
    None where they cannot be simulated; threshold: the chi^2 rise of the interval (t^2);
    wald_half (k,): the linearised half-widths (the first step); slope_jacobian (n + m, k): the
    stacked Jacobian whose conditional optimum guesses where the others go along a profile;
    curvature: (g (k,), c (n,), a), the FE blocks' second-order term along g (see above), measured at
    the distances +-a (coded) and continued linearly beyond them, or None;
    exact_sensitive (k,) bool: the parameters the exact block depends on (default all).
    Returns {'interval': [(lo, hi)]*k, 'at_bound': [(bool, bool)]*k, 'ends': [(theta_lo, theta_hi)]*k
    (the profile's minimiser at each end, None at a bound), 'reference': S(x),
    'lower': None or {'chi2': S, 'point': theta}, 'material_point_runs': int, 'curvature': whether
    the FE blocks' curvature was given}.
    """
    m = _Merit(x, r_fe, J_fe, bounds, exact, curvature, exact_sensitive)
    r0 = m.residual(m.x)
    s_ref = float(r0 @ r0)
    k = m.x.size
    Js = np.asarray(slope_jacobian, float).reshape(-1, k)
    out_int, out_bound, out_ends = [], [], []
    for i in range(k):
        free = [j for j in range(k) if j != i]
        # the linear model's path of the others along theta_i: d theta_F / d theta_i
        if free:
            slope = -np.linalg.lstsq(Js[:, free], Js[:, i], rcond=None)[0]
        ends, hits, where = [], [], []
        for side in (-1.0, 1.0):
            limit = m.lo[i] if side < 0 else m.hi[i]
            room = abs(limit - m.x[i])
            w = wald_half[i] if np.isfinite(wald_half[i]) and wald_half[i] > 0 else 0.25 * (m.hi[i] - m.lo[i])
            minimiser = {}

            def at(t):
                guess = m.x.copy()
                if free:
                    guess[free] = np.clip(m.x[free] + slope * side * t, m.lo[free], m.hi[free])
                s, theta = m.profile(i, m.x[i] + side * t, guess)
                minimiser[t] = theta
                if s < s_ref - LOWER_BY and (m.lower is None or s < m.lower[0]):
                    m.lower = (s, theta)
                return np.sqrt(max(s - s_ref, 0.0)) - np.sqrt(threshold)

            found = _side(at, w, room, threshold, look_beyond=exact is not None)
            if found is None:       # no crossing before the bound (or within MAX_POINTS: taken as the bound)
                ends.append(float(limit))
                hits.append(True)
                where.append(None)
            else:
                ends.append(m.x[i] + side * found)
                hits.append(False)
                where.append([float(v) for v in minimiser[found]])
        out_int.append((float(ends[0]), float(ends[1])))
        out_bound.append((hits[0], hits[1]))
        out_ends.append((where[0], where[1]))
    lower = None if m.lower is None else {"chi2": float(m.lower[0]), "point": m.lower[1].tolist()}
    return {"interval": out_int, "at_bound": out_bound, "ends": out_ends, "reference": s_ref, "lower": lower,
            "material_point_runs": m.calls, "curvature": curvature is not None}
