"""Observables: measured data, their noise model, and weighted residuals.

A density map measured on ``S`` specimens at ``P`` photos is modelled as

    m[s, i] = f_i(theta) + b + e[s, i],    e ~ N(0, sigma^2) independent,

with ``f_i`` the FE density averaged over photo i's footprint and ``b`` the map's
measurement bias (segmentation, polishing, calibration of the image analysis),
a nuisance offset shared by every photo.  With ``scale`` the bias is affine,
``b + c f_i`` (a pore fraction misjudged in proportion, as a biased threshold does);
``b`` and ``c`` are then profiled by variable projection (Golub and Pereyra 1973) with
Kaufman's (1975) Jacobian ``(1 + c) (I - H) W^1/2 df``, H the weighted hat matrix of
``[1, f]``.  The specimen mean of photo i has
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
    absolute level.  ``scale``: also profile a proportional bias c f.
    """

    kind = "map"

    def __init__(self, by_specimen, offset: bool = True, scale: bool = False):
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
        self.scale = bool(scale)
        self.offset = bool(offset) or self.scale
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
        return int(self.offset) + int(self.scale)

    def _sim(self, sim) -> np.ndarray:
        s = np.asarray(sim, dtype=float)
        if s.shape[0] != self.used.size:
            raise ValueError(f"simulated map has {s.shape[0]} photos, the measurement {self.used.size}")
        return s[self.used]

    def _basis(self, sim) -> np.ndarray:
        """(P_used, m) weighted nuisance columns: 1 and, with scale, the simulated map."""
        cols = [np.ones(self.n)] + ([self._sim(sim)] if self.scale else [])
        return self._sw[:, None] * np.column_stack(cols)

    def nuisance(self, sim) -> tuple[float, float]:
        """Profiled (b, c) of measured ~ f + b + c f (g/cm3, -); (0, 0) without bias."""
        if not self.offset:
            return 0.0, 0.0
        coef = np.linalg.lstsq(self._basis(sim), self._sw * (self.mean - self._sim(sim)), rcond=None)[0]
        return float(coef[0]), (float(coef[1]) if self.scale else 0.0)

    def bias(self, sim) -> float:
        """The profiled offset b (g/cm3)."""
        return self.nuisance(sim)[0]

    def residual(self, sim) -> np.ndarray:
        """Weighted residuals sqrt(n_i) ((1 + c) f_i + b - m_i), b, c profiled: (P_used,), g/cm3."""
        b, c = self.nuisance(sim)
        return self._sw * ((1 + c) * self._sim(sim) + b - self.mean)

    def jacobian(self, dsim, sim) -> np.ndarray:
        """Weighted, nuisance-projected sensitivities: dsim (P, k) df/dtheta at sim -> (P_used, k)."""
        d = self._sim(dsim)
        d = self._sw[:, None] * d.reshape(d.shape[0], -1)
        if not self.offset:
            return d
        B = self._basis(sim)
        return (1 + self.nuisance(sim)[1]) * (d - B @ np.linalg.lstsq(B, d, rcond=None)[0])


class KnownNoiseObservable:
    """Measured values y (n,) with given standard deviations sigma (n,): residuals (f - y) / sigma.

    For measurements whose noise the lab states (material tests, :mod:`capfit.labtests`); no
    nuisance parameters.
    """

    kind = "known_noise"

    def __init__(self, value, sigma):
        self.value = np.asarray(value, dtype=float).ravel()
        self.sigma = np.asarray(sigma, dtype=float).ravel()
        if self.value.size == 0 or self.value.shape != self.sigma.shape:
            raise ValueError(f"need as many sigma as values (and at least one): got {self.value.size} "
                             f"values and {self.sigma.size} sigma")
        if not (np.all(np.isfinite(self.value)) and np.all(np.isfinite(self.sigma)) and np.all(self.sigma > 0)):
            raise ValueError("measured values must be finite and their sigma finite and > 0")

    @property
    def n(self) -> int:
        return int(self.value.size)

    def residual(self, sim) -> np.ndarray:
        s = np.asarray(sim, dtype=float).ravel()
        if s.shape != self.value.shape:
            raise ValueError(f"simulated values: {s.size}, measured: {self.value.size}")
        return (s - self.value) / self.sigma

    def jacobian(self, dsim) -> np.ndarray:
        """dsim (n, k) d f / d theta -> (n, k) in units of sigma."""
        return np.asarray(dsim, dtype=float).reshape(self.n, -1) / self.sigma[:, None]

    def to_state(self, labels=None) -> dict:
        labels = [str(x) for x in labels] if labels is not None else [f"value {i + 1}" for i in range(self.n)]
        return {"value": self.value.tolist(), "sigma": self.sigma.tolist(), "label": labels}
