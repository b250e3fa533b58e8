"""The dissertation's Tables 7 and 8 on the ring: ev_pl max/min and max plastic strain vs R and alpha.

Sweeps R at alpha = 0.01 (Table 7) and alpha at R = 0.7 (Table 8) on the ring
case, one FE run per row of the seed's tables (data/seed/ or
--reference), and prints our ev_pl (= -PEQC4) max/min and max
eq_plastic_strain (PEMAG) beside the seed's, with run status.  Rows with
alpha >= cos(beta)/sin^2(beta) (0.235 at beta = 77.1 deg) lie outside the
model's valid range: they are reported as such and not run.

    python bench/study_tables78.py [--case config/cases/ring.yaml] [--out build/tables78]
                                   [--size 0.245] [--jobs 1]

Writes OUT/table7.csv, OUT/table8.csv, OUT/tables78.md, OUT/tables78.png and one result
dataset per run (OUT/runs/*.nc).  Deterministic: same inputs, same tables
(wall times aside).
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

for _v in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_v, "1")       # one thread per run; parallelism is across runs

import numpy as np
import pandas as pd

from solver.card import alpha_limit
from solver.fe.case import load_case
from solver.fe.mesh import build_mesh
from solver.fe.result import to_dataset, write_result
from solver.fe.solve import solve

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "data" / "seed"      # the dissertation's Tables 7 and 8, transcribed


def run_point(case_path: str, size: float | None, R: float, alpha: float, out: str) -> dict:
    """One FE run of the ring at (R, alpha); the row of the study table."""
    case = load_case(case_path)
    if size is not None:
        case = dataclasses.replace(case, mesh=dataclasses.replace(case.mesh, size=size))
    case = dataclasses.replace(case, material=case.material.with_values(R=R, alpha=alpha))
    mesh = build_mesh(case)
    t0 = time.perf_counter()
    sol = solve(case, mesh)
    ds = to_dataset(case, mesh, sol)
    write_result(ds, Path(out) / f"R{R:g}_alpha{alpha:g}.nc")
    row = {"status": sol.status, "message": sol.message, "n_increments": sol.n_increments,
           "n_newton": sol.n_newton_iterations, "wall_s": round(time.perf_counter() - t0, 2),
           "n_elements": mesh.n_elements}
    if sol.n_increments:
        p01, p99 = np.percentile(sol.ev_pl, [1, 99])
        # powder pulled off the die / core rod (small R): largest radial gap, mm
        gaps = [mesh.nodes[mesh.node_sets["die"], 0] - sol.nodes_final[mesh.node_sets["die"], 0]]
        if "core_rod" in mesh.node_sets:
            ids = mesh.node_sets["core_rod"]
            gaps.append(sol.nodes_final[ids, 0] - mesh.nodes[ids, 0])
        row.update(ev_pl_max=float(np.max(sol.ev_pl)), ev_pl_min=float(np.min(sol.ev_pl)),
                   pemag_max=float(np.max(sol.eq_plastic_strain)), ev_pl_p01=float(p01), ev_pl_p99=float(p99),
                   wall_gap_mm=float(max(g.max() for g in gaps)))
    return row


def study(table: pd.DataFrame, fixed: dict, var: str, args, pool) -> pd.DataFrame:
    case = load_case(args.case)
    beta = max(case.material.beta.values())
    limit = alpha_limit(beta)
    rows, futures = [], {}
    for i, seed in table.iterrows():
        point = {**fixed, var: float(seed[var])}
        if point["alpha"] >= limit:
            continue
        futures[i] = pool.submit(run_point, str(args.case), args.size, point["R"], point["alpha"],
                                 str(args.out / "runs"))
    for i, seed in table.iterrows():
        point = {**fixed, var: float(seed[var])}
        row = {"R": point["R"], "alpha": point["alpha"], "seed_peqc4_max": seed["peqc4_max"],
               "seed_peqc4_min": seed["peqc4_min"], "seed_pemag_max": seed["pemag_max"]}
        if i in futures:
            row.update(futures[i].result())
        else:
            row.update(status="outside valid range",
                       message=f"alpha >= cos(beta)/sin^2(beta) = {limit:.4f} at beta = {beta:g} deg; not run")
        rows.append(row)
    cols = ["R", "alpha", "seed_peqc4_max", "ev_pl_max", "seed_peqc4_min", "ev_pl_min", "seed_pemag_max",
            "pemag_max", "ev_pl_p01", "ev_pl_p99", "wall_gap_mm", "status", "n_increments", "n_newton", "wall_s", "n_elements", "message"]
    return pd.DataFrame(rows).reindex(columns=cols)


def markdown(t: pd.DataFrame, var: str) -> str:
    """The table as Markdown: the swept variable, seed and our values side by side, status."""
    head = f"| {var} | PEQC4 max (seed) | ev_pl max | PEQC4 min (seed) | ev_pl min | PEMAG max (seed) | " \
           f"eq_plastic_strain max | ev_pl 1st-99th pct | wall gap, mm | status | increments | Newton |"
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for _, r in t.iterrows():
        ok = r["status"] == "converged"
        ours = [f"{r[k]:.4f}" if ok else "-" for k in ("ev_pl_max", "ev_pl_min", "pemag_max")]
        pct = f"{r['ev_pl_p01']:.4f}-{r['ev_pl_p99']:.4f}" if ok else "-"
        gap = f"{r['wall_gap_mm']:.3f}" if ok else "-"
        extra = ([f"{int(r['n_increments'])}", f"{int(r['n_newton'])}"] if pd.notna(r["n_increments"])
                 else ["-", "-"])
        lines.append(f"| {r[var]:g} | {r['seed_peqc4_max']:.4f} | {ours[0]} | {r['seed_peqc4_min']:.4f} | "
                     f"{ours[1]} | {r['seed_pemag_max']:.4f} | {ours[2]} | {pct} | {gap} | {r['status']} | "
                     f"{' | '.join(extra)} |")
    return "\n".join(lines) + "\n"


def plot(t7: pd.DataFrame, t8: pd.DataFrame, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7), constrained_layout=True)
    for col, (t, var, title) in enumerate(((t7, "R", "Table 7: alpha = 0.01"), (t8, "alpha", "Table 8: R = 0.7"))):
        ok = t["status"] == "converged"
        ax = axes[0, col]
        for key, label, mark in (("max", "max", "o"), ("min", "min", "s")):
            ax.plot(t[var], t[f"seed_peqc4_{key}"], mark + "--", color="0.5", label=f"seed PEQC4 {label}")
            ax.plot(t.loc[ok, var], t.loc[ok, f"ev_pl_{key}"], mark + "-", color="C0", label=f"ev_pl {label}")
        ax.fill_between(t.loc[ok, var], t.loc[ok, "ev_pl_p01"], t.loc[ok, "ev_pl_p99"], color="C0", alpha=0.15,
                        label="ev_pl 1st-99th percentile")
        ax.set(title=title, xlabel=var, ylabel="volumetric plastic strain")
        ax = axes[1, col]
        ax.plot(t[var], t["seed_pemag_max"], "o--", color="0.5", label="seed PEMAG max")
        ax.plot(t.loc[ok, var], t.loc[ok, "pemag_max"], "o-", color="C1", label="eq_plastic_strain max")
        ax.set(xlabel=var, ylabel="plastic strain magnitude")
        for a in axes[:, col]:
            if var == "alpha":
                a.axvline(alpha_limit(77.1), color="r", lw=0.8, ls=":")
            if var == "R":
                a.axvspan(1.5, t[var].max(), color="0.9", zorder=0)   # beyond the seed's search space
            a.legend(fontsize=7)
    fig.savefig(path, dpi=120)


def provenance() -> str:
    """The solver's commit, and whether solver/ has uncommitted edits (the figures depend on it)."""
    import subprocess

    def git(*a):
        try:
            return subprocess.run(["git", *a], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            return "unknown"
    dirty = git("status", "--porcelain", "--", "solver")
    return f"solver at commit {git('rev-parse', '--short', 'HEAD')}" + (" with uncommitted edits" if dirty else "")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", type=Path, default=ROOT / "config" / "cases" / "ring.yaml")
    ap.add_argument("--reference", type=Path, default=REFERENCE)
    ap.add_argument("--out", type=Path, default=ROOT / "build" / "tables78")
    ap.add_argument("--size", type=float, default=None, help="mesh size override, mm")
    ap.add_argument("--jobs", type=int, default=1)
    args = ap.parse_args(argv)
    (args.out / "runs").mkdir(parents=True, exist_ok=True)
    seed7 = pd.read_csv(args.reference / "table7-R-sweep.csv", comment="#")
    seed8 = pd.read_csv(args.reference / "table8-alpha-sweep.csv", comment="#")
    t_start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        t7 = study(seed7, {"alpha": 0.01}, "R", args, pool)
        t8 = study(seed8, {"R": 0.7}, "alpha", args, pool)
    for name, t in (("table7", t7), ("table8", t8)):
        t.to_csv(args.out / f"{name}.csv", index=False, float_format="%.4f")
        print(f"\n{name} ({args.out / (name + '.csv')})")
        print(t.drop(columns=["message", "n_elements", "ev_pl_p01", "ev_pl_p99"]).to_string(index=False, float_format=lambda v: f"{v:.4f}"))
        for _, row in t[t["status"] != "converged"].iterrows():
            print(f"  R={row['R']:g} alpha={row['alpha']:g}: {row['status']}: {row['message']}")
    (args.out / "tables78.md").write_text(f"{provenance()}; {int(t7['n_elements'].max())} elements\n\n"
                                          "## Table 7 (alpha = 0.01)\n\n" + markdown(t7, "R")
                                          + "\n## Table 8 (R = 0.7)\n\n" + markdown(t8, "alpha"))
    plot(t7, t8, args.out / "tables78.png")
    print(f"\nplot: {args.out / 'tables78.png'}; total {time.perf_counter() - t_start:.0f} s, "
          f"{int(t7['n_elements'].dropna().iloc[0]) if t7['n_elements'].notna().any() else 0} elements")
    return 0


if __name__ == "__main__":
    sys.exit(main())
