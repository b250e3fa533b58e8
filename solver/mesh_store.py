"""A case's fill mesh as a netCDF dataset (mesh.nc): built once, read by every FE run of the case.

``write_mesh_file(mesh, case_file, path)`` stores a :class:`solver.fe.mesh.Mesh` (axisymmetric
Q4) or a :class:`solver.fe3d.mesh.PrismMesh` (hexahedra) with every array it holds, exactly
(float64 and int64 as built), and the SHA-256 of the case file it was built from.
``read_mesh_file(path, case_file)`` gives the mesh back and refuses one built from another case
file: a mesh does not depend on the material, so the design values an FE run sets on top of
the case (``--set``) do not change it, but any edit of the case file may.

Layout: ``nodes`` (node, coordinate), ``elements`` (element, corner), ``element_column``
(element); each node set ``set_<name>`` on its own dimension; axisymmetric side faces
``side_face_<k>`` (their nodes) with the other fields in the attribute ``side_faces`` (JSON);
prismatic wall entries ``wall_node``, ``wall_kind``, ``wall_normal``, ``wall_moves_with``,
``wall_curve`` on ``wall``, the plane mesh (``plane_nodes``, ``plane_quads``, ``plane_region``,
``node_plane``, ``node_level``, ``z_levels``) and the scalars as attributes.
"""
from __future__ import annotations

import json

import numpy as np

from .atomic_io import sha256_of

#: raised when the layout changes; a mesh file of another format is refused (and rebuilt by the workflow)
MESH_FORMAT = 1


class MeshFileError(ValueError):
    """A mesh file that cannot be read, or one built from another case file."""


def mesh_dataset(mesh, case_sha256: str):
    """The dataset of a Mesh or PrismMesh (see the module docstring)."""
    import xarray as xr

    from .fe3d.mesh import PrismMesh

    prismatic = isinstance(mesh, PrismMesh)
    data = {"nodes": (("node", "coordinate"), mesh.nodes), "elements": (("element", "corner"), mesh.elements),
            "element_column": ("element", mesh.element_column)}
    for name, nodes in mesh.node_sets.items():
        data[f"set_{name}"] = (f"set_{name}", np.asarray(nodes, np.int64))
    attrs = {"format": MESH_FORMAT, "geometry": "prismatic" if prismatic else "axisymmetric",
             "case_sha256": case_sha256, "node_sets": json.dumps(list(mesh.node_sets))}
    if prismatic:
        w = mesh.walls
        data.update({"wall_node": ("wall", w.node), "wall_kind": ("wall", w.kind.astype(str)),
                     "wall_normal": (("wall", "in_plane"), w.normal),
                     "wall_moves_with": ("wall", w.moves_with.astype(str)), "wall_curve": ("wall", w.curve),
                     "plane_nodes": (("plane_node", "in_plane"), mesh.plane_nodes),
                     "plane_quads": (("plane_quad", "corner_2d"), mesh.plane_quads),
                     "plane_region": ("plane_quad", mesh.plane_region), "node_plane": ("node", mesh.node_plane),
                     "node_level": ("node", mesh.node_level), "z_levels": ("level", mesh.z_levels)})
        attrs.update(curve_names=json.dumps(list(w.curve_names)), min_scaled_jacobian=mesh.min_scaled_jacobian,
                     area_fraction=mesh.area_fraction, numbering=mesh.numbering)
    else:
        faces = []
        for k, face in enumerate(mesh.side_faces):
            data[f"side_face_{k}"] = (f"side_face_{k}", np.asarray(face.nodes, np.int64))
            faces.append({"name": face.name, "punch": face.punch, "r": face.r, "z_range": list(face.z_range),
                          "tool_outside": bool(face.tool_outside)})
        attrs["side_faces"] = json.dumps(faces)
    return xr.Dataset(data, attrs=attrs)


def mesh_from_dataset(ds):
    """The Mesh or PrismMesh of a dataset written by :func:`mesh_dataset`."""
    names = json.loads(ds.attrs["node_sets"])
    node_sets = {n: ds[f"set_{n}"].values.astype(np.int64) for n in names}
    common = {"nodes": ds["nodes"].values, "elements": ds["elements"].values.astype(np.int64),
              "element_column": ds["element_column"].values.astype(np.int64), "node_sets": node_sets}
    if ds.attrs["geometry"] == "prismatic":
        from .fe3d.mesh import PrismMesh, WallNodes

        def strings(name):          # object arrays of str, as the mesher builds them
            return ds[name].values.astype(str).astype(object)

        walls = WallNodes(node=ds["wall_node"].values.astype(np.int64), kind=strings("wall_kind"),
                          normal=ds["wall_normal"].values, moves_with=strings("wall_moves_with"),
                          curve=ds["wall_curve"].values.astype(np.int64),
                          curve_names=tuple(json.loads(ds.attrs["curve_names"])))
        return PrismMesh(**common, walls=walls, min_scaled_jacobian=float(ds.attrs["min_scaled_jacobian"]),
                         area_fraction=float(ds.attrs["area_fraction"]), plane_nodes=ds["plane_nodes"].values,
                         plane_quads=ds["plane_quads"].values.astype(np.int64),
                         plane_region=ds["plane_region"].values.astype(np.int64),
                         node_plane=ds["node_plane"].values.astype(np.int64),
                         node_level=ds["node_level"].values.astype(np.int64), z_levels=ds["z_levels"].values,
                         numbering=str(ds.attrs["numbering"]))
    from .fe.mesh import Mesh, SideFace

    faces = tuple(SideFace(f["name"], f["punch"], float(f["r"]), tuple(f["z_range"]), bool(f["tool_outside"]),
                           ds[f"side_face_{k}"].values.astype(np.int64))
                  for k, f in enumerate(json.loads(ds.attrs["side_faces"])))
    return Mesh(**common, side_faces=faces)


def write_mesh_file(mesh, case_file, path) -> None:
    """mesh.nc of ``mesh``, built from ``case_file``, written atomically."""
    from .atomic_io import atomic_output

    with atomic_output(path) as tmp:
        mesh_dataset(mesh, sha256_of([case_file], names=False)).to_netcdf(tmp, engine="netcdf4")


def read_mesh_file(path, case_file):
    """The mesh in ``path``, checked to be built from ``case_file`` (raises MeshFileError)."""
    import xarray as xr

    try:
        with xr.open_dataset(path, engine="netcdf4") as ds:
            ds = ds.load()
    except (OSError, RuntimeError, ValueError) as exc:
        raise MeshFileError(f"{path}: not a readable mesh file ({exc}); rebuild it with "
                            f"python -m solver mesh {case_file} -o {path}") from None
    if ds.attrs.get("format") != MESH_FORMAT or "case_sha256" not in ds.attrs:
        raise MeshFileError(f"{path}: not a mesh file of this version (format {ds.attrs.get('format')!r}, "
                            f"expected {MESH_FORMAT}); rebuild it with python -m solver mesh {case_file} -o {path}")
    if ds.attrs["case_sha256"] != sha256_of([case_file], names=False):
        raise MeshFileError(f"{path}: built from another case file than {case_file} (its SHA-256 differs); "
                            f"rebuild it with python -m solver mesh {case_file} -o {path}")
    return mesh_from_dataset(ds)
