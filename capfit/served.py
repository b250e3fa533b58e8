"""Workflow scripts in the warm solver process (:mod:`solver.server`).

An optimiser step is a Snakemake ``script:`` job that spends about 2 s importing xarray, SciPy and
the estimation modules and loading the material-point kernels before its 0.2 s of work; the steps
run one after another, so that start-up is on the search's critical path.  ``serve_this_script``
hands the job's script file to the warm process, which imports :data:`STEP_MODULES` once and runs
each script in a fresh fork of itself (the job's directory, environment and streams); it returns
when no server is there (one is started for the next step) and the script runs where it is.
Whether the file runs here or in the fork, it is the same code on the same inputs.

Imports only the standard library: the script calls it before its own imports.
"""
from __future__ import annotations

import os

#: what the optimiser's steps and the calibration record import: the server imports them once
STEP_MODULES = ("capfit.compare", "capfit.extraction", "capfit.measure.densitymap",
                "capfit.estimate.gauss_newton", "capfit.estimate.loading", "capfit.estimate.profile",
                "capfit.labtests", "capfit.press", "capfit.rsm.optimizer", "capfit.calibration_record",
                "solver.fe.case")


def serve_this_script(script_file: str, enabled: bool = True) -> None:
    """Run the Snakemake script ``script_file`` (the job's own file, with Snakemake's preamble:
    ``__real_file__`` inside the script) in the warm process and exit with its status; return
    when it must run here (``enabled`` false: config ``fe.server``; no server yet; refused; inside
    a served run already)."""
    if not enabled:
        return
    from solver.server import run_remotely

    code = run_remotely(["script", script_file], STEP_MODULES)
    if code is not None:
        raise SystemExit(code)


def served() -> bool:
    """Whether this process is a served run (a fork of the warm process)."""
    from solver.server import INSIDE

    return INSIDE in os.environ
