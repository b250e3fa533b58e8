"""Image analysis of one micrograph: illumination flattening, pore segmentation, quality.

A photo of a polished section shows bright solid and dark pores.  The local
relative density is the solid-pixel fraction of the photo (pixels masked as
not-powder count as neither).  Steps, per photo:

1. ``read_image``: 8/16-bit PNG, TIFF or JPEG, grayscale or RGB (an alpha channel's
   transparent pixels count as not-powder, as a mask's), or a 1-bit image, scaled to
   [0, 1] of the file's full scale; with ``pores: bright`` (a dark-field or inverted
   photo) the photo is inverted first.
2. ``illumination``: the background (the solid phase's brightness) as a smooth
   2-D polynomial over the photo, fitted to the solid pixels only, so that pores
   do not pull it down; ``flatten`` divides it out, so the solid phase reads 1
   everywhere and thresholds are fractions of the solid brightness (gain-free).
3. ``threshold``: ``isodata`` (midpoint of the two phase means; unbiased on
   blurred edges, the default), ``otsu``, ``fixed`` (a fraction of the solid
   brightness) or ``rgb`` (per-channel upper limits of "pore" in 0-255 units, as
   the dissertation's SimplePCI setting (180, 255, 255), applied to the photo
   flattened at its mean brightness, i.e. white-balanced).
4. ``analyse``: solid fraction, threshold used, phase contrast, saturated
   fraction, pore count, illumination range and the solid fraction's sensitivity
   to the threshold (used to turn a bulk-density mismatch into a threshold bias).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage
from skimage import filters, io

#: Bins of the flattened-intensity histogram on [0, HIST_MAX] (per-set thresholds pool these).
HIST_BINS = 2048
HIST_MAX = 2.0
#: Half-width (flattened units) of the window that measures d(solid fraction)/d(threshold).
SLOPE_WINDOW = 0.01
#: The histogram samples every HIST_STRIDE-th row and column.
HIST_STRIDE = 2
#: About this many pixels are sampled to fit the illumination surface.
FIT_SAMPLES = 16384
#: A photo whose powder pixels span less than this fraction of full scale has no contrast to segment.
MIN_RANGE = 0.02

METHODS = ("isodata", "otsu", "fixed", "rgb")
#: how pores look on the photo: dark on bright solid (a bright-field polished section), or bright
PORES = ("dark", "bright")
#: a photo whose solid fraction reads below this is refused: a compact's section is mostly solid,
#: and an inverted photo (bright pores read as dark ones) reads its pore fraction as its density
MIN_SOLID_FRACTION = 0.5


class ImageError(ValueError):
    """An unreadable or unsuitable image; the message names the file."""


@dataclass(frozen=True)
class Segmentation:
    """How pores are told from solid.

    method: one of METHODS; value: the fixed threshold (fraction of the solid
    brightness, flattened image); rgb: per-channel upper limits of pore (0-255 scale);
    min_pore_area: pores smaller than this (pixels) count as solid specks;
    background_order: order of the illumination polynomial (0: one brightness for the photo);
    pores: "dark" (on bright solid, the default) or "bright" (the photo is inverted first).
    """

    method: str = "isodata"
    value: float | None = None
    rgb: tuple[float, float, float] | None = None
    min_pore_area: int = 0
    background_order: int = 2
    pores: str = "dark"

    def __post_init__(self):
        if self.method not in METHODS:
            raise ValueError(f"threshold method {self.method!r}: allowed {', '.join(METHODS)}")
        if self.pores not in PORES:
            raise ValueError(f"pores {self.pores!r}: allowed {', '.join(PORES)}")
        if self.method == "fixed" and not (self.value is not None and 0.0 < self.value < HIST_MAX):
            raise ValueError(f"fixed threshold {self.value!r}: allowed 0 < value < {HIST_MAX} (fraction of the solid brightness)")
        if self.method == "rgb":
            if self.rgb is None or len(self.rgb) != 3 or not all(0 <= c <= 255 for c in self.rgb):
                raise ValueError(f"rgb threshold {self.rgb!r}: three channel limits in 0..255 needed")
        if not 0 <= self.background_order <= 4:
            raise ValueError(f"background_order {self.background_order}: allowed 0..4")
        if self.min_pore_area < 0:
            raise ValueError(f"min_pore_area {self.min_pore_area}: must be >= 0")


@dataclass(frozen=True)
class Image:
    """pixels: (H, W) or (H, W, 3) float32 in [0, 1]; bit_depth 8 or 16 (1 for a two-level image);
    transparent: (H, W) bool where an alpha channel is below full scale (not powder), or None."""

    pixels: np.ndarray
    bit_depth: int
    path: str
    transparent: np.ndarray | None = None

    def inverted(self) -> "Image":
        """The photo with its brightness inverted (bright pores become dark ones)."""
        return Image(np.float32(1.0) - self.pixels, self.bit_depth, self.path, self.transparent)

    @property
    def shape(self) -> tuple[int, int]:
        return self.pixels.shape[:2]

    @property
    def channels(self) -> int:
        return 1 if self.pixels.ndim == 2 else 3

    @property
    def gray(self) -> np.ndarray:
        """(H, W) luminance (ITU-R 601 weights, as skimage.color.rgb2gray's predecessor)."""
        if self.pixels.ndim == 2:
            return self.pixels
        p = self.pixels
        return (0.299 * p[..., 0] + 0.587 * p[..., 1] + 0.114 * p[..., 2]).astype(np.float32)


def read_image(path: str | Path) -> Image:
    """Read an 8/16-bit grayscale (with alpha or not), RGB(A) or 1-bit photo; raise ImageError
    naming the file.  Pixels whose alpha is below full scale are marked transparent."""
    path = str(path)
    if not Path(path).is_file():
        raise ImageError(f"{path}: image not found")
    try:
        raw = io.imread(path)
    except Exception as exc:  # any decoder's failure means the same thing to the user
        reason = str(exc).split("\n")[0]
        if "Could not find a backend" in reason:
            # imageio's own text goes on to suggest installing video plugins: the file is what is wrong
            reason = "no image decoder recognises its content"
        raise ImageError(f"{path}: cannot read image ({reason}); photos are PNG, TIFF, JPEG or BMP files "
                         "(8 or 16 bits, grey or RGB)") from None
    if raw.dtype == np.bool_:
        raw, depth = raw.astype(np.uint8), 1      # a two-level export (ImageJ, GIMP): 0 and 1
    elif raw.dtype == np.uint8:
        depth = 8
    elif raw.dtype == np.uint16:
        depth = 16
    else:
        raise ImageError(f"{path}: pixel type {raw.dtype} not supported (8- or 16-bit integer or 1-bit images only)")
    alpha = None
    if raw.ndim == 3 and raw.shape[2] in (2, 4):      # gray + alpha, RGB + alpha
        alpha, raw = raw[..., -1], raw[..., :-1]
    if raw.ndim == 3 and raw.shape[2] == 1:
        raw = raw[..., 0]
    elif raw.ndim == 3 and raw.shape[2] != 3 or raw.ndim not in (2, 3):
        raise ImageError(f"{path}: shape {raw.shape} is neither grayscale nor RGB (with or without alpha)")
    if min(raw.shape[:2]) < 8:
        raise ImageError(f"{path}: {raw.shape[1]}x{raw.shape[0]} px is too small to analyse")
    full = 2**depth - 1
    transparent = None
    if alpha is not None and np.any(alpha < full):
        transparent = alpha < full        # a cropped export's empty border: no powder there
    return Image(raw.astype(np.float32) * np.float32(1.0 / full), depth, path, transparent)


def read_mask(path: str | Path, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) bool, True where the pixel is not powder (coating, epoxy, scratch)."""
    img = read_image(path)
    if img.shape != shape:
        raise ImageError(f"{path}: mask is {img.shape[1]}x{img.shape[0]} px, photo is {shape[1]}x{shape[0]} px")
    return img.gray > 0.5


def _vandermonde(t: np.ndarray, order: int) -> np.ndarray:
    """(n, order+1) powers of t in [-1, 1]."""
    return t[:, None] ** np.arange(order + 1)[None, :]


def _surface_terms(order: int) -> list[tuple[int, int]]:
    return [(i, j) for i in range(order + 1) for j in range(order + 1 - i)]


def _threshold_of(values: np.ndarray, method: str) -> float:
    if method == "otsu":
        return float(filters.threshold_otsu(values))
    return float(filters.threshold_isodata(values))


def illumination(gray: np.ndarray, valid: np.ndarray | None = None, order: int = 2,
                 method: str = "isodata") -> np.ndarray:
    """(H, W) background brightness of the solid phase, a 2-D polynomial of total degree `order`.

    Fitted by least squares to a regular sample of solid pixels, re-selecting the
    solid pixels after each flattening (three rounds), so pores do not bias it.
    """
    h, w = gray.shape
    step = max(1, int(np.ceil(np.sqrt(h * w / FIT_SAMPLES))))
    ys = np.arange(step // 2, h, step)
    xs = np.arange(step // 2, w, step)
    sample = gray[np.ix_(ys, xs)].ravel()
    ok = np.ones_like(sample, bool) if valid is None else valid[np.ix_(ys, xs)].ravel()
    ty = 2.0 * ys / max(h - 1, 1) - 1.0
    tx = 2.0 * xs / max(w - 1, 1) - 1.0
    terms = _surface_terms(order)
    vy, vx = _vandermonde(ty, order), _vandermonde(tx, order)
    design = np.stack([np.outer(vy[:, j], vx[:, i]).ravel() for i, j in terms], axis=1)
    fitted = np.full_like(sample, float(np.mean(sample[ok])) if ok.any() else 1.0)
    coef = None
    for _ in range(3):
        flat = sample / np.maximum(fitted, 1e-6)
        solid = ok & (flat > _threshold_of(flat[ok], method))
        if solid.sum() < 4 * len(terms):
            break
        a = design[solid]
        # normal equations: a few terms on [-1, 1] are well conditioned, and this is 10x faster than lstsq
        coef = np.linalg.solve(np.einsum("ij,ik->jk", a, a), np.einsum("ij,i->j", a, sample[solid]))
        fitted = design @ coef
    if coef is None:  # too few solid pixels to fit: no flattening
        return np.full_like(gray, float(np.mean(gray)))
    c = np.zeros((order + 1, order + 1), np.float32)
    for (i, j), value in zip(terms, coef):
        c[j, i] = value
    vy = _vandermonde(np.linspace(-1.0, 1.0, h, dtype=np.float32), order)
    vx = _vandermonde(np.linspace(-1.0, 1.0, w, dtype=np.float32), order)
    # sum of (H, 1) x (1, W) outer products, not one (H, p) @ (p, W) product: BLAS would start
    # threads for it, and a pool of workers on 2 cores then runs 3x slower
    rows = c @ vx.T  # (p+1, W), small
    out = vy[:, :1] * rows[None, 0]
    for j in range(1, order + 1):
        out += vy[:, j:j + 1] * rows[None, j]
    return np.maximum(out, np.float32(1e-6), out=out)


def flatten(pixels: np.ndarray, background: np.ndarray, level: float = 1.0) -> np.ndarray:
    """pixels * level / background: the solid phase at `level` everywhere (1: relative brightness)."""
    gain = (level / background).astype(np.float32)
    return pixels * (gain if pixels.ndim == 2 else gain[..., None])


def histogram(flat_gray: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """(HIST_BINS,) int64 counts of flattened intensity on [0, HIST_MAX] (top bin holds the rest)."""
    v = flat_gray if valid is None else flat_gray[valid]
    idx = np.minimum(v * np.float32(HIST_BINS / HIST_MAX), np.float32(HIST_BINS - 1)).astype(np.int32)
    return np.bincount(idx.ravel(), minlength=HIST_BINS)


def threshold_from_histogram(counts: np.ndarray, method: str) -> float:
    """Otsu or isodata threshold of a flattened-intensity histogram (per-set thresholds)."""
    centres = (np.arange(HIST_BINS) + 0.5) * (HIST_MAX / HIST_BINS)
    nz = np.flatnonzero(counts)
    sl = slice(nz[0], nz[-1] + 1)
    hist = (counts[sl], centres[sl])
    if method == "otsu":
        return float(filters.threshold_otsu(hist=hist))
    return float(filters.threshold_isodata(hist=hist))


def _check_contrast(image: Image, valid) -> None:
    """Refuse a photo with nothing to segment (all black, all white, constant), naming the file."""
    values = image.gray if valid is None else image.gray[valid]
    lo, hi = float(values.min()), float(values.max())
    if hi - lo < MIN_RANGE:
        what = "all black" if hi < 0.05 else "all white" if lo > 0.95 else "constant"
        raise ImageError(f"{image.path}: no contrast ({what}: the powder pixels span {lo:.3g} to {hi:.3g} of full "
                         f"scale, less than {MIN_RANGE:g}); a polished section shows bright solid and dark "
                         "pores: check the exposure and that this is the photo meant")


def analyse(image: Image, seg: Segmentation, mask: np.ndarray | None = None,
            threshold: float | None = None) -> dict:
    """Quality figures and solid fraction of one photo.

    threshold: a set-wide threshold (flattened gray, fraction of the solid
    brightness) overriding the per-image one for the isodata/otsu methods.
    Returns a dict: solid_fraction, threshold, contrast ((solid - pore) / solid
    mean brightness, flattened, from the histogram: below/above the threshold), saturated_fraction (pixels at full scale in any channel),
    pore_count, illumination_range ((max - min) / mean of the background),
    brightness (mean solid brightness, fraction of full scale), valid_fraction,
    slope (|d solid_fraction / d threshold|, threshold in flattened units),
    histogram (HIST_BINS,) of the flattened photo's every HIST_STRIDE-th row and column.
    """
    as_taken = image           # saturation is the camera's, before any inversion
    if seg.pores == "bright":
        image = image.inverted()
    if image.transparent is not None:
        mask = image.transparent if mask is None else (mask | image.transparent)
    valid = None if mask is None else ~mask
    n_valid = gray_size = image.shape[0] * image.shape[1]
    if valid is not None:
        n_valid = int(np.count_nonzero(valid))
        if n_valid == 0:
            raise ImageError(f"{image.path}: the mask and the transparent pixels leave no powder pixels")
    gray = image.gray
    _check_contrast(image, valid)
    bg = illumination(gray, valid, seg.background_order, "otsu" if seg.method == "otsu" else "isodata")
    brightness = float(np.mean(bg if valid is None else bg[valid]))
    # the histogram (threshold, contrast, slope) from every second row and column: 1/4 of the cost
    sub = (slice(None, None, HIST_STRIDE),) * 2
    counts = histogram(flatten(gray[sub], bg[sub]), None if valid is None else valid[sub])
    if seg.method == "rgb":
        if image.channels != 3:
            raise ImageError(f"{image.path}: rgb threshold needs an RGB image, this one is grayscale")
        # white balance: each channel flattened to the photo's mean brightness, then SimplePCI's rule
        limits = np.asarray(seg.rgb, np.float32) / 255.0
        scaled = bg * np.float32(1.0 / brightness)
        pore = np.ones(image.shape, bool)
        for k in range(3):
            if limits[k] < 1.0:
                pore &= image.pixels[..., k] <= limits[k] * scaled
        t = float(limits.min())
    else:
        if seg.method == "fixed":
            t = float(seg.value)
        elif threshold is not None:
            t = float(threshold)
        else:
            t = threshold_from_histogram(counts, seg.method)
        pore = gray <= np.float32(t) * bg  # gray / bg <= t without dividing the whole photo
    if valid is not None:
        pore &= valid
    labels, n_pores = ndimage.label(pore)  # 4-connected
    if seg.min_pore_area > 1 and n_pores:
        area = np.bincount(labels.ravel())
        keep = area >= seg.min_pore_area
        keep[0] = False
        pore = keep[labels]  # specks below min_pore_area become solid
        n_pores = int(keep.sum())
    n_pore = int(np.count_nonzero(pore))
    centres = (np.arange(HIST_BINS) + 0.5) * (HIST_MAX / HIST_BINS)
    k_t = int(np.clip(t * HIST_BINS / HIST_MAX, 0, HIST_BINS))
    n_lo, n_hi = counts[:k_t].sum(), counts[k_t:].sum()
    pore_mean = float(counts[:k_t] @ centres[:k_t]) / n_lo if n_lo else np.nan
    solid_mean = float(counts[k_t:] @ centres[k_t:]) / n_hi if n_hi else np.nan
    # slope: sampled pixels per unit intensity around the threshold
    lo = int(np.clip((t - SLOPE_WINDOW) * HIST_BINS / HIST_MAX, 0, HIST_BINS))
    hi = int(np.clip((t + SLOPE_WINDOW) * HIST_BINS / HIST_MAX, 0, HIST_BINS))
    n_sub = max(int(counts.sum()), 1)
    slope = float(counts[lo:hi].sum()) / (n_sub * (hi - lo) * HIST_MAX / HIST_BINS) if hi > lo else np.nan
    if seg.method == "rgb":
        slope = np.nan  # the gray histogram says nothing about a per-channel rule
    raw_max = as_taken.pixels if as_taken.pixels.ndim == 2 else as_taken.pixels.max(axis=2)
    solid = (n_valid - n_pore) / n_valid
    if solid < MIN_SOLID_FRACTION:
        other = "bright" if seg.pores == "dark" else "dark"
        raise ImageError(f"{image.path}: solid fraction {solid:.3f} (threshold {t:.3g}): most of the photo reads as "
                         f"pore, and a compact's section is mostly solid (above {MIN_SOLID_FRACTION:g}).  If the pores "
                         f"are {other} on this photo (inverted contrast, dark field), set the measurement's pores: "
                         f"{other} (capfit measure --pores {other}); otherwise check that this is the photo meant")
    return {
        "solid_fraction": solid,
        "threshold": t,
        "contrast": (solid_mean - pore_mean) / solid_mean,
        "saturated_fraction": float(np.count_nonzero(raw_max >= 1.0)) / raw_max.size,
        "pore_count": n_pores,
        "illumination_range": float((bg.max() - bg.min()) / bg.mean()),
        "brightness": brightness,
        "valid_fraction": n_valid / gray_size,
        "slope": slope,
        "histogram": counts,
    }
