"""Mesh convergence of the simulated density map: the observed order behind the mesh check.

    python bench/study_map_convergence.py [--sizes 0.7 0.35 0.175 0.0875] [--R 0.7] [--alpha 0.08]

The coarse ring (config/tests/ring-coarse.yaml) at one parameter point on nested meshes; the
map is the area average over the coverage study's photos.  Prints the RMS difference of
successive maps (raw and with the mean removed, as the profiled bias does) and the observed
order log2(d_i / d_{i+1}) for halved sizes.
"""
from __future__ import annotations

import argparse
import math
import time


from capfit.estimate.virtual_lab import FEMap, PhotoPlan

CASE = "config/tests/ring-coarse.yaml"
PLAN = PhotoPlan((7.35, 11.2), (15.5, 23.25), (0.77, 0.775))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=float, nargs="+", default=[0.7, 0.35, 0.175, 0.0875])
    ap.add_argument("--R", type=float, default=0.7)
    ap.add_argument("--alpha", type=float, default=0.08)
    args = ap.parse_args()
    maps = []
    for h in args.sizes:
        t0 = time.perf_counter()
        m = FEMap(CASE, PLAN, mesh_size=h)({"R": args.R, "alpha": args.alpha})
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
