"""The search's start moved onto the material tests (capfit.estimate.prefit), on analytic 'tests'."""
from __future__ import annotations

import numpy as np
import pytest

from capfit.estimate.prefit import lab_start

NAMES = ["R", "alpha", "mu"]
BOUNDS = {"R": (0.01, 1.5), "alpha": (0.01, 0.22), "mu": (0.05, 0.35)}
START = {"R": 0.3, "alpha": 0.05, "mu": 0.12}
SIGMA = np.full(3, 1.0)


def simulated(v):
    """Three 'tests' that see R + 7 alpha, and only where it exceeds 0.8 (below: the shear line, flat)."""
    c = max(v["R"] + 7.0 * v["alpha"], 0.8)
    return np.array([10.0 * c, 12.0 * c + 1.0, 8.0 * c - 2.0])


TRUTH = {"R": 0.88, "alpha": 0.09, "mu": 0.17}
MEASURED = simulated(TRUTH)


def test_a_start_where_the_tests_are_flat_is_moved_onto_their_valley():
    flat = simulated(START)
    assert np.array_equal(flat, simulated({**START, "R": START["R"] + 0.01}))    # no local gradient
    moved, chi0, chi1, n_sim = lab_start(NAMES, BOUNDS, START, MEASURED, SIGMA, simulated, seen={"R", "alpha"})
    assert chi0 > 100 and chi1 < 0.01          # the pull towards the start leaves a trace
    assert moved["R"] + 7 * moved["alpha"] == pytest.approx(TRUTH["R"] + 7 * TRUTH["alpha"], abs=2e-3)
    assert moved["mu"] == START["mu"]                      # the tests do not see the wall friction
    for n in NAMES:
        assert BOUNDS[n][0] <= moved[n] <= BOUNDS[n][1]
    assert n_sim <= 36 + 40 + 3
    # deterministic
    assert lab_start(NAMES, BOUNDS, START, MEASURED, SIGMA, simulated, seen={"R", "alpha"})[0] == moved


def test_a_start_that_fits_the_tests_is_kept():
    on = {"R": 0.5, "alpha": (TRUTH["R"] + 7 * TRUTH["alpha"] - 0.5) / 7, "mu": 0.2}
    moved, chi0, chi1, _ = lab_start(NAMES, BOUNDS, on, MEASURED, SIGMA, simulated, seen={"R", "alpha"})
    assert moved == on and chi0 == chi1 and chi0 < 1e-12


def test_tests_that_cannot_be_simulated_keep_the_start():
    def fails(v):
        raise ValueError("the material point cannot follow the path")

    moved, chi0, chi1, _ = lab_start(NAMES, BOUNDS, START, MEASURED, SIGMA, fails, seen={"R", "alpha"})
    assert moved == START and not np.isfinite(chi0)

    def fails_below(v):                                    # fails where alpha < 0.1: simulated elsewhere
        return None if v["alpha"] < 0.1 else simulated(v)

    moved, _, chi1, _ = lab_start(NAMES, BOUNDS, START, MEASURED, SIGMA, fails_below, seen={"R", "alpha"})
    assert moved["alpha"] >= 0.1 and chi1 < 0.01
