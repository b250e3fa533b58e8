"""The input-validation toolkit (solver.validation) and its consumers: one policy, one message format.

Consumers: the material card, the FE case (and the prismatic geometry it reads), the loading
path of the material-point driver, the micrograph measurement plan, the CSV cells of lab-test
sheets and press records.
"""
from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from solver.validation import Range, Validator, interval, key_path, name_value_pairs


class Bad(ValueError):
    pass


V = Validator("in.yaml", Bad)


def message(fn, *args, **kw) -> str:
    with pytest.raises(Bad) as err:
        fn(*args, **kw)
    return str(err.value)


# ---- the primitives --------------------------------------------------------------------------
@pytest.mark.parametrize("args, text", [
    ((0.0, 1.0), "[0, 1]"),
    ((0.0, 1.0, True, False), "(0, 1]"),
    ((0.0, 1.0, False, True), "[0, 1)"),
    ((0.0, math.inf), "[0, inf)"),
    ((0.0, math.inf, False, False), "[0, inf)"),      # an infinite end is open even when not asked
    ((-math.inf, 0.5, False, False), "(-inf, 0.5]"),
    ((-math.inf, math.inf), "(-inf, inf)"),
    ((1, 10**9), "[1, 1000000000]"),                  # integers written out
    ((0.778, 1.0), "[0.778, 1]"),
])
def test_interval_text(args, text):
    assert interval(*args) == text


def test_open_and_closed_ends():
    assert V.number("k", 0.0, 0.0, 1.0) == 0.0 and V.number("k", 1.0, 0.0, 1.0) == 1.0
    assert message(V.number, "k", 0.0, 0.0, 1.0, lo_open=True) == "in.yaml: key 'k': must lie in (0, 1] (got 0)"
    assert message(V.number, "k", 1.0, 0.0, 1.0, hi_open=True) == "in.yaml: key 'k': must lie in [0, 1) (got 1)"
    assert message(V.number, "k", -1e-12, 0.0, unit="mm") == "in.yaml: key 'k': must lie in [0, inf) mm (got -1e-12)"
    assert V.number("k", 1e300, 0.0) == 1e300                                   # no hidden upper bound


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_nan_and_infinities_are_refused(value):
    msg = message(V.number, "k", value, 0.0, 1.0, unit="MPa")
    assert msg == f"in.yaml: key 'k': must be a finite number in [0, 1] MPa (got {value!r})"


@pytest.mark.parametrize("value", ["1.5", "2e5", "abc", ""])
def test_text_is_not_a_number(value):
    msg = message(V.number, "k", value, 0.0, 10.0)
    assert msg.startswith(f"in.yaml: key 'k': must be a finite number in [0, 10] (got {value!r}, text: ")
    assert "write 2.0e+5" in msg
    assert message(V.integer, "n", "3", 1, 10).startswith("in.yaml: key 'n': must be an integer in [1, 10] (got '3', text")


def test_an_integer_in_exponent_form_is_told_its_digits():
    """An integer key given 2e5 (text in YAML 1.1) is told to write 200000, not 2.0e+5 (a float, which
    the integer check then refused)."""
    msg = message(V.integer, "mesh.max_elements", "2e5", 1, 10**9)
    assert msg.endswith("(got '2e5', text: write an integer's digits unquoted, 200000)"), msg
    assert "2.0e+5" not in msg
    assert message(V.integer, "n", "2.5", 1, 10).endswith("(got '2.5', text: write an integer's digits unquoted)")


@pytest.mark.parametrize("value", [True, False])
def test_booleans_are_not_numbers(value):
    assert message(V.number, "k", value) == f"in.yaml: key 'k': must be a finite number (got {value})"
    assert message(V.integer, "n", value, 0, 1) == f"in.yaml: key 'n': must be an integer in [0, 1] (got {value})"
    assert V.boolean("b", value) is value
    assert message(V.boolean, "b", 1) == "in.yaml: key 'b': must be true or false (got 1)"


def test_integers():
    assert V.integer("n", 7, 1) == 7
    assert message(V.integer, "n", 2.0, 1) == "in.yaml: key 'n': must be an integer in [1, inf) (got 2.0)"
    assert message(V.integer, "n", 0, 1, 100) == "in.yaml: key 'n': must lie in [1, 100] (got 0)"


def test_nested_key_paths():
    assert key_path("material", "hardening", "pb", 3) == "material.hardening.pb[3]"
    assert key_path("columns", 0, "motion", "upper", "z") == "columns[0].motion.upper.z"
    table = {"pb": [10.0, 20.0, 30.0, -1.0], "ev_pl": [0.0, 0.1, 0.2, 0.3]}
    msg = message(V.table, "material.hardening", table, "pb", "ev_pl", Range(0.0, math.inf, True, unit="MPa"))
    assert msg == "in.yaml: key 'material.hardening.pb[3]': must lie in (0, inf) MPa (got -1)"
    assert message(V.mapping, "a.b", {"c": 1, "x": 2}, ("c",)) == \
        "in.yaml: key 'a.b.x': unknown key; allowed keys are c"
    assert message(V.pair, "r", [1.0, "2"], "mm").startswith("in.yaml: key 'r[1]': must be a finite number in mm")


def test_tables_and_pairs():
    assert V.table("t", {"x": [0, 1], "y": [3, 4]}, "x", "y") == ((0.0, 1.0), (3.0, 4.0))
    assert message(V.table, "t", {"x": [1, 0], "y": [3, 4]}, "x", "y") == \
        "in.yaml: key 't.x': must be strictly increasing (got [1.0, 0.0])"
    assert message(V.table, "t", {"x": [0, 1], "y": [3]}, "x", "y") == \
        "in.yaml: key 't': x and y must have equal length (2 != 1)"
    assert message(V.table, "t", {"x": [0]}, "x", "y") == "in.yaml: key 't.y': is required"
    assert V.pair("p", [2, 1]) == (2.0, 1.0)
    assert message(V.pair, "p", [2, 1], increasing=True) == "in.yaml: key 'p': needs high > low (got [2, 1])"
    assert message(V.pair, "p", [1]) == "in.yaml: key 'p': must be a pair [low, high] of numbers (got [1])"


# ---- the consumers: the cases that had drifted behave the same now ---------------------------
TEXT = "(got '1.5', text: write numbers unquoted"
ROOT = Path(__file__).resolve().parents[1]


def card_with(**changes):
    """The ring's card (config/ring-material.yaml) as a mapping, some keys replaced."""
    return {**yaml.safe_load((ROOT / "config" / "ring-material.yaml").read_text()), **changes}


def test_card_refuses_text_and_writes_infinite_bounds_open():
    from solver.card import CardError, load_material

    with pytest.raises(CardError) as err:
        load_material(card_with(E="1.5"), source="card.yaml")
    assert str(err.value).startswith(f"card.yaml: key 'E': must be a finite number in (0, inf) MPa {TEXT}")


def _ring_case():
    data = yaml.safe_load((ROOT / "config" / "cases" / "ring.yaml").read_text())
    data["material"] = str(ROOT / "config" / "ring-material.yaml")
    return data


def test_case_writes_infinite_bounds_as_the_card_does():
    """The case wrote (0, inf] where the card wrote (0, inf); both write (0, inf) now."""
    from solver.card import CardError, load_material
    from solver.fe.case import CaseError, load_case

    data = _ring_case()
    data["mesh"] = {"size": 0.0}
    with pytest.raises(CaseError) as case_err:
        load_case(data, source="case.yaml")
    with pytest.raises(CardError) as card_err:
        load_material(card_with(E=0.0), source="card.yaml")
    assert str(case_err.value) == "case.yaml: key 'mesh.size': must lie in (0, inf) mm (got 0)"
    assert str(card_err.value) == "card.yaml: key 'E': must lie in (0, inf) MPa (got 0)"
    data["mesh"] = {"size": "1.5"}
    with pytest.raises(CaseError) as case_err:
        load_case(data, source="case.yaml")
    assert str(case_err.value).startswith(f"case.yaml: key 'mesh.size': must be a finite number in (0, inf) mm {TEXT}")


def test_prismatic_geometry_refuses_text_like_the_case():
    from solver.fe3d.geometry import read_geometry

    def fail(key, msg):
        raise Bad(f"{key}: {msg}")

    outline = {"outline": {"polygon": [[0, 0], ["1.5", 0], [0, 1]]}}
    assert message(read_geometry, outline, 1, fail).startswith(
        f"outline.polygon[1][0]: must be a finite number in mm {TEXT}")


def test_driver_path_refuses_text_like_the_card(tmp_path):
    from solver.driver import PathError, load_path

    f = tmp_path / "path.yaml"
    f.write_text(yaml.safe_dump([{"steps": 2, "stress": {"zz": "1.5"}}]))
    with pytest.raises(PathError) as err:
        load_path(f)
    assert str(err.value).startswith(f"{f}: segment 1: key 'stress.zz': must be a finite number in MPa {TEXT}")


def _plan(tmp_path, **measurement):
    base = {"theoretical_density": 7.85, "specimens": {"A": {"origin": [7.35, 15.5], "axes": [1, -1]}}}
    f = tmp_path / "case.yaml"
    f.write_text(yaml.safe_dump({"measurement": {**base, **measurement}}))
    return f


def test_manifest_plan_refuses_text_like_the_card(tmp_path):
    """The plan read '1.5' as 1.5 (float(value)); the card refused it.  Both refuse it now."""
    from capfit.measure.manifest import ManifestError, read_plan

    assert read_plan(_plan(tmp_path, tolerance=0.5)).tolerance == 0.5
    f = _plan(tmp_path, tolerance="1.5")
    with pytest.raises(ManifestError) as err:
        read_plan(f)
    assert str(err.value).startswith(f"{f}: key 'measurement.tolerance': must be a finite number in (0, 10] mm {TEXT}")


@pytest.mark.parametrize("measurement, expected", [
    # bool("no") was True: a swap nobody asked for
    ({"specimens": {"A": {"origin": [0, 0], "swap": "no"}}},
     "key 'measurement.specimens.A.swap': must be true or false (got 'no')"),
    # int(1.5) was 1 photo column dropped
    ({"edges": {"r": [0, 1], "z": [0, 1]}, "exclude": {"columns": 1.5}},
     "key 'measurement.exclude.columns': must be an integer in [0, 100] (got 1.5)"),
    ({"theoretical_density": True}, "key 'measurement.theoretical_density': must be a finite number in (0, 30] g/cm3 "
                                    "(got True)"),
    ({"edges": {"r": [2, 1], "z": [0, 1]}}, "key 'measurement.edges.r': needs high > low (got [2, 1])"),
])
def test_manifest_plan_follows_the_shared_policy(tmp_path, measurement, expected):
    from capfit.measure.manifest import ManifestError, read_plan

    f = _plan(tmp_path, **measurement)
    with pytest.raises(ManifestError) as err:
        read_plan(f)
    assert str(err.value) == f"{f}: {expected}"


def test_csv_cells_write_ranges_as_the_yaml_inputs_do():
    """A CSV cell is text and is parsed; its range reads like a YAML key's: (0, inf), not '> 0'."""
    from capfit.csv_rows import number

    assert number({"c": "2.5"}, "c", "f.csv, line 2", Bad, lo_open=True) == 2.5
    assert message(number, {"c": "0"}, "c", "f.csv, line 2", Bad, lo_open=True) == \
        "f.csv, line 2, column c: 0 outside (0, inf)"
    assert message(number, {"c": "nan"}, "c", "f.csv, line 2", Bad, 0.0, 1.0) == \
        "f.csv, line 2, column c: nan outside [0, 1]"


def test_name_value_pairs_of_the_command_line_and_the_run_keys():
    from capfit.workflow_io import parse_point, point_string

    assert name_value_pairs(["R=0.5", " alpha =1e-2", "R=0.75", "tag=a=b"], "--set") == {
        "R": "0.75", "alpha": "1e-2", "tag": "a=b"}
    assert name_value_pairs(None, "--set") == {}
    for bad in ("R", "=0.5", " =1"):
        with pytest.raises(ValueError, match=rf"--start {bad!r}: expected NAME=VALUE"):
            name_value_pairs(["R=1", bad], "--start")
    point = {"alpha": 0.09, "R": 0.88}
    assert parse_point(point_string(point)) == point
    with pytest.raises(ValueError, match="design point 'R=0.88@alpha'.*'alpha': expected NAME=VALUE"):
        parse_point("R=0.88@alpha")
