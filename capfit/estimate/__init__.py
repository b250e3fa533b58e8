"""Weighted least-squares calibration: observables, a trust-region Gauss-Newton search on
finite-difference and secant FE sensitivities, and linearised confidence intervals.

:mod:`.observables`     the measured data and their noise models (residual vectors);
:mod:`.gauss_newton`    the search behind an ask/tell interface with a JSON state;
:mod:`.inference`       covariance, 95 % intervals, identifiability, determined combinations;
:mod:`.discretisation`  the mesh check: the search on two meshes and the GCI allowance;
:mod:`.profile`         profile-likelihood intervals;
:mod:`.prefit`          the start moved onto the material tests (no FE run);
:mod:`.design`          predicted intervals of candidate data sets at the estimate;
:mod:`.report`          the calibration.yaml entries of an estimate;
:mod:`.loading`         either optimiser's saved state, by its format tag;
:mod:`.virtual_lab`     in-process FE maps and noise for recovery and coverage studies.

See ``docs/estimation.md``.
"""
import importlib

#: the package's names, imported on first use: the workflow's parser reads the search settings of
#: .discretisation, and importing the search (scipy.optimize) there cost every snakemake call 0.1 s
_EXPORTS = {"GaussNewton": ".gauss_newton", "summarise": ".inference", "MapObservable": ".observables"}
__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
