"""Bad input of every kind a user hands the tools: each refused with a message naming the file and
the key or row, a non-zero exit, no traceback and no output written.

Categories: workflow configs (checked in process by the functions the Snakefile calls, three of
them through Snakemake itself), FE cases, material cards, paths, micrograph manifests and plans,
images, ABAQUS decks, datasets handed to the CLIs, lab-test sheets and press records.  The CLIs run
in process through their ``main``: an exception they do not turn into a message escapes and fails
the test, exactly as it would print a traceback on the command line.
"""
from __future__ import annotations

import copy
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml

from capfit.cli import main as capfit_main
from capfit.config_check import ConfigError, check_config, schema_error
from solver.cli import main as solver_main
from solver.fe.case import STEPS

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = ROOT / "config" / "schema.yaml"
CARD = ROOT / "config" / "ring-material.yaml"
CASE = ROOT / "config" / "tests" / "ring-coarse.yaml"
CONFIG = ROOT / "config" / "tests" / "coarse.yaml"


# ---- resources: good inputs the bad ones are made from --------------------------------------------
@pytest.fixture(scope="module")
def good(tmp_path_factory):
    """A good card, case, result, measured map, micrograph set and deck."""
    base = tmp_path_factory.mktemp("good")
    res = base / "result.nc"
    assert solver_main(["run", str(CASE), "-o", str(res), "--quiet"]) == 0
    photos = base / "photos"
    assert capfit_main(["synth", str(photos), "--field", "6.4 + 0.02*(z - 19)", "--theoretical-density", "7.85",
                        "--r", "7.35", "11.2", "--z", "15.5", "19.5", "--photo", "0.77", "0.8", "--pixels", "64", "64",
                        "--specimens", "A", "B", "--seed", "3"]) == 0
    mp = base / "map.nc"
    assert capfit_main(["measure", str(photos / "manifest.csv"), "--case", str(photos / "case.yaml"),
                        "--order", "2", "-o", str(mp)]) == 0
    deck = base / "deck.inp"
    assert capfit_main(["abaqus", "export", str(CARD), "-o", str(deck)]) == 0
    return {"result": res, "map": mp, "photos": photos, "deck": deck}


def card_dict():
    return yaml.safe_load(CARD.read_text())


def case_dict():
    data = yaml.safe_load(CASE.read_text())
    data["material"] = str(CARD)
    return data


def write_yaml(path: Path, data) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@dataclass
class Bad:
    """A command that must refuse: tool ('capfit' or 'solver'), its argv, words its message must
    contain, and the output it must not write."""
    tool: str
    argv: list
    words: list
    output: Path | None = None


# ---- FE cases (python -m solver run) -----------------------------------------------------------
def _case_edit(edit):
    def build(tmp, good):
        data = case_dict()
        edit(data)
        path = write_yaml(tmp / "bad-case.yaml", data)
        out = tmp / "out.nc"
        return Bad("solver", ["run", str(path), "-o", str(out), "--quiet"], ["bad-case.yaml"], out)
    return build


def _set(path, value):
    def edit(d):
        *head, last = path
        for k in head:
            d = d[k]
        d[last] = value
    return edit


def _drop(*path):
    def edit(d):
        *head, last = path
        for k in head:
            d = d[k]
        del d[last]
    return edit


CASES = {
    "unknown key": (_set(("colums",), []), ["colums", "unknown key"]),
    "no columns": (_drop("columns"), ["columns", "required"]),
    "columns empty": (_set(("columns",), []), ["columns"]),
    "radius reversed": (_set(("columns", 0, "r"), [11.2, 7.35]), ["columns[0].r"]),
    "final taller than fill": (_set(("columns", 0, "final"), [-5.0, 40.0]), ["columns[0].final"]),
    "fill and compression ratio": (_set(("columns", 0, "compression_ratio"), 2.0), ["compression_ratio"]),
    "mesh size zero": (_set(("mesh", "size"), 0.0), ["mesh.size"]),
    "mesh in micrometres": (_set(("mesh", "size"), 0.0007), ["mesh.size", "elements", "max_elements"]),
    "mesh grading below 1": (_set(("mesh", "grading"), 0.5), ["mesh.grading"]),
    "friction negative": (_set(("friction", "die"), -0.1), ["friction.die"]),
    "unknown process": (_set(("process",), "triple"), ["process", "single, double, tables"]),
    "motion without tables": (_set(("columns", 0, "motion"), {"lower": {"time": [0, 1], "z": [0, 7.75]}}),
                              ["columns[0].motion", "process: tables"]),
    "material file missing": (_set(("material",), "no-such-card.yaml"), ["no-such-card.yaml"]),
    "time limit negative": (_set(("time_limit_s",), -1), ["time_limit_s"]),
    "ejection before unloading": (_set(("steps",), ["pressing", "ejection"]), ["steps", "needs unloading before it"]),
    "ejection without a die top": (lambda d: (d.pop("unloading", None), _set(("steps",), list(STEPS))(d)),
                                   ["die_top", "required with the ejection step"]),
    "die top below the fill": (lambda d: (d.pop("unloading", None), _set(("steps",), list(STEPS))(d),
                                          _set(("die_top",), 20.0)(d)), ["die_top", "below the top of the fill"]),
    "solid part with a bore": (_set(("core_rod",), False), ["columns[0].r", "core_rod"]),
    # fill 3.2 g/cm3 pressed 2.6 times is 8.3 g/cm3, past the card's 7.85: a tablet's fill x ratio slip
    "pressed past the theoretical density": (_set(("columns", 0, "final"), [7.75, 19.67]),
                                             ["columns[0]", "8.3", "theoretical density 7.85"]),
    # a hardening table that ends at 4.3 g/cm3 on a ring pressed to 6.4: the card does not cover the part
    "pressed past the hardening table": (_set(("material",), {**card_dict(), "hardening": {
        "pb": [0.1, 50.0], "ev_pl": [card_dict().get("ev_pl0", 0.0), card_dict().get("ev_pl0", 0.0) + 0.3]}}),
                                         ["columns[0]", "6.4", "hardening table", "extend"]),
    # another powder's theoretical density: the ring reaches 6.4 / 20 = 0.32 of it, below d's table
    # E in GPa: a 0.7194 "MPa" prefactor gives 95 MPa at 6.4 g/cm3, below the 481 MPa that compacts it
    "E in GPa": (_set(("material",), {**card_dict(), "E": {"a": 0.7194, "b": 0.7641}}),
                 ["columns[0]", "E is 95", "is E in GPa"]),
    "tables never reached": (_set(("material",), {**card_dict(), "theoretical_density": 20.0, "d": {
        "relative_density": [0.5, 1.0], "value": [5.0, 20.0]}}),
                             ["columns[0]", "relative density of only 0.32", "'d'", "theoretical_density"]),
}


@pytest.mark.parametrize("name", list(CASES))
def test_bad_case(name, tmp_path, good, capsys):
    edit, words = CASES[name]
    bad = _case_edit(edit)(tmp_path, good)
    bad.words += words
    refused(bad, capsys)


# ---- material cards (python -m capfit abaqus export, python -m solver material-point) -----------
CARDS = {
    "R negative": (("R",), -0.2, ["'R'", "(0, inf)"]),
    "alpha above the limit": (("alpha",), 0.5, ["'alpha'", "cos(beta)/sin^2(beta)"]),
    "K below 0.778": (("K",), 0.5, ["'K'", "0.778"]),
    "nu above 0.5": (("nu",), 0.6, ["'nu'"]),
    "beta 90": (("beta",), 90.0, ["'beta'"]),
    "theoretical below fill": (("theoretical_density",), 3.0, ["theoretical_density"]),
    "theoretical density in kg/m3": (("theoretical_density",), 7850.0, ["theoretical_density", "kg/m3"]),
    "unknown key": (("Rr",), 0.8, ["'Rr'", "unknown key"]),
    "hardening not increasing": (("hardening", "pb"), None, ["hardening.pb", "increasing"]),
    "E a string": (("E",), "stiff", ["'E'"]),
}


@pytest.mark.parametrize("name", list(CARDS))
def test_bad_card(name, tmp_path, capsys):
    path, value, words = CARDS[name]
    data = card_dict()
    if path == ("hardening", "pb"):
        data["hardening"] = {"pb": [10.0, 5.0, 20.0], "ev_pl": [0.0, 0.1, 0.2]}
    else:
        data[path[0]] = value
    card = write_yaml(tmp_path / "bad-card.yaml", data)
    out = tmp_path / "card.inp"
    refused(Bad("capfit", ["abaqus", "export", str(card), "-o", str(out)], ["bad-card.yaml", *words], out), capsys)


def test_bad_card_in_the_material_point_driver(tmp_path, capsys):
    data = card_dict()
    data["R"] = 0.0
    card = write_yaml(tmp_path / "bad-card.yaml", data)
    out = tmp_path / "path.csv"
    refused(Bad("solver", ["material-point", "--material", str(card), "--path",
                           str(ROOT / "solver/examples/closed-die-path.yaml"), "-o", str(out)],
                ["bad-card.yaml", "'R'"], out), capsys)


# ---- paths that do not exist or are not what the tool reads ------------------------------------
def _paths():
    missing = "no-such-file"
    return {
        "run: case missing": lambda t, g: Bad("solver", ["run", str(t / f"{missing}.yaml"), "-o", str(t / "o.nc")],
                                              [f"{missing}.yaml"], t / "o.nc"),
        "export: card missing": lambda t, g: Bad("capfit", ["abaqus", "export", str(t / f"{missing}.yaml"), "-o",
                                                            str(t / "o.inp")], [f"{missing}.yaml"], t / "o.inp"),
        "import: deck missing": lambda t, g: Bad("capfit", ["abaqus", "import", str(t / f"{missing}.inp"), "-o",
                                                            str(t / "o.yaml")], [f"{missing}.inp"], t / "o.yaml"),
        "measure: manifest missing": lambda t, g: Bad("capfit", ["measure", str(t / f"{missing}.csv"), "--case",
                                                                 str(g["photos"] / "case.yaml"), "-o", str(t / "m.nc")],
                                                      [f"{missing}.csv"], t / "m.nc"),
        "compare: result missing": lambda t, g: Bad("capfit", ["rsm", "compare", str(t / f"{missing}.nc"), str(g["map"]),
                                                               "--point", "R=0.5", "-o", str(t / "c.json")],
                                                    [f"{missing}.nc", "no such file"], t / "c.json"),
        "compare: map missing": lambda t, g: Bad("capfit", ["rsm", "compare", str(g["result"]), str(t / f"{missing}.nc"),
                                                            "--point", "R=0.5", "-o", str(t / "c.json")],
                                                 [f"{missing}.nc", "no such file"], t / "c.json"),
        "press: result missing": lambda t, g: Bad("capfit", ["press", "simulate", str(ROOT / "data/ring/press_plan.csv"),
                                                             "--result", str(t / f"{missing}.nc")],
                                                  [f"{missing}.nc"]),
        "material point: path missing": lambda t, g: Bad("solver", ["material-point", "--material", str(CARD), "--path",
                                                                    str(t / f"{missing}.yaml"), "-o", str(t / "o.csv")],
                                                         [f"{missing}.yaml"], t / "o.csv"),
    }


PATHS = _paths()


@pytest.mark.parametrize("name", list(PATHS))
def test_bad_path(name, tmp_path, good, capsys):
    refused(PATHS[name](tmp_path, good), capsys)


# ---- datasets: empty, not netCDF, truncated, or the wrong kind ---------------------------------
def _empty(t, g):
    p = t / "empty.nc"
    p.write_bytes(b"")
    return p


def _text(t, g):
    p = t / "notes.nc"
    p.write_text("density, r, z\n6.4, 8, 20\n")
    return p


def _truncated(t, g):
    p = t / "truncated.nc"
    p.write_bytes(g["result"].read_bytes()[:20000])
    return p


def _compare(res, mp, t, words):
    return Bad("capfit", ["rsm", "compare", str(res), str(mp), "--point", "R=0.5", "-o", str(t / "c.json")],
               words, t / "c.json")


def _damaged_inputs(make):
    """The three commands that read a dataset, each given the file ``make`` writes."""
    def result(t, g):
        f = make(t, g)
        return _compare(f, g["map"], t, [f.name])

    def map_(t, g):
        f = make(t, g)
        return _compare(g["result"], f, t, [f.name])

    def press(t, g):
        f = make(t, g)
        return Bad("capfit", ["press", "synth", str(ROOT / "data/ring/press_plan.csv"), "--result", str(f),
                              "--seed", "1", "-o", str(t / "p.csv")], [f.name], t / "p.csv")
    return {"compare, as result": result, "compare, as map": map_, "press synth, as result": press}


def _datasets():
    out = {}
    for label, make in (("empty", _empty), ("text", _text), ("truncated", _truncated)):
        out.update({f"{label} file: {k}": v for k, v in _damaged_inputs(make).items()})
    out["compare: measured map given as the FE result"] = lambda t, g: _compare(
        g["map"], g["map"], t, ["map.nc", "not an FE result"])
    out["compare: FE result given as the map"] = lambda t, g: _compare(
        g["result"], g["result"], t, ["result.nc", "not a measured map"])
    out["synth: field without the variable"] = lambda t, g: Bad(
        "capfit", ["synth", str(t / "photos"), "--field-nc", str(g["map"]), "--variable", "rho", "--theoretical-density",
                   "7.85", "--r", "7.4", "9", "--z", "17", "19"], ["map.nc", "rho"], t / "photos")
    out["press: map given as the FE result"] = lambda t, g: Bad(
        "capfit", ["press", "simulate", str(ROOT / "data/ring/press_record.csv"), "--result", str(g["map"])],
        ["map.nc", "not an FE result"])
    for flag, values, words in (("--r", ["9", "7.4"], ["--r 9 7.4"]), ("--theoretical-density", ["-1"], ["-1", "> 0"]),
                                ("--photo", ["0", "0.5"], ["--photo"])):
        out[f"synth: bad {flag}"] = (lambda flag, values, words: lambda t, g: Bad(
            "capfit", ["synth", str(t / "photos"), "--field", "6.5", "--theoretical-density", "7.85", "--r", "7.4", "9",
                       "--z", "17", "19", flag, *values], words, t / "photos"))(flag, values, words)
    out["abaqus dat: not a dat file"] = lambda t, g: Bad(
        "capfit", ["abaqus", "dat", str(_text(t, g)), "-o", str(t / "sim.nc")], ["notes.nc"], t / "sim.nc")
    return out


DATASETS = _datasets()


@pytest.mark.parametrize("name", list(DATASETS))
def test_bad_dataset(name, tmp_path, good, capsys):
    refused(DATASETS[name](tmp_path, good), capsys)


# ---- micrograph manifests, plans and images (python -m capfit measure) -------------------------
def _photos(tmp, good) -> Path:
    folder = tmp / "photos"
    shutil.copytree(good["photos"], folder)
    return folder


def _measure(folder: Path, tmp: Path, words, *extra) -> Bad:
    out = tmp / "map.nc"
    return Bad("capfit", ["measure", str(folder / "manifest.csv"), "--case", str(folder / "case.yaml"), "--order", "2",
                          "-o", str(out), *extra], words, out)


def _manifest_edit(edit, words):
    def build(tmp, good):
        folder = _photos(tmp, good)
        path = folder / "manifest.csv"
        lines = path.read_text().splitlines()
        path.write_text("\n".join(edit(lines)) + "\n")
        return _measure(folder, tmp, ["manifest.csv", *words])
    return build


def _plan_edit(edit, words):
    def build(tmp, good):
        folder = _photos(tmp, good)
        plan = yaml.safe_load((folder / "case.yaml").read_text())
        edit(plan["measurement"])
        write_yaml(folder / "case.yaml", plan)
        return _measure(folder, tmp, ["case.yaml", *words])
    return build


def _image(pixels, words, extra=()):
    def build(tmp, good):
        from skimage import io

        folder = _photos(tmp, good)
        io.imsave(folder / "A_000.png", pixels, check_contrast=False)
        return _measure(folder, tmp, ["A_000.png", *words], *extra)
    return build


def _garbage_image(tmp, good):
    folder = _photos(tmp, good)
    data = (folder / "A_000.png").read_bytes()
    (folder / "A_000.png").write_bytes(data[: len(data) // 3])
    return _measure(folder, tmp, ["A_000.png", "cannot read image"])


def _column(lines, name, value, row=1):
    head = lines[0].split(",")
    cells = lines[row].split(",")
    cells[head.index(name)] = value
    return lines[:row] + [",".join(cells)] + lines[row + 1:]


MEASURE = {
    "manifest: no width column": _manifest_edit(
        lambda L: [",".join(c for i, c in enumerate(row.split(",")) if i != 4) for row in L], ["width"]),
    "manifest: image missing": _manifest_edit(lambda L: _column(L, "image", "gone.png"), ["gone.png"]),
    "manifest: width negative": _manifest_edit(lambda L: _column(L, "width", "-1"), ["width", "line 2"]),
    "manifest: x not a number": _manifest_edit(lambda L: _column(L, "x", "left"), ["x", "line 2"]),
    "manifest: unknown specimen": _manifest_edit(lambda L: _column(L, "specimen", "Z"), ["Z"]),
    "manifest: empty": _manifest_edit(lambda L: L[:1], ["no photos"]),
    "plan: no specimens": _plan_edit(lambda m: m.pop("specimens"), ["specimens"]),
    "plan: axes not unit": _plan_edit(lambda m: m["specimens"]["A"].update(axes=[2, 1]), ["axes"]),
    "plan: edges reversed": _plan_edit(lambda m: m["edges"].update(r=[9.35, 7.35]), ["edges"]),
    "plan: unknown symmetry": _plan_edit(lambda m: m.update(symmetry=["z_mid"]), ["symmetry"]),
    "image: all black": _image(np.zeros((64, 64), np.uint8), ["no contrast", "all black"]),
    "image: all white": _image(np.full((64, 64), 255, np.uint8), ["no contrast", "all white"]),
    "image: constant grey": _image(np.full((64, 64), 128, np.uint8), ["no contrast"]),
    "image: constant, otsu": _image(np.full((64, 64), 90, np.uint8), ["no contrast"], ("--threshold", "otsu")),
    "image: black, set scope": _image(np.zeros((64, 64), np.uint8), ["no contrast"], ("--scope", "set")),
    "image: too small": _image(np.zeros((4, 4), np.uint8), ["too small"]),
    "image: grey and alpha, all transparent": _image(np.zeros((64, 64, 2), np.uint8), ["leave no powder pixels"]),
    "image: truncated file": _garbage_image,
}


@pytest.mark.parametrize("name", list(MEASURE))
def test_bad_micrographs(name, tmp_path, good, capsys):
    refused(MEASURE[name](tmp_path, good), capsys)


# ---- ABAQUS decks (python -m capfit abaqus import) ---------------------------------------------
def _deck(edit, words):
    def build(tmp, good):
        path = tmp / "bad.inp"
        path.write_bytes(edit(good["deck"].read_bytes()))
        out = tmp / "card.yaml"
        return Bad("capfit", ["abaqus", "import", str(path), "-o", str(out)], ["bad.inp", *words], out)
    return build


def _lines(edit):
    return lambda b: ("\n".join(edit(b.decode().splitlines())) + "\n").encode()


def _replace(old, new):
    return lambda b: b.decode().replace(old, new, 1).encode()


DECKS = {
    "cut after 47 lines": _deck(_lines(lambda L: L[:47]), ["bad.inp:47", "Cap Hardening", "cut short"]),
    "cut mid-number": _deck(lambda b: b[: b.rindex(b"\n") - 6], ["cut short"]),
    "cut mid-number in a table": _deck(lambda b: b[: b.index(b"*Cap Hardening") + 200], ["cut short"]),
    "no material": _deck(_lines(lambda L: [x for x in L if not x.startswith("*Material")]), ["no *Material"]),
    "no cap hardening": _deck(_lines(lambda L: L[: next(i for i, x in enumerate(L) if x.startswith("*Cap Hardening"))]),
                              ["Cap Hardening"]),
    "include": _deck(_replace("\n*Cap Plasticity", "\n*Include, input=cap.inp\n*Cap Plasticity"), ["*INCLUDE"]),
    "not a number": _deck(_replace("0.88, 0.01", "0.88, O.01"), ["must be a number", "O.01"]),
    "dependencies 2": _deck(_replace("*Elastic, dependencies=1", "*Elastic, dependencies=2"), ["DEPENDENCIES=2"]),
    "hardening decreasing": _deck(lambda b: b.decode().replace("\n33.2", "\n1.2", 1).encode(), ["increase"]),
    "R negative in the deck": _deck(_replace("0.88, 0.01", "-0.88, 0.01"), ["'R'"]),
    "missing fill density": _deck(_lines(lambda L: [x for x in L if "fill_density" not in x]), ["fill_density"]),
}


@pytest.mark.parametrize("name", list(DECKS))
def test_bad_deck(name, tmp_path, good, capsys):
    refused(DECKS[name](tmp_path, good), capsys)


def test_deck_ending_in_a_table_without_a_stated_count_is_read_with_a_note(tmp_path, good, capsys):
    """A hand-made deck has no stated row count: it is read, and the note says what cannot be checked."""
    path = tmp_path / "plain.inp"
    path.write_text("".join(l + "\n" for l in good["deck"].read_text().splitlines() if "capfit: rows" not in l))
    assert capfit_main(["abaqus", "import", str(path), "-o", str(tmp_path / "card.yaml")]) == 0
    assert "runs to the end of the file" in capsys.readouterr().err


# ---- lab-test sheets and press records (python -m capfit labtests / press) --------------------
LAB_HEADER = "test,preload_MPa,pressure_MPa,strain,quantity,value,sigma"
SHEETS = {
    "lab: sigma negative": ("labtests", f"{LAB_HEADER}\nconstant_p_shear,300,40,0.01,q_MPa,180,-3", ["line 2", "sigma"]),
    "lab: unknown test": ("labtests", f"{LAB_HEADER}\nhardness,300,40,0.01,q_MPa,180,3", ["line 2", "test"]),
    "lab: pressure above preload": ("labtests", f"{LAB_HEADER}\nconstant_p_shear,300,400,0.01,q_MPa,180,3",
                                    ["line 2", "pressure_MPa"]),
    "lab: missing column": ("labtests", "test,preload_MPa,pressure_MPa,strain,quantity,value\n"
                                        "constant_p_shear,300,40,0.01,q_MPa,180", ["sigma"]),
    "lab: NaN value": ("labtests", f"{LAB_HEADER}\nconstant_p_shear,300,40,0.01,q_MPa,nan,3", ["line 2", "value"]),
    "press: unknown punch": ("press", "punch,displacement_mm,force_kN,sigma_kN\nmiddle_0,2,20,1", ["line 2", "punch"]),
    "press: travel decreasing": ("press", "punch,displacement_mm,force_kN,sigma_kN\nupper_0,3,20,1\nupper_0,2,10,1",
                                 ["line 3", "displacement_mm"]),
    "press: force in newtons": ("press", "punch,displacement_mm,force_N,sigma_kN\nupper_0,2,20000,1", ["force_N"]),
    "press: sigma zero": ("press", "punch,displacement_mm,force_kN,sigma_kN\nupper_0,2,20,0", ["line 2", "sigma_kN"]),
}


@pytest.mark.parametrize("name", list(SHEETS))
def test_bad_sheet(name, tmp_path, good, capsys):
    tool, text, words = SHEETS[name]
    sheet = tmp_path / "sheet.csv"
    sheet.write_text(text + "\n")
    if tool == "labtests":
        argv = ["labtests", "simulate", str(sheet), "--material", str(CARD)]
    else:
        argv = ["press", "simulate", str(sheet), "--result", str(good["result"])]
    refused(Bad("capfit", argv, ["sheet.csv", *words]), capsys)


# ---- workflow configs: the checks the Snakefile runs before any work ---------------------------
def _config_edit(edit):
    cfg = yaml.safe_load(CONFIG.read_text())
    edit(cfg)
    return cfg


def _param(name, **values):
    return lambda c: c["calibration"]["parameters"].setdefault(name, {"lower": 0.01, "upper": 0.2, "start": 0.05}).update(values)


def _cal(**values):
    return lambda c: c["calibration"].update(values)


def _demo(**values):
    return lambda c: c["calibration"]["measurement"]["demo"].update(values)


CONFIGS = {
    "lower a string": (_param("R", lower="low"), ["calibration.parameters.R.lower", "number"]),
    "unknown calibration key": (_cal(paramters={}), ["calibration", "paramters"]),
    "unknown parameter": (_param("Q"), ["calibration.parameters", "Q"]),
    "method unknown": (_cal(method="newton"), ["calibration.method", "newton"]),
    "bounds reversed": (_param("R", lower=1.5, upper=0.01), ["calibration.parameters.R", "lower"]),
    "bounds degenerate": (_param("R", lower=0.5, upper=0.5, start=0.5), ["calibration.parameters.R", "lower"]),
    "start outside bounds": (_param("R", start=2.0), ["calibration.parameters.R.start", "outside"]),
    "R range below 0": (_param("R", lower=-0.5), ["calibration.parameters.R.lower", "'R'"]),
    "alpha range past its limit": (lambda c: (c["calibration"].pop("fixed"), _param("alpha", upper=0.3)(c)),
                                   ["calibration.parameters.alpha.upper", "cos(beta)/sin^2(beta)"]),
    "K range below 0.778": (_param("K", lower=0.5, upper=1.0, start=0.9), ["calibration.parameters.K.lower", "0.778"]),
    "mu range above 1": (_param("mu", lower=0.05, upper=1.5, start=0.1), ["calibration.parameters.mu.upper", "mu"]),
    "fixed value outside the card": (_cal(fixed={"alpha": 0.9}), ["calibration.fixed.alpha", "alpha"]),
    "fixed and calibrated": (_cal(fixed={"R": 0.8}), ["calibration.parameters", "calibration.fixed", "R"]),
    "fe_case missing": (_cal(fe_case="config/cases/nowhere.yaml"), ["calibration.fe_case", "nowhere.yaml"]),
    "fe_case not a case": (_cal(fe_case="config/tests/coarse.yaml"), ["calibration.fe_case", "coarse.yaml"]),
    "objective wrong for method": (_cal(objective="r"), ["calibration.objective", "gauss_newton"]),
    # the schema fills in wls, gauss_newton's: the message said so nowhere (a rerun audit)
    "rsm with the default objective": (_cal(method="rsm"), ["calibration.objective = 'wls' (the schema's default",
                                                             "give calibration.objective", "ssr, r"]),
    # a Snakemake resource is an integer: 0.3 s became --time-limit 0 and every FE job failed
    "FE time limit below a second": (lambda c: c.setdefault("fe", {}).update(time_limit_s=0.3), ["fe.time_limit_s"]),
    "lab tests with rsm": (_cal(method="rsm", objective="ssr", lab_tests="data/ring/lab_tests.csv"),
                           ["calibration.lab_tests", "gauss_newton"]),
    "precision of an uncalibrated parameter": (_cal(precision={"alpha": 0.01}), ["calibration.precision", "alpha"]),
    "precision zero": (_cal(precision={"R": 0}), ["calibration.precision.R"]),
    "manifest without plan": (lambda c: c["calibration"]["measurement"].update(manifest="photos/manifest.csv"),
                              ["calibration.measurement.manifest", "plan"]),
    "manifest file missing": (lambda c: c["calibration"]["measurement"].update(manifest="nope.csv", plan="nope.yaml"),
                              ["calibration.measurement.manifest", "nope.csv"]),
    "region outside the section": (_demo(region={"r": [7.35, 15.0], "z": [15.5, 23.25]}),
                                   ["calibration.measurement.demo.region.r", "11.2"]),
    "region above the part": (_demo(region={"r": [7.35, 11.2], "z": [20, 30]}),
                              ["calibration.measurement.demo.region.z", "23.25"]),
    "truth file missing": (_demo(truth="data/none.nc"), ["calibration.measurement.demo.truth", "none.nc"]),
    "two truths": (_demo(truth_parameters={"R": 0.6}), ["calibration.measurement.demo", "exactly one"]),
    "truth lacks a parameter": (lambda c: (c["calibration"]["measurement"]["demo"].pop("truth"),
                                           _demo(truth_parameters={"alpha": 0.05})(c)),
                                ["truth_parameters", "R"]),
    "truth outside the card": (lambda c: (c["calibration"]["measurement"]["demo"].pop("truth"),
                                          _demo(truth_parameters={"R": -1.0})(c)),
                               ["calibration.measurement.demo.truth_parameters.R = -1", "outside"]),
    "truth mesh in micrometres": (lambda c: (c["calibration"]["measurement"]["demo"].pop("truth"),
                                             _demo(truth_parameters={"R": 0.6}, truth_mesh=0.0007)(c)),
                                  ["truth_mesh", "elements"]),
    "truth mesh with a truth file": (_demo(truth_mesh=0.3), ["truth_mesh", "truth_parameters"]),
    "compare at a step the case does not run": (lambda c: c["calibration"].setdefault("compare", {}).update(at="ejected"),
                                                 ["calibration.compare.at", "ejected", "pressed"]),
    "press plan given as the record": (_cal(press_record="data/ring/press_plan.csv"),
                                       ["calibration.press_record", "press_plan.csv"]),
    "precision as YAML text (1e-2)": (lambda c: c["calibration"]["precision"].update(R="1e-2"),
                                      ["calibration.precision.R", "YAML reads 1e-2 as text", "0.01"]),
    "verification case missing": (lambda c: c["verification"].update(fe_case="hub.yaml"),
                                  ["verification.fe_case", "hub.yaml"]),
    "verification mesh size zero": (lambda c: c["verification"].update(mesh_size=0.0),
                                    ["verification", "mesh_size"]),
    "calibration mesh size in micrometres": (_cal(mesh_size=0.0002), ["calibration.fe_case", "elements"]),
    # 500 "mm" for 0.5 mm: named as the mesh size, not as a fill level too close for it
    "calibration mesh size given in micrometres as mm": (_cal(mesh_size=500.0),
                                                         ["mesh.size", "larger than the part", "micrometres"]),
    # a mesh five times the photos (the bushing on 5 mm with 1 mm photos fitted silently, 6x misfit)
    "mesh much coarser than the photos": (_cal(mesh_size=2.5), ["calibration.fe_case", "mesh.size 2.5 mm",
                                                                "demo.photo", "cannot resolve"]),
    "virtual truth outside the search bounds": (lambda c: (c["calibration"]["measurement"]["demo"].pop("truth"),
                                                           _demo(truth_parameters={"R": 1.8})(c)),
                                                ["demo.truth_parameters.R = 1.8", "calibration.parameters.R [0.01, 1.5]"]),
    "a scale factor out of range": (lambda c: c["calibration"]["parameters"].update(
        hardening_scale={"lower": 0.0, "upper": 2.0, "start": 1.0}), ["hardening_scale", "0.1"]),
    "material test sheet missing": (lambda c: c.update(material_tests={
        "fill_density": 3.2, "theoretical_density": 7.85, "R": 0.8, "alpha": 0.05, "isostatic": "none.csv"}),
        ["material_tests.isostatic", "none.csv"]),
}


def config_problem(cfg) -> str | None:
    """What the Snakefile says before any work (common.smk: schema, defaults, then check_config)."""
    from snakemake.utils import validate

    problem = schema_error(cfg, SCHEMA)
    if problem:
        return problem
    validate(cfg, str(SCHEMA))
    try:
        check_config(cfg)
    except ConfigError as exc:
        return str(exc)
    return None


@pytest.mark.parametrize("name", list(CONFIGS))
def test_bad_config(name, monkeypatch):
    monkeypatch.chdir(ROOT)
    edit, words = CONFIGS[name]
    problem = config_problem(_config_edit(edit))
    assert problem is not None, f"{name}: accepted"
    assert problem.startswith("config ") and all(w in problem for w in words), problem
    assert "\n" not in problem


def test_plan_region_outside_the_section(tmp_path, good, monkeypatch):
    """Real micrographs: the plan's measured region (its edges) must lie in the part's section."""
    monkeypatch.chdir(ROOT)
    folder = _photos(tmp_path, good)
    plan = yaml.safe_load((folder / "case.yaml").read_text())
    plan["measurement"]["edges"]["z"] = [15.5, 30.0]
    write_yaml(folder / "case.yaml", plan)

    def edit(c):
        m = c["calibration"]["measurement"]
        m.pop("demo")
        m.update(manifest=str(folder / "manifest.csv"), plan=str(folder / "case.yaml"))
    problem = config_problem(_config_edit(edit))
    assert problem is not None and "calibration.measurement.plan" in problem and "edges.z" in problem, problem


def test_a_region_in_the_empty_corner_of_a_stepped_section_is_refused(monkeypatch):
    """The hub's levels end at different heights: a region inside the section's bounding box that
    crosses from the hub (z 0-12) into the flange (z 3-8) is refused naming the level it leaves (it
    passed, the virtual experiment made up densities in empty space, and the comparison failed with
    a traceback); the band all three levels share passes."""
    monkeypatch.chdir(ROOT)

    def region(r, z):
        def edit(c):
            c["calibration"]["fe_case"] = "config/cases/hub.yaml"
            c["calibration"]["measurement"]["demo"]["region"] = {"r": r, "z": z}
            c["calibration"]["measurement"]["demo"]["symmetry"] = []
        return edit
    problem = config_problem(_config_edit(region([6.0, 14.0], [2.0, 10.0])))
    assert problem is not None and "calibration.measurement.demo.region" in problem, problem
    assert "at r 10..17 mm the part spans z 3..8 mm" in problem and "hub.yaml" in problem, problem
    assert config_problem(_config_edit(region([5.0, 20.0], [3.0, 8.0]))) is None


def test_good_configs_pass(monkeypatch):
    """The checks refuse nothing the shipped configs ask."""
    monkeypatch.chdir(ROOT)
    for path in [ROOT / "config/config.yaml", *sorted((ROOT / "config/tests").glob("*.yaml"))]:
        cfg = yaml.safe_load(path.read_text())
        if "calibration" not in cfg:      # a case file kept with the test configs
            continue
        assert config_problem(copy.deepcopy(cfg)) is None, path


@pytest.mark.parametrize("name", ["bounds reversed", "region outside the section", "truth mesh in micrometres"])
def test_bad_config_through_snakemake(name, tmp_path):
    """The same checks through Snakemake: one line, exit 1, no traceback, nothing written."""
    wd = tmp_path / "wd"
    wd.mkdir()
    shutil.copy2(ROOT / "Snakefile", wd / "Snakefile")
    for folder in ("workflow", "config", "data"):
        shutil.copytree(ROOT / folder, wd / folder)
    cfg = _config_edit(CONFIGS[name][0])
    write_yaml(wd / "config/tests/bad.yaml", cfg)
    proc = subprocess.run([sys.executable, "-m", "snakemake", "--cores", "1", "--configfile", "config/tests/bad.yaml"],
                          cwd=wd, capture_output=True, text=True, timeout=120)
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0 and "Traceback" not in out and 'File "' not in out, out[-2000:]
    assert "config/tests/bad.yaml" in out and all(w in out for w in CONFIGS[name][1]), out[-2000:]
    assert not (wd / "results").exists()


# ---- the common assertion ----------------------------------------------------------------------
def refused(bad: Bad, capsys):
    main = capfit_main if bad.tool == "capfit" else solver_main
    code = main([str(a) for a in bad.argv])
    err = capsys.readouterr().err
    assert code != 0, f"exit 0 for {bad.argv}"
    assert err.startswith("error: ") and "Traceback" not in err, err
    assert all(w in err for w in bad.words), f"{bad.words} not all in: {err}"
    if bad.output is not None:
        assert not Path(bad.output).exists(), f"{bad.output} written"
