"""The calibration.yaml entries of a response-surface (Box-Wilson) search: per parameter its best
point, its 95 % intervals and whether the map determines it."""
from __future__ import annotations

import numpy as np

from .design import Region
from .uncertainty import gauss_newton_region


def identifiability(beale: dict | None, names, lower: dict, upper: dict) -> dict:
    """{name: reason or None}: a parameter is unidentifiable along a flat direction it dominates,
    or when its 95 % interval is wider than half its bound range."""
    out = {n: None for n in names}
    if beale is None:
        return out
    ranges = np.array([upper[n] - lower[n] for n in names])
    if not beale["identifiable"]:
        # the flat direction in units of each parameter's bound range: every parameter that
        # moves along it by more than a tenth of the largest move is undetermined
        v = np.asarray(beale["flat_direction"], float) / ranges
        v = v / np.abs(v).max()
        for n, c in zip(names, v):
            if abs(c) > 0.1:
                out[n] = ("the map is (nearly) unchanged along a direction that moves it: "
                          + ", ".join(f"{m} {x:+.2f}" for m, x in zip(names, v)) + " (fractions of the bound ranges)")
        return out
    for n, h, span in zip(names, beale["half_width"], ranges):
        if 2 * h > 0.5 * span:
            out[n] = f"its 95 % interval (+-{h:.3g}) spans more than half the bound range"
    return out


def map_region(opt, level: float = 0.95) -> dict | None:
    """The least-squares (Beale) region of the map surrogate of the last second-order design,
    whatever the objective: it says what the map can determine.  None without such a design,
    a stored measurement or a best point."""
    st, best = opt.state, opt.best()
    lf, meas = st["last_fit"], st.get("measurement")
    if lf is None or meas is None or best is None:
        return None
    reg = Region(np.array(lf["centre"]), np.array(lf["half"]))
    evs = [opt.evaluation(k) for k in lf["keys"]]
    sims = np.array([e["values"]["sim"] for e in evs], float)
    m = np.array([[np.nan if v is None else v for v in row] for row in meas], float)
    x = reg.to_coded(np.array([e["point"] for e in evs], float))
    z0 = reg.to_coded(np.array([best["point"][n] for n in opt.names], float))
    return gauss_newton_region(x, sims, np.nanmean(m, axis=0), reg, z0, level)


def rsm_entries(opt, n_boot: int) -> dict:
    """{'parameters', 'correlation', 'warnings'} of calibration.yaml: the Beale region of the map
    surrogate or the bootstrap of r, with each parameter's identifiability."""
    names, best = opt.names, opt.best()
    lo = {q["name"]: q["lower"] for q in opt.state["parameters"]}
    hi = {q["name"]: q["upper"] for q in opt.state["parameters"]}
    region = opt.confidence_region(level=0.95, n_boot=n_boot, seed=0)
    beale, boot = region.get("beale"), region.get("bootstrap")
    if beale is None:
        beale = map_region(opt)
    unident = identifiability(beale, names, lo, hi)
    # the reported interval: the least-squares (Beale) region for the ssr objective, the
    # bootstrap of the measurement for r (whose optimum the Beale region does not describe)
    reported = "bootstrap_95" if opt.state["settings"]["objective"] == "r" else "map_region_95"
    params = {}
    for i, n in enumerate(names):
        entry = {"best_evaluated": best["point"][n] if best else None, "bounds": [lo[n], hi[n]]}
        if beale and beale.get("identifiable"):
            h = float(beale["half_width"][i])
            entry["map_region_95"] = [float(beale["centre"][i]) - h, float(beale["centre"][i]) + h]
        if boot and boot["interval"][1][i] > boot["interval"][0][i]:
            # a collapsed bootstrap (all optima on one face of the final region) is no interval
            entry["bootstrap_95"] = [boot["interval"][0][i], boot["interval"][1][i]]
        entry["interval_95"] = entry.get(reported)
        if unident[n]:
            entry.update(value=None, identifiable=False, reason=unident[n],
                         advice=f"fix {n} (calibration.fixed: {{{n}: VALUE}}) and calibrate the others alone")
        elif beale is None:
            entry.update(value=best["point"][n] if best else None, identifiable=None,
                         reason="not assessed: no second-order model around the optimum (see warnings)")
        else:
            entry.update(value=best["point"][n] if best else None, identifiable=True)
        params[n] = entry
    correlation = None
    if beale and beale.get("identifiable"):
        correlation = beale["correlation"]
    elif boot and all("bootstrap_95" in params[n] for n in names):
        correlation = boot["correlation"]
    return {"parameters": params, "correlation": correlation, "warnings": region["warnings"]}
