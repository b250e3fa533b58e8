"""2-D polynomial density map on centred and scaled coordinates.

rho(r, z) = sum_k b_k X^i_k Z^j_k over all i + j <= order, with
X = (r - centre_r) / scale_r and Z = (z - centre_z) / scale_z (centre the
midpoint and scale the half-range of the fitted positions, so the design matrix
stays well conditioned).  Order 4 has the 15 terms of the dissertation's
Equation 27.  Terms are ordered by total degree, then by falling power of X.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .manifest import cluster


class OrderError(ValueError):
    """The data cannot determine a polynomial of the requested order."""


def exponents(order: int) -> np.ndarray:
    """(n_terms, 2) int powers (i of X, j of Z); n_terms = (order+1)(order+2)/2."""
    return np.array([(d - j, j) for d in range(order + 1) for j in range(d + 1)], dtype=np.int64)


def term_labels(order: int) -> list[str]:
    def one(var, p):
        return "" if p == 0 else var if p == 1 else f"{var}^{p}"
    return [("*".join(s for s in (one("X", i), one("Z", j)) if s) or "1") for i, j in exponents(order)]


@dataclass(frozen=True)
class PolyFit:
    """A fitted map: coefficients (n_terms,) in the density's unit; centre, scale (2,) mm."""

    order: int
    coefficients: np.ndarray
    centre: tuple[float, float]
    scale: tuple[float, float]
    r2: float
    rmse: float
    n_points: int

    def design(self, r, z) -> np.ndarray:
        """(n, n_terms) design matrix at positions r, z (mm)."""
        return design_matrix(r, z, self.order, self.centre, self.scale)

    def __call__(self, r, z) -> np.ndarray:
        return self.design(r, z) @ self.coefficients


def design_matrix(r, z, order: int, centre, scale) -> np.ndarray:
    X = (np.asarray(r, float) - centre[0]) / scale[0]
    Z = (np.asarray(z, float) - centre[1]) / scale[1]
    e = exponents(order)
    return X[:, None] ** e[None, :, 0] * Z[:, None] ** e[None, :, 1]


def frame(r, z) -> tuple[tuple[float, float], tuple[float, float]]:
    """Centre (midpoint) and scale (half-range, 1 where the range is 0) of the positions, mm."""
    out_c, out_s = [], []
    for v in (np.asarray(r, float), np.asarray(z, float)):
        lo, hi = float(v.min()), float(v.max())
        out_c.append(0.5 * (lo + hi))
        out_s.append(0.5 * (hi - lo) if hi > lo else 1.0)
    return tuple(out_c), tuple(out_s)


def supported_order(r, z, tol: float, max_order: int = 8) -> int:
    """Largest order the positions determine: >= order+1 distinct positions along r and along z
    (distinct within tol, mm), at least as many points as terms, and a full-rank design; -1 if none."""
    r, z = np.asarray(r, float), np.asarray(z, float)
    if len(r) == 0:
        return -1
    n_r = int(cluster(r, tol).max()) + 1
    n_z = int(cluster(z, tol).max()) + 1
    centre, scale = frame(r, z)
    best = -1
    for p in range(min(n_r, n_z, max_order + 1)):
        n_terms = (p + 1) * (p + 2) // 2
        if len(r) < n_terms:
            break
        if np.linalg.matrix_rank(design_matrix(r, z, p, centre, scale)) < n_terms:
            break
        best = p
    return best


def check_order(r, z, order: int, tol: float) -> None:
    """OrderError unless the positions (n,) determine a polynomial map of ``order``."""
    r, z = np.asarray(r, float), np.asarray(z, float)
    n_r = int(cluster(r, tol).max()) + 1 if len(r) else 0
    n_z = int(cluster(z, tol).max()) + 1 if len(z) else 0
    n_terms = (order + 1) * (order + 2) // 2
    best = supported_order(r, z, tol, max_order=order)
    if best < order:
        support = f"the data support order {best} at most" if best >= 0 else "the data support no fit"
        raise OrderError(
            f"a polynomial of order {order} ({n_terms} terms) needs at least {order + 1} distinct positions "
            f"along r and along z and {n_terms} points; after exclusion there are {n_r} along r, {n_z} along z "
            f"and {len(r)} points: {support}")


def fit(r, z, values, order: int = 4, tol: float = 0.05) -> PolyFit:
    """Least-squares polynomial map of `values` (n,) at positions r, z (n,) mm."""
    r, z, values = (np.asarray(a, float) for a in (r, z, values))
    check_order(r, z, order, tol)
    centre, scale = frame(r, z)
    A = design_matrix(r, z, order, centre, scale)
    coef, *_ = np.linalg.lstsq(A, values, rcond=None)
    resid = values - A @ coef
    ss_res = float(resid @ resid)
    dev = values - values.mean()
    ss_tot = float(dev @ dev)
    r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 else (1.0 if ss_res == 0 else 0.0)
    return PolyFit(order, coef, centre, scale, r2, float(np.sqrt(ss_res / len(values))), len(values))


def compare_orders(r, z, values, orders=(2, 3, 4, 5), tol: float = 0.05) -> list[dict]:
    """Per order: n_terms, r2, rmse and the leave-one-out cross-validated RMSE.

    Leave-one-out residuals of least squares are e_i / (1 - h_ii), h the hat
    matrix's diagonal, so no refits are needed.  Orders the positions cannot
    determine are listed with supported=False and NaN figures.
    """
    r, z, values = (np.asarray(a, float) for a in (r, z, values))
    best = supported_order(r, z, tol, max_order=max(orders))
    rows = []
    for p in orders:
        row = {"order": p, "n_terms": (p + 1) * (p + 2) // 2, "supported": p <= best,
               "r2": np.nan, "rmse": np.nan, "cv_rmse": np.nan}
        if p <= best:
            f = fit(r, z, values, p, tol)
            A = f.design(r, z)
            q, _ = np.linalg.qr(A)
            h = np.einsum("ij,ij->i", q, q)
            e = values - A @ f.coefficients
            loo = np.where(h < 1 - 1e-12, e / np.maximum(1 - h, 1e-300), np.inf)
            row.update(r2=f.r2, rmse=f.rmse, cv_rmse=float(np.sqrt(np.mean(loo**2))))
        rows.append(row)
    return rows
