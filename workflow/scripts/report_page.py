"""Snakemake script: the report's first page from the finished run (capfit.report_page)."""
from pathlib import Path

import yaml

from capfit.report_page import render
from solver.atomic_io import write_text_atomic

sm = snakemake  # noqa: F821  (injected by Snakemake)
calibration = yaml.safe_load(Path(sm.input.calibration).read_text())
# the verification part is optional: without it the page says so
has_verification = "verification" in sm.input.keys()
verification = yaml.safe_load(Path(sm.input.verification).read_text()) if has_verification else None
figures = {name: Path(sm.input[name]) for name in ("maps", "surface", "verification_maps") if name in sm.input.keys()}
page = render(Path(sm.input.template).read_text(), calibration, verification, figures, sm.input.calibration)
write_text_atomic(sm.output[0], page)
