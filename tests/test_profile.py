"""Profile-likelihood intervals (capfit.estimate.profile): exact for a linear model, following a
nonlinear block, clipped at the bounds, and reporting a lower minimum."""
from __future__ import annotations

import numpy as np
from scipy import stats

from capfit.estimate.inference import summarise
from capfit.estimate.profile import profile_intervals

RNG = np.random.default_rng(3)
J = RNG.normal(size=(30, 2)) * [1.0, 3.0]
R0 = RNG.normal(size=30) * 0.3
X = np.array([0.5, 0.5])
BOUNDS = [(0.0, 1.0), (0.0, 1.0)]
WIDE = [(-5.0, 5.0), (-5.0, 5.0)]     # no bound within reach of the profiles


def wald(J, r, tq):
    # r orthogonal to the columns of J at the optimum
    cov = np.linalg.inv(J.T @ J)
    return tq * np.sqrt(np.diag(cov))


def optimum_residual(J, r):
    return r - J @ np.linalg.lstsq(J, r, rcond=None)[0]


def test_linear_model_gives_the_linearised_interval():
    r = optimum_residual(J, R0)
    tq = stats.t.ppf(0.975, 28)
    w = wald(J, r, tq)
    out = profile_intervals(X, r, J, WIDE, tq ** 2, w, J)
    for i in range(2):
        lo, hi = out["interval"][i]
        print(i, lo, hi, X[i] - w[i], X[i] + w[i])
        assert abs(lo - (X[i] - w[i])) < 1e-9 and abs(hi - (X[i] + w[i])) < 1e-9
    assert out["at_bound"] == [(False, False), (False, False)] and out["lower"] is None


def test_the_same_with_the_nonlinear_path_exact():
    """The exact block equal to its linearisation: the same interval, up to the secant's resolution."""
    r = optimum_residual(J, R0)
    tq = stats.t.ppf(0.975, 28)
    w = wald(J, r, tq)
    fe, lab = slice(0, 25), slice(25, 30)
    out = profile_intervals(X, r[fe], J[fe], WIDE, tq ** 2, w, J,
                            exact=lambda th: r[lab] + J[lab] @ (th - X))
    for i in range(2):
        lo, hi = out["interval"][i]
        assert abs(lo - (X[i] - w[i])) < 0.03 * w[i] and abs(hi - (X[i] + w[i])) < 0.03 * w[i]
    assert out["material_point_runs"] > 0


def test_a_flattening_test_widens_the_interval_on_its_side():
    """A test that loses its sensitivity above x (a path reaching the shear line) leaves that side open:
    the profile interval reaches far past the linearised one there, not on the other side."""
    Jm = np.array([[1.0, 5.0]] * 20) + RNG.normal(size=(20, 2)) * 0.01   # a map: determines x0 + 5 x1
    rm = optimum_residual(Jm, RNG.normal(size=20) * 0.01)

    def lab(th):      # sensitive to x0 below 0.5 only
        return np.array([40.0 * min(th[0] - 0.5, 0.0)])

    Js = np.vstack([Jm, [[40.0, 0.0]]])
    tq = stats.t.ppf(0.975, 18)
    w = wald(Js, np.concatenate([rm, [0.0]]), tq)
    out = profile_intervals(np.array([0.5, 0.1]), rm, Jm, BOUNDS, tq ** 2, w, Js, exact=lab)
    lo, hi = out["interval"][0]
    print(out["interval"], w)
    assert abs((0.5 - lo) - w[0]) < 0.05 * w[0]
    assert hi > 0.5 + 3 * w[0]


def test_bounds_clip_the_interval_and_are_reported():
    r = optimum_residual(J, R0) * 30
    x = np.array([0.02, 0.5])
    tq = stats.t.ppf(0.975, 28)
    w = wald(J, r / 1.0, tq)
    out = profile_intervals(x, r, J, BOUNDS, tq ** 2, w, J)
    assert out["interval"][0][0] == 0.0 and out["at_bound"][0][0]


def test_a_lower_minimum_along_a_profile_is_reported_and_makes_nothing_identifiable():
    """A second basin of the exact block inside the linearised interval's reach: the profile sees it."""
    Jm = np.array([[1.0, 5.0]] * 20) + RNG.normal(size=(20, 2)) * 0.01
    rm = optimum_residual(Jm, RNG.normal(size=20) * 0.01)

    def lab(th):      # minimum 0 at x0 = 0.8, a shoulder of 1.5 at x0 = 0.3 (the estimate)
        return np.array([np.sqrt(1.5) * min(abs(th[0] - 0.8) / 0.5, 1.0) + 2.0 * (th[0] - 0.3) ** 2])

    x = np.array([0.3, 0.1])
    Js = np.vstack([Jm, [[0.0, 0.0]]])
    out = summarise(x, np.concatenate([rm, lab(x)]), Js, ["R", "alpha"], BOUNDS, s2=1.0, dof=18,
                    profile=lambda thr, half: profile_intervals(x, rm, Jm, BOUNDS, thr, half, Js, exact=lab))
    print(out["interval"], out["profile"], out["reason"])
    assert out["profile"]["lower"] is not None
    assert not any(out["identifiable"].values())
    assert "local minimum" in out["reason"]["R"]
    for n, (lo, hi) in out["interval"].items():
        assert lo <= out["estimate"][n] <= hi


def test_curvature_without_exact_block():
    """The FE blocks with a curvature term and no material tests (a map alone)."""
    r = optimum_residual(J, R0)
    tq = stats.t.ppf(0.975, 28)
    w = wald(J, r, tq)
    g = np.array([1.0, 0.0])
    flat = profile_intervals(X, r, J, WIDE, tq ** 2, w, J, curvature=(g, np.zeros(r.size), 0.1))
    for i in range(2):
        assert np.allclose(flat["interval"][i], (X[i] - w[i], X[i] + w[i]), atol=0.06 * w[i])
    # a curvature that flattens the residual growth along x0 widens x0's interval on both sides
    bent = profile_intervals(X, r, J, WIDE, tq ** 2, w, J, curvature=(g, -0.5 * J[:, 0] / w[0], w[0]))
    assert bent["interval"][0][1] - X[0] > 1.1 * w[0] and flat["material_point_runs"] == 0


def test_a_profile_that_comes_back_below_the_threshold_extends_the_interval():
    """A bump (a test that leaves the transition arc for the shear line and comes back) where the
    profile's first step lands: the values inside form two pieces, and the interval is their hull,
    as without the bump."""
    Jm = np.array([[1.0, 5.0]] * 20) + RNG.normal(size=(20, 2)) * 0.01
    rm = optimum_residual(Jm, RNG.normal(size=20) * 0.01)
    x = np.array([0.3, 0.1])
    # the linearisation at x overstates the test's slope (4 against 2.5): the first step is short
    Js = np.vstack([Jm, [[0.0, 0.0], [4.0, 0.0]]])
    tq = stats.t.ppf(0.975, 18)
    w = wald(Js, np.concatenate([rm, [0.0, 0.0]]), tq)

    def lab(th, bump=True):   # chi2 5 at x0 = 0.3 + w, 0.05 w wide
        b = np.sqrt(5.0) * np.exp(-((th[0] - 0.3 - w[0]) / (0.05 * w[0])) ** 2) if bump else 0.0
        return np.array([b, 2.5 * (th[0] - 0.3)])

    smooth = profile_intervals(x, rm, Jm, WIDE, tq ** 2, w, Js, exact=lambda th: lab(th, bump=False))
    bumpy = profile_intervals(x, rm, Jm, WIDE, tq ** 2, w, Js, exact=lab)
    print(smooth["interval"][0], bumpy["interval"][0], w)
    assert abs(smooth["interval"][0][1] - (0.3 + tq / 2.5)) < 0.05 * w[0]
    assert abs(bumpy["interval"][0][1] - smooth["interval"][0][1]) < 0.05 * w[0]


def test_a_bound_correlated_parameter_is_not_trusted_without_the_fe_curvature():
    """b on its bound and strongly correlated with a: a's profile interval stands only where the FE model
    along the valley was measured (a probe ran); with the finite differences' slope alone, a is not
    called identifiable."""
    Jm = (np.array([[1.0, 5.0]] * 20) + RNG.normal(size=(20, 2)) * 0.2) * 20.0
    rm = optimum_residual(Jm, RNG.normal(size=20))
    x = np.array([0.5, 0.0])            # b on its lower bound

    def summary(curvature):
        def prof(thr, half):
            out = profile_intervals(x, rm, Jm, BOUNDS, thr, half, Jm)
            return {**out, "curvature": curvature}
        return summarise(x, rm, Jm, ["a", "b"], BOUNDS, s2=1.0, dof=18, profile=prof)

    measured, linear = summary(True), summary(False)
    print(measured["interval"], measured["reason"], measured["correlation"])
    assert abs(measured["correlation"][0][1]) > 0.5
    assert measured["identifiable"]["a"] and not linear["identifiable"]["a"]
    assert "conditional on b at its bound" in linear["reason"]["a"]
    assert measured["interval"] == linear["interval"]
