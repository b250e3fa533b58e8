"""The case file: geometry, process, tooling, mesh and incrementation of one compaction run.

``load_case(path_or_dict) -> Case`` reads a YAML case (format in ``docs/cases.md``),
validates every key and returns frozen dataclasses.  Every error is a
:class:`CaseError` (a :class:`solver.card.CardError`) whose message names the
file, the key and the allowed range.

Units: lengths mm, time is the step-time fraction of pressing (0 at fill, 1 at
the end of pressing), friction coefficients dimensionless, wall time s.

The section is a set of rectangular ``columns`` (radial bands, inner to
outer, touching), each pressed between its own lower and upper punch.  Punch
faces move linearly in time from ``fill`` to ``final`` unless a motion table
(``process: tables``) says otherwise.  Because the mesh's node sets are fixed,
the vertical order of neighbouring columns' punch faces must not change during
pressing (a side face may neither appear nor vanish); ``load_case`` checks it.
"""
from __future__ import annotations

import math
from dataclasses import asdict, astuple, dataclass
from pathlib import Path
import numpy as np

from ..card import CardError, MaterialCard, load_material, read_yaml
from ..validation import Range, Validator, is_number

PROCESSES = ("single", "double", "tables")
TOP_KEYS = ("geometry", "material", "columns", "core_rod", "friction", "mesh", "process", "unloading", "steps",
            "die_top", "increments", "time_limit_s")
#: the process steps, in the only order they can run: each needs the ones before it
STEPS = ("pressing", "unloading", "ejection")
#: the state each step ends in (the result's ``step`` names, calibration.compare.at)
STEP_STATE = {"pressing": "pressed", "unloading": "unloaded", "ejection": "ejected"}
#: step times of the ejection's push (the free part follows, 3 -> 4)
EJECTION_SPAN = (2.0, 3.0)
#: ejection ends with the part's bottom this fraction of its height above the die's top edge
EJECT_CLEARANCE = 0.02
COLUMN_KEYS = ("r", "fill", "final", "compression_ratio", "motion")
#: Two z values closer than this (mm) are the same level: faces flush, tables matching fill/final.
Z_TOL = 1.0e-9
#: Distinct punch-face levels at fill must be at least this many mesh sizes apart.
LEVEL_GAP = 0.05
#: Default of mesh.max_elements: a mesh.size typed in the wrong unit is refused before allocating.
MAX_ELEMENTS = 200_000
#: friction.elastic_slip above this fraction of an element is no longer a small regularisation of sticking
ELASTIC_SLIP_MAX = 0.1
#: default friction.elastic_slip: the slip of a sticking node at mu N, as a fraction of the contact
#: elements' average edge length (ABAQUS/Standard's default).  Exact stick chattered on the prismatic
#: lug (docs/solver-3d.md) and took the ring's unloading one stick-slip row per Newton re-solve
#: (docs/cases.md, "What the steps cost")
ELASTIC_SLIP = 0.005


class CaseError(CardError):
    """An invalid case file: the message names file, key and allowed range."""


# ---------------------------------------------------------------------------
# the dataclasses
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Motion:
    """A punch face's z (mm) over step time (0..1), piecewise linear; ``time[0] = 0``, ``time[-1] = 1``."""

    time: tuple[float, ...]
    z: tuple[float, ...]

    def __call__(self, t):
        return np.interp(t, self.time, self.z)


@dataclass(frozen=True)
class Column:
    """One radial band ``r0 <= r <= r1`` (mm) pressed between its lower and upper punch.

    ``fill_lo, fill_hi``: z of the lower/upper punch face at fill (mm);
    ``final_lo, final_hi``: at the end of pressing.  ``lower_motion`` /
    ``upper_motion``: None (linear in time from fill to final) or a
    :class:`Motion` table.
    """

    r0: float
    r1: float
    fill_lo: float
    fill_hi: float
    final_lo: float
    final_hi: float
    lower_motion: Motion | None = None
    upper_motion: Motion | None = None

    def lower_z(self, t):
        """z (mm) of the lower punch face at step time t (scalar or array, 0..1)."""
        return _face(t, self.fill_lo, self.final_lo, self.lower_motion)

    def upper_z(self, t):
        """z (mm) of the upper punch face at step time t (scalar or array, 0..1)."""
        return _face(t, self.fill_hi, self.final_hi, self.upper_motion)

    @property
    def compression_ratio(self) -> float:
        return (self.fill_hi - self.fill_lo) / (self.final_hi - self.final_lo)

    def breakpoints(self) -> tuple[float, ...]:
        """Step times where a face's velocity may change (0, 1 and the motion tables' times)."""
        times = {0.0, 1.0}
        for m in (self.lower_motion, self.upper_motion):
            if m is not None:
                times.update(m.time)
        return tuple(sorted(times))


def _face(t, z_fill, z_final, motion):
    if motion is not None:
        return motion(t)
    t = np.asarray(t, dtype=float)
    out = z_fill + (z_final - z_fill) * t
    return float(out) if out.ndim == 0 else out


@dataclass(frozen=True)
class FrictionTable:
    """Coulomb coefficient over relative density (linear, held constant outside the table)."""

    relative_density: tuple[float, ...]
    mu: tuple[float, ...]

    def __call__(self, rel):
        return np.interp(rel, self.relative_density, self.mu)


@dataclass(frozen=True)
class Friction:
    """Powder/tool friction.  ``die``, ``core_rod``, ``side`` (the side faces of
    neighbouring punches in multi-level parts; defaults to ``die``): a
    constant mu (float) or a :class:`FrictionTable`.  ``punch``: ``'tied'``
    or a constant mu on the punch faces.  ``elastic_slip``: the slip of a sticking node at
    mu N, as a fraction of the contact elements' average edge length (ABAQUS's elastic slip;
    0: exact stick), for the walls and a Coulomb punch face (a tied face holds exactly)."""

    die: float | FrictionTable
    core_rod: float | FrictionTable
    punch: str | float
    side: float | FrictionTable
    elastic_slip: float = ELASTIC_SLIP

    def mu(self, wall: str, relative_density):
        """mu of ``wall`` ('die', 'core_rod', 'side') at the given relative density (scalar or array)."""
        law = getattr(self, wall)
        if callable(law):
            return law(relative_density)
        return np.full(np.shape(relative_density), float(law)) if np.ndim(relative_density) else float(law)


@dataclass(frozen=True)
class MeshSpec:
    """Target element size (mm, fill configuration) and grading.

    ``grading_r`` / ``grading_z``: ratio of the element size at the middle of a
    band (a column's width, or a z segment between punch-face levels) to the
    size at its ends; 1 = uniform, > 1 refines toward walls, punch faces and corners.
    ``max_elements``: a larger mesh is refused when the case is read, before allocating.
    """

    size: float
    grading_r: float = 1.0
    grading_z: float = 1.0
    max_elements: int = MAX_ELEMENTS


@dataclass(frozen=True)
class Tolerances:
    """Newton convergence (ABAQUS/Standard's defaults): largest residual force over
    the time-averaged nodal force (``force``), largest displacement correction
    over the largest displacement increment (``displacement``)."""

    force: float = 5.0e-3
    displacement: float = 1.0e-2


@dataclass(frozen=True)
class StepIncrements:
    """The increment sizes of one step after pressing, in fractions of that step's time."""

    initial: float
    minimum: float
    maximum: float


@dataclass(frozen=True)
class Incrementation:
    """Automatic incrementation, in fractions of the pressing step time (0..1); ``unloading`` and
    ``ejection`` give those steps their own sizes (None: the pressing's minimum and maximum, starting
    at the maximum), as each ABAQUS step has its own."""

    initial: float = 0.01
    minimum: float = 1.0e-5
    maximum: float = 0.05
    max_increments: int = 1000
    max_newton: int = 12
    tolerances: Tolerances = Tolerances()
    unloading: StepIncrements | None = None
    ejection: StepIncrements | None = None

    def of_step(self, step: str) -> StepIncrements:
        """initial, minimum and maximum of ``step`` (pressing, unloading or ejection)."""
        if step not in ("unloading", "ejection"):
            return StepIncrements(self.initial, self.minimum, self.maximum)
        # a step after pressing starts at the largest increment: the unloading is nearly elastic and the
        # ejection's push up to the die's top edge a rigid slide (ring, 0.245 mm: 4 unloading increments
        # instead of 11, the results unchanged within the increment convergence; solve.py)
        return getattr(self, step) or StepIncrements(self.maximum, self.minimum, self.maximum)

    def to_dict(self) -> dict:
        return {k: v for k, v in asdict(self).items() if v is not None}


class Punches:
    """The punches of a case's ``columns``: column k is pressed by ``lower_k`` and ``upper_k``."""

    @property
    def punch_names(self) -> tuple[str, ...]:
        """Punches in canonical order: ``lower_0, upper_0, lower_1, upper_1, ...`` (mesh node
        sets are these names prefixed with ``punch_``)."""
        return tuple(f"{side}_{k}" for k in range(len(self.columns)) for side in ("lower", "upper"))

    def punch_z(self, name: str, t):
        """z (mm) of punch ``name`` (e.g. 'upper_0') at step time t."""
        side, k = name.split("_")
        col = self.columns[int(k)]
        return col.lower_z(t) if side == "lower" else col.upper_z(t)


def columns_dict(columns) -> list[dict]:
    """The z part of each column as a case file gives it (fill, final, motion tables)."""
    out = []
    for c in columns:
        d = {"fill": [c.fill_lo, c.fill_hi], "final": [c.final_lo, c.final_hi]}
        motion = {s: {"time": list(m.time), "z": list(m.z)}
                  for s, m in (("lower", c.lower_motion), ("upper", c.upper_motion)) if m is not None}
        if motion:
            d["motion"] = motion
        out.append(d)
    return out


def friction_dict(friction, core_rod: bool) -> dict:
    """``friction`` as a case file gives it (a solid part takes no core-rod friction)."""
    def law(v):
        if isinstance(v, FrictionTable):
            return {"relative_density": list(v.relative_density), "mu": list(v.mu)}
        return v

    out = {k: law(getattr(friction, k)) for k in ("die", "core_rod", "punch", "side")}
    if not core_rod:
        del out["core_rod"]
    out["elastic_slip"] = friction.elastic_slip
    return out


@dataclass(frozen=True)
class Case(Punches):
    material: MaterialCard
    columns: tuple[Column, ...]
    core_rod: bool
    friction: Friction
    mesh: MeshSpec
    process: str = "double"
    steps: tuple[str, ...] = ("pressing",)
    die_top: float | None = None       # z (mm) of the top edge of the die and core rod
    increments: Incrementation = Incrementation()
    time_limit_s: float | None = None
    source: str = "<inline>"

    @property
    def unloading(self) -> bool:
        """Whether the run goes on after pressing (unloading, and ejection if asked)."""
        return len(self.steps) > 1

    @property
    def ejection_travel(self) -> float:
        """How far every punch rises in the ejection (mm): the lowest lower punch face, where
        pressing left it, to ``EJECT_CLEARANCE`` of the part's height above the die top."""
        bottom = min(c.lower_z(1.0) for c in self.columns)
        height = max(c.final_hi - c.final_lo for c in self.columns)
        return self.die_top - bottom + EJECT_CLEARANCE * height

    def column_areas(self) -> list[float]:
        """Punch-face area (mm2) of each column: its annulus pi (r1^2 - r0^2)."""
        return [math.pi * (c.r1 ** 2 - c.r0 ** 2) for c in self.columns]

    @property
    def fill_volume(self) -> float:
        """Volume of the whole (360 degree) fill, mm3."""
        return sum(a * (c.fill_hi - c.fill_lo) for a, c in zip(self.column_areas(), self.columns))

    @property
    def final_volume(self) -> float:
        """Volume of the whole (360 degree) part at the end of pressing, mm3."""
        return sum(a * (c.final_hi - c.final_lo) for a, c in zip(self.column_areas(), self.columns))

    @property
    def part_density(self) -> float:
        """The mean density (g/cm3) of the most compacted column at the end of pressing."""
        return max(self.material.fill_density * c.compression_ratio for c in self.columns)

    def to_dict(self) -> dict:
        """A plain mapping that ``load_case`` reads back to an equal Case (material inlined)."""
        cols = [{"r": [c.r0, c.r1], **d} for c, d in zip(self.columns, columns_dict(self.columns))]
        return {"material": self.material.to_dict(), "columns": cols, "core_rod": self.core_rod,
                "friction": friction_dict(self.friction, self.core_rod), "mesh": {"size": self.mesh.size, "grading": {"r": self.mesh.grading_r,
                                                                              "z": self.mesh.grading_z},
                                          **({"max_elements": self.mesh.max_elements}
                                             if self.mesh.max_elements != MAX_ELEMENTS else {})},
                "process": self.process, "steps": list(self.steps),
                **({"die_top": self.die_top} if self.die_top is not None else {}),
                "increments": self.increments.to_dict(),
                "time_limit_s": self.time_limit_s}


# ---------------------------------------------------------------------------
# loading and validation
# ---------------------------------------------------------------------------
#: design parameters that are not material-card values: ``mu``, the Coulomb friction of every wall
#: (die, core rod and the side faces of neighbouring punches) as one constant; ``mu_scale``, a factor
#: on every wall's friction law as the case gives it (a constant or a table mu(rho) keeps its shape);
#: ``hardening_scale``, a factor on the hardening law's cap pressure pb(ev_pl) (a table's pb, or
#: 1/D of the exponential law ev_pl = W (1 - exp(-D pb)))
FRICTION_PARAMETERS = ("mu", "mu_scale")
DESIGN_PARAMETERS = FRICTION_PARAMETERS + ("hardening_scale",)
#: allowed range of the scale factors
SCALE_RANGE = (0.1, 10.0)


def divisions(length: float, size: float) -> int:
    """Number of elements of a band: ceil(length / size), at least 1."""
    return max(1, math.ceil(length / size - 1e-9))


def fill_levels(columns) -> list[float]:
    """The distinct punch-face levels at fill, ascending (mm)."""
    out: list[float] = []
    for z in sorted(v for c in columns for v in (c.fill_lo, c.fill_hi)):
        if not out or z - out[-1] > Z_TOL:
            out.append(z)
    return out


def element_count(columns, size: float) -> int:
    """Elements of the structured mesh of ``columns`` at element size ``size`` (solver.fe.mesh):
    per column, radial divisions times the axial divisions of the fill segments it spans."""
    levels = fill_levels(columns)
    n = 0
    for c in columns:
        axial = sum(divisions(b - a, size) for a, b in zip(levels, levels[1:])
                    if a >= c.fill_lo - Z_TOL and b <= c.fill_hi + Z_TOL)
        n += divisions(c.r1 - c.r0, size) * axial
    return n


def scaled_friction(law, factor: float):
    """A wall's friction law times ``factor`` (a constant, or a table whose mu values are scaled)."""
    if isinstance(law, FrictionTable):
        return FrictionTable(law.relative_density, tuple(factor * m for m in law.mu))
    return factor * float(law)


def scaled_hardening(law, factor: float):
    """The hardening law with its cap pressure pb(ev_pl) multiplied by ``factor``."""
    from ..card import HardeningExponential, HardeningTable

    if isinstance(law, HardeningExponential):
        return {"W": law.W, "D": law.D / factor}
    if isinstance(law, HardeningTable):
        return {"ev_pl": list(law.ev_pl), "pb": [factor * p for p in law.pb]}
    raise TypeError(f"unknown hardening law {type(law).__name__}")


def with_design_values(case, values):
    """The case at design values: card values (R, alpha, ...) replaced in its material, ``mu`` or
    ``mu_scale`` in its wall friction, ``hardening_scale`` in its hardening law; each re-validated.

    Values are numbers (text such as ``"0.5"`` or ``"nan"``, and booleans, are refused: a command
    line converts its text first); a CaseError names the design value and its allowed range, a
    card value's range is the card's (a CardError naming the card and key).
    """
    import dataclasses

    check = Validator(f"{case.source} (design values)", CaseError)
    values = dict(values)
    for name, value in values.items():
        if not is_number(value):
            check.fail(name, f"must be a number (got {value!r} of type {type(value).__name__})")
    if "mu" in values and "mu_scale" in values:
        raise CaseError(f"{case.source}: design values mu and mu_scale exclude each other (mu sets every "
                        "wall to one constant, mu_scale multiplies the case's laws)")
    scale_note = "(a factor on the case's law)"
    mat = {k: float(v) for k, v in values.items() if k not in DESIGN_PARAMETERS}
    if "hardening_scale" in values:
        f = check.number("hardening_scale", values["hardening_scale"], *SCALE_RANGE, note=scale_note)
        mat["hardening"] = scaled_hardening(case.material.hardening, f)
    out = dataclasses.replace(case, material=case.material.with_values(**mat)) if mat else case
    walls = ("die", "core_rod", "side")
    if "mu" in values:
        mu = check.number("mu", values["mu"], 0.0, 1.0, note="(Coulomb friction of every wall)")
        out = dataclasses.replace(out, friction=dataclasses.replace(out.friction, **{w: mu for w in walls}))
    if "mu_scale" in values:
        f = check.number("mu_scale", values["mu_scale"], *SCALE_RANGE, note=scale_note)
        laws = {w: scaled_friction(getattr(out.friction, w), f) for w in walls}
        top = max(max(v.mu) if isinstance(v, FrictionTable) else v for v in laws.values())
        if top > 1.0:
            raise CaseError(f"{case.source}: design value mu_scale = {f:g} takes the wall friction to {top:g} "
                            "(above 1)")
        out = dataclasses.replace(out, friction=dataclasses.replace(out.friction, **laws))
    return out


def load_case(case: str | Path | dict, source: str | None = None) -> Case:
    """Read a case from a YAML path or a mapping, validate it, return a :class:`Case`.

    A material given by path is read relative to the case file's folder (for a
    mapping: relative to the current directory).
    """
    data, src = read_yaml(case, "case file", CaseError, source)
    base = Path(case).parent if isinstance(case, (str, Path)) else Path(".")
    if not isinstance(data, dict):
        raise CaseError(f"{src}: a case is a mapping of keys {', '.join(TOP_KEYS)}")
    if "geometry" in data:
        if data["geometry"] == "prismatic":
            from ..fe3d.case import read_prism_case
            return read_prism_case(_CaseValidator(src, base), data)
        if data["geometry"] != "axisymmetric":
            raise CaseError(f"{src}: key 'geometry': must be axisymmetric (the default: columns are radial "
                            f"bands) or prismatic (an outline extruded along z) (got {data['geometry']!r})")
        data = {k: v for k, v in data.items() if k != "geometry"}
    return _CaseValidator(src, base).case(data)


def _hardening_table_end(material: MaterialCard) -> float | None:
    """The plastic density (g/cm3) at the last point of a tabulated hardening (None for a law)."""
    ev = getattr(material.hardening, "ev_pl", None)
    return None if ev is None else material.plastic_density(ev[-1])


class _CaseValidator(Validator):
    """The case file's sections, on the shared checks of :mod:`solver.validation`; ``base``: the
    folder a material card path is relative to."""

    def __init__(self, source: str, base: Path):
        super().__init__(source, CaseError)
        self.base = base

    # ---- sections ---------------------------------------------------------
    def material(self, value) -> MaterialCard:
        if isinstance(value, str):
            path = Path(value)
            if not path.is_absolute():
                path = self.base / path
            if not path.is_file():
                self.fail("material", f"material card {str(path)!r} not found (a path relative to "
                                      f"the case file, or the card inline)")
            return load_material(path)
        if isinstance(value, dict):
            return load_material(value, source=f"{self.src} (material)")
        self.fail("material", f"must be a material card path or an inline card (got {value!r})")

    def reachable(self, material: MaterialCard, columns) -> None:
        """Each column's powder compressed to its smallest height (the faces' breakpoints: motions are
        piecewise linear) must stay below the card's theoretical density; a fill and final giving more
        cannot be pressed (the run fails late, its densities past the theoretical)."""
        table_end = _hardening_table_end(material)
        for k, c in enumerate(columns):
            times = c.breakpoints()
            heights = [float(c.upper_z(t) - c.lower_z(t)) for t in times]
            i = int(np.argmin(heights))
            ratio = (c.fill_hi - c.fill_lo) / heights[i]
            density = material.fill_density * ratio
            when = "at the end of pressing" if times[i] == 1.0 else f"at step time {times[i]:g}"
            if density >= material.theoretical_density:
                self.fail(f"columns[{k}]", f"its fill and final compress the powder {ratio:.4g} times {when} ("
                          f"{c.fill_hi - c.fill_lo:g} mm to {heights[i]:g} mm): from the card's fill density "
                          f"{material.fill_density:g} g/cm3 that is {density:.4g} g/cm3, at or above its theoretical "
                          f"density {material.theoretical_density:g} g/cm3")
            self._tables_reached(material, k, density / material.theoretical_density)
            self._stiff_enough(material, k, density)
            if table_end is not None and density > table_end:
                self.fail(f"columns[{k}]", f"presses the powder to a mean {density:.4g} g/cm3 {when}, past the end of "
                          f"the material card's hardening table (ev_pl {material.hardening.ev_pl[-1]:g}, plastic "
                          f"density {table_end:.4g} g/cm3 from the fill {material.fill_density:g} g/cm3 and ev_pl0 "
                          f"{material.ev_pl0:g}); beyond it pb is held constant and the powder compacts without "
                          f"resistance: extend the card's hardening table to the density the part reaches")

    def _stiff_enough(self, material: MaterialCard, k: int, density: float) -> None:
        """A compact's Young's modulus is far above the pressure that made it (the ring's 95 GPa
        against pb 481 MPa at 6.4 g/cm3, a tablet's some GPa against 150 MPa): E below pb at the
        part's density is E in GPa where MPa are asked (the run converges, at a punch pressure a
        thousand times too small)."""
        E = material.parameter("E", density)
        pb = material.pb_at_density(density)
        if E < pb:
            self.fail(f"columns[{k}]", f"the material card's E is {E:.4g} MPa at the part's mean density "
                      f"{density:.4g} g/cm3, below the cap pressure pb {pb:.4g} MPa that compacts the powder to "
                      "it: a compact's modulus is far above that; is E in GPa (the card's E is in MPa)?")

    def _tables_reached(self, material: MaterialCard, k: int, densest: float) -> None:
        """A card's table over relative density that starts above the densest relative density the part
        reaches would give every element its first value: a theoretical_density of another powder
        (an iron card's 7.85 with a tablet's fill of 0.4), or the table in other units."""
        from ..card import DENSITY_DEPENDENT

        for name in DENSITY_DEPENDENT:
            rel = getattr(getattr(material, name), "relative_density", None)
            if rel is not None and densest < rel[0]:
                self.fail(f"columns[{k}]", f"the part reaches a relative density of only {densest:.3g} (fill "
                          f"{material.fill_density:g} g/cm3 over the card's theoretical_density "
                          f"{material.theoretical_density:g} g/cm3, pressed), below where the card's table "
                          f"'{name}' starts ({rel[0]:g}): every element would take its first value; check the "
                          "card's theoretical_density")

    def friction_law(self, key, value):
        if isinstance(value, dict):
            return FrictionTable(*self.table(key, value, "relative_density", "mu", Range(0.0, 1.0), Range(0.0, 1.0)))
        return self.number(key, value, 0.0, 1.0)

    def friction(self, value) -> Friction:
        keys = ("die", "core_rod", "punch", "side", "elastic_slip")
        value = self.mapping("friction", value, keys)
        if "die" not in value:
            self.fail("friction.die", "is required (Coulomb mu in [0, 1] or a table over relative density)")
        die = self.friction_law("friction.die", value["die"])
        core = self.friction_law("friction.core_rod", value.get("core_rod", value["die"]))
        side = self.friction_law("friction.side", value.get("side", value["die"]))
        punch = value.get("punch", "tied")
        if punch != "tied":
            if isinstance(punch, str):
                self.fail("friction.punch", f"must be 'tied' or a Coulomb mu in [0, 1] (got {punch!r})")
            punch = self.number("friction.punch", punch, 0.0, 1.0)
        elastic_slip = self.number("friction.elastic_slip", value.get("elastic_slip", ELASTIC_SLIP), 0.0,
                                   ELASTIC_SLIP_MAX, note="(fraction of the contact elements' average edge "
                                                          "length; 0: exact stick)")
        return Friction(die, core, punch, side, elastic_slip)

    def mesh(self, value, columns) -> MeshSpec:
        value = self.mapping("mesh", value, ("size", "grading", "max_elements"))
        if "size" not in value:
            self.fail("mesh.size", "is required (target element size, mm)")
        size = self.number("mesh.size", value["size"], 0.0, math.inf, lo_open=True, unit="mm")
        r0, r1 = min(c.r0 for c in columns), max(c.r1 for c in columns)
        z0, z1 = min(c.fill_lo for c in columns), max(c.fill_hi for c in columns)
        if size > max(r1 - r0, z1 - z0):
            # before the checks that measure in element sizes (a level gap of 0.05 x mesh.size)
            self.fail("mesh.size", f"= {size:g} mm is larger than the part itself (r {r0:g} to {r1:g} mm, fill z "
                                   f"{z0:g} to {z1:g} mm): is the size in micrometres? (give mm)")
        limit = self.integer("mesh.max_elements", value.get("max_elements", MAX_ELEMENTS), 1, 10**9)
        n = element_count(columns, size)
        if n > limit:
            self.fail("mesh.size", f"= {size:g} mm gives {n} elements, more than mesh.max_elements = {limit} "
                                   "(is the size in mm? raise max_elements in the case's mesh if meant)")
        grading = value.get("grading", 1.0)
        if isinstance(grading, dict):
            grading = self.mapping("mesh.grading", grading, ("r", "z"))
            gr = self.number("mesh.grading.r", grading.get("r", 1.0), 1.0, 10.0)
            gz = self.number("mesh.grading.z", grading.get("z", 1.0), 1.0, 10.0)
        else:
            gr = gz = self.number("mesh.grading", grading, 1.0, 10.0)
        return MeshSpec(size, gr, gz, limit)

    def step_increments(self, key, value, default: StepIncrements) -> StepIncrements:
        """initial, minimum and maximum under ``key`` (fractions of the step's time)."""
        initial = self.number(f"{key}.initial", value.get("initial", default.initial), 0.0, 1.0, lo_open=True)
        maximum = self.number(f"{key}.maximum", value.get("maximum", default.maximum), 0.0, 1.0, lo_open=True)
        minimum = self.number(f"{key}.minimum", value.get("minimum", default.minimum), 0.0, initial,
                              lo_open=True, note=f"(at most {key}.initial)")
        if not minimum <= initial <= maximum:
            self.fail(key, f"needs minimum <= initial <= maximum (got {minimum:g}, {initial:g}, {maximum:g})")
        return StepIncrements(initial, minimum, maximum)

    def increments(self, value, steps=("pressing",)) -> Incrementation:
        d = Incrementation()
        value = self.mapping("increments", value, tuple(asdict(d)))
        initial, minimum, maximum = astuple(self.step_increments("increments", value, d.of_step("pressing")))
        after = {}
        for step in ("unloading", "ejection"):
            if step not in value:
                continue
            key = f"increments.{step}"
            if step not in steps:
                self.fail(key, f"the case has no {step} step (steps: {list(steps)})")
            own = self.mapping(key, value[step], ("initial", "minimum", "maximum"))
            after[step] = self.step_increments(key, own, StepIncrements(initial, minimum, maximum))
        max_inc = self.integer("increments.max_increments", value.get("max_increments", d.max_increments),
                               1, 10 ** 6)
        max_newton = self.integer("increments.max_newton", value.get("max_newton", d.max_newton), 1, 100)
        tol = self.mapping("increments.tolerances", value.get("tolerances", {}), ("force", "displacement"))
        tolerances = Tolerances(
            self.number("increments.tolerances.force", tol.get("force", d.tolerances.force), 0.0, 1.0,
                        lo_open=True),
            self.number("increments.tolerances.displacement",
                        tol.get("displacement", d.tolerances.displacement), 0.0, 1.0, lo_open=True))
        return Incrementation(initial, minimum, maximum, max_inc, max_newton, tolerances, **after)

    def motion(self, key, value) -> Motion:
        time, z = self.table(key, value, "time", "z", Range(0.0, 1.0), Range(unit="mm"), min_len=2)
        if time[0] != 0.0 or time[-1] != 1.0:
            self.fail(f"{key}.time", f"must run from 0 (fill) to 1 (end of pressing) (got {list(time)})")
        return Motion(time, z)

    def column(self, k, value, process, radial=True) -> Column:
        """Column k; ``radial=False`` (a prismatic part): its region is ``regions[k]``, so no ``r``
        (r0 = r1 = NaN)."""
        key = f"columns[{k}]"
        value = self.mapping(key, value, COLUMN_KEYS if radial else COLUMN_KEYS[1:])
        if not radial:
            r0 = r1 = math.nan
        elif "r" not in value:
            self.fail(f"{key}.r", "is required ([inner, outer] radius, mm)")
        else:
            r0, r1 = self.pair(f"{key}.r", value["r"], "mm", increasing=True)
            if r0 < 0:
                self.fail(f"{key}.r", f"radii must be >= 0 mm (got {r0:g})")
        motions = {}
        if "motion" in value:
            if process != "tables":
                self.fail(f"{key}.motion", f"motion tables need process: tables (got process: {process})")
            m = self.mapping(f"{key}.motion", value["motion"], ("lower", "upper"))
            motions = {s: self.motion(f"{key}.motion.{s}", m[s]) for s in m}
        if "final" in value:
            final = self.pair(f"{key}.final", value["final"], "mm", increasing=True)
        elif {"lower", "upper"} <= set(motions):
            final = (motions["lower"].z[-1], motions["upper"].z[-1])
        else:
            self.fail(f"{key}.final", "is required (z of the lower and upper punch faces at the end of "
                                      "pressing, mm)")
        if "fill" in value:
            if "compression_ratio" in value:
                self.fail(f"{key}.compression_ratio", "give either fill or compression_ratio, not both")
            fill = self.pair(f"{key}.fill", value["fill"], "mm", increasing=True)
        elif "compression_ratio" in value:
            cr = self.number(f"{key}.compression_ratio", value["compression_ratio"], 1.0, 10.0)
            h = cr * (final[1] - final[0])
            if process == "single":        # the lower punch stays put
                fill = (final[0], final[0] + h)
            elif process == "double":      # both punches travel equally: mid-height stays
                mid = 0.5 * (final[0] + final[1])
                fill = (mid - 0.5 * h, mid + 0.5 * h)
            else:
                self.fail(f"{key}.compression_ratio", "with process: tables give fill explicitly")
        else:
            self.fail(f"{key}.fill", "is required (z of the lower and upper punch faces at fill, mm), "
                                     "or give compression_ratio")
        for i, s in enumerate(("lower", "upper")):
            if s in motions:
                m = motions[s]
                if abs(m.z[0] - fill[i]) > Z_TOL or abs(m.z[-1] - final[i]) > Z_TOL:
                    self.fail(f"{key}.motion.{s}.z", f"must start at fill[{i}] = {fill[i]:g} mm and end at "
                                                     f"final[{i}] = {final[i]:g} mm (got {m.z[0]:g} ... "
                                                     f"{m.z[-1]:g})")
        if process == "single" and abs(final[0] - fill[0]) > Z_TOL:
            self.fail(f"{key}.final", f"single action keeps the lower punch at fill[0] = {fill[0]:g} mm "
                                      f"(got final[0] = {final[0]:g}); use process: double or tables")
        if final[1] - final[0] > (fill[1] - fill[0]) * (1 + 1e-12):
            self.fail(f"{key}.final", f"final height {final[1] - final[0]:g} mm exceeds the fill height "
                                      f"{fill[1] - fill[0]:g} mm (compaction only)")
        col = Column(r0, r1, fill[0], fill[1], final[0], final[1], motions.get("lower"), motions.get("upper"))
        times = np.array(col.breakpoints())
        heights = col.upper_z(times) - col.lower_z(times)
        if np.any(heights <= 0):
            t = times[np.argmax(heights <= 0)]
            self.fail(f"{key}.motion", f"the punch faces meet or cross at time {t:g} (height must stay > 0)")
        return col

    def columns(self, value, process, core_rod) -> tuple[Column, ...]:
        if not isinstance(value, (list, tuple)) or not value:
            self.fail("columns", "must be a non-empty list of columns {r, fill, final}, inner to outer")
        cols = tuple(self.column(k, v, process) for k, v in enumerate(value))
        for k in range(1, len(cols)):
            if abs(cols[k].r0 - cols[k - 1].r1) > Z_TOL:
                self.fail(f"columns[{k}].r", f"columns must touch: r[0] must equal columns[{k - 1}].r[1] = "
                                             f"{cols[k - 1].r1:g} mm (got {cols[k].r0:g})")
        if core_rod and cols[0].r0 <= 0:
            self.fail("columns[0].r", f"with core_rod: true the inner radius must be > 0 mm (got "
                                      f"{cols[0].r0:g})")
        if not core_rod and cols[0].r0 != 0:
            self.fail("columns[0].r", f"a solid part (core_rod: false) starts at r = 0 mm (got "
                                      f"{cols[0].r0:g}); set core_rod: true for a bore")
        for k in range(1, len(cols)):
            self.neighbours(k, cols[k - 1], cols[k])
        return cols

    def neighbours(self, k, a: Column, b: Column):
        """Columns k-1 and k must overlap in z and keep the order of their punch faces at all times."""
        times = np.array(sorted(set(a.breakpoints()) | set(b.breakpoints())))
        overlap = np.minimum(a.upper_z(times), b.upper_z(times)) - np.maximum(a.lower_z(times), b.lower_z(times))
        if np.any(overlap <= Z_TOL):
            t = times[np.argmax(overlap <= Z_TOL)]
            self.fail(f"columns[{k}]", f"does not overlap columns[{k - 1}] in z at time {t:g} (neighbouring "
                                       f"columns must share part of their interface)")
        for s, face in (("lower", "lower_z"), ("upper", "upper_z")):
            diff = getattr(b, face)(times) - getattr(a, face)(times)
            sign = np.where(np.abs(diff) <= Z_TOL, 0, np.sign(diff))
            if np.any(sign != sign[0]):
                self.fail(f"columns[{k}]", f"its {s} punch face and that of columns[{k - 1}] change their "
                                           f"order during pressing (z difference {diff[0]:g} mm at fill, "
                                           f"{diff[-1]:g} at the end, checked at times {', '.join(f'{x:g}' for x in times)}); "
                                           f"faces must stay flush or keep their order")

    def levels(self, cols, size):
        """Distinct punch-face levels at fill closer than LEVEL_GAP x mesh.size would give slivers
        of elements (aspect ratio > 20): almost always faces meant to be flush."""
        faces = sorted((z, f"columns[{k}].fill[{i}]") for k, c in enumerate(cols)
                       for i, z in enumerate((c.fill_lo, c.fill_hi)))
        for (za, ka), (zb, kb) in zip(faces, faces[1:]):
            if Z_TOL < zb - za < LEVEL_GAP * size:
                self.fail(kb, f"= {zb:g} mm is {zb - za:.3g} mm from {ka} = {za:g} mm: make them equal "
                              f"(flush faces) or at least {LEVEL_GAP * size:g} mm ({LEVEL_GAP:g} x mesh.size) apart")

    def steps(self, data, columns):
        """(steps, die_top): the process steps (``unloading: true`` is [pressing, unloading])."""
        unloading = self.boolean("unloading", data.get("unloading", False))
        if "steps" in data and unloading:
            self.fail("unloading", "give steps only (unloading: true means steps: [pressing, unloading])")
        if "steps" not in data:
            steps = STEPS[:2] if unloading else STEPS[:1]
        else:
            value = data.get("steps", ["pressing"])
            if not isinstance(value, (list, tuple)) or not value or not all(isinstance(s, str) for s in value):
                self.fail("steps", f"must be a list of step names out of {', '.join(STEPS)} (got {value!r})")
            unknown = [s for s in value if s not in STEPS]
            if unknown:
                self.fail("steps", f"unknown step {unknown[0]!r}; the steps are {', '.join(STEPS)}")
            if list(value) != list(STEPS[:len(value)]):
                why = ("ejection needs unloading before it (the upper punches withdraw, then the lower ones "
                       "push the part out)" if "ejection" in value and "unloading" not in value else
                       "each step needs the ones before it")
                self.fail("steps", f"{list(value)} is not a possible order: {why}; allowed: [pressing], "
                                   "[pressing, unloading], [pressing, unloading, ejection]")
            steps = tuple(value)
        die_top = data.get("die_top")
        if die_top is not None:
            die_top = self.number("die_top", die_top, unit="mm")
            fill_top = max(c.fill_hi for c in columns)
            if die_top < fill_top - Z_TOL:
                self.fail("die_top", f"= {die_top:g} mm is below the top of the fill ({fill_top:g} mm): the die "
                                     "must hold the powder it is filled with")
        elif "ejection" in steps:
            self.fail("die_top", "is required with the ejection step: z (mm) of the die's top edge (and the core "
                                 "rod's), where the part leaves the die; at least the top of the fill")
        return steps, die_top

    def case(self, data: dict) -> Case:
        unknown = sorted(set(data) - set(TOP_KEYS), key=str)
        if unknown:
            prismatic = sorted(set(unknown) & {"outline", "holes", "regions", "mirror"})
            hint = (f" ({', '.join(prismatic)}: keys of a prismatic part, which needs 'geometry: prismatic'; "
                    "without it the case is axisymmetric)") if prismatic else ""
            self.fail(str(unknown[0]), f"unknown key; allowed keys are {', '.join(TOP_KEYS)}{hint}")
        for k in ("material", "columns", "friction", "mesh"):
            if k not in data:
                self.fail(k, "is required")
        process = self.one_of("process", data.get("process", "double"), PROCESSES)
        core_rod = self.boolean("core_rod", data.get("core_rod", False))
        columns = self.columns(data["columns"], process, core_rod)
        if process == "tables" and not any(c.lower_motion or c.upper_motion for c in columns):
            self.fail("process", "is 'tables' but no column has a motion table")
        friction = self.friction(data["friction"])
        if not core_rod and "core_rod" in data["friction"]:
            self.fail("friction.core_rod", "given but core_rod is false (a solid part has no core rod)")
        limit = data.get("time_limit_s")
        if limit is not None:
            limit = self.number("time_limit_s", limit, 0.0, math.inf, lo_open=True, unit="s")
        mesh = self.mesh(data["mesh"], columns)
        self.levels(columns, mesh.size)
        steps, die_top = self.steps(data, columns)
        material = self.material(data["material"])
        self.reachable(material, columns)
        return Case(material=material, columns=columns, core_rod=core_rod,
                    friction=friction, mesh=mesh, process=process,
                    steps=steps, die_top=die_top,
                    increments=self.increments(data.get("increments", {}), steps), time_limit_s=limit,
                    source=self.src)

