"""Material-test reductions: every DPC parameter except R and alpha from common tests.

- :mod:`.elastic`   E, G, nu from resonant frequencies (ASTM E1876-15), fits of E(rho), nu(rho);
- :mod:`.strength`  d and beta from uniaxial compression + Brazilian disc (seed Equations 21-23);
- :mod:`.hardening` pb(ev_pl) from isostatic or closed-die compaction, fits of Equation 12 and
  pb = A exp(B ev);
- :mod:`.sheets`    reading the test sheets (CSV);
- :mod:`.fits`      the least-squares fits they share, with goodness of fit;
- :mod:`.build`     a material card assembled from the reduced sheets.

Each reduction refuses physically impossible results with :class:`ReductionError`.
"""
from __future__ import annotations


class ReductionError(ValueError):
    """A test sheet that gives a physically impossible result; the message names the row."""


from .fits import FitResult  # noqa: E402  (re-export)

__all__ = ["ReductionError", "FitResult"]
