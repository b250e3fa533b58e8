"""The map's bias model on image-based virtual experiments (capfit synth + capfit measure).

    python bench/study_image_bias.py FIRST_SEED END_SEED [--scale]

Coarse ring, truth = data/tests/ring-coarse/truth.nc (R = 0.88, alpha = 0.09, the calibration's
own mesh, so no discretisation error); per seed: synthetic micrographs of 3 specimens, the
measured map, and R calibrated with alpha fixed, with the offset-only (default here) or the
affine (--scale) bias model.  Prints the estimate, interval, t = (estimate - truth) / SE.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import xarray as xr
import yaml

from capfit.compare import measurement_matrix, photo_footprints
from capfit.estimate.gauss_newton import GaussNewton
from capfit.estimate.virtual_lab import FEMap

TRUE_R = 0.88
SYNTH = ("--field-nc data/tests/ring-coarse/truth.nc --theoretical-density 7.85 --r 7.35 11.2 --z 15.5 23.25 "
         "--photo 0.77 0.775 --pixels 240 240 --specimens A B C --pore-radius 5.0 --specimen-scatter 0.005 "
         "--symmetry z_min")


class _Footprints:
    def __init__(self, fp):
        self.fp = fp

    def footprints(self):
        return self.fp["r"], self.fp["z"], self.fp["width"], self.fp["height"]


def measured_map(folder: Path, seed: int) -> Path:
    py = sys.executable
    subprocess.run(f"{py} -m capfit synth {folder} {SYNTH} --seed {seed}".split(), check=True, capture_output=True)
    plan = yaml.safe_load((folder / "case.yaml").read_text())
    plan["measurement"]["exclude"] = {"columns": 1, "rows": 1}
    (folder / "case.yaml").write_text(yaml.safe_dump(plan))
    out = folder / "map.nc"
    subprocess.run(f"{py} -m capfit measure {folder}/manifest.csv --case {folder}/case.yaml --order 2 "
                   f"--workers 1 -o {out}".split(), check=True, capture_output=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("first", type=int)
    ap.add_argument("end", type=int)
    ap.add_argument("--scale", action="store_true", help="profile the affine bias b + c rho")
    args = ap.parse_args()
    hits = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(args.first, args.end):
            with xr.open_dataset(measured_map(Path(tmp) / f"s{seed}", seed)) as mp:
                fp = photo_footprints(mp)
                meas = measurement_matrix(mp)
            model = FEMap("config/tests/ring-coarse.yaml", _Footprints(fp), fixed={"alpha": 0.09})
            opt = GaussNewton.create({"R": (0.01, 1.5)}, {"R": 0.5}, meas, scale=args.scale)
            while not opt.done:
                opt.tell([{"sim": model(p).tolist()} for p in opt.ask()])
            s = opt.summary()
            lo, hi = s["interval"]["R"]
            hits.append(lo <= TRUE_R <= hi)
            print(f"seed {seed}: R {s['estimate']['R']:.4f} [{lo:.4f}, {hi:.4f}] "
                  f"{'covered' if hits[-1] else 'MISSED'}, t = {(s['estimate']['R'] - TRUE_R) / s['se']['R']:+.2f}, "
                  f"{opt.n_evaluations} FE runs", flush=True)
    print(f"coverage {np.mean(hits):.3f} over {len(hits)} seeds ({'affine' if args.scale else 'offset-only'} bias)")


if __name__ == "__main__":
    main()
