"""The measurement stage: manifest + plan -> the measured map as an xarray Dataset.

Steps: validate the manifest against the plan (.manifest), analyse the photos
(.imaging_batch), warn on photos whose contrast or threshold departs from the
set's median by more than a margin, match positions across specimens, flag
outliers, average, exclude edge photos, fit the polynomial map
(.densitymap_poly), compare with the specimens' bulk densities.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import xarray as xr

from . import densitymap as dm
from .densitymap import photo_positions
from . import densitymap_poly as poly
from .imaging import Segmentation
from .imaging_batch import analyse_set
from .manifest import Plan, read_manifest

QUALITY = {  # figure -> (units, description)
    "threshold": ("1", "segmentation threshold, fraction of the solid brightness (flattened image)"),
    "contrast": ("1", "(solid - pore) / solid mean brightness, flattened image"),
    "saturated_fraction": ("1", "fraction of pixels at full scale in any channel"),
    "pore_count": ("1", "number of pores (4-connected) after speck removal"),
    "illumination_range": ("1", "(max - min) / mean of the fitted illumination background"),
    "brightness": ("1", "mean brightness of the solid phase, fraction of full scale"),
    "valid_fraction": ("1", "fraction of pixels not masked as non-powder"),
    "slope": ("1", "|d solid fraction / d threshold| at the threshold (flattened units)"),
}


@dataclass(frozen=True)
class Settings:
    segmentation: Segmentation = field(default_factory=Segmentation)
    threshold_scope: str = "image"
    order: int = 4
    compare_orders: tuple[int, ...] = (2, 3, 4, 5)
    contrast_margin: float = 0.15   # relative departure from the set's median contrast
    threshold_margin: float = 0.10  # relative departure from the set's median threshold
    outlier_k: float = 3.5
    drop_outliers: bool = False
    workers: int = 1


def _departs(values: np.ndarray, margin: float) -> np.ndarray:
    med = np.nanmedian(values)
    return np.abs(values - med) > margin * abs(med)


#: relative departure of a photo's pixel (mm per pixel along x against y, or against the set's median)
#: that the measurement warns of: one camera and magnification give every photo the same square pixels
PIXEL_MARGIN = 0.05


def footprint_warnings(table, shape, manifest_path) -> list[str]:
    """Warnings on the manifest's photo sizes against the images' common pixel shape (h, w): pixels
    that are not square (width and height swapped?) and photos whose pixel size is not the set's
    (a width or height mistyped).  Each names the manifest's lines (the first few)."""
    h, w = shape[:2]
    px, py = table["width"].to_numpy(float) / w, table["height"].to_numpy(float) / h
    lines = table["line"].to_numpy()
    out = []

    def say(bad, what):
        if bad.any():
            first = ", ".join(str(int(v)) for v in lines[bad][:5]) + (", ..." if bad.sum() > 5 else "")
            out.append(f"{manifest_path}: {int(bad.sum())} photo(s) (line {first}): {what}")

    size = np.abs(px / np.median(px) - 1.0) > PIXEL_MARGIN
    size |= np.abs(py / np.median(py) - 1.0) > PIXEL_MARGIN
    # a row off the set's size is said so once; the set's own pixels (or the rest's) may not be square
    square = ~size & (np.abs(px / py - 1.0) > PIXEL_MARGIN)
    say(square, f"pixels of {np.median(px) * 1e3:.4g} x {np.median(py) * 1e3:.4g} um (width / {w} px, height / "
                f"{h} px) are not square: width and height swapped, or the images' pixel counts not the photos'?")
    say(size, f"width or height departs from the set's {np.median(table['width']):g} x "
              f"{np.median(table['height']):g} mm by more than {PIXEL_MARGIN:.0%} for the same {w} x {h} px images")
    return out


def measure(manifest_path: str | Path, plan: Plan, settings: Settings = Settings()) -> tuple[xr.Dataset, list[str]]:
    """The measured map and the list of warnings (strings naming the photo)."""
    table = read_manifest(manifest_path, plan)
    figures = analyse_set(table["image"].tolist(), table["mask"].tolist(), settings.segmentation,
                          settings.threshold_scope, settings.workers)
    shape = figures[0]["shape"]
    for k in figures[0]:
        if k != "shape":
            table[k] = [f[k] for f in figures]
    warnings = footprint_warnings(table, shape, manifest_path)
    table["quality_warning"] = False
    for key, margin in (("contrast", settings.contrast_margin), ("threshold", settings.threshold_margin)):
        bad = _departs(table[key].to_numpy(float), margin)
        table.loc[bad, "quality_warning"] = True
        med = float(np.nanmedian(table[key]))
        for _, row in table[bad].iterrows():
            warnings.append(f"{manifest_path}: line {row['line']} ({Path(row['image']).name}): {key} "
                            f"{row[key]:.4f} departs from the set's median {med:.4f} by more than {margin:.0%}")
    rho_t = plan.theoretical_density
    table["density"] = table["solid_fraction"] * rho_t
    specimens = sorted(table["specimen"].unique())
    where = photo_positions(table, plan)
    pos, r, z, ref, excluded = (where[k] for k in ("pos", "r", "z", "ref", "excluded"))
    m = len(r)

    def tab(col):
        return dm.by_specimen(table[col].to_numpy(float), table["specimen"], pos, specimens, m)

    rho_s = tab("density")
    outlier = dm.flag_outliers(rho_s, settings.outlier_k)
    used = np.where(outlier, np.nan, rho_s) if settings.drop_outliers else rho_s
    n_spec = np.isfinite(used).sum(axis=0)
    mean = np.where(n_spec > 0, np.nansum(used, axis=0) / np.maximum(n_spec, 1), np.nan)
    keep = ~excluded & np.isfinite(mean)
    fit = poly.fit(r[keep], z[keep], mean[keep], settings.order, plan.tolerance)
    fitted = fit(r, z)
    resid = mean - fitted
    spread = dm.MAD_TO_SD * np.median(np.abs(resid[keep] - np.median(resid[keep])))
    outlier_fit = keep & (np.abs(resid) > settings.outlier_k * max(spread, 1e-12 * rho_t))
    comparison = poly.compare_orders(r[keep], z[keep], mean[keep], settings.compare_orders, plan.tolerance)
    row, col = dm.grid_indices(r, z, plan.tolerance)
    dr = tab("dr")
    dz = tab("dz")

    units = {"units": "mm"}
    coords = {
        "r": ("photo", r, {**units, "long_name": "radial position of photo centre, section frame"}),
        "z": ("photo", z, {**units, "long_name": "axial position of photo centre, section frame"}),
        "x": ("photo", ref["x"].to_numpy(float), {**units, "long_name": "photo centre x, photo frame of the first specimen"}),
        "y": ("photo", ref["y"].to_numpy(float), {**units, "long_name": "photo centre y, photo frame of the first specimen"}),
        "row": ("photo", row, {"long_name": "grid row in the section frame, 0 = top (largest z)"}),
        "col": ("photo", col, {"long_name": "grid column in the section frame, 0 = smallest r"}),
        "width": ("photo", ref["width"].to_numpy(float), {**units, "long_name": "photo width (along x)"}),
        "height": ("photo", ref["height"].to_numpy(float), {**units, "long_name": "photo height (along y)"}),
        # the first specimen's, as width and height: the footprint the FE results are averaged over
        "dr": ("photo", ref["dr"].to_numpy(float), {**units, "long_name": "photo extent along r (first specimen)"}),
        "dz": ("photo", ref["dz"].to_numpy(float), {**units, "long_name": "photo extent along z (first specimen)"}),
        "specimen": ("specimen", np.array(specimens, dtype=object)),
        "term": ("term", np.array(poly.term_labels(fit.order), dtype=object)),
        "order": ("order", np.array([c["order"] for c in comparison])),
    }
    gcc = {"units": "g/cm3"}
    data = {
        "density": ("photo", mean, {**gcc, "long_name": "local density, mean over specimens"}),
        "density_by_specimen": (("specimen", "photo"), rho_s, {**gcc, "long_name": "local density per specimen"}),
        "relative_density": ("photo", mean / rho_t, {"units": "1", "long_name": "solid fraction, mean over specimens"}),
        "n_specimens": ("photo", n_spec, {"long_name": "specimens averaged at the position"}),
        "density_fit": ("photo", fitted, {**gcc, "long_name": f"order-{fit.order} polynomial map at the photo centres"}),
        "residual": ("photo", resid, {**gcc, "long_name": "density - density_fit"}),
        "excluded": ("photo", excluded, {"long_name": "edge photo, excluded from the fit"}),
        "outlier": (("specimen", "photo"), outlier, {"long_name": "specimen value departs from the others "
                                                     f"by > {settings.outlier_k} robust SD"}),
        "outlier_fit": ("photo", outlier_fit, {"long_name": f"residual > {settings.outlier_k} robust SD of residuals"}),
        "image": (("specimen", "photo"), _strings(table, pos, specimens, m, "image", manifest_path)),
        "quality_warning": (("specimen", "photo"), tab("quality_warning") == 1.0,
                            {"long_name": "contrast or threshold departs from the set's median"}),
        "fit_coefficient": ("term", fit.coefficients, {**gcc, "long_name": "coefficient of X^i Z^j"}),
        "fit_exponent_r": ("term", poly.exponents(fit.order)[:, 0], {"long_name": "power i of X"}),
        "fit_exponent_z": ("term", poly.exponents(fit.order)[:, 1], {"long_name": "power j of Z"}),
        "cv_rmse": ("order", np.array([c["cv_rmse"] for c in comparison]),
                    {**gcc, "long_name": "leave-one-out cross-validated RMSE per order"}),
        "order_r2": ("order", np.array([c["r2"] for c in comparison]), {"units": "1"}),
        "order_rmse": ("order", np.array([c["rmse"] for c in comparison]), gcc),
    }
    for key, (unit, text) in QUALITY.items():
        data[key] = (("specimen", "photo"), tab(key), {"units": unit, "long_name": text})
    bulk = _bulk(plan, specimens, rho_s, tab("slope"), r, dr, dz, excluded)
    for key, (values, attrs) in bulk.items():
        data[key] = ("specimen", values, attrs)
    attrs = {
        "title": "measured density map from micrographs",
        "theoretical_density": rho_t, "theoretical_density_units": "g/cm3",
        "manifest": Path(manifest_path).name, "plan": Path(plan.source).name,
        "threshold_method": settings.segmentation.method, "threshold_scope": settings.threshold_scope,
        "min_pore_area_px": settings.segmentation.min_pore_area,
        "tolerance_mm": plan.tolerance,
        "fit_order": fit.order, "fit_r2": fit.r2, "fit_rmse": fit.rmse, "fit_rmse_units": "g/cm3",
        "fit_n_points": fit.n_points,
        "fit_centre_r": fit.centre[0], "fit_centre_z": fit.centre[1],
        "fit_scale_r": fit.scale[0], "fit_scale_z": fit.scale[1],
        "fit_variables": "X = (r - fit_centre_r) / fit_scale_r, Z = (z - fit_centre_z) / fit_scale_z (mm)",
        "outliers_dropped": int(settings.drop_outliers),
        # the photo-quality warnings, one per line: the calibration record repeats them
        "warnings": "\n".join(warnings),
    }
    ds = xr.Dataset({k: xr.Variable(v[0], v[1], v[2] if len(v) > 2 else {}) for k, v in data.items()},
                    coords={k: xr.Variable(v[0], v[1], v[2] if len(v) > 2 else {}) for k, v in coords.items()},
                    attrs=attrs)
    return ds, warnings


def _strings(table, pos, specimens, m, col, manifest_path) -> np.ndarray:
    out = np.full((len(specimens), m), "", dtype=object)
    index = {s: k for k, s in enumerate(specimens)}
    base = Path(manifest_path).resolve().parent
    for value, s, p in zip(table[col], table["specimen"], pos):
        out[index[s], p] = str(Path(value).relative_to(base)) if Path(value).is_relative_to(base) else value
    return out


def _bulk(plan: Plan, specimens, rho_s, slope, r, dr, dz, excluded) -> dict:
    """Per specimen: bulk (Archimedes) density, the weighted mean of its map, and the implied threshold bias.

    Weights are photo areas (times r when the plan is axisymmetric, so the mean
    is by volume).  The bias is the threshold shift (flattened units)
    that would move the mean solid fraction onto the bulk value, using each
    photo's measured d(solid fraction)/d(threshold); positive = threshold too high.
    """
    n = len(specimens)
    bulk = np.full(n, np.nan)
    mean = np.full(n, np.nan)
    bias = np.full(n, np.nan)
    for k, s in enumerate(specimens):
        reg = plan.registration(s) if plan.specimens is not None else None
        if reg is None or reg.bulk_density is None:
            continue
        ok = np.isfinite(rho_s[k]) & ~excluded
        w = dr[k] * dz[k] * (r if plan.axisymmetric else 1.0)
        w = np.where(ok, w, 0.0)
        bulk[k] = reg.bulk_density
        mean[k] = float(np.nansum(w * rho_s[k]) / w.sum())
        # solid fraction falls as the threshold rises (d f / d t = -slope): the threshold that
        # matches the bulk value is t + (f_map - f_bulk) / slope, so t is off by the negative of that
        sl = float(np.nansum(w * slope[k]) / w.sum())
        bias[k] = (bulk[k] - mean[k]) / plan.theoretical_density / sl if sl > 0 else np.nan
    gcc = {"units": "g/cm3"}
    return {
        "bulk_density": (bulk, {**gcc, "long_name": "specimen's bulk (Archimedes) density, from the plan"}),
        "map_mean_density": (mean, {**gcc, "long_name": "weighted mean of the specimen's map (non-excluded photos)"}),
        "implied_threshold_bias": (bias, {"units": "1", "long_name": "threshold used minus the threshold that "
                                          "would match the bulk density, flattened units; positive = "
                                          "threshold too high (map reads low)"}),
    }
