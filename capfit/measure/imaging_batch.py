"""Analyse a set of photos, in a process pool, with set-level checks.

All photos of a set must share size, bit depth and channel count (the set's
most common kind); a per-set threshold pools the flattened histograms of all
photos first (two passes).  Results come back in manifest order, so the output
does not depend on the number of workers.
"""
from __future__ import annotations

from collections import Counter
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from . import imaging
from .imaging import ImageError, Segmentation

FIGURES = ("solid_fraction", "threshold", "contrast", "saturated_fraction", "pore_count",
           "illumination_range", "brightness", "valid_fraction", "slope")


def _one(job: tuple) -> dict:
    path, mask_path, seg, threshold = job
    img = imaging.read_image(path)
    mask = imaging.read_mask(mask_path, img.shape) if mask_path else None
    out = imaging.analyse(img, seg, mask, threshold)
    out.update(shape=img.shape, bit_depth=img.bit_depth, channels=img.channels)
    return out


def _run(jobs: list[tuple], workers: int) -> list[dict]:
    if workers <= 1 or len(jobs) <= 1:
        return [_one(j) for j in jobs]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(_one, jobs, chunksize=max(1, len(jobs) // (4 * workers))))


def _kind(res: dict) -> tuple:
    return res["shape"], res["bit_depth"], res["channels"]


def _describe(kind: tuple) -> str:
    (h, w), depth, ch = kind
    return f"{w}x{h} px, {depth}-bit, {'RGB' if ch == 3 else 'grayscale'}"


def analyse_set(images: list[str], masks: list[str], seg: Segmentation, scope: str = "image",
                workers: int = 1) -> list[dict]:
    """Per-photo figures (FIGURES) and pixel shape (h, w) of every image, in order; scope "image" or
    "set" threshold.  The photos share one shape, bit depth and channel count (else ImageError)."""
    if scope not in ("image", "set"):
        raise ValueError(f"threshold scope {scope!r}: allowed image, set")
    jobs = [(p, m or None, seg, None) for p, m in zip(images, masks)]
    results = _run(jobs, workers)
    kinds = Counter(_kind(r) for r in results)
    common = max(kinds.items(), key=lambda kv: kv[1])[0] if len(kinds) > 1 else next(iter(kinds))
    for path, res in zip(images, results):
        if _kind(res) != common:
            raise ImageError(f"{path}: {_describe(_kind(res))}, but the set's photos are {_describe(common)}")
    if scope == "set" and seg.method in ("otsu", "isodata"):
        pooled = np.sum([r["histogram"] for r in results], axis=0)
        t = imaging.threshold_from_histogram(pooled, seg.method)
        results = _run([(p, m, s, t) for p, m, s, _ in jobs], workers)
    return [{**{k: r[k] for k in FIGURES}, "shape": r["shape"]} for r in results]
