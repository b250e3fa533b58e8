"""Isotropic linear-elastic point update with the DPC material API's signature.

``update(arrays, strain_increment, stress_n, ev_pl_n, eps_pl_n, density_n,
substeps=0) -> PointUpdate`` exactly as :func:`solver.material.update`
(Voigt xx, yy, zz, xy, yz, xz; engineering shear; MPa, tension positive), but
the response is hypoelastic, ``stress = stress_n + D(rho_n) : de``, with E and
nu read from the packed card at the start-of-increment density by the material
kernel's own functions (:mod:`solver.material.surfaces`).  Used for
patch tests and as a stand-in while no plastic kernel is wanted.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..material import PointUpdate
from ..material.surfaces import elastic_parameters, elastic_stiffness


@njit(cache=True)
def young_poisson_many(scalars, dens_x, dens_y, dens_n, rho):
    """(E MPa, nu) of the material kernel at densities rho (n,) g/cm3 -> E (n,), nu (n,)."""
    n = rho.shape[0]
    E = np.empty(n)
    nu = np.empty(n)
    for i in range(n):
        E[i], nu[i] = elastic_parameters(scalars, dens_x, dens_y, dens_n, rho[i])
    return E, nu


@njit(cache=True)
def _elastic_points(scalars, dens_x, dens_y, dens_n, de, stress_n, ev_pl_n, eps_pl_n, density_n,
                    stress, ev_pl, eps_pl, tangent, surface, status, substeps):
    for i in range(de.shape[0]):
        E, nu = elastic_parameters(scalars, dens_x, dens_y, dens_n, density_n[i])
        elastic_stiffness(E, nu, tangent[i])
        bad = False
        for a in range(6):
            s = stress_n[i, a]
            for b in range(6):
                s += tangent[i, a, b] * de[i, b]
            stress[i, a] = s
            eps_pl[i, a] = eps_pl_n[i, a]
            if not math.isfinite(s):
                bad = True
        ev_pl[i] = ev_pl_n[i]
        surface[i] = 0
        status[i] = 3 if bad else 0
        substeps[i] = 1


def update(arrays, strain_increment, stress_n, ev_pl_n, eps_pl_n, density_n, substeps: int = 0) -> PointUpdate:
    """Linear-elastic update of n points; arguments and result as :func:`solver.material.update`."""
    de = np.ascontiguousarray(strain_increment, dtype=np.float64).reshape(-1, 6)
    n = de.shape[0]
    out = PointUpdate(np.empty((n, 6)), np.empty(n), np.empty((n, 6)), np.empty((n, 6, 6)),
                      np.empty(n, np.int8), np.empty(n, np.int8), np.empty(n, np.int32))
    _elastic_points(arrays.scalars, arrays.dens_x, arrays.dens_y, arrays.dens_n, de,
                    np.ascontiguousarray(stress_n, dtype=np.float64).reshape(n, 6),
                    np.ascontiguousarray(ev_pl_n, dtype=np.float64).reshape(n),
                    np.ascontiguousarray(eps_pl_n, dtype=np.float64).reshape(n, 6),
                    np.ascontiguousarray(density_n, dtype=np.float64).reshape(n), *out)
    return out
