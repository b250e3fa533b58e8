"""Lab tests as observables: the sheet's checks, the simulated paths, and the fit with a map."""
from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from capfit.estimate import GaussNewton
from capfit.labtests import LabTest, LabTestError, read_lab_tests, simulate, synthesise
from solver.card import load_material

CARD = "config/ring-material.yaml"
HEADER = "test,preload_MPa,pressure_MPa,strain,quantity,value,sigma"
GOOD = "constant_p_shear,300,40,0.01,q_MPa,180.0,3.0"


@pytest.mark.parametrize("text, words", [
    ("", ["empty lab-test sheet"]),
    (HEADER + "\n", ["header but no rows"]),
    ("test,preload_MPa,pressure_MPa,strain,quantity,value\n" + GOOD[:-4], ["line 1", "missing column", "sigma"]),
    (HEADER.replace("preload_MPa", "preload_kPa") + "\n" + GOOD, ["line 1", "preload_MPa", "preload_kPa"]),
    (HEADER + "\n" + GOOD.replace("constant_p_shear", "oedometer"), ["line 2", "column test", "oedometer"]),
    (HEADER + "\n" + GOOD.replace("q_MPa", "q_kPa"), ["line 2", "column quantity", "q_kPa"]),
    (HEADER + "\n" + GOOD.replace("180.0", "abc"), ["line 2", "column value", "not a number"]),
    (HEADER + "\n" + GOOD.replace("180.0", "nan"), ["line 2", "column value"]),
    (HEADER + "\n" + GOOD.replace(",3.0", ",-3.0"), ["line 2", "column sigma", "outside"]),
    (HEADER + "\n" + GOOD.replace(",3.0", ",0"), ["line 2", "column sigma"]),
    (HEADER + "\n" + GOOD.replace("300,40", "300,300"), ["line 2", "pressure_MPa", "below preload_MPa"]),
    (HEADER + "\n" + GOOD.replace("0.01", "0.5"), ["line 2", "column strain", "outside"]),
    (HEADER + "\n" + GOOD.replace("180.0", ""), ["line 2", "column value"]),
    (HEADER + "\n# a comment\n" + GOOD + ",extra", ["line 3", "cells"]),
])
def test_bad_sheets_name_file_line_and_column(tmp_path, text, words):
    path = tmp_path / "tests.csv"
    path.write_text(text)
    with pytest.raises(LabTestError) as exc:
        read_lab_tests(path)
    msg = str(exc.value)
    assert str(path) in msg and all(w in msg for w in words), msg


def test_cli_reports_a_bad_sheet_without_traceback(tmp_path):
    path = tmp_path / "tests.csv"
    path.write_text(HEADER + "\n" + GOOD.replace(",3.0", ",-1"))
    proc = subprocess.run([sys.executable, "-m", "capfit", "labtests", "simulate", str(path), "--material", CARD],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "line 2, column sigma" in proc.stderr


def test_shear_on_the_failure_line_is_the_closed_form():
    """Below the transition zone, constant-p shear ends on the shear line q = d + p tan(beta)."""
    card = load_material(CARD)
    p = 20.0
    t = LabTest("constant_p_shear", 300.0, p, 0.02, "q_MPa", math.nan, 1.0, 2)
    q = simulate(card, [t])[0]
    # the ring card's d and beta do not depend on density (else: at the compact's density)
    lo, hi = card.fill_density, card.theoretical_density
    d, beta = card.parameter("d", lo), card.parameter("beta", lo)
    assert (d, beta) == (card.parameter("d", hi), card.parameter("beta", hi))
    assert q == pytest.approx(d + p * math.tan(math.radians(beta)), rel=1e-6)


def test_transition_zone_separates_R_from_alpha():
    """In the transition zone q moves with alpha about 7 times as much as with R (the map: 5)."""
    card = load_material(CARD)
    t = [LabTest("constant_p_shear", 300.0, 40.0, 0.01, "q_MPa", math.nan, 1.0, 2)]
    q0 = simulate(card.with_values(R=0.88, alpha=0.09), t)[0]
    dR = (simulate(card.with_values(R=0.92, alpha=0.09), t)[0] - q0) / 0.04
    da = (simulate(card.with_values(R=0.88, alpha=0.10), t)[0] - q0) / 0.01
    print(f"q {q0:.2f} MPa, dq/dR {dR:.1f}, dq/dalpha {da:.1f}, ratio {da / dR:.2f}")
    assert 6.5 < da / dR < 8.0


def test_synthesise_is_seeded():
    card = load_material(CARD).with_values(R=0.7, alpha=0.06)
    plan = [LabTest("triaxial", 300.0, 40.0, 0.02, "q_MPa", math.nan, 2.0, 2),
            LabTest("constant_p_shear", 300.0, 70.0, 0.01, "q_MPa", math.nan, 2.0, 3)]
    a, b = synthesise(card, plan, seed=4), synthesise(card, plan, seed=4)
    assert [t.value for t in a] == [t.value for t in b]
    assert [t.value for t in a] != [t.value for t in synthesise(card, plan, seed=5)]
    sim = simulate(card, plan)
    assert all(abs(t.value - s) < 5 * t.sigma for t, s in zip(a, sim))


# ---- the fit: a map that confounds two parameters, lab values that separate them ---------------
T = np.linspace(0.0, 1.0, 30)
BOUNDS = {"a": (-1.0, 3.0), "b": (-1.0, 3.0)}


def map_model(p):
    # the map sees a + 5 b (and a trace of curvature in b)
    return 6.0 + 0.1 * (p["a"] + 5.0 * p["b"]) * T + 0.002 * p["b"] * T ** 2


def lab_model(p):
    return np.array([10.0 * p["a"] + 70.0 * p["b"], 95.0 * p["b"]])


def fit(map_meas, lab_value, sigma):
    opt = GaussNewton.create(BOUNDS, {"a": 0.5, "b": 0.5}, map_meas, scale=False,
                             lab={"value": lab_value, "sigma": sigma, "label": ["t1", "t2"]})
    while not opt.done:
        opt.tell([{"sim": map_model(p).tolist(), "lab": lab_model(p).tolist()} for p in opt.ask()])
    return opt


def test_lab_tests_make_confounded_parameters_identifiable_with_nominal_coverage():
    truth = {"a": 0.8, "b": 0.4}
    sigma = np.array([1.0, 1.0])
    n, hits, widths = 200, np.zeros(2), []
    for seed in range(n):
        rng = np.random.default_rng(seed)
        meas = map_model(truth)[None, :] + 0.02 + rng.normal(0, 0.01, (3, T.size))
        lab = lab_model(truth) + rng.normal(0, sigma)
        summ = fit(meas, lab, sigma).summary()
        for i, name in enumerate("ab"):
            lo, hi = summ["interval"][name]
            assert lo <= summ["estimate"][name] <= hi
            hits[i] += lo <= truth[name] <= hi
        widths.append(summ["interval"]["a"][1] - summ["interval"]["a"][0])
    cov = hits / n
    print(f"coverage a {cov[0]:.3f}, b {cov[1]:.3f}; median width of a {np.median(widths):.3f}")
    assert np.all((cov >= 0.905) & (cov <= 0.985)), cov
    # without the lab values the map alone leaves a + 5 b only: a is not determined
    rng = np.random.default_rng(0)
    meas = map_model(truth)[None, :] + 0.02 + rng.normal(0, 0.01, (3, T.size))
    opt = GaussNewton.create(BOUNDS, {"a": 0.5, "b": 0.5}, meas, scale=False)
    while not opt.done:
        opt.tell([{"sim": map_model(p).tolist()} for p in opt.ask()])
    alone = opt.summary()
    assert alone["interval"]["a"][1] - alone["interval"]["a"][0] > 5 * np.median(widths)


def test_lab_results_are_checked():
    meas = map_model({"a": 0.8, "b": 0.4})[None, :] + np.zeros((3, 1))
    opt = GaussNewton.create(BOUNDS, {"a": 0.5, "b": 0.5}, meas, scale=False,
                             lab={"value": [1.0, 2.0], "sigma": [1.0, 1.0]})
    with pytest.raises(ValueError, match="'lab' must be 2 finite"):
        opt.tell([{"sim": map_model(p).tolist()} for p in opt.ask()])
    with pytest.raises(ValueError, match="sigma"):
        GaussNewton.create(BOUNDS, {"a": 0.5, "b": 0.5}, meas, lab={"value": [1.0], "sigma": [0.0]})


def test_design_predicts_the_reported_intervals_and_ranks_candidates():
    """The design table's 'configured data' row is the fit's own interval; dropping the lab block
    widens it; every added test narrows or keeps it (information adds)."""
    from capfit.estimate.design import design_table

    bounds = {"R": (0.3, 1.5), "alpha": (0.02, 0.2)}
    card = load_material(CARD)

    def map_r(p):   # a map that sees R + 5 alpha only, as the FE maps do
        return 6.0 + 0.1 * (p["R"] + 5.0 * p["alpha"]) * T + 0.002 * p["alpha"] * T ** 2

    truth = {"R": 0.88, "alpha": 0.09}
    tests = synthesise(card.with_values(**truth), [LabTest("constant_p_shear", 300.0, 40.0, 0.01, "q_MPa",
                                                           math.nan, 3.0, 2)], seed=1)
    rng = np.random.default_rng(2)
    meas = map_r(truth)[None, :] + rng.normal(0, 0.01, (3, T.size))
    opt = GaussNewton.create(bounds, {"R": 0.8, "alpha": 0.1}, meas, scale=False,
                             lab={"value": [t.value for t in tests], "sigma": [3.0]})
    while not opt.done:
        opt.tell([{"sim": map_r(p).tolist(), "lab": simulate(card.with_values(**p), tests).tolist()}
                  for p in opt.ask()])
    summ = opt.summary(precision={"R": 0.05, "alpha": 0.01})
    out = design_table(opt, lambda v: card.with_values(**v), precision={"R": 0.05, "alpha": 0.01})
    rows = {r["data"]: r for r in out["rows"]}
    conf = rows["configured data"]["half_width"]
    for n in ("R", "alpha"):
        half = summ["interval"][n][1] - summ["estimate"][n]
        assert conf[n] == pytest.approx(half, rel=1e-9)
        assert rows["without the lab block"]["half_width"][n] > conf[n]
        for label, r in rows.items():
            if label.startswith("+"):
                assert r["half_width"][n] <= conf[n] * (1 + 1e-9)
    assert rows["configured data"]["meets"] == all(summ["identifiable"].values())
