# A deliberately coarse calibration for the end-to-end tests (tests/test_workflow.py) and the
# cluster tests: coarse meshes whose own FE fields are the truth (data/make_truth.py), few,
# small photos, a short search.  snakemake --cores 2 --configfile config/tests/coarse.yaml
case: coarse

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
  # (repeating it on the case's 0.7 mm) moves it by about 0.4, and the third mesh (0.35 mm) shows
  # the map not converging there, so the allowance covers the bounds.  An honest answer for a mesh
  # this coarse.
  precision: {R: 0.5}

verification:
  fe_case: config/tests/hub-coarse.yaml
  measurement:
    demo:
      truth: data/tests/hub-coarse/truth.nc
      region: {r: [5.0, 20.0], z: [3.0, 8.0]}
      photo: [3.0, 1.0]                    # 5 x 5 photos
      pixels: [240, 80]
      pore_radius: 5.0
      specimens: [A, B]
      seed: 8
    exclude: {columns: 1, rows: 1}
    order: 2
