"""Packing a MaterialCard into the flat arrays the numba kernels take.

``pack(card)`` returns ``MaterialArrays(scalars, dens_x, dens_y, dens_n, hard_x, hard_y)``:

- ``scalars`` (N_SCALARS,) float64, indexed by the ``S_*`` constants below;
- ``dens_x``, ``dens_y`` (5, n_max) float64: relative density (-) and value of
  d (MPa), beta (radians), R (-), E (MPa), nu (-), rows indexed by ``P_*``;
  ``dens_n`` (5,) int64 the number of valid entries per row (1 = constant);
- ``hard_x``, ``hard_y`` (n_h,) float64: the hardening table ev_pl (-) and
  pb (MPa) (unused, length 1, for the exponential law).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..card import (PB_FLOOR, Constant, DensityTable, ExponentialModulus,
                    HardeningExponential, MaterialCard)

P_D, P_BETA, P_R, P_E, P_NU = range(5)
(S_ALPHA, S_K, S_EV0, S_RHO_FILL, S_RHO_TH, S_HARD_KIND, S_W, S_D,
 S_E_KIND, S_E_A, S_E_B, S_PB_FLOOR, S_EV_MAX) = range(13)
N_SCALARS = 13
HARD_TABLE, HARD_EXPONENTIAL = 0, 1
E_TABLE, E_EXPONENTIAL = 0, 1


class MaterialArrays(NamedTuple):
    scalars: np.ndarray
    dens_x: np.ndarray
    dens_y: np.ndarray
    dens_n: np.ndarray
    hard_x: np.ndarray
    hard_y: np.ndarray


def pack(card: MaterialCard) -> MaterialArrays:
    params = [card.d, card.beta, card.R, card.E, card.nu]
    n_max = max(len(p.relative_density) if isinstance(p, DensityTable) else 1 for p in params)
    dens_x = np.zeros((5, n_max))
    dens_y = np.zeros((5, n_max))
    dens_n = np.ones(5, dtype=np.int64)
    scalars = np.zeros(N_SCALARS)
    for row, par in enumerate(params):
        scale = math.radians(1.0) if row == P_BETA else 1.0
        if isinstance(par, DensityTable):
            n = len(par.relative_density)
            dens_x[row, :n] = par.relative_density
            dens_y[row, :n] = np.asarray(par.value) * scale
            dens_n[row] = n
        elif isinstance(par, Constant):
            dens_x[row, 0] = 1.0
            dens_y[row, 0] = par.value * scale
        elif isinstance(par, ExponentialModulus):
            scalars[S_E_KIND] = E_EXPONENTIAL
            scalars[S_E_A], scalars[S_E_B] = par.a, par.b
        else:  # pragma: no cover - the card validator admits nothing else
            raise TypeError(par)
    scalars[S_ALPHA] = card.alpha
    scalars[S_K] = card.K
    scalars[S_EV0] = card.ev_pl0
    scalars[S_RHO_FILL] = card.fill_density
    scalars[S_RHO_TH] = card.theoretical_density
    scalars[S_PB_FLOOR] = PB_FLOOR
    scalars[S_EV_MAX] = card.ev_pl_max
    hard = card.hardening
    if isinstance(hard, HardeningExponential):
        scalars[S_HARD_KIND] = HARD_EXPONENTIAL
        scalars[S_W], scalars[S_D] = hard.W, hard.D
        hard_x = np.zeros(1)
        hard_y = np.zeros(1)
    else:
        scalars[S_HARD_KIND] = HARD_TABLE
        hard_x = np.asarray(hard.ev_pl, dtype=float)
        hard_y = np.asarray(hard.pb, dtype=float)
    return MaterialArrays(scalars, dens_x, dens_y, dens_n, hard_x, hard_y)
