"""Snakemake script: the measurement-design table and figure (capfit.estimate.design) at the calibration's estimate."""
import yaml

from capfit.estimate.design import design_csv, design_figure, design_table
from capfit.estimate.loading import load_optimiser
from solver.atomic_io import write_text_atomic
from solver.fe.case import load_case, with_design_values

sm = snakemake  # noqa: F821  (injected by Snakemake)
p = sm.params
opt = load_optimiser(sm.input.fine_state if "fine_state" in sm.input.keys() else sm.input.state)
with open(sm.input.calibration) as fh:
    cal = yaml.safe_load(fh)
allowance = (cal.get("discretisation") or {}).get("half_width_95")
case = load_case(sm.input.case)
out = design_table(opt, lambda v: with_design_values(case, {**p.fixed, **v}).material,
                   precision=dict(p.precision), allowance=allowance, part_density=case.part_density)
write_text_atomic(sm.output.summary, yaml.safe_dump(out, sort_keys=False))
write_text_atomic(sm.output.table, design_csv(out))
if "figure" in sm.output.keys():
    design_figure(out, sm.output.figure)
with open(sm.log[0], "w") as log:
    log.write(f"{len(out['rows'])} candidate data sets; smallest meeting the precision: {out['smallest']}\n")
    log.write(f"sigma of the candidate lab tests: {out['sigma']}\n")
    for r in out["not_possible"]:
        log.write(f"{r['data']}: {r['reason']}\n")
