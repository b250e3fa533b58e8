"""The case of a prismatic part: an outline extruded along z, pressed by punches over its regions.

``geometry: prismatic`` in a case file (``solver.fe.case.load_case`` dispatches
here).  The keys shared with the axisymmetric case (material, columns without
``r``, friction, mesh, process, increments, time_limit_s) are read by the same
validator, so they mean the same and fail the same way; the geometry keys
(outline, holes, regions, mirror) by :mod:`solver.fe3d.geometry`.  Column k
presses region k.  Only the pressing step exists for prismatic parts so far.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..card import MaterialCard
from ..fe.case import (PROCESSES, STEPS, Column, Friction, Incrementation, MeshSpec, Punches, columns_dict,
                       friction_dict)
#: keys of a prismatic case
PRISM_KEYS = ("geometry", "material", "outline", "holes", "regions", "mirror", "columns", "friction", "mesh",
              "process", "steps", "increments", "time_limit_s")


@dataclass(frozen=True)
class PrismCase(Punches):
    """A prismatic part: ``geometry`` (:class:`solver.fe3d.geometry.PrismGeometry`) and one column
    (punch pair, fill and final z) per region; the rest as :class:`solver.fe.case.Case`."""

    material: MaterialCard
    geometry: object
    columns: tuple[Column, ...]
    friction: Friction
    mesh: MeshSpec
    process: str = "double"
    steps: tuple[str, ...] = ("pressing",)
    increments: Incrementation = Incrementation()
    time_limit_s: float | None = None
    source: str = "<inline>"
    die_top: float | None = None
    geometry_keys: str = "{}"        # the case's outline, holes, regions, mirror as given (JSON)
    structured: bool = False         # mesh.structured: transfinite quads on four-sided faces

    def to_dict(self) -> dict:
        """A plain mapping that ``load_case`` reads back to an equal case (material inlined)."""
        import json

        from ..fe.case import MAX_ELEMENTS

        mesh = {"size": self.mesh.size, **({"max_elements": self.mesh.max_elements}
                                           if self.mesh.max_elements != MAX_ELEMENTS else {}),
                **({"structured": True} if self.structured else {})}
        return {"geometry": "prismatic", **json.loads(self.geometry_keys), "material": self.material.to_dict(),
                "columns": columns_dict(self.columns), "friction": friction_dict(self.friction, self.core_rod),
                "mesh": mesh, "process": self.process, "steps": list(self.steps),
                "increments": self.increments.to_dict(), "time_limit_s": self.time_limit_s}

    @property
    def core_rod(self) -> bool:
        return bool(self.geometry.holes)

    @property
    def unloading(self) -> bool:
        return False

    def column_areas(self) -> list[float]:
        """Punch-face area (mm2) of each column's region in the modelled domain over the area fraction:
        the whole part's summed over the columns; 0 for a region a mirror plane maps onto another."""
        return [float(a) / self.geometry.area_fraction for a in self.geometry.region_areas()]

    def _volume(self, heights) -> float:
        areas = self.geometry.region_areas()
        return sum(a * h for a, h in zip(areas, heights)) / self.geometry.area_fraction

    @property
    def fill_volume(self) -> float:
        """Volume of the whole fill (every mirror image included), mm3."""
        return self._volume(c.fill_hi - c.fill_lo for c in self.columns)

    @property
    def final_volume(self) -> float:
        """Volume of the whole part at the end of pressing, mm3."""
        return self._volume(c.final_hi - c.final_lo for c in self.columns)


def _mirrored_columns_alike(v, geometry, columns) -> None:
    """A mirror plane maps region k onto region j: the model keeps one of them, so their columns must
    press alike (the other's was silently ignored, its forces reported as copies)."""
    from ..fe.case import columns_dict

    z = columns_dict(columns)
    for i, images in enumerate(geometry.region_images):
        for k, j in enumerate(images):
            if j != k and z[k] != z[j]:
                v.fail(f"columns[{max(j, k)}]", f"mirror[{i}] maps region {k} onto region {j}, so their columns "
                                                f"must move alike: columns[{k}] is {z[k]}, columns[{j}] {z[j]}")


def read_prism_case(v, data: dict) -> PrismCase:
    """Validate a prismatic case mapping with the axisymmetric case's validator ``v``."""
    from .geometry import read_geometry

    unknown = sorted(set(data) - set(PRISM_KEYS), key=str)
    if unknown:
        v.fail(str(unknown[0]), f"unknown key for a prismatic part; allowed keys are {', '.join(PRISM_KEYS)}")
    for k in ("material", "outline", "columns", "friction", "mesh"):
        if k not in data:
            v.fail(k, "is required")
    process = v.one_of("process", data.get("process", "double"), PROCESSES)
    value = data["columns"]
    if not isinstance(value, (list, tuple)) or not value:
        v.fail("columns", "must be a non-empty list of columns {fill, final}, one per region")
    columns = tuple(v.column(k, c, process, radial=False) for k, c in enumerate(value))
    geometry = read_geometry(data, len(columns), v.fail)
    _mirrored_columns_alike(v, geometry, columns)
    friction = v.friction(data["friction"])
    if not geometry.holes and "core_rod" in data["friction"]:
        v.fail("friction.core_rod", "given but the outline has no holes (core rods)")
    steps = data.get("steps", ["pressing"])
    if list(steps) != ["pressing"]:
        v.fail("steps", f"prismatic parts have the pressing step only so far (got {steps!r}); unloading and "
                        f"ejection ({', '.join(STEPS[1:])}) are simulated for axisymmetric parts")
    spec = v.mapping("mesh", data["mesh"], ("size", "max_elements", "structured"))
    if "size" not in spec:
        v.fail("mesh.size", "is required (target element size, mm)")
    from ..fe.case import MAX_ELEMENTS
    mesh = MeshSpec(v.number("mesh.size", spec["size"], 0.0, math.inf, lo_open=True, unit="mm"),
                    max_elements=v.integer("mesh.max_elements", spec.get("max_elements", MAX_ELEMENTS), 1, 10**9))
    v.levels(columns, mesh.size)
    limit = data.get("time_limit_s")
    if limit is not None:
        limit = v.number("time_limit_s", limit, 0.0, math.inf, lo_open=True, unit="s")
    import json
    keys = json.dumps({k: data[k] for k in ("outline", "holes", "regions", "mirror") if k in data}, sort_keys=True)
    material = v.material(data["material"])
    v.reachable(material, columns)
    return PrismCase(material=material, geometry=geometry, columns=columns,
                     friction=friction, mesh=mesh, process=process,
                     increments=v.increments(data.get("increments", {})), time_limit_s=limit, source=v.src,
                     geometry_keys=keys, structured=v.boolean("mesh.structured", spec.get("structured", False)))
