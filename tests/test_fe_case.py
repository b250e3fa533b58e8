"""The case file: shipped cases, derived values, and a clear error for every kind of bad input."""
import copy
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from solver.card import CardError
from solver.fe.case import CaseError, FrictionTable, load_case

ROOT = Path(__file__).resolve().parents[1]
RING = ROOT / "config" / "cases" / "ring.yaml"
HUB = ROOT / "config" / "cases" / "hub.yaml"


def ring_dict():
    data = yaml.safe_load(RING.read_text())
    data["material"] = str(ROOT / "config" / "ring-material.yaml")
    return data


def test_ring_is_the_seed_ring():
    case = load_case(RING)
    (col,) = case.columns
    # OD 22.4, ID 14.7 mm; 31.0 mm fill pressed to 15.5 mm, double action
    assert (col.r0, col.r1) == (14.7 / 2, 22.4 / 2)
    assert (col.fill_lo, col.fill_hi) == (0.0, 31.0)
    assert col.final_hi - col.final_lo == 15.5
    assert col.final_lo - col.fill_lo == col.fill_hi - col.final_hi      # equal strokes
    assert col.compression_ratio == 2.0
    assert case.core_rod and case.process == "double" and not case.unloading
    assert case.friction.die == case.friction.core_rod == 0.17 and case.friction.punch == "tied"
    assert case.material.fill_density == 3.2 and case.material.ev_pl0 == 0.01
    assert case.punch_names == ("lower_0", "upper_0")
    # fill volume by hand: pi (11.2^2 - 7.35^2) 31
    assert math.isclose(case.fill_volume, math.pi * (11.2 ** 2 - 7.35 ** 2) * 31.0, rel_tol=1e-14)
    assert case.source == str(RING)


def test_hub_levels_from_compression_ratio():
    case = load_case(HUB)
    assert len(case.columns) == 3 and case.process == "double"
    # by hand: fill height 2.1 x final height, centred on the final mid-height (double action)
    expected = [(-6.6, 18.6), (0.25, 10.75), (-3.95, 14.95)]
    for c, (lo, hi) in zip(case.columns, expected):
        assert math.isclose(c.compression_ratio, 2.1, rel_tol=1e-12)
        assert math.isclose(c.fill_lo, lo, abs_tol=1e-12) and math.isclose(c.fill_hi, hi, abs_tol=1e-12)
    hub = case.columns[0]
    assert math.isclose(hub.lower_z(0.25), -6.6 + 6.6 * 0.25, rel_tol=1e-12)
    assert np.allclose(case.punch_z("upper_2", np.array([0.0, 0.5, 1.0])), [14.95, 12.475, 10.0], rtol=1e-12)
    assert math.isclose(case.fill_volume / case.final_volume, 2.1, rel_tol=1e-12)


def test_roundtrip_to_dict():
    for path in (RING, HUB):
        case = load_case(path)
        again = load_case(copy.deepcopy(case.to_dict()))
        assert again.columns == case.columns and again.friction == case.friction
        assert again.mesh == case.mesh and again.increments == case.increments
        assert again.material.to_dict() == case.material.to_dict()


def test_compression_ratio_derives_fill():
    data = ring_dict()
    col = data["columns"][0]
    del col["fill"]
    col["compression_ratio"] = 2.0
    c = load_case(data).columns[0]
    assert (c.fill_lo, c.fill_hi) == (0.0, 31.0)        # double: mid-height 15.5 stays
    data["process"] = "single"
    col["final"] = [0.0, 15.5]
    c = load_case(data).columns[0]
    assert (c.fill_lo, c.fill_hi) == (0.0, 31.0)        # single: lower punch stays at 0


def test_defaults_and_friction_table():
    data = ring_dict()
    data["friction"] = {"die": {"relative_density": [0.4, 0.8], "mu": [0.2, 0.1]}, "core_rod": 0.1}
    case = load_case(data)
    assert isinstance(case.friction.die, FrictionTable)
    assert case.friction.mu("die", 0.6) == pytest.approx(0.15, rel=1e-14)
    assert case.friction.mu("die", 0.9) == 0.1 and case.friction.mu("die", 0.1) == 0.2   # held at ends
    assert case.friction.mu("core_rod", np.array([0.5, 0.7])).tolist() == [0.1, 0.1]
    assert case.friction.punch == "tied" and case.friction.side == case.friction.die
    assert case.increments.tolerances.force == 5e-3 and case.time_limit_s is None
    assert case.mesh.grading_r == case.mesh.grading_z == 1.0


def test_inline_material():
    data = ring_dict()
    data["material"] = yaml.safe_load((ROOT / "config" / "ring-material.yaml").read_text())
    assert load_case(data).material.fill_density == 3.2


def _err(data, *words):
    with pytest.raises(CaseError) as info:
        load_case(data, source="case.yaml")
    msg = str(info.value)
    assert msg.startswith("case.yaml: "), msg
    for w in words:
        assert w in msg, (w, msg)
    return msg


def mutate(fn):
    data = ring_dict()
    fn(data)
    return data


@pytest.mark.parametrize("change, words", [
    (lambda d: d.update(colums=[]), ["'colums'", "unknown key", "columns"]),
    # a prismatic part's keys without geometry: prismatic say what is missing
    (lambda d: d.update(holes=[]), ["'holes'", "unknown key", "needs 'geometry: prismatic'"]),
    (lambda d: d.pop("mesh"), ["'mesh'", "required"]),
    (lambda d: d.update(process="triple"), ["'process'", "single, double, tables"]),
    (lambda d: d.update(core_rod="yes"), ["'core_rod'", "true or false"]),
    (lambda d: d["columns"][0].update(r=[11.2, 7.35]), ["columns[0].r", "high > low"]),
    (lambda d: d["columns"][0].update(r=[7.35]), ["columns[0].r", "pair"]),
    (lambda d: d["columns"][0].update(fill=[0.0, "31"]), ["columns[0].fill", "number"]),
    (lambda d: d["columns"][0].update(final=[0.0, 40.0]), ["columns[0].final", "exceeds the fill height"]),
    (lambda d: d["columns"][0].update(compression_ratio=2.0), ["compression_ratio", "not both"]),
    (lambda d: d["columns"][0].pop("final"), ["columns[0].final", "required"]),
    (lambda d: d["columns"][0].update(rr=1), ["columns[0].rr", "unknown key"]),
    (lambda d: d["columns"][0].update(motion={"upper": {"time": [0, 1], "z": [31, 23.25]}}),
     ["columns[0].motion", "process: tables"]),
    (lambda d: d["friction"].update(die=1.5), ["friction.die", "[0, 1]", "1.5"]),
    (lambda d: d["friction"].update(die=-0.1), ["friction.die", "[0, 1]"]),
    (lambda d: d["friction"].update(punch="glued"), ["friction.punch", "'tied'"]),
    (lambda d: d["friction"].update(die={"relative_density": [0.8, 0.4], "mu": [0.1, 0.2]}),
     ["friction.die.relative_density", "increasing"]),
    (lambda d: d["friction"].update(die={"relative_density": [0.4], "mu": [0.1, 0.2]}),
     ["friction.die", "equal length"]),
    (lambda d: d.update(mesh={"size": 0}), ["mesh.size", "(0, inf) mm (got 0)"]),
    (lambda d: d.update(mesh={"size": 0.5, "grading": 0.5}), ["mesh.grading", "[1, 10]"]),
    (lambda d: d.update(mesh={"size": 0.5, "grading": {"x": 2}}), ["mesh.grading.x", "unknown key"]),
    (lambda d: d.update(increments={"initial": 0.1, "maximum": 0.05}), ["increments", "minimum <= initial"]),
    (lambda d: d.update(increments={"max_newton": 0}), ["increments.max_newton", "[1, 100]"]),
    (lambda d: d.update(increments={"max_increments": 2.5}), ["increments.max_increments", "integer"]),
    (lambda d: d.update(increments={"tolerances": {"force": 0}}), ["increments.tolerances.force", "(0, 1]"]),
    (lambda d: d.update(time_limit_s=-1), ["time_limit_s", "(0, inf) s (got -1)"]),
    (lambda d: d.update(unloading=1), ["'unloading'", "true or false"]),
    (lambda d: d.update(core_rod=False), ["columns[0].r", "r = 0"]),
    (lambda d: d.update(material="no-such-card.yaml"), ["'material'", "no-such-card.yaml", "not found"]),
    (lambda d: d.update(material=3), ["'material'", "path or an inline card"]),
])
def test_bad_case_is_named(change, words):
    _err(mutate(change), *words)


def test_single_action_keeps_lower_punch():
    _err(mutate(lambda d: d.update(process="single")), "columns[0].final", "single action", "fill[0] = 0")


def test_solid_part_rules():
    data = mutate(lambda d: d.update(core_rod=False))
    data["columns"][0]["r"] = [0.0, 11.2]
    data["friction"] = {"die": 0.17, "punch": "tied"}
    assert load_case(data).columns[0].r0 == 0.0
    assert load_case(load_case(data).to_dict()).friction == load_case(data).friction    # round trip
    data["friction"]["core_rod"] = 0.1
    _err(data, "friction.core_rod", "core_rod is false")
    data = mutate(lambda d: d["columns"][0].update(r=[0.0, 11.2]))
    _err(data, "columns[0].r", "core_rod: true", "> 0 mm")


def _two_columns(**upper):
    data = ring_dict()
    data["columns"] = [{"r": [5.0, 8.0], "fill": [0.0, 30.0], "final": [7.5, 22.5]},
                       {"r": [8.0, 12.0], "fill": [0.0, 20.0], "final": [7.5, 17.5], **upper}]
    return data


def test_neighbouring_columns():
    case = load_case(_two_columns())
    assert [c.r0 for c in case.columns] == [5.0, 8.0]
    d = _two_columns()
    d["columns"][1]["r"] = [8.5, 12.0]
    _err(d, "columns[1].r", "must touch", "8")
    # the outer column's upper face overtakes the inner one's: a side face would vanish
    d = _two_columns(final=[7.5, 23.0], fill=[0.0, 29.0])
    _err(d, "columns[1]", "upper punch face", "change their order")
    # lower faces flush at fill, apart at the end: a side face would appear
    d = _two_columns(final=[8.0, 17.5])
    _err(d, "columns[1]", "lower punch face", "change their order")
    # no overlap in z
    d = _two_columns(fill=[31.0, 50.0], final=[32.0, 45.0])
    _err(d, "columns[1]", "does not overlap")


def test_near_flush_levels_are_refused():
    # 0.01 mm apart with mesh size 0.245: a row of 0.01 mm slivers; flush (equal) is fine
    d = _two_columns(fill=[0.01, 20.0], final=[7.51, 17.5])
    _err(d, "columns[1].fill[0]", "0.01 mm from columns[0].fill[0]", "0.01225 mm")
    assert load_case(_two_columns(fill=[0.0, 20.0])).columns[1].fill_lo == 0.0


def test_motion_table_rules():
    d = _two_columns(motion={"upper": {"time": [0.0, 0.5, 1.0], "z": [20.0, 20.0, 17.5]}})
    d["process"] = "tables"
    assert load_case(d).columns[1].upper_z(0.5) == 20.0
    d["columns"][1]["motion"]["upper"]["z"][-1] = 17.0
    _err(d, "columns[1].motion.upper.z", "final[1] = 17.5")
    d["columns"][1]["motion"]["upper"] = {"time": [0.1, 1.0], "z": [20.0, 17.5]}
    _err(d, "columns[1].motion.upper.time", "from 0 (fill) to 1")
    d["columns"][1]["motion"]["upper"] = {"time": [0.0, 0.6, 0.5, 1.0], "z": [20.0, 20, 20, 17.5]}
    _err(d, "columns[1].motion.upper.time", "strictly increasing")
    # crossing checked at the tables' breakpoints, not only at the ends
    d["columns"][1]["motion"]["upper"] = {"time": [0.0, 0.5, 1.0], "z": [20.0, 29.0, 17.5]}
    _err(d, "columns[1]", "change their order")
    d = _two_columns()
    d["process"] = "tables"
    _err(d, "'process'", "no column has a motion table")


def test_case_errors_are_card_errors(tmp_path):
    # the CLI turns CardError into exit code 2; a CaseError must be one
    assert issubclass(CaseError, CardError)
    bad = tmp_path / "bad.yaml"
    bad.write_text("columns: [\n")
    with pytest.raises(CaseError, match="bad.yaml: not valid YAML"):
        load_case(bad)
    with pytest.raises(CaseError, match="cannot read case file"):
        load_case(tmp_path / "missing.yaml")
    # a bad material card names the card's own file
    card = tmp_path / "card.yaml"
    card.write_text((ROOT / "config" / "ring-material.yaml").read_text().replace("R: 0.88", "R: -1"))
    case = tmp_path / "case.yaml"
    case.write_text(RING.read_text().replace("../ring-material.yaml", "card.yaml"))
    with pytest.raises(CardError, match=r"card\.yaml: key 'R'"):
        load_case(case)


# ---- design values that scale a law of the case -------------------------------------------------
def test_hardening_scale_multiplies_the_cap_pressure_of_either_law():
    from solver.fe.case import with_design_values

    ring = load_case(RING)                            # exponential law ev = W (1 - exp(-D pb))
    table = copy.deepcopy(ring.to_dict())
    table["material"]["hardening"] = {"ev_pl": [0.0, 0.3, 0.6, 0.9], "pb": [1.0, 80.0, 250.0, 900.0]}
    for case in (ring, load_case(table)):
        scaled = with_design_values(case, {"hardening_scale": 1.37})
        for ev in (0.05, 0.2, 0.45, 0.7):
            assert scaled.material.pb(ev) == pytest.approx(1.37 * case.material.pb(ev), rel=1e-12)
        assert scaled.friction == case.friction and scaled.material.R == case.material.R


def test_mu_scale_keeps_the_shape_of_a_friction_table():
    from solver.fe.case import with_design_values

    data = copy.deepcopy(load_case(RING).to_dict())
    data["friction"]["die"] = {"relative_density": [0.4, 0.95], "mu": [0.14, 0.07]}
    case = load_case(data)
    out = with_design_values(case, {"mu_scale": 0.8})
    assert isinstance(out.friction.die, FrictionTable)
    assert out.friction.die.relative_density == case.friction.die.relative_density
    assert np.allclose(out.friction.die.mu, [0.112, 0.056], rtol=0, atol=1e-15)
    assert out.friction.core_rod == pytest.approx(0.8 * case.friction.core_rod, rel=1e-15)
    assert out.friction.punch == case.friction.punch       # punch faces are not walls


@pytest.mark.parametrize("values, words", [
    ({"hardening_scale": 0.0}, ["hardening_scale", "must lie in [0.1, 10]"]),
    ({"hardening_scale": float("nan")}, ["hardening_scale"]),
    ({"mu_scale": 6.0}, ["mu_scale", "above 1"]),
    ({"mu_scale": 0.5, "mu": 0.1}, ["mu and mu_scale exclude each other"]),
])
def test_bad_scale_values_are_named(values, words):
    from solver.fe.case import with_design_values

    with pytest.raises(CaseError) as err:
        with_design_values(load_case(RING), values)
    for w in words:
        assert w in str(err.value)


@pytest.mark.parametrize("name, value, error, words", [
    ("R", "0.5", CaseError, ["(design values): key 'R'", "must be a number", "'0.5' of type str"]),
    ("R", " 1.5 ", CaseError, ["key 'R'", "must be a number"]),
    ("mu", "nan", CaseError, ["key 'mu'", "must be a number"]),
    ("hardening_scale", True, CaseError, ["key 'hardening_scale'", "must be a number", "bool"]),
    ("R", float("nan"), CardError, ["key 'R'", "finite number in (0, inf)"]),
    ("alpha", float("inf"), CardError, ["key 'alpha'", "finite number in [0, 0.23"]),
    ("R", -0.5, CardError, ["key 'R'", "must lie in (0, inf)"]),
    ("mu", float("nan"), CaseError, ["key 'mu'", "finite number in [0, 1]", "Coulomb friction"]),
    ("mu", 1.5, CaseError, ["key 'mu'", "must lie in [0, 1]", "(got 1.5)"]),
    ("mu_scale", float("inf"), CaseError, ["key 'mu_scale'", "finite number in [0.1, 10]"]),
    ("hardening_scale", 1e3, CaseError, ["key 'hardening_scale'", "must lie in [0.1, 10]", "factor"]),
])
def test_design_values_are_finite_numbers_in_range(name, value, error, words):
    """Design values follow the inputs' policy (solver.validation): numbers only, finite, in range;
    the message names the value and its allowed range (a card value's is the card's)."""
    from solver.fe.case import with_design_values

    with pytest.raises(error) as err:
        with_design_values(load_case(RING), {name: value})
    assert type(err.value) is error
    for w in words:
        assert w in str(err.value), (w, str(err.value))
    assert with_design_values(load_case(RING), {name: {"mu": 0.3, "mu_scale": 2.0, "hardening_scale": 2.0}.get(
        name, 0.2)}).material is not None       # and a number in range passes
