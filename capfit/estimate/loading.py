"""Load either optimiser's saved state by its format tag."""
from __future__ import annotations

import json


def load_optimiser(path):
    """The Gauss-Newton or Box-Wilson optimiser saved at path."""
    from ..rsm.optimizer import FORMAT as RSM_FORMAT, Optimizer
    from .gauss_newton import FORMAT as GN_FORMAT, GaussNewton

    with open(path) as fh:
        try:
            fmt = json.load(fh).get("format")
        except (json.JSONDecodeError, AttributeError) as exc:
            raise ValueError(f"{path}: not a JSON optimiser state ({exc})") from None
    if fmt == GN_FORMAT:
        return GaussNewton.from_state(path)
    if fmt == RSM_FORMAT:
        return Optimizer.from_state(path)
    raise ValueError(f"{path}: unknown optimiser state format {fmt!r} (expected {GN_FORMAT} or {RSM_FORMAT})")
