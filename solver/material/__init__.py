"""The DPC material point update (dpc-model.md), vectorised over integration points.

A material is a pure point function ``(strain increment, state_n) -> (stress,
state, tangent)``: nothing here keeps state, so a caller that cuts an increment
back simply calls again with the state it committed last (commit/rollback).

Voigt order everywhere: ``xx, yy, zz, xy, yz, xz``; strains carry engineering
shear (gamma = 2 eps); stresses are tension positive, MPa.  For axisymmetric
analyses map (r, z, theta, rz) -> (xx, yy, zz, xy).
"""
from __future__ import annotations

from functools import cache
from typing import NamedTuple

import numpy as np

from .arrays import MaterialArrays, pack  # noqa: F401
from .codes import STATUS_NAMES, SURFACE_NAMES, Status, Surface  # noqa: F401


def pressure_and_mises(stress) -> tuple[np.ndarray, np.ndarray]:
    """p = -tr(sigma)/3 (compression positive) and von Mises q of Voigt stresses (..., 6), MPa.

    The array form of the kernels' per-point ``surfaces.stress_invariants`` (which also gives t),
    for result fields.  Two are kept because the kernel's runs inside numba loops without
    allocating, and the two sum J2 in different orders: one in place of the other would move the
    result datasets' q by round-off (tests/test_material_invariant.py checks they agree).
    """
    s = np.asarray(stress, dtype=float)
    p = -(s[..., 0] + s[..., 1] + s[..., 2]) / 3.0
    dev = s[..., :3] + p[..., None]
    q = np.sqrt(1.5 * (np.sum(dev**2, axis=-1) + 2.0 * np.sum(s[..., 3:] ** 2, axis=-1)))
    return p, q


class PointUpdate(NamedTuple):
    stress: np.ndarray      # (n, 6) MPa, tension positive
    ev_pl: np.ndarray       # (n,) volumetric inelastic strain, compaction positive
    eps_pl: np.ndarray      # (n, 6) plastic strain (engineering shear)
    tangent: np.ndarray     # (n, 6, 6) consistent tangent d stress / d strain, MPa
    surface: np.ndarray     # (n,) int8, Surface codes
    status: np.ndarray      # (n,) int8, Status codes (0 = ok)
    substeps: np.ndarray    # (n,) int32 substeps used


def update(arrays: MaterialArrays, strain_increment, stress_n, ev_pl_n, eps_pl_n, density_n,
           substeps: int = 0) -> PointUpdate:
    """Backward-Euler DPC update of n integration points.

    strain_increment, stress_n, eps_pl_n: (n, 6); ev_pl_n, density_n: (n,) with
    density in g/cm3 at the start of the increment (density-dependent
    parameters are evaluated there).  ``substeps=0`` chooses substeps
    adaptively; a positive value fixes their number (Taylor tests).
    """
    de = np.ascontiguousarray(strain_increment, dtype=np.float64).reshape(-1, 6)
    n = de.shape[0]
    return update_contiguous(arrays, de, np.ascontiguousarray(stress_n, dtype=np.float64).reshape(n, 6),
                             np.ascontiguousarray(ev_pl_n, dtype=np.float64).reshape(n),
                             np.ascontiguousarray(eps_pl_n, dtype=np.float64).reshape(n, 6),
                             np.ascontiguousarray(density_n, dtype=np.float64).reshape(n), substeps)


def update_outputs(n: int) -> PointUpdate:
    """Uninitialised result arrays of n points, for update_contiguous's ``out``."""
    return PointUpdate(np.empty((n, 6)), np.empty(n), np.empty((n, 6)), np.empty((n, 6, 6)),
                       np.empty(n, np.int8), np.empty(n, np.int8), np.empty(n, np.int32))


def update_contiguous(arrays: MaterialArrays, strain_increment, stress_n, ev_pl_n, eps_pl_n, density_n,
                      substeps: int = 0, out: PointUpdate | None = None) -> PointUpdate:
    """``update`` for callers that already hold C-contiguous float64 arrays of the shapes (n, 6),
    (n, 6), (n,), (n, 6), (n,): no conversion, no check (the material-point driver calls it per
    Newton trial, where update's conversions cost more than the kernel).  ``out``
    (update_outputs(n), not aliasing the inputs) is written and returned; None: new arrays."""
    n = strain_increment.shape[0]
    if out is None:
        out = update_outputs(n)
    _update_points()(*arrays, strain_increment, stress_n, ev_pl_n, eps_pl_n, density_n, int(substeps), *out)
    return out


@cache
def _update_points():
    """The kernel, imported on first use (importing numba is slow) and then held: an import
    statement per call costs a few microseconds, a fifth of a small update."""
    from .kernels import update_points
    return update_points
