"""Virtual labs at the ends of the supported range on the default ring, in process.

    python bench/study_range_ends.py [--truth R ALPHA MU ...] [--seeds 101 202 303] [--workers 2]
        [--no-third-mesh]

The default case (config/cases/ring.yaml, 0.245 mm; searched on 0.49 mm, finished on 0.245 mm, the
third mesh 0.1225 mm) with map, the four constant-p shear tests of data/ring/lab_tests_plan.csv and
the press record of data/ring/press_plan.csv, each measured on its truth run at 0.1225 mm
(capfit.estimate.virtual_lab: 3 specimens, photo noise 0.015 g/cm3, bias +0.02, pore fraction
misjudged by 3 %), from the config's start.  Default truths: R 1.25, alpha 0.14, mu 0.09 and R 0.45,
alpha 0.03, mu 0.19.  Prints per replicate each parameter's estimate, interval and whether it covers
the truth, which discretisation allowance was used and the map's observed order, and the best
determined combination at the truth.
"""
from __future__ import annotations

import argparse

from capfit.estimate.virtual_lab import FEMap, PhotoPlan, calibrate, noisy_map
from capfit.labtests import read_lab_tests, synthesise
from capfit.press import read_press_record, synthesise_press

RING = "config/cases/ring.yaml"
PLAN = PhotoPlan((7.35, 11.2), (15.5, 23.25), (0.55, 0.705))
BOUNDS = {"R": (0.01, 1.5), "alpha": (0.01, 0.22), "mu": (0.05, 0.35)}
START = {"R": 0.3, "alpha": 0.05, "mu": 0.12}
PRECISION = {"R": 0.03, "alpha": 0.01, "mu": 0.02}


def replicate(job) -> str:
    truth, seed, third_mesh = job
    truth_map = FEMap(RING, PLAN, mesh_size=0.1225)
    ds = truth_map.run(truth)
    meas = noisy_map(truth_map.photo_map(ds), 3, 0.015, 0.005, 0.02, seed=1000 + seed, porosity_error=0.03)
    model = FEMap(RING, PLAN, mesh_size=0.49)
    tests = synthesise(model.card(truth), read_lab_tests("data/ring/lab_tests_plan.csv", require_values=False),
                       seed=2000 + seed)
    press = synthesise_press(ds, read_press_record("data/ring/press_plan.csv", punch_names=truth_map.case.punch_names,
                                                   require_values=False), seed=3000 + seed)
    out = calibrate(model, meas, BOUNDS, START, fine_model=model.refined(2.0), lab_tests=tests, press_record=press,
                    precision=PRECISION, third_mesh=third_mesh)
    disc = out["discretisation"]
    order = disc.get("third_mesh", {}).get("observed_order", float("nan"))
    lines = [f"truth {truth}, seed {seed}: FE runs {out['evaluations']} + {out['refined_evaluations']} + "
             f"{out['third_mesh_evaluations']}; allowance of the {disc['used']}, observed order {order:.3f}"]
    for n in BOUNDS:
        lo, hi = out["interval"][n]
        lines.append(f"  {n}: {out['estimate'][n]:.4f} [{lo:.4f}, {hi:.4f}] "
                     f"{'covered' if lo <= truth[n] <= hi else 'MISSED'}, allowance {disc['half_width_95'][n]:.4f}")
    best = out["determined"][0]
    at_truth = sum(c * truth[n] for n, c in best["coefficients"].items())
    hit = abs(at_truth - best["value"]) <= best["half_width_95"]
    lines.append(f"  {best['text']}: {at_truth:.4f} at the truth, {'covered' if hit else 'MISSED'}")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--truth", type=float, nargs=3, action="append", metavar=("R", "ALPHA", "MU"))
    ap.add_argument("--seeds", type=int, nargs="+", default=[101, 202, 303])
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--no-third-mesh", action="store_true")
    args = ap.parse_args()
    truths = [dict(zip(BOUNDS, t)) for t in (args.truth or [(1.25, 0.14, 0.09), (0.45, 0.03, 0.19)])]
    jobs = [(t, s, not args.no_third_mesh) for t in truths for s in args.seeds]
    if args.workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(args.workers) as pool:
            for text in pool.map(replicate, jobs):
                print(text, flush=True)
    else:
        for job in jobs:
            print(replicate(job), flush=True)


if __name__ == "__main__":
    main()
