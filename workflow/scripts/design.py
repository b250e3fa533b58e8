"""Snakemake script: the measurement-design table (capfit.estimate.design) at the calibration's estimate."""
import csv
import io

import yaml

from capfit.estimate.design import design_table
from capfit.estimate.loading import load_optimiser
from capfit.workflow_io import write_atomic
from solver.fe.case import load_case, with_design_values

sm = snakemake  # noqa: F821  (injected by Snakemake)
p = sm.params
opt = load_optimiser(sm.input.fine_state if "fine_state" in sm.input.keys() else sm.input.state)
with open(sm.input.calibration) as fh:
    cal = yaml.safe_load(fh)
allowance = (cal.get("discretisation") or {}).get("half_width_95")
case = load_case(sm.input.case)
out = design_table(opt, lambda v: with_design_values(case, {**p.fixed, **v}).material,
                   precision=dict(p.precision), allowance=allowance)
write_atomic(sm.output.summary, yaml.safe_dump(out, sort_keys=False))
buf = io.StringIO()
w = csv.writer(buf, lineterminator="\n")
w.writerow(["data", *[f"half_width_{n}" for n in out["names"]], "meets_precision"])
for r in out["rows"]:
    w.writerow([r["data"], *[f"{r['half_width'][n]:.6g}" for n in out["names"]], r["meets"]])
write_atomic(sm.output.table, buf.getvalue())
with open(sm.log[0], "w") as log:
    log.write(f"{len(out['rows'])} candidate data sets; smallest meeting the precision: {out['smallest']}\n")
