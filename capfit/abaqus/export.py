"""A material card -> ABAQUS ``*Elastic``, ``*Cap Plasticity``, ``*Cap Hardening`` keywords.

Numbers are written with Python's ``repr`` (the shortest text that reads back
to the same double), so card -> inp -> card is exact for tabulated cards.
Density-dependent parameters are written as ``DEPENDENCIES=1`` rows over field
variable 1 = relative density rho / rho_th (the comment block says so; a USDFLD
must set it, see docs/abaqus.md).  When d, beta, R (or E, nu) are tabulated on
different densities, the rows use the union of the grids, each column
interpolated linearly (the card's own rule), so the tables describe the same
functions.  ABAQUS accepts tables only, so analytic laws are tabulated:

- E = a exp(b rho): at ``modulus_points`` relative densities equally spaced from
  fill_density/theoretical_density to 1 (default 21);
- ev_pl = W (1 - exp(-D pb)): at ``hardening_points`` pressures equally spaced
  from pb(ev_pl0) to the pressure at ev_pl0 + 0.99 (W - ev_pl0) (default 51),
  see :func:`capfit.reductions.hardening.tabulate_equation12`.
"""
from __future__ import annotations

import numpy as np

from solver.card import DensityTable, ExponentialModulus, HardeningExponential, MaterialCard

from ..reductions.hardening import tabulate_equation12

MODULUS_POINTS = 21
HARDENING_POINTS = 51


def fmt(x: float) -> str:
    """Shortest round-trip text of a float (ABAQUS reads 1e-06 and 26.2 alike)."""
    return repr(float(x))


def _grid(params) -> list[float] | None:
    grids = sorted({r for p in params if isinstance(p, DensityTable) for r in p.relative_density})
    return grids or None


def _at(par, rel: float, card: MaterialCard) -> float:
    if isinstance(par, ExponentialModulus):
        return par.at_density(rel * card.theoretical_density)
    return par(rel)


def export_lines(card: MaterialCard, name: str = "POWDER", modulus_points: int = MODULUS_POINTS,
                 hardening_points: int = HARDENING_POINTS, source: str | None = None) -> list[str]:
    """The keyword block as lines (no trailing newlines)."""
    rho0, rho_th = card.fill_density, card.theoretical_density
    notes = []
    out = [
        f"** DPC material exported by capfit (python -m capfit abaqus export){' from ' + source if source else ''}.",
        "** Units: stress MPa, density g/cm3.",
        f"** capfit: fill_density = {fmt(rho0)}",
        f"** capfit: theoretical_density = {fmt(rho_th)}",
    ]
    el_grid = _grid((card.E, card.nu))
    if isinstance(card.E, ExponentialModulus):
        lo = rho0 / rho_th
        el_grid = sorted(set(np.linspace(lo, 1.0, modulus_points).tolist()) | set(el_grid or []))
        notes.append(f"** E = {fmt(card.E.a)} exp({fmt(card.E.b)} rho) MPa is tabulated at {modulus_points}"
                     f" relative densities from {lo:.6g} to 1 (ABAQUS accepts tables only).")
    cap_grid = _grid((card.d, card.beta, card.R))
    if el_grid or cap_grid:
        out += [
            "** FIELD VARIABLE 1 MUST CARRY THE RELATIVE DENSITY rho/rho_th (DEPENDENCIES=1 rows below).",
            "** Set it with a USDFLD user subroutine (with *USER DEFINED FIELD and *DEPVAR in the material):",
            "**   FIELD(1) = rho_fill/rho_th * exp(ev_pl - ev_pl0), ev_pl = -PEQC4 from",
            "**   GETVRM('PEQC') (ARRAY(4)); ABAQUS evaluates it at the start of each increment.",
            "** Outside the tabulated densities ABAQUS (and capfit) hold the end values.",
        ]
    if isinstance(card.hardening, HardeningExponential):
        table = tabulate_equation12(card.hardening.W, card.hardening.D, card.ev_pl0, hardening_points)
        notes.append(f"** Hardening ev_pl = {fmt(card.hardening.W)} (1 - exp(-{fmt(card.hardening.D)} pb))"
                     f" is tabulated at {hardening_points} pressures from {table['pb'][0]:.6g} to"
                     f" {table['pb'][-1]:.6g} MPa.")
        pb, ev = table["pb"], table["ev_pl"]
    else:
        pb, ev = card.hardening.pb, card.hardening.ev_pl
    out += notes
    tables = {}
    if el_grid:
        tables["Elastic, dependencies=1"] = [f"{fmt(_at(card.E, r, card))}, {fmt(card.nu(r))}, , {fmt(r)}"
                                             for r in el_grid]
    else:
        tables["Elastic"] = [f"{fmt(card.E.value)}, {fmt(card.nu.value)}"]
    tail = f"{fmt(card.ev_pl0)}, {fmt(card.alpha)}, {fmt(card.K)}"
    if cap_grid:
        tables["Cap Plasticity, dependencies=1"] = [f"{fmt(card.d(r))}, {fmt(card.beta(r))}, {fmt(card.R(r))}, "
                                                    f"{tail}, , {fmt(r)}" for r in cap_grid]
    else:
        tables["Cap Plasticity"] = [f"{fmt(card.d.value)}, {fmt(card.beta.value)}, {fmt(card.R.value)}, {tail}"]
    tables["Cap Hardening"] = [f"{fmt(p)}, {fmt(e)}" for p, e in zip(pb, ev)]
    # the row counts, so that an import knows a deck cut short (capfit.abaqus.import_)
    out += [f"** capfit: rows *{kw.split(',')[0]} = {len(rows)}" for kw, rows in tables.items()]
    out.append(f"*Material, name={name}")
    for kw, rows in tables.items():
        out += [f"*{kw}", *rows]
    return out


def export_text(card: MaterialCard, **kw) -> str:
    return "\n".join(export_lines(card, **kw)) + "\n"

