"""Snakemake script: density extraction and comparison of one FE result with a measured map."""
from capfit.compare import DamagedResult, compare_result_file
from capfit.measure.densitymap import read_map
from capfit.workflow_io import parse_point, write_json

sm = snakemake  # noqa: F821  (injected by Snakemake)
try:
    out = compare_result_file(sm.input.result, read_map(sm.input.map), **sm.params.settings,
                              press_record=sm.input.press_record if "press_record" in sm.input.keys() else None)
except DamagedResult as exc:
    raise SystemExit(str(exc)) from None
out["point"] = parse_point(sm.wildcards.point)
write_json(sm.output[0], out)
