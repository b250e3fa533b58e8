"""Material tests as calibration observables: read, simulate with the material-point driver, synthesise.

A lab-test sheet (CSV, one row per measured value; lines starting with ``#`` are comments)::

    test,preload_MPa,pressure_MPa,strain,quantity,value,sigma
    constant_p_shear,300,40,0.01,q_MPa,179.1,3.0
    triaxial,300,40,0.02,q_MPa,187.9,3.0

Every test starts with isostatic pre-compaction of loose powder to ``preload_MPa`` and
unloading to the hydrostatic pressure ``pressure_MPa``; then

- ``constant_p_shear``: simple shear at constant normal stresses -pressure_MPa (p constant) to the
  engineering shear strain ``strain``;
- ``triaxial``: axial compression at constant lateral stress -pressure_MPa (the confinement) by
  the axial strain ``strain`` (compression positive).

``quantity`` is what was measured at the end of the path: ``q_MPa``, the von Mises deviatoric
stress.  ``sigma`` is the measurement's standard deviation (same unit), > 0; ``value`` may be
left empty in a plan given to :func:`synthesise`.

Why these paths: at the end of die pressing every element of a part lies on the cap, where R and
alpha move every observable in nearly the same proportion (alpha about 5 times R).  A path
that unloads into the transition zone (p below pa, e.g. 40 MPa after 300 MPa) moves q with a
different proportion (about 7) or with alpha alone (p = 30 MPa), which separates them.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .csv_rows import number as _number
from .csv_rows import read_rows

KINDS = ("constant_p_shear", "triaxial")
QUANTITIES = ("q_MPa",)
COLUMNS = ("test", "preload_MPa", "pressure_MPa", "strain", "quantity", "value", "sigma")
#: increments of each path segment: preload, unload, test
STEPS = (100, 20, 200)
MAX_STRAIN = 0.2


class LabTestError(ValueError):
    """A bad lab-test sheet or a test the material point cannot follow; the message names the
    file, the line and the column (or the test)."""


@dataclass(frozen=True)
class LabTest:
    kind: str
    preload: float      # MPa
    pressure: float     # MPa
    strain: float       # -
    quantity: str
    value: float        # measured (NaN in a plan)
    sigma: float        # standard deviation of value
    line: int           # line in the sheet (header = 1)

    @property
    def label(self) -> str:
        return f"{self.kind} {self.preload:g}/{self.pressure:g} MPa at {self.strain:g}: {self.quantity}"


def read_lab_tests(path, require_values: bool = True) -> list[LabTest]:
    """Read and validate a lab-test sheet; with ``require_values`` every row needs a value."""
    tests = []
    for line, rec in read_rows(path, COLUMNS, "lab-test sheet", LabTestError):
        where = f"{path}, line {line}"

        def number(col, lo, hi, lo_open=False, empty_ok=False):
            return _number(rec, col, where, LabTestError, lo, hi, lo_open, empty_ok)

        kind = rec["test"]
        if kind not in KINDS:
            raise LabTestError(f"{path}, line {line}, column test: {kind!r} is not one of {', '.join(KINDS)}")
        if rec["quantity"] not in QUANTITIES:
            raise LabTestError(f"{path}, line {line}, column quantity: {rec['quantity']!r} is not one of "
                               f"{', '.join(QUANTITIES)}")
        preload = number("preload_MPa", 0.0, 5000.0, lo_open=True)
        pressure = number("pressure_MPa", 0.0, 5000.0)
        if not pressure < preload:
            raise LabTestError(f"{path}, line {line}, column pressure_MPa: {pressure:g} must be below "
                               f"preload_MPa ({preload:g}): the test unloads to it")
        strain = number("strain", 0.0, MAX_STRAIN, lo_open=True)
        value = number("value", 0.0, 5000.0, empty_ok=not require_values)
        sigma = number("sigma", 0.0, 5000.0, lo_open=True)
        tests.append(LabTest(kind, preload, pressure, strain, rec["quantity"], value, sigma, line))
    return tests


def _path(test: LabTest, pre_strain: float | None = None) -> list[dict]:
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


def simulate(card, tests) -> np.ndarray:
    """The simulated quantity (n,) of each test for a material card (solver.card.MaterialCard)."""
    from solver.driver import MaterialPointError, run_path

    out = np.empty(len(tests))
    for i, t in enumerate(tests):
        try:
            # the triaxial stage's axial target is total: it needs the pre-compaction's end strain
            start = float(run_path(card, _path(t))["ezz"].iloc[-1]) if t.kind == "triaxial" else 0.0
            frame = run_path(card, _path(t, start))
        except MaterialPointError as exc:
            raise LabTestError(f"lab test on line {t.line} ({t.label}): the material point cannot follow "
                               f"the path: {exc}") from None
        out[i] = float(frame["q"].iloc[-1])
    return out


def synthesise(card, tests, seed: int) -> list[LabTest]:
    """The tests measured on a virtual material (card): simulated values plus N(0, sigma) noise."""
    rng = np.random.default_rng(seed)
    sim = simulate(card, tests)
    noise = rng.normal(0.0, [t.sigma for t in tests])
    return [LabTest(t.kind, t.preload, t.pressure, t.strain, t.quantity, float(v), t.sigma, t.line)
            for t, v in zip(tests, sim + noise)]


def lab_measurement(tests) -> dict:
    """The Gauss-Newton ``lab`` block (values, sigma, labels) of measured tests."""
    return {"value": [t.value for t in tests], "sigma": [t.sigma for t in tests], "label": [t.label for t in tests]}


def write_lab_tests(tests, out) -> None:
    from .workflow_io import write_atomic

    rows = [",".join(COLUMNS)]
    rows += [f"{t.kind},{t.preload!r},{t.pressure!r},{t.strain!r},{t.quantity},{t.value!r},{t.sigma!r}"
             for t in tests]
    write_atomic(out, "\n".join(rows) + "\n")
