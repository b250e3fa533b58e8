"""Weighted least-squares calibration: observables, a trust-region Gauss-Newton search on
finite-difference FE sensitivities, and linearised confidence intervals.

:mod:`.observables`   the measured data and their noise models (residual vectors);
:mod:`.gauss_newton`  the search behind an ask/tell interface with a JSON state;
:mod:`.inference`     covariance, 95 % intervals, identifiability, determined combinations.

See ``docs/estimation.md``.
"""
from .gauss_newton import GaussNewton
from .inference import summarise
from .observables import MapObservable

__all__ = ["GaussNewton", "MapObservable", "summarise"]
