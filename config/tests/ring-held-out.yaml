# A virtual lab away from the bundled truth, on the default ring: the workflow computes its own truth
# (R 1.1, alpha 0.04, mu 0.10 on a 0.15 mm mesh) and measures on it the map of three sectioned rings,
# the four constant-p shear tests of the bundled plan and the press record of both punches; R, alpha
# and mu are calibrated from a start far from it.  No verification part (the hub's committed truth is
# of the default material).  docs/estimation.md quotes its result:
#     snakemake --cores 2 results/ring-held-out/calibration.yaml --configfile config/tests/ring-held-out.yaml
# (the target before --configfile, which takes every following word as a config file)
case: ring-held-out

calibration:
  fe_case: config/cases/ring.yaml
  measurement:
    demo:
      truth_parameters: {R: 1.1, alpha: 0.04, mu: 0.10}
      truth_mesh: 0.15
      lab_test_plan: data/ring/lab_tests_plan.csv
      press_plan: data/ring/press_plan.csv
      region: {r: [7.35, 11.2], z: [15.5, 23.25]}
      symmetry: [z_min]
      photo: [0.50, 0.65]
      pixels: [260, 338]
      specimens: [A, B, C]
      seed: 2010
    exclude: {columns: 1, rows: 2}
  parameters:
    R: {lower: 0.01, upper: 1.5, start: 1.3}
    alpha: {lower: 0.01, upper: 0.22, start: 0.15}
    mu: {lower: 0.05, upper: 0.35, start: 0.25}
  precision: {R: 0.03, alpha: 0.01, mu: 0.02}
