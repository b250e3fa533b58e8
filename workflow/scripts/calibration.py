"""Snakemake script: the calibrated parameters with confidence intervals, and every evaluation."""
import csv
import io
import os
from importlib import metadata
from pathlib import Path

import numpy as np
import yaml

from capfit.estimate.gauss_newton import GaussNewton
from capfit.estimate.loading import load_optimiser
from capfit.estimate.report import calibration_entries
from capfit.workflow_io import point_string, sha256_of, to_builtins
from solver.atomic_io import write_text_atomic

sm = snakemake  # noqa: F821  (injected by Snakemake)
p = sm.params
opt = load_optimiser(sm.input.state)
best = opt.best()
names = opt.names
lo = {q["name"]: q["lower"] for q in opt.state["parameters"]}
hi = {q["name"]: q["upper"] for q in opt.state["parameters"]}


GN = isinstance(opt, GaussNewton)


def identifiability(beale):
    """{name: reason or None}: a parameter is unidentifiable along a flat direction it dominates,
    or when its 95 % interval is wider than half its bound range."""
    out = {n: None for n in names}
    if beale is None:
        return out
    if not beale["identifiable"]:
        # the flat direction in units of each parameter's bound range: every parameter that
        # moves along it by more than a tenth of the largest move is undetermined
        v = np.asarray(beale["flat_direction"], float) / np.array([hi[n] - lo[n] for n in names])
        v = v / np.abs(v).max()
        for n, c in zip(names, v):
            if abs(c) > 0.1:
                out[n] = ("the map is (nearly) unchanged along a direction that moves it: "
                          + ", ".join(f"{m} {x:+.2f}" for m, x in zip(names, v)) + " (fractions of the bound ranges)")
        return out
    for n, h in zip(names, beale["half_width"]):
        if 2 * h > 0.5 * (hi[n] - lo[n]):
            out[n] = f"its 95 % interval (+-{h:.3g}) spans more than half the bound range"
    return out


def map_region():
    """The least-squares (Beale) region of the map surrogate of the last second-order design,
    whatever the objective: it says what the map can determine."""
    from capfit.rsm.design import Region
    from capfit.rsm.uncertainty import gauss_newton_region

    st = opt.state
    lf, meas = st["last_fit"], st.get("measurement")
    if lf is None or meas is None:
        return None
    reg = Region(np.array(lf["centre"]), np.array(lf["half"]))
    evs = [opt.evaluation(k) for k in lf["keys"]]
    sims = np.array([e["values"]["sim"] for e in evs], float)
    m = np.array([[np.nan if v is None else v for v in row] for row in meas], float)
    mean = np.nanmean(m, axis=0)
    x = reg.to_coded(np.array([e["point"] for e in evs], float))
    z0 = reg.to_coded(np.array([best["point"][n] for n in names], float))
    return gauss_newton_region(x, sims, mean, reg, z0, 0.95)


def rsm_entries():
    """The response-surface path: Beale region of the map surrogate or bootstrap of r."""
    region = opt.confidence_region(level=0.95, n_boot=p.n_boot, seed=0)
    beale, boot = region.get("beale"), region.get("bootstrap")
    if beale is None and best is not None:
        beale = map_region()
    unident = identifiability(beale)
    params = {}
    for i, n in enumerate(names):
        entry = {"best_evaluated": best["point"][n] if best else None, "bounds": [lo[n], hi[n]]}
        if beale and beale.get("identifiable"):
            h = float(beale["half_width"][i])
            entry["map_region_95"] = [float(beale["centre"][i]) - h, float(beale["centre"][i]) + h]
        if boot and boot["interval"][1][i] > boot["interval"][0][i]:
            # a collapsed bootstrap (all optima on one face of the final region) is no interval
            entry["bootstrap_95"] = [boot["interval"][0][i], boot["interval"][1][i]]
        # the reported interval: the least-squares (Beale) region for the ssr objective, the
        # bootstrap of the measurement for r (whose optimum the Beale region does not describe)
        entry["interval_95"] = entry.get("bootstrap_95" if opt.state["settings"]["objective"] == "r"
                                         else "map_region_95")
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


fine = load_optimiser(sm.input.fine_state) if "fine_state" in sm.input.keys() else None
if GN:
    lab_model = None
    if "lab_tests" in sm.input.keys():
        # the profile-likelihood intervals simulate the material tests exactly (capfit.estimate.profile)
        os.environ.setdefault("NUMBA_CACHE_DIR", os.path.abspath(p.numba_cache))
        from capfit.labtests import case_simulator, read_lab_tests
        from solver.fe.case import load_case

        lab_model = case_simulator(load_case(sm.input.case), read_lab_tests(sm.input.lab_tests), p.fixed)
    entries = calibration_entries(opt, p.precision, fine=fine, refinement=p.refinement, lab_model=lab_model)
    best = entries["estimator"].best()     # the refined search's estimate when the mesh check ran
else:
    entries = rsm_entries()
values = best["values"] if best else {}
rounds = int(Path(sm.input.state).stem.split("_")[-1])
inputs = {str(f): sha256_of([f], names=False) for f in sm.input.checksums}
versions = {pkg: metadata.version(pkg) for pkg in ("dpc-capfit", "numpy", "scipy", "numba", "xarray", "snakemake")}
doc = {
    "case": p.case,
    "parameters": entries["parameters"],
    "fixed": dict(p.fixed),
    "correlation": {"names": names, "matrix": entries["correlation"]},
    "method": "gauss_newton" if GN else "rsm",
    "objective": "wls" if GN else opt.state["settings"]["objective"],
    "at_best": {k: values.get(k) for k in ("r", "ssr", "rmse", "bias", "n")},
    "run_key": point_string({**(best["point"] if best else {}), **p.fixed}),
    "fe_evaluations": opt.n_evaluations,
    "fe_failed": sum(e["status"] != "ok" for e in opt.state["evaluations"]),
    "mesh_check_evaluations": fine.n_evaluations if fine is not None else 0,
    "rounds": rounds,
    "stopping_reason": opt.stopping_reason,
    "warnings": entries["warnings"],
    "provenance": {"software": versions, "inputs_sha256": inputs},
}
if GN:
    doc["determined"] = entries["determined"]
    doc["measurement_bias"] = entries["offset"]
    doc["fit"] = entries["fit"]
    doc["discretisation"] = entries["discretisation"]
    doc["lab_tests"] = entries["lab_tests"]
    doc["press_record"] = entries["press_record"]
    doc["precision"] = dict(p.precision)
    doc["at_best"]["wls"] = values.get("wls")

write_text_atomic(sm.output.calibration, yaml.safe_dump(to_builtins(doc, nonfinite_to_none=True), sort_keys=False))
buf = io.StringIO()
w = csv.writer(buf, lineterminator="\n")
w.writerow(["evaluation", "stage", "round", *names, "status", "r", "ssr", "rmse", "bias", "wls", "reason"])
stages = [("search", opt)] + ([("mesh_check", fine)] if fine is not None else [])
i = 0
for stage, o in stages:
    for e in o.state["evaluations"]:
        i += 1
        v = e["values"]
        w.writerow([i, stage, e["round"], *[repr(x) for x in e["point"]], e["status"],
                    *[v.get(k, "") if v.get(k) is not None else "" for k in ("r", "ssr", "rmse", "bias", "wls")],
                    e["reason"]])
write_text_atomic(sm.output.evaluations, buf.getvalue())
