# The coarse calibration of config/tests/coarse.yaml verified on the dissertation's three-dimensional
# part (config/cases/lug.yaml: a body with two ears, four punches; docs/verification-part.md) at
# 1.5 mm elements instead of the case's 0.5 mm, so that it runs in minutes:
#     snakemake --cores 2 --configfile config/tests/lug-verification.yaml
# The lug's virtual experiment photographs the truth run (R 0.88, alpha 0.09 on 1.0 mm elements) on
# the measured section, the plane y = 0 through the ear-hole centres.
case: lug-verification

calibration:
  fe_case: config/tests/ring-coarse.yaml
  measurement:
    demo:
      truth: data/tests/ring-coarse/truth.nc
      region: {r: [7.35, 11.2], z: [15.5, 23.25]}
      symmetry: [z_min]
      photo: [0.77, 0.775]                 # 5 x 10 photos
      pixels: [240, 240]
      pore_radius: 5.0
      specimens: [A, B, C]
      seed: 7
    exclude: {columns: 1, rows: 1}
    order: 2
  parameters:
    R: {lower: 0.01, upper: 1.5, start: 0.5}
  fixed: {alpha: 0.09}                     # the map alone cannot separate R and alpha
  # The search runs on the ring coarsened to 1.4 mm, where R comes out near 0.5: the mesh check
  # (repeating it on the case's 0.7 mm) moves it by about 0.37, and its allowance, 1.25 times
  # that, dominates the interval.  An honest answer for a mesh this coarse.
  precision: {R: 0.5}

verification:
  fe_case: config/cases/lug.yaml
  mesh_size: 1.5
  measurement:
    section: {point: [0.0, 0.0], direction: [1.0, 0.0]}   # y = 0: s = x, through the ear-hole centres
    demo:
      truth_parameters: {R: 0.88}          # alpha is fixed at 0.09 by the calibration
      truth_mesh: 1.0
      region: {r: [6.0, 15.0], z: [5.0, 10.0]}   # the body's upper half and the ear up to its hole
      photo: [0.9, 0.5]                    # 10 x 10 photos, as the seed's verification part
      pixels: [240, 130]
      pore_radius: 5.0
      specimens: [A, B, C]
      seed: 2012
    exclude: {columns: 1, rows: 1}
    order: 2
