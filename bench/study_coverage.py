"""Coverage of the Gauss-Newton 95 % intervals over seeded virtual-lab replicates.

    python bench/study_coverage.py [--replicates 40] [--joint] [--lab] [--no-mesh-check]

Truth run on a finer mesh (--truth-mesh, 0.175 mm) than the calibration (the coarse ring,
0.7 mm, with the mesh check at 0.35 mm unless --no-mesh-check);
each replicate's map: 3 specimens, photo noise 0.015 g/cm3, specimen offsets 0.005,
bias +0.02 g/cm3 and a pore fraction misjudged by 3 % (capfit.estimate.virtual_lab).
Truths are drawn per replicate (seeded) from R 0.4-1.0 (alpha 0.03-0.13 with --joint;
alpha fixed at its truth otherwise).  With --lab, the four constant-p shear tests of the
bundled plan join the map, measured on each truth with their sigma (3 MPa).  Prints each
replicate and the coverage with its binomial 95 % range.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
from scipy import stats

from capfit.estimate.virtual_lab import FEMap, PhotoPlan, calibrate, noisy_map
from capfit.labtests import read_lab_tests, synthesise

CASE = "config/tests/ring-coarse.yaml"
LAB_PLAN = "data/ring/lab_tests_plan.csv"
PLAN = PhotoPlan((7.35, 11.2), (15.5, 23.25), (0.77, 0.775))
BOUNDS = {"R": (0.01, 1.5), "alpha": (0.01, 0.22)}
START = {"R": 0.3, "alpha": 0.05}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--replicates", type=int, default=40)
    ap.add_argument("--joint", action="store_true", help="calibrate R and alpha together")
    ap.add_argument("--truth-mesh", type=float, default=0.175, help="mesh size of the truth runs, mm")
    ap.add_argument("--no-mesh-check", action="store_true", help="leave out the mesh check at the estimate")
    ap.add_argument("--lab", action="store_true",
                    help="add the lab tests of data/ring/lab_tests_plan.csv, measured on each truth (seeded)")
    args = ap.parse_args()
    rng = np.random.default_rng(2026)
    names = ["R", "alpha"] if args.joint else ["R"]
    hits = {n: [] for n in names}
    ident_hits = {n: [] for n in names}
    evals, evals_fine = [], []
    t0 = time.perf_counter()
    for i in range(args.replicates):
        truth = {"R": round(float(rng.uniform(0.4, 1.0)), 3), "alpha": round(float(rng.uniform(0.03, 0.13)), 3)}
        sim = FEMap(CASE, PLAN, mesh_size=args.truth_mesh)(truth)
        meas = noisy_map(sim, 3, 0.015, 0.005, 0.02, seed=1000 + i, porosity_error=0.03)
        fixed = {} if args.joint else {"alpha": truth["alpha"]}
        model = FEMap(CASE, PLAN, fixed=fixed)
        tests = synthesise(model.card(truth), read_lab_tests(LAB_PLAN, require_values=False),
                           seed=2000 + i) if args.lab else None
        out = calibrate(model, meas, {n: BOUNDS[n] for n in names}, {n: START[n] for n in names},
                        fine_model=None if args.no_mesh_check else model.refined(2.0), lab_tests=tests)
        evals.append(out["evaluations"])
        row = []
        for n in names:
            lo, hi = out["interval"][n]
            assert lo <= out["estimate"][n] <= hi
            hit = lo <= truth[n] <= hi
            hits[n].append(hit)
            if out["identifiable"][n]:
                ident_hits[n].append(hit)
            row.append(f"{n} {truth[n]:.3f} -> {out['estimate'][n]:.4f} [{lo:.4f}, {hi:.4f}] "
                       f"{'covered' if hit else 'MISSED'}{'' if out['identifiable'][n] else ' (not identifiable)'}")
        print(f"{i:3d}  " + "; ".join(row) + f"; {out['evaluations']} FE runs + {out['refined_evaluations']} refined", flush=True)
        evals_fine.append(out["refined_evaluations"])
    n = args.replicates
    lo_b, hi_b = stats.binom.ppf([0.025, 0.975], n, 0.95) / n
    print(f"\n{n} replicates, {time.perf_counter() - t0:.0f} s; FE runs per calibration: median "
          f"{int(np.median(evals))}, max {max(evals)} on the search mesh; median {int(np.median(evals_fine))}, "
          f"max {max(evals_fine)} on the refined mesh")
    for nm in names:
        print(f"coverage of {nm}: {np.mean(hits[nm]):.3f} (all intervals), "
              f"{np.mean(ident_hits[nm]) if ident_hits[nm] else float('nan'):.3f} over the "
              f"{len(ident_hits[nm])} called identifiable; binomial 95 % range at 0.95: [{lo_b:.3f}, {hi_b:.3f}]")


if __name__ == "__main__":
    main()
