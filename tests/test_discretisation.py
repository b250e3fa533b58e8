"""The mesh check's third mesh on an analytic model whose discretisation error is known: a map
f_h(x) = f(x) + h^p E (E a fixed field), so that the fit on mesh h is off the continuum's by a
shift the allowance must bound."""
from __future__ import annotations

import numpy as np
import pytest

from capfit.estimate import GaussNewton
from capfit.estimate.discretisation import (ORDER_RANGE, SAFETY, SAFETY_UNSETTLED, three_mesh_allowance,
                                            third_mesh_fields)

T = np.linspace(0.0, 1.0, 40)
BOUNDS = {"a": (0.1, 3.0), "b": (-1.0, 1.0)}
#: a discretisation error field that the parameters can partly absorb (it looks like the b term)
E = 0.01 * (T ** 2 + 0.3 * np.sin(7 * T))


def continuum(p):
    return 6.0 + 0.4 * np.exp(-p["a"] * T) + 0.2 * p["b"] * T ** 2


def on_mesh(h, order):
    return lambda p: continuum(p) + h ** order * E


def search(meas, f):
    # an offset-only bias: the residual is then linear in the map and the observed order exact
    opt = GaussNewton.create(BOUNDS, {"a": 0.5, "b": 0.0}, meas, scale=False)
    while not opt.done:
        opt.tell([{"sim": f(p).tolist()} for p in opt.ask()])
    return opt


def test_third_mesh_fields_are_the_two_searches_runs_at_the_coarse_estimate():
    """The coarse search's evaluation at its estimate, the refined search's start there, and the
    finest run's fields; None without the refined search's run at that point."""
    truth = {"a": 1.7, "b": -0.4}
    meas = continuum(truth)[None, :] + np.random.default_rng(6).normal(0, 0.003, (3, T.size))
    coarse = search(meas, on_mesh(2.0, 1.0))
    at = coarse.best()["point"]
    fine = GaussNewton.create(BOUNDS, at, meas, scale=False, start_central=True)
    while not fine.done:
        fine.tell([{"sim": on_mesh(1.0, 1.0)(p).tolist()} for p in fine.ask()])
    finest = {"sim": on_mesh(0.5, 1.0)(at).tolist(), "status": "ok"}
    fields = third_mesh_fields(coarse, fine, finest)
    np.testing.assert_allclose(fields["coarse"]["sim"], on_mesh(2.0, 1.0)(at))
    np.testing.assert_allclose(fields["case"]["sim"], on_mesh(1.0, 1.0)(at))
    assert fields["finest"] == {"sim": finest["sim"]}
    other = GaussNewton.create(BOUNDS, {"a": 0.5, "b": 0.0}, meas, scale=False)
    assert third_mesh_fields(coarse, other, finest) is None


@pytest.mark.parametrize("order", [1.0, 0.3])
def test_third_mesh_allowance_bounds_the_shift_to_the_continuum(order):
    """Order 1: the observed order is 1, the factor 1.25, and the allowance is 1.25 times the
    exact shift from the case mesh's estimate to the continuum's.  Order 0.3 (not asymptotic, as
    the default ring at R 1.25, alpha 0.14): it is measured as 0.3, clipped to 0.5 with the factor
    3, and the allowance still exceeds the shift."""
    truth = {"a": 1.7, "b": -0.4}
    rng = np.random.default_rng(5)
    meas = continuum(truth)[None, :] + 0.02 + rng.normal(0, 0.003, (3, T.size))
    fine = search(meas, on_mesh(1.0, order))
    at = fine.best()["point"]
    fields = {m: {"sim": on_mesh(h, order)(at).tolist()} for m, h in (("coarse", 2.0), ("case", 1.0), ("finest", 0.5))}
    allowance, info = three_mesh_allowance(fine, fields, refinement=2.0)
    assert info["observed_order"] == pytest.approx(order, abs=1e-6)
    exact = np.array([search(meas, continuum).optimum()[i] for i in range(2)]) - fine.optimum()
    if order == 1.0:
        assert info["safety_factor"] == SAFETY and info["order_used"] == pytest.approx(1.0)
        np.testing.assert_allclose(allowance, SAFETY * exact, rtol=0.05, atol=1e-5)
    else:
        assert info["safety_factor"] == SAFETY_UNSETTLED and info["order_used"] == ORDER_RANGE[0]
        assert np.all(np.abs(allowance) >= np.abs(exact))
        assert np.all(np.sign(allowance) == np.sign(exact))


def test_a_calibration_without_an_estimate_is_recorded_with_its_reason():
    """The start's FE run failed (a time limit): calibration.yaml says so instead of the record
    failing with KeyError 'estimator' (a rerun audit, fe.time_limit_s 1)."""
    from types import SimpleNamespace

    from capfit.calibration_record import calibration_document

    opt = GaussNewton.create(BOUNDS, {"a": 0.5, "b": 0.0}, continuum({"a": 1.0, "b": 0.0})[None, :])
    opt.tell([{"status": "failed", "reason": "wall-clock limit of 1 s reached"} for _ in opt.ask()])
    assert opt.done and opt.best() is None
    params = SimpleNamespace(case="c", fixed={}, n_boot=0, precision={}, refinement=2.0)
    doc = calibration_document(opt, None, params, 1, [])
    assert doc["parameters"]["a"]["value"] is None and "wall-clock limit" in doc["parameters"]["a"]["reason"]
    assert any("no estimate" in w for w in doc["warnings"])


def test_steps_made_by_other_code_are_named_in_the_record():
    """An optimiser chain kept from before an update and continued by this code: calibration.yaml
    says so, with what to remove (an audit: a chain reused silently across a change of the search's
    rules went from 9 + 8 + 1 to 9 + 11 + 1 FE runs with other estimates once one run was redone)."""
    from capfit.calibration_record import code_identity, code_warnings, record_code

    state = {}
    record_code(state)
    assert state["made_by"] == [code_identity()["capfit_sources_sha256"]]
    here = code_identity()["capfit_sources_sha256"]
    assert code_warnings([state], ["results/c/calibration/steps"], here) == []
    state["made_by"].append("0123456789abcdef")
    (w,) = code_warnings([state, {}], ["results/c/calibration/steps", "results/c/calibration/mesh_check"], here)
    assert "0123456789abcdef" in w and "remove results/c/calibration/steps and results/c/calibration/mesh_check" in w
