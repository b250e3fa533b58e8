"""Weighted least-squares calibration: observables, a trust-region Gauss-Newton search on
finite-difference and secant FE sensitivities, and linearised confidence intervals.

:mod:`.observables`     the measured data and their noise models (residual vectors);
:mod:`.gauss_newton`    the search behind an ask/tell interface with a JSON state;
:mod:`.inference`       covariance, 95 % intervals, identifiability, determined combinations;
:mod:`.discretisation`  the mesh check: the search on two meshes and the GCI allowance;
:mod:`.design`          predicted intervals of candidate data sets at the estimate;
:mod:`.virtual_lab`     in-process FE maps and noise for recovery and coverage studies.

See ``docs/estimation.md``.
"""
from .gauss_newton import GaussNewton
from .inference import summarise
from .observables import MapObservable

__all__ = ["GaussNewton", "MapObservable", "summarise"]
