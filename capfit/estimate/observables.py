"""Observables: measured data, their noise model, and weighted residuals.

A density map measured on ``S`` specimens at ``P`` photos is modelled as

    m[s, i] = f_i(theta) + b + e[s, i],    e ~ N(0, sigma^2) independent,

with ``f_i`` the FE density averaged over photo i's footprint and ``b`` the map's
measurement bias (segmentation, polishing, calibration of the image analysis),
a nuisance offset shared by every photo.  The specimen mean of photo i has
variance ``sigma^2 / n_i`` (n_i specimens with a finite value), so the weights are
``n_i``; ``b`` is profiled out (its least-squares value for every theta), which is the
same as projecting the weighted residuals and sensitivities onto the complement of
the constant.  ``sigma^2`` is not assumed: inference uses the residual variance of the
fit (which includes any misfit of the model), and the specimen scatter (pure error) is
reported beside it.
"""
from __future__ import annotations

import numpy as np


class MapObservable:
    """A measured map: ``by_specimen`` (S, P) densities at the photos used (NaN = missing).

    ``offset``: profile a measurement bias b out of the fit (default); False trusts the map's
    absolute level.
    """

    kind = "map"

    def __init__(self, by_specimen, offset: bool = True):
        m = np.atleast_2d(np.asarray(by_specimen, dtype=float))
        if m.ndim != 2:
            raise ValueError(f"map measurement must be a (specimen, photo) array, got shape {m.shape}")
        count = np.isfinite(m).sum(axis=0)
        if not count.any():
            raise ValueError("map measurement has no finite density")
        self.used = count > 0                       # photos with at least one specimen
        self.count = count[self.used].astype(float)
        mm = m[:, self.used]
        self.mean = np.nanmean(mm, axis=0)
        self.offset = bool(offset)
        dev = np.where(np.isfinite(mm), mm - self.mean, 0.0)
        self.pure_error_dof = int((self.count - 1).sum())
        self.pure_error_var = float((dev ** 2).sum() / self.pure_error_dof) if self.pure_error_dof else None
        self._sw = np.sqrt(self.count)

    @property
    def n(self) -> int:
        """Number of residuals."""
        return int(self.used.sum())

    @property
    def n_nuisance(self) -> int:
        return int(self.offset)

    def _sim(self, sim) -> np.ndarray:
        s = np.asarray(sim, dtype=float)
        if s.shape[0] != self.used.size:
            raise ValueError(f"simulated map has {s.shape[0]} photos, the measurement {self.used.size}")
        return s[self.used]

    def bias(self, sim) -> float:
        """The profiled measurement bias b (g/cm3): weighted mean of measured - simulated."""
        if not self.offset:
            return 0.0
        d = self.mean - self._sim(sim)
        return float((self.count * d).sum() / self.count.sum())

    def residual(self, sim) -> np.ndarray:
        """Weighted residuals sqrt(n_i) (f_i + b - m_i), b profiled: shape (P_used,), g/cm3."""
        return self._sw * (self._sim(sim) + self.bias(sim) - self.mean)

    def jacobian(self, dsim) -> np.ndarray:
        """Weighted, offset-projected sensitivities: dsim (P, k) d f / d theta -> (P_used, k)."""
        d = self._sim(dsim)
        d = d.reshape(d.shape[0], -1)
        if self.offset:
            d = d - (self.count[:, None] * d).sum(axis=0) / self.count.sum()
        return self._sw[:, None] * d
