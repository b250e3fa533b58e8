"""Workflow tests that need no finished calibration: inputs refused at start, the material card from
test sheets, the identifiability study's plan, and a held-out virtual lab calibrated end to end.
Split from test_workflow.py so that the two test workers share the runs evenly."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from workflow_helpers import CONFIG, ROOT, RUNS, executed, snakemake, snakemake_cmd, workdir


def test_material_card_from_test_sheets_feeds_the_fe_runs(tmp_path):
    """With material_tests in the config, the card is built from the sheets (a checkpoint) and
    every frozen FE case carries it."""
    wd = workdir(tmp_path / "wd")
    cfg = yaml.safe_load((wd / CONFIG).read_text())
    sheets = ROOT / "tests/data/material_tests"
    cfg["material_tests"] = {"bars": str(sheets / "bars.csv"), "strength": str(sheets / "strength.csv"),
                             "isostatic": str(sheets / "isostatic.csv"), "fill_density": 3.2,
                             "theoretical_density": 7.85, "R": 0.88, "alpha": 0.09, "ev_pl0": 0.01}
    (wd / "config/tests/sheets.yaml").write_text(yaml.safe_dump(cfg))
    cmd = [sys.executable, "-m", "snakemake", "results/coarse/material.yaml", "--cores", "1",
           "--configfile", "config/tests/sheets.yaml"]
    subprocess.run(cmd, cwd=wd, check=True, capture_output=True, timeout=300)
    card = yaml.safe_load((wd / "results/coarse/material.yaml").read_text())
    dry = subprocess.run([sys.executable, "-m", "snakemake", "-n", "--configfile", "config/tests/sheets.yaml"],
                         cwd=wd, capture_output=True, text=True, timeout=300)
    assert dry.returncode == 0, dry.stdout[-3000:] + dry.stderr[-3000:]
    frozen = [yaml.safe_load(p.read_text()) for p in (wd / RUNS).glob("*/case.yaml")]
    assert frozen and all(c["material"]["d"] == card["d"] and c["material"]["E"] == card["E"] for c in frozen)


def _dry_run(wd: Path, *args, config=CONFIG):
    proc = subprocess.run(snakemake_cmd("-n", *args, config=config), cwd=wd, capture_output=True, text=True,
                          timeout=300)
    return proc.returncode, proc.stdout + proc.stderr


def test_identifiability_study_keeps_its_alpha_sweep_with_alpha_fixed(tmp_path):
    """calibration.fixed (alpha 0.09 in the coarse config) must not override the study's alpha values:
    before the fix every study point ran at alpha = 0.09."""
    wd = workdir(tmp_path / "wd")
    code, out = _dry_run(wd, "identifiability")
    assert code == 0, out[-3000:]
    alphas = {float(m) for m in re.findall(r"compare/\w+/R=[0-9.]+@alpha=([0-9.]+)\.json", out)}
    assert {0.01, 0.05, 0.13, 0.17, 0.21} <= alphas, sorted(alphas)


@pytest.mark.parametrize("demo, words", [
    ({"truth_parameters": {"R": 0.6}}, ["exactly one of truth", "truth_parameters"]),
    ({"truth": None, "truth_parameters": {"alpha": 0.05}}, ["truth_parameters lacks R"]),
    ({"truth_mesh": 0.3}, ["truth_mesh goes with truth_parameters"]),
    # photos too large for the map's order-4 polynomial: refused before the truth run, not after it
    ({"photo": [2.0, 1.0]}, ["demo.photo", "0 x 6 after calibration.measurement.exclude", "order 2 needs 3 positions"]),
])
def test_virtual_experiment_truth_refused_at_start(tmp_path, demo, words):
    wd = workdir(tmp_path / "wd")
    cfg = yaml.safe_load((wd / CONFIG).read_text())
    d = cfg["calibration"]["measurement"]["demo"]
    d.update(demo)
    if d.get("truth") is None:
        d.pop("truth", None)
    (wd / "config/tests/bad.yaml").write_text(yaml.safe_dump(cfg))
    code, out = _dry_run(wd, config="config/tests/bad.yaml")
    assert code != 0
    assert all(w in out for w in words), out[-2000:]
    assert "calibration.measurement.demo" in out
    assert not (wd / "results/coarse").exists()


def test_truth_parameters_held_out_recovery(tmp_path):
    """A virtual lab away from the default truth: the workflow computes its own truth (R = 0.6,
    alpha = 0.06) and measures on it, besides the map, the four constant-p shear tests of the
    bundled plan and the press record of both punches (demo.lab_test_plan, demo.press_plan); R and
    alpha are calibrated together, searching on 1.4 mm and finishing on 0.7 mm, and both profile
    intervals cover the truth.  The truth is computed on the case's own 0.7 mm (truth_mesh), so
    that this checks the statistics and the plumbing: on this deliberately coarse ring the
    discretisation error along the R-alpha valley is erratic (noise-free estimates R 0.559 on
    1.4 mm, 0.786 on 0.7 mm, 0.600 on 0.35 mm for a 0.35 mm truth) and the two-mesh allowance does
    not bound it (docs/estimation.md, "Limits")."""
    wd = workdir(tmp_path / "wd")
    cfg = yaml.safe_load((wd / CONFIG).read_text())
    cal = cfg["calibration"]
    d = cal["measurement"]["demo"]
    d.pop("truth")
    d["truth_parameters"] = {"R": 0.6, "alpha": 0.06}
    d["truth_mesh"] = 0.7
    d["lab_test_plan"] = "data/ring/lab_tests_plan.csv"
    d["press_plan"] = "data/ring/press_plan.csv"
    cal.pop("fixed")
    cal["parameters"] = {"R": {"lower": 0.01, "upper": 1.5, "start": 0.5},
                         "alpha": {"lower": 0.01, "upper": 0.22, "start": 0.05}}
    cal["precision"] = {"R": 0.5, "alpha": 0.1}
    cfg.pop("verification")
    (wd / "config/tests/held-out.yaml").write_text(yaml.safe_dump(cfg))
    log = snakemake(wd, "results/coarse/calibration.yaml", config="config/tests/held-out.yaml")
    truth = [o for o in executed(log, "fe_run") if "R=0.6@alpha=0.06/" in o]
    assert len(truth) == 1, "the truth run is one FE job at the truth values"
    assert executed(log, "virtual_lab_tests") and executed(log, "virtual_press_record")
    measured = (wd / "results/coarse/calibration/virtual_lab/lab_tests.csv").read_text().splitlines()
    assert len(measured) == 5 and all(line.split(",")[5] for line in measured[1:]), measured
    cal = yaml.safe_load((wd / "results/coarse/calibration.yaml").read_text())
    for name, value in (("R", 0.6), ("alpha", 0.06)):
        entry = cal["parameters"][name]
        print(f"held-out {name} = {value}:", entry)
        lo, hi = entry["interval_95"]
        assert lo <= value <= hi and lo <= entry["value"] <= hi, entry
    assert cal["lab_tests"]["n"] == 4 and len(cal["lab_tests"]["rows"]) == 4
    assert cal["press_record"]["n"] == 7
    print("determined:", cal["determined"], "evaluations", cal["fe_evaluations"], cal["mesh_check_evaluations"])
    inputs = cal["provenance"]["inputs_sha256"]
    assert any(str(f).endswith("result.nc") for f in inputs)
    assert "results/coarse/calibration/virtual_lab/lab_tests.csv" in inputs
    # which code made it: the solver build of the FE run keys and the calibration package's sources
    from capfit.calibration_record import code_identity

    assert cal["provenance"]["code"] == code_identity()


@pytest.mark.parametrize("demo, words", [
    ({"lab_test_plan": "data/ring/lab_tests_plan.csv"}, ["demo.lab_test_plan", "truth_parameters"]),
    ({"truth_parameters": {"R": 0.6}, "press_plan": "nope.csv"}, ["demo.press_plan", "nope.csv", "no such file"]),
    ({"truth_parameters": {"R": 0.6}, "lab_test_plan": "data/ring/lab_tests.csv", "both": True},
     ["demo.lab_test_plan", "calibration.lab_tests", "keep one"]),
])
def test_virtual_lab_plans_refused_at_start(tmp_path, demo, words):
    wd = workdir(tmp_path / "wd")
    cfg = yaml.safe_load((wd / CONFIG).read_text())
    d = cfg["calibration"]["measurement"]["demo"]
    if demo.pop("both", False):
        cfg["calibration"]["lab_tests"] = "data/ring/lab_tests.csv"
    if "truth_parameters" in demo:
        d.pop("truth")
    d.update(demo)
    (wd / "config/tests/bad.yaml").write_text(yaml.safe_dump(cfg))
    code, out = _dry_run(wd, config="config/tests/bad.yaml")
    assert code != 0 and all(w in out for w in words), out[-2000:]
    assert "Traceback" not in out


@pytest.mark.parametrize("key, text, words", [
    ("lab_tests", "test,preload_MPa,pressure_MPa,strain,quantity,value,sigma\n"
                  "constant_p_shear,300,40,0.01,q_MPa,180,-3", ["lab.csv, line 2, column sigma"]),
    ("lab_tests", None, ["lab.csv", "cannot read"]),
    ("press_record", "punch,displacement_mm,force_kN,sigma_kN\nmiddle_0,2,20,1", ["column punch", "lower_0, upper_0"]),
    ("press_record", "punch,displacement_mm,force_kN,sigma_kN\nupper_0,9,20,1", ["beyond the stroke of upper_0"]),
    # displacements in metres: every reading within the first 5 % of the stroke
    ("press_record", "punch,displacement_mm,force_kN,sigma_kN\nupper_0,0.003,20,1\nupper_0,0.006,40,1",
     ["press.csv, column displacement_mm", "every reading of upper_0", "first 5%", "metres"]),
    # a force in N: 20,000 "kN" on the ring's upper punch is a mean pressure of about 88,000 MPa
    ("press_record", "punch,displacement_mm,force_kN,sigma_kN\nupper_0,2,20000,400",
     ["press.csv, line 2, column force_kN", "MPa", "in kN"]),
    # 700 "kN" on the ring's 224 mm2 is 3100 MPa, 6.5 times the card's cap pressure at 6.4 g/cm3 (481
    # MPa): below the N-for-kN bound, above what wall friction gives (a tablet's MPa typed as kN)
    ("press_record", "punch,displacement_mm,force_kN,sigma_kN\nupper_0,2,700,14",
     ["press.csv, line 2, column force_kN", "times the card's cap pressure", "pressure in MPa"]),
])
def test_bad_lab_tests_and_press_records_refused_at_start(tmp_path, key, text, words):
    wd = workdir(tmp_path / "wd")
    cfg = yaml.safe_load((wd / CONFIG).read_text())
    name = "lab.csv" if key == "lab_tests" else "press.csv"
    if text is not None:
        (wd / name).write_text(text)
    cfg["calibration"][key] = name
    (wd / "config/tests/bad.yaml").write_text(yaml.safe_dump(cfg))
    code, out = _dry_run(wd, config="config/tests/bad.yaml")
    assert code != 0 and f"calibration.{key}" in out and all(w in out for w in words), out[-2000:]
    assert "Traceback" not in out
    assert not (wd / "results/coarse").exists()


def test_photos_outside_the_section_refused_at_start(tmp_path):
    """The measurement plan (where the photos are) is read before any job: a manifest position
    outside the plan's section is refused naming the manifest's line, with no traceback."""
    wd = workdir(tmp_path / "wd")
    photos = wd / "photos"
    photos.mkdir()
    rows = GRID_ROWS + ["A_4.png,A,40.0,0.4,0.77,0.775"]
    (photos / "manifest.csv").write_text("\n".join(rows) + "\n")
    for k in range(5):
        (photos / f"A_{k}.png").write_bytes(b"not read before the measurement")
    (photos / "case.yaml").write_text(yaml.safe_dump({"measurement": {
        "theoretical_density": 7.85, "edges": {"r": [7.35, 11.2], "z": [15.5, 23.25]},
        "specimens": {"A": {"origin": [7.35, 23.25], "axes": [1, -1]}}}}))
    cfg = yaml.safe_load((wd / CONFIG).read_text())
    cfg["calibration"]["measurement"] = {"manifest": "photos/manifest.csv", "plan": "photos/case.yaml", "order": 1}
    (wd / "config/tests/bad.yaml").write_text(yaml.safe_dump(cfg))
    code, out = _dry_run(wd, config="config/tests/bad.yaml")
    assert code != 0 and "calibration.measurement: photos/manifest.csv: line 6: photo centre r=47.35" in out, \
        out[-2000:]
    assert "Traceback" not in out
    assert not (wd / "results/coarse").exists()
    # without edges the part's own section decides (the photo was measured, and the first optimiser step
    # stopped on a traceback naming a map index); one straddling the die wall by more than half too
    (photos / "case.yaml").write_text(yaml.safe_dump({"measurement": {
        "theoretical_density": 7.85, "specimens": {"A": {"origin": [7.35, 23.25], "axes": [1, -1]}}}}))
    code, out = _dry_run(wd, config="config/tests/bad.yaml")
    assert code != 0 and "photos/manifest.csv: line 6: photo at r=47.35, z=22.85 mm (0.77 x 0.775 mm): half of it " \
        "or more lies outside the part's section" in out, out[-2000:]
    assert "Traceback" not in out
    rows[5] = "A_4.png,A,4.2,0.4,0.77,0.775"          # centre 0.35 mm past the die wall at r 11.2 mm
    (photos / "manifest.csv").write_text("\n".join(rows) + "\n")
    code, out = _dry_run(wd, config="config/tests/bad.yaml")
    assert code != 0 and "photos/manifest.csv: line 6: photo at r=11.55" in out, out[-2000:]
    rows[5] = "A_4.png,A,3.5,0.4,0.77,0.775"          # within the section but for 0.035 mm of its 0.77
    (photos / "manifest.csv").write_text("\n".join(rows) + "\n")
    code, out = _dry_run(wd, config="config/tests/bad.yaml")
    assert code == 0, out[-2000:]
    # two photos in one row cannot hold a map of order 1: refused at start (it failed in the measure job)
    (photos / "manifest.csv").write_text("\n".join(GRID_ROWS[:3]) + "\n")
    code, out = _dry_run(wd, config="config/tests/bad.yaml")
    assert code != 0 and "photos/manifest.csv: the photos used (edge photos excluded) cannot hold the map: a " \
        "polynomial of order 1 (3 terms) needs at least 2 distinct positions along r and along z" in out, out[-2000:]
    assert "Traceback" not in out


#: a manifest of four photos of specimen A in the ring's upper corner, 2 x 2 (a map of order 1)
GRID_ROWS = ["image,specimen,x,y,width,height"] + [
    f"A_{k}.png,A,{x},{y},0.77,0.775" for k, (y, x) in enumerate([(0.4, 0.385), (0.4, 1.155), (1.175, 0.385),
                                                                (1.175, 1.155)])]


def _manifest_case(wd: Path, images: int) -> Path:
    """Four photos of specimen A listed in photos/manifest.csv inside the ring's section (GRID_ROWS),
    the first ``images`` of them on disk; the calibration reading them with a map of order 1
    (config/tests/photos.yaml, a case of its own)."""
    photos = wd / "photos"
    photos.mkdir(exist_ok=True)
    (photos / "manifest.csv").write_text("\n".join(GRID_ROWS) + "\n")
    for k in range(images):
        (photos / f"A_{k}.png").write_bytes(b"not read before the measurement")
    (photos / "case.yaml").write_text(yaml.safe_dump({"measurement": {
        "theoretical_density": 7.85, "edges": {"r": [7.35, 11.2], "z": [15.5, 23.25]},
        "specimens": {"A": {"origin": [7.35, 23.25], "axes": [1, -1]}}}}))
    cfg = yaml.safe_load((wd / CONFIG).read_text())
    cfg["case"] = "photos"
    cfg["calibration"]["measurement"] = {"manifest": "photos/manifest.csv", "plan": "photos/case.yaml", "order": 1}
    path = wd / "config/tests/photos.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def test_a_missing_image_is_the_manifests_error_and_a_new_case_plans_at_its_first_run(tmp_path):
    """A manifest naming an image that is not there is refused before any job, naming the manifest's
    line (it was a traceback); with the image there, the first dry run of a new case with the target
    calibration.yaml plans (it stopped on a checksum file Snakemake had looked for too early)."""
    wd = workdir(tmp_path / "wd")
    config = _manifest_case(wd, images=1)
    code, out = _dry_run(wd, config=str(config.relative_to(wd)))
    assert code != 0 and "photos/manifest.csv, line 3, column image: 'A_1.png' not found" in out, out[-2000:]
    assert "Traceback" not in out
    _manifest_case(wd, images=4)
    code, out = _dry_run(wd, "results/photos/calibration.yaml", config=str(config.relative_to(wd)))
    assert code == 0, out[-3000:]
    assert "rule measure:" in out and "calibration_step" in out


def test_the_checksum_of_a_commented_manifest_covers_its_images(tmp_path):
    """Comment lines before the header and between rows and a blank line, as the measurement's reader
    allows them: the start check reads the manifest with that reader (it read the header from the
    comment, tracked the manifest alone, and a changed photo reran nothing; a comment between rows
    was refused as a missing image), and a missing image is named at the file's own line."""
    wd = workdir(tmp_path / "wd")
    config = str(_manifest_case(wd, images=4).relative_to(wd))
    manifest = wd / "photos/manifest.csv"
    header, *rows = manifest.read_text().splitlines()
    manifest.write_text("\n".join(["# photos of specimen A, 2026-12-25", header, rows[0], "# second column", "",
                                   rows[1].replace("A_1.png", "A_9.png"), *rows[2:]]) + "\n")
    code, out = _dry_run(wd, "results/photos/calibration.yaml", config=config)
    assert code != 0 and "photos/manifest.csv, line 6, column image: 'A_9.png' not found" in out, out[-2000:]
    (wd / "photos/A_9.png").write_bytes(b"another photo")
    code, out = _dry_run(wd, "results/photos/calibration.yaml", config=config)
    assert code == 0, out[-3000:]
    checksum = wd / "results/photos/calibration/micrographs.sha256"
    before = checksum.read_text()
    (wd / "photos/A_9.png").write_bytes(b"the same photo retouched")
    code, out = _dry_run(wd, "results/photos/calibration.yaml", config=config)
    assert code == 0, out[-3000:]
    assert checksum.read_text() != before


def test_a_plan_whose_theoretical_density_is_not_the_cards_is_refused(tmp_path):
    """measurement.theoretical_density 7.60 against the ring card's 7.85 (an audit's plan): refused
    before any job, naming both (it was accepted, the map's densities on another scale)."""
    wd = workdir(tmp_path / "wd")
    config = str(_manifest_case(wd, images=4).relative_to(wd))
    plan = yaml.safe_load((wd / "photos/case.yaml").read_text())
    plan["measurement"]["theoretical_density"] = 7.60
    (wd / "photos/case.yaml").write_text(yaml.safe_dump(plan))
    code, out = _dry_run(wd, config=config)
    assert code != 0 and "photos/case.yaml: measurement.theoretical_density 7.6 g/cm3 differs from the material " \
        "card's theoretical_density 7.85 g/cm3" in out, out[-2000:]
    assert "Traceback" not in out


def test_a_failed_measurement_prints_its_error_on_the_console(tmp_path):
    """The workflow profile (profiles/default: show-failed-logs) puts a failed job's log on the
    console: a photo that is no image is named there with what the measurement reads (the console
    said only 'CalledProcessError ... check log'; imageio's text suggested installing video plugins)."""
    wd = workdir(tmp_path / "wd")
    config = str(_manifest_case(wd, images=4).relative_to(wd))
    proc = subprocess.run(snakemake_cmd("results/photos/calibration/map.nc", config=config), cwd=wd,
                          capture_output=True, text=True, timeout=300)
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0
    assert "photos/A_0.png: cannot read image (no image decoder recognises its content); photos are PNG, TIFF" in out, \
        out[-3000:]
    assert "pip install" not in out


def test_micrographs_over_the_default_virtual_experiment_are_said_to_be_used(tmp_path):
    """An overlay giving a manifest over a config with a demo: the micrographs are measured, and the
    run says so (the manifest won without a word)."""
    wd = workdir(tmp_path / "wd")
    _manifest_case(wd, images=4)
    (wd / "over.yaml").write_text(yaml.safe_dump({"case": "mine", "calibration": {"measurement": {
        "manifest": "photos/manifest.csv", "plan": "photos/case.yaml", "order": 1,
        "exclude": {"columns": 0, "rows": 0}}}}))
    proc = subprocess.run([sys.executable, "-m", "snakemake", "--cores", "2", "-n", "results/mine/calibration.yaml",
                           "--configfile", CONFIG, "over.yaml"], cwd=wd, capture_output=True, text=True, timeout=300)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]
    assert "the micrographs of photos/manifest.csv are measured; the virtual experiment" in out
    assert "rule virtual_experiment:" not in out


def test_a_config_without_a_verification_part_runs(tmp_path):
    """verification is optional (the schema asks only for case and calibration): without it the
    default target plans the calibration, its plots and the report's first page, and no
    verification job (it was a KeyError in an input function)."""
    wd = workdir(tmp_path / "wd")
    (wd / "nover.yaml").write_text("verification: null\n")
    proc = subprocess.run([sys.executable, "-m", "snakemake", "--cores", "2", "-n", "--configfile", CONFIG,
                           "nover.yaml"], cwd=wd, capture_output=True, text=True, timeout=300)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]
    assert "rule report_page:" in out and "rule plots:" in out
    assert "rule verification:" not in out and "verification_maps" not in out


def test_an_overlay_config_replaces_the_verification_part(tmp_path):
    """config/verify-lug.yaml after the default config: the default calibration, the 3-D lug as the
    verification part (its truth run at the ring's truth and its mesh job in the plan), the hub's
    truth field removed by the overlay's null."""
    wd = workdir(tmp_path / "wd")
    proc = subprocess.run([sys.executable, "-m", "snakemake", "--cores", "2", "-n", "--configfile",
                           "config/config.yaml", "config/verify-lug.yaml"], cwd=wd, capture_output=True,
                          text=True, timeout=300)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]
    truth = re.findall(r"output: (results/runs/(\w+)/R=0\.88@alpha=0\.09@mu=0\.17/result\.nc)", out)
    assert len(truth) == 1, out[-3000:]
    case = yaml.safe_load((wd / RUNS / truth[0][1] / "case.yaml").read_text())
    assert case["geometry"] == "prismatic" and case["mesh"]["size"] == 0.5
    assert f"output: {RUNS}/{truth[0][1]}/mesh.nc" in out
    assert "data/hub/truth.nc" not in out


def test_a_refused_key_names_the_config_file_that_gives_it(tmp_path):
    """--configfile A B: a bad key of the overlay B is reported in B alone, not in 'A, B'; a key
    both give is B's (the later file wins the merge)."""
    wd = workdir(tmp_path / "wd")
    (wd / "over.yaml").write_text("calibration:\n  parameters:\n    R: {lower: -1, upper: 1.5, start: 0.3}\n")
    proc = subprocess.run([sys.executable, "-m", "snakemake", "--cores", "2", "-n", "--configfile", CONFIG,
                           "over.yaml"], cwd=wd, capture_output=True, text=True, timeout=300)
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0 and "Traceback" not in out, out[-3000:]
    assert "error in over.yaml: config calibration.parameters.R.lower = -1" in out, out[-3000:]
    assert f"{CONFIG}, over.yaml" not in out


def test_files_giving_a_key():
    from capfit.config_check import files_giving

    root = Path(__file__).resolve().parents[1]
    default = str(root / "config" / "config.yaml")
    assert files_giving("config calibration.parameters.R.lower = -1: ...", [default]) == [default]
    assert files_giving("config calibration.no_such_key = 1: ...", [default]) == []
    assert files_giving("config calibration: Additional properties are not allowed ('bogus' was unexpected)",
                        [default]) == []
    assert files_giving("not a key message", [default]) == []


def test_a_virtual_press_plan_beyond_a_stroke_is_refused_naming_the_plan(tmp_path):
    """demo.press_plan with a reading past the punch's stroke: a one-line refusal naming the plan
    (it was a KeyError on calibration.press_record, a key the virtual lab's config does not have)."""
    wd = workdir(tmp_path / "wd")
    cfg = yaml.safe_load((wd / CONFIG).read_text())
    d = cfg["calibration"]["measurement"]["demo"]
    d.pop("truth")
    d.update({"truth_parameters": {"R": 0.6}, "press_plan": "plan.csv"})
    (wd / "plan.csv").write_text("punch,displacement_mm,force_kN,sigma_kN\nupper_0,9,,1\n")
    (wd / "config/tests/bad.yaml").write_text(yaml.safe_dump(cfg))
    code, out = _dry_run(wd, config="config/tests/bad.yaml")
    assert code != 0 and "Traceback" not in out, out[-2000:]
    assert "config calibration.measurement.demo.press_plan: plan.csv, line 2" in out, out[-2000:]
    assert "beyond the stroke of upper_0" in out


def test_virtual_lab_noise_streams_are_apart_for_neighbouring_seeds(tmp_path):
    """The material tests' and press record's seeds of configs seeded 1, 2 and 3 are six different
    numbers, none of them a demo seed: numpy's default_rng(s) is the stream of photo 0 of seed s,
    and the former demo.seed + 1 and + 2 gave one replicate's press record the next one's
    material-test noise."""
    wd = workdir(tmp_path / "wd")
    cfg = yaml.safe_load((wd / CONFIG).read_text())
    d = cfg["calibration"]["measurement"]["demo"]
    d.pop("truth")
    d.update(truth_parameters={"R": 0.6, "alpha": 0.06}, lab_test_plan="data/ring/lab_tests_plan.csv",
             press_plan="data/ring/press_plan.csv")
    seeds = {}
    for demo_seed in (1, 2, 3):
        d["seed"] = demo_seed
        (wd / f"config/tests/seed{demo_seed}.yaml").write_text(yaml.safe_dump(cfg))
        code, out = _dry_run(wd, "-p", "results/coarse/calibration/virtual_lab/lab_tests.csv",
                             "results/coarse/calibration/virtual_lab/press_record.csv",
                             config=f"config/tests/seed{demo_seed}.yaml")
        assert code == 0, out[-3000:]
        for kind in ("labtests synth", "press synth"):
            found = re.findall(kind + r" .*?--seed (\d+)", out)
            assert len(set(found)) == 1, (kind, found)
            seeds[demo_seed, kind] = int(found[0])
    assert len(set(seeds.values())) == 6, seeds
    assert not set(seeds.values()) & {0, 1, 2, 3, 4, 5}, seeds
