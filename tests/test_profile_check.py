"""FE runs at the ends of the profile intervals (capfit.estimate.profile_check): the root finding
along an end's line, and on an analytic map whose valley bends, intervals that reach the exact
profile's ends where the expansion at the estimate does not."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import optimize

from capfit.estimate import GaussNewton
from capfit.estimate.inference import summarise
from capfit.estimate.profile_check import GROWTH, TOL, next_run, ray_end

T = np.linspace(0.0, 1.0, 40)
BOUNDS = {"a": (0.1, 3.0), "b": (-1.0, 1.0)}


def test_an_end_at_or_past_the_threshold_is_confirmed_and_never_moved_in():
    assert ray_end([(1.0, 1.0 - 0.5 * TOL)]) == (1.0, "confirmed", -1)
    assert ray_end([(1.0, 7.0)])[1] == "confirmed"          # the model's end was too far out: kept
    assert next_run([(1.0, 7.0)], reach=5.0) is None


def test_an_end_short_of_the_threshold_goes_out_by_the_secant_and_is_then_bracketed():
    # rho linear in s (a quadratic rise): the secant from the estimate is exact
    s, status, anchor = ray_end([(1.0, 0.5)])
    assert (s, status, anchor) == (2.0, "extrapolated", 0)
    assert next_run([(1.0, 0.5)], reach=5.0) == (2.0, 0)
    assert next_run([(1.0, 0.1)], reach=5.0) == (GROWTH, 0)     # at most GROWTH times as far
    assert next_run([(1.0, 0.1)], reach=1.5) == (1.5, 0)        # inside the bounds
    assert next_run([(1.5, 0.1)], reach=1.5) is None            # the last run is at the bound
    s, status, anchor = ray_end([(1.0, 0.5), (2.2, 1.1)])
    assert status == "bracketed" and anchor == 0 and s == pytest.approx(1.0 + 0.5 * 1.2 / 0.6)
    # far past the threshold: the outer end, and one more run halves the bracket
    s, status, anchor = ray_end([(1.0, 0.7), (1.4, 9.0)])
    assert (s, status, anchor) == (1.4, "bracketed wide", 0)
    assert next_run([(1.0, 0.7), (1.4, 9.0)], reach=5.0) == (pytest.approx(1.2), 0)
    assert ray_end([(1.0, 0.7), (1.2, 0.8), (1.4, 9.0)])[:3] == (1.4, "bracketed wide", 1)
    # the farther of the two secants where both runs are inside
    s, status, _ = ray_end([(1.0, 0.2), (2.0, 0.8)])
    assert status == "extrapolated" and s == pytest.approx(max(2.0 / 0.8, 2.0 + 0.2 / 0.6))
    assert ray_end([(1.0, 0.0)])[:2] == (GROWTH, "extrapolated")      # no further than the next run would go
    # a run at the parameter's own bound, still inside: the interval reaches the bound
    assert ray_end([(1.0, 0.5), (1.8, 0.6)], reach=1.8)[:2] == (1.8, "at the bound")


def bent(p, C=1.0, W=0.01):
    """The map sees b + C a^2 well and a only weakly: along a the valley bends (b = s - C a^2)."""
    return 6.0 + 0.3 * (p["b"] + C * p["a"] ** 2) * T + W * p["a"] * T ** 2


def search(meas, checks):
    opt = GaussNewton.create(BOUNDS, {"a": 0.5, "b": 0.0}, meas, scale=False, profile_checks=checks)
    while not opt.done:
        opt.tell([{"sim": bent(p).tolist()} for p in opt.ask()])
    return opt


def exact_upper_end(opt, threshold):
    """a's exact profile-likelihood upper end (the map's noise scale of the estimate, b minimised)."""
    x = np.array(opt.state["centre"]["point"])
    sd = opt._map_sd(opt._ev(x.tolist())["values"])[1]

    def merit(a, b):
        r = opt.observable.residual(bent({"a": a, "b": b})) / sd
        return float(r @ r)

    s_ref = merit(*x)

    def rise(a):
        return optimize.minimize_scalar(lambda b: merit(a, b), bounds=BOUNDS["b"], method="bounded",
                                        options={"xatol": 1e-10}).fun - s_ref - threshold
    return optimize.brentq(rise, x[0] + 1e-3, BOUNDS["a"][1])


def test_checked_ends_reach_the_exact_profile_where_the_valley_bends():
    """The expansion at the estimate follows the valley's tangent, so a's profile rises too soon: its
    interval ends 0.18 short of the exact profile's.  The FE runs at the end find it lower, go out
    along the valley (the others moved to their optimum about each run) and bracket the exact end;
    the interval reaches it, wide by less than a tenth of its half-width, and never narrower than the
    expansion's."""
    meas = bent({"a": 1.3, "b": -0.1})[None, :] + 0.03 + np.random.default_rng(5).normal(0, 0.01, (3, T.size))
    plain, checked = search(meas, 0), search(meas, 3)
    assert plain.state["centre"]["point"] == checked.state["centre"]["point"]
    s0, s1 = plain.summary(), checked.summary()
    exact = exact_upper_end(checked, s1["t_quantile"] ** 2)
    half = exact - s1["estimate"]["a"]
    print(f"a's upper end: exact profile {exact:.4f}, expansion {s0['interval']['a'][1]:.4f}, "
          f"checked {s1['interval']['a'][1]:.4f}; b's interval: expansion {s0['interval']['b']}, "
          f"checked {s1['interval']['b']}")
    assert s0["interval"]["a"][1] < exact - 0.1 * half          # the expansion alone misses it
    assert exact <= s1["interval"]["a"][1] <= exact + 0.1 * half
    for n in BOUNDS:
        assert s1["interval"][n][0] <= s0["interval"][n][0] and s1["interval"][n][1] >= s0["interval"][n][1]
    ray = [c for c in s1["profile"]["checks"] if c["param"] == 0 and c["side"] == 1]
    assert ray and ray[0]["runs"] >= 2 and ray[0]["status"].startswith("bracketed")
    log = "\n".join(checked.state["log"])
    assert "at the ends of the profile intervals (round 1 of 3)" in log, log
    assert checked.n_evaluations == plain.n_evaluations + sum(c["runs"] for c in s1["profile"]["checks"])


def test_a_combination_reaches_every_point_the_checks_found_inside_the_region():
    """A point of the confidence region on the FE's word sets a lower bound on a combination's half-width."""
    J = np.array([[1.0, 2.0], [1.0, 2.1], [0.9, 2.0], [1.1, 1.9]] * 5)
    r = np.zeros(J.shape[0])
    x = np.array([0.5, 0.5])
    far = [0.9, 0.8]

    def profile(threshold, half):
        return {"interval": [(0.0, 1.0), (0.0, 1.0)], "at_bound": [(False, False)] * 2, "ends": [(None, None)] * 2,
                "lower": None, "material_point_runs": 0, "reference": 0.0, "curvature": False, "region": [far]}

    out = summarise(x, r, J, ["a", "b"], [(0.0, 1.0)] * 2, s2=1.0, dof=18, profile=profile)
    best = out["determined"][0]
    c = np.array([best["coefficients"][n] for n in "ab"])
    assert best["linearised_half_width"] < abs(c @ (np.array(far) - x))
    assert best["statistical_half_width"] == pytest.approx(abs(c @ (np.array(far) - x)))


def test_the_checks_have_their_own_runs_beside_a_default_budget_the_search_used_up(monkeypatch):
    """A search that used the whole default budget still has its ends checked: the default gives the
    checks 2k runs per round on top; a budget given explicitly is the whole, and the log says the
    checks did not fit."""
    from capfit.estimate import gauss_newton

    meas = bent({"a": 1.3, "b": -0.1})[None, :] + 0.03 + np.random.default_rng(5).normal(0, 0.01, (3, T.size))
    plain = search(meas, 0)
    monkeypatch.setattr(gauss_newton, "default_max_evaluations", lambda k: plain.n_evaluations)
    checked = search(meas, 3)
    assert checked.state["check_allowance"] == 2 * 2 * 3
    assert plain.n_evaluations < checked.n_evaluations <= plain.n_evaluations + 12
    assert "at the ends of the profile intervals (round 1 of 3)" in "\n".join(checked.state["log"])
    given = GaussNewton.create(BOUNDS, {"a": 0.5, "b": 0.0}, meas, scale=False, profile_checks=3,
                               max_evaluations=plain.n_evaluations)
    while not given.done:
        given.tell([{"sim": bent(p).tolist()} for p in given.ask()])
    assert given.state["check_allowance"] == 0 and given.n_evaluations == plain.n_evaluations
    assert any(line.endswith("the intervals rest on the FE model at the estimate") and "no profile check" in line
               for line in given.state["log"]), given.state["log"]


def test_two_ends_at_one_point_of_a_valley_share_their_run():
    """a and b in a valley (the map sees b + a / 2 well): a's upper end and b's lower end are one point,
    so the first round runs it once for both; the ends and their verdicts are those of a run per end
    (measured on the code before: 2 runs, the same intervals)."""
    def valley(p):
        return 6.0 + 0.3 * (p["b"] + 0.5 * p["a"]) * T + 0.01 * p["a"] ** 2 * T ** 2

    meas = valley({"a": 1.5, "b": -0.1})[None, :] + 0.03 + np.random.default_rng(5).normal(0, 0.01, (3, T.size))
    runs = {}
    for checks in (0, 3):
        opt = GaussNewton.create(BOUNDS, {"a": 0.5, "b": 0.0}, meas, scale=False, profile_checks=checks)
        while not opt.done:
            opt.tell([{"sim": valley(p).tolist()} for p in opt.ask()])
        runs[checks] = opt
    plain, checked = runs[0].summary(), runs[3].summary()
    rays = {(c["param"], c["side"]): c for c in checked["profile"]["checks"]}
    assert rays[(0, 1)]["status"] == rays[(1, -1)]["status"] == "confirmed"
    first = {(ray["param"], ray["side"]): ray["runs"][0][1] for ray in runs[3].state["centre"]["checks"]["rays"]}
    assert first[(0, 1)] == first[(1, -1)]
    assert runs[3].n_evaluations == runs[0].n_evaluations + 1
    assert checked["interval"] == plain["interval"]
