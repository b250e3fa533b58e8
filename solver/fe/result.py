"""The result of one compaction run as an xarray Dataset (the names of issue 3, section 3).

``to_dataset(case, mesh, solution) -> xarray.Dataset``; ``write_result(ds, path)``
writes netCDF atomically; ``read_result(path)`` loads one back, checked (a damaged file, or a
dataset that is not a result, is a :class:`ResultFileError` naming the path);
``result_damage(path)`` says cheaply (without reading the fields) why a file is no readable result;
``write_result_vtu(ds, path)`` writes the final mesh and fields for ParaView.

Configuration: every per-element field and the coordinates ``r``, ``z``
refer to the final configuration -- the end of pressing, or after spring-back
when the case has ``unloading: true`` (attribute ``configuration`` says which).
``r``, ``z`` are the elements' isoparametric centres (mean of the corners).

Dimensions: ``element`` (n_el), ``node`` (n_nodes), ``corner`` (4),
``component`` (r, z, theta, rz), ``increment`` (n_inc), ``punch`` (n_punch).

``solution`` is the object :func:`solver.fe.solve.solve` returns; read are its
``nodes_final`` (n_nodes, 2) mm; per element (n_el,) ``density``,
``density_pl`` (g/cm3), ``ev_pl``, ``eq_plastic_strain`` (-), ``p``, ``q``,
``pb`` (MPa), ``surface`` (int), ``jacobian_ratio`` (-), ``stress`` (n_el, 4)
MPa; history ``time`` (n_inc,), ``punch_displacement``, ``punch_force``
(n_inc, n_punch) mm, kN; ``punch_names``, ``status``, ``message``,
``n_increments``, ``n_newton_iterations``, ``wall_time_s``, ``timings`` (dict, s).
"""
from __future__ import annotations

import json

import numpy as np
import xarray as xr

from ..material.codes import SURFACE_NAMES
from .mesh import atomic_output, element_centre, element_volume, write_cells

#: per-element variables: name -> (units, long name)
ELEMENT_FIELDS = {
    "density": ("g/cm3", "density, fill mass over current volume"),
    "density_pl": ("g/cm3", "plastic density, fill_density exp(ev_pl - ev_pl0)"),
    "ev_pl": ("1", "volumetric inelastic strain, compaction positive (ABAQUS -PEQC4)"),
    "eq_plastic_strain": ("1", "plastic strain magnitude sqrt(2/3 eps_p:eps_p) (ABAQUS PEMAG)"),
    "p": ("MPa", "pressure -tr(sigma)/3, compression positive"),
    "q": ("MPa", "Mises equivalent stress"),
    "pb": ("MPa", "cap position (hydrostatic yield pressure)"),
    "jacobian_ratio": ("1", "smallest over the integration points of det J / det J at fill"),
}
HISTORY_FIELDS = {
    "punch_displacement": ("mm", "punch travel since fill, into the powder positive"),
    "punch_force": ("kN", "punch force on the powder, whole 360 degree part, compressive positive"),
}
STATUSES = ("converged", "failed")


def _array(solution, name, shape, dtype=float):
    value = np.asarray(getattr(solution, name), dtype=dtype)
    if value.shape != shape:
        raise ValueError(f"solution.{name}: expected shape {shape}, got {value.shape}")
    return value


def to_dataset(case, mesh, solution) -> xr.Dataset:
    """The run's Dataset (see the module docstring); arrays are copied."""
    n_el, n_nodes = mesh.n_elements, mesh.n_nodes
    final = _array(solution, "nodes_final", (n_nodes, 2))
    names = [str(n) for n in solution.punch_names]
    n_inc = len(np.asarray(solution.time))
    status = str(solution.status)
    if status not in STATUSES:
        raise ValueError(f"solution.status: must be one of {STATUSES} (got {status!r})")

    centre = element_centre(final, mesh.elements)
    data = {k: ("element", _array(solution, k, (n_el,)), {"units": u, "long_name": ln})
            for k, (u, ln) in ELEMENT_FIELDS.items()}
    codes = sorted(SURFACE_NAMES)
    data["surface"] = ("element", _array(solution, "surface", (n_el,), np.int8),
                       {"units": "1", "long_name": "yield surface of the stress state",
                        "flag_values": np.array(codes, dtype=np.int8),
                        "flag_meanings": " ".join(SURFACE_NAMES[c] for c in codes)})
    data["stress"] = (("element", "component"), _array(solution, "stress", (n_el, 4)),
                      {"units": "MPa", "long_name": "Cauchy stress, tension positive"})
    data["volume"] = ("element", element_volume(final, mesh.elements),
                      {"units": "mm3", "long_name": "element volume, whole 360 degree ring"})
    data["column"] = ("element", np.asarray(mesh.element_column, dtype=np.int64),
                      {"units": "1", "long_name": "index of the case column the element belongs to"})
    data["node_r"] = ("node", final[:, 0].copy(), {"units": "mm", "long_name": "node radius, final"})
    data["node_z"] = ("node", final[:, 1].copy(), {"units": "mm", "long_name": "node height, final"})
    data["node_r0"] = ("node", mesh.nodes[:, 0].copy(), {"units": "mm", "long_name": "node radius, fill"})
    data["node_z0"] = ("node", mesh.nodes[:, 1].copy(), {"units": "mm", "long_name": "node height, fill"})
    data["connectivity"] = (("element", "corner"), np.asarray(mesh.elements, dtype=np.int64),
                            {"units": "1", "long_name": "node indices, counter-clockwise in (r, z)"})
    data["time"] = ("increment", _array(solution, "time", (n_inc,)),
                    {"units": "1", "long_name": "step time at the end of the increment (pressing 0..1)"})
    for k, (u, ln) in HISTORY_FIELDS.items():
        data[k] = (("increment", "punch"), _array(solution, k, (n_inc, len(names))),
                   {"units": u, "long_name": ln})
    coords = {"r": ("element", centre[:, 0], {"units": "mm", "long_name": "element centre radius, final"}),
              "z": ("element", centre[:, 1], {"units": "mm", "long_name": "element centre height, final"}),
              "punch": ("punch", np.array(names, dtype=object), {"units": "1", "long_name": "punch name"}),
              "component": ("component", np.array(["r", "z", "theta", "rz"], dtype=object),
                            {"units": "1", "long_name": "stress component"})}
    attrs = {"status": status, "message": str(solution.message),
             "parameters": case.material.to_json(),
             "case": json.dumps(case.to_dict(), sort_keys=True),
             "configuration": _configuration(case, solution, status),
             "n_increments": int(solution.n_increments),
             "n_newton_iterations": int(solution.n_newton_iterations),
             "wall_time_s": float(solution.wall_time_s)}
    for k, v in sorted(dict(getattr(solution, "timings", {}) or {}).items()):
        attrs[f"timing_{k}_s"] = float(v)
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _configuration(case, solution, status) -> str:
    if status == "converged":
        return "after unloading" if case.unloading else "end of pressing"
    t = np.asarray(solution.time)
    return f"last converged increment (step time {t[-1]:.6g})" if t.size else "fill (no increment converged)"


def write_result(ds: xr.Dataset, path) -> None:
    """Write ``ds`` to netCDF (NETCDF4) at ``path`` via a temporary name and a rename."""
    with atomic_output(path, suffix=".tmp") as tmp:
        ds.to_netcdf(tmp, format="NETCDF4", engine="netcdf4")


class ResultFileError(ValueError):
    """A file that is not a readable FE result: the message names the path and what is wrong."""


#: what every result has, whatever its status
RESULT_VARIABLES = tuple(ELEMENT_FIELDS) + ("surface", "stress", "volume", "connectivity", "node_r", "node_z",
                                            "time") + tuple(HISTORY_FIELDS)
RESULT_ATTRIBUTES = ("status", "message", "case", "parameters")
#: how a result is made again (named in the errors)
RECOMPUTE = "python -m solver run CASE.yaml -o RESULT.nc (in the workflow: rerun snakemake)"


def check_result(ds: xr.Dataset, source) -> None:
    """Refuse a dataset that is not a result of ``python -m solver run`` (e.g. a measured map)."""
    missing_attrs = [a for a in RESULT_ATTRIBUTES if a not in ds.attrs]
    missing = [v for v in RESULT_VARIABLES if v not in ds.variables]
    if missing_attrs or missing:
        what = "; ".join(x for x in (f"attributes {', '.join(missing_attrs)}" if missing_attrs else "",
                                     f"variables {', '.join(missing)}" if missing else "") if x)
        raise ResultFileError(f"{source}: not an FE result (it lacks {what}); expected the result.nc "
                              f"written by python -m solver run")
    if ds.attrs["status"] not in STATUSES:
        raise ResultFileError(f"{source}: status {ds.attrs['status']!r} is none of {', '.join(STATUSES)}")


def _open_failure(path, exc) -> str:
    from pathlib import Path

    p = Path(path)
    if not p.exists():
        return "no such file"
    if p.stat().st_size == 0:
        return "the file is empty"
    return f"not a readable netCDF file ({exc}): damaged (e.g. truncated) or of another format"


def result_damage(path) -> str | None:
    """Why ``path`` is no readable FE result (opened, attributes and variable names checked, fields
    not read), or None.  A truncated HDF5 file fails at open: HDF5 compares its size with the end
    address its superblock records."""
    import netCDF4

    try:
        with netCDF4.Dataset(path, "r") as nc:
            attrs = set(nc.ncattrs())
            names = set(nc.variables)
    except (OSError, RuntimeError) as exc:
        return _open_failure(path, exc)
    lacking = [a for a in RESULT_ATTRIBUTES if a not in attrs] + [v for v in RESULT_VARIABLES if v not in names]
    return f"not an FE result (it lacks {', '.join(lacking)})" if lacking else None


def read_result(path) -> xr.Dataset:
    """Load a result file fully into memory (the file is closed on return), checked: a damaged
    file or another kind of dataset is a :class:`ResultFileError` naming the path."""
    try:
        with xr.open_dataset(path, engine="netcdf4") as ds:
            ds = ds.load()
    except (OSError, RuntimeError, ValueError) as exc:
        raise ResultFileError(f"{path}: {_open_failure(path, exc)}; recompute it: {RECOMPUTE}") from None
    check_result(ds, path)
    return ds


def write_result_vtu(ds: xr.Dataset, path) -> None:
    """The final mesh with every per-element field (stress split per component) for ParaView."""
    points = np.stack([ds["node_r"].values, ds["node_z"].values], axis=1)
    cells = {k: ds[k].values for k in (*ELEMENT_FIELDS, "surface", "volume", "column")}
    for i, c in enumerate(ds["component"].values):
        cells[f"stress_{c}"] = ds["stress"].values[:, i]
    displacement = points - np.stack([ds["node_r0"].values, ds["node_z0"].values], axis=1)
    write_cells(points, ds["connectivity"].values, path, {"displacement": displacement}, cells)
