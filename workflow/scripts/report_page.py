"""Snakemake script: the report's first page from the finished run (capfit.report_page)."""
from pathlib import Path

import yaml

from capfit.report_page import render
from solver.atomic_io import write_text_atomic

sm = snakemake  # noqa: F821  (injected by Snakemake)
calibration = yaml.safe_load(Path(sm.input.calibration).read_text())
verification = yaml.safe_load(Path(sm.input.verification).read_text())
figures = {name: Path(sm.input[name]) for name in ("maps", "surface", "verification_maps")}
page = render(Path(sm.input.template).read_text(), calibration, verification, figures, sm.input.calibration)
write_text_atomic(sm.output[0], page)
