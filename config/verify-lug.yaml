# The default calibration (config/config.yaml: R, alpha and mu on the ring) verified on the
# dissertation's three-dimensional part instead of the hub: the lug of config/cases/lug.yaml at the
# case's 0.5 mm elements (the seed's resolution).  Given after the default config, whose keys it
# overrides (a key given as null is removed):
#     snakemake --cores 2 --configfile config/config.yaml config/verify-lug.yaml
# The lug's virtual experiment photographs its own truth run (the ring's truth R 0.88, alpha 0.09,
# mu 0.17) on the measured section, the plane y = 0 through the ear-hole centres.  The truth runs
# on the verification's 0.5 mm mesh too (a finer 3-D truth costs hours on 2 cores): the map
# difference is then the calibration's parameter error and the image analysis, not the mesh.
case: ring-lug

verification:
  fe_case: config/cases/lug.yaml
  measurement:
    section: {point: [0.0, 0.0], direction: [1.0, 0.0]}   # y = 0: s = x, through the ear-hole centres
    demo:
      truth: null                          # the hub's committed truth field: not this part's
      truth_parameters: {R: 0.88, alpha: 0.09, mu: 0.17}
      truth_mesh: 0.5
      region: {r: [6.0, 15.0], z: [5.0, 10.0]}   # the body's upper half and the ear up to its hole
      symmetry: []
      photo: [0.9, 0.5]                    # 10 x 10 photos, as the seed's verification part
      pixels: [390, 216]
      specimens: [A, B, C]
      seed: 2012
    exclude: {columns: 1, rows: 1}
