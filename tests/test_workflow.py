"""End-to-end tests of the calibration workflow on the deliberately coarse case
(config/tests/coarse.yaml: coarse ring and hub, R calibrated with alpha fixed).

They run Snakemake for real in copies of the workflow: a dry run cannot see past a
checkpoint.  FE jobs executed are counted from Snakemake's log.
"""
from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
CONFIG = "config/tests/coarse.yaml"
TRUE_R = 0.88
RUNS = "results/runs"


def workdir(base: Path) -> Path:
    """A copy of the workflow (Snakefile, rules, config, data) sharing the repository's numba cache."""
    base.mkdir(parents=True, exist_ok=True)
    shutil.copy2(ROOT / "Snakefile", base / "Snakefile")
    for name in ("workflow", "config", "data", "envs"):
        shutil.copytree(ROOT / name, base / name, dirs_exist_ok=True)
    cache = ROOT / ".numba_cache"
    cache.mkdir(exist_ok=True)
    (base / ".numba_cache").symlink_to(cache)
    return base


def snakemake_cmd(*args, config=CONFIG):
    # targets before --configfile, which takes every following word as a config file
    return [sys.executable, "-m", "snakemake", "--cores", "2", *args, "--configfile", config]


def snakemake(wd: Path, *args, config=CONFIG, timeout=420) -> str:
    proc = subprocess.run(snakemake_cmd(*args, config=config), cwd=wd, capture_output=True, text=True,
                          timeout=timeout)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-4000:]
    return out


def executed(log: str, rule: str) -> list[str]:
    """Outputs of the jobs of `rule` that Snakemake started, from its log."""
    jobs = re.findall(rf"^(?:local)?rule {rule}:\n(.*?)(?=\n\S|\Z)", log, flags=re.M | re.S)
    return [m.group(1).strip() for job in jobs for m in [re.search(r"output: (\S+)", job)] if m]


def results(wd: Path) -> set[str]:
    return {str(p.relative_to(wd)) for p in (wd / RUNS).glob("*/*/result.nc")}


@pytest.fixture(scope="module")
def coarse(tmp_path_factory):
    wd = workdir(tmp_path_factory.mktemp("coarse"))
    t0 = time.perf_counter()
    log = snakemake(wd)
    seconds = time.perf_counter() - t0
    # kept aside: later tests change this workdir's micrographs
    shutil.copy2(wd / "results/coarse/calibration.yaml", wd / "first-calibration.yaml")
    return wd, log, seconds


def test_end_to_end_recovers_R(coarse):
    wd, log, seconds = coarse
    print(f"coarse end-to-end run: {seconds:.1f} s, {len(executed(log, 'fe_run'))} FE jobs")
    cal = yaml.safe_load((wd / "results/coarse/calibration.yaml").read_text())
    R = cal["parameters"]["R"]
    assert cal["fixed"] == {"alpha": 0.09}
    lo, hi = R["interval_95"]
    # on this coarse case the search's 1.4 mm mesh is far from converged: the allowance of the
    # 1.4 -> 0.7 mm pair (about +-0.5) decides whether R meets the precision, and the advice says so
    assert R["identifiable"] == (hi - lo <= 2 * cal["precision"]["R"]), R
    if not R["identifiable"]:
        assert "precision" in R["reason"] and "discretisation dominates" in R["advice"], R
    # the truth was computed on the case's own mesh, where the mesh check's second search runs:
    # its estimate is close to the truth (statistical SE about 0.05), the interval covers it,
    # and the interval is dominated by the discretisation allowance of the 1.4 -> 0.7 mm pair
    assert abs(R["value"] - TRUE_R) <= 0.1, R
    assert lo <= TRUE_R <= hi, R
    assert lo <= R["value"] <= hi, R
    assert R["discretisation_95"] > 2 * R["se"], R
    assert cal["method"] == "gauss_newton" and cal["stopping_reason"].startswith("CONVERGED")
    # the 1.4 mm search may stop at its start (its misfit makes every step small in its own
    # variances); the search on the case's mesh does the work, plus its two runs along the least
    # determined direction for the profile intervals
    assert cal["fe_failed"] == 0 and 2 <= cal["fe_evaluations"] <= 12 and cal["mesh_check_evaluations"] <= 14
    # the mesh check repeated the search on the refined mesh from the coarse estimate
    disc = cal["discretisation"]
    assert cal["mesh_check_evaluations"] >= 2 and disc["refinement"] == 2.0
    assert disc["coarse_estimate"]["R"] + disc["shift"]["R"] == pytest.approx(R["value"], abs=0.02)
    assert R["discretisation_95"] == pytest.approx(1.25 * abs(disc["shift"]["R"]))
    rows = (wd / "results/coarse/evaluations.csv").read_text().strip().splitlines()
    assert len(rows) - 1 == cal["fe_evaluations"] + cal["mesh_check_evaluations"]
    ver = yaml.safe_load((wd / "results/coarse/verification.yaml").read_text())
    assert ver["status"] == "ok" and ver["parameters"]["R"] == R["value"] and ver["parameters"]["alpha"] == 0.09
    for png in ("maps", "surface", "objective", "verification_maps"):
        assert (wd / f"results/coarse/plots/{png}.png").stat().st_size > 1000
    # every FE job ran a distinct key
    fe = executed(log, "fe_run")
    assert len(fe) == len(set(fe)) == len(results(wd))


def test_second_invocation_runs_nothing(coarse):
    wd, _, _ = coarse
    log = snakemake(wd)
    assert "Nothing to be done" in log
    assert executed(log, "fe_run") == []


def test_damaged_and_deleted_runs_are_recomputed_by_a_rerun(coarse, tmp_path):
    """A finished result.nc truncated, another deleted: the ordinary rerun names both, sets the
    damaged one aside, recomputes exactly those two FE runs, and the calibration is unchanged."""
    wd = tmp_path / "wd"
    shutil.copytree(coarse[0], wd, symlinks=True)
    used = sorted({str(Path(RUNS) / p.parent.name / p.stem / "result.nc")
                   for p in (wd / "results/coarse/calibration/compare").glob("*/*.json")})
    damaged, deleted = wd / used[0], wd / used[-1]
    damaged.write_bytes(damaged.read_bytes()[:20000])
    deleted.unlink()
    t0 = time.perf_counter()
    log = snakemake(wd)
    ran = {r: len(executed(log, r)) for r in ("fe_run", "compare", "measure", "virtual_experiment", "calibration_step",
                                              "mesh_check_step", "calibration", "verification", "plots")}
    print(f"rerun after damage: {time.perf_counter() - t0:.1f} s, jobs {ran}")
    assert f"FE result {used[0]}: not a readable netCDF file" in log and f"FE result {used[-1]}: missing" in log
    assert sorted(executed(log, "fe_run")) == sorted(used[i] for i in (0, -1))
    assert (wd / (used[0] + ".damaged")).exists() and damaged.exists() and deleted.exists()
    assert (wd / "results/coarse/calibration.yaml").read_text() == \
        (coarse[0] / "results/coarse/calibration.yaml").read_text()
    assert "Nothing to be done" in snakemake(wd)


def test_design_target_predicts_the_reported_interval(coarse):
    """snakemake design: the configured data's predicted half-width is the reported linearised one
    (allowance included), no FE job runs, and the candidates are listed."""
    wd, _, _ = coarse
    log = snakemake(wd, "design")
    assert executed(log, "fe_run") == []
    cal = yaml.safe_load((wd / "results/coarse/calibration.yaml").read_text())
    des = yaml.safe_load((wd / "results/coarse/design.yaml").read_text())
    R = cal["parameters"]["R"]
    conf = next(r for r in des["rows"] if r["data"] == "configured data")
    assert conf["half_width"]["R"] == pytest.approx(R["linearised_interval_95"][1] - R["value"], rel=1e-6)
    assert len(des["rows"]) > 10 and (wd / "results/coarse/design.csv").read_text().startswith("data,half_width_R")


def test_new_micrographs_recompute_no_fe_key(coarse, tmp_path):
    """Real photos (manifest + plan) replace the demo; then one specimen's photos are replaced
    by new ones copied with old modification times.  The measurement reruns, FE runs only
    for keys never computed."""
    wd, _, _ = coarse
    demo = wd / "results/coarse/calibration/micrographs"
    photos = wd / "photos"
    shutil.copytree(demo, photos)
    cfg = yaml.safe_load((wd / CONFIG).read_text())
    cfg["calibration"]["measurement"] = {"manifest": "photos/manifest.csv", "plan": "photos/case.yaml",
                                         "order": 2}
    (wd / "config/tests/photos.yaml").write_text(yaml.safe_dump(cfg))
    before = results(wd)
    log = snakemake(wd, config="config/tests/photos.yaml")
    assert executed(log, "measure"), "switching to the photos must rerun the measurement"
    assert not set(executed(log, "fe_run")) & before
    # new photos of specimen B from another virtual experiment (another seed), old mtimes kept
    other = tmp_path / "other"
    subprocess.run([sys.executable, "-m", "capfit", "synth", str(other), "--field-nc",
                    str(wd / "data/tests/ring-coarse/truth.nc"), "--theoretical-density", "7.85",
                    "--r", "7.35", "11.2", "--z", "15.5", "23.25", "--symmetry", "z_min",
                    "--photo", "0.77", "0.775", "--pixels", "240", "240", "--pore-radius", "5.0",
                    "--specimens", "A", "B", "C", "--seed", "99"], check=True, capture_output=True, timeout=120)
    old = time.time() - 30 * 86400
    for img in other.glob("B_*.png"):
        os.utime(img, (old, old))
        shutil.copy2(img, photos / img.name)
    map_before = (wd / "results/coarse/calibration/map.nc").read_bytes()
    before = results(wd)
    log = snakemake(wd, config="config/tests/photos.yaml")
    assert executed(log, "measure"), "new micrographs (old mtimes) must rerun the measurement"
    assert (wd / "results/coarse/calibration/map.nc").read_bytes() != map_before
    fe = executed(log, "fe_run")
    print(f"FE jobs after new micrographs: {len(fe)} (all new keys)")
    assert not set(fe) & before


def interrupted_run(tmp_path: Path, sig: int) -> tuple[Path, dict]:
    """Start the coarse run, stop it with `sig` once two FE runs have finished, restart it with
    the documented command; returns the workdir and the mtimes of the runs finished before."""
    wd = workdir(tmp_path / "wd")
    proc = subprocess.Popen(snakemake_cmd(), cwd=wd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        deadline = time.time() + 300
        while len(results(wd)) < 2:
            assert proc.poll() is None, "the run ended before it could be interrupted"
            assert time.time() < deadline, "no FE run finished in 300 s"
            time.sleep(0.2)
        finished = {p: (wd / p).stat().st_mtime_ns for p in results(wd)}
        if sig == signal.SIGKILL:
            os.killpg(proc.pid, signal.SIGKILL)   # snakemake and its running jobs, as an OOM kill would
        else:
            proc.send_signal(sig)
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    if sig == signal.SIGKILL:
        snakemake(wd, "--unlock")
    snakemake(wd, "--rerun-incomplete")
    return wd, finished


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
def test_interrupted_run_restarts_with_nothing_lost(coarse, tmp_path, sig):
    wd, finished = interrupted_run(tmp_path, sig)
    for path, mtime in finished.items():
        assert (wd / path).stat().st_mtime_ns == mtime, f"{path} was recomputed"
    ref = yaml.safe_load((coarse[0] / "first-calibration.yaml").read_text())
    got = yaml.safe_load((wd / "results/coarse/calibration.yaml").read_text())
    assert got["parameters"] == ref["parameters"] and got["run_key"] == ref["run_key"]
    assert (wd / "results/coarse/verification.yaml").exists()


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
