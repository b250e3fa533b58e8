"""An FE job's start-up with a warm numba cache: process start to the first increment (issue 16).

    PYTHONPATH=. python bench/bench_fe_startup.py [--runs 7] [--case config/tests/ring-coarse.yaml]

Runs `python -m solver run CASE` as the workflow's FE rule does (one thread, NUMBA_CACHE_DIR
set), `--runs` times in a process of its own (CAPFIT_SOLVER_SERVER=0) and `--runs` times
through the warm solver process (docs/solver-server.md), and prints per mode the median and
the range of: the time from starting the command to its first "increment 1" line (the first
increment's own solve included), the command's wall time, and the solver's own wall time
(`wall_time_s` of the result).  Goal: start-up <= 0.4 s.  The numba cache is warmed first
(`python -m solver warm`), and the server started and waited for, so neither is counted.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def timed_run(case: str, out: Path, env: dict) -> tuple[float, float, str]:
    """(seconds to the first increment line, wall seconds, stderr) of one run."""
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "solver", "run", case, "-o", str(out)], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = float("nan")
    for line in proc.stdout:
        if line.startswith("increment     1 "):
            first = time.perf_counter() - t0
    err = proc.stderr.read()
    if proc.wait():
        sys.exit(f"the run failed:\n{err}")
    return first, time.perf_counter() - t0, err


def solver_seconds(nc: Path) -> float:
    import xarray as xr

    with xr.open_dataset(nc) as ds:
        return float(ds.attrs["wall_time_s"])


def summary(values: list[float]) -> str:
    return f"median {statistics.median(values):.3f} s (range {min(values):.3f} .. {max(values):.3f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--case", default="config/tests/ring-coarse.yaml")
    args = parser.parse_args()
    from solver import build as solver_build
    from solver.server import SERVED

    cache = ROOT / ".numba_cache" / solver_build()
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
           "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    subprocess.run([sys.executable, "-m", "solver", "warm"], cwd=ROOT, env=env, check=True, capture_output=True)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "result.nc"
        for mode, server in (("a process of its own", "0"), ("the warm solver process", "1")):
            run_env = {**env, "CAPFIT_SOLVER_SERVER": server}
            if server == "1":                 # start the server and wait until it serves
                for _ in range(120):
                    if SERVED in timed_run(args.case, out, run_env)[2]:
                        break
                    time.sleep(0.5)
                else:
                    sys.exit("the warm solver process did not start")
            first, wall, inside = [], [], []
            for _ in range(args.runs):
                t_first, t_wall, err = timed_run(args.case, out, run_env)
                if (SERVED in err) != (server == "1"):
                    sys.exit(f"expected {mode}, stderr:\n{err}")
                first.append(t_first)
                wall.append(t_wall)
                inside.append(solver_seconds(out))
            print(f"{args.case}, {args.runs} runs in {mode}:")
            print(f"  start to the first increment: {summary(first)} (goal <= 0.4 s)")
            print(f"  command wall time:            {summary(wall)}")
            print(f"  inside the solver:            {summary(inside)}")


if __name__ == "__main__":
    main()
