"""capfit.rsm.uncertainty: Beale-type and bootstrap regions, coverage, identifiability.

Synthetic least-squares problems linear in the parameters: simulated map
sim_i(theta) = a_i + G_i . theta at n photos, measured m = sim(theta_true) + noise,
SSR(theta) = |sim(theta) - m|^2.  For these the closed-form answers are the
ordinary least-squares ones: theta_hat = lstsq, covariance s^2 (G'G)^{-1}, and
the F-region with exact 95 % coverage.
"""
import json

import numpy as np
import pytest

from capfit.rsm import Optimizer
from capfit.rsm.report import identifiability, rsm_entries
from capfit.rsm.uncertainty import in_ellipsoid
from scipy import stats

P = {"R": (0.01, 1.5), "alpha": (0.01, 0.22)}
START = {"R": 0.3, "alpha": 0.05}
THETA = np.array([0.88, 0.09])
N_PHOTO = 30


def problem(seed, collinear=False):
    rng = np.random.default_rng(seed)
    G = np.column_stack([rng.normal(0, 1.0, N_PHOTO), rng.normal(0, 6.0, N_PHOTO)])
    if collinear:                                   # alpha's effect is a multiple of R's: not identifiable
        G[:, 1] = 6.0 * G[:, 0]
    a = 6.4 + rng.normal(0, 0.1, N_PHOTO)
    return a, G


def optimise(a, G, m, by_specimen=None, **kw):
    def f(p):
        s = a + G @ np.array([p["R"], p["alpha"]])
        d = s - m
        out = {"ssr": float(d @ d), "n": len(m)}
        if by_specimen is not None:                 # the simulated map, for the bootstrap
            out["sim"] = s.tolist()
        return out
    opt = Optimizer.create(P, START, measurement=by_specimen, **kw)
    while not opt.done:
        opt.tell([f(p) for p in opt.ask()])
    return opt


def test_beale_region_equals_the_linear_least_squares_region():
    a, G = problem(1)
    m = a + G @ THETA + np.random.default_rng(2).normal(0, 0.02, N_PHOTO)
    opt = optimise(a, G, m)
    reg = opt.confidence_region()["beale"]
    theta_hat, *_ = np.linalg.lstsq(G, m - a, rcond=None)
    s2 = np.sum((a + G @ theta_hat - m) ** 2) / (N_PHOTO - 2)
    cov = s2 * np.linalg.inv(G.T @ G)
    F = stats.f.ppf(0.95, 2, N_PHOTO - 2)
    assert np.allclose(reg["centre"], theta_hat, rtol=1e-6)
    assert np.allclose(reg["covariance"], cov, rtol=1e-4)
    assert np.allclose(reg["matrix"], G.T @ G / (2 * s2 * F), rtol=1e-4)
    assert np.allclose(reg["half_width"], np.sqrt(2 * F * np.diag(cov)), rtol=1e-4)


def test_map_surrogate_region_equals_the_linear_least_squares_region():
    a, G = problem(1)
    m = a + G @ THETA + np.random.default_rng(2).normal(0, 0.02, N_PHOTO)
    reg = optimise(a, G, m, by_specimen=m[None]).confidence_region(n_boot=10)["beale"]
    assert reg["method"].startswith("map surrogate")
    theta_hat, *_ = np.linalg.lstsq(G, m - a, rcond=None)
    s2 = np.sum((a + G @ theta_hat - m) ** 2) / (N_PHOTO - 2)
    F = stats.f.ppf(0.95, 2, N_PHOTO - 2)
    assert np.allclose(reg["centre"], theta_hat, rtol=1e-8)
    assert np.allclose(reg["covariance"], s2 * np.linalg.inv(G.T @ G), rtol=1e-6)
    assert np.allclose(reg["matrix"], G.T @ G / (2 * s2 * F), rtol=1e-6)


def nonlinear_map(x):
    return lambda t: 6.0 + 0.5 * (1 - np.exp(-t[0] * (1 + x))) + 3.0 * t[1] ** 2 * np.cos(3 * x) + 2.0 * t[1] * x


@pytest.mark.slow
def test_coverage_on_a_nonlinear_map():
    """Both regions on a map nonlinear in both parameters (200 problems, ~2.5 min alone on 1 core)."""
    rng = np.random.default_rng(0)
    n = 40
    sim = nonlinear_map(np.linspace(0, 1, n))
    hits_b = hits_boot = 0
    trials = 200
    for j in range(trials):
        by_spec = sim(THETA) + rng.normal(0, 0.01 * np.sqrt(3), (3, n))

        def f(p):
            s = sim(np.array([p["R"], p["alpha"]]))
            return {"ssr": float(np.sum((s - by_spec.mean(0)) ** 2)), "n": n, "sim": s.tolist()}

        opt = Optimizer.create(P, START, measurement=by_spec, maxdes=40)
        while not opt.done:
            opt.tell([f(p) for p in opt.ask()])
        reg = opt.confidence_region(n_boot=200, seed=j)
        hits_b += bool(in_ellipsoid(reg["beale"], THETA))
        hits_boot += bool(in_ellipsoid(reg["bootstrap"], THETA))
    print(f"nonlinear coverage: Beale {hits_b / trials:.3f}, bootstrap {hits_boot / trials:.3f}")
    assert 0.90 <= hits_b / trials <= 0.98
    assert 0.85 <= hits_boot / trials <= 0.99


def test_coverage_of_the_95_percent_region():
    a, G = problem(3)
    rng = np.random.default_rng(4)
    hits, trials = 0, 400
    for _ in range(trials):
        m = a + G @ THETA + rng.normal(0, 0.02, N_PHOTO)
        reg = optimise(a, G, m).confidence_region()
        assert reg["beale"]["identifiable"]
        hits += bool(in_ellipsoid(reg["beale"], THETA))
    print(f"coverage {hits / trials:.3f} over {trials} problems")
    assert 0.90 <= hits / trials <= 0.98, hits / trials


def test_bootstrap_matches_the_analytic_spread_and_is_seeded():
    a, G = problem(5)
    rng = np.random.default_rng(6)
    m = a + G @ THETA + rng.normal(0, 0.02, N_PHOTO)
    opt = optimise(a, G, m, by_specimen=m[None, :])         # one specimen: photo resampling only
    r1 = opt.confidence_region(n_boot=1000, seed=11)
    r2 = opt.confidence_region(n_boot=1000, seed=11)
    assert r1 == r2
    boot, beale = r1["bootstrap"], r1["beale"]
    ratio = np.sqrt(np.diag(boot["covariance"])) / np.sqrt(np.diag(beale["covariance"]))
    assert np.all((ratio > 0.75) & (ratio < 1.3)), ratio
    assert boot["correlation"][0][1] == pytest.approx(beale["correlation"][0][1], abs=0.15)
    assert np.all(np.array(boot["interval"])[0] < THETA) and np.all(np.array(boot["interval"])[1] > THETA)


def test_specimen_resampling_widens_the_region():
    a, G = problem(5)
    rng = np.random.default_rng(7)
    truth = a + G @ THETA
    # three specimens, each with its own offset pattern: between-specimen variation
    by_spec = truth + rng.normal(0, 0.02, (3, N_PHOTO)) + np.array([[-0.03], [0.0], [0.03]]) * G[:, :1].T
    opt = optimise(a, G, by_spec.mean(axis=0), by_specimen=by_spec)
    with_spec = opt.confidence_region(n_boot=500, seed=1)["bootstrap"]
    photos_only = opt.confidence_region(n_boot=500, seed=1, measurement=by_spec.mean(axis=0)[None])["bootstrap"]
    assert with_spec["covariance"][0][0] > photos_only["covariance"][0][0]


def test_non_identifiable_direction_is_warned():
    a, G = problem(8, collinear=True)
    m = a + G @ THETA + np.random.default_rng(9).normal(0, 0.02, N_PHOTO)
    reg = optimise(a, G, m).confidence_region()
    assert reg["beale"]["identifiable"] is False
    assert any(w.startswith("not identifiable") for w in reg["warnings"])


def test_calibration_entries_report_the_least_squares_region():
    a, G = problem(1)
    m = a + G @ THETA + np.random.default_rng(2).normal(0, 0.02, N_PHOTO)
    opt = optimise(a, G, m, by_specimen=m[None])
    beale = opt.confidence_region(n_boot=10)["beale"]
    params = rsm_entries(opt, n_boot=10)["parameters"]
    for i, name in enumerate(("R", "alpha")):
        centre, half = beale["centre"][i], beale["half_width"][i]
        assert params[name]["identifiable"] is True
        assert params[name]["interval_95"] == params[name]["map_region_95"]
        assert params[name]["map_region_95"] == pytest.approx([centre - half, centre + half])
        assert params[name]["value"] == opt.best()["point"][name]


def test_calibration_entries_name_the_flat_direction():
    a, G = problem(8, collinear=True)
    m = a + G @ THETA + np.random.default_rng(9).normal(0, 0.02, N_PHOTO)
    params = rsm_entries(optimise(a, G, m, by_specimen=m[None]), n_boot=10)["parameters"]
    for name in ("R", "alpha"):
        assert params[name]["identifiable"] is False and params[name]["value"] is None
        assert "direction that moves it" in params[name]["reason"]
        assert params[name]["advice"].startswith(f"fix {name}")


def test_an_interval_wider_than_half_the_bounds_is_unidentifiable():
    out = identifiability({"identifiable": True, "half_width": [0.3, 0.2]}, ["a", "b"], {"a": 0, "b": 0},
                          {"a": 1, "b": 1})
    assert "more than half the bound range" in out["a"] and out["b"] is None


def test_optimum_on_a_bound_is_warned():
    a, G = problem(10)
    m = a + G @ np.array([1.7, 0.09])                       # truth beyond the R bound
    opt = optimise(a, G, m)
    assert opt.best()["point"]["R"] == 1.5
    assert any("R = 1.5 is on its bound" in w for w in opt.confidence_region()["warnings"])


def test_no_second_order_model():
    opt = Optimizer.create(P, START)
    opt.tell([{"ssr": 1.0, "n": 30}] * len(opt.ask()))
    reg = opt.confidence_region()
    assert reg["beale"] is None and any("no second-order model" in w for w in reg["warnings"])


def test_bootstrap_for_the_correlation_objective():
    a, G = problem(12)
    G = 0.05 * G                                   # map spread comparable with the noise: r ~ 0.99, not 1
    rng = np.random.default_rng(13)
    by_spec = a + G @ THETA + rng.normal(0, 0.02, (3, N_PHOTO))
    m = by_spec.mean(axis=0)

    def f(p):
        s = a + G @ np.array([p["R"], p["alpha"]])
        return {"r": float(np.corrcoef(s, m)[0, 1]), "rmse": float(np.sqrt(np.mean((s - m) ** 2))),
                "sim": s.tolist()}

    opt = Optimizer.create(P, START, measurement=by_spec, objective="r", constraint={"rmse": 0.5}, maxdes=40)
    while not opt.done:
        opt.tell([f(p) for p in opt.ask()])
    reg = opt.confidence_region(n_boot=300, seed=2)
    assert reg["beale"] is None and reg["bootstrap"] is not None
    lo, hi = np.array(reg["bootstrap"]["interval"])
    best = np.array(list(opt.best()["point"].values()))
    assert np.all(lo <= best) and np.all(best <= hi)
    assert np.all(np.linalg.eigvalsh(np.array(reg["bootstrap"]["covariance"])) > 0)


def test_degenerate_bootstrap_has_no_ellipsoid():
    # maps linear in the coded parameters with the truth far outside the region: every resampled
    # least-squares optimum sits on the same corner of the cube
    from capfit.rsm.design import Region, ccd
    from capfit.rsm.uncertainty import bootstrap_region
    rng = np.random.default_rng(16)
    x = ccd(2, "face")
    G = rng.normal(0, 0.1, (N_PHOTO, 2))
    sims = 6.4 + x @ G.T                                      # (E, P)
    meas = 6.4 + G @ np.array([5.0, -5.0]) + rng.normal(0, 0.001, (3, N_PHOTO))
    boot = bootstrap_region(x, sims, meas, "ssr", None, Region(np.zeros(2), np.ones(2)), n_boot=50)
    assert boot["on_region_face"] == 1.0 and boot["degenerate"] and boot["matrix"] is None
    assert not in_ellipsoid(boot, boot["estimate"])


def test_best_point_outside_the_last_fit_is_warned():
    a, G = problem(1)
    m = a + G @ THETA + np.random.default_rng(2).normal(0, 0.02, N_PHOTO)
    opt = optimise(a, G, m)
    assert not any("outside the last second-order region" in w for w in opt.confidence_region()["warnings"])
    # as if a later first-order design had found a better point outside the fitted region
    state = json.loads(json.dumps(opt.state))
    state["evaluations"].append({"key": "R=1.4,alpha=0.2", "point": [1.4, 0.2], "status": "ok", "reason": "",
                                 "values": {"ssr": 0.0, "n": N_PHOTO}, "round": 99})
    reg = Optimizer(state).confidence_region()
    assert any("outside the last second-order region" in w for w in reg["warnings"])
