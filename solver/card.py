"""The material card: a YAML file with the DPC parameters in ABAQUS form.

``load_material`` reads and validates a card and returns a :class:`MaterialCard`;
:func:`solver.material.pack` packs it for the numba kernels (the material package depends on the
card, never the other way).  Every validation error is a :class:`CardError`
whose message names the file, the key and the allowed range.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .validation import Range, Validator

#: Lower limit of the flow-stress ratio K (ABAQUS: 0.778 <= K <= 1 keeps the yield surface convex).
K_MIN = 0.778

#: Parameters that may be constant or tabulated over relative density.
DENSITY_DEPENDENT = ("d", "beta", "R", "E", "nu")

#: g/cm3: the densest element, osmium, is 22.6; a card's density above this is in kg/m3 or another unit
MAX_DENSITY = 25.0
REQUIRED = ("d", "beta", "R", "alpha", "hardening", "E", "nu", "fill_density", "theoretical_density")
OPTIONAL = {"K": 1.0, "ev_pl0": 0.0}
ALLOWED = REQUIRED + tuple(OPTIONAL)


class CardError(ValueError):
    """An invalid material card or loading path: the message names file, key and allowed range."""


def alpha_limit(beta_deg: float) -> float:
    """The largest admissible transition parameter, cos(beta)/sin^2(beta).

    At or above it the transition surface's tangent point with the shear line
    falls to t <= 0 (dpc-model.md).
    """
    b = math.radians(beta_deg)
    return math.cos(b) / math.sin(b) ** 2


@dataclass(frozen=True)
class DensityTable:
    """A parameter tabulated over relative density (linear, held constant outside)."""

    relative_density: tuple[float, ...]
    value: tuple[float, ...]

    def __call__(self, rel: float) -> float:
        return float(np.interp(rel, self.relative_density, self.value))

    def values(self) -> tuple[float, ...]:
        return self.value

    def to_dict(self) -> dict:
        return {"relative_density": list(self.relative_density), "value": list(self.value)}


@dataclass(frozen=True)
class Constant:
    value: float

    def __call__(self, rel: float) -> float:
        return self.value

    def values(self) -> tuple[float, ...]:
        return (self.value,)

    def to_dict(self) -> float:
        return self.value


@dataclass(frozen=True)
class ExponentialModulus:
    """E = a exp(b rho), E in MPa, rho in g/cm3 (the dissertation's Equation 26)."""

    a: float
    b: float

    def at_density(self, rho: float) -> float:
        return self.a * math.exp(self.b * rho)

    def to_dict(self) -> dict:
        return {"a": self.a, "b": self.b}


@dataclass(frozen=True)
class HardeningTable:
    """Piecewise-linear pb(ev_pl); pb held constant outside the table (as ABAQUS)."""

    ev_pl: tuple[float, ...]
    pb: tuple[float, ...]

    def __call__(self, ev: float) -> float:
        return float(np.interp(ev, self.ev_pl, self.pb))

    def to_dict(self) -> dict:
        return {"pb": list(self.pb), "ev_pl": list(self.ev_pl)}


@dataclass(frozen=True)
class HardeningExponential:
    """ev_pl = W (1 - exp(-D pb)); W the largest compaction, D in 1/MPa."""

    W: float
    D: float

    def __call__(self, ev: float) -> float:
        if ev >= self.W:
            return math.inf
        return max(-math.log1p(-ev / self.W) / self.D, PB_FLOOR)

    def to_dict(self) -> dict:
        return {"W": self.W, "D": self.D}


#: Smallest cap position (MPa) of the exponential law under dilatant softening.
PB_FLOOR = 1.0e-3


def ev_pl_at_full_density(ev_pl0: float, fill_density: float, theoretical_density: float) -> float:
    """The volumetric plastic strain at theoretical density, from fill at ev_pl0: the plastic density is
    fill_density exp(ev_pl - ev_pl0)."""
    return ev_pl0 + math.log(theoretical_density / fill_density)


@dataclass(frozen=True)
class MaterialCard:
    d: Any
    beta: Any
    R: Any
    alpha: float
    K: float
    ev_pl0: float
    hardening: Any
    E: Any
    nu: Any
    fill_density: float
    theoretical_density: float
    source: str = field(default="<inline>", compare=False)

    # ---- evaluation -------------------------------------------------------
    def parameter(self, name: str, density: float) -> float:
        """Value of d, beta (degrees), R, E (MPa) or nu at density (g/cm3)."""
        par = getattr(self, name)
        if isinstance(par, ExponentialModulus):
            return par.at_density(min(density, self.theoretical_density))
        return par(density / self.theoretical_density)

    @property
    def ev_pl_max(self) -> float:
        """ev_pl at theoretical density, reached from fill at ev_pl0."""
        return ev_pl_at_full_density(self.ev_pl0, self.fill_density, self.theoretical_density)

    def pb(self, ev_pl: float) -> float:
        return self.hardening(ev_pl)

    def ev_pl_at(self, density: float) -> float:
        """ev_pl of plastic density ``density`` (g/cm3), reached from fill at ev_pl0."""
        return ev_pl_at_full_density(self.ev_pl0, self.fill_density, density)

    def plastic_density(self, ev_pl: float) -> float:
        """The plastic density (g/cm3) at ev_pl: fill_density exp(ev_pl - ev_pl0)."""
        return self.fill_density * math.exp(ev_pl - self.ev_pl0)

    def pb_at_density(self, density: float) -> float:
        """pb (MPa) at a plastic density (g/cm3): the hydrostatic pressure that compacts the powder to it."""
        return float(self.pb(self.ev_pl_at(density)))

    def with_values(self, **values) -> "MaterialCard":
        """A copy with some keys replaced (e.g. R and alpha of a design point), re-validated."""
        data = self.to_dict()
        data.update(values)
        return load_material(data, source=self.source)

    # ---- serialisation ----------------------------------------------------
    def to_dict(self) -> dict:
        out = {}
        for key in ("d", "beta", "R", "alpha", "K", "ev_pl0", "hardening", "E", "nu",
                    "fill_density", "theoretical_density"):
            val = getattr(self, key)
            out[key] = val.to_dict() if hasattr(val, "to_dict") else val
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False)


# ---------------------------------------------------------------------------
# loading and validation
# ---------------------------------------------------------------------------
def read_yaml(obj, what: str, error=CardError, source: str | None = None):
    """(data, source name) of a YAML file path, or of an already-loaded object.

    A file that cannot be read or parsed raises ``error`` naming the file and ``what`` it is.
    """
    if not isinstance(obj, (str, Path)):
        return obj, source or "<inline>"
    src = source or str(obj)
    try:
        text = Path(obj).read_text()
    except OSError as exc:
        raise error(f"{src}: cannot read {what} ({exc.strerror})") from None
    try:
        return yaml.safe_load(text), src
    except yaml.YAMLError as exc:
        raise error(f"{src}: not valid YAML ({exc})") from None


def load_material(card: str | Path | dict, source: str | None = None) -> MaterialCard:
    """Read a material card from a YAML path or a mapping, validate it, return a MaterialCard."""
    data, src = read_yaml(card, "material card", CardError, source)
    if not isinstance(data, dict):
        raise CardError(f"{src}: a material card is a mapping of keys {', '.join(ALLOWED)}")
    return _Validator(src).card(data)


class _Validator(Validator):
    """The material card's sections, on the shared checks of :mod:`solver.validation`."""

    def __init__(self, source: str):
        super().__init__(source, CardError)

    # allowed values of the density-dependent parameters
    RANGES = {
        "d": Range(0.0, math.inf, False, True, "MPa"),
        "beta": Range(0.0, 90.0, True, True, "degrees"),
        "R": Range(0.0, math.inf, True, True),
        "E": Range(0.0, math.inf, True, True, "MPa"),
        "nu": Range(-1.0, 0.5, True, True),
    }

    def parameter(self, key, value):
        rng = self.RANGES[key]
        if isinstance(value, dict):
            if key == "E" and set(value) == {"a", "b"}:
                a = self.number("E.a", value["a"], 0.0, lo_open=True, unit="MPa")
                b = self.number("E.b", value["b"], unit="cm3/g")
                return ExponentialModulus(a, b)
            if set(value) != {"relative_density", "value"}:
                allowed = "{relative_density, value}" + (" or {a, b}" if key == "E" else "")
                self.fail(key, f"a table has exactly the keys {allowed} (got {sorted(value)})")
            rel, val = self.table(key, value, "relative_density", "value", Range(0.0, 1.0, lo_open=True), rng)
            return DensityTable(rel, val)
        return Constant(self.number(key, value, *rng))

    def hardening(self, value, ev_pl0, ev_pl_max):
        key = "hardening"
        if not isinstance(value, dict):
            self.fail(key, "must be {pb: [...], ev_pl: [...]} or {W: ..., D: ...}")
        if set(value) == {"W", "D"}:
            W = self.number("hardening.W", value["W"], 0.0, lo_open=True)
            D = self.number("hardening.D", value["D"], 0.0, lo_open=True, unit="1/MPa")
            if ev_pl0 >= W:
                self.fail("ev_pl0", f"must be below hardening.W = {W:g} (got {ev_pl0:g})")
            if W > ev_pl_max * (1 + 1e-12):
                self.fail("hardening.W", f"must be at most ev_pl0 + ln(theoretical_density/fill_density)"
                          f" = {ev_pl_max:.6g}, or the law allows densities above theoretical (got {W:g})")
            return HardeningExponential(W, D)
        if set(value) != {"pb", "ev_pl"}:
            self.fail(key, f"must have exactly the keys {{pb, ev_pl}} or {{W, D}} (got {sorted(value)})")
        pb, ev = self.table(key, value, "pb", "ev_pl", Range(0.0, math.inf, True, unit="MPa"), min_len=2)
        self.increasing("hardening.ev_pl", ev)
        self.number("ev_pl0", ev_pl0, ev[0], ev[-1], note="(on the hardening table)")
        return HardeningTable(ev, pb)

    def card(self, data: dict) -> MaterialCard:
        unknown = sorted(set(data) - set(ALLOWED), key=str)
        if unknown:
            self.fail(str(unknown[0]), f"unknown key; allowed keys are {', '.join(ALLOWED)}")
        missing = [k for k in REQUIRED if k not in data]
        if missing:
            self.fail(missing[0], "is required")
        out = {k: self.parameter(k, data[k]) for k in DENSITY_DEPENDENT}
        out["K"] = self.number("K", data.get("K", OPTIONAL["K"]), K_MIN, 1.0)
        out["ev_pl0"] = self.number("ev_pl0", data.get("ev_pl0", OPTIONAL["ev_pl0"]), 0.0, 1.0, hi_open=True)
        units = f"; a density above {MAX_DENSITY:g} is in other units, e.g. kg/m3"
        rho0 = self.number("fill_density", data["fill_density"], 0.0, MAX_DENSITY, lo_open=True, unit="g/cm3",
                           note=f"({units[2:]})")
        rho_th = self.number("theoretical_density", data["theoretical_density"], rho0, MAX_DENSITY, lo_open=True,
                             unit="g/cm3", note=f"(above fill_density{units})")
        out["fill_density"], out["theoretical_density"] = rho0, rho_th
        beta_max = max(out["beta"].values())
        limit = alpha_limit(beta_max)
        out["alpha"] = self.number("alpha", data["alpha"], 0.0, limit, hi_open=True,
                                   note=f"(cos(beta)/sin^2(beta) at beta = {beta_max:g} degrees)")
        ev_pl_max = ev_pl_at_full_density(out["ev_pl0"], rho0, rho_th)
        out["hardening"] = self.hardening(data["hardening"], out["ev_pl0"], ev_pl_max)
        return MaterialCard(source=self.src, **out)
