"""Small I/O helpers shared by the optimisers and the workflow scripts: JSON-plain data, strict
JSON files, figures written atomically and the run keys of design points (file checksums and the
solver build: ``solver.atomic_io.sha256_of``, ``solver.build``)."""
from __future__ import annotations

import json
import math
from collections.abc import Mapping

import numpy as np

from solver.atomic_io import write_text_atomic
from solver.validation import name_value_pairs


def to_builtins(obj, *, nonfinite_to_none: bool):
    """A copy of ``obj`` made of Python's dict, list, str, int, float, bool and None only.

    numpy scalars become Python numbers, arrays and tuples lists, mapping keys strings.
    ``nonfinite_to_none`` is the NaN policy: True turns NaN and infinities into None (JSON null)
    for files that must be strict JSON or YAML without .nan; False keeps them as floats, for
    results that are computed with further.  Other types raise ValueError.
    """
    def convert(v):
        if isinstance(v, Mapping):
            return {str(k): convert(x) for k, x in v.items()}
        if isinstance(v, np.ndarray):
            return convert(v.tolist())
        if isinstance(v, (list, tuple)):
            return [convert(x) for x in v]
        if v is None:
            return None
        if isinstance(v, (bool, np.bool_)):
            return bool(v)
        if isinstance(v, (int, np.integer)):
            return int(v)
        if isinstance(v, (float, np.floating)):
            return None if nonfinite_to_none and not math.isfinite(v) else float(v)
        if isinstance(v, str):
            return str(v)
        raise ValueError(f"value of type {type(v).__name__} cannot be stored (allowed: mappings, lists, "
                         "tuples, numpy arrays, str, bool, int, float, None and numpy scalars)")
    return convert(obj)


def write_json(path, obj) -> None:
    """Write ``obj`` (JSON-plain, finite) to ``path`` as strict JSON, atomically."""
    write_text_atomic(path, json.dumps(obj, indent=1, sort_keys=True, allow_nan=False) + "\n")


def point_string(values: dict) -> str:
    """Canonical run key of a design point: ``name=repr(value)`` sorted by name, joined by ``@``.

    Not commas: Snakemake splits the wildcards it hands to remote (e.g. SLURM) jobs on commas.
    """
    return "@".join(f"{n}={float(values[n])!r}" for n in sorted(values))


def parse_point(text: str) -> dict:
    """Inverse of :func:`point_string`."""
    pairs = name_value_pairs(text.split("@"), f"design point {text!r} (name=value pairs joined by '@'):")
    return {name: float(value) for name, value in pairs.items()}


#: the design values a truth field's attributes may carry (data/make_truth.py, solver results)
TRUTH_VALUES = ("R", "alpha", "mu", "d", "beta", "K", "mu_scale", "hardening_scale")


def measurement_source(measurement: dict | None) -> dict | None:
    """What a part's measured map is, for its record: ``{'kind': 'micrographs', 'manifest': ...}``, or
    ``{'kind': 'virtual experiment', 'truth': ..., 'truth_parameters': {...}}`` (the values read
    from the truth file's attributes where it has them), from a config's ``measurement`` mapping."""
    if measurement is None:
        return None
    if "manifest" in measurement:
        return {"kind": "micrographs", "manifest": measurement["manifest"]}
    demo = measurement.get("demo") or {}
    out = {"kind": "virtual experiment"}
    if "truth" in demo:
        import xarray as xr

        out["truth"] = demo["truth"]
        with xr.open_dataset(demo["truth"]) as ds:
            values = {k: float(ds.attrs[k]) for k in TRUTH_VALUES if k in ds.attrs}
    else:
        values = {k: float(v) for k, v in (demo.get("truth_parameters") or {}).items()}
    out["truth_parameters"] = values
    return out
