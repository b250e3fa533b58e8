"""Comparing a simulated density field with a measured density map.

The simulated map is the *area average* of the FE density over each photo's
rectangular footprint on the section (a photo sees a plane, so no 2 pi r
weight): ``width`` along r, ``height`` along z, centred on the photo's (r, z),
all in mm, final configuration.  Each rectangle is sampled at the midpoints of
an ``n_sub`` x ``n_sub`` grid of equal sub-cells and the samples averaged:

* ``method='mesh'`` (default when the result carries ``node_r``, ``node_z``,
  ``connectivity``): each sample takes the value of the quad element containing
  it (quads split into two triangles, located through a grid of buckets), i.e.
  the field is piecewise constant per element as the FE gives it.
  Exact when element edges run along sub-cell edges; otherwise the error is at
  most the density jump across an edge times the area fraction of the sub-cells
  it cuts (O(1/n_sub) of the photo for one edge).
* ``method='interpolate'``: linear interpolation between element centroids
  (scipy ``LinearNDInterpolator``, nearest centroid outside their hull); the
  midpoint rule makes this exact for a linear field inside the hull.

Samples outside the section are dropped (mesh method: outside every element;
interpolate method: outside the centroids' bounding box grown by half a mean
element size, a coarser test); a photo with more than half its samples
outside is an error naming the photo.

Measures (simulated - measured, over the photos used): Pearson r, SSR, RMSE
(g/cm3), bias (mean difference), against the specimen mean and per specimen.
r is undefined when either map is flat: it is then ``None`` with an
``r_undefined`` message, never NaN.
"""
from __future__ import annotations

import numpy as np
import xarray as xr

#: relative spread below which a map counts as flat (r undefined)
FLAT_REL = 1e-12


def photo_footprints(map_ds: xr.Dataset) -> dict:
    """Footprints of the photos used (not ``excluded``): index, r, z, width, height, each (n,), width
    and height along r and z: the map's section-frame extents dr, dz where it has them (a specimen
    registered with ``swap: true`` has x along z), else its width and height."""
    for name in ("r", "z", "width", "height", "density"):
        if name not in map_ds.variables:
            raise ValueError(f"measured map lacks {name!r} (needs r, z, width, height, density on 'photo')")
    excl = np.asarray(map_ds["excluded"], dtype=bool) if "excluded" in map_ds else np.zeros(map_ds.sizes["photo"], bool)
    idx = np.flatnonzero(~excl)
    out = {"index": idx}
    section = {"width": "dr", "height": "dz"} if {"dr", "dz"} <= set(map_ds.variables) else {}
    for name in ("r", "z", "width", "height"):
        out[name] = np.asarray(map_ds[section.get(name, name)], dtype=float)[idx]
    bad = np.flatnonzero((out["width"] <= 0) | (out["height"] <= 0) | ~np.isfinite(out["width"] * out["height"]))
    if bad.size:
        i = idx[bad[0]]
        raise ValueError(f"measured map photo {i}: width and height must be > 0 mm, got "
                         f"{float(map_ds['width'][i])}, {float(map_ds['height'][i])}")
    return out


def measurement_matrix(map_ds: xr.Dataset) -> np.ndarray:
    """The measured map's (specimen, photo) densities at the photos used (not ``excluded``),
    NaN where a specimen lacks a photo: what the optimisers fit."""
    if "density_by_specimen" not in map_ds.variables:
        raise ValueError("measured map lacks 'density_by_specimen' (the per-specimen densities, "
                         "('specimen', 'photo'), that python -m capfit measure writes)")
    return np.asarray(map_ds["density_by_specimen"], dtype=float)[:, photo_footprints(map_ds)["index"]]


def sample_points(r, z, width, height, n_sub: int) -> np.ndarray:
    """Sub-cell midpoints of each rectangle: shape (n_photo, n_sub**2, 2), columns (r, z) mm."""
    u = (np.arange(n_sub) + 0.5) / n_sub - 0.5
    du, dv = np.meshgrid(u, u, indexing="ij")
    pr = np.asarray(r)[:, None] + np.asarray(width)[:, None] * du.ravel()[None]
    pz = np.asarray(z)[:, None] + np.asarray(height)[:, None] * dv.ravel()[None]
    return np.stack([pr, pz], axis=-1)


def _within(counts: np.ndarray) -> np.ndarray:
    """0, 1, ..., c - 1 for each count c in turn, concatenated (the position inside each group)."""
    return np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)


def _locate_in_quads(result: xr.Dataset, pts: np.ndarray) -> np.ndarray:
    """Element index containing each point (m, 2), -1 outside the mesh.

    Each quad is split into two triangles; a uniform grid of buckets over the mesh lists the
    triangles whose bounding box meets each bucket, and a point is tested (edge functions, edges
    included) against its bucket's triangles only; on an edge shared by two elements the lower
    triangle index wins.  numpy only: matplotlib's triangle finder costs every optimiser step
    about half a second of imports."""
    nr, nz = np.asarray(result["node_r"], float), np.asarray(result["node_z"], float)
    conn = np.asarray(result["connectivity"], dtype=np.int64)
    tri = np.concatenate([conn[:, [0, 1, 2]], conn[:, [0, 2, 3]]])
    owner = np.concatenate([np.arange(len(conn))] * 2)
    area = 0.5 * ((nr[tri[:, 1]] - nr[tri[:, 0]]) * (nz[tri[:, 2]] - nz[tri[:, 0]])
                  - (nr[tri[:, 2]] - nr[tri[:, 0]]) * (nz[tri[:, 1]] - nz[tri[:, 0]]))
    keep = np.abs(area) > 1e-14 * np.ptp(nr) * np.ptp(nz)        # degenerate (collapsed) triangles
    tri, owner, area = tri[keep], owner[keep], area[keep]
    tri[area < 0] = tri[area < 0][:, [0, 2, 1]]                    # anticlockwise
    vr, vz = nr[tri], nz[tri]                                      # (T, 3) vertex coordinates
    # buckets about the size of a triangle's bounding box
    lo = np.array([vr.min(), vz.min()])
    size = max(float(np.sqrt(np.mean((vr.max(1) - vr.min(1)) * (vz.max(1) - vz.min(1))))), 1e-12)
    n_cell = np.maximum(np.ceil((np.array([vr.max(), vz.max()]) - lo) / size).astype(np.int64), 1)

    def cell(x, axis):
        return np.clip(((x - lo[axis]) / size).astype(np.int64), 0, n_cell[axis] - 1)

    i0, i1, j0, j1 = cell(vr.min(1), 0), cell(vr.max(1), 0), cell(vz.min(1), 1), cell(vz.max(1), 1)
    ni, nj = i1 - i0 + 1, j1 - j0 + 1
    t_of = np.repeat(np.arange(len(tri)), ni * nj)
    k = _within(ni * nj)                                           # position in the triangle's box
    bucket = (i0[t_of] + k // nj[t_of]) * n_cell[1] + j0[t_of] + k % nj[t_of]
    order = np.lexsort((t_of, bucket))
    bucket, t_of = bucket[order], t_of[order]
    # each point against the triangles of its bucket
    pr, pz = pts[:, 0], pts[:, 1]
    inside_box = (pr >= lo[0]) & (pr <= vr.max()) & (pz >= lo[1]) & (pz <= vz.max())
    pb = cell(pr, 0) * n_cell[1] + cell(pz, 1)
    start, stop = np.searchsorted(bucket, pb, "left"), np.searchsorted(bucket, pb, "right")
    count = np.where(inside_box, stop - start, 0)
    p_of = np.repeat(np.arange(len(pts)), count)
    cand = t_of[np.repeat(start, count) + _within(count)]
    qr, qz = pr[p_of], pz[p_of]
    ar, az = vr[cand], vz[cand]
    tol = -1e-12 * size * size
    inside = np.ones(p_of.size, bool)
    for a, b in ((0, 1), (1, 2), (2, 0)):
        inside &= (ar[:, b] - ar[:, a]) * (qz - az[:, a]) - (az[:, b] - az[:, a]) * (qr - ar[:, a]) >= tol
    out = np.full(len(pts), -1, dtype=np.int64)
    hit_p, hit_t = p_of[inside], cand[inside]       # by point, then by triangle index
    first = np.unique(hit_p, return_index=True)[1]
    out[hit_p[first]] = owner[hit_t[first]]
    return out


def area_average(result: xr.Dataset, r, z, width, height, variable: str = "density",
                 n_sub: int = 10, method: str | None = None) -> np.ndarray:
    """Area average of element field ``variable`` over rectangles centred (r, z), shape (n,)."""
    if variable not in result:
        raise ValueError(f"FE result lacks variable {variable!r}")
    values = np.asarray(result[variable], dtype=float)
    has_mesh = all(v in result.variables for v in ("node_r", "node_z", "connectivity"))
    method = method or ("mesh" if has_mesh else "interpolate")
    pts = sample_points(r, z, width, height, n_sub)
    n, m, _ = pts.shape
    flat = pts.reshape(-1, 2)
    if method == "mesh":
        if not has_mesh:
            raise ValueError("method 'mesh' needs node_r, node_z and connectivity in the FE result")
        e = _locate_in_quads(result, flat).reshape(n, m)
        inside = e >= 0
        samples = np.where(inside, values[np.maximum(e, 0)], 0.0)
    elif method == "interpolate":
        from scipy.interpolate import LinearNDInterpolator, NearestNDInterpolator

        cr, cz = np.asarray(result["r"], float), np.asarray(result["z"], float)
        centroids = np.column_stack([cr, cz])
        lin = LinearNDInterpolator(centroids, values)(flat)
        near = NearestNDInterpolator(centroids, values)(flat)
        samples = np.where(np.isnan(lin), near, lin).reshape(n, m)
        # "inside the mesh": within the centroid cloud's bounding box grown by half an element
        pad_r = 0.5 * np.ptp(cr) / max(np.sqrt(len(cr)), 1)
        pad_z = 0.5 * np.ptp(cz) / max(np.sqrt(len(cr)), 1)
        inside = ((pts[..., 0] >= cr.min() - pad_r) & (pts[..., 0] <= cr.max() + pad_r)
                  & (pts[..., 1] >= cz.min() - pad_z) & (pts[..., 1] <= cz.max() + pad_z))
    else:
        raise ValueError(f"method must be 'mesh' or 'interpolate', got {method!r}")
    count = inside.sum(axis=1)
    bad = np.flatnonzero(count < 0.5 * m)
    if bad.size:
        i = bad[0]
        raise ValueError(f"photo {i} at r={float(np.asarray(r)[i]):g}, z={float(np.asarray(z)[i]):g} mm: "
                         f"{m - count[i]} of {m} samples lie outside the FE section")
    return (samples * inside).sum(axis=1) / count


def measures(sim, measured) -> dict:
    """r, SSR, RMSE, bias of sim - measured over finite measured photos; sim, measured (P,)."""
    sim = np.asarray(sim, dtype=float)
    meas = np.asarray(measured, dtype=float)
    use = np.isfinite(meas)
    s, m = sim[use], meas[use]
    if s.size == 0:
        raise ValueError("no photo with a finite measured density to compare")
    d = s - m
    ssr = float(d @ d)
    out = {"n": int(s.size), "ssr": ssr, "rmse": float(np.sqrt(ssr / s.size)), "bias": float(d.mean()),
           "r": None}
    ss, sm = s.std(), m.std()
    flat = [name for name, sd, v in (("simulated", ss, s), ("measured", sm, m))
            if sd <= FLAT_REL * max(np.abs(v).max(), 1e-300)]
    if flat or s.size < 2:
        out["r_undefined"] = f"Pearson r undefined: {' and '.join(flat) or 'single-photo'} map is flat"
    else:
        out["r"] = float(np.corrcoef(s, m)[0, 1])
    return out


#: the configurations a map can be compared at: the result's last step, or the end of a named step
CONFIGURATIONS = ("final", "pressed", "unloaded", "ejected")


def at_step(result: xr.Dataset, at: str = "final") -> xr.Dataset:
    """The result's density, ev_pl, stress and geometry at the end of step ``at`` (pressed,
    unloaded, ejected: the ``step_*`` snapshots), or at its last step for ``final``.  The ejected
    part is lowered by the ejection travel: its bottom face back where pressing left it, the frame
    the measurement plan registers the section in."""
    steps = [str(s) for s in result["step"].values] if "step" in result.coords else ["pressed"]
    if at == "final":
        at = steps[-1]
    if at not in steps:
        raise ValueError(f"the FE result has no {at!r} configuration (its steps end {', '.join(steps)}); "
                         f"give the case the step, or compare at one of {', '.join(['final', *steps])}")
    if "step" not in result.coords or (steps[-1] == at and at != "ejected"):
        return result
    snap = result.sel(step=at)
    out = result.copy()
    for name in ("density", "ev_pl", "stress", "node_r", "node_z"):
        out[name] = snap[f"step_{name}"].variable.copy()
    dz = result.attrs.get("ejection_travel_mm", 0.0) if at == "ejected" else 0.0
    out["node_z"] = out["node_z"] - dz
    out = out.assign_coords(r=("element", snap["step_r"].values), z=("element", snap["step_z"].values - dz))
    # what the snapshot does not hold must not be read as if it did
    return out.drop_vars([v for v in ("density_pl",) if v in out])


def on_section(result: xr.Dataset, section: dict | None) -> xr.Dataset:
    """The result as an (r, z) section: itself for an axisymmetric part; for a prismatic part its
    density on the vertical plane ``section`` ({point: [x, y], direction: [dx, dy]}, the
    measurement's ``section``), r being the distance along the direction."""
    if result.attrs.get("geometry") != "prismatic":
        if section is not None:
            raise ValueError("measurement.section is for prismatic parts; this FE result is axisymmetric "
                             "(its section is the (r, z) plane)")
        return result
    if section is None:
        raise ValueError("the FE result is a prismatic (3-D) part's: give measurement.section {point: [x, y], "
                         "direction: [dx, dy]}, the plane the micrographs were taken on")
    from solver.fe3d.section import section as cut

    return cut(result, section["point"], section["direction"])


def compare(result: xr.Dataset, map_ds: xr.Dataset, variable: str = "density", n_sub: int = 10,
            method: str | None = None, measured: str = "density", at: str = "final",
            section: dict | None = None) -> dict:
    """All measures of one FE result against a measured map (JSON-ready dict).

    ``variable``: the FE element field; ``measured``: the map variable compared
    with ('density', the specimen mean, or 'density_fit', its polynomial fit); ``at``: the
    configuration (:data:`CONFIGURATIONS`, see :func:`at_step`); ``section``: the measured plane of
    a prismatic part (:func:`on_section`).

    Keys: status; n, r, ssr, rmse, bias (against the specimen mean); by_specimen
    {r, ssr, rmse, bias, n: lists over specimens}; sim (simulated map at the
    photos used, g/cm3); photo (their indices in the map).  A result with
    attribute status other than 'converged' gives {'status': 'failed', 'reason': ...}
    (the solver's ``message`` attribute, or ``reason``).
    """
    status = result.attrs.get("status", "converged")
    if status != "converged":
        why = result.attrs.get("message") or result.attrs.get("reason") or ""
        return {"status": "failed", "reason": f"FE status {status!r}" + (f": {why}" if why else "")}
    result = on_section(at_step(result, at), section)
    if variable not in result:
        raise ValueError(f"the {at} configuration holds no {variable!r} (compare density there)")
    fp = photo_footprints(map_ds)
    sim = area_average(result, fp["r"], fp["z"], fp["width"], fp["height"], variable, n_sub, method)
    return map_measures(sim, map_ds, fp, measured)


def map_measures(sim, map_ds: xr.Dataset, fp: dict, measured: str = "density") -> dict:
    """The measures of a simulated map ``sim`` at the photos ``fp`` (:func:`photo_footprints`)
    against the map's ``measured`` variable and per specimen, with ``sim`` and ``photo``."""
    if measured not in map_ds:
        raise ValueError(f"measured map lacks {measured!r}")
    mean = np.asarray(map_ds[measured], dtype=float)[fp["index"]]
    if not np.all(np.isfinite(mean)):
        i = fp["index"][np.flatnonzero(~np.isfinite(mean))[0]]
        raise ValueError(f"measured map: photo {i} is not excluded but its {measured!r} is not finite")
    out = {"status": "ok", **measures(sim, mean)}
    if "density_by_specimen" in map_ds:
        per = [measures(sim, row) for row in measurement_matrix(map_ds)]
        out["by_specimen"] = {k: [p[k] for p in per] for k in ("r", "ssr", "rmse", "bias", "n")}
    out["sim"] = np.asarray(sim, dtype=float).tolist()
    out["photo"] = fp["index"].tolist()
    return out


class DamagedResult(Exception):
    """An FE result that cannot be read (set aside, so that the next run recomputes it)."""


def compare_result_file(result_path, map_ds: xr.Dataset, *, variable: str = "density", fit: bool = False,
                        n_sub: int = 10, at: str = "final", order: int = 2, section: dict | None = None,
                        press_record=None) -> dict:
    """One FE run against the measured map, as the optimiser reads it: the result extracted at the
    map's photos, then correlated (:mod:`capfit.extraction`): :func:`compare`'s metrics and
    simulated map, the FE run's status and timing (``fe``), the punch forces at the press record's
    readings (``press``, when press_record names its CSV), or the seed's polynomial-fit comparison
    (``fit``).  A result file that cannot be read is moved aside (:func:`capfit.run_store.quarantine`)
    and raises DamagedResult naming both paths."""
    from .extraction import correlate, extract, plan_of_map

    plan = plan_of_map(map_ds, variable=variable, n_sub=n_sub, at=at, section=section)
    return correlate(extract(read_result_file(result_path), plan), map_ds, press_record=press_record,
                     fit=fit, order=order)


def read_result_file(result_path) -> xr.Dataset:
    """An FE result; one that cannot be read is moved aside and raises DamagedResult."""
    from solver.fe.result import ResultFileError, read_result

    from .run_store import quarantine

    try:
        return read_result(result_path)
    except ResultFileError as exc:
        moved = quarantine(result_path)
        raise DamagedResult(f"{exc}\nmoved to {moved}; run snakemake again and the FE run is recomputed") from None
