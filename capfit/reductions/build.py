"""Assemble a material card from reduced test sheets.

:func:`build_card` takes the sheets that are given (bars, strength, isostatic or
closed-die) plus what no test gives here (R, alpha, and the densities), runs the
reductions, chooses the laws the card stores, and returns ``(card_dict, report)``;
the card is validated by ``solver.card.load_material`` before it is returned.

Laws stored in the card:
- E: 'exponential' -> {a, b}; 'power' -> a table of a rho^n at ``TABLE_POINTS``
  relative densities from fill to 1; 'table' -> the per-density means.
- nu: 'constant' (mean of the bars), 'linear' (the fit, tabulated like E) or 'table'.
- d, beta: per-density table over relative density (a constant for one density).
- hardening: 'table' (the reduced points, starting at ev_pl0), 'equation12' -> {W, D},
  'exponential' -> pb = A exp(B ev) tabulated at ``TABLE_POINTS`` ev_pl from ev_pl0
  to the largest test point.
"""
from __future__ import annotations


import numpy as np

from solver.card import ev_pl_at_full_density, load_material

from . import ReductionError
from .elastic import EDITION, fit_modulus, fit_poisson, moduli_by_density, resonant_moduli
from .hardening import (closed_die_pb, closed_die_stresses, compaction_strain, fit_equation12,
                        fit_exponential_pb, hardening_points, hardening_table, tabulate_exponential_pb)
from .strength import compressive_strength, splitting_strength, strength_by_density

TABLE_POINTS = 21


def _density_grid(rho0, rho_th):
    return np.linspace(rho0 / rho_th, 1.0, TABLE_POINTS)


def reduce_bars(frame, source: str):
    """Per-bar moduli and their per-density means (frame from sheets.read_sheet(..., 'bars'))."""
    bars = [resonant_moduli(r.mass_g, r.length_mm, r.width_mm, r.thickness_mm, r.f_flexural_hz,
                            r.f_torsional_hz, where=f"{source}: line {r.line}") for r in frame.itertuples()]
    groups = list(frame["group"]) if "group" in frame else list(frame["line"])
    return bars, moduli_by_density(bars, groups)


def reduce_strength(frame, source: str):
    """Mean sigma_c, sigma_t and density per group -> StrengthTable."""
    dens, sc, st = [], [], []
    for group, rows in frame.groupby("group", sort=False):
        uni, bra = rows[rows.test == "uniaxial"], rows[rows.test == "brazilian"]
        if uni.empty or bra.empty:
            raise ReductionError(f"{source}: group {group!r} (line {rows.line.iloc[0]}) needs both a uniaxial"
                                 " and a brazilian test")
        sc.append(np.mean([compressive_strength(r.load_N, r.diameter_mm) for r in uni.itertuples()]))
        st.append(np.mean([splitting_strength(r.load_N, r.thickness_mm, r.diameter_mm) for r in bra.itertuples()]))
        dens.append(rows.density_g_cm3.mean())
    return strength_by_density(dens, sc, st, where=source)


def _table_or_constant(rel, values):
    if len(values) == 1:
        return float(values[0])
    return {"relative_density": [float(r) for r in rel], "value": [float(v) for v in values]}


def build_card(*, fill_density, theoretical_density, R, alpha, K=1.0, ev_pl0=0.0,
               bars=None, strength=None, isostatic=None, closed_die=None, sources=None,
               E=None, nu=None, d=None, beta=None, modulus_law="exponential", poisson_law="constant",
               hardening_law="table", under_load=False, pb_initial=None):
    """(card dict, report dict).  Sheets are DataFrames from :func:`sheets.read_sheet`;
    E, nu, d, beta given as numbers stand in for missing sheets."""
    sources = sources or {}
    rho0, rho_th = float(fill_density), float(theoretical_density)
    report = {"elastic_edition": EDITION}
    card = {"R": R, "alpha": alpha, "K": K, "ev_pl0": ev_pl0, "fill_density": rho0,
            "theoretical_density": rho_th}

    # --- elasticity --------------------------------------------------------
    if bars is not None:
        per_bar, table = reduce_bars(bars, sources.get("bars", "bars"))
        rel = table.density / rho_th
        report["bars"] = [b.__dict__ for b in per_bar]
        report["moduli_by_density"] = {k: getattr(table, k).tolist() for k in ("density", "E", "G", "nu", "count")}
        if modulus_law == "table":
            card["E"] = _table_or_constant(rel, table.E)
        else:
            fit = fit_modulus(table.density, table.E, modulus_law)
            report["E_fit"] = fit.to_dict()
            if modulus_law == "exponential":
                card["E"] = {"a": fit.params["a"], "b": fit.params["b"]}
            else:
                grid = _density_grid(rho0, rho_th)
                card["E"] = _table_or_constant(grid, fit.params["a"] * (grid * rho_th) ** fit.params["n"])
        nu_fit = fit_poisson(table.density, table.nu)
        report["nu_fit"] = nu_fit.to_dict()
        if poisson_law == "constant":
            card["nu"] = float(np.mean(table.nu))
        elif poisson_law == "table":
            card["nu"] = _table_or_constant(rel, table.nu)
        elif poisson_law == "linear":
            grid = _density_grid(rho0, rho_th)
            c = nu_fit.params
            card["nu"] = _table_or_constant(grid, c["c0"] + c.get("c1", 0.0) * grid * rho_th)
        else:
            raise ReductionError(f"unknown nu law {poisson_law!r}; allowed: constant, linear, table")
    else:
        if E is None or nu is None:
            raise ReductionError("give a bars sheet or both E and nu")
        card["E"], card["nu"] = E, nu

    # --- shear line --------------------------------------------------------
    if strength is not None:
        st = reduce_strength(strength, sources.get("strength", "strength"))
        rel = st.density / rho_th
        report["strength_by_density"] = {k: getattr(st, k).tolist()
                                         for k in ("density", "sigma_c", "sigma_t", "d", "beta")}
        card["d"], card["beta"] = _table_or_constant(rel, st.d), _table_or_constant(rel, st.beta)
    else:
        if d is None or beta is None:
            raise ReductionError("give a strength sheet or both d and beta")
        card["d"], card["beta"] = d, beta

    # --- hardening ---------------------------------------------------------
    if (isostatic is None) == (closed_die is None):
        raise ReductionError("give exactly one hardening sheet: isostatic or closed_die")
    # a provisional card (hardening placeholder) evaluates E, nu, d, beta, R at each density
    probe = load_material({**card, "hardening": {"pb": [1.0, 2.0], "ev_pl": [ev_pl0, ev_pl0 + 1e-3]}},
                          source="<card being built>")
    kind = "isostatic" if isostatic is not None else "closed_die"
    frame = isostatic if isostatic is not None else closed_die
    src = sources.get(kind, kind)
    rho = frame.density_g_cm3.to_numpy()
    par = {k: np.array([probe.parameter(k, r) for r in rho]) for k in ("d", "beta", "R", "E", "nu")}
    if kind == "isostatic":
        pb = frame.pressure_MPa.to_numpy()
        pressure = pb
    else:
        sz = frame.axial_stress_MPa.to_numpy()
        pb = closed_die_pb(sz, par["d"], par["beta"], par["R"], alpha)
        _, sr = closed_die_stresses(pb, par["d"], par["beta"], par["R"], alpha)
        pressure = (sz + 2.0 * sr) / 3.0
    bulk = par["E"] / (3.0 * (1.0 - 2.0 * par["nu"])) if under_load else None
    ev = compaction_strain(rho, rho0, ev_pl0, pressure, bulk)
    pts = hardening_points(ev, pb, rows=[f"line {n}" for n in frame.line], where=src)
    report["hardening_points"] = {"route": kind, "ev_pl": pts.ev_pl.tolist(), "pb": pts.pb.tolist(),
                                  "elastic_part_removed": bool(under_load)}
    W_max = ev_pl_at_full_density(ev_pl0, rho0, rho_th)
    fits = {}
    for name, fitter in (("equation12", lambda: fit_equation12(pts, W_max)),
                         ("exponential", lambda: fit_exponential_pb(pts))):
        try:
            fits[name] = fitter()
            report[f"hardening_fit_{name}"] = fits[name].to_dict()
        except (RuntimeError, ReductionError) as exc:  # a failed fit is reported, not fatal
            report[f"hardening_fit_{name}"] = {"error": str(exc)}
    if hardening_law == "table":
        card["hardening"] = hardening_table(pts, ev_pl0, pb_initial)
    elif hardening_law in fits:
        f = fits[hardening_law]
        if hardening_law == "equation12":
            card["hardening"] = {"W": f.params["W"], "D": f.params["D"]}
        else:
            card["hardening"] = tabulate_exponential_pb(f.params["A"], f.params["B"], ev_pl0,
                                                        float(pts.ev_pl[-1]), TABLE_POINTS)
    else:
        raise ReductionError(f"hardening law {hardening_law!r} unavailable: "
                             f"{report.get(f'hardening_fit_{hardening_law}', 'allowed: table, equation12, exponential')}")
    load_material(card, source="<card built from test sheets>")
    return card, report
