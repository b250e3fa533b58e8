"""Press records as calibration observables: punch force against punch travel.

A press record (CSV, one row per reading; lines starting with ``#`` are comments)::

    punch,displacement_mm,force_kN,sigma_kN
    upper_0,2.0,31.5,0.8
    upper_0,4.0,70.2,1.2

``punch`` is a punch name of the FE case (``lower_0``, ``upper_0``, ... as in result.nc's
``punch`` coordinate); ``displacement_mm`` the punch's travel from the fill position (> 0,
increasing within each punch); ``force_kN`` the compaction force the press measured (> 0) and
``sigma_kN`` its standard deviation (> 0).  The simulated force is the FE run's force history
of that punch during pressing, interpolated linearly at the record's displacements.

``punch`` may also be ``ejection`` (a case with the ejection step): ``displacement_mm`` is then the
ejection travel since the ejection began and ``force_kN`` the force of the lower punches pushing
the part out (their sum), which depends on the residual radial stress and the wall friction.

Noise: state what the load cell and the reading give.  The errors of a press record are
partly common to all its rows (a load-cell calibration error scales the whole curve), which
independent sigma do not describe: give few, well-separated readings with a sigma that
includes the calibration uncertainty rather than every sample of the record.

R and alpha move the punch forces in about the same proportion as the map (alpha about 5
times R): a press record sharpens what the map determines rather than separating them; the
die-wall friction moves it strongly.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solver.fe.case import EJECTION_SPAN

from .csv_rows import number as _number
from .csv_rows import read_rows

COLUMNS = ("punch", "displacement_mm", "force_kN", "sigma_kN")
#: the pseudo-punch of the ejection force (the lower punches together, during the ejection step)
EJECTION = "ejection"


class PressRecordError(ValueError):
    """A bad press record; the message names the file, the line and the column."""


@dataclass(frozen=True)
class Reading:
    punch: str
    displacement: float   # mm
    force: float          # kN (NaN in a plan)
    sigma: float          # kN
    line: int

    @property
    def label(self) -> str:
        return f"{self.punch} at {self.displacement:g} mm"


def read_press_record(path, punch_names=None, require_values: bool = True) -> list[Reading]:
    """Read and validate a press record; ``punch_names``: the FE case's punches (checked when given)."""
    out, last = [], {}
    for line, rec in read_rows(path, COLUMNS, "press record", PressRecordError, units="mm, kN"):
        where = f"{path}, line {line}"

        def number(col, empty_ok=False):
            return _number(rec, col, where, PressRecordError, lo=0.0, lo_open=True, empty_ok=empty_ok)

        punch = rec["punch"]
        if punch_names is not None and punch not in punch_names:
            raise PressRecordError(f"{path}, line {line}, column punch: {punch!r} is not a punch of the FE case; "
                                   f"allowed: {', '.join(punch_names)}")
        d = number("displacement_mm")
        if punch in last and not d > last[punch]:
            raise PressRecordError(f"{path}, line {line}, column displacement_mm: {d:g} does not increase "
                                   f"(previous reading of {punch}: {last[punch]:g} mm)")
        last[punch] = d
        out.append(Reading(punch, d, number("force_kN", empty_ok=not require_values), number("sigma_kN"), line))
    return out


def _curve(result, punch):
    """(travel, force) of a punch during pressing, or of the ejection (the lower punches' sum),
    each starting at (0, 0) or at the ejection's start."""
    names = [str(n) for n in np.asarray(result["punch"])]
    t = np.asarray(result["time"], float)
    disp = np.asarray(result["punch_displacement"], float)
    force = np.asarray(result["punch_force"], float)
    if punch == EJECTION:
        during = (t >= EJECTION_SPAN[0] - 1e-12) & (t <= EJECTION_SPAN[1] + 1e-12)
        lower = [k for k, n in enumerate(names) if n.startswith("lower")]
        if not during.any() or not lower:
            return None
        return disp[during, lower[0]] - disp[during, lower[0]][0], force[during][:, lower].sum(axis=1)
    if punch not in names:
        return None
    j = names.index(punch)
    pressing = t <= 1.0 + 1e-12
    return np.concatenate([[0.0], disp[pressing, j]]), np.concatenate([[0.0], force[pressing, j]])


def record_names(result) -> list[str]:
    """The names a press record may give for an FE result: its punches, and ``ejection`` if it ejects."""
    return [str(n) for n in np.asarray(result["punch"])] + ([EJECTION] if _curve(result, EJECTION) is not None else [])


def simulate_press(result, readings, source: str = "press record") -> np.ndarray:
    """The FE force (kN) of each reading's punch at its displacement: result is an FE result Dataset."""
    out = np.empty(len(readings))
    for i, rd in enumerate(readings):
        curve = _curve(result, rd.punch)
        if curve is None:
            allowed = record_names(result)
            raise PressRecordError(f"{source}, line {rd.line}, column punch: {rd.punch!r} is not a punch of the "
                                   f"FE result; allowed: {', '.join(allowed)}"
                                   + (" (ejection needs a case whose steps include ejection)"
                                      if rd.punch == EJECTION else ""))
        d, f = curve
        if not rd.displacement <= d[-1] + 1e-9:
            raise PressRecordError(f"{source}, line {rd.line}, column displacement_mm: {rd.displacement:g} mm is "
                                   f"beyond the punch's stroke in the FE case ({d[-1]:g} mm)")
        out[i] = float(np.interp(rd.displacement, d, f))
    return out


def synthesise_press(result, readings, seed: int) -> list[Reading]:
    """The plan's readings measured on a virtual part (an FE result): simulated plus N(0, sigma), seeded."""
    rng = np.random.default_rng(seed)
    sim = simulate_press(result, readings)
    noise = rng.normal(0.0, [r.sigma for r in readings])
    return [Reading(r.punch, r.displacement, float(f), r.sigma, r.line) for r, f in zip(readings, sim + noise)]


def press_measurement(readings) -> dict:
    """The Gauss-Newton ``press`` block (values, sigma, labels)."""
    return {"value": [r.force for r in readings], "sigma": [r.sigma for r in readings],
            "label": [r.label for r in readings]}


def write_press_record(readings, out) -> None:
    from solver.atomic_io import write_text_atomic

    rows = [",".join(COLUMNS)] + [f"{r.punch},{r.displacement!r},{r.force!r},{r.sigma!r}" for r in readings]
    write_text_atomic(out, "\n".join(rows) + "\n")
