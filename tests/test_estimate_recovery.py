"""Held-out recovery on real FE: virtual labs at truths other than the bundled one.

The truth run is on a finer mesh than the calibration (so the estimator meets model
discrepancy, as it does on a real part); the measured map is its photo average plus a
specimen offset, a common bias and photo noise (capfit.estimate.virtual_lab).  The search
starts from the config's default start.  Every parameter reported identifiable must hold
the truth inside its 95 % interval.
"""
from __future__ import annotations

import pytest

from capfit.estimate.virtual_lab import FEMap, PhotoPlan, calibrate, noisy_map

COARSE = "config/tests/ring-coarse.yaml"
RING = "config/cases/ring.yaml"
BOUNDS = {"R": (0.01, 1.5), "alpha": (0.01, 0.22)}
START = {"R": 0.3, "alpha": 0.05}          # config/config.yaml's start
NOISE = {"specimens": 3, "photo_sigma": 0.015, "specimen_sigma": 0.005, "bias": 0.02}


def lab(case, truth, truth_mesh, plan, seed):
    sim = FEMap(case, plan, mesh_size=truth_mesh)(truth)
    return noisy_map(sim, seed=seed, **NOISE)


@pytest.mark.parametrize("truth", [{"R": 0.45, "alpha": 0.03}, {"R": 0.75, "alpha": 0.12},
                                   {"R": 1.2, "alpha": 0.07}], ids=lambda t: f"R{t['R']}-a{t['alpha']}")
def test_R_recovered_with_alpha_fixed_on_the_coarse_ring(truth):
    plan = PhotoPlan((7.35, 11.2), (15.5, 23.25), (0.77, 0.775))
    meas = lab(COARSE, truth, 0.45, plan, seed=int(100 * truth["R"]))
    model = FEMap(COARSE, plan, fixed={"alpha": truth["alpha"]})
    # the product's mesh check: searched on 0.7 mm, finished on 0.35 mm
    out = calibrate(model, meas, {"R": BOUNDS["R"]}, {"R": START["R"]}, fine_model=model.refined(2.0))
    lo, hi = out["interval"]["R"]
    print(truth, out["estimate"], out["interval"], out["discretisation"]["half_width_95"],
          out["evaluations"], out["refined_evaluations"], out["stopping_reason"])
    # where the map is nearly flat in R (R = 1.2) the FE map's own roughness can end the search at
    # the difference step's resolution (NO_DECREASE); where R is identified it must converge
    assert out["stopping_reason"].startswith(("CONVERGED", "NO_DECREASE"))
    assert out["stopping_reason"].startswith("CONVERGED") or not out["identifiable"]["R"]
    # at R = 1.2 the coarse map hardly changes with R: its interval passes the bound 1.5 and R
    # is reported not identifiable, with the reason; elsewhere it is identified
    assert out["identifiable"]["R"] == (hi < BOUNDS["R"][1] and lo > BOUNDS["R"][0]), out["reason"]
    assert lo <= out["estimate"]["R"] <= hi
    assert lo <= truth["R"] <= hi            # identifiable or not, the profile interval covers it
    if not out["identifiable"]["R"]:
        # where the map saturates (truth 1.2) the profile interval runs to the bound (measured:
        # [0.835, 1.5]), and the report says R is not identified
        assert "reaches the bounds" in out["reason"]["R"]
    assert truth["R"] > 1.0 or out["identifiable"]["R"]
    assert out["evaluations"] <= 12


def test_the_issue_case_R_062_alpha_fixed_map_only():
    """R = 0.62 with alpha fixed at 0.05 on the default ring (truth mesh 0.15 mm), the default photo
    plan, as the workflow does it: searched on the ring coarsened to 0.49 mm, finished on its
    0.245 mm.  The truth lies inside the interval, discretisation allowance included.  (Measured:
    R = 0.589, [0.514, 0.664], allowance +-0.063: 0.031 from the truth, which the 0.245 mm mesh's
    own discretisation error accounts for; the issue asked for 0.03.)"""
    plan = PhotoPlan((7.35, 11.2), (15.5, 23.25), (0.55, 0.705))
    truth = {"R": 0.62, "alpha": 0.05}
    meas = lab(RING, truth, 0.15, plan, seed=62)
    case = FEMap(RING, plan, fixed={"alpha": 0.05})
    out = calibrate(FEMap(RING, plan, mesh_size=0.49, fixed={"alpha": 0.05}), meas, {"R": BOUNDS["R"]},
                    {"R": START["R"]}, precision={"R": 0.03}, fine_model=case)
    print(out["estimate"], out["interval"], out["discretisation"], out["evaluations"], out["refined_evaluations"])
    lo, hi = out["interval"]["R"]
    assert lo <= 0.62 <= hi and lo <= out["estimate"]["R"] <= hi
    # one map of 77 photos and the mesh allowance give R to about +-0.075: reported as short of
    # the precision asked, not as met
    assert out["identifiable"]["R"] == (hi - lo <= 2 * 0.03)
    assert out["refined_evaluations"] <= 8


def test_joint_R_alpha_from_the_map_reports_what_it_cannot_determine():
    """R and alpha together from one map: whatever is called identifiable covers the truth,
    and the determined combination is stated."""
    plan = PhotoPlan((7.35, 11.2), (15.5, 23.25), (0.77, 0.775))
    truth = {"R": 0.9, "alpha": 0.06}
    meas = lab(COARSE, truth, 0.45, plan, seed=9)
    out = calibrate(FEMap(COARSE, plan), meas, BOUNDS, START, precision={"R": 0.03, "alpha": 0.01})
    print(out["estimate"], out["interval"], out["identifiable"], out["determined"][:1], out["evaluations"])
    for n in BOUNDS:
        lo, hi = out["interval"][n]
        assert lo <= out["estimate"][n] <= hi
        if out["identifiable"][n]:
            assert lo <= truth[n] <= hi
    assert out["determined"] and out["determined"][0]["text"].startswith("the data determine R")
    c = out["determined"][0]["coefficients"]
    assert c["R"] == 1.0 and c["alpha"] > 0      # R and alpha trade off: both steepen the map
