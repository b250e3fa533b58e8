"""Snakemake script: the seed's Tables 7/8 study on the calibration case, and suggested bounds.

Per run: status, ev_pl max/min (= -PEQC4), the largest eq_plastic_strain (PEMAG), the
smallest element jacobian ratio.  Suggested bounds: the range of each swept parameter over
which every run converged with all element jacobian ratios above min_jacobian_ratio
(element distortion and non-convergence are the criteria).  PEMAG above 1 is reported but
not used: logarithmic plastic strain is unbounded, so it is no physical limit.
"""
import csv
import io

import yaml

from solver.atomic_io import write_text_atomic
from solver.fe.result import read_result

sm = snakemake  # noqa: F821  (injected by Snakemake)
p = sm.params
rows = []
for point, path in zip(p.points, sm.input.results):
    ds = read_result(path)
    ok = ds.attrs["status"] == "converged"
    row = {**point, "status": ds.attrs["status"], "message": ds.attrs["message"],
           "ev_pl_max": float(ds.ev_pl.max()), "ev_pl_min": float(ds.ev_pl.min()),
           "pemag_max": float(ds.eq_plastic_strain.max()),
           "jacobian_ratio_min": float(ds.jacobian_ratio.min()),
           "wall_time_s": float(ds.attrs["wall_time_s"])}
    row["acceptable"] = bool(ok and row["jacobian_ratio_min"] >= p.min_jacobian_ratio)
    rows.append(row)
buf = io.StringIO()
w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
w.writeheader()
w.writerows(rows)
write_text_atomic(sm.output.table, buf.getvalue())
ss = sm.config["search_space"]
summary = {"criteria": f"converged and smallest element jacobian ratio >= {p.min_jacobian_ratio}",
           "pemag_above_1": [{k: r[k] for k in ("R", "alpha", "pemag_max")} for r in rows if r["pemag_max"] > 1],
           "note": "PEMAG > 1 is reported, not used as a bound: logarithmic strain is unbounded"}
for name, other, at in (("R", "alpha", ss["alpha_at"]), ("alpha", "R", ss["R_at"])):
    sweep = [r for r in rows if r[other] == float(at)]
    good = [r[name] for r in sweep if r["acceptable"]]
    summary[f"suggested_{name}"] = [min(good), max(good)] if good else None
    summary[f"rejected_{name}"] = [{"value": r[name], "status": r["status"], "message": r["message"],
                                    "jacobian_ratio_min": r["jacobian_ratio_min"]}
                                   for r in sweep if not r["acceptable"]]
write_text_atomic(sm.output.summary, yaml.safe_dump(summary, sort_keys=False))
