"""The identifiability study's analysis (capfit.rsm.identifiability) on a linear map with known
sensitivities and photo noise: the standard errors are the closed form s^2 (J^T J)^-1, the
landscapes' optimum is the truth, and a failed FE run it needs is named."""
import itertools

import numpy as np
import pytest
import xarray as xr

from capfit.rsm.identifiability import identifiability, photo_mean_variance

TRUTH = {"R": 0.8, "alpha": 0.1}
STEPS = {"R": 0.02, "alpha": 0.01}
GRID = {"R": [0.6, 0.8, 1.0], "alpha": [0.05, 0.1, 0.15]}


def linear_case(n_photo=30, n_spec=3, seed=4):
    rng = np.random.default_rng(seed)
    base = 6.4 + 0.1 * rng.standard_normal(n_photo)
    J = np.column_stack([0.05 * rng.standard_normal(n_photo), 0.2 * rng.standard_normal(n_photo)])

    def sim(point):
        return base + J @ np.array([point["R"], point["alpha"]])

    measured = sim(TRUTH)
    by_spec = measured[None, :] + 0.01 * rng.standard_normal((n_spec, n_photo))
    map_ds = xr.Dataset({"density": ("photo", by_spec.mean(axis=0)),
                         "density_by_specimen": (("specimen", "photo"), by_spec),
                         "excluded": ("photo", np.zeros(n_photo, bool))},
                        coords={"r": ("photo", np.linspace(7.5, 11, n_photo)), "z": ("photo", np.full(n_photo, 16.0)),
                                "width": ("photo", np.full(n_photo, 0.5)), "height": ("photo", np.full(n_photo, 0.65))})
    points = [dict(TRUTH)] + [{**TRUTH, n: round(TRUTH[n] + s * STEPS[n], 6)} for n in TRUTH for s in (1, -1)]
    points += [{"R": r, "alpha": a} for r, a in itertools.product(GRID["R"], GRID["alpha"])]
    compares = []
    for p in points:
        s = sim(p)
        compares.append({"point": p, "status": "ok", "sim": s.tolist(), "ssr": float(np.sum((s - measured) ** 2)),
                         "r": float(np.corrcoef(s, measured)[0, 1])})
    return compares, map_ds, J, by_spec


def test_standard_errors_are_the_closed_form_and_the_optimum_is_the_truth():
    compares, map_ds, J, by_spec = linear_case()
    doc, land = identifiability(compares, map_ds, TRUTH, STEPS, GRID)
    n_spec = by_spec.shape[0]
    s2 = np.sum((by_spec - by_spec.mean(axis=0)) ** 2) / (by_spec.shape[1] * (n_spec - 1)) / n_spec
    assert photo_mean_variance(map_ds) == pytest.approx(s2, rel=1e-12)
    se = np.sqrt(np.diag(s2 * np.linalg.inv(J.T @ J)))
    got = doc["least_squares"]["standard_error"]
    assert [got["R"], got["alpha"]] == pytest.approx(se.tolist(), rel=1e-6)
    # r sees less of the map than least squares: its errors are larger
    assert all(doc["pearson_r"]["standard_error"][n] > got[n] for n in TRUTH)
    assert doc["grid_minimum_ssr"] == TRUTH
    assert land["ssr"].shape == (3, 3) and land["ssr"][1, 1] == 0.0


def test_a_failed_sensitivity_run_is_named():
    compares, map_ds, _, _ = linear_case()
    failed = {**TRUTH, "R": round(TRUTH["R"] + STEPS["R"], 6)}
    for c in compares:
        if c["point"] == failed:
            c.update(status="failed", reason="no convergence at the minimum increment")
    with pytest.raises(RuntimeError, match=r"FE run at .*'R': 0\.82.* failed: no convergence"):
        identifiability(compares, map_ds, TRUTH, STEPS, GRID)
