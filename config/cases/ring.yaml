# The dissertation's calibration ring (its chapters 3-4):
# FLC2-4808 iron powder, OD 22.4 mm, ID 14.7 mm, fill height 31.0 mm pressed to 15.5 mm
# (compression ratio 2) on a double-action press; rigid die, core rod and punches; punches
# tied to the powder; Coulomb friction 0.17 on die wall and core rod (Kwon et al. 1997).
#
# Material: ../ring-material.yaml (Table 5 / 12: d = 26.2 MPa, beta = 77.1 deg, ev_pl0 = 0.01,
# K = 1, E = 0.7194 exp(0.7641 rho) GPa, nu = 0.29, fill 3.2 g/cm3; R = 0.88, alpha = 0.09 are
# the seed's calibrated values, overridden per design point by the workflow).
# Hardening law: the seed used Coube & Riedel's (2000) piecewise-linear table without giving its
# numbers.  The card uses the dissertation's Equation 12 instead, ev_pl = W (1 - exp(-D pb)),
# with W = 0.9073 (ev_pl0 + ln(7.85/3.2), compaction to theoretical density) and
# D = 0.0031 1/MPa (pb = 600 MPa gives a plastic density of 6.8 g/cm3, typical of
# water-atomised iron powder).  Digits of Tables 7 and 8 therefore differ; trends compare.
material: ../ring-material.yaml
columns:
  - r: [7.35, 11.2]          # mm: inner (core rod) and outer (die) radius
    fill: [0.0, 31.0]        # z of the lower and upper punch faces at fill, mm
    final: [7.75, 23.25]     # double action: both punches travel 7.75 mm, mid-height stays at 15.5
core_rod: true
friction: {die: 0.17, core_rod: 0.17, punch: tied}
process: double
# 16 x 127 = 2032 elements (the issue asks for at least 2,000 in the default mesh).
mesh: {size: 0.245}
unloading: false             # results at the end of pressing, as the seed took them
