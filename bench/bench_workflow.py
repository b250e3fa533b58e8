"""The default run (calibration, verification, report) from a fresh copy, on 2 cores (issue 6, section 5).

    python bench/bench_workflow.py [--keep DIR] [--warm] [--no-server]

Copies the workflow (Snakefile, workflow/, config/, data/, envs/) into an empty folder with
an empty numba cache, runs `snakemake --cores 2`, and prints: wall time; the FE time
(sum of the FE jobs' seconds from their benchmark files, and the solver's own wall time);
the measurement time (virtual experiments and image analysis); the numba warm-up; the
other jobs; Snakemake's own overhead (wall time minus the busy time of the two cores,
busy = sum of job seconds / 2, an estimate: jobs do not always run two at a time); and
the FE evaluations used against the seed's 16.  Goal: <= 3 minutes.  And issue 16's ratios:
wall against 1.3 x (sum of the solver's wall times / 2 + the numba compile), fresh copy, and
with --warm, a second run in the same copy with its results removed and the numba cache kept,
against 1.3 x the solver's sum / 2 + 10 s (in seconds).  --no-server runs the FE jobs without the warm
solver process (fe.server false).
"""
from __future__ import annotations

import argparse
import csv
import shutil
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import yaml

from solver.server import SERVED

ROOT = Path(__file__).resolve().parents[1]


def job_seconds(wd: Path) -> dict[str, float]:
    """Seconds per rule, from the benchmark files the rules write under results/*/benchmarks/."""
    out = defaultdict(float)
    for tsv in wd.glob("results/**/benchmarks/**/*.tsv"):
        rule = tsv.relative_to(wd).parts[3]
        with open(tsv) as fh:
            rows = list(csv.DictReader(fh, delimiter="\t"))
        out[rule] += sum(float(r["s"]) for r in rows)
    return out


def run_workflow(wd: Path, server: bool) -> float:
    """Wall seconds of `snakemake --cores 2` in wd."""
    extra = [] if server else ["--configfile", "config/config.yaml", "config/no-server.yaml"]
    if not server:
        (wd / "config/no-server.yaml").write_text("fe: {server: false}\n")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "snakemake", "--cores", "2", *extra], cwd=wd,
                          capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode:
        sys.exit(proc.stdout[-3000:] + proc.stderr[-3000:])
    return wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keep", type=Path, help="run in this (new) folder and keep it")
    parser.add_argument("--warm", action="store_true", help="then rerun with the results removed, numba cache kept")
    parser.add_argument("--no-server", action="store_true", help="FE jobs without the warm solver process")
    args = parser.parse_args()
    wd = args.keep or Path(tempfile.mkdtemp(prefix="capfit-bench-"))
    wd.mkdir(parents=True, exist_ok=True)
    shutil.copy2(ROOT / "Snakefile", wd)
    for name in ("workflow", "config", "data", "envs"):
        shutil.copytree(ROOT / name, wd / name, dirs_exist_ok=True)
    wall = run_workflow(wd, not args.no_server)
    solver_s = report(wd, wall, "fresh copy")
    compile_s = job_seconds(wd)["warm_numba"]
    print(f"  issue 16: wall / (solver sum / 2 + compile) = {wall / (solver_s / 2 + compile_s):.2f} (goal <= 1.3)")
    if args.warm:
        shutil.rmtree(wd / "results")
        shutil.rmtree(wd / ".snakemake", ignore_errors=True)
        wall = run_workflow(wd, not args.no_server)
        solver_s = report(wd, wall, "rerun with a warm numba cache")
        goal = 1.3 * solver_s / 2 + 10
        print(f"  issue 16: wall {wall:.1f} s against 1.3 x solver sum / 2 + 10 s = {goal:.1f} s"
              f" ({'met' if wall <= goal else 'not met'})")
    if not args.keep:
        shutil.rmtree(wd)


def report(wd: Path, wall: float, what: str) -> float:
    """Print the run's figures; the sum of the solver's wall times."""
    seconds = job_seconds(wd)
    case = yaml.safe_load((wd / "config/config.yaml").read_text())["case"]
    cal = yaml.safe_load((wd / f"results/{case}/calibration.yaml").read_text())
    import xarray as xr

    solver_s = 0.0
    for nc in wd.glob("results/runs/*/*/result.nc"):
        with xr.open_dataset(nc) as ds:
            solver_s += float(ds.attrs["wall_time_s"])
    busy = sum(seconds.values()) / 2
    print(f"default run, 2 cores, {what} ({wd}): {wall:.1f} s wall (goal <= 180 s)")
    print(f"  FE runs:      {seconds['fe_run']:7.1f} s in jobs ({solver_s:.1f} s inside the solver),"
          f" {len(list(wd.glob('results/runs/*/*/result.nc')))} runs")
    print(f"  measurement:  {seconds['virtual_experiment'] + seconds['measure']:7.1f} s"
          f" (virtual experiments {seconds['virtual_experiment']:.1f} s, image analysis {seconds['measure']:.1f} s)")
    print(f"  numba warm-up:{seconds['warm_numba']:7.1f} s")
    other = sum(v for k, v in seconds.items() if k not in ("fe_run", "virtual_experiment", "measure", "warm_numba"))
    print(f"  other jobs:   {other:7.1f} s ({', '.join(f'{k} {v:.1f}' for k, v in sorted(seconds.items()) if k not in ('fe_run', 'virtual_experiment', 'measure', 'warm_numba'))})")
    print(f"  Snakemake overhead (wall - job seconds / 2 cores): {wall - busy:.1f} s")
    print(f"FE evaluations of the calibration: {cal['fe_evaluations_total']} ({cal['fe_evaluations']} searching,"
          f" {cal['mesh_check_evaluations']} in the mesh check; the seed's HyperStudy run: 16), rounds {cal['rounds']},"
          f" stopping: {cal['stopping_reason']}; mesh check: {cal['mesh_check_stopping_reason']}")
    served = sum(SERVED in log.read_text() for log in wd.glob("results/runs/*/*/run.log"))
    print(f"  FE jobs served by the warm solver process: {served}")
    return solver_s


if __name__ == "__main__":
    main()
