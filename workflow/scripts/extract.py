"""Snakemake script: one FE result extracted at a measurement plan (capfit.extraction)."""
from capfit.compare import DamagedResult, read_result_file
from capfit.extraction import extract, read_plan_file, write_extraction

sm = snakemake  # noqa: F821  (injected by Snakemake)
try:
    extraction = extract(read_result_file(sm.input.result), read_plan_file(sm.input.plan))
except DamagedResult as exc:
    raise SystemExit(str(exc)) from None
write_extraction(extraction, sm.output[0])
with open(sm.log[0], "w") as log:
    log.write(f"{sm.input.result} at plan {extraction.attrs['plan_key']}: FE {extraction.attrs['status']}, "
              f"{extraction.sizes['photo']} photos -> {sm.output[0]}\n")
