"""Material tests as calibration observables: read, simulate with the material-point driver, synthesise.

A lab-test sheet (CSV, one row per measured value; lines starting with ``#`` are comments) has
one format for every kind of test; a column a kind does not use is left empty (``0`` counts as
empty)::

    test,preload_MPa,pressure_MPa,strain,quantity,value,sigma
    constant_p_shear,300,40,0.01,q_MPa,179.1,3.0
    triaxial,300,40,0.02,q_MPa,187.9,3.0
    closed_die,,300,,radial_stress_MPa,219.7,4.0
    closed_die,,300,,density_g_cm3,5.41,0.02
    closed_die,,300,,residual_radial_stress_MPa,97.1,4.0
    brazilian,200,,,strength_MPa,33.1,1.5
    uniaxial,300,,,strength_MPa,62.0,2.0
    brazilian,,300,,strength_MPa,37.7,1.5

Kinds (stresses in MPa, compression positive in the sheet):

- ``constant_p_shear``, ``triaxial`` (preload_MPa, pressure_MPa, strain): isostatic
  pre-compaction of loose powder to ``preload_MPa``, unloading to the hydrostatic pressure
  ``pressure_MPa``, then simple shear at constant normal stresses -pressure_MPa (p constant) to
  the engineering shear strain ``strain``, or axial compression at the constant lateral stress
  -pressure_MPa by the axial strain ``strain``.  Quantity ``q_MPa``: the von Mises stress at the end.
- ``closed_die`` (pressure_MPa): frictionless (lubricated) closed-die compaction of the loose
  powder from its fill state, uniaxial strain along z (lateral strain zero), to the axial stress
  ``pressure_MPa``; then unloading of the axial stress to zero with the lateral strain still held.
  Quantities: ``radial_stress_MPa`` (the die-wall stress at the axial stress), ``density_g_cm3``
  (fill density x exp(-volumetric strain) at the axial stress), ``residual_radial_stress_MPa``
  (the die-wall stress after unloading).
- ``uniaxial``, ``brazilian`` (preload_MPa or pressure_MPa): a compact made by isostatic
  pre-compaction to ``preload_MPa`` and unloading to zero, or in a closed die (a tablet) to the
  axial stress ``pressure_MPa``, unloaded and released from the die wall; then a proportional
  stress path increased to its peak:
  uniaxial compression (sigma_z only) or the Brazilian disc's centre (sigma_x = +s, sigma_y = -3 s,
  plane stress).  Quantity ``strength_MPa``: the peak |sigma_z| (uniaxial) or s = sigma_t (Brazilian).
  A path whose stress ratio never meets the shear line (uniaxial with tan(beta) >= 3: the ring
  card's beta = 77.1 deg refuses the uniaxial row above) and a compact too weak for the test (its
  path reaches the compact's cap before the shear side) are refused, naming the line and column.

``sigma`` is the measurement's standard deviation (the quantity's unit), > 0; ``value`` may be
left empty in a plan given to :func:`synthesise`.  Pressures and preloads are at most
:data:`MAX_PRESSURE` MPa.  See docs/material-tests.md for the closed forms, the step counts and
which tests separate R from alpha.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np

from .csv_rows import number as _number
from .csv_rows import read_rows

KINDS = ("constant_p_shear", "triaxial", "closed_die", "uniaxial", "brazilian")
#: the quantities each kind measures
QUANTITIES = {
    "constant_p_shear": ("q_MPa",),
    "triaxial": ("q_MPa",),
    "closed_die": ("radial_stress_MPa", "density_g_cm3", "residual_radial_stress_MPa"),
    "uniaxial": ("strength_MPa",),
    "brazilian": ("strength_MPa",),
}
COLUMNS = ("test", "preload_MPa", "pressure_MPa", "strain", "quantity", "value", "sigma")
PATH_COLUMNS = ("preload_MPa", "pressure_MPa", "strain")
#: the path columns each kind uses; the others must be empty (or 0)
USES = {
    "constant_p_shear": PATH_COLUMNS,
    "triaxial": PATH_COLUMNS,
    "closed_die": ("pressure_MPa",),
    "uniaxial": ("preload_MPa", "pressure_MPa"),     # one of them: how the compact was made
    "brazilian": ("preload_MPa", "pressure_MPa"),
}
STRENGTH_KINDS = ("uniaxial", "brazilian")
#: increments of each path segment of the shear tests: preload, unload, test (doubling them moves q
#: by less than 0.01 MPa, a few thousandths of a triaxial cell's sigma: tests/test_labtests.py; the
#: profile-likelihood intervals simulate the tests some hundred times)
STEPS = (20, 4, 25)
MAX_STRAIN = 0.2
#: the largest pressure or preload of a sheet, MPa (beyond any die pressing or isostatic press)
MAX_PRESSURE = 2000.0
#: the largest stress value or sigma, MPa; density values and sigma at most MAX_DENSITY g/cm3
MAX_STRESS = 5000.0
MAX_DENSITY = 25.0
#: closed die: increments of loading and of unloading in the coarser of the two runs whose
#: Richardson extrapolation (2 f(2N) - f(N)) is the simulated value
DIE_STEPS = (32, 8)
#: strength tests: increments of the isostatic pre-compaction and of its unloading, increments
#: of each ramp of the peak search, its relative resolution and its first ramp's end (times the
#: shear-line strength at the compact's density)
STRENGTH_PRE_STEPS = (40, 8)
STRENGTH_RAMP = 40
STRENGTH_RTOL = 1.0e-6
STRENGTH_FIRST = 1.02
STRENGTH_MAX_RUNS = 12
#: a strength path that strains the compact by more than this (any normal strain) is refused
STRENGTH_MAX_STRAIN = 0.05
#: ratio of the shrinking increments that replay an elastic ray (above 1/2: see _strength)
STRENGTH_TAPER = 0.55
#: unit stress of each strength path (tension positive, MPa per MPa of strength)
STRENGTH_PATH = {"uniaxial": {"xx": 0.0, "yy": 0.0, "zz": -1.0},
                 "brazilian": {"xx": 1.0, "yy": -3.0, "zz": 0.0}}


class LabTestError(ValueError):
    """A bad lab-test sheet or a test the material point cannot follow; the message names the
    file, the line and the column (or the test)."""


@dataclass(frozen=True)
class LabTest:
    kind: str
    preload: float      # MPa (NaN where the kind does not use it)
    pressure: float     # MPa (NaN where the kind does not use it)
    strain: float       # - (NaN where the kind does not use it)
    quantity: str
    value: float        # measured (NaN in a plan)
    sigma: float        # standard deviation of value
    line: int           # line in the sheet (header = 1)
    source: str = ""    # the sheet's path ("" for a test made in code)

    @property
    def label(self) -> str:
        if self.kind == "closed_die":
            return f"closed_die to {self.pressure:g} MPa: {self.quantity}"
        if self.kind in STRENGTH_KINDS and self.die_pressed:
            return f"{self.kind} after a closed die to {self.pressure:g} MPa: {self.quantity}"
        if self.kind in STRENGTH_KINDS:
            return f"{self.kind} after {self.preload:g} MPa: {self.quantity}"
        return f"{self.kind} {self.preload:g}/{self.pressure:g} MPa at {self.strain:g}: {self.quantity}"

    @property
    def die_pressed(self) -> bool:
        """A strength test's compact made in a closed die (pressure_MPa, its axial stress), not by
        isostatic pre-compaction (preload_MPa)."""
        return self.kind in STRENGTH_KINDS and self.pressure == self.pressure

    @property
    def making_column(self) -> str:
        """The sheet's column of the pressure the test's compact was made at: the isostatic
        pre-compaction (shear tests, isostatic strength compacts) or the die's axial stress."""
        isostatic = self.kind in ("constant_p_shear", "triaxial") or (self.kind in STRENGTH_KINDS and not self.die_pressed)
        return "preload_MPa" if isostatic else "pressure_MPa"

    @property
    def making_pressure(self) -> float:
        """The pressure the test's compact was made at (MPa), the value of :attr:`making_column`."""
        return self.preload if self.making_column == "preload_MPa" else self.pressure

    @property
    def where(self) -> str:
        """'FILE, line N' (or 'lab test on line N' for a test made in code) for messages."""
        return f"{self.source}, line {self.line}" if self.source else f"lab test on line {self.line}"

    @property
    def path_key(self) -> tuple:
        """Tests with the same key share one simulated path (their quantities differ)."""
        return (self.kind,) + tuple(None if x != x else float(x) for x in (self.preload, self.pressure, self.strain))


def _empty_or_zero(text: str) -> bool:
    """An unused cell: empty, or a number equal to 0 (0, 0.00, 0e0)."""
    if text == "":
        return True
    try:
        return float(text) == 0.0
    except ValueError:
        return False


def _unused(rec, col, kind, where):
    """An unused path column: empty or 0, else an error naming it."""
    s = rec[col]
    if _empty_or_zero(s):
        return
    try:
        float(s)
    except ValueError:
        raise LabTestError(f"{where}, column {col}: {s!r} is not a number") from None
    uses = ", ".join(USES[kind])
    raise LabTestError(f"{where}, column {col}: {s} given, but a {kind} test does not use {col} "
                       f"(it uses {uses}); leave the cell empty")


def read_lab_tests(path, require_values: bool = True) -> list[LabTest]:
    """Read and validate a lab-test sheet; with ``require_values`` every row needs a value."""
    tests = []
    for line, rec in read_rows(path, COLUMNS, "lab-test sheet", LabTestError):
        where = f"{path}, line {line}"

        def number(col, lo, hi, lo_open=False, empty_ok=False, hint=""):
            try:
                return _number(rec, col, where, LabTestError, lo, hi, lo_open, empty_ok)
            except LabTestError as exc:
                raise LabTestError(f"{exc}{hint}") from None

        kind = rec["test"]
        if kind not in KINDS:
            raise LabTestError(f"{where}, column test: {kind!r} is not one of {', '.join(KINDS)}")
        quantity = rec["quantity"]
        if quantity not in QUANTITIES[kind]:
            others = [k for k in KINDS if quantity in QUANTITIES[k]]
            belongs = f"; {quantity} is measured by {', '.join(others)} tests" if others else ""
            raise LabTestError(f"{where}, column quantity: {quantity!r} is not a quantity of a {kind} test "
                               f"(its quantities: {', '.join(QUANTITIES[kind])}){belongs}")
        for col in PATH_COLUMNS:
            if col not in USES[kind]:
                _unused(rec, col, kind, where)
        bound = f" (MPa; {MAX_PRESSURE:g} MPa bounds any press)"
        preload = pressure = strain = math.nan
        if kind in ("constant_p_shear", "triaxial"):
            preload = number("preload_MPa", 0.0, MAX_PRESSURE, lo_open=True, hint=bound)
            pressure = number("pressure_MPa", 0.0, MAX_PRESSURE, hint=bound)
            if not pressure < preload:
                raise LabTestError(f"{where}, column pressure_MPa: {pressure:g} must be below "
                                   f"preload_MPa ({preload:g}): the test unloads to it")
            strain = number("strain", 0.0, MAX_STRAIN, lo_open=True)
        elif kind == "closed_die":
            pressure = number("pressure_MPa", 0.0, MAX_PRESSURE, lo_open=True,
                              hint=f" (the die's axial stress, MPa, compression positive; {MAX_PRESSURE:g} MPa "
                                   "bounds any die pressing)")
        else:
            given = [c for c in ("preload_MPa", "pressure_MPa") if not _empty_or_zero(rec[c])]
            if len(given) != 1:
                raise LabTestError(f"{where}, column preload_MPa: a {kind} test's compact is made by isostatic "
                                   "pre-compaction (preload_MPa) or in a closed die (pressure_MPa, the die's "
                                   f"axial stress, as a tablet): give exactly one (got {' and '.join(given) or 'neither'})")
            if given[0] == "preload_MPa":
                preload = number("preload_MPa", 0.0, MAX_PRESSURE, lo_open=True,
                                 hint=f" (the compact's isostatic pre-compaction, MPa; {MAX_PRESSURE:g} MPa bounds "
                                      "any isostatic press)")
            else:
                pressure = number("pressure_MPa", 0.0, MAX_PRESSURE, lo_open=True,
                                  hint=f" (the compaction pressure of the die-pressed compact, MPa; {MAX_PRESSURE:g} "
                                       "MPa bounds any die pressing)")
        if quantity == "density_g_cm3":
            units = f" (g/cm3; a density above {MAX_DENSITY:g} is in other units, e.g. kg/m3)"
            value = number("value", 0.0, MAX_DENSITY, lo_open=True, empty_ok=not require_values, hint=units)
            sigma = number("sigma", 0.0, MAX_DENSITY, lo_open=True, hint=units)
        elif kind in STRENGTH_KINDS:
            # a compact is far weaker than the pressure that made it (its shear line lies below the
            # cap): a strength above its preload is in other units, e.g. kPa
            made = preload if preload == preload else pressure
            units = (f" (MPa; a strength above the pressure the compact was made at, {made:g} MPa, is in other "
                     "units, e.g. kPa)")
            value = number("value", 0.0, made, empty_ok=not require_values, hint=units)
            sigma = number("sigma", 0.0, made, lo_open=True, hint=units)
        else:
            units = f" (MPa; a stress above {MAX_STRESS:g} is in other units, e.g. kPa)"
            value = number("value", 0.0, MAX_STRESS, empty_ok=not require_values, hint=units)
            sigma = number("sigma", 0.0, MAX_STRESS, lo_open=True, hint=units)
        tests.append(LabTest(kind, preload, pressure, strain, quantity, value, sigma, line, str(path)))
    return tests


# ---- the paths ---------------------------------------------------------------------------------
def _path(test: LabTest, pre_strain: float | None = None) -> list[dict]:
    """The shear tests' segments (pre-compaction and unloading only when pre_strain is None)."""
    P, p = test.preload, test.pressure
    iso = {"xx": -P, "yy": -P, "zz": -P}
    down = {"xx": -p, "yy": -p, "zz": -p}
    segs = [{"steps": STEPS[0], "stress": iso}, {"steps": STEPS[1], "stress": down}]
    if pre_strain is None:
        return segs
    if test.kind == "constant_p_shear":
        segs.append({"steps": STEPS[2], "strain": {"xy": test.strain / 2.0}, "stress": down})
    else:
        segs.append({"steps": STEPS[2], "strain": {"zz": pre_strain - test.strain},
                     "stress": {"xx": -p, "yy": -p}})
    return segs


def _shear_test(card, t) -> dict:
    from solver.driver import run_path

    # the triaxial stage's axial target is total: it needs the pre-compaction's end strain
    start = float(run_path(card, _path(t))["ezz"].iloc[-1]) if t.kind == "triaxial" else 0.0
    frame = run_path(card, _path(t, start))
    return {"q_MPa": float(frame["q"].iloc[-1])}


def _density(card, row) -> float:
    return card.fill_density * math.exp(-(float(row["exx"]) + float(row["eyy"]) + float(row["ezz"])))


def _closed_die_run(card, pressure, n_load, n_unload):
    """One die run: loading to the axial stress in n_load increments, unloading in n_unload;
    (values at the end of loading, residual radial stress or None, largest radial stress, MPa
    tension positive, during loading and at the end of unloading)."""
    from solver.driver import MaterialPointError, run_path

    segs = [{"steps": n_load, "stress": {"zz": -pressure}}, {"steps": n_unload, "stress": {"zz": 0.0}}]
    try:
        frame, failure = run_path(card, segs), None
    except MaterialPointError as exc:
        frame, failure = exc.completed, exc
        if len(frame) < n_load:
            raise
    load = frame.iloc[n_load - 1]
    out = {"radial_stress_MPa": -float(load["sxx"]), "density_g_cm3": _density(card, load)}
    tension = float(frame["sxx"].iloc[:n_load].max())
    residual = None if failure is not None else -float(frame["sxx"].iloc[-1])
    return out, residual, tension, failure


def _closed_die(card, t, want_residual: bool) -> dict:
    """The closed-die quantities: Richardson extrapolation of runs with N and 2N increments (their
    backward-Euler error is first order in the increment: it cancels to a few 1e-6)."""
    runs = [_closed_die_run(card, t.pressure, k * DIE_STEPS[0], k * DIE_STEPS[1]) for k in (1, 2)]
    tol = 1e-9 * t.pressure      # round-off of an exactly zero stress
    for out, residual, tension, failure in runs:
        if tension > tol:
            raise LabTestError(f"{t.where} ({t.label}): the radial stress turns tensile ({tension:.3g} MPa) during "
                               "loading: the powder would leave the frictionless die wall, so the lateral strain is "
                               "not zero (this happens for a small cap eccentricity R' = R/(1 + alpha - alpha/cos beta))")
    (a, ra, _, fa), (b, rb, _, fb) = runs
    res = {k: 2.0 * b[k] - a[k] for k in a}
    if want_residual:
        if fa is not None or fb is not None:
            raise LabTestError(f"{t.where} ({t.label}): the material point cannot follow the unloading with the "
                               f"lateral strain held: {fa or fb}")
        res["residual_radial_stress_MPa"] = 2.0 * rb - ra
        if min(ra, rb) < -tol:
            raise LabTestError(f"{t.where} ({t.label}): the residual radial stress is tensile "
                               f"({min(ra, rb):.3g} MPa): the compact would spring off the frictionless die wall")
    return res


def _unit_invariants(kind: str, K: float) -> tuple[float, float]:
    """(p, t) of the unit stress of a strength path (p compression positive; t of the model's
    deviatoric measure with flow-stress ratio K): the path is the ray (p, t) = s (p1, t1)."""
    from solver.material.surfaces import stress_invariants

    u = STRENGTH_PATH[kind]
    p, _, t = stress_invariants(np.array([u["xx"], u["yy"], u["zz"], 0.0, 0.0, 0.0]), float(K))
    return float(p), float(t)


def shear_line_strength(card, kind: str, density: float) -> float:
    """The strength of a strength path on the shear line Fs = t - p tan(beta) - d = 0 at density:
    d / (t1 - p1 tan beta) (uniaxial, any K: d / (1 - tan(beta)/3); Brazilian, K = 1:
    d / (sqrt(13) - 2 tan(beta)/3)); inf where the ray never meets the line (t1/p1 <= tan beta)."""
    p1, t1 = _unit_invariants(kind, card.K)
    d = card.parameter("d", density)
    slope = t1 - p1 * math.tan(math.radians(card.parameter("beta", density)))
    return d / slope if slope > 0.0 else math.inf


def _cannot_fail(t, card, density) -> str:
    p1, t1 = _unit_invariants(t.kind, card.K)
    beta = card.parameter("beta", density)
    return (f"{t.where}, column test: a {t.kind} test cannot fail on the shear surface of this card: its stress "
            f"path t = {t1 / p1:.4g} p never meets the shear line t = d + p tan(beta), since tan(beta) = "
            f"{math.tan(math.radians(beta)):.4g} >= {t1 / p1:.4g} (beta = {beta:g} deg at the compact's density "
            f"{density:.4g} g/cm3); it ends on the cap (hardening, or at the cap's corner at a height set by alpha "
            f"alone), so there is no shear strength to compare (a {t.kind} test needs tan(beta) < {t1 / p1:.4g}, "
            f"beta < {math.degrees(math.atan(t1 / p1)):.2f} deg)")


def check_lab_tests(tests, card) -> None:
    """Refuse, without simulating (for a check before any work): a test whose compact is made below
    the card's initial cap pressure (loose fill; a pressure in other units), a compact's density
    outside the card's fill to theoretical density, and a strength test that fails on the
    card's shear side at no density from fill to theoretical: its path never meets the shear line
    (t1/p1 <= tan beta), or its compact, pre-compacted to pb = preload_MPa, is too weak (pa below
    the corner's, :func:`corner_pa`).  The simulation decides the cases between."""
    densities = np.linspace(card.fill_density, card.theoretical_density, 33)
    pb0 = card.pb(card.ev_pl0)
    for t in tests:
        # a compact is made at a pressure that compacts the powder: below the card's initial cap it is
        # loose fill (a pressure in GPa or kN read as MPa)
        if t.making_pressure < pb0:
            raise LabTestError(f"{t.where}, column {t.making_column}: {t.making_pressure:g} MPa is below the card's initial cap pressure "
                               f"{pb0:.4g} MPa (pb at ev_pl0 = {card.ev_pl0:g}): it would not compact the powder; "
                               "give the pressure in MPa (is it in GPa or kN?)")
        if t.quantity == "density_g_cm3" and t.value == t.value and not (
                card.fill_density <= t.value <= card.theoretical_density):
            raise LabTestError(f"{t.where}, column value: a compact's density of {t.value:g} g/cm3 lies outside the "
                               f"card's fill {card.fill_density:g} to theoretical {card.theoretical_density:g} "
                               "g/cm3 (a relative density, or other units? give g/cm3)")
    for t in tests:
        if t.kind not in STRENGTH_KINDS:
            continue
        if all(math.isinf(shear_line_strength(card, t.kind, r)) for r in densities):
            raise LabTestError(_cannot_fail(t, card, card.fill_density))
        # a die-pressed compact's pb is below the die's axial stress: that bound refuses only the impossible
        pb = max(t.making_pressure, pb0)
        margins = []
        for r in densities:
            row = {"exx": -math.log(r / card.fill_density), "eyy": 0.0, "ezz": 0.0, "pb": pb}
            pa = _cap_state(card, row)[0]
            margins.append(pa - corner_pa(card, t.kind, row))
        if max(margins) < 0.0:
            raise LabTestError(f"{t.where}, column {t.making_column}: a compact "
                               f"pre-compacted to {t.making_pressure:g} MPa is too "
                               f"weak for a {t.kind} test with this card at any density: its stress path reaches the "
                               f"compact's cap before the shear side (see the simulation's message for the preload "
                               f"it needs)")


def _hold(row) -> dict:
    """A one-increment segment holding the normal strains where they are: the next
    stress-controlled segment then starts from a zero predictor (the driver extrapolates the
    last increment, which near a limit surface would start Newton outside it)."""
    return {"steps": 1, "strain": {c: float(row[f"e{c}"]) for c in ("xx", "yy", "zz")}}


def _cap_state(card, row):
    """(pa, c, d, tan beta, R) of the state of ``row``: pa = (pb - R d) / (1 + R tan beta) and the
    cap's corner height factor c = 1 + alpha - alpha / cos(beta) (Fc at p = pa: t = c (d + pa tan beta))."""
    rho = _density(card, row)
    d, R = card.parameter("d", rho), card.parameter("R", rho)
    beta = math.radians(card.parameter("beta", rho))
    tb = math.tan(beta)
    pa = (float(row["pb"]) - R * d) / (1.0 + R * tb)
    return pa, 1.0 + card.alpha - card.alpha / math.cos(beta), d, tb, R


def corner_pa(card, kind: str, row) -> float:
    """The smallest pa for which the strength path leaves the elastic domain on its shear side: the
    ray t = k p (k = t1/p1) passes p = pa above the cap's corner, k pa > c (d + pa tan beta), i.e.
    pa > c d / (k - c tan beta) (inf where k <= c tan beta: every compact yields on its cap)."""
    p1, t1 = _unit_invariants(kind, card.K)
    _, c, d, tb, _ = _cap_state(card, row)
    k = t1 / p1
    return c * d / (k - c * tb) if k > c * tb else math.inf


def _peak_surface(card, kind, s, row) -> str:
    """Where the peak (p, t) = s (p1, t1) lies for the state of ``row``: 'shear' (left of the
    transition arc's tangent point), 'transition' (between it and pa) or 'cap' (right of pa)."""
    pa, _, d, tb, _ = _cap_state(card, row)
    p_tangent = pa - card.alpha * (d + pa * tb) * math.sin(math.atan(tb))
    p = s * _unit_invariants(kind, card.K)[0]
    return "shear" if p <= p_tangent else ("transition" if p < pa else "cap")


def _strength(card, t) -> dict:
    """The peak s of the strength path: isostatic pre-compaction, unloading, then the
    stress-controlled ray ramped until the driver can no longer follow it (perfect plasticity on
    the shear line, softening on the transition arc, the end of the cap's hardening at its corner
    p = pa: no admissible stress beyond).

    Search: a ramp of STRENGTH_RAMP increments to STRENGTH_FIRST x the shear-line strength; each
    next run goes back to the last admissible stress ``lo`` and ramps on from there to the first
    inadmissible one ``hi`` in STRENGTH_RAMP increments, until hi - lo is below STRENGTH_RTOL of
    the strength; the strength is (lo + hi) / 2.  While the ray is elastic, a run reaches ``lo``
    by increments shrinking geometrically (ratio STRENGTH_TAPER) down to the ramp's: the
    driver's first guess of each increment (the last one) then stays below ``lo`` although the
    elastic stiffness grows with the density, so Newton starts from an admissible stress, and an
    elastic stress is reached exactly whatever the increments.  Once the ray has yielded on the
    cap, a run repeats the last run's increments up to ``lo`` instead (bit for bit: near the cap's
    corner the hardening vanishes and other increments might not be followed)."""
    from solver.driver import MaterialPointError, run_path

    P = t.making_pressure
    if t.die_pressed:
        # a tablet: closed-die compaction to the axial stress (lateral strains held), its unloading,
        # then the die wall's release (ejection without friction): a compact free of stress
        pre = [{"steps": DIE_STEPS[0], "stress": {"zz": -P}}, {"steps": DIE_STEPS[1], "stress": {"zz": 0.0}},
               {"steps": STRENGTH_PRE_STEPS[1], "stress": {"xx": 0.0, "yy": 0.0, "zz": 0.0}}]
    else:
        pre = [{"steps": STRENGTH_PRE_STEPS[0], "stress": {"xx": -P, "yy": -P, "zz": -P}},
               {"steps": STRENGTH_PRE_STEPS[1], "stress": {"xx": 0.0, "yy": 0.0, "zz": 0.0}}]
    try:
        compact = run_path(card, pre).iloc[-1]
    except MaterialPointError as exc:
        raise LabTestError(f"{t.where} ({t.label}): the compact cannot be made with this card: {exc}") from None
    density = _density(card, compact)
    if card.parameter("d", density) <= 0.0:
        raise LabTestError(f"{t.where} ({t.label}): the card's cohesion d is 0 at the compact's density "
                           f"{density:.4g} g/cm3: a cohesionless compact has no {t.kind} strength")
    s_line = shear_line_strength(card, t.kind, density)
    if math.isinf(s_line):
        raise LabTestError(_cannot_fail(t, card, density))
    pa, _, d, tb, R = _cap_state(card, compact)
    pa_min = corner_pa(card, t.kind, compact)
    if pa < pa_min:
        need = pa_min + R * (d + pa_min * tb)     # the isostatic preload = pb that puts pa there
        raise LabTestError(
            f"{t.where}, column {t.making_column}: a compact pre-compacted to {P:g} MPa is too weak for a {t.kind} test "
            f"with this card: its stress path reaches the compact's cap (pa = {pa:.4g} MPa) before the shear side, "
            f"so the test would compact and distort it further (tens of % strain before the cap's corner stops "
            f"it) instead of breaking it; the path leaves on the shear side only for pa above {pa_min:.4g} MPa, "
            + (f"a cap pressure pb above {need:.4g} MPa (a higher compaction pressure)" if t.die_pressed
               else f"a preload above {need:.4g} MPa"))
    pre.append(_hold(compact))   # the ray's first increment starts from a zero guess
    n_pre = sum(s["steps"] for s in pre)

    def ray(s):
        return {"steps": 1, "stress": {c: s * v for c, v in STRENGTH_PATH[t.kind].items()}}

    n, g = STRENGTH_RAMP, STRENGTH_TAPER
    lo, hi = 0.0, STRENGTH_FIRST * s_line
    history, last, on_cap = [], compact, False     # one-increment segments reaching lo, its state
    for _ in range(STRENGTH_MAX_RUNS):
        if lo == 0.0:
            reach, levels = [], []
        elif on_cap:
            reach = history + [(lo, _hold(last))]
            levels = [s for s, _ in reach]
            reach = [seg for _, seg in reach]
        else:
            k = 1 + max(0, math.ceil(math.log((hi - lo) / n / (lo * (1.0 - g))) / math.log(g)))
            levels = [lo * (1.0 - g ** i) for i in range(1, k + 1)]
            reach = [ray(s) for s in levels]
        start = levels[-1] if levels else 0.0
        levels += [start + (hi - start) * i / n for i in range(1, n)] + [hi]
        post = reach + [ray(s) for s in levels[len(reach):]]
        try:
            frame, failure = run_path(card, pre + post), None
        except MaterialPointError as exc:
            frame, failure = exc.completed, exc
            if len(frame) < n_pre:
                raise
            if "theoretical_density" in str(exc):
                raise LabTestError(f"{t.where} ({t.label}): the path densifies to theoretical density on the cap "
                                   f"before it fails: no strength (the path stays below the shear line)") from None
        m = len(frame) - n_pre           # admissible increments after the pre-compaction
        strain = np.abs(frame[["exx", "eyy", "ezz"]].to_numpy()[n_pre:] -
                        [float(compact[c]) for c in ("exx", "eyy", "ezz")]).max(initial=0.0)
        if strain > STRENGTH_MAX_STRAIN:
            raise LabTestError(f"{t.where} ({t.label}): the compact deforms by {strain:.3g} (strain) before its peak "
                               f"(the path yields on its cap): not a strength test")
        on_cap = on_cap or bool((frame["surface"].iloc[n_pre:] == "cap").any())
        if m > 0:
            last = frame.iloc[-1]
        history = list(zip(levels[:m], post[:m]))
        lo = levels[m - 1] if m > 0 else 0.0
        if failure is None:
            hi = lo + (hi - start)
            continue
        hi = levels[m]
        if hi - lo <= STRENGTH_RTOL * hi:
            s = 0.5 * (lo + hi)
            return {"strength_MPa": s, "surface": _peak_surface(card, t.kind, s, last),
                    "yielded_on_cap": on_cap, "compact_density_g_cm3": density}
        if lo > 3.0 * s_line:
            break
    raise LabTestError(f"{t.where} ({t.label}): the path does not reach a peak (it reached {lo:.4g} MPa, "
                       f"the shear-line strength is {s_line:.4g} MPa): it keeps hardening on the cap")


def _simulate_one(card, t, want: set) -> dict:
    if t.kind == "closed_die":
        return _closed_die(card, t, "residual_radial_stress_MPa" in want)
    if t.kind in STRENGTH_KINDS:
        return _strength(card, t)
    return _shear_test(card, t)


def simulate_details(card, tests) -> list[dict]:
    """For each test, the simulated quantities of its path (a dict with its ``quantity`` and, for
    strength tests, ``surface`` (where the peak lies) and ``compact_density_g_cm3``); tests with
    the same path share one simulation."""
    from solver.driver import MaterialPointError

    want: dict[tuple, set] = {}
    for t in tests:
        want.setdefault(t.path_key, set()).add(t.quantity)
    cache: dict[tuple, dict] = {}
    out = []
    for t in tests:
        key = t.path_key
        if key not in cache:
            try:
                cache[key] = _simulate_one(card, t, want[key])
            except MaterialPointError as exc:
                raise LabTestError(f"{t.where} ({t.label}): the material point cannot follow the path: "
                                   f"{exc}") from None
            except ArithmeticError as exc:     # the material update itself failed (a solver defect)
                raise LabTestError(f"{t.where} ({t.label}): the material update failed on the path "
                                   f"({type(exc).__name__}: {exc})") from None
        out.append(cache[key])
    return out


def simulate(card, tests) -> np.ndarray:
    """The simulated quantity (n,) of each test for a material card (solver.card.MaterialCard)."""
    return np.array([d[t.quantity] for t, d in zip(tests, simulate_details(card, tests))], dtype=float)


def case_simulator(case, tests, fixed=None, strict=False):
    """point {name: value} -> the tests simulated on the FE case's material at the point (and the
    fixed values; design values such as mu allowed, solver.fe.case.with_design_values), or None
    where the material point cannot follow a path (strict: the LabTestError, which says why)."""
    from solver.fe.case import with_design_values

    fixed = dict(fixed or {})
    # the simulation is a pure function of the material card: the profile-likelihood intervals come
    # back to cards they have simulated, and points that differ only in wall friction share one
    # (45 of the default calibration record's 171 simulations were repeats)
    done: dict[str, np.ndarray | LabTestError] = {}

    def at(point):
        card = with_design_values(case, {**fixed, **point}).material
        key = json.dumps(card.to_dict(), sort_keys=True)
        if key not in done:
            try:
                done[key] = simulate(card, tests)
            except LabTestError as exc:
                done[key] = exc
        out = done[key]
        if isinstance(out, LabTestError):
            if strict:
                raise out
            return None
        return out.copy()
    return at


def synthesise(card, tests, seed: int) -> list[LabTest]:
    """The tests measured on a virtual material (card): simulated values plus N(0, sigma) noise."""
    rng = np.random.default_rng(seed)
    sim = simulate(card, tests)
    noise = rng.normal(0.0, [t.sigma for t in tests])
    return [LabTest(t.kind, t.preload, t.pressure, t.strain, t.quantity, float(v), t.sigma, t.line, t.source)
            for t, v in zip(tests, sim + noise)]


def lab_measurement(tests) -> dict:
    """The Gauss-Newton ``lab`` block (values, sigma, labels) of measured tests."""
    return {"value": [t.value for t in tests], "sigma": [t.sigma for t in tests], "label": [t.label for t in tests]}


def _cell(x: float) -> str:
    return "" if x != x else repr(x)


def write_lab_tests(tests, out) -> None:
    """Write tests as a sheet (unused columns and missing values empty; numbers exact)."""
    from solver.atomic_io import write_text_atomic

    rows = [",".join(COLUMNS)]
    rows += [",".join([t.kind, _cell(t.preload), _cell(t.pressure), _cell(t.strain), t.quantity,
                       _cell(t.value), repr(t.sigma)]) for t in tests]
    write_text_atomic(out, "\n".join(rows) + "\n")
