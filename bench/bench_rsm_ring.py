"""Calibrate (R, alpha) of the ring case against a synthetic measured map with known truth.

    python bench/bench_rsm_ring.py [--objective ssr|r] [--noise 0.02] [--maxdes 25]

The "measurement" is the solver's own map at the seed's calibrated (R, alpha) =
(0.88, 0.09), sampled by capfit.compare on a 0.50 x 0.65 mm photo grid over the
section (edge photos excluded), plus independent noise for 3 specimens.  The
optimiser starts at the seed's (0.3, 0.05) with the seed's settings; each FE
run is `python -m solver run config/cases/ring.yaml --set R=.. --set alpha=..`.
Prints evaluations, the result, the stopping reason, the confidence regions and
wall times.  Not a test: FE runs take seconds each.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import xarray as xr

from capfit.compare import compare, measurement_matrix
from capfit.rsm import Optimizer

ROOT = Path(__file__).resolve().parents[1]
CASE = ROOT / "config" / "cases" / "ring.yaml"
TRUTH = {"R": 0.88, "alpha": 0.09}


def fe_run(point, folder: Path) -> xr.Dataset | None:
    out = folder / ("R%s_alpha%s.nc" % (point["R"], point["alpha"]))
    cmd = [sys.executable, "-m", "solver", "run", str(CASE), "-o", str(out), "--quiet", "--time-limit", "300"]
    for k, v in point.items():
        cmd += ["--set", f"{k}={v!r}"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0 or not out.exists():
        print(f"  FE error at {point}: {proc.stderr.strip()[-200:]}")
        return None
    with xr.open_dataset(out) as ds:
        return ds.load()


def photo_map(res: xr.Dataset, noise: float, seed: int = 0) -> xr.Dataset:
    r0, r1, z0, z1 = 7.35, 11.2, 7.75, 23.25                  # section, final configuration, mm
    pr, pz = np.meshgrid(np.arange(r0 + 0.25, r1 - 0.249, 0.5), np.arange(z0 + 0.325, z1 - 0.324, 0.65),
                         indexing="ij")
    n_r, n_z = pr.shape
    excluded = np.zeros(pr.shape, bool)
    excluded[[0, -1], :] = True                                  # one column from the vertical edges
    excluded[:, [0, 1, -2, -1]] = True                           # two rows from the horizontal edges
    pr, pz, excluded = pr.ravel(), pz.ravel(), excluded.ravel()
    n = len(pr)
    shell = xr.Dataset({"density": ("photo", np.zeros(n)), "excluded": ("photo", np.zeros(n, bool))},
                       coords={"r": ("photo", pr), "z": ("photo", pz), "width": ("photo", np.full(n, 0.5)),
                               "height": ("photo", np.full(n, 0.65))})
    truth = np.array(compare(res, shell)["sim"])
    by_spec = truth + np.random.default_rng(seed).normal(0, noise * np.sqrt(3), (3, n))
    by_spec[:, excluded] = np.nan
    mean = np.where(excluded, np.nan, by_spec.mean(axis=0))
    return shell.assign(density=("photo", mean), density_fit=("photo", mean),
                        density_by_specimen=(("specimen", "photo"), by_spec), excluded=("photo", excluded))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objective", choices=("ssr", "r"), default="ssr")
    ap.add_argument("--noise", type=float, default=0.02, help="photo noise of the specimen mean, g/cm3")
    ap.add_argument("--maxdes", type=int, default=25)
    ap.add_argument("--rmse-max", type=float, default=0.3, help="RMSE constraint for --objective r")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        t0 = time.perf_counter()
        mp = photo_map(fe_run(TRUTH, folder), a.noise)
        use = ~mp["excluded"].values
        print(f"truth run + map: {time.perf_counter() - t0:.1f} s; {use.sum()} photos used of {use.size}")
        kw = {"constraint": {"rmse": a.rmse_max}} if a.objective == "r" else {}
        opt = Optimizer.create({"R": (0.01, 1.5), "alpha": (0.01, 0.22)}, {"R": 0.3, "alpha": 0.05},
                               measurement=measurement_matrix(mp), objective=a.objective,
                               maxdes=a.maxdes, **kw)
        t_fe = t_cmp = 0.0
        while not opt.done:
            results = []
            for p in opt.ask():
                t = time.perf_counter()
                res = fe_run(p, folder)
                t_fe += time.perf_counter() - t
                t = time.perf_counter()
                results.append(None if res is None else compare(res, mp))
                t_cmp += time.perf_counter() - t
            opt.tell(results)
        best = opt.best()
        v = best["values"]
        print(f"{opt.n_evaluations} evaluations ({sum(e['status'] != 'ok' for e in opt.state['evaluations'])} "
              f"failed); FE {t_fe:.1f} s, compare {t_cmp:.1f} s")
        print(f"stop: {opt.stopping_reason}")
        print(f"best {best['point']} (truth {TRUTH}): r {v['r']:.4f}, SSR {v['ssr']:.4g}, RMSE {v['rmse']:.4f}, "
              f"bias {v['bias']:+.4f}")
        t = time.perf_counter()
        reg = opt.confidence_region(n_boot=500)
        print(f"confidence region ({time.perf_counter() - t:.1f} s):")
        if reg["beale"] and reg["beale"].get("identifiable"):
            b = reg["beale"]
            print(f"  Beale [{b['method']}]: centre {np.round(b['centre'], 4).tolist()}, 95% half-widths "
                  f"{np.round(b['half_width'], 4).tolist()}, correlation {b['correlation'][0][1]:+.3f}")
        if reg["bootstrap"]:
            b = reg["bootstrap"]
            print(f"  bootstrap: estimate {np.round(b['estimate'], 4).tolist()}, 95% interval "
                  f"R {np.round(np.array(b['interval'])[:, 0], 4).tolist()}, alpha "
                  f"{np.round(np.array(b['interval'])[:, 1], 4).tolist()}, correlation {b['correlation'][0][1]:+.3f}")
        for w in reg["warnings"]:
            print("  warning:", w)
        print("log:")
        print("\n".join("  " + line for line in opt.state["log"]))


if __name__ == "__main__":
    main()
