"""Snakemake script: the calibrated parameters with confidence intervals, and every evaluation
(capfit.calibration_record)."""
from capfit.calibration_record import write_calibration

sm = snakemake  # noqa: F821  (injected by Snakemake)
write_calibration(sm.input, sm.output, sm.params)
