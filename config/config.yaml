# The embedded default: calibrate R, alpha and the wall friction mu of the dissertation's ring against a
# virtual experiment (three specimens of synthetic micrographs of a known truth,
# R = 0.88, alpha = 0.09, mu = 0.17, computed on a finer mesh), then verify on a three-level hub.
# Every key is described in config/schema.yaml (types, bounds, defaults).
case: ring

calibration:
  fe_case: config/cases/ring.yaml
  measurement:
    demo:                                  # a virtual experiment; give manifest + plan for real photos
      truth: data/ring/truth.nc
      region: {r: [7.35, 11.2], z: [15.5, 23.25]}   # upper half of the wall: z = 15.5 is the mid-plane
      symmetry: [z_min]
      photo: [0.50, 0.65]                  # mm along r and z: 7 columns x 11 rows
      pixels: [260, 338]                   # 1.9 um per pixel
      specimens: [A, B, C]
      seed: 2010
    exclude: {columns: 1, rows: 2}         # the dissertation's edge exclusion
  parameters:
    R: {lower: 0.01, upper: 1.5, start: 0.3}
    alpha: {lower: 0.01, upper: 0.22, start: 0.05}
    mu: {lower: 0.05, upper: 0.35, start: 0.12}   # die and core-rod wall friction (the truth's is 0.17)
  # The map alone hardly separates R from alpha (it determines about R + 5 alpha): four
  # constant-p shear tests of compacts pre-compacted at 300 MPa (a virtual lab's, made by
  # python -m capfit labtests synth data/ring/lab_tests_plan.csv --material config/ring-material.yaml
  #   --set R=0.88 --set alpha=0.09 --seed 2012 -o data/ring/lab_tests.csv) join it in the fit.
  lab_tests: data/ring/lab_tests.csv
  # The press's force-travel record of both punches (7 readings, sigma 2 %; the truth's FE run on
  # the finer mesh, python data/make_press_record.py).
  press_record: data/ring/press_record.csv
  # Weighted least squares with the map's bias profiled out, searched by Gauss-Newton on the
  # ring's mesh coarsened by 2 and finished on its own mesh (docs/estimation.md).  A parameter
  # is reported identifiable when its 95 % interval, discretisation allowance included, lies
  # inside its bounds and is no wider than +- precision; otherwise the report says which
  # combination the data determine.
  precision: {R: 0.03, alpha: 0.01, mu: 0.02}

verification:
  fe_case: config/cases/hub.yaml
  measurement:
    demo:
      truth: data/hub/truth.nc
      region: {r: [5.0, 20.0], z: [3.0, 8.0]}   # the band all three levels share
      symmetry: []
      photo: [1.5, 0.5]                    # 10 x 10 photos, as the seed's verification part
      pixels: [390, 130]
      specimens: [A, B, C]
      seed: 2011
    exclude: {columns: 1, rows: 1}         # z = 3 and 8 are punch faces of the middle level
