"""Press records as observables: the record's checks, the simulated forces, and a fit with the map."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from capfit.estimate.virtual_lab import FEMap, PhotoPlan, calibrate, noisy_map
from capfit.press import PressRecordError, Reading, read_press_record, simulate_press, synthesise_press

HEADER = "punch,displacement_mm,force_kN,sigma_kN"
ROWS = "upper_0,2.0,20.1,0.5\nupper_0,4.0,44.8,1.0"
PUNCHES = ("lower_0", "upper_0")
COARSE = "config/tests/ring-coarse.yaml"
PLAN = PhotoPlan((7.35, 11.2), (15.5, 23.25), (0.77, 0.775))


def test_a_spreadsheets_byte_order_mark_is_read_as_text(tmp_path):
    """Excel's "CSV UTF-8" starts the file with a byte-order mark: the header still reads."""
    path = tmp_path / "press.csv"
    path.write_bytes(("\ufeff" + HEADER + "\n" + ROWS + "\n").encode("utf-8"))
    assert [r.punch for r in read_press_record(path, punch_names=PUNCHES)] == ["upper_0", "upper_0"]


@pytest.mark.parametrize("text, words", [
    ("", ["empty press record"]),
    (HEADER + "\n", ["header but no rows"]),
    ("punch,displacement_mm,force_kN\nupper_0,2.0,20.1", ["line 1", "missing column", "sigma_kN"]),
    (HEADER.replace("force_kN", "force_N") + "\n" + ROWS, ["line 1", "force_kN", "force_N", "units"]),
    (HEADER + "\n" + ROWS.replace("upper_0,4.0", "middle_0,4.0"), ["line 3", "column punch", "middle_0",
                                                                  "lower_0, upper_0"]),
    (HEADER + "\n" + ROWS.replace("4.0", "1.5"), ["line 3", "column displacement_mm", "does not increase"]),
    (HEADER + "\n" + ROWS.replace("44.8", "nan"), ["line 3", "column force_kN"]),
    (HEADER + "\n" + ROWS.replace("0.5", "-0.5"), ["line 2", "column sigma_kN", "-0.5 outside (0, inf)"]),
    (HEADER + "\n" + ROWS.replace("20.1", "abc"), ["line 2", "column force_kN", "not a number"]),
    (HEADER + "\n" + ROWS.replace("20.1", ""), ["line 2", "column force_kN"]),
    (HEADER + "\n" + ROWS + ",9", ["line 3", "cells"]),
])
def test_bad_records_name_file_line_and_column(tmp_path, text, words):
    path = tmp_path / "press.csv"
    path.write_text(text)
    with pytest.raises(PressRecordError) as exc:
        read_press_record(path, punch_names=PUNCHES)
    msg = str(exc.value)
    assert str(path) in msg and all(w in msg for w in words), msg


@pytest.fixture(scope="module")
def truth_run():
    return FEMap(COARSE, PLAN, mesh_size=0.35).run({"R": 0.7, "alpha": 0.09})


def test_simulated_force_interpolates_the_history_and_refuses_beyond_the_stroke(truth_run):
    ds = truth_run
    j = [str(n) for n in ds["punch"].values].index("upper_0")
    d, f = ds["punch_displacement"].values[:, j], ds["punch_force"].values[:, j]
    i = len(d) // 2
    mid = 0.5 * (d[i] + d[i + 1])
    got = simulate_press(ds, [Reading("upper_0", float(d[i]), np.nan, 1.0, 2), Reading("upper_0", mid, np.nan, 1.0, 3)])
    assert got[0] == pytest.approx(f[i], rel=1e-12)
    assert got[1] == pytest.approx(0.5 * (f[i] + f[i + 1]), rel=1e-12)
    # double action: both punches carry the same force at the same travel (symmetry)
    both = simulate_press(ds, [Reading("upper_0", 7.0, np.nan, 1.0, 2), Reading("lower_0", 7.0, np.nan, 1.0, 3)])
    assert both[0] == pytest.approx(both[1], rel=1e-6)
    with pytest.raises(PressRecordError, match="line 4, column displacement_mm: 9 mm is beyond"):
        simulate_press(ds, [Reading("upper_0", 9.0, np.nan, 1.0, 4)], "rec.csv")


def test_cli_names_a_bad_result(tmp_path):
    rec = tmp_path / "rec.csv"
    rec.write_text(HEADER + "\n" + ROWS)
    bad = tmp_path / "empty.nc"
    bad.write_bytes(b"")
    proc = subprocess.run([sys.executable, "-m", "capfit", "press", "simulate", str(rec), "--result", str(bad)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and str(bad) in proc.stderr


def test_press_record_joins_the_map(truth_run):
    """R with alpha fixed, coarse ring, truth on 0.35 mm: the press record (six readings, 2 % sigma)
    joins the map's fit, and both intervals cover the truth and contain their estimates.

    Not asserted: that the press record narrows R's interval.  On this coarse ring the interval is
    mostly the discretisation allowance (1.25 x the gap between the 1.4 and 0.7 mm estimates),
    which a map change of 5e-4 g/cm3 moves by 0.03 (the wall friction's elastic slip did, against
    exact stick): map alone 0.364 wide, with the press record 0.410; with exact stick 0.439 and
    0.414.  And the coarse mesh's punch-force error exceeds the record's 2 % sigma, so the residual
    variance grows with the record as well."""
    ds = truth_run
    meas = noisy_map(FEMap(COARSE, PLAN).photo_map(ds), 3, 0.015, 0.005, 0.02, seed=11)
    travel = [2.0, 4.0, 6.0, 7.0, 7.5, 7.75]
    plan = [Reading("upper_0", d, np.nan, 1.0, i + 2) for i, d in enumerate(travel)]
    forces = simulate_press(ds, plan)
    plan = [Reading(r.punch, r.displacement, np.nan, 0.02 * f, r.line) for r, f in zip(plan, forces)]
    record = synthesise_press(ds, plan, seed=3)
    model = FEMap(COARSE, PLAN, fixed={"alpha": 0.09})
    out = {}
    for name, press in (("map", None), ("map+press", record)):
        out[name] = calibrate(model, meas, {"R": (0.01, 1.5)}, {"R": 0.3}, fine_model=model.refined(2.0),
                              press_record=press)
        lo, hi = out[name]["interval"]["R"]
        print(name, out[name]["estimate"], out[name]["interval"], out[name].get("press", {}).get("chi2"))
        assert lo <= 0.7 <= hi and lo <= out[name]["estimate"]["R"] <= hi
    assert out["map+press"]["press"]["n"] == 6 and np.isfinite(out["map+press"]["press"]["chi2"])
    assert "press" not in out["map"]


def test_wall_friction_mu_from_the_press_record():
    """mu (every wall's Coulomb friction) as a design value: the press record, which friction moves
    strongly, determines it beside R (alpha fixed); both intervals cover the truth."""
    truth = {"R": 0.7, "alpha": 0.09, "mu": 0.12}
    ds = FEMap(COARSE, PLAN, mesh_size=0.35).run(truth)
    j = [str(n) for n in ds["punch"].values].index("upper_0")
    meas = noisy_map(FEMap(COARSE, PLAN).photo_map(ds), 3, 0.015, 0.005, 0.02, seed=12)
    plan = [Reading(p, d, np.nan, 1.0, i + 2) for i, (p, d) in
            enumerate([("upper_0", 2.0), ("upper_0", 4.0), ("upper_0", 6.0), ("upper_0", 7.75), ("lower_0", 7.75)])]
    f = simulate_press(ds, plan)
    record = synthesise_press(ds, [Reading(r.punch, r.displacement, np.nan, 0.02 * x, r.line)
                                   for r, x in zip(plan, f)], seed=4)
    assert ds["punch_force"].values[-1, j] > 0
    model = FEMap(COARSE, PLAN, fixed={"alpha": 0.09})
    out = calibrate(model, meas, {"R": (0.01, 1.5), "mu": (0.02, 0.3)}, {"R": 0.3, "mu": 0.17},
                    fine_model=model.refined(2.0), press_record=record)
    print(out["estimate"], out["interval"], out["determined"][:1], out["evaluations"], out["refined_evaluations"])
    for name in ("R", "mu"):
        lo, hi = out["interval"][name]
        assert lo <= truth[name] <= hi and lo <= out["estimate"][name] <= hi, (name, out["interval"])
    # the press record pins the friction to a few hundredths
    assert out["interval"]["mu"][1] - out["interval"]["mu"][0] < 0.1


def test_a_record_the_estimate_does_not_fit_is_a_warning():
    """A press record (or lab tests) whose chi2 at the estimate is improbable for its sigma gets a
    warning naming the worst reading and the likely causes; a fitted one none.  (A record in N
    passed as kN once ended 'CONVERGED' on the bounds with no warning.)"""
    from capfit.estimate.report import misfit_warnings

    rows = [{"what": f"upper_0 at {d:g} mm", "value": 1.0, "sigma": 1.0, "residual_sigma": r}
            for d, r in ((2, 0.4), (4, -1.1), (6, 0.7))]
    assert misfit_warnings({"press": {"chi2": 1.86, "n": 3, "rows": rows}, "lab": None}) == []
    rows[1]["residual_sigma"] = -38000.0
    (w,) = misfit_warnings({"press": {"chi2": 1.44e9, "n": 3, "rows": rows}})
    assert "press record's readings (calibration.press_record) are not fitted" in w and "upper_0 at 4 mm" in w
    assert "-3.8e+04 sigma" in w and "units" in w


def test_a_map_that_scatters_about_the_fit_more_than_its_specimens_repeat_is_flagged():
    """The F test of the map's residual variance against its specimens' pure error: the bushing on a
    5 mm mesh (one element across each column) scattered 5.8 times as much (0.179 against 0.031
    g/cm3, dof 31 and 36) without a word; a fit like the 0.5 mm mesh's (0.0301 against 0.0311) passes."""
    from capfit.estimate.report import map_misfit_warnings

    good = {"residual_sd": 0.0301, "specimen_sd": 0.0311, "dof": 31, "specimen_sd_dof": 36}
    assert map_misfit_warnings(good) == []
    (w,) = map_misfit_warnings({**good, "residual_sd": 0.179})
    assert "5.76 times" in w and "mesh resolves the photos" in w
    # without specimens (no pure error) nothing can be said
    assert map_misfit_warnings({**good, "residual_sd": 0.179, "specimen_sd": None}) == []
    # the limit is the F quantile, not a fixed ratio: 1.6 times the variance passes at these dof
    assert map_misfit_warnings({**good, "residual_sd": 0.0311 * 1.6 ** 0.5}) == []
