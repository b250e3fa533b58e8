"""The result of a prismatic part's run as an xarray Dataset, and its VTU.

The per-element fields and punch histories of the axisymmetric result
(``solver.fe.result``: same names, units and meanings), with the 3-D
geometry: element centres ``x``, ``y``, ``z`` (final configuration, mm), node
coordinates ``node_x/y/z`` (final) and ``node_x0/y0/z0`` (fill), ``stress``
with components xx, yy, zz, xy, yz, xz, ``connectivity`` (element, corner = 8,
VTK hexahedron order).  Volumes and punch forces are those of the whole part
(the modelled portion divided by the mirror planes' ``area_fraction``, an
attribute).  Attribute ``geometry`` = 'prismatic'.
"""
from __future__ import annotations

import json

import numpy as np
import xarray as xr

from ..fe.result import HISTORY_FIELDS, STATUSES, _array, element_cells, element_data

COMPONENTS = ("xx", "yy", "zz", "xy", "yz", "xz")


def to_prism_dataset(case, mesh, solution) -> xr.Dataset:
    """The run's Dataset (see the module docstring); arrays are copied."""
    from .element import volumes

    n_el, n_nodes = mesh.elements.shape[0], mesh.nodes.shape[0]
    final = _array(solution, "nodes_final", (n_nodes, 3))
    names = [str(n) for n in solution.punch_names]
    n_inc = len(np.asarray(solution.time))
    status = str(solution.status)
    if status not in STATUSES:
        raise ValueError(f"solution.status: must be one of {STATUSES} (got {status!r})")
    elements = np.asarray(mesh.elements, dtype=np.int64)
    centre = final[elements].mean(axis=1)
    data = element_data(solution, n_el, 6)
    V, _ = volumes(np.ascontiguousarray(final), elements)
    data["volume"] = ("element", V, {"units": "mm3", "long_name": "element volume (modelled portion)"})
    data["column"] = ("element", np.asarray(mesh.element_column, dtype=np.int64),
                      {"units": "1", "long_name": "index of the case column (punch region) of the element"})
    for c, axis in enumerate("xyz"):
        data[f"node_{axis}"] = ("node", final[:, c].copy(), {"units": "mm", "long_name": f"node {axis}, final"})
        data[f"node_{axis}0"] = ("node", mesh.nodes[:, c].copy(), {"units": "mm", "long_name": f"node {axis}, fill"})
    data["connectivity"] = (("element", "corner"), elements.copy(),
                            {"units": "1", "long_name": "node indices, VTK hexahedron order"})
    data["time"] = ("increment", _array(solution, "time", (n_inc,)),
                    {"units": "1", "long_name": "step time at the end of the increment (pressing 0..1)"})
    for k, (u, ln) in HISTORY_FIELDS.items():
        data[k] = (("increment", "punch"), _array(solution, k, (n_inc, len(names))),
                   {"units": u, "long_name": ln.replace("360 degree part", "part")})
    coords = {axis: ("element", centre[:, c], {"units": "mm", "long_name": f"element centre {axis}, final"})
              for c, axis in enumerate("xyz")}
    coords["punch"] = ("punch", np.array(names, dtype=object), {"units": "1", "long_name": "punch name"})
    coords["component"] = ("component", np.array(COMPONENTS, dtype=object),
                           {"units": "1", "long_name": "stress component"})
    attrs = {"geometry": "prismatic", "status": status, "message": str(solution.message),
             "parameters": case.material.to_json(), "configuration": "pressed",
             "case": json.dumps(case.to_dict(), sort_keys=True),
             "area_fraction": float(mesh.area_fraction),
             "n_increments": int(solution.n_increments),
             "n_newton_iterations": int(solution.n_newton_iterations),
             "wall_time_s": float(solution.wall_time_s)}
    for k, v in sorted(dict(getattr(solution, "timings", {}) or {}).items()):
        attrs[f"timing_{k}_s"] = float(v)
    energy = dict(getattr(solution, "energy", {}) or {})
    if energy:
        # of the modelled part (a quarter with two mirror planes): ABAQUS's ALLIE and ALLAE
        attrs["energy_internal_Nmm"] = float(energy["internal"])
        attrs["energy_hourglass_Nmm"] = float(energy["hourglass"])
    return xr.Dataset(data, coords=coords, attrs=attrs)


def write_prism_result_vtu(ds: xr.Dataset, path) -> None:
    """The final hexahedral mesh with every per-element field (stress per component) and the
    displacement since fill, for ParaView (VTU, written atomically)."""
    import meshio

    from ..atomic_io import atomic_output

    points = np.stack([ds[f"node_{a}"].values for a in "xyz"], axis=1)
    cells = element_cells(ds)
    displacement = points - np.stack([ds[f"node_{a}0"].values for a in "xyz"], axis=1)
    out = meshio.Mesh(points, [("hexahedron", np.asarray(ds["connectivity"].values, dtype=np.int64))],
                      point_data={"displacement": displacement},
                      cell_data={k: [np.asarray(v)] for k, v in cells.items()})
    with atomic_output(path) as tmp:
        meshio.write(tmp, out, file_format="vtu")
