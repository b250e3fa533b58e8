"""Snakemake script: an extracted FE map against the measured map (capfit.extraction.correlate)."""
from capfit.extraction import correlate, read_extraction
from capfit.measure.densitymap import read_map
from capfit.workflow_io import parse_point, write_json

sm = snakemake  # noqa: F821  (injected by Snakemake)
press = sm.input.press_record if "press_record" in sm.input.keys() else None
out = correlate(read_extraction(sm.input.extraction), read_map(sm.input.map), press_record=press,
                fit=sm.params.fit, order=sm.params.order)
out["point"] = parse_point(sm.wildcards.point)
write_json(sm.output[0], out)
