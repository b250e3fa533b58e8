"""Benchmark of the FE compaction solver on the seed's ring at the default mesh.

    python bench/bench_fe.py [--case config/cases/ring.yaml] [--repeat 2]

Prints, for one core after compilation: wall time per run, increments, Newton
iterations, the split between assembly, return mapping, contact and linear
solves, one SuperLU factor+solve of a same-size stiffness (each column
ordering), and time per Newton iteration / one factor+solve -- measured in the
same run (the mean over the run's own factorisations, so machine load affects
both alike; counted by wrapping the run's linear solver, bench/linear_spy.py, and
timed by the solver itself, sol.timings['linear_solve']) and, as a cross-check, by a separate factor+solve of the run's
first tangent right before and after the run.
Goals (issue 3): <= 5 s per run, ratio <= 2.5.
"""
import os

for _v in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import NamedTuple  # noqa: E402

import numpy as np  # noqa: E402

from linear_spy import wrapped_linear_solver  # noqa: E402
from solver.fe.case import load_case  # noqa: E402
from solver.fe.discretisation import Axisymmetric  # noqa: E402
from solver.fe.linear import ENV, SuperLU  # noqa: E402
from solver.fe.mesh import build_mesh  # noqa: E402
from solver.fe import solve as fe_solve  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


class Tangent(NamedTuple):
    """A tangent as the driver hands it to its linear solver: CSR arrays of K and its size."""
    indptr: np.ndarray
    indices: np.ndarray
    data: np.ndarray
    n: int


class _CountingSolver:
    """The run's own linear solver, counting its factor + solve pairs (the driver times them in
    ``sol.timings['linear_solve']``); with ``keep_first``, keeping the first tangent it factorises
    (not while timing: the copy would count as linear-solve time)."""

    def __init__(self, inner, keep_first=False):
        self.inner, self.name, self.keep_first = inner, inner.name, keep_first
        self.solves = 0
        self.first_tangent = None

    def factor(self, indptr, indices, data, n):
        if self.keep_first and self.first_tangent is None:
            self.first_tangent = Tangent(indptr.copy(), indices.copy(), data.copy(), n)
        self.inner.factor(indptr, indices, data, n)

    def solve(self, b):
        x = self.inner.solve(b)
        self.solves += 1
        return x


def solve_counting(case, mesh, keep_first=False):
    """``(Solution, _CountingSolver)`` of a run whose linear solver is counted."""
    counters = []

    def wrap(inner):
        counters.append(_CountingSolver(inner, keep_first))
        return counters[-1]
    with wrapped_linear_solver(wrap):
        sol = fe_solve.solve(case, mesh)
    if not counters:
        raise RuntimeError(f"the run ended before it chose its linear solver: {sol.message}")
    return sol, counters[0]


def stiffness_of(case, mesh):
    """The run's first tangent (a :class:`Tangent`), constraints applied."""
    small = dataclasses.replace(case, increments=dataclasses.replace(case.increments, max_increments=1))
    return solve_counting(small, mesh, keep_first=True)[1].first_tangent


def factor_solve_time(K, spec, repeat=7, stat=statistics.median):
    """Time of the driver's SuperLU (solver/fe/linear.py) factorising tangent ``K`` and solving once."""
    b = np.ones(K.n)
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        lu = SuperLU(spec)
        lu.factor(*K)
        lu.solve(b)
        times.append(time.perf_counter() - t)
    return stat(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default=str(ROOT / "config" / "cases" / "ring.yaml"))
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    case = load_case(args.case)
    mesh = build_mesh(case)
    # compile / load every kernel once on a coarse copy
    coarse = dataclasses.replace(case, mesh=dataclasses.replace(case.mesh, size=2.0))
    fe_solve.solve(coarse, build_mesh(coarse))
    K = stiffness_of(case, mesh)
    # the machine is shared: measure the yardstick right before and after every run and
    # compare each run with its own yardstick (minimum of 5 = least disturbed)
    runs = []
    for _ in range(args.repeat):
        before = factor_solve_time(K, Axisymmetric.permc_spec, repeat=5, stat=min)
        sol, counter = solve_counting(case, mesh)
        if counter.name != SuperLU.name:
            raise SystemExit(f"the run solved with {counter.name}, this bench measures SuperLU: "
                             f"unset the environment variable {ENV}")
        after = factor_solve_time(K, Axisymmetric.permc_spec, repeat=5, stat=min)
        runs.append((sol, 0.5 * (before + after), counter))
    sol, t_lu, counter = min(runs, key=lambda st: st[0].wall_time_s)
    print(f"case {args.case}: {mesh.n_elements} elements, {2 * mesh.n_nodes} dofs, status {sol.status}"
          f" ({sol.message})")
    print(f"wall time per run        {sol.wall_time_s:8.3f} s   (best of {args.repeat}: "
          f"{', '.join(f'{s.wall_time_s:.3f}' for s, _, _ in runs)}; goal <= 5 s)")
    print(f"increments               {sol.n_increments:8d}")
    print(f"Newton iterations        {sol.n_newton_iterations:8d}")
    for key, val in sol.timings.items():
        print(f"  {key:22s} {val:8.3f} s  {100 * val / sol.wall_time_s:5.1f} %")
    other = sol.wall_time_s - sum(sol.timings.values())
    print(f"  {'other (python)':22s} {other:8.3f} s  {100 * other / sol.wall_time_s:5.1f} %")
    print("SuperLU factor+solve of the run's first tangent by column ordering (interleaved rounds, "
          "min / median of 15):")
    specs = ("MMD_AT_PLUS_A", "NATURAL", "COLAMD", "MMD_ATA")
    rounds = {spec: [] for spec in specs}
    for _ in range(5):
        for spec in specs:
            rounds[spec].append(factor_solve_time(K, spec, repeat=3, stat=min))
    for spec in specs:
        mark = "  <- used" if spec == Axisymmetric.permc_spec else ""
        print(f"  {spec:14s} {1000 * min(rounds[spec]):8.2f} / {1000 * statistics.median(rounds[spec]):8.2f} ms{mark}")
    print(f"yardstick ({Axisymmetric.permc_spec}, min of 5 before+after the best run) {1000 * t_lu:8.2f} ms")
    per_it = sol.wall_time_s / sol.n_newton_iterations
    in_run = sol.timings["linear_solve"] / max(counter.solves, 1)
    print(f"factorisations in the run {counter.solves:8d}, mean SuperLU factor+solve there {1000 * in_run:8.2f} ms")
    print(f"time per Newton iteration {1000 * per_it:8.2f} ms")
    print(f"ratio per iteration / factor+solve in the same run {per_it / in_run:6.2f}   (goal <= 2.5)")
    print(f"ratio per iteration / yardstick around the run      {per_it / t_lu:6.2f}")


if __name__ == "__main__":
    main()
