"""Coverage of the Gauss-Newton 95 % intervals over seeded virtual-lab replicates.

    python bench/study_coverage.py [--replicates 40] [--joint] [--lab] [--press] [--mu] [--no-mesh-check]
        [--wide-truths] [--random-starts | --from-truth] [--workers 2] [--skip I] [--stop J]
    python bench/study_coverage.py --issue-case [--replicates 20] [--workers 2]

Truth run on a finer mesh (--truth-mesh, 0.175 mm) than the calibration (the coarse ring,
0.7 mm, with the mesh check at 0.35 mm unless --no-mesh-check);
each replicate's map: 3 specimens, photo noise 0.015 g/cm3, specimen offsets 0.005,
bias +0.02 g/cm3 and a pore fraction misjudged by 3 % (capfit.estimate.virtual_lab).
Truths are drawn per replicate (seeded) from R 0.4-1.0 (alpha 0.03-0.13 with --joint;
alpha fixed at its truth otherwise).  With --lab, the four constant-p shear tests of the
bundled plan join the map, measured on each truth with their sigma (3 MPa); with --press, the
press record of data/ring/press_plan.csv read off each truth run (sigma 2 %); with --mu, the wall
friction mu is drawn per replicate from 0.08-0.2 and calibrated too (start 0.12).  With
--wide-truths, R is drawn from 0.4-1.3 and alpha from 0.02-0.15 (the whole range the calibration
must handle); with --random-starts, each replicate's search starts from a point drawn uniformly
from the inner 90 % of the parameter box instead of the config's start (0.3, 0.05, 0.12); with
--from-truth, at its truth (a miss that remains is no search failure).
--issue-case: issue 12's held-out case instead, replicated over the noise's seeds: R = 0.62 with
alpha fixed at 0.05, the map alone, on the default ring as the workflow searches it (0.49 mm, then
the case's 0.245 mm; truth on 0.15 mm; the config's photos of 0.55 x 0.705 mm); prints the errors
|R - 0.62| (median, largest, how many within 0.03) beside the coverage.
Prints each replicate (with the chi2 of its estimate) and the coverage with its binomial 95 % range.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
from scipy import stats

from capfit.estimate.virtual_lab import FEMap, PhotoPlan, calibrate, noisy_map
from capfit.labtests import read_lab_tests, synthesise
from capfit.press import read_press_record, synthesise_press

CASE = "config/tests/ring-coarse.yaml"
LAB_PLAN = "data/ring/lab_tests_plan.csv"
PRESS_PLAN = "data/ring/press_plan.csv"
PLAN = PhotoPlan((7.35, 11.2), (15.5, 23.25), (0.77, 0.775))
#: issue 12's held-out case: the default ring and photo plan, truth, search mesh, truth mesh
ISSUE_CASE = {"case": "config/cases/ring.yaml", "plan": PhotoPlan((7.35, 11.2), (15.5, 23.25), (0.55, 0.705)),
              "truth": {"R": 0.62, "alpha": 0.05, "mu": 0.17}, "search_mesh": 0.49, "truth_mesh": 0.15}
BOUNDS = {"R": (0.01, 1.5), "alpha": (0.01, 0.22), "mu": (0.05, 0.35)}
START = {"R": 0.3, "alpha": 0.05, "mu": 0.12}
#: issue 12's efficiency goal: FE evaluations from the default start, by number of parameters
EFFICIENCY_GOAL = {1: 6, 2: 15, 3: 25}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--replicates", type=int, default=40)
    ap.add_argument("--joint", action="store_true", help="calibrate R and alpha together")
    ap.add_argument("--truth-mesh", type=float, default=0.175, help="mesh size of the truth runs, mm")
    ap.add_argument("--no-mesh-check", action="store_true", help="leave out the mesh check at the estimate")
    ap.add_argument("--lab", action="store_true",
                    help="add the lab tests of data/ring/lab_tests_plan.csv, measured on each truth (seeded)")
    ap.add_argument("--press", action="store_true", help="add the press record of data/ring/press_plan.csv")
    ap.add_argument("--mu", action="store_true", help="draw the wall friction per replicate and calibrate it")
    ap.add_argument("--wide-truths", action="store_true", help="truths R 0.4-1.3, alpha 0.02-0.15")
    ap.add_argument("--random-starts", action="store_true",
                    help="start each search at a point drawn from the inner 90 %% of the box (seeded)")
    ap.add_argument("--from-truth", action="store_true", help="start each search at its truth")
    ap.add_argument("--issue-case", action="store_true",
                    help="issue 12's case: R 0.62, alpha fixed at 0.05, the map alone, default ring")
    ap.add_argument("--workers", type=int, default=1, help="replicates run in parallel processes")
    ap.add_argument("--log", action="store_true", help="print each replicate's optimiser log (both searches)")
    ap.add_argument("--skip", type=int, default=0,
                    help="run only the replicates from this index on (the same draws; to extend a study)")
    ap.add_argument("--stop", type=int, default=None,
                    help="and only those before this index (the same draws; to rerun one replicate)")
    args = ap.parse_args()
    rng = np.random.default_rng(2026)
    names = (["R", "alpha"] if args.joint else ["R"]) + (["mu"] if args.mu else [])
    # the truths are drawn in order before any replicate runs: the same for any --workers (mu drawn
    # after the others, so that R and alpha are those of the runs without --mu)
    r_range, a_range = ((0.4, 1.3), (0.02, 0.15)) if args.wide_truths else ((0.4, 1.0), (0.03, 0.13))
    truths = [{"R": round(float(rng.uniform(*r_range)), 3), "alpha": round(float(rng.uniform(*a_range)), 3)}
              for _ in range(args.replicates)]
    for t in truths:
        t["mu"] = round(float(rng.uniform(0.08, 0.2)), 3) if args.mu else 0.17
    if args.issue_case:
        names, truths = ["R"], [dict(ISSUE_CASE["truth"]) for _ in range(args.replicates)]
    # the starts from a stream of their own: the truths stay those of the runs without --random-starts
    start_rng = np.random.default_rng(2027)
    starts = [{n: round(float(lo + (hi - lo) * start_rng.uniform(0.05, 0.95)), 3) for n, (lo, hi) in BOUNDS.items()}
              if args.random_starts else dict(START) for _ in range(args.replicates)]
    if args.from_truth:
        starts = [dict(t) for t in truths]
    t0 = time.perf_counter()
    jobs = [(i, truths[i], starts[i], names, args) for i in range(args.skip, min(args.stop or args.replicates, args.replicates))]
    if args.workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(args.workers) as pool:
            results = list(pool.map(replicate, jobs))
    else:
        results = [replicate(j) for j in jobs]
    hits = {n: [r["hit"][n] for r in results] for n in names}
    ident_hits = {n: [r["hit"][n] for r in results if r["identifiable"][n]] for n in names}
    evals = [r["evaluations"] for r in results]
    # the refined search's runs and the third mesh's
    evals_fine = [r["refined_evaluations"] + r["third_mesh_evaluations"] for r in results]
    n = len(results)
    lo_b, hi_b = stats.binom.ppf([0.025, 0.975], n, 0.95) / n
    print(f"\n{n} replicates, {time.perf_counter() - t0:.0f} s; FE runs per calibration: median "
          f"{int(np.median(evals))}, max {max(evals)} on the search mesh; median {int(np.median(evals_fine))}, "
          f"max {max(evals_fine)} on the refined meshes (the third mesh's run included); total median {int(np.median(np.add(evals, evals_fine)))}")
    totals = np.add(evals, evals_fine)
    goal = EFFICIENCY_GOAL.get(len(names))
    if goal is not None:
        print(f"FE runs in all (both meshes) within issue 12's goal for {len(names)} parameter(s) (<= {goal}): "
              f"{int(np.sum(totals <= goal))} of {n}, total max {int(totals.max())}"
              + ("" if START == starts[0] else " (these searches did not start at the config's start)"))
    if args.issue_case:
        err = np.array([r["error"]["R"] for r in results])
        print(f"|R - {ISSUE_CASE['truth']['R']}|: median {np.median(err):.4f}, max {err.max():.4f}; within 0.03 in "
              f"{int(np.sum(err <= 0.03))} of {n}")
    combo = [r["combination_hit"] for r in results if r["combination_hit"] is not None]
    if combo:
        print(f"coverage of the best determined combination's 95 % interval: {np.mean(combo):.3f} of "
              f"{len(combo)}; binomial 95 % range at 0.95: [{lo_b:.3f}, {hi_b:.3f}]")
    for nm in names:
        print(f"coverage of {nm}: {np.mean(hits[nm]):.3f} (all intervals), "
              f"{np.mean(ident_hits[nm]) if ident_hits[nm] else float('nan'):.3f} over the "
              f"{len(ident_hits[nm])} called identifiable; binomial 95 % range at 0.95: [{lo_b:.3f}, {hi_b:.3f}]")


def replicate(job) -> dict:
    """One seeded virtual lab and its calibration; prints its line when done."""
    i, truth, start, names, args = job
    case, plan = (ISSUE_CASE["case"], ISSUE_CASE["plan"]) if args.issue_case else (CASE, PLAN)
    truth_map = FEMap(case, plan, mesh_size=ISSUE_CASE["truth_mesh"] if args.issue_case else args.truth_mesh)
    ds = truth_run(truth_map, truth)
    meas = noisy_map(truth_map.photo_map(ds), 3, 0.015, 0.005, 0.02, seed=1000 + i, porosity_error=0.03)
    fixed = {n: truth[n] for n in ("alpha", "mu") if n not in names}
    model = FEMap(case, plan, fixed=fixed)
    fine = None if args.no_mesh_check else model.refined(2.0)
    if args.issue_case:     # searched on the case coarsened to 0.49 mm, finished on its own mesh
        model, fine = FEMap(case, plan, mesh_size=ISSUE_CASE["search_mesh"], fixed=fixed), model
    tests = synthesise(model.card(truth), read_lab_tests(LAB_PLAN, require_values=False),
                       seed=2000 + i) if args.lab else None
    press = synthesise_press(ds, read_press_record(PRESS_PLAN, punch_names=truth_map.case.punch_names,
                                                   require_values=False), seed=3000 + i) if args.press else None
    out = calibrate(model, meas, {n: BOUNDS[n] for n in names}, {n: start[n] for n in names},
                    fine_model=fine, lab_tests=tests,
                    press_record=press)
    res = {"hit": {}, "identifiable": {}, "evaluations": out["evaluations"],
           "refined_evaluations": out["refined_evaluations"],
           "third_mesh_evaluations": out.get("third_mesh_evaluations", 0),
           "error": {n: abs(out["estimate"][n] - truth[n]) for n in names}}
    row = []
    for n in names:
        lo, hi = out["interval"][n]
        assert lo <= out["estimate"][n] <= hi
        hit = lo <= truth[n] <= hi
        res["hit"][n], res["identifiable"][n] = hit, bool(out["identifiable"][n])
        row.append(f"{n} {truth[n]:.3f} -> {out['estimate'][n]:.4f} [{lo:.4f}, {hi:.4f}] "
                   f"{'covered' if hit else 'MISSED'}{'' if out['identifiable'][n] else ' (not identifiable)'}")
    # the best determined combination c . x = value +- half: does it hold at the truth?
    res["combination_hit"] = None
    if out.get("determined"):
        best = out["determined"][0]
        at_truth = sum(c * truth[n] for n, c in best["coefficients"].items())
        res["combination_hit"] = abs(at_truth - best["value"]) <= best["half_width_95"]
        row.append(f"{best['text']} (truth {at_truth:.4g}: "
                   f"{'covered' if res['combination_hit'] else 'MISSED'})")
    why = sorted({out["reason"][n] for n in names if out.get("reason", {}).get(n)})
    print(f"{i:3d}  " + ("start " + ", ".join(f"{n} {start[n]:g}" for n in names) + "; " if start != START else "")
          + "; ".join(row) + f"; chi2 {out['chi2']:.4f}; {out['evaluations']} FE runs + {out['refined_evaluations']} refined"
          + f" + {out.get('third_mesh_evaluations', 0)} third mesh"
          + "".join(f"\n       not identifiable: {w}" for w in why)
          + ("".join(f"\n       | {line}" for line in out["log"]) if args.log else ""), flush=True)
    return res


_TRUTH_RUNS: dict = {}


def truth_run(truth_map, truth):
    """The truth's FE result, run once per process for each truth (the issue case's replicates share one)."""
    key = (truth_map.case.mesh.size, tuple(sorted(truth.items())))
    if key not in _TRUTH_RUNS:
        _TRUTH_RUNS.clear()
        _TRUTH_RUNS[key] = truth_map.run(truth)
    return _TRUTH_RUNS[key]


if __name__ == "__main__":
    main()
