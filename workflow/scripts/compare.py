"""Snakemake script: density extraction and comparison of one FE result with a measured map."""
import numpy as np

from capfit.compare import compare, measures
from capfit.densitymap import read_map
from capfit.densitymap_poly import fit
from capfit.press import read_press_record, simulate_press
from capfit.run_store import quarantine
from capfit.workflow_io import parse_point, write_json
from solver.fe.result import ResultFileError, read_result

sm = snakemake  # noqa: F821  (injected by Snakemake)
p = sm.params
try:
    res = read_result(sm.input.result)
except ResultFileError as exc:
    # damaged beyond what the start-up check sees: set aside, so that the next run recomputes it
    moved = quarantine(sm.input.result)
    raise SystemExit(f"{exc}\nmoved to {moved}; run snakemake again and the FE run is recomputed") from None
mp = read_map(sm.input.map)
out = compare(res, mp, variable=p.variable, n_sub=p.n_sub, at=p.at, section=p.section)
fe = {"status": res.attrs["status"], "message": res.attrs["message"],
      "wall_time_s": float(res.attrs.get("wall_time_s", np.nan)),
      "n_increments": int(res.attrs.get("n_increments", 0))}
if out["status"] == "failed":
    out["reason"] = f"FE run failed: {fe['message']}"
elif "press_record" in sm.input.keys():
    # the punch forces at the press record's displacements (checked against the case at start)
    readings = read_press_record(sm.input.press_record)
    out["press"] = simulate_press(res, readings, sm.input.press_record).tolist()
elif p.fit:
    # the seed's choice: both maps replaced by their polynomial fits before comparing
    idx = np.asarray(out["photo"])
    r, z = np.asarray(mp["r"])[idx], np.asarray(mp["z"])[idx]
    sim_fit = fit(r, z, out["sim"], order=p.order)(r, z)
    meas_fit = np.asarray(mp["density_fit"], float)[idx]
    out.update(measures(sim_fit, meas_fit))
    out["fitted"] = True
out["point"] = parse_point(sm.wildcards.point)
out["fe"] = fe
write_json(sm.output[0], out)
