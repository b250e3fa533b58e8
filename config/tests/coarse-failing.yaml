# The coarse calibration (config/tests/coarse.yaml) with an increment cap, so that design
# points at R >= about 0.95 fail deterministically: the cluster test (tests/test_slurm.py)
# checks that failed FE runs are recorded results and the optimisation goes on, on SLURM as
# locally.
case: coarse-failing

calibration:
  fe_case: config/tests/ring-coarse-capped.yaml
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
  fixed: {alpha: 0.09}                     # the switch the identifiability study calls for
  method: rsm                              # the seed's search, with its r objective
  objective: r
  rmse_max: 0.1
  absobj: 1.0e-5
  maxdes: 12
  n_boot: 200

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
