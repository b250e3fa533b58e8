"""From per-photo densities to the measured map: matching, averaging, exclusion, outliers, map.nc.

- ``match_positions``: photos of different specimens at the same section
  position (within the tolerance, mm, in r and in z) form one map point.
- ``by_specimen``: (specimen, photo) table of a per-photo value, NaN where a
  specimen has no photo at a position; the map value is the mean over specimens.
- ``flag_outliers``: a specimen's value is an outlier when it departs from the
  median of the specimens at that position by more than k robust standard
  deviations (1.4826 x the median absolute departure over the whole set);
  positions with fewer than 3 specimens are never flagged.
- ``edge_exclusion``: the n outermost columns next to a physical vertical edge
  (r_min, r_max) and the n outermost rows next to a physical horizontal edge
  (z_min, z_max), never at a boundary listed as a symmetry line.
- ``write_dataset``: netCDF written to a temporary name and renamed; ``read_map`` loads a map
  back, refusing (:class:`MapFileError`, naming the path) a damaged file or another dataset.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from solver.atomic_io import atomic_output, save_figure

from .manifest import ManifestError, Plan, cluster

#: Robust standard deviation of a normal sample from its median absolute deviation.
MAD_TO_SD = 1.4826


def match_positions(r, z, specimen, tol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Group photos (n,) into map points by position.

    Returns position index (n,) int, and the points' r (m,), z (m,) in mm (means
    over the group), points ordered from the top row (largest z) down, then by r.
    Raises ManifestError when one group holds two photos of one specimen (the
    tolerance chains distinct positions together).
    """
    # here, not at the top: the optimiser steps read maps and need none of this (~0.7 s of imports)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    r, z = np.asarray(r, float), np.asarray(z, float)
    specimen = np.asarray(specimen)
    n = len(r)
    pairs = cKDTree(np.c_[r, z]).query_pairs(tol, p=np.inf, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n)) if len(pairs) else \
        coo_matrix((n, n))
    m, label = connected_components(graph, directed=False)
    pr = np.bincount(label, weights=r, minlength=m) / np.bincount(label, minlength=m)
    pz = np.bincount(label, weights=z, minlength=m) / np.bincount(label, minlength=m)
    for g in range(m):
        members = [str(s) for s in specimen[label == g]]
        twice = sorted(s for s in set(members) if members.count(s) > 1)
        if twice:
            raise ManifestError(f"photos of specimen {twice[0]!r} near r={pr[g]:.3f}, z={pz[g]:.3f} mm fall within "
                                f"one position at tolerance {tol} mm; reduce measurement.tolerance")
    order = np.lexsort((pr, -pz))
    rank = np.empty(m, np.int64)
    rank[order] = np.arange(m)
    return rank[label], pr[order], pz[order]


def by_specimen(values, specimen, position, specimens: list[str], n_positions: int) -> np.ndarray:
    """(len(specimens), n_positions) float table of per-photo values, NaN where absent."""
    out = np.full((len(specimens), n_positions), np.nan)
    index = {s: k for k, s in enumerate(specimens)}
    for v, s, p in zip(values, specimen, position):
        out[index[s], p] = v
    return out


def flag_outliers(table: np.ndarray, k: float = 3.5) -> np.ndarray:
    """(S, m) bool: entries departing from their position's median by more than k robust SDs.

    The SD is MAD_TO_SD x the median absolute departure over all positions with
    at least 3 specimens, leaving out at each odd-count position the one entry
    that is the median itself (its departure is 0 by construction).
    """
    present = np.isfinite(table)
    usable = present & (present.sum(axis=0) >= 3)[None, :]
    out = np.zeros(table.shape, bool)
    if not usable.any():
        return out
    cols = np.flatnonzero(usable.any(axis=0))
    departure = np.full(table.shape, np.nan)
    pooled = []
    for p in cols:
        v = table[usable[:, p], p]
        d = v - np.median(v)
        departure[usable[:, p], p] = d
        a = np.sort(np.abs(d))
        pooled.append(a[1:] if len(a) % 2 else a)
    sd = MAD_TO_SD * float(np.median(np.concatenate(pooled)))
    sd = max(sd, 1e-12 * float(np.nanmax(np.abs(table))))
    return usable & (np.abs(np.nan_to_num(departure)) > k * sd)


def edge_exclusion(r, z, plan: Plan, extent=None) -> np.ndarray:
    """(m,) bool: map points in the n outermost columns/rows next to physical edges.

    ``extent``: (dr, dz), the photos' footprint sizes (m,) along r and z, mm.  With it, an edge's
    columns (rows) are its outermost ones only where they reach it: the outermost column's
    footprints end less than one photo size from the edge (a grid tiled from the edge ends at it).
    A photo set that stops short of an edge has no edge photos there (an audit's manifest of the
    ring's inner four columns lost the fourth, 1.1 mm from the die wall).  Without it, the n
    outermost columns whatever their distance."""
    out = np.zeros(len(r), bool)
    if plan.edges is None:
        return out
    for axis, values, n, (lo_name, hi_name) in ((0, r, plan.exclude_columns, ("r_min", "r_max")),
                                                (1, z, plan.exclude_rows, ("z_min", "z_max"))):
        if n == 0:
            continue
        rank = cluster(values, plan.tolerance)
        lo, hi = plan.edges["r" if axis == 0 else "z"]
        size = None if extent is None else np.asarray(extent[axis], float)
        for name, outer, at_edge in ((lo_name, rank == 0, rank < n), (hi_name, rank == rank.max(), rank > rank.max() - n)):
            if not plan.physical(name):
                continue
            if size is not None:
                half = 0.5 * size[outer]
                gap = (values[outer] - half).min() - lo if name == lo_name else hi - (values[outer] + half).max()
                if gap >= size[outer].max() - plan.tolerance:
                    continue        # a photo or more of room between the set and the edge: none at it
            out |= at_edge
    return out


def photo_positions(table, plan: Plan) -> dict:
    """Where the map's photos are, from the manifest table alone (read_manifest; no image is read):
    pos (n,) the map point of each manifest row; r, z (m,) mm, the points; ref, the manifest rows of
    the first specimen (alphabetical) at each point, whose width and height are the map's; excluded
    (m,) bool, the edge photos.  The measurement plan the FE results are extracted at
    (capfit.extraction) is this, so new micrographs at the same positions extract nothing again."""
    pos, r, z = match_positions(table["r"], table["z"], table["specimen"], plan.tolerance)
    first = {}  # position -> manifest row of the first specimen (alphabetical) that has it
    for i in np.lexsort((table["specimen"].to_numpy(), pos)):
        first.setdefault(int(pos[i]), i)
    ref = table.iloc[[first[p] for p in range(len(r))]]
    extent = tuple(ref[k].to_numpy(float) for k in ("dr", "dz")) if {"dr", "dz"} <= set(ref.columns) else None
    return {"pos": pos, "r": r, "z": z, "ref": ref, "excluded": edge_exclusion(r, z, plan, extent)}


def grid_indices(r, z, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """(m,) row (0 = top, largest z) and col (0 = smallest r) of map points in the section frame."""
    zr = cluster(z, tol)
    return zr.max() - zr, cluster(r, tol)


#: what a measured map has on its 'photo' dimension (capfit.compare reads them)
MAP_VARIABLES = ("r", "z", "width", "height", "density", "density_by_specimen", "excluded")


class MapFileError(ValueError):
    """A file that is not a readable measured map: the message names the path and what is wrong."""


def read_map(path) -> xr.Dataset:
    """A measured map (``python -m capfit measure``'s map.nc) loaded into memory, checked."""
    p = Path(path)
    if not p.is_file():
        raise MapFileError(f"{path}: no such file (expected a measured map, python -m capfit measure -o MAP.nc)")
    if p.stat().st_size == 0:
        raise MapFileError(f"{path}: the file is empty (expected a measured map, python -m capfit measure -o MAP.nc)")
    try:
        with xr.open_dataset(p, engine="netcdf4") as ds:
            ds = ds.load()
    except (OSError, RuntimeError, ValueError) as exc:
        raise MapFileError(f"{path}: not a readable netCDF file ({exc}); expected a measured map "
                           "(python -m capfit measure -o MAP.nc)") from None
    missing = [v for v in MAP_VARIABLES if v not in ds.variables]
    if missing or "status" in ds.attrs:
        what = "an FE result" if "status" in ds.attrs else f"it lacks {', '.join(missing)}"
        raise MapFileError(f"{path}: not a measured map ({what}); expected the map.nc of python -m capfit measure")
    return ds


def write_dataset(ds: xr.Dataset, path: str | Path) -> None:
    """Write netCDF atomically: a temporary name in the same folder, then rename."""
    with atomic_output(path, suffix=".tmp") as tmp:
        ds.to_netcdf(tmp)


def write_png(ds: xr.Dataset, path: str | Path) -> None:
    """A picture of the measured map: each photo a rectangle coloured by density, edge photos hatched."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Rectangle

    path = Path(path)
    r, z = ds["r"].values, ds["z"].values
    dr, dz = ds["dr"].values, ds["dz"].values
    rho = ds["density"].values
    fig, ax = plt.subplots(figsize=(5, 6), dpi=100)
    rects = [Rectangle((ri - a / 2, zi - b / 2), a, b) for ri, zi, a, b in zip(r, z, dr, dz)]
    pc = PatchCollection(rects, cmap="viridis", edgecolor="white", linewidth=0.3)
    pc.set_array(np.ma.masked_invalid(rho))
    ax.add_collection(pc)
    ex = ds["excluded"].values.astype(bool)
    if ex.any():
        ax.add_collection(PatchCollection([rects[i] for i in np.flatnonzero(ex)], facecolor="none",
                                          edgecolor="red", hatch="//", linewidth=0.5))
    ax.set_xlim((r - dr / 2).min(), (r + dr / 2).max())
    ax.set_ylim((z - dz / 2).min(), (z + dz / 2).max())
    ax.set_aspect("equal")
    ax.set_xlabel("r (mm)")
    ax.set_ylabel("z (mm)")
    ax.set_title("measured density (hatched: edge-excluded)", fontsize=9)
    fig.colorbar(pc, ax=ax, label="density (g/cm3)")
    save_figure(fig, path, close=True, format="png", metadata={"Software": None})
