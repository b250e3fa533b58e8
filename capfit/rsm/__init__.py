"""Box-Wilson sequential response-surface optimisation.

:mod:`.design`  coded/natural transforms, factorial and central composite designs;
:mod:`.model`   least-squares polynomial fits, PRESS, canonical and ridge analysis;
:mod:`.strategy` the sequential strategy's phase decisions on the optimiser's state;
:mod:`.surrogate` the next candidate from fitted second-order surfaces;
:mod:`.optimizer` the strategy behind an ask/tell interface (JSON state);
:mod:`.uncertainty` Beale-type and bootstrap confidence regions, identifiability;
:mod:`.report`  the calibration.yaml entries of a response-surface search.

See ``docs/optimiser.md`` for the strategy, the stopping rules and the state file.
"""
from .design import Region, ccd, factorial, first_order_design, place_region
from .model import PolyFit, canonical, fit_polynomial, ridge_point
from .optimizer import Optimizer, default_maxdes, point_key

__all__ = ["Region", "ccd", "factorial", "first_order_design", "place_region", "PolyFit",
           "canonical", "fit_polynomial", "ridge_point", "Optimizer", "default_maxdes", "point_key"]
