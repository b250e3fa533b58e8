"""An ABAQUS ``.dat`` element print of ``COORD, PEQC4`` -> the simulated-map dataset.

The deck requests it as (the seed's Table 9)::

    *El Print, elset=powder, frequency=99999
    COORD, PEQC4

and ABAQUS prints tables laid out as the seed's Table 10::

     ELEMENT  PT FOOT-     COORD1       COORD2       PEQC4
                   NOTE
         122   1       0.5899      -0.2744      -0.9277

The columns are read from each table's header, so their order does not matter.
The tables of the last increment printed are used (all element sets of it).
Several integration points of one element are averaged (the mean of the
Gauss points of a Q4 is its centroid for a parallelogram).  The result has the
names of the solver's result dataset: dimension ``element``; coordinates
``element`` (ABAQUS label), ``r`` = COORD1 and ``z`` = COORD2 converted to mm;
``ev_pl = -PEQC4`` (PEQC4 is negative in compaction; the sign is kept, so
dilation shows) and, when the fill density is given,
``density_pl = rho0 exp(ev_pl - ev_pl0)`` in g/cm3.  Axisymmetric sections only.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import xarray as xr

from solver.atomic_io import atomic_output

from .parse import DeckError

#: Length units of the deck -> factor to mm.
LENGTH_UNITS = {"mm": 1.0, "m": 1000.0, "cm": 10.0, "in": 25.4}

_HEADER = re.compile(r"^\s*ELEMENT\s+PT\s+FOOT-\s+(.*)$")
_STEP = re.compile(r"S\s*T\s*E\s*P\s+(\d+)")
_INCREMENT = re.compile(r"INCREMENT\s+(\d+)")
_ROW = re.compile(r"^\s*(\d+)\s+(\d+)\s+(?:([A-Za-z][\w-]*)\s+)?(\S.*)$")


def read_element_print(text: str, source: str = "<dat>") -> dict:
    """Rows of the last increment's COORD/PEQC4 tables: {'element', 'point', columns...} arrays."""
    step = increment = 0
    groups: dict[tuple[int, int], list] = {}
    columns = None
    header_line = 0
    for number, line in enumerate(text.splitlines(), start=1):
        m = _HEADER.match(line)
        if m:
            columns = m.group(1).split()
            header_line = number
            for need in ("COORD1", "COORD2", "PEQC4"):
                if need not in columns:
                    raise DeckError(f"{source}:{number}: the element print has no {need} column"
                                    f" (columns {', '.join(columns)}); request *El Print with COORD, PEQC4")
            if "COORD3" in columns:
                raise DeckError(f"{source}:{number}: COORD3 present: only axisymmetric sections are supported")
            continue
        if line.strip().startswith(("MAXIMUM", "MINIMUM", "ELEMENT", "NOTE", "ALL VALUES")) or not line.strip():
            if line.strip().startswith(("MAXIMUM", "MINIMUM")):
                columns = None  # the table is over
            continue
        sm, im = _STEP.search(line), _INCREMENT.search(line)
        if sm or im:  # a new step or increment: any open table is over
            if sm:
                step, increment = int(sm.group(1)), 0
            if im:
                increment = int(im.group(1))
            columns = None
            continue
        if columns is None:
            continue
        rm = _ROW.match(line)
        if not rm:
            columns = None
            continue
        values = rm.group(4).split()
        if len(values) != len(columns):
            raise DeckError(f"{source}:{number}: {len(values)} values for the {len(columns)} columns"
                            f" of the header on line {header_line}")
        try:
            floats = [float(v.replace("D", "E")) for v in values]
        except ValueError:
            raise DeckError(f"{source}:{number}: not a number among {values}") from None
        groups.setdefault((step, increment), []).append(
            (int(rm.group(1)), int(rm.group(2)), dict(zip(columns, floats))))
    if not groups:
        raise DeckError(f"{source}: no element print with COORD1, COORD2, PEQC4 found")
    rows = groups[max(groups)]
    out = {"element": np.array([r[0] for r in rows]), "point": np.array([r[1] for r in rows])}
    for col in ("COORD1", "COORD2", "PEQC4"):
        out[col] = np.array([r[2][col] for r in rows], float)
    out["step"], out["increment"] = max(groups)
    return out


def simulated_map(path, length_unit: str = "mm", fill_density: float | None = None,
                  ev_pl0: float = 0.0) -> xr.Dataset:
    """The dataset of one ``.dat`` file (see the module docstring)."""
    if length_unit not in LENGTH_UNITS:
        raise DeckError(f"length unit {length_unit!r} not one of {', '.join(LENGTH_UNITS)}")
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise DeckError(f"{path}: cannot read ({exc.strerror})") from None
    rows = read_element_print(text, str(path))
    labels, inverse = np.unique(rows["element"], return_inverse=True)
    count = np.bincount(inverse)

    def mean(col):
        return np.bincount(inverse, weights=rows[col]) / count

    scale = LENGTH_UNITS[length_unit]
    ev_pl = -mean("PEQC4")
    data = {"ev_pl": ("element", ev_pl, {"units": "1", "long_name": "volumetric inelastic strain, -PEQC4"})}
    if fill_density is not None:
        data["density_pl"] = ("element", fill_density * np.exp(ev_pl - ev_pl0),
                              {"units": "g/cm3", "long_name": "rho0 exp(ev_pl - ev_pl0)"})
    ds = xr.Dataset(
        data,
        coords={"element": ("element", labels, {"long_name": "ABAQUS element label"}),
                "r": ("element", mean("COORD1") * scale, {"units": "mm", "long_name": "radius, COORD1"}),
                "z": ("element", mean("COORD2") * scale, {"units": "mm", "long_name": "height, COORD2"})},
        attrs={"source": str(path), "producer": "capfit abaqus dat", "status": "ok",
               "step": int(rows["step"]), "increment": int(rows["increment"]),
               "deck_length_unit": length_unit, "points_per_element": int(count.max()),
               "ev_pl0": float(ev_pl0)},
    )
    return ds


def write_netcdf(ds: xr.Dataset, out) -> None:
    """Write to a temporary file beside ``out`` and rename (nothing half-written)."""
    with atomic_output(out, suffix=".tmp") as tmp:
        ds.to_netcdf(tmp)
