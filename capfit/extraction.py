"""A comparison's two halves: extraction (FE result at a measurement plan) and correlation
(the extracted map against the measured one).

A *measurement plan* says where the photos are and how the FE field is read there, not what
the photos show: the footprints of the photos compared (r, z, width, height in mm, final
configuration, :func:`capfit.compare.photo_footprints`) and the comparison settings
(``variable``, ``n_sub``, ``at``, ``section``).  It is a small JSON mapping::

    {"photo": [3, 4, ...], "r": [...], "z": [...], "width": [...], "height": [...],
     "variable": "density", "n_sub": 10, "at": "final", "section": null}

The plan comes from the manifest's positions and the registration (:func:`plan_from_manifest`,
no image read) or from a measured map (:func:`plan_of_map`), and :func:`plan_key` names it by
its content.  So new micrographs taken at the same positions keep the plan, and with it every
extraction already made: only the correlation and what follows run again.

* :func:`extract` (result, plan) -> an extraction Dataset: the simulated map at the plan's photos
  (``sim``, g/cm3), the FE run's status, message, wall time and increments, and the punch-force
  histories a press record is compared with (``time``, ``punch_force``, ``punch_displacement``
  on (increment, punch), as in the FE result).  A failed FE run gives an extraction with its status and no map.
* :func:`correlate` (extraction, measured map) -> the comparison the optimisers read: the keys of
  :func:`capfit.compare.compare`, ``fe``, and ``press`` (with a press record).
"""
from __future__ import annotations

import hashlib
import json

import numpy as np
import xarray as xr

from .compare import area_average, at_step, map_measures, measures, on_section, photo_footprints

#: the comparison settings a plan carries, with their defaults (capfit.compare.compare)
SETTINGS = {"variable": "density", "n_sub": 10, "at": "final", "section": None}
FOOTPRINT = ("r", "z", "width", "height")
#: what an extraction keeps of the FE result for the press record (capfit.press)
PRESS_VARIABLES = ("time", "punch_force", "punch_displacement")
#: the extraction's content version: part of every plan key, so that extractions made by a version
#: that stored other variables are never read as this one's (raise it when extract's output changes)
EXTRACTION_FORMAT = 1
#: relative agreement of a map's footprints with its plan's (both come from the same positions)
SAME_PLACE = 1e-9


class PlanMismatch(ValueError):
    """A measured map whose photos are not the plan's the FE results were extracted at."""


def make_plan(photo, r, z, width, height, **settings) -> dict:
    """A measurement plan (JSON-plain) of footprints (n,) and the comparison settings."""
    unknown = sorted(set(settings) - set(SETTINGS))
    if unknown:
        raise ValueError(f"unknown comparison setting(s) {', '.join(unknown)}; allowed: {', '.join(SETTINGS)}")
    plan = {"photo": [int(i) for i in photo]}
    for name, values in zip(FOOTPRINT, (r, z, width, height)):
        plan[name] = [float(v) for v in np.asarray(values, float)]
    plan.update({k: settings.get(k, d) for k, d in SETTINGS.items()})
    plan["n_sub"] = int(plan["n_sub"])
    return plan


def plan_of_map(map_ds: xr.Dataset, **settings) -> dict:
    """The plan of a measured map's photos used (not excluded)."""
    fp = photo_footprints(map_ds)
    return make_plan(fp["index"], *(fp[k] for k in FOOTPRINT), **settings)


def plan_from_manifest(manifest, case_file, exclude=None, exclude_given_as="the config's measurement.exclude",
                       part=None, order=None, **settings) -> dict:
    """The plan of a manifest's photos registered by a case file's ``measurement:`` (no image read):
    the footprints ``python -m capfit measure`` gives the map of those photos; ``exclude``: the
    edge exclusion where the case file gives none (:func:`.measure.manifest.with_exclusion`);
    ``part``: the FE case (solver.fe.case.Case) whose section the photos must lie on
    (:func:`outside_section`; a ManifestError naming the photo's line, before any FE run) and whose
    card's theoretical density the plan's must be (to 0.1 %); ``order``: the map's polynomial order,
    which the photos used must determine (else a ManifestError before the measurement)."""
    from .measure.densitymap import photo_positions
    from .measure.manifest import ManifestError, read_manifest, read_plan, with_exclusion

    registration = with_exclusion(read_plan(case_file), exclude, exclude_given_as)
    material = getattr(part, "material", None)
    if material is not None:
        rho_photos, rho_card = registration.theoretical_density, material.theoretical_density
        if abs(rho_photos - rho_card) > 1e-3 * rho_card:
            raise ManifestError(
                f"{case_file}: measurement.theoretical_density {rho_photos:g} g/cm3 differs from the material "
                f"card's theoretical_density {rho_card:g} g/cm3 ({part.source}): the photos' solid fractions would "
                "become densities on another scale than the FE's; give both the powder's pore-free density")
    where = photo_positions(read_manifest(manifest, registration, check_images=False), registration)
    used = np.flatnonzero(~where["excluded"])
    ref = where["ref"]
    # the footprints along r and z (a specimen registered with swap: true has its width along z)
    plan = make_plan(used, where["r"][used], where["z"][used], ref["dr"].to_numpy(float)[used],
                     ref["dz"].to_numpy(float)[used], **settings)
    if part is not None:
        for i, section in outside_section(plan, part):
            row = ref.iloc[plan["photo"][i]]
            raise ManifestError(
                f"{manifest}: line {int(row['line'])}: photo at r={plan['r'][i]:.4g}, z={plan['z'][i]:.4g} mm "
                f"({plan['width'][i]:g} x {plan['height'][i]:g} mm): half of it or more lies outside the part's "
                f"section in {part.source} ({section}); check the photo's x, y and the specimen's origin and axes in "
                f"{case_file}, or exclude it")
    if order is not None:
        from .measure.densitymap_poly import OrderError, check_order

        try:
            check_order(plan["r"], plan["z"], int(order), registration.tolerance)
        except OrderError as exc:
            raise ManifestError(f"{manifest}: the photos used (edge photos excluded) cannot hold the map: {exc}; "
                                "photograph more positions, exclude fewer or lower the measurement's order") from None
    return plan


def outside_section(plan: dict, part) -> list[tuple[int, str]]:
    """[(index into the plan's photos, the section in words)] of the footprints of which half of the
    sub-cell samples or more lie outside an axisymmetric part's section at the end of pressing (the
    union of its columns' rectangles r0..r1 x final_lo..final_hi): the rule the extraction applies to
    each FE mesh (:func:`.compare.area_average`), checked before any run.  The ejected part is
    compared in the same frame (:func:`.compare.at_step`), within its spring-back.  A prismatic part
    (a plane through it, ``measurement.section``): [] (its FE results are checked at extraction)."""
    from solver.fe.case import Case

    from .compare import sample_points

    if not isinstance(part, Case):
        return []
    columns = part.columns
    pts = sample_points(plan["r"], plan["z"], plan["width"], plan["height"], plan["n_sub"])
    inside = np.zeros(pts.shape[:2], dtype=bool)
    tol = 1e-9 * max(max(c.r1 for c in columns), max(c.final_hi for c in columns), 1.0)
    for c in columns:
        inside |= ((pts[..., 0] >= c.r0 - tol) & (pts[..., 0] <= c.r1 + tol)
                   & (pts[..., 1] >= c.final_lo - tol) & (pts[..., 1] <= c.final_hi + tol))
    words = "; ".join(f"r {c.r0:g}..{c.r1:g}, z {c.final_lo:g}..{c.final_hi:g} mm" for c in columns)
    return [(int(i), words) for i in np.flatnonzero(inside.sum(axis=1) < 0.5 * pts.shape[1])]


def plan_key(plan: dict) -> str:
    """12 hex digits of the plan's content (footprints by their exact values, and settings) and of
    :data:`EXTRACTION_FORMAT`."""
    text = json.dumps({"format": EXTRACTION_FORMAT, **{k: plan[k] for k in ("photo", *FOOTPRINT, *SETTINGS)}},
                      sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def read_plan_file(path) -> dict:
    """A plan written as JSON (:func:`capfit.workflow_io.write_json`), checked for its keys."""
    with open(path) as fh:
        plan = json.load(fh)
    missing = [k for k in ("photo", *FOOTPRINT, *SETTINGS) if k not in plan]
    if missing:
        raise ValueError(f"{path}: not a measurement plan (lacks {', '.join(missing)})")
    return plan


def extract(result: xr.Dataset, plan: dict) -> xr.Dataset:
    """The FE result at the plan's photos (see the module docstring)."""
    attrs = {"status": str(result.attrs.get("status", "converged")),
             "message": str(result.attrs.get("message", "")),
             "wall_time_s": float(result.attrs.get("wall_time_s", np.nan)),
             "n_increments": int(result.attrs.get("n_increments", 0)),
             "plan_key": plan_key(plan)}
    data = {}
    if attrs["status"] == "converged":
        field = on_section(at_step(result, plan["at"]), plan["section"])
        if plan["variable"] not in field:
            raise ValueError(f"the {plan['at']} configuration holds no {plan['variable']!r} (compare density there)")
        sim = area_average(field, *(plan[k] for k in FOOTPRINT), plan["variable"], plan["n_sub"])
        data["sim"] = xr.Variable("photo", sim, {"units": "g/cm3", "long_name": f"simulated {plan['variable']}, "
                                                 f"area average over the photo's footprint"})
        for name in PRESS_VARIABLES:
            if name in result:
                data[name] = result[name].variable
    coords = {"photo": np.asarray(plan["photo"], np.int64)}
    coords.update({k: ("photo", np.asarray(plan[k], float), {"units": "mm"}) for k in FOOTPRINT})
    if "punch_force" in data and "punch" in result.coords:
        coords["punch"] = result["punch"].variable
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _check_same_photos(extraction: xr.Dataset, fp: dict) -> None:
    """The map's photos used must be the extraction plan's, in order, at the same place."""
    photo = np.asarray(extraction["photo"])
    if not np.array_equal(photo, fp["index"]):
        raise PlanMismatch(f"the measured map uses photos {fp['index'].tolist()[:6]}..., the FE results were "
                           f"extracted at photos {photo.tolist()[:6]}... (the plan "
                           f"{extraction.attrs.get('plan_key', '?')}): the map's manifest is not the plan's")
    for name in FOOTPRINT:
        a, b = np.asarray(extraction[name], float), fp[name]
        if not np.allclose(a, b, rtol=SAME_PLACE, atol=SAME_PLACE):
            i = int(np.argmax(np.abs(a - b)))
            raise PlanMismatch(f"photo {int(photo[i])}: {name} is {b[i]:g} mm in the measured map and "
                               f"{a[i]:g} mm in the extraction plan {extraction.attrs.get('plan_key', '?')}")


def correlate(extraction: xr.Dataset, map_ds: xr.Dataset, *, press_record=None, fit: bool = False,
              order: int = 2) -> dict:
    """The extraction against the measured map (JSON-ready): what
    :func:`capfit.compare.compare_result_file` gives for the FE result itself."""
    ex = extraction.attrs
    # no wall time: the comparison (and verification.yaml, made from it) are the same files when a
    # run is made again (the run's own wall time stays in its result.nc)
    fe = {"status": ex["status"], "message": ex["message"], "n_increments": int(ex["n_increments"])}
    if ex["status"] != "converged":
        return {"status": "failed", "reason": f"FE run failed: {ex['message']}", "fe": fe}
    fp = photo_footprints(map_ds)
    _check_same_photos(extraction, fp)
    out = map_measures(np.asarray(extraction["sim"], float), map_ds, fp)
    if press_record is not None:
        from .press import read_press_record, simulate_press

        # the punch forces at the press record's displacements (checked against the case at start)
        out["press"] = simulate_press(extraction, read_press_record(press_record), press_record).tolist()
    elif fit:
        from .measure.densitymap_poly import fit as poly_fit

        # the seed's choice: both maps replaced by their polynomial fits before comparing
        idx = np.asarray(out["photo"])
        r, z = np.asarray(map_ds["r"])[idx], np.asarray(map_ds["z"])[idx]
        sim_fit = poly_fit(r, z, out["sim"], order=order)(r, z)
        out.update(measures(sim_fit, np.asarray(map_ds["density_fit"], float)[idx]))
        out["fitted"] = True
    out["fe"] = fe
    return out


def write_extraction(extraction: xr.Dataset, path) -> None:
    """Write an extraction as netCDF, atomically (a half-written file is never left under path)."""
    from solver.atomic_io import atomic_output

    with atomic_output(path) as tmp:
        extraction.to_netcdf(tmp, engine="netcdf4")


def read_extraction(path) -> xr.Dataset:
    """An extraction read into memory (the file is closed again)."""
    with xr.open_dataset(path, engine="netcdf4") as ds:
        return ds.load()


def extraction_file(result_path, plan: dict, path) -> xr.Dataset:
    """The FE result at ``result_path`` extracted at ``plan``: read from ``path`` when that file holds
    this plan's extraction, else extracted (:func:`extract`) and written there.  A result file that
    cannot be read raises :class:`capfit.compare.DamagedResult` (and is moved aside)."""
    from pathlib import Path

    from .compare import read_result_file

    if Path(path).is_file():
        try:
            done = read_extraction(path)
            if done.attrs.get("plan_key") == plan_key(plan):
                return done
        except (OSError, RuntimeError, ValueError):
            pass                      # unreadable: extracted again below
    out = extract(read_result_file(result_path), plan)
    write_extraction(out, path)
    return out
