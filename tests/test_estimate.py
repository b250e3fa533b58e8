"""The Gauss-Newton estimator on analytic models: residuals, the search, intervals, coverage."""
from __future__ import annotations

import re

import numpy as np
import pytest
from scipy import optimize, stats

from capfit.estimate import GaussNewton, MapObservable
from capfit.estimate.gauss_newton import ONE_STEP_MAX, below_resolution, three_point_slope
from capfit.estimate.inference import summarise

T = np.linspace(0.0, 1.0, 40)          # "photo positions"
# the offset-only bias model throughout (the affine one is exercised on FE: test_estimate_recovery)
BOUNDS = {"a": (0.1, 3.0), "b": (-1.0, 1.0)}


def model(p):
    """A nonlinear map: an exponential profile whose rate and slope are the parameters."""
    return 6.0 + 0.4 * np.exp(-p["a"] * T) + 0.2 * p["b"] * T ** 2


def measured(truth, seed, sigma=0.01, specimens=3, bias=0.03):
    rng = np.random.default_rng(seed)
    return model(truth)[None, :] + bias + rng.normal(0, sigma, (specimens, T.size))


def run(meas, f=model, start=None, scale=False, **settings):
    opt = GaussNewton.create(BOUNDS, start or {"a": 0.5, "b": 0.0}, meas, scale=scale, **settings)
    while not opt.done:
        opt.tell([None if (s := f(p)) is None else {"sim": s.tolist()} for p in opt.ask()])
    return opt


def test_profiled_bias_and_jacobian():
    rng = np.random.default_rng(1)
    meas = rng.normal(6.5, 0.02, (3, 30))
    meas[1, 4] = np.nan                      # a missing photo of one specimen: weight 2
    obs = MapObservable(meas)
    sim = rng.normal(6.4, 0.05, 30)
    r = obs.residual(sim)
    # the profiled bias makes the weighted residual orthogonal to the constant
    assert abs(float(np.sqrt(obs.count) @ r)) < 1e-12
    assert obs.count[4] == 2
    dsim = rng.normal(0, 1, (30, 2))
    J = obs.jacobian(dsim, sim)
    for j in range(2):
        h = 1e-6
        fd = (obs.residual(sim + h * dsim[:, j]) - obs.residual(sim - h * dsim[:, j])) / (2 * h)
        np.testing.assert_allclose(J[:, j], fd, atol=1e-8)
    # pure error: pooled within-photo variance with sum(n_i - 1) degrees of freedom
    dev = meas - np.nanmean(meas, axis=0)
    assert obs.pure_error_dof == 3 * 30 - 30 - 1
    assert obs.pure_error_var == pytest.approx(np.nansum(dev ** 2) / obs.pure_error_dof)


def test_search_reaches_the_least_squares_optimum():
    truth = {"a": 1.7, "b": -0.4}
    meas = measured(truth, seed=3)
    opt = run(meas)
    assert opt.stopping_reason.startswith("CONVERGED"), opt.state["log"]
    obs = opt.observable

    def res(x):
        return obs.residual(model({"a": x[0], "b": x[1]}))

    ref = optimize.least_squares(res, [0.5, 0.0], xtol=1e-14, ftol=1e-14).x
    summ = opt.summary()
    est = np.array([summ["estimate"]["a"], summ["estimate"]["b"]])
    se = np.array([summ["se"]["a"], summ["se"]["b"]])
    assert np.all(np.abs(est - ref) < 0.1 * se), (est, ref, se)
    assert summ["offset"]["value"] == pytest.approx(0.03, abs=4 * summ["offset"]["se"])
    assert opt.n_evaluations <= 15


def test_a_central_difference_start_near_the_optimum_ends_in_one_step():
    """The mesh check's second search (start_central): from a start about one standard error off, the
    start with its central differences (2k + 1 runs) and one confirmed step (1 run) give the optimum to
    a small fraction of a standard error, with the intervals of a full search."""
    truth = {"a": 1.7, "b": -0.4}
    meas = measured(truth, seed=3)
    full = run(meas).summary()
    se = np.array([full["se"]["a"], full["se"]["b"]])
    est = np.array([full["estimate"]["a"], full["estimate"]["b"]])
    near = dict(zip("ab", (est + 1.0 * se).tolist()))
    opt = run(meas, start=near, start_central=True)
    assert opt.stopping_reason.startswith("CONVERGED: one Gauss-Newton step"), opt.state["log"]
    assert opt.n_evaluations == 2 * 2 + 2
    summ = opt.summary()
    one = np.array([summ["estimate"]["a"], summ["estimate"]["b"]])
    assert np.all(np.abs(one - est) < 0.1 * se), (one, est, se)
    for n in "ab":
        assert summ["se"][n] == pytest.approx(full["se"][n], rel=0.05)
    # a start far off (the one-step promise above ONE_STEP_MAX) goes on searching
    far = dict(zip("ab", (est + 6.0 * se).tolist()))
    opt = run(meas, start=far, start_central=True)
    assert not opt.stopping_reason.startswith("CONVERGED: one Gauss-Newton step"), opt.state["log"]
    assert opt.stopping_reason.startswith("CONVERGED")
    far_est = np.array([opt.summary()["estimate"][n] for n in "ab"])
    assert np.all(np.abs(far_est - est) < 0.1 * se)


def test_a_step_gaining_less_than_one_residual_variance_is_below_resolution():
    """The search stops after a step whose gain the data do not resolve: one that promised less than
    one residual variance too, or one taken on central differences that promised at most
    ONE_STEP_MAX (about two standard errors); a step on other sensitivities promising more, or any
    step gaining one or more, searches on."""
    assert below_resolution(0.9, 0.5, after_central=False)
    assert below_resolution(ONE_STEP_MAX, 0.99, after_central=True)
    assert not below_resolution(1.2, 0.4, after_central=False)          # secant or forward: not trusted
    assert not below_resolution(1.01 * ONE_STEP_MAX, 0.4, after_central=True)
    assert not below_resolution(0.9, 1.0, after_central=True)
    assert not below_resolution(3.0, 1.5, after_central=True)


def test_the_three_point_slope_is_exact_on_a_quadratic_and_guarded_near_its_points():
    """One parameter: the slope at a step's end from the start, its forward difference and the end."""
    f = lambda x: np.array([1.0 + 2.0 * x - 3.0 * x ** 2, np.exp(x)])     # noqa: E731
    df = lambda x: np.array([2.0 - 6.0 * x, np.exp(x)])                    # noqa: E731
    for xs in ([0.5, 0.51, 0.62], [0.5, 0.49, 0.31], [0.5, 0.51, 0.48]):
        slope, kind = three_point_slope(xs, [f(x) for x in xs])
        assert kind == "three-point"
        assert slope[0] == pytest.approx(df(xs[2])[0], rel=1e-12)        # exact for a quadratic
        # second order: the error is f''' (x2 - x0)(x2 - x1) / 6, where the secant's (Broyden's slope
        # in one dimension) is f'' (x2 - x0) / 2
        lead = np.exp(xs[2]) * (xs[2] - xs[0]) * (xs[2] - xs[1]) / 6
        assert df(xs[2])[1] - slope[1] == pytest.approx(lead, rel=0.1)
        secant = (f(xs[2])[1] - f(xs[0])[1]) / (xs[2] - xs[0])
        assert abs(slope[1] - df(xs[2])[1]) < 0.25 * abs(secant - df(xs[2])[1])
    # the end within h / 2 of the difference point: the secant to the start (spacing >= h / 2)
    xs = [0.5, 0.51, 0.512]
    slope, kind = three_point_slope(xs, [f(x) for x in xs])
    assert kind == "secant"
    assert slope[0] == pytest.approx((f(0.512)[0] - f(0.5)[0]) / 0.012, rel=1e-12)


def test_one_parameter_starts_with_a_forward_difference_and_ends_in_one_step():
    """The refined search for one parameter (start_central): start, its forward difference and one
    confirmed step, 3 runs instead of 2k + 2 = 4; the slope at the estimate from the three runs, so
    that its standard error is that of a full search."""
    truth = {"a": 1.7, "b": -0.4}
    meas = measured(truth, seed=3)
    bounds = {"a": BOUNDS["a"]}

    def search(start, **settings):
        opt = GaussNewton.create(bounds, start, meas, scale=False, **settings)
        while not opt.done:
            opt.tell([{"sim": model({"a": p["a"], "b": truth["b"]}).tolist()} for p in opt.ask()])
        return opt

    full = search({"a": 0.5})
    est, se = full.summary()["estimate"]["a"], full.summary()["se"]["a"]
    opt = search({"a": est + se}, start_central=True)
    assert opt.stopping_reason.startswith("CONVERGED: one Gauss-Newton step on the start's forward difference"), \
        opt.state["log"]
    assert opt.n_evaluations == 3
    assert opt.state["centre"]["kind"] == "three-point"
    summ = opt.summary()
    assert abs(summ["estimate"]["a"] - est) < 0.1 * se
    assert summ["se"]["a"] == pytest.approx(se, rel=0.01)
    # a start closer than the difference step h: the step's end within h / 2 of the start, its
    # slope the secant to the difference point; the estimate as good (on the R-alone virtual labs
    # such estimates agreed with those from a central start to 0.14 interval half-widths)
    h = 0.01 * (BOUNDS["a"][1] - BOUNDS["a"][0])
    opt = search({"a": est + 0.3 * h}, start_central=True)
    assert opt.n_evaluations <= 4
    assert abs(opt.summary()["estimate"]["a"] - est) < 0.1 * se
    assert opt.summary()["se"]["a"] == pytest.approx(se, rel=0.02)


def test_interval_coverage_at_nominal_rate():
    """200 seeded replicates: the 95 % intervals of both parameters cover the truth at 95 %
    within the binomial spread (99 % two-sided range of 200 trials)."""
    truth = {"a": 1.2, "b": 0.5}
    hits = np.zeros(2)
    n = 200
    for seed in range(n):
        summ = run(measured(truth, seed=100 + seed)).summary()
        for i, name in enumerate("ab"):
            lo, hi = summ["interval"][name]
            assert lo <= summ["estimate"][name] <= hi
            hits[i] += lo <= truth[name] <= hi
    lo_ok, hi_ok = stats.binom.ppf([0.005, 0.995], n, 0.95)
    assert np.all((hits >= lo_ok) & (hits <= hi_ok)), hits / n


def test_confounded_parameters_are_reported_with_the_combination_they_determine():
    def f(p):                               # only a + 2 b matters
        return 6.0 + 0.3 * np.exp(-(p["a"] + 2 * p["b"]) * T)

    truth = {"a": 1.0, "b": 0.3}
    meas = f(truth)[None, :] + np.random.default_rng(5).normal(0, 0.005, (3, T.size))
    opt = run(meas, f=f, start={"a": 0.5, "b": 0.0})
    summ = opt.summary(precision={"a": 0.05, "b": 0.05})
    assert summ["identifiable"] == {"a": False, "b": False}
    best = summ["determined"][0]
    c = best["coefficients"]
    # the search slides along the flat valley to a bound, where a has only a forward difference
    assert c["b"] / c["a"] == pytest.approx(2.0, rel=0.03)
    # led by the parameter that moves most in bound-range units (b: 2 x 2 > a: 1 x 2.9)
    assert re.fullmatch(r"the data determine 0\.\d+ a \+ b = [0-9.]+ ± [0-9.]+", best["text"]), best["text"]
    assert summ["determined"][1]["half_width_95"] > 50 * best["half_width_95"]
    a, b = summ["estimate"]["a"], summ["estimate"]["b"]
    assert best["value"] == pytest.approx(c["a"] * a + c["b"] * b, rel=1e-12)
    assert f"= {best['value']:.4g} ± {best['half_width_95']:.3g}" in best["text"]
    assert abs(0.5 * a + b - 0.8) <= best["half_width_95"] * 1.5


def test_precision_decides_identifiability():
    meas = measured({"a": 1.7, "b": -0.4}, seed=3)
    opt = run(meas)
    loose = opt.summary(precision={"a": 1.0, "b": 1.0})
    half_a = loose["interval"]["a"][1] - loose["estimate"]["a"]
    tight = opt.summary(precision={"a": 0.5 * half_a})
    assert loose["identifiable"]["a"] and not tight["identifiable"]["a"]
    assert "exceeds the required precision" in tight["reason"]["a"]


def test_state_round_trip_is_exact(tmp_path):
    meas = measured({"a": 1.7, "b": -0.4}, seed=4)
    ref = run(meas)
    opt = GaussNewton.create(BOUNDS, {"a": 0.5, "b": 0.0}, meas, scale=False)
    while not opt.done:
        pts = opt.ask()
        opt.save(tmp_path / "s.json")
        opt = GaussNewton.from_state(tmp_path / "s.json")
        opt.tell([{"sim": model(p).tolist()} for p in pts])
    assert opt.state == ref.state


def test_failed_runs_are_recorded_and_the_search_goes_on():
    meas = measured({"a": 1.7, "b": -0.4}, seed=3)
    fails = lambda p: None if p["a"] > 1.2 and p["a"] < 1.5 else model(p)   # noqa: E731
    opt = run(meas, f=fails)
    failed = [e for e in opt.state["evaluations"] if e["status"] == "failed"]
    assert failed and opt.best() is not None
    assert all("fe" not in e["values"] for e in failed)
    start_fails = run(meas, f=lambda p: None)
    assert start_fails.done and "start point's FE run failed" in start_fails.stopping_reason
    assert start_fails.summary() is None


@pytest.mark.parametrize("kw, message", [
    ({"parameters": {"a": (1.0, 0.5)}}, "lower < upper"),
    ({"start": {"a": 5.0}}, "outside the bounds"),
    ({"start": {"b": 0.0}}, "exactly the parameters"),
    ({"measurement": np.full((2, 2), 6.0)}, "2 photos cannot determine"),
    ({"measurement": np.full((2, 8), np.nan)}, "no finite density"),
    ({"fd_step": 0.5}, "fd_step"),
    ({"bogus": 1}, "unknown Gauss-Newton settings"),
])
def test_bad_inputs_are_refused(kw, message):
    args = {"parameters": {"a": (0.1, 3.0)}, "start": {"a": 0.5}, "measurement": np.full((2, 8), 6.0)}
    settings = {k: v for k, v in kw.items() if k not in args}
    args.update({k: v for k, v in kw.items() if k in args})
    with pytest.raises(ValueError, match=message):
        GaussNewton.create(args["parameters"], args["start"], args["measurement"], **settings)


def test_summarise_without_degrees_of_freedom():
    out = summarise([1.0], np.zeros(2), np.ones((2, 1)), ["a"], [(0, 2)], n_nuisance=1)
    assert out["identifiable"] == {"a": False} and "no degrees of freedom" in out["warning"]


def test_the_probe_runs_on_one_side_of_an_estimate_on_a_bound():
    """b's truth beyond its lower bound: the estimate sits on it, so the probe along the least determined
    direction has room on one side only; both its runs lie there, inside the bounds, and the parabola they
    give is the residual along that direction up to third order."""
    truth = {"a": 1.2, "b": -1.3}
    opt = run(measured(truth, seed=7, sigma=0.03, bias=0.0), start={"a": 0.8, "b": -0.5})
    x = np.array(opt.state["centre"]["point"])
    assert x[1] == BOUNDS["b"][0], opt.state["log"]
    probe = opt.state["centre"]["probe"]
    lo, hi = np.array([BOUNDS[n] for n in "ab"]).T
    span = hi - lo
    w = np.array(probe["direction"])
    t = [float(w @ ((np.array(p) - x) / span)) for p in probe["points"]]
    assert t[0] * t[1] > 0 and abs(abs(t[0]) - 2 * abs(t[1])) < 1e-3 * abs(t[0]), t
    assert all(np.all((np.array(p) >= lo) & (np.array(p) <= hi)) for p in probe["points"])
    r0 = opt._linearise()[0]
    g, b, c, reach = opt._curvature(x, r0)
    assert reach == pytest.approx(max(abs(v) for v in t))
    sd = np.sqrt(opt._ev(x.tolist())["values"]["wls"] / opt._dof())
    for frac in (0.25, 0.75):
        tt = frac * t[0]
        p = x + tt * w * span
        exact = opt.observable.residual(model(dict(zip("ab", p)))) / sd
        quad = r0 + b * tt + 0.5 * c * tt ** 2
        assert np.max(np.abs(exact - quad)) < 0.02 * np.max(np.abs(exact - r0)), frac


def test_a_probe_run_lower_than_the_estimate_continues_the_search():
    """A map flat within a difference step along a (the FE outputs' roughness: the finite differences see
    no slope there) stops the search far from the truth; the probe's run along the least determined
    direction is lower by many residual variances, so the search goes on from it and reaches the truth's
    step of the staircase."""
    def stairs(p):
        return 6.0 + 0.15 * np.exp(-0.15 * np.floor(p["a"] / 0.15) * T) + 0.2 * p["b"] * T ** 2

    truth = {"a": 2.0, "b": -0.4}
    meas = stairs(truth)[None, :] + np.random.default_rng(11).normal(0, 0.003, (3, T.size))
    opt = run(meas, f=stairs, start={"a": 0.62, "b": 0.0})
    log = "\n".join(opt.state["log"])
    assert "from the probe" in log and "the search goes on" in log, log
    best = opt.best()
    assert np.floor(best["point"]["a"] / 0.15) == np.floor(truth["a"] / 0.15), log
    assert best["point"]["b"] == pytest.approx(truth["b"], abs=0.01)


def test_the_reported_search_is_the_mesh_checks_only_where_both_searches_have_an_estimate():
    """calibration.yaml's estimate and the workflow's verification run come from one choice
    (capfit.estimate.report.reported_search): the refined search's, unless either has none."""
    from capfit.estimate.report import reported_search

    class Search:
        def __init__(self, optimum):
            self._optimum = optimum

        def optimum(self):
            return self._optimum

    coarse, fine = Search(np.array([0.5])), Search(np.array([0.6]))
    assert reported_search(coarse, fine) is fine
    assert reported_search(coarse) is coarse
    assert reported_search(coarse, Search(None)) is coarse
    without = Search(None)
    assert reported_search(without, fine) is without


def test_a_combinations_half_width_carries_the_discretisation_shift_projected_onto_it():
    """The allowance is signed as the mesh shift it bounds: a combination gets |c . allowance| in
    quadrature with its statistical half-width, so a shift along the undetermined direction leaves
    the determined combination's half-width alone and one across it widens it."""
    rng = np.random.default_rng(4)
    J = rng.normal(size=(30, 2)) @ np.array([[1.0, 2.0], [0.0, 0.05]])   # a + 2 b well determined
    r = rng.normal(size=30)
    args = ([0.5, 0.2], r, J, ["a", "b"], [(-5, 5), (-5, 5)])
    plain = summarise(*args, s2=1.0, dof=28)["determined"][0]
    c = np.array([plain["coefficients"]["a"], plain["coefficients"]["b"]])
    along = np.array([2.0, -1.0]) / np.hypot(2.0, 1.0) * 0.3     # nearly the undetermined direction
    for shift in (along, -along, np.array([0.1, 0.2])):
        comb = summarise(*args, s2=1.0, dof=28, systematic=shift)["determined"][0]
        assert comb["statistical_half_width"] == pytest.approx(plain["half_width_95"], rel=1e-12)
        assert comb["half_width_95"] == pytest.approx(np.hypot(plain["half_width_95"], abs(c @ shift)), rel=1e-12)
        assert comb["value"] == pytest.approx(c @ np.array([0.5, 0.2]), rel=1e-12)
    assert summarise(*args, s2=1.0, dof=28, systematic=np.array([0.1, 0.2]))["determined"][0][
        "half_width_95"] > 1.5 * plain["half_width_95"]


def test_the_advice_weighs_the_profile_interval_against_the_discretisation_allowance():
    """An interval the data leave wide (the profile's) is not advised a finer mesh because the
    linearised half-width is below the allowance (an audit: R [0.07, 1.5], allowance +-0.03)."""
    from capfit.estimate.report import _advice

    summ = {"statistical_half_width": {"R": 0.01}, "discretisation": {"half_width_95": {"R": 0.03}}}
    assert "a finer mesh" in _advice("R", summ)
    summ["profile_interval"] = {"R": [0.07, 1.5]}
    advice = _advice("R", summ)
    assert "a finer mesh" not in advice and "add data that determine it" in advice


def test_a_centre_two_steps_from_central_differences_keeps_their_secant_update():
    """New central differences at the estimate are skipped where its centre is one step from them
    with a gain below resolution, or two steps with the last promising less than one residual
    variance; not after forward differences, nor three secant steps on."""
    near = GaussNewton._near_central
    assert near({"kind": "secant", "age": 1, "after": "central", "promised": 3.0, "gained": 0.4})
    assert not near({"kind": "secant", "age": 1, "after": "central", "promised": 3.0, "gained": 1.2})
    two = {"kind": "secant", "age": 2, "after": "secant", "from_central": True, "promised": 0.34, "gained": 0.16}
    assert near(two)
    assert not near({**two, "promised": 1.5})
    assert not near({**two, "from_central": False})
    assert not near({**two, "age": 3})
    assert not near({**two, "kind": "forward"})
