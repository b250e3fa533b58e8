"""Regenerate the example test sheets of this folder (deterministic; no noise).

A made-up iron powder: E = 719.4 exp(0.7641 rho) MPa, nu = 0.29; d and beta at
three densities; Equation 12 hardening W = 0.9, D = 0.004 1/MPa with ev_pl0 = 0.01,
fill 3.2, theoretical 7.85 g/cm3.  Frequencies come from the ASTM E1876-15
formulas run forwards; strengths from the shear line through the two failure points.
Run:  python tests/data/material_tests/make_sheets.py
"""
import math
from pathlib import Path

from capfit.reductions.elastic import flexural_correction, torsional_shape_factor
from capfit.reductions.hardening import closed_die_stresses

HERE = Path(__file__).parent
RHO0, EV0, W, D = 3.2, 0.01, 0.9, 0.004


def bars():
    rows = ["group,mass_g,length_mm,width_mm,thickness_mm,f_flexural_hz,f_torsional_hz"]
    for group, rho in (("A", 6.0), ("B", 6.6), ("C", 7.2)):
        for L, b, t in ((80.0, 12.0, 6.0), (90.0, 10.0, 5.0)):
            E, nu = 719.4 * math.exp(0.7641 * rho), 0.29
            G = E / (2 * (1 + nu))
            m = rho * L * b * t / 1000.0
            ff = math.sqrt(E * 1e6 / (0.9465 * m / b * (L / t) ** 3 * flexural_correction(t / L, nu)))
            ft = math.sqrt(G * 1e6 * b * t / (4 * L * m * torsional_shape_factor(b, t, L)))
            rows.append(f"{group},{m!r},{L},{b},{t},{ff!r},{ft!r}")
    return rows


def strength():
    rows = ["group,test,load_N,diameter_mm,thickness_mm,density_g_cm3"]
    for group, rho, d, beta in (("A", 6.0, 4.0, 60.0), ("B", 6.6, 7.0, 63.0), ("C", 7.2, 11.0, 66.0)):
        tb = math.tan(math.radians(beta))
        sc, st = d / (1 - tb / 3), d / (math.sqrt(13) - 2 * tb / 3)
        Dm, L = 12.0, 6.0
        rows.append(f"{group},uniaxial,{sc * math.pi * Dm ** 2 / 4!r},{Dm},{2 * Dm},{rho}")
        rows.append(f"{group},brazilian,{st * math.pi * L * Dm / 2!r},{Dm},{L},{rho}")
    return rows


def compacted_density(pb):
    """Plastic density (g/cm3) once the cap has reached pb (MPa): Equation 12 from fill."""
    ev = W * (1 - math.exp(-D * pb))
    return RHO0 * math.exp(ev - EV0)


def isostatic():
    rows = ["pressure_MPa,density_g_cm3"]
    for p in range(50, 701, 50):
        rows.append(f"{p},{compacted_density(p)!r}")
    return rows


def closed_die():
    rows = ["axial_stress_MPa,density_g_cm3"]
    for p in range(50, 701, 50):
        sz, _ = closed_die_stresses(float(p), 26.2, 77.1, 0.88, 0.05)
        rows.append(f"{float(sz)!r},{compacted_density(p)!r}")
    return rows


if __name__ == "__main__":
    for name, rows in (("bars", bars()), ("strength", strength()), ("isostatic", isostatic()),
                       ("closed_die", closed_die())):
        (HERE / f"{name}.csv").write_text("\n".join(rows) + "\n")
