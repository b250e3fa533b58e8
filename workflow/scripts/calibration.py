"""Snakemake script: the calibrated parameters with confidence intervals, and every evaluation
(capfit.calibration_record)."""
import os

# the intervals simulate the material tests exactly: their kernels from the workflow's numba cache
os.environ.setdefault("NUMBA_CACHE_DIR", os.path.abspath(snakemake.params.numba_cache))  # noqa: F821
from capfit.served import serve_this_script  # noqa: E402

serve_this_script(__real_file__, bool(snakemake.resources.fe_server))  # noqa: F821

from capfit.calibration_record import write_calibration  # noqa: E402

sm = snakemake  # noqa: F821  (injected by Snakemake)
write_calibration(sm.input, sm.output, sm.params)
