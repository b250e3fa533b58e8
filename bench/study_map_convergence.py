"""Mesh convergence of the simulated density map: the observed order behind the mesh check.

    python bench/study_map_convergence.py [--case config/tests/ring-coarse.yaml]
        [--sizes 0.7 0.35 0.175 0.0875] [--R 0.7] [--alpha 0.08] [--mu MU] [--photo 0.77 0.775]

A ring case at one parameter point on nested meshes; the map is the area average over a grid of
photos of the upper half of the wall (r 7.35-11.2, z 15.5-23.25 mm; --photo, mm: the coverage
study's 0.77 x 0.775 by default; the default config's 77 photos are 0.55 x 0.705 in this grid).
Prints the RMS difference of successive maps (raw and with the mean removed, as the profiled bias
does) and the observed order log2(d_i / d_{i+1}) for halved sizes.  --mu sets the wall friction
(default: the case's).
"""
from __future__ import annotations

import argparse
import math
import time

from capfit.estimate.virtual_lab import FEMap, PhotoPlan

REGION = ((7.35, 11.2), (15.5, 23.25))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="config/tests/ring-coarse.yaml")
    ap.add_argument("--sizes", type=float, nargs="+", default=[0.7, 0.35, 0.175, 0.0875])
    ap.add_argument("--R", type=float, default=0.7)
    ap.add_argument("--alpha", type=float, default=0.08)
    ap.add_argument("--mu", type=float, default=None)
    ap.add_argument("--photo", type=float, nargs=2, default=[0.77, 0.775])
    args = ap.parse_args()
    plan = PhotoPlan(*REGION, tuple(args.photo))
    values = {"R": args.R, "alpha": args.alpha, **({"mu": args.mu} if args.mu is not None else {})}
    print(f"{args.case} at {values}, {plan.footprints()[0].size} photos of {args.photo[0]:g} x {args.photo[1]:g} mm")
    maps = []
    for h in args.sizes:
        t0 = time.perf_counter()
        m = FEMap(args.case, plan, mesh_size=h)(values)
        if m is None:
            raise SystemExit(f"the FE run on mesh {h} mm failed")
        maps.append(m)
        print(f"mesh {h:g} mm: {time.perf_counter() - t0:.1f} s", flush=True)
    diffs = []
    for (ha, a), (hb, b) in zip(zip(args.sizes, maps), zip(args.sizes[1:], maps[1:])):
        d = b - a
        diffs.append(math.sqrt(((d - d.mean()) ** 2).mean()))
        print(f"{ha:g} -> {hb:g} mm: RMS map difference {math.sqrt((d ** 2).mean()):.4g} g/cm3, "
              f"mean removed {diffs[-1]:.4g}")
    for i in range(len(diffs) - 1):
        ratio = args.sizes[i] / args.sizes[i + 1]
        print(f"observed order ({args.sizes[i]:g}, {args.sizes[i + 1]:g}, {args.sizes[i + 2]:g} mm): "
              f"{math.log(diffs[i] / diffs[i + 1], ratio):.2f}")


if __name__ == "__main__":
    main()
