"""The result of one compaction run as an xarray Dataset (the names of issue 3, section 3).

``to_dataset(case, mesh, solution) -> xarray.Dataset``; ``write_result(ds, path)``
writes netCDF atomically; ``read_result(path)`` loads one back, checked (a damaged file, or a
dataset that is not a result, is a :class:`ResultFileError` naming the path);
``result_damage(path)`` says cheaply (without reading the fields) why a file is no readable result;
``write_result_vtu(ds, path)`` writes the final mesh and fields for ParaView.

Configuration: every per-element field and the coordinates ``r``, ``z``
refer to the final configuration -- the end of the case's last step: pressing,
unloading or ejection (attribute ``configuration`` says which).  Dimension
``step`` keeps the end of each finished step (``step_density``, ``step_stress``,
``step_r``, ``step_z``, ``step_node_r``, ``step_node_z``, ``step_ev_pl``); attributes
give each step's part dimensions (``<step>_height_mm``, ``_outer_radius_mm``,
``_inner_radius_mm``), the spring-back against the pressed part
(``springback_axial_percent``, ``springback_radial_percent``), the largest
ejection force (``ejection_force_max_kN``, the lower punches' sum) and the count
of elements at crack risk (``crack_risk_time``, ``crack_risk_surface``).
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

from ..atomic_io import atomic_output
from ..material.codes import SURFACE_NAMES
from .case import EJECTION_SPAN
from .mesh import element_centre, element_volume, write_cells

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


def element_data(solution, n_el: int, n_stress: int) -> dict:
    """The material-point fields of ``solution`` as Dataset variables on dimension ``element``:
    ELEMENT_FIELDS, surface (with its flag meanings) and stress (n_el, n_stress)."""
    data = {k: ("element", _array(solution, k, (n_el,)), {"units": u, "long_name": ln})
            for k, (u, ln) in ELEMENT_FIELDS.items()}
    codes = sorted(SURFACE_NAMES)
    data["surface"] = ("element", _array(solution, "surface", (n_el,), np.int8),
                       {"units": "1", "long_name": "yield surface of the stress state",
                        "flag_values": np.array(codes, dtype=np.int8),
                        "flag_meanings": " ".join(SURFACE_NAMES[c] for c in codes)})
    data["stress"] = (("element", "component"), _array(solution, "stress", (n_el, n_stress)),
                      {"units": "MPa", "long_name": "Cauchy stress, tension positive"})
    return data


def element_cells(ds: xr.Dataset) -> dict:
    """VTU cell data of a result: every per-element field, the stress per component."""
    cells = {k: ds[k].values for k in (*ELEMENT_FIELDS, "surface", "volume", "column")}
    for i, c in enumerate(ds["component"].values):
        cells[f"stress_{c}"] = ds["stress"].values[:, i]
    return cells


def to_dataset(case, mesh, solution) -> xr.Dataset:
    """The run's Dataset (see the module docstring); arrays are copied.  A prismatic part's
    (3-D mesh) is :func:`solver.fe3d.result.to_prism_dataset`'s."""
    if np.asarray(mesh.nodes).shape[1] == 3:
        from ..fe3d.result import to_prism_dataset
        return to_prism_dataset(case, mesh, solution)
    n_el, n_nodes = mesh.n_elements, mesh.n_nodes
    final = _array(solution, "nodes_final", (n_nodes, 2))
    names = [str(n) for n in solution.punch_names]
    n_inc = len(np.asarray(solution.time))
    status = str(solution.status)
    if status not in STATUSES:
        raise ValueError(f"solution.status: must be one of {STATUSES} (got {status!r})")

    centre = element_centre(final, mesh.elements)
    data = element_data(solution, n_el, 4)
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
    step_data, step_coords, step_attrs = _steps(solution, mesh.elements)
    data.update(step_data)
    coords.update(step_coords)
    attrs.update(step_attrs)
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _steps(solution, elements) -> tuple[dict, dict, dict]:
    """(data, coords, attrs) of the step snapshots: the fields at the end of every finished step
    (dimension ``step``: pressed, unloaded, ejected), spring-back against the pressed part, the
    ejection force and the crack-risk indicator."""
    snaps = list(getattr(solution, "steps", None) or [])
    data, coords, attrs = {}, {}, {}
    if snaps:
        names = [s["name"] for s in snaps]
        coords["step"] = ("step", np.array(names, dtype=object), {"units": "1", "long_name": "end of process step"})
        nodes = np.stack([s["nodes"] for s in snaps])
        centre = np.stack([element_centre(n, elements) for n in nodes])
        data["step_time"] = ("step", np.array([s["time"] for s in snaps]), {"units": "1", "long_name": "step time"})
        data["step_density"] = (("step", "element"), np.stack([s["density"] for s in snaps]),
                                {"units": "g/cm3", "long_name": "density at the end of the step"})
        data["step_ev_pl"] = (("step", "element"), np.stack([s["ev_pl"] for s in snaps]),
                              {"units": "1", "long_name": "volumetric inelastic strain at the end of the step"})
        data["step_stress"] = (("step", "element", "component"), np.stack([s["stress"] for s in snaps]),
                               {"units": "MPa", "long_name": "Cauchy stress at the end of the step, tension positive"})
        data["step_r"] = (("step", "element"), centre[..., 0], {"units": "mm", "long_name": "element centre radius"})
        data["step_z"] = (("step", "element"), centre[..., 1], {"units": "mm", "long_name": "element centre height"})
        data["step_node_r"] = (("step", "node"), nodes[..., 0], {"units": "mm", "long_name": "node radius"})
        data["step_node_z"] = (("step", "node"), nodes[..., 1], {"units": "mm", "long_name": "node height"})
        for s, n in zip(names, nodes):
            attrs[f"{s}_height_mm"] = float(n[:, 1].max() - n[:, 1].min())
            attrs[f"{s}_outer_radius_mm"] = float(n[:, 0].max())
            attrs[f"{s}_inner_radius_mm"] = float(n[:, 0].min())
        if len(snaps) > 1:
            first, last = names[0], names[-1]
            for what, key in (("axial", "height"), ("radial", "outer_radius")):
                attrs[f"springback_{what}_percent"] = 100.0 * (attrs[f"{last}_{key}_mm"] / attrs[f"{first}_{key}_mm"] - 1)
    crack = getattr(solution, "crack_time", None)
    if crack is not None:
        data["crack_risk_time"] = ("element", np.asarray(crack, float),
                                   {"units": "1", "long_name": "step time at which the stress first reached the "
                                    "shear, transition, corner or apex surface after pressing (NaN: never)"})
        data["crack_risk_surface"] = ("element", np.asarray(solution.crack_surface, np.int8),
                                      {"units": "1", "long_name": "the surface reached then (0: never)"})
        attrs["crack_risk_elements"] = int(np.isfinite(crack).sum())
    t = np.asarray(solution.time)
    eject = (t > EJECTION_SPAN[0]) & (t <= EJECTION_SPAN[1])
    if "ejected" in [s["name"] for s in snaps]:
        attrs["ejection_travel_mm"] = float(getattr(solution, "ejection_travel", 0.0))
    if eject.any():
        lower = [k for k, n in enumerate(solution.punch_names) if str(n).startswith("lower")]
        attrs["ejection_force_max_kN"] = float(np.asarray(solution.punch_force)[eject][:, lower].sum(axis=1).max())
    return data, coords, attrs


def _configuration(case, solution, status) -> str:
    if status == "converged":
        return {1: "end of pressing", 2: "after unloading", 3: "after ejection (free part)"}[len(case.steps)]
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
#: a prismatic part's result has x, y, z node coordinates instead of r, z
PRISM_RESULT_VARIABLES = tuple(v for v in RESULT_VARIABLES if v != "node_r") + ("node_x", "node_y")


def _required(attrs) -> tuple[str, ...]:
    return PRISM_RESULT_VARIABLES if attrs.get("geometry") == "prismatic" else RESULT_VARIABLES
RESULT_ATTRIBUTES = ("status", "message", "case", "parameters")
#: how a result is made again (named in the errors)
RECOMPUTE = "python -m solver run CASE.yaml -o RESULT.nc (in the workflow: rerun snakemake)"


def check_result(ds: xr.Dataset, source) -> None:
    """Refuse a dataset that is not a result of ``python -m solver run`` (e.g. a measured map)."""
    missing_attrs = [a for a in RESULT_ATTRIBUTES if a not in ds.attrs]
    missing = [v for v in _required(ds.attrs) if v not in ds.variables]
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
            attrs = {a: nc.getncattr(a) if a == "geometry" else None for a in nc.ncattrs()}
            names = set(nc.variables)
    except (OSError, RuntimeError) as exc:
        return _open_failure(path, exc)
    lacking = [a for a in RESULT_ATTRIBUTES if a not in attrs] + [v for v in _required(attrs) if v not in names]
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
    if ds.attrs.get("geometry") == "prismatic":
        from ..fe3d.result import write_prism_result_vtu
        return write_prism_result_vtu(ds, path)
    points = np.stack([ds["node_r"].values, ds["node_z"].values], axis=1)
    cells = element_cells(ds)
    displacement = points - np.stack([ds["node_r0"].values, ds["node_z0"].values], axis=1)
    write_cells(points, ds["connectivity"].values, path, {"displacement": displacement}, cells)
