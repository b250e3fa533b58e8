"""Reading material-test CSV sheets (columns documented in docs/material-tests.md).

Every error names the file, the line (header = line 1) and the column.

| sheet      | required columns                                                           | optional |
|------------|----------------------------------------------------------------------------|----------|
| bars       | mass_g, length_mm, width_mm, thickness_mm, f_flexural_hz, f_torsional_hz   | group    |
| strength   | group, test (uniaxial or brazilian), load_N, diameter_mm, thickness_mm,     |          |
|            | density_g_cm3                                                              |          |
| isostatic  | pressure_MPa, density_g_cm3                                                |          |
| closed_die | axial_stress_MPa, density_g_cm3                                            |          |
"""
from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from . import ReductionError

SHEETS = {
    "bars": (("mass_g", "length_mm", "width_mm", "thickness_mm", "f_flexural_hz", "f_torsional_hz"),
             ("group",)),
    "strength": (("group", "test", "load_N", "diameter_mm", "thickness_mm", "density_g_cm3"), ()),
    "isostatic": (("pressure_MPa", "density_g_cm3"), ()),
    "closed_die": (("axial_stress_MPa", "density_g_cm3"), ()),
}
TEXT_COLUMNS = ("group", "test")
TESTS = ("uniaxial", "brazilian")


def read_sheet(path, kind: str) -> pd.DataFrame:
    """The sheet as a DataFrame with a ``line`` column (file line number); validated."""
    required, optional = SHEETS[kind]
    path = Path(path)
    try:
        frame = pd.read_csv(path, dtype=str, skipinitialspace=True, comment="#", encoding="utf-8-sig")
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise ReductionError(f"{path}: cannot read the {kind} sheet ({exc})") from None
    frame.columns = [c.strip() for c in frame.columns]
    missing = [c for c in required if c not in frame.columns]
    if missing:
        raise ReductionError(f"{path}: the {kind} sheet needs the column(s) {', '.join(missing)}"
                             f" (has {', '.join(frame.columns)})")
    unknown = [c for c in frame.columns if c not in required + optional]
    if unknown:
        raise ReductionError(f"{path}: unknown column(s) {', '.join(unknown)}; allowed:"
                             f" {', '.join(required + optional)}")
    if frame.empty:
        raise ReductionError(f"{path}: the {kind} sheet has no rows")
    # comment lines are skipped by pandas, so count physical lines for the messages
    lines = [i for i, text in enumerate(path.read_text().splitlines(), start=1)
             if text.strip() and not text.lstrip().startswith("#")][1:]
    frame.insert(0, "line", lines[: len(frame)])
    for col in frame.columns:
        if col == "line":
            continue
        if col in TEXT_COLUMNS:
            frame[col] = frame[col].fillna("").str.strip()
            bad = frame[frame[col] == ""]
            if len(bad):
                raise ReductionError(f"{path}: line {bad['line'].iloc[0]}: column {col} must not be blank")
            continue
        values = []
        for line, text in zip(frame["line"], frame[col]):
            try:
                v = float(text)
            except (TypeError, ValueError):
                raise ReductionError(f"{path}: line {line}: column {col} must be a number (got {text!r})") from None
            if not (math.isfinite(v) and v > 0):
                raise ReductionError(f"{path}: line {line}: column {col} must be positive, in (0, inf)"
                                     f" (got {v:g})")
            values.append(v)
        frame[col] = values
    if kind == "strength":
        bad = frame[~frame["test"].str.lower().isin(TESTS)]
        if len(bad):
            raise ReductionError(f"{path}: line {bad['line'].iloc[0]}: column test must be one of"
                                 f" {', '.join(TESTS)} (got {bad['test'].iloc[0]!r})")
        frame["test"] = frame["test"].str.lower()
    return frame
