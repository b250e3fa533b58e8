"""Benchmark: analyse 100 synthetic photos of 2 megapixels (1632 x 1224 px) on 2 workers.

Generates the photos (not timed) with capfit.synth into a temporary folder,
then times ``imaging_batch.analyse_set`` (read, flatten, segment, count) and
prints the wall time, the per-photo figure and the accuracy against the
rendered solid fraction; then times the whole ``measure`` stage (manifest,
analysis, averaging, order-4 fit, map.nc and map.png) on the same photos laid
out as a 10 x 10 grid.  Goal (issue 4): <= 10 s for the 100 photos.

    python bench/bench_measure.py [--photos 100] [--workers 2]

The stage's order-4 fit needs 5 rows of the grid: at least 50 photos (fewer: the stage fails, the
analysis figures are still printed).
"""
from __future__ import annotations

import argparse
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from skimage import io

from capfit.cli import main as capfit_main
from capfit.measure.imaging import Segmentation
from capfit.measure.imaging_batch import analyse_set
from capfit.synth import PoreModel, Optics, render_photo, render_pores

SHAPE = (1224, 1632)  # rows, columns: 2.0 megapixels, 4:3 like the 0.65 x 0.50 mm photos


def _make(job):
    k, folder = job
    rng = np.random.default_rng([2024, k])
    porosity = rng.uniform(0.08, 0.22)
    pores = render_pores(SHAPE, porosity, PoreModel(median_radius=22.0), rng)  # ~100-200 pores a photo
    path = Path(folder) / f"p{k:03d}.png"
    io.imsave(path, render_photo(pores, Optics(), rng), check_contrast=False)
    return str(path), 1.0 - float(pores.mean())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--photos", type=int, default=100)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        t0 = time.perf_counter()
        with ProcessPoolExecutor(args.workers) as pool:
            made = list(pool.map(_make, [(k, folder) for k in range(args.photos)]))
        print(f"generated {args.photos} photos of {SHAPE[1]}x{SHAPE[0]} px in {time.perf_counter() - t0:.1f} s (not timed)")
        paths, truth = zip(*made)
        t0 = time.perf_counter()
        figures = analyse_set(list(paths), [""] * len(paths), Segmentation(), "image", args.workers)
        wall = time.perf_counter() - t0
        manifest = Path(folder) / "manifest.csv"
        rows = [f"{Path(p).name},A,{0.65 * (k % 10) + 0.325:.3f},{0.5 * (k // 10) + 0.25:.3f},0.65,0.5"
                for k, p in enumerate(paths)]
        manifest.write_text("image,specimen,x,y,width,height\n" + "\n".join(rows) + "\n")
        t0 = time.perf_counter()
        status = capfit_main(["measure", str(manifest), "--theoretical-density", "7.85", "-o",
                              str(Path(folder) / "map.nc"), "--workers", str(args.workers)])
        stage = time.perf_counter() - t0
    err = np.array([f["solid_fraction"] for f in figures]) - np.array(truth)
    pores = np.array([f["pore_count"] for f in figures])
    print(f"analysed {args.photos} photos on {args.workers} workers in {wall:.2f} s "
          f"({1000 * wall / args.photos:.0f} ms per photo; goal <= 10 s per 100)")
    print(f"pores per photo {pores.min()}-{pores.max()}; solid-fraction error vs rendered: "
          f"mean abs {np.abs(err).mean():.5f}, worst {np.abs(err).max():.5f}")
    if status:
        raise SystemExit(f"the measure stage failed (exit {status}, above): no stage time")
    print(f"whole measure stage (manifest -> map.nc + map.png) on the same photos: {stage:.2f} s")


if __name__ == "__main__":
    main()
