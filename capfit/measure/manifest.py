"""The photo manifest (CSV) and the registration of photo frames onto the part section.

Manifest columns (one row per photo): ``image`` (path relative to the manifest),
``specimen``, ``x``, ``y`` (photo centre, mm, the specimen's photo/stage frame),
``width``, ``height`` (photo size, mm); optional ``row``, ``col`` (grid position;
derived from x and y when absent) and ``mask`` (an image, bright where the
pixel is not powder).  Errors name the manifest, the row (CSV line) and the value.

The registration comes from the ``measurement:`` mapping of a case YAML
(docs/micrographs.md)::

    material: ring-material.yaml          # card path (relative to the case) or mapping
    measurement:
      theoretical_density: 7.85           # g/cm3; else taken from the material card
      tolerance: 0.05                     # mm, matching positions across specimens
      edges: {r: [7.35, 11.2], z: [7.75, 15.5]}   # the measured region of the section, mm
      symmetry: [z_min]                   # region boundaries that are symmetry lines
      exclude: {columns: 1, rows: 2}      # photos dropped next to physical edges
      axisymmetric: true                  # bulk-density comparison weighs photos by r
      specimens:
        A: {origin: [7.35, 15.5], axes: [1, -1], swap: false, bulk_density: 6.41}

A photo centre (x, y) maps to r = origin_r + axes[0] * x, z = origin_z + axes[1] * y
(with ``swap: true``, x runs along z and y along r).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from ..csv_rows import number as cell_number
from ..csv_rows import read_rows

REQUIRED_COLUMNS = ("image", "specimen", "x", "y", "width", "height")
OPTIONAL_COLUMNS = ("row", "col", "mask")
BOUNDARIES = ("r_min", "r_max", "z_min", "z_max")


class ManifestError(ValueError):
    """A bad manifest or measurement plan; the message names the file and row or key."""


@dataclass(frozen=True)
class Registration:
    """Photo frame -> section frame of one specimen: r, z in mm."""

    origin: tuple[float, float] = (0.0, 0.0)
    axes: tuple[int, int] = (1, 1)
    swap: bool = False
    bulk_density: float | None = None

    def to_section(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n,) r, (n,) z of photo centres (x, y)."""
        a, b = (y, x) if self.swap else (x, y)
        return self.origin[0] + self.axes[0] * np.asarray(a, float), self.origin[1] + self.axes[1] * np.asarray(b, float)

    def extent(self, width: np.ndarray, height: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n,) photo size along r and along z, mm."""
        return (height, width) if self.swap else (width, height)


@dataclass(frozen=True)
class Plan:
    """What the case file says about measuring: theoretical density (g/cm3), the
    tolerance (mm), the section region and which of its boundaries are symmetry
    lines, edge exclusion counts, per-specimen registrations (None: identity for
    any specimen, as with ``--theoretical-density``)."""

    theoretical_density: float
    tolerance: float = 0.05
    edges: dict | None = None  # {"r": (lo, hi), "z": (lo, hi)}
    symmetry: tuple[str, ...] = ()
    exclude_columns: int = 0
    exclude_rows: int = 0
    axisymmetric: bool = False
    specimens: dict[str, Registration] | None = None
    source: str = "<command line>"
    exclude_given: bool = False   # the case file gave measurement.exclude

    def registration(self, specimen: str) -> Registration:
        if self.specimens is None:
            return Registration()
        return self.specimens[specimen]

    def physical(self, boundary: str) -> bool:
        """Whether a region boundary (r_min, r_max, z_min, z_max) is a physical edge."""
        return self.edges is not None and boundary not in self.symmetry


def with_exclusion(plan: Plan, exclude: dict | None, given_as: str) -> Plan:
    """The plan with an edge exclusion from elsewhere (the workflow's config, ``given_as`` naming it):
    applied where the case file gives none and the plan has edges; the same one given twice is fine,
    two different ones are refused (one place decides which photos count)."""
    if exclude is None:
        return plan
    n_col, n_row = int(exclude["columns"]), int(exclude["rows"])
    if plan.exclude_given:
        if (n_col, n_row) != (plan.exclude_columns, plan.exclude_rows):
            raise ManifestError(
                f"{plan.source}: measurement.exclude {{columns: {plan.exclude_columns}, rows: {plan.exclude_rows}}} "
                f"and {given_as} {{columns: {n_col}, rows: {n_row}}} differ: give the edge exclusion in one "
                "place (or the same in both)")
        return plan
    if plan.edges is None:
        return plan            # no physical edges declared: nothing to exclude next to
    return replace(plan, exclude_columns=n_col, exclude_rows=n_row)


def read_plan(case_path: str | Path) -> Plan:
    """The measurement plan of a case YAML (see module docstring)."""
    from solver.card import CardError, load_material
    from solver.validation import Validator

    src = str(case_path)
    try:
        data = yaml.safe_load(Path(case_path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ManifestError(f"{src}: cannot read case file ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("measurement"), dict):
        raise ManifestError(f"{src}: no 'measurement:' mapping (see docs/micrographs.md)")
    v = Validator(src, ManifestError)
    known = ("theoretical_density", "tolerance", "edges", "symmetry", "exclude", "axisymmetric", "specimens")
    m = v.mapping("measurement", data["measurement"], known)
    rho = m.get("theoretical_density")
    if rho is None:
        card = data.get("material")
        if card is None:
            v.fail("measurement.theoretical_density", "is required when the case gives no material card to "
                                                      "take it from")
        if isinstance(card, str):
            card = Path(case_path).parent / card
        try:
            rho = load_material(card).theoretical_density
        except CardError as exc:
            raise ManifestError(f"{src}: material: {exc}") from None
    rho = v.number("measurement.theoretical_density", rho, 0.0, 30.0, lo_open=True, unit="g/cm3")
    tol = v.number("measurement.tolerance", m.get("tolerance", 0.05), 0.0, 10.0, lo_open=True, unit="mm")
    edges = None
    if "edges" in m:
        e = v.mapping("measurement.edges", m["edges"], ("r", "z"), "the measured region {r: [lo, hi], z: [lo, hi]}")
        for k in ("r", "z"):
            if k not in e:
                v.fail(f"measurement.edges.{k}", "is required ([lo, hi], mm)")
        edges = {k: v.pair(f"measurement.edges.{k}", e[k], "mm", increasing=True) for k in ("r", "z")}
    symmetry = m.get("symmetry", []) or []
    if not isinstance(symmetry, list) or any(s not in BOUNDARIES for s in symmetry):
        v.fail("measurement.symmetry", f"must be a list of {', '.join(BOUNDARIES)} (got {symmetry!r})")
    exclude = v.mapping("measurement.exclude", m.get("exclude", {}) or {}, ("columns", "rows"))
    n_col, n_row = (v.integer(f"measurement.exclude.{k}", exclude.get(k, 0), 0, 100) for k in ("columns", "rows"))
    if (n_col or n_row) and edges is None:
        v.fail("measurement.exclude", "edge exclusion needs measurement.edges")
    specs = m.get("specimens")
    if not isinstance(specs, dict) or not specs:
        v.fail("measurement.specimens", f"must be a mapping of specimen name -> {{origin, axes}} (got {specs!r})")
    regs = {}
    for name, reg in specs.items():
        key = f"measurement.specimens.{name}"
        reg = v.mapping(key, reg, ("origin", "axes", "swap", "bulk_density"))
        axes = reg.get("axes", [1, 1])
        if not isinstance(axes, list) or len(axes) != 2 or any(a not in (1, -1) or isinstance(a, bool) for a in axes):
            v.fail(f"{key}.axes", f"must be two entries, each 1 or -1 (got {axes!r})")
        bulk = reg.get("bulk_density")
        regs[str(name)] = Registration(
            origin=v.pair(f"{key}.origin", reg.get("origin", [0.0, 0.0]), "mm", names=("r", "z")), axes=tuple(axes),
            swap=v.boolean(f"{key}.swap", reg.get("swap", False)),
            bulk_density=None if bulk is None else v.number(f"{key}.bulk_density", bulk, 0.0, rho, lo_open=True,
                                                            unit="g/cm3", note="(at most theoretical_density)"))
    return Plan(theoretical_density=rho, tolerance=tol, edges=edges, symmetry=tuple(symmetry),
                exclude_columns=n_col, exclude_rows=n_row, exclude_given=bool(m.get("exclude")),
                axisymmetric=v.boolean("measurement.axisymmetric", m.get("axisymmetric", False)),
                specimens=regs, source=src)


def read_manifest(path: str | Path, plan: Plan, check_images: bool = True) -> pd.DataFrame:
    """Validated manifest with section-frame positions.

    Returns one row per photo: image (absolute path), mask (absolute path or ""),
    specimen, x, y, width, height (mm), row, col, r, z (mm, section centre),
    dr, dz (mm, photo size along r and z), line (CSV line number).  ``check_images=False``: the
    positions only; the image and mask files need not exist (the measurement plan).
    """
    src = str(path)
    rows = read_rows(path, REQUIRED_COLUMNS, "manifest", ManifestError, optional=OPTIONAL_COLUMNS, extra_ok=True,
                     rows_are="photos")
    lines = [line for line, _ in rows]      # the file's own lines (comments and blank lines skipped)
    df = pd.DataFrame([rec for _, rec in rows], dtype=str)
    base = Path(path).parent
    out = pd.DataFrame({"line": lines})
    for col in ("x", "y", "width", "height"):
        values = []
        for i, text in enumerate(df[col]):
            text = text.strip()
            if text == "":
                raise ManifestError(f"{src}: line {lines[i]}: missing {col}")
            size = col in ("width", "height")
            values.append(cell_number({col: text}, col, f"{src}: line {lines[i]}", ManifestError,
                                      0.0 if size else -math.inf, lo_open=size))
        out[col] = values
    out["specimen"] = [s.strip() for s in df["specimen"]]
    images, masks = [], []
    for i, (img, msk) in enumerate(zip(df["image"], df["mask"] if "mask" in df.columns else [""] * len(df))):
        if not img.strip():
            raise ManifestError(f"{src}: line {lines[i]}: missing image")
        if out["specimen"][i] == "":
            raise ManifestError(f"{src}: line {lines[i]}: missing specimen")
        for name, lst in ((img, images), (msk, masks)):
            if name.strip():
                p = (base / name.strip()).resolve()
                if check_images and not p.is_file():
                    raise ManifestError(f"{src}: line {lines[i]}: image file {name.strip()!r} not found (looked in {base})")
                lst.append(str(p))
            else:
                lst.append("")
    out["image"], out["mask"] = images, masks
    dup = out.duplicated("image", keep=False)
    if dup.any():
        lines = out.loc[dup, "line"].tolist()
        raise ManifestError(f"{src}: lines {lines}: the same image listed more than once")
    _section_positions(out, plan, src)
    _grid_indices(out, df, plan, src)
    return out


def _section_positions(out: pd.DataFrame, plan: Plan, src: str) -> None:
    r = np.empty(len(out))
    z = np.empty(len(out))
    dr = np.empty(len(out))
    dz = np.empty(len(out))
    for name, idx in out.groupby("specimen", sort=True).groups.items():
        if plan.specimens is not None and name not in plan.specimens:
            line = int(out.loc[idx[0], "line"])
            raise ManifestError(f"{src}: line {line}: specimen {name!r} has no registration in {plan.source} "
                                f"(known: {', '.join(sorted(plan.specimens))})")
        reg = plan.registration(name)
        sel = out.loc[idx]
        r[idx], z[idx] = reg.to_section(sel["x"].to_numpy(), sel["y"].to_numpy())
        dr[idx], dz[idx] = reg.extent(sel["width"].to_numpy(), sel["height"].to_numpy())
    out["r"], out["z"], out["dr"], out["dz"] = r, z, dr, dz
    if plan.edges is not None:
        tol = plan.tolerance
        for k in ("r", "z"):
            lo, hi = plan.edges[k]
            bad = (out[k] < lo - tol) | (out[k] > hi + tol)
            if bad.any():
                i = int(np.flatnonzero(bad.to_numpy())[0])
                raise ManifestError(
                    f"{src}: line {out['line'][i]}: photo centre {k}={out[k][i]:.4f} mm lies outside the section "
                    f"({k} in [{lo}, {hi}] mm, tolerance {tol} mm, {plan.source})")
    # one specimen, one photo per position
    from scipy.spatial import cKDTree   # here, not at the top: every optimiser step imports this module

    for name, sel in out.groupby("specimen", sort=True):
        pairs = cKDTree(np.c_[sel["r"], sel["z"]]).query_pairs(plan.tolerance, p=np.inf)
        if pairs:
            i, j = sorted(min(pairs))
            raise ManifestError(f"{src}: lines {sel['line'].iloc[i]} and {sel['line'].iloc[j]}: specimen {name!r} "
                                f"has two photos at the same position (within {plan.tolerance} mm)")


def cluster(values: np.ndarray, tol: float) -> np.ndarray:
    """(n,) int: index of each value's group of distinct positions (gaps > tol split), ascending."""
    values = np.asarray(values, float)
    order = np.argsort(values, kind="stable")
    group = np.concatenate([[0], np.cumsum(np.diff(values[order]) > tol)])
    out = np.empty(len(values), np.int64)
    out[order] = group
    return out


def _grid_indices(out: pd.DataFrame, df: pd.DataFrame, plan: Plan, src: str) -> None:
    given = [c for c in ("row", "col") if c in df.columns]
    if given and len(given) == 2 and all(t.strip() != "" for c in given for t in df[c]):
        for c in given:
            for i, t in enumerate(df[c]):
                if not t.strip().lstrip("-").isdigit():
                    raise ManifestError(f"{src}: line {out['line'][i]}: {c}={t!r} is not an integer")
            out[c] = [int(t) for t in df[c]]
        return
    if given and any(t.strip() != "" for c in given for t in df[c]):
        raise ManifestError(f"{src}: row and col must be both given on every line, or both left out")
    row = np.empty(len(out), np.int64)
    col = np.empty(len(out), np.int64)
    for _, idx in out.groupby("specimen", sort=True).groups.items():
        row[idx] = cluster(out.loc[idx, "y"].to_numpy(), plan.tolerance)
        col[idx] = cluster(out.loc[idx, "x"].to_numpy(), plan.tolerance)
    out["row"], out["col"] = row, col
