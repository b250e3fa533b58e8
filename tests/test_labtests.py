"""Lab tests as observables: the sheet's checks, the simulated paths, and the fit with a map."""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from capfit.estimate import GaussNewton
from capfit.labtests import LabTest, LabTestError, read_lab_tests, simulate, simulate_details, synthesise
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


DIE = "closed_die,,300,,radial_stress_MPa,210.0,4.0"
BRAZ = "brazilian,300,,,strength_MPa,37.0,1.5"


@pytest.mark.parametrize("row, words", [
    ("oedometer,,300,,radial_stress_MPa,210,4", ["line 2", "column test", "oedometer", "closed_die"]),
    (DIE.replace("radial_stress_MPa", "axial_stress_MPa"), ["line 2", "column quantity", "axial_stress_MPa",
                                                            "radial_stress_MPa, density_g_cm3"]),
    (DIE.replace("radial_stress_MPa", "q_MPa"), ["line 2", "column quantity", "not a quantity of a closed_die",
                                                 "measured by constant_p_shear, triaxial"]),
    (BRAZ.replace("strength_MPa", "density_g_cm3"), ["line 2", "column quantity", "brazilian",
                                                     "measured by closed_die"]),
    (DIE.replace(",4.0", ",nan"), ["line 2", "column sigma"]),
    (DIE.replace(",4.0", ",inf"), ["line 2", "column sigma"]),
    (DIE.replace(",4.0", ",-4"), ["line 2", "column sigma", "outside"]),
    (DIE.replace(",4.0", ",0"), ["line 2", "column sigma", "outside (0"]),
    (DIE.replace("210.0", "inf"), ["line 2", "column value"]),
    (DIE.replace(",,300,,", ",,0,,"), ["line 2", "column pressure_MPa", "outside (0, 2000]"]),
    (DIE.replace(",,300,,", ",,-50,,"), ["line 2", "column pressure_MPa", "outside (0, 2000]"]),
    (DIE.replace(",,300,,", ",,2500,,"), ["line 2", "column pressure_MPa", "2000 MPa"]),
    (DIE.replace(",,300,,", ",,,,"), ["line 2", "column pressure_MPa", "not a number"]),
    (DIE.replace(",,300,,", ",100,300,,"), ["line 2", "column preload_MPa", "does not use preload_MPa"]),
    (DIE.replace(",,300,,", ",,300,0.01,"), ["line 2", "column strain", "does not use strain"]),
    (BRAZ.replace("300,,,", "300,,0.02,"), ["line 2", "column strain", "brazilian test does not use strain"]),
    # the compact made both ways at once, or neither way
    (BRAZ.replace("300,,,", "300,40,,"), ["line 2", "give exactly one (got preload_MPa and pressure_MPa)"]),
    (BRAZ.replace("300,,,", ",,,"), ["line 2", "column preload_MPa", "got neither"]),
    (BRAZ.replace("300,,,", "3000,,,"), ["line 2", "column preload_MPa", "2000 MPa"]),
    ("uniaxial,0,,,strength_MPa,60,2", ["line 2", "column preload_MPa", "got neither"]),
    ("uniaxial,,-5,,strength_MPa,60,2", ["line 2", "column pressure_MPa", "outside (0, 2000]"]),
    ("closed_die,,300,,density_g_cm3,6050,20", ["line 2", "column value", "kg/m3"]),
    ("closed_die,,300,,radial_stress_MPa,210000,4000", ["line 2", "column value", "kPa"]),
    ("closed_die,,300,abc,radial_stress_MPa,210,4", ["line 2", "column strain", "not a number"]),
    # a tablet's diametral strength in kPa (2.8 MPa typed as 2800) on a compact pressed at 150 MPa
    ("brazilian,150,,,strength_MPa,2800,100", ["line 2", "column value", "made at, 150 MPa", "kPa"]),
])
def test_bad_rows_of_the_new_kinds_name_file_line_and_column(tmp_path, row, words):
    path = tmp_path / "die.csv"
    path.write_text(HEADER + "\n" + row + "\n")
    with pytest.raises(LabTestError) as exc:
        read_lab_tests(path)
    msg = str(exc.value)
    assert msg.startswith(str(path)) and all(w in msg for w in words), msg


def test_unused_columns_may_be_empty_or_zero_and_old_sheets_stay_valid(tmp_path):
    path = tmp_path / "ok.csv"
    path.write_text(HEADER + "\nclosed_die,0,300,0,radial_stress_MPa,210,4\nbrazilian,300,0,,strength_MPa,37,1.5\n")
    die, braz = read_lab_tests(path)
    assert die.pressure == 300.0 and math.isnan(die.preload) and math.isnan(die.strain)
    assert braz.preload == 300.0 and math.isnan(braz.pressure) and math.isnan(braz.strain)
    assert die.source == str(path) and die.where == f"{path}, line 2"
    for sheet in ("data/ring/lab_tests.csv", "data/ring/lab_tests_plan.csv"):
        assert all(t.kind == "constant_p_shear" for t in read_lab_tests(sheet, require_values=False))
    for sheet in ("tests/data/lab_tests/die_and_strength_plan.csv", "tests/data/lab_tests/uniaxial_beta60_plan.csv"):
        assert read_lab_tests(sheet, require_values=False)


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


def test_each_blocks_share_of_the_information_and_a_lab_block_that_carries_none():
    """calibration.yaml's `information`: per determined combination, the share each block gives
    (summing to 1); lab values that do not move with the parameters are a warning, informative
    ones are not."""
    from capfit.estimate.report import calibration_entries

    truth = {"a": 0.8, "b": 0.4}
    rng = np.random.default_rng(1)
    meas = map_model(truth)[None, :] + 0.02 + rng.normal(0, 0.01, (3, T.size))
    lab = lab_model(truth) + rng.normal(0, 1.0, 2)
    informative = calibration_entries(fit(meas, lab, [1.0, 1.0]))
    for entry in informative["information"]:
        assert sum(entry["information_share"].values()) == pytest.approx(1.0)
    assert max(e["information_share"]["lab"] for e in informative["information"]) > 0.5
    assert not any("carry almost no information" in w for w in informative["warnings"])

    flat = GaussNewton.create(BOUNDS, {"a": 0.5, "b": 0.5}, meas, scale=False,
                              lab={"value": [5.0, 5.0], "sigma": [1.0, 1.0], "label": ["t1", "t2"]})
    while not flat.done:
        flat.tell([{"sim": map_model(p).tolist(), "lab": [5.0, 5.0]} for p in flat.ask()])
    entries = calibration_entries(flat)
    assert all(e["information_share"]["lab"] < 1e-12 for e in entries["information"])
    assert any("material tests (calibration.lab_tests) carry almost no information" in w for w in entries["warnings"])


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
        # the design predicts the linearised interval (the reported one is the profile's)
        half = summ["linearised_interval"][n][1] - summ["estimate"][n]
        assert conf[n] == pytest.approx(half, rel=1e-9)
        assert rows["without the lab block"]["half_width"][n] > conf[n]
        for label, r in rows.items():
            if label.startswith("+"):
                assert r["half_width"][n] <= conf[n] * (1 + 1e-9)
    assert rows["configured data"]["meets"] == all(summ["identifiable"].values())


# ---- the new kinds: closed die, uniaxial and Brazilian strength ---------------------------------
NAN = math.nan


def die(p, quantity="radial_stress_MPa", sigma=1.0):
    return LabTest("closed_die", NAN, p, NAN, quantity, NAN, sigma, 2)


def strength(kind, preload, sigma=1.0):
    return LabTest(kind, preload, NAN, NAN, "strength_MPa", NAN, sigma, 2)


def c_K(K):
    """t / q at the Brazilian centre, (r/q)^3 = -35 / (13 sqrt 13)."""
    return 0.5 * (1 + 1 / K + (1 - 1 / K) * 35 / (13 * math.sqrt(13)))


def test_elastic_closed_die_gives_the_elastic_stress_ratio():
    """Below the initial cap (pb = 3.6 MPa at ev_pl0) the die step is elastic: sigma_r / sigma_z =
    nu / (1 - nu) exactly (rate-form elasticity with E(rho): the ratio does not depend on E); the
    unloading returns the stress to zero."""
    from solver.driver import run_path

    for nu in (0.29, 0.38):
        card = load_material(CARD).with_values(nu=nu)
        assert (run_path(card, [{"steps": 4, "stress": {"zz": -1.0}}]).surface == "elastic").all()
        radial, rho, residual = simulate(card, [die(1.0, q) for q in ("radial_stress_MPa", "density_g_cm3",
                                                                     "residual_radial_stress_MPa")])
        print(f"elastic die, nu {nu:g}: sigma_r/sigma_z {radial:.15g}, relative error {radial / (nu / (1 - nu)) - 1:.1e}")
        assert radial == pytest.approx(nu / (1 - nu), rel=1e-12)
        assert abs(residual) < 1e-12 and card.fill_density < rho < card.fill_density * 1.001


def test_closed_die_unloading_is_elastic_for_the_ring_card():
    """Unloading in the die with the lateral strain held: elastic, so the residual radial stress is
    the radial stress less nu/(1 - nu) times the axial stress (to the driver's tolerance)."""
    card = load_material(CARD)
    for p in (100.0, 600.0):
        radial, residual = simulate(card, [die(p), die(p, "residual_radial_stress_MPa")])
        print(f"die {p:g} MPa: residual {residual:.10g}, radial - nu/(1-nu) p {radial - 0.29 / 0.71 * p:.10g}")
        assert residual == pytest.approx(radial - 0.29 / 0.71 * p, rel=1e-8)
        assert 0 < residual < radial < p


def test_closed_die_density_and_radial_stress_rise_monotonically_with_pressure():
    card = load_material(CARD)
    pressures = [2.0, 5.0, 10.0, 30.0, 100.0, 200.0, 400.0, 700.0, 1000.0]
    rho = simulate(card, [die(p, "density_g_cm3") for p in pressures])
    radial = simulate(card, [die(p) for p in pressures])
    assert np.all(np.diff(rho) > 0) and np.all(np.diff(radial) > 0)
    assert card.fill_density < rho[0] and rho[-1] < card.theoretical_density
    # under load the density includes the elastic strain, which the rate-form elasticity of the soft
    # early compact makes large: at 1500 MPa the ring card is above theoretical density (the card's law)
    assert simulate(card, [die(1500.0, "density_g_cm3")])[0] > card.theoretical_density


def test_closed_die_extrapolation_has_converged(monkeypatch):
    """The die values are the Richardson extrapolation of N and 2N increments: doubling N moves them
    by less than 2e-5 (relative), 5 times less than the plain 2N run's own error."""
    import capfit.labtests as lt

    card = load_material(CARD)
    plan = [die(600.0, q) for q in ("radial_stress_MPa", "density_g_cm3", "residual_radial_stress_MPa")]
    base = simulate(card, plan)
    monkeypatch.setattr(lt, "DIE_STEPS", tuple(2 * n for n in lt.DIE_STEPS))
    finer = simulate(card, plan)
    plain = [lt._closed_die_run(card, 600.0, 2 * lt.DIE_STEPS[0], 2 * lt.DIE_STEPS[1])[0][q] for q in
             ("radial_stress_MPa", "density_g_cm3")]
    print(f"die 600 MPa: doubling N moves the values by {np.abs(finer / base - 1)}; the plain 2N run is off by "
          f"{np.abs(np.array(plain) / finer[:2] - 1)}")
    assert np.all(np.abs(finer / base - 1) < 2e-5)
    assert np.all(np.abs(np.array(plain) / finer[:2] - 1) > 5 * np.abs(finer[:2] / base[:2] - 1))


@pytest.mark.parametrize("values", [{"R": 0.41, "alpha": 0.11}, {"R": 0.6, "alpha": 0.06}, {"R": 1.0, "alpha": 0.15}])
def test_shear_tests_are_converged_in_their_increments(monkeypatch, values):
    """Constant-p shear and triaxial values move by less than 0.01 MPa when every segment's increments
    are doubled, on the shear line, the transition arc and the cap alike."""
    import capfit.labtests as lt

    card = load_material(CARD).with_values(**values)
    plan = [LabTest("constant_p_shear", 300.0, p, 0.01, "q_MPa", float("nan"), 3.0, i, "plan")
            for i, p in enumerate((40.0, 55.0, 70.0, 85.0))]
    plan.append(LabTest("triaxial", 300.0, 60.0, 0.01, "q_MPa", float("nan"), 3.0, 9, "plan"))
    base = simulate(card, plan)
    monkeypatch.setattr(lt, "STEPS", tuple(2 * n for n in lt.STEPS))
    finer = simulate(card, plan)
    print(values, "doubling the increments moves q by", np.abs(finer - base))
    assert np.all(np.abs(finer - base) < 0.01)


def test_closed_die_that_pulls_off_the_wall_is_refused():
    """With a small cap eccentricity the radial stress turns tensile (dpc-model.md check 2): the powder
    would leave a frictionless wall, so the lateral strain would not be zero."""
    card = load_material(CARD).with_values(R=0.05, alpha=0.01)
    with pytest.raises(LabTestError, match="line 2.*radial stress turns tensile"):
        simulate(card, [die(300.0)])


@pytest.mark.parametrize("beta, K", [(60.0, 1.0), (45.0, 1.0), (60.0, 0.8)])
def test_uniaxial_strength_on_the_shear_line_is_the_closed_form(beta, K):
    """Uniaxial compression: (r/q)^3 = -1, so t = q for every K, and Fs = t - p tan(beta) - d = 0 at
    (p, t) = (s/3, s): s = d / (1 - tan(beta)/3)."""
    card = load_material(CARD).with_values(beta=beta, K=K)
    d = card.parameter("d", 5.0)
    got = simulate_details(card, [strength("uniaxial", 300.0)])[0]
    assert got["surface"] == "shear" and not got["yielded_on_cap"]
    closed = d / (1 - math.tan(math.radians(beta)) / 3)
    print(f"uniaxial beta {beta:g} K {K:g}: {got['strength_MPa']:.9g} vs {closed:.9g}, "
          f"relative error {got['strength_MPa'] / closed - 1:.1e}")
    assert got["strength_MPa"] == pytest.approx(closed, rel=1e-6)


@pytest.mark.parametrize("beta, K, preload", [(77.1, 1.0, 300.0), (77.1, 1.0, 600.0), (60.0, 1.0, 300.0),
                                              (77.1, 0.85, 300.0)])
def test_brazilian_strength_on_the_shear_line_is_the_closed_form(beta, K, preload):
    """The disc's centre (s, -3 s, 0): p = 2 s/3, q = sqrt(13) s, t = c_K q; on Fs:
    s = d / (sqrt(13) c_K - 2 tan(beta)/3) (K = 1: d / (sqrt(13) - 2 tan(beta)/3))."""
    card = load_material(CARD).with_values(beta=beta, K=K)
    d = card.parameter("d", 5.0)
    got = simulate_details(card, [strength("brazilian", preload)])[0]
    assert got["surface"] == "shear"
    closed = d / (math.sqrt(13) * c_K(K) - 2 * math.tan(math.radians(beta)) / 3)
    print(f"brazilian beta {beta:g} K {K:g} after {preload:g} MPa: {got['strength_MPa']:.9g} vs {closed:.9g}, "
          f"relative error {got['strength_MPa'] / closed - 1:.1e}")
    assert got["strength_MPa"] == pytest.approx(closed, rel=1e-6)


def test_a_compact_too_weak_for_a_strength_test_is_refused(tmp_path):
    """The ray t = k p leaves the elastic domain on its shear side only if it passes p = pa above the
    cap's corner (Fc at p = pa: t = c (d + pa tan beta), c = 1 + alpha - alpha/cos beta), i.e. for
    pa > pa* = c d / (k - c tan beta); a weaker compact yields on its cap and would be compacted and
    distorted by tens of % before the corner stops it.  Refused, naming the preload; just above the
    bound the strength is the corner's, s = pa* / p1 (continuous)."""
    card = load_material(CARD)
    beta = math.radians(77.1)
    c, k = 1 + card.alpha - card.alpha / math.cos(beta), 1.5 * math.sqrt(13)
    pa_star = c * 26.2 / (k - c * math.tan(beta))
    need = pa_star + 0.88 * (26.2 + pa_star * math.tan(beta))       # 59.22 MPa
    path = tmp_path / "weak.csv"
    path.write_text(HEADER + f"\nbrazilian,{need - 0.5:g},,,strength_MPa,11,1\n")
    with pytest.raises(LabTestError) as exc:
        simulate(card, read_lab_tests(path))
    msg = str(exc.value)
    assert msg.startswith(f"{path}, line 2, column preload_MPa:") and "too weak" in msg, msg
    assert f"a preload above {need:.4g} MPa" in msg
    got = simulate_details(card, [strength("brazilian", need + 0.3)])[0]
    print(f"brazilian after {need + 0.3:.4g} MPa: {got['strength_MPa']:.6g}, the corner's {1.5 * pa_star:.6g}")
    assert got["surface"] == "transition"
    assert got["strength_MPa"] == pytest.approx(1.5 * pa_star, rel=1e-2)


def test_brazilian_strength_in_the_transition_depends_on_the_cap():
    card = load_material(CARD)
    got = simulate_details(card, [strength("brazilian", 200.0)])[0]
    assert got["surface"] == "transition"
    line = 26.2 / (math.sqrt(13) - 2 * math.tan(math.radians(77.1)) / 3)
    assert got["strength_MPa"] < 0.95 * line
    assert simulate(card.with_values(alpha=0.1), [strength("brazilian", 200.0)])[0] < got["strength_MPa"]


def test_a_strength_path_that_cannot_reach_the_shear_line_is_refused(tmp_path):
    """The ring's tan(beta) = 4.37 >= 3: uniaxial compression (t = 3 p) never meets Fs."""
    from capfit.labtests import check_lab_tests

    path = tmp_path / "strength.csv"
    path.write_text(HEADER + "\nbrazilian,300,,,strength_MPa,37,1.5\nuniaxial,300,,,strength_MPa,60,2\n")
    tests = read_lab_tests(path)
    card = load_material(CARD)
    for call in (lambda: simulate(card, tests), lambda: check_lab_tests(tests, card)):
        with pytest.raises(LabTestError) as exc:
            call()
        msg = str(exc.value)
        assert msg.startswith(f"{path}, line 3, column test:") and "never meets the shear line" in msg, msg
        assert "tan(beta) = 4.366 >= 3" in msg
    check_lab_tests(tests, card.with_values(beta=60.0))      # fine where tan(beta) < 3
    assert simulate(card, tests[:1])[0] == pytest.approx(37.71239, rel=1e-6)


def test_strength_simulation_is_deterministic_and_quick():
    import time

    card = load_material(CARD)
    plan = [strength("brazilian", 200.0)]
    simulate(card, plan)
    t0 = time.perf_counter()
    a = simulate(card, plan)
    seconds = time.perf_counter() - t0
    assert a[0] == simulate(card, plan)[0]
    print(f"brazilian 200 MPa: {seconds:.2f} s")
    assert seconds < 5.0          # ~0.3 s on an idle core; generous for a shared CPU


def test_synthesise_the_new_kinds_is_seeded_and_exact_at_zero_noise(tmp_path):
    from capfit.labtests import write_lab_tests

    card = load_material(CARD).with_values(R=0.7, alpha=0.06)
    plan = read_lab_tests("tests/data/lab_tests/die_and_strength_plan.csv", require_values=False)
    a, b = synthesise(card, plan, seed=7), synthesise(card, plan, seed=7)
    assert [t.value for t in a] == [t.value for t in b]
    assert [t.value for t in a] != [t.value for t in synthesise(card, plan, seed=8)]
    sim = simulate(card, plan)
    quiet = [LabTest(t.kind, t.preload, t.pressure, t.strain, t.quantity, t.value, 1e-300, t.line) for t in plan]
    assert [t.value for t in synthesise(card, quiet, seed=7)] == sim.tolist()
    # written and read back: the same values bit for bit, the unused columns empty
    out = tmp_path / "measured.csv"
    write_lab_tests(a, out)
    back = read_lab_tests(out)
    assert [t.value for t in back] == [t.value for t in a] and [t.label for t in back] == [t.label for t in a]
    assert out.read_text().splitlines()[1].startswith("closed_die,,100.0,,radial_stress_MPa,")


def test_cli_simulates_and_synthesises_the_new_kinds(tmp_path):
    out = tmp_path / "measured.csv"
    proc = subprocess.run([sys.executable, "-m", "capfit", "labtests", "synth",
                           "tests/data/lab_tests/uniaxial_beta60_plan.csv", "--material", CARD, "--set", "beta=60",
                           "--seed", "3", "-o", str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    proc = subprocess.run([sys.executable, "-m", "capfit", "labtests", "simulate", str(out), "--material", CARD,
                           "--set", "beta=60"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and "peak on the shear line" in proc.stdout and "residual" in proc.stdout
    proc = subprocess.run([sys.executable, "-m", "capfit", "labtests", "simulate", str(out), "--material", CARD],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert f"{out}, line 2, column test" in proc.stderr and "never meets the shear line" in proc.stderr


def test_new_kinds_flow_through_the_estimator_and_separate_R_from_alpha():
    """A map that sees R + 5 alpha only, plus a die-wall stress (which moves like the map: ratio 5.0)
    and a Brazilian disc whose peak lies on the transition arc (ratio 7.2): the lab block goes to the
    estimator as for the shear tests, and only with the disc are R and alpha both determined."""
    bounds = {"R": (0.5, 1.3), "alpha": (0.04, 0.14)}
    card = load_material(CARD)

    def map_r(p):
        return 6.0 + 0.1 * (p["R"] + 5.0 * p["alpha"]) * T + 0.002 * p["alpha"] * T ** 2

    truth = {"R": 0.88, "alpha": 0.09}
    tests = synthesise(card.with_values(**truth), [die(300.0, sigma=2.0), strength("brazilian", 200.0, sigma=0.5)],
                       seed=3)
    rng = np.random.default_rng(4)
    meas = map_r(truth)[None, :] + rng.normal(0, 0.01, (3, T.size))

    def fit(lab_tests):
        opt = GaussNewton.create(bounds, {"R": 0.8, "alpha": 0.1}, meas, scale=False,
                                 lab={"value": [t.value for t in lab_tests], "sigma": [t.sigma for t in lab_tests],
                                      "label": [t.label for t in lab_tests]})
        while not opt.done:
            opt.tell([{"sim": map_r(p).tolist(), "lab": simulate(card.with_values(**p), lab_tests).tolist()}
                      for p in opt.ask()])
        summ = opt.summary()
        return {n: (summ["estimate"][n], *summ["interval"][n]) for n in ("R", "alpha")}

    both, die_only = fit(tests), fit(tests[:1])
    print("map + die + disc", both, "\nmap + die", die_only)
    for n in ("R", "alpha"):
        est, lo, hi = both[n]
        assert lo <= est <= hi and lo <= truth[n] <= hi, (n, both[n])
        assert die_only[n][1] <= truth[n] <= die_only[n][2], (n, die_only[n])
    # without the disc the map and the die leave the valley open: alpha's interval runs from bound to
    # bound (measured on two noise draws: R's interval 2.0 and 2.4 times as wide as with the disc);
    # with it, alpha's lies well inside them
    assert die_only["alpha"][1:] == pytest.approx(bounds["alpha"], abs=1e-9), die_only["alpha"]
    assert bounds["alpha"][0] < both["alpha"][1] and both["alpha"][2] < bounds["alpha"][1]
    assert both["alpha"][2] - both["alpha"][1] < 0.05


def test_workflow_start_refuses_a_strength_test_the_card_cannot_fail(tmp_path, monkeypatch):
    """capfit.config_check checks the sheet's strength tests against the case's card at the start
    values, before any FE run: a uniaxial test on the ring (tan beta = 4.37) and a Brazilian disc of a
    compact too weak for it are refused naming the config key, the file, the line and the column."""
    import yaml
    from snakemake.utils import validate

    from capfit.config_check import ConfigError, check_config

    root = Path(__file__).resolve().parents[1]
    monkeypatch.chdir(root)
    for row, words in (("uniaxial,300,,,strength_MPa,60,2", ["line 3, column test", "never meets the shear line"]),
                       ("brazilian,25,,,strength_MPa,10,1", ["line 3, column preload_MPa", "too weak"]),
                       ("brazilian,300,,,strength_MPa,37,1", None)):
        sheet = tmp_path / "lab.csv"
        sheet.write_text(HEADER + "\nclosed_die,,300,,radial_stress_MPa,220,4\n" + row + "\n")
        cfg = yaml.safe_load((root / "config/tests/coarse.yaml").read_text())
        cfg["calibration"]["lab_tests"] = str(sheet)
        validate(cfg, str(root / "config/schema.yaml"))
        if words is None:
            check_config(cfg)
            continue
        with pytest.raises(ConfigError) as exc:
            check_config(cfg)
        msg = str(exc.value)
        assert msg.startswith(f"config calibration.lab_tests: {sheet}, ") and all(w in msg for w in words), msg


def test_a_die_pressed_compact_breaks_on_the_shear_line_at_its_own_density(tmp_path):
    """A tablet's diametral test: the compact made in a closed die (pressure_MPa, the die's axial
    stress), unloaded and released from the die wall, then the Brazilian ray.  On the ring card the
    peak lies on the shear line, so the strength is the closed form d / (t1/p1 - tan beta) p1 at the
    compact's density, which lies below the density under load (its spring-back)."""
    from capfit.labtests import shear_line_strength

    path = tmp_path / "tablets.csv"
    path.write_text(HEADER + "\nbrazilian,,300,,strength_MPa,37.7,1.5\nclosed_die,,300,,density_g_cm3,5.41,0.02\n")
    tablet, die = read_lab_tests(path)
    assert tablet.die_pressed and tablet.making_pressure == 300.0 and math.isnan(tablet.preload)
    assert tablet.label == "brazilian after a closed die to 300 MPa: strength_MPa"
    card = load_material(CARD)
    got, under_load = simulate_details(card, [tablet, die])
    assert got["surface"] == "shear"
    assert got["strength_MPa"] == pytest.approx(
        shear_line_strength(card, "brazilian", got["compact_density_g_cm3"]), rel=2e-6)
    assert card.fill_density < got["compact_density_g_cm3"] < under_load["density_g_cm3"]


def test_the_case_simulator_simulates_each_material_once(tmp_path, monkeypatch):
    """Points that differ only in wall friction, or that come back (the profile intervals), share
    one simulation of the same material: the same values, and a caller's changes to them do not
    reach the next caller."""
    import capfit.labtests as labtests
    from solver.fe.case import load_case

    sheet = tmp_path / "lab.csv"
    sheet.write_text(f"{HEADER}\n{GOOD}\n")
    tests = read_lab_tests(sheet)
    case = load_case(Path("config/cases/ring.yaml"))
    calls = []
    real = labtests.simulate
    monkeypatch.setattr(labtests, "simulate", lambda card, t: calls.append(card) or real(card, t))
    at = labtests.case_simulator(case, tests)
    a = at({"R": 0.8, "alpha": 0.1, "mu": 0.1})
    b = at({"R": 0.8, "alpha": 0.1, "mu": 0.3})
    assert len(calls) == 1 and np.array_equal(a, b)
    a[:] = -1.0
    assert np.array_equal(at({"R": 0.8, "alpha": 0.1, "mu": 0.1}), b) and len(calls) == 1
    c = at({"R": 0.9, "alpha": 0.1, "mu": 0.1})
    assert len(calls) == 2 and not np.array_equal(b, c)
    assert np.array_equal(b, real(calls[0], tests))


@pytest.mark.parametrize("row, words", [
    # pressures typed in GPa: below the card's initial cap pressure, the "compact" is loose fill
    ("constant_p_shear,0.3,0.04,0.01,q_MPa,178.3,3.0", ["line 2, column preload_MPa", "0.3 MPa", "initial cap pressure", "GPa"]),
    ("closed_die,,0.3,,radial_stress_MPa,0.2,0.01", ["line 2, column pressure_MPa", "initial cap pressure"]),
    ("brazilian,,0.3,,strength_MPa,0.02,0.01", ["line 2, column pressure_MPa", "initial cap pressure"]),
    # a relative density typed in the g/cm3 column
    ("closed_die,,300,,density_g_cm3,0.69,0.01", ["line 2, column value", "0.69 g/cm3", "fill 3.2", "theoretical 7.85"]),
])
def test_impossible_lab_values_are_refused_before_any_work(tmp_path, row, words):
    from capfit.labtests import check_lab_tests

    sheet = tmp_path / "lab.csv"
    sheet.write_text(f"{HEADER}\n{row}\n")
    tests = read_lab_tests(sheet)          # each reads: the check needs the card
    with pytest.raises(LabTestError) as exc:
        check_lab_tests(tests, load_material(CARD))
    for w in words:
        assert w in str(exc.value), str(exc.value)


def test_zero_written_as_0_00_counts_as_an_empty_cell(tmp_path):
    sheet = tmp_path / "lab.csv"
    sheet.write_text(f"{HEADER}\nbrazilian,0.00,300,,strength_MPa,37.7,1.5\nbrazilian,300,0e0,,strength_MPa,37.7,1.5\n")
    die, iso = read_lab_tests(sheet)
    assert die.die_pressed and die.pressure == 300.0
    assert not iso.die_pressed and iso.preload == 300.0
