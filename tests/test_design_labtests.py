"""The measurement design's lab-test candidates of the new kinds (capfit.estimate.design):
the Brazilian disc on the transition arc separates R from alpha, the closed die does not, and a
test the card refuses is reported with its reason instead of breaking the design.

The map is analytic and sees R + 5 alpha only (the ratio every FE observable of the ring has,
docs/identifiability.md), with a trace of curvature in alpha so that its information is not
exactly singular; the lab tests are the material-point driver's on the ring card.  The expected
numbers are computed here, independently of the design code: the candidates' sensitivities by
central differences of capfit.labtests.simulate, the half-widths and the correlation from the
2 x 2 information.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from capfit.estimate import GaussNewton
from capfit.estimate.design import (REL_SIGMA, TRANSITION_FRACTIONS, Candidate, builtin_candidates,
                                    design_table, transition_preloads)
from capfit.labtests import LabTest, corner_pa, simulate
from solver.card import load_material

ROOT = Path(__file__).resolve().parents[1]

CARD = "config/ring-material.yaml"
T = np.linspace(0.0, 1.0, 30)
BOUNDS = {"R": (0.3, 1.5), "alpha": (0.02, 0.2)}
NAN = math.nan


def map_r(p):
    return 6.0 + 0.1 * (p["R"] + 5.0 * p["alpha"]) * T + 0.002 * p["alpha"] * T ** 2


@pytest.fixture(scope="module")
def map_only():
    """A finished Gauss-Newton search of the map alone (no lab block)."""
    rng = np.random.default_rng(2)
    meas = map_r({"R": 0.88, "alpha": 0.09})[None, :] + rng.normal(0, 0.01, (3, T.size))
    opt = GaussNewton.create(BOUNDS, {"R": 0.8, "alpha": 0.1}, meas, scale=False)
    while not opt.done:
        opt.tell([{"sim": map_r(p).tolist()} for p in opt.ask()])
    return opt


def card_at(v):
    return load_material(CARD).with_values(**v)


def sensitivity_rows(x, tests):
    """d q / d (R, alpha) / sigma by central differences (the design's step: 1 % of the bound range)."""
    S = np.zeros((len(tests), 2))
    sigma = np.array([t.sigma for t in tests])
    for j, n in enumerate(("R", "alpha")):
        h = 0.01 * (BOUNDS[n][1] - BOUNDS[n][0])
        up, dn = dict(zip(("R", "alpha"), x)), dict(zip(("R", "alpha"), x))
        up[n] += h
        dn[n] -= h
        S[:, j] = (simulate(card_at(up), tests) - simulate(card_at(dn), tests)) / (2 * h) / sigma
    return S


def with_sigma(tests, x):
    """The candidate rows with the design's assumed sigma: REL_SIGMA of the value at x."""
    values = simulate(card_at(dict(zip(("R", "alpha"), x))), tests)
    return [LabTest(t.kind, t.preload, t.pressure, t.strain, t.quantity, NAN, REL_SIGMA * abs(v), 0)
            for t, v in zip(tests, values)]


@pytest.fixture(scope="module")
def design(map_only):
    """The design with three candidates: a Brazilian disc in the middle of the card's transition
    range at the estimate, a closed die to 300 MPa (its three quantities), a uniaxial test."""
    x = map_only.centre_linearisation()[0]
    card = card_at(dict(zip(("R", "alpha"), x)))
    lo, hi = transition_preloads(card, "brazilian")["range"]
    P = round(math.sqrt(lo * hi))
    braz = [LabTest("brazilian", P, NAN, NAN, "strength_MPa", NAN, NAN, 0)]
    die = [LabTest("closed_die", NAN, 300.0, NAN, q, NAN, NAN, 0)
           for q in ("radial_stress_MPa", "density_g_cm3", "residual_radial_stress_MPa")]
    uni = [LabTest("uniaxial", 300.0, NAN, NAN, "strength_MPa", NAN, NAN, 0)]
    cands = [Candidate("+ brazilian", braz, "brazilian"), Candidate("+ closed die", die, "closed_die"),
             Candidate("+ uniaxial", uni, "uniaxial")]
    out = design_table(map_only, card_at, precision={"R": 1.0, "alpha": 0.2}, candidates=cands)
    rows = {r["data"].split(",")[0]: r for r in out["rows"]}
    return {"out": out, "rows": rows, "x": x, "braz": braz, "die": die, "P": P, "range": (lo, hi)}


def test_transition_range_is_where_the_brazilian_peak_is_on_the_arc():
    """At the ring card's (R, alpha): the range's lower end is the too-weak bound of the model,
    preload pa* + R (d + pa* tan beta) with pa* the cap corner's (constant d, beta, R here), and the
    simulated peak inside the range lies on the transition arc, above it on the shear line."""
    from capfit.labtests import simulate_details

    card = load_material(CARD)
    lo, hi = transition_preloads(card, "brazilian")["range"]
    row = {"exx": -0.1, "eyy": 0.0, "ezz": 0.0, "pb": 100.0}         # pa* does not depend on the state here
    pa_star = corner_pa(card, "brazilian", row)
    rho = card.fill_density
    tb = math.tan(math.radians(card.parameter("beta", rho)))
    need = pa_star + card.parameter("R", rho) * (card.parameter("d", rho) + pa_star * tb)
    print(f"\ntransition range of the ring's Brazilian disc: {lo:.4g}-{hi:.4g} MPa; too-weak bound {need:.4g} MPa")
    assert lo == pytest.approx(need, rel=3e-3)
    inside = simulate_details(card, [LabTest("brazilian", P, NAN, NAN, "strength_MPa", NAN, 1.0, 0)
                                     for P in (1.05 * lo, math.sqrt(lo * hi), 0.97 * hi, 1.03 * hi)])
    assert [d["surface"] for d in inside] == ["transition"] * 3 + ["shear"]


def test_brazilian_on_the_transition_arc_separates_alpha_from_the_map(design, map_only):
    """map + the Brazilian disc against the map alone: the design's reduction of alpha's
    half-width equals the one computed here (Sherman-Morrison on the map's information and the
    disc's sensitivity row), and it is large, since the disc's alpha/R ratio differs from 5."""
    rows, x = design["rows"], design["x"]
    J = map_only.centre_linearisation()[2]
    I_map = J.T @ J
    s = sensitivity_rows(x, with_sigma(design["braz"], x))[0]
    C = np.linalg.inv(I_map)
    Cs = C @ s
    var_new = C[1, 1] - Cs[1] ** 2 / (1.0 + s @ Cs)
    expected = math.sqrt(C[1, 1] / var_new)
    got = rows["configured data"]["half_width"]["alpha"] / rows["+ brazilian"]["half_width"]["alpha"]
    ratio = s[1] / s[0]
    print(f"\nBrazilian after {design['P']} MPa (range {design['range'][0]:.4g}-{design['range'][1]:.4g}): "
          f"alpha/R sensitivity ratio {ratio:.3f}; alpha half-width map alone "
          f"{rows['configured data']['half_width']['alpha']:.4g}, with the disc "
          f"{rows['+ brazilian']['half_width']['alpha']:.4g}: factor {got:.4g} (computed {expected:.4g})")
    assert got == pytest.approx(expected, rel=1e-6)
    assert abs(ratio) > 5.5 and expected > 10.0
    # the precision {R: 1, alpha: 0.2} is met by map + disc (one addition) and not by the map
    assert not rows["configured data"]["meets"] and rows["+ brazilian"]["meets"]
    assert design["out"]["smallest"].startswith("+ brazilian")


def test_closed_die_does_not_separate_R_from_alpha(design, map_only):
    """map + closed die: each die quantity moves 5.0 times more with alpha than with R, like the
    map, so the predicted correlation of R and alpha (computed here from the information) stays
    near -1 (|r| > 0.95), and alpha stays undetermined next to what the disc gives."""
    rows, x = design["rows"], design["x"]
    S = sensitivity_rows(x, with_sigma(design["die"], x))
    ratios = S[:, 1] / S[:, 0]
    J = map_only.centre_linearisation()[2]
    C = np.linalg.inv(J.T @ J + S.T @ S)
    r_expected = C[0, 1] / math.sqrt(C[0, 0] * C[1, 1])
    r_die = rows["+ closed die"]["correlation"]["R,alpha"]
    r_braz = rows["+ brazilian"]["correlation"]["R,alpha"]
    print(f"\nclosed die to 300 MPa: alpha/R ratios {np.round(ratios, 3).tolist()}; correlation of R and alpha "
          f"{r_die:.5f} (computed {r_expected:.5f}), with the Brazilian disc instead {r_braz:.4f}")
    assert np.all(np.abs(ratios - 5.0) < 0.05)
    assert r_die == pytest.approx(r_expected, abs=1e-9)
    assert abs(r_die) > 0.95 and abs(r_braz) < abs(r_die)
    # and alpha's half-width stays far wider than with the disc, though the die's rows are far more precise
    assert rows["+ closed die"]["half_width"]["alpha"] > 10 * rows["+ brazilian"]["half_width"]["alpha"]


def test_refused_candidate_is_reported_with_its_reason(design):
    """A uniaxial test on the ring card (tan beta = 4.37 >= 3) is not a row but a 'not possible'
    entry naming the reason; the built-in candidates refuse it before simulating, and list the
    Brazilian discs at preloads inside the transition range and one on the shear line."""
    refused = {r["data"]: r["reason"] for r in design["out"]["not_possible"]}
    assert set(refused) == {"+ uniaxial"}
    assert refused["+ uniaxial"].startswith("not possible for this card: a uniaxial test cannot fail")
    assert "tan(beta) = 4.366 >= 3" in refused["+ uniaxial"]
    assert not any(r["data"].startswith("+ uniaxial") for r in design["out"]["rows"])

    card = load_material(CARD)
    cands, not_possible, transition = builtin_candidates(card)
    assert [r["data"] for r in not_possible] == ["+ uniaxial strength test (any preload)"]
    assert "tan(beta) = 4.366 >= 3" in not_possible[0]["reason"]
    lo, hi = transition["brazilian"]["range"]
    braz = [c.tests[0].preload for c in cands if c.group == "brazilian"]
    n = len(TRANSITION_FRACTIONS)
    assert len(braz) == n + 1 and all(lo < P < hi for P in braz[:n]) and braz[n] > hi
    assert {c.group for c in cands} == {"constant_p_shear", "triaxial", "closed_die", "brazilian"}
    die = [c for c in cands if c.group == "closed_die"]
    assert all(len(c.tests) == 3 for c in die)


def test_the_candidate_grids_scale_with_the_parts_compaction_pressure():
    """The shear and closed-die grids and the shear sigma were chosen for the bundled ring (pb 481 MPa
    at its 6.4 g/cm3): the ring gets them unchanged, a part compacted at a third of that pressure gets
    them scaled to round numbers (an iron grid of 200-400 MPa pre-compactions is out of a tablet's reach)."""
    from capfit.estimate.design import CANDIDATE_DIE_PRESSURES, CANDIDATE_PRELOADS, scaled
    from solver.fe.case import load_case

    ring = load_case(ROOT / "config" / "cases" / "ring.yaml")
    assert ring.part_density == pytest.approx(6.4, rel=1e-12)
    pressure = ring.material.pb_at_density(ring.part_density)
    assert pressure == pytest.approx(481.2, abs=0.05)
    assert scaled(CANDIDATE_PRELOADS, pressure) == CANDIDATE_PRELOADS
    assert scaled(CANDIDATE_DIE_PRESSURES, pressure) == CANDIDATE_DIE_PRESSURES
    tablet, _, _ = builtin_candidates(ring.material, pressure=150.0)
    shear = [c.tests[0] for c in tablet if c.tests[0].kind == "constant_p_shear"]
    assert sorted({t.preload for t in shear}) == [60.0, 100.0, 120.0]
    assert max(t.pressure for t in shear) == 30.0 and {t.sigma for t in shear} == {1.0}
    die = sorted({c.tests[0].pressure for c in tablet if c.tests[0].kind == "closed_die"})
    assert die == [30.0, 100.0, 200.0]
