$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  Configuration of the DPC calibration workflow (config/config.yaml).  Paths are
  relative to the working directory.  Defaults are filled in by the validator.
type: object
definitions:
  measurement:
    type: object
    description: Where the measured density map comes from, and how it is analysed.
    properties:
      manifest:
        type: string
        description: Manifest CSV of real micrographs (docs/micrographs.md); needs `plan`.
      plan:
        type: string
        description: YAML with the `measurement:` registration of each specimen onto the section (docs/micrographs.md).
      demo:
        type: object
        description: A virtual experiment (capfit synth) of a committed truth field, used when no manifest is given.
        properties:
          truth: {type: string, description: "netCDF with density and centroids r, z (mm); or give truth_parameters"}
          truth_parameters:
            type: object
            description: >
              Instead of a truth file: material values of the truth, e.g. {R: 0.62, alpha: 0.05}; the
              workflow runs the part's FE case at them on the mesh truth_mesh and photographs that.
              Every calibrated parameter must be given; a fixed one defaults to its fixed value.
            propertyNames: {enum: [d, beta, R, alpha, K, ev_pl0, mu, mu_scale, hardening_scale]}
            additionalProperties: {type: number}
          truth_mesh: {type: number, exclusiveMinimum: 0,
                       description: "element size (mm) of the truth run; default: half the case's"}
          lab_test_plan:
            type: string
            description: >
              calibration only, with truth_parameters: a lab-test sheet whose value column may be empty
              (docs/estimation.md); the workflow measures its tests on the truth's material (the simulated
              value plus Gaussian noise of each row's sigma, seeded from demo.seed's own stream for them) and fits them with the
              map, as calibration.lab_tests would.  Not together with calibration.lab_tests.
          press_plan:
            type: string
            description: >
              calibration only, with truth_parameters: a press-record sheet whose force_kN column may be
              empty; the workflow reads the truth run's punch forces at its travels (plus Gaussian noise of
              each row's sigma_kN, seeded from demo.seed's own stream for it) and fits them with the map, as
              calibration.press_record would.  Not together with calibration.press_record.
          region:
            type: object
            description: The measured region of the section, mm.
            properties:
              r: {type: array, items: {type: number}, minItems: 2, maxItems: 2}
              z: {type: array, items: {type: number}, minItems: 2, maxItems: 2}
            required: [r, z]
          symmetry:
            type: array
            items: {enum: [r_min, r_max, z_min, z_max]}
            default: []
            description: Region boundaries that are symmetry lines (never edge-excluded).
          photo: {type: array, items: {type: number, exclusiveMinimum: 0}, minItems: 2, maxItems: 2,
                  default: [0.5, 0.65], description: "photo size along r and z, mm"}
          pixels: {type: array, items: {type: integer, minimum: 16, maximum: 4096}, minItems: 2, maxItems: 2,
                   default: [150, 195], description: photo size in pixels (width, height)}
          specimens: {type: array, items: {type: string, pattern: "^[A-Za-z0-9_-]+$"}, minItems: 1,
                      default: [A, B, C], description: specimen names}
          seed: {type: integer, minimum: 0, default: 0, description: seed of the virtual experiment}
          pore_radius: {type: number, exclusiveMinimum: 0, default: 6.0,
                        description: median pore radius in pixels (more, smaller pores = less sampling noise)}
          specimen_scatter: {type: number, minimum: 0, maximum: 0.1, default: 0.005,
                             description: relative specimen-to-specimen density offset (standard deviation)}
        required: [region]
        additionalProperties: false
      section:
        type: object
        description: >
          For a prismatic (3-D) part: the measured section, the vertical plane through `point` (x, y mm)
          along `direction`; the map's r is the distance s along the direction from the point, z the
          height (python -m solver section).  Required for prismatic parts, refused for axisymmetric ones.
        properties:
          point: {type: array, items: {type: number}, minItems: 2, maxItems: 2}
          direction: {type: array, items: {type: number}, minItems: 2, maxItems: 2}
        required: [point, direction]
        additionalProperties: false
      exclude:
        type: object
        description: >
          Edge photos dropped next to physical edges of the section (never at symmetry lines).  With a
          manifest, an exclusion given here applies where the plan file gives no measurement.exclude (a
          different one there is refused); not given here, the plan file's decides.
        properties:
          columns: {type: integer, minimum: 0, maximum: 10, default: 1}
          rows: {type: integer, minimum: 0, maximum: 10, default: 2}
        default: {columns: 1, rows: 2}
        additionalProperties: false
      threshold:
        type: string
        pattern: "^(isodata|otsu|fixed:[0-9.]+|rgb:[0-9]+,[0-9]+,[0-9]+)$"
        default: isodata
        description: Pore threshold (capfit measure --threshold).
      pores:
        type: string
        enum: [dark, bright]
        default: dark
        description: >-
          How pores look on the micrographs: dark on bright solid (a bright-field polished section) or
          bright (inverted contrast, dark field; the photos are inverted before the analysis).  A photo
          whose solid fraction reads below 0.5 is refused with this hint (capfit measure --pores).
      order:
        type: integer
        minimum: 1
        maximum: 6
        default: 4
        description: Order of the 2-D polynomial fitted to the measured map (Equation 27 is order 4).
    additionalProperties: false
  parameter:
    type: object
    properties:
      lower: {type: number, description: lower bound}
      upper: {type: number, description: upper bound}
      start: {type: number, description: start value of the search}
    required: [lower, upper, start]
    additionalProperties: false
properties:
  case:
    type: string
    pattern: "^[A-Za-z0-9_-]+$"
    default: ring
    description: Name of the calibration; results go to results/<case>/.
  calibration:
    type: object
    properties:
      fe_case:
        type: string
        description: Case file of the calibration geometry (docs/cases.md).
      mesh_size: {type: number, exclusiveMinimum: 0,
                  description: "element size (mm) of the calibration's case mesh instead of the case file's mesh.size"}
      measurement: {$ref: "#/definitions/measurement"}
      parameters:
        type: object
        description: >
          Calibrated parameters (1 to 4) with bounds and start: card values d, beta, R, alpha, K,
          ev_pl0; mu (every wall's Coulomb friction, one constant) or mu_scale (a factor on the case's
          friction laws, a table mu(rho) keeping its shape); hardening_scale (a factor on the
          hardening law's cap pressure pb).  The seed's search space is R in (0.01, 1.5), alpha in
          (0.01, 0.22).
        propertyNames: {enum: [d, beta, R, alpha, K, ev_pl0, mu, mu_scale, hardening_scale]}
        additionalProperties: {$ref: "#/definitions/parameter"}
        minProperties: 1
        maxProperties: 4
      fixed:
        type: object
        description: "Material values held fixed over the card's, e.g. {alpha: 0.09} to calibrate R alone."
        propertyNames: {enum: [d, beta, R, alpha, K, ev_pl0, mu, mu_scale, hardening_scale]}
        additionalProperties: {type: number}
        default: {}
      method:
        enum: [gauss_newton, rsm]
        default: gauss_newton
        description: >
          gauss_newton: trust-region Gauss-Newton on finite-difference FE sensitivities, weighted least
          squares with the map's bias profiled out, linearised 95 % intervals (docs/estimation.md);
          rsm: the seed's Box-Wilson sequential response surfaces (docs/optimiser.md).
      objective:
        enum: [wls, ssr, r]
        default: wls
        description: >
          wls (gauss_newton only): weighted least squares, specimen-mean photos weighted by their number
          of specimens, with a profiled bias; ssr (rsm): least squares of the photo differences, g2/cm6;
          r (rsm): the seed's, maximise Pearson r subject to RMSE <= rmse_max.
      precision:
        type: object
        description: >
          Largest acceptable 95 % half-width per calibrated parameter, e.g. {R: 0.03, alpha: 0.01}; a
          parameter whose interval is wider (or leaves its bounds) is reported not identifiable.
        propertyNames: {enum: [d, beta, R, alpha, K, ev_pl0, mu, mu_scale, hardening_scale]}
        additionalProperties: {type: number, exclusiveMinimum: 0}
        default: {}
      offset:
        type: boolean
        default: true
        description: "gauss_newton: profile a measurement bias of the map out of the fit (false: trust its level)"
      scale:
        type: boolean
        default: true
        description: >
          gauss_newton: the map's bias is affine, b + c rho (a pore fraction misjudged in proportion, as by
          a biased threshold); false: a constant offset only (docs/estimation.md: the image analysis of
          the virtual experiment biases R by 3-5 standard errors under the constant-offset model)
      fd_step: {type: number, exclusiveMinimum: 0, maximum: 0.1, default: 0.01,
                description: "gauss_newton: forward-difference step, fraction of each bound range"}
      trust_radius: {type: number, exclusiveMinimum: 0, maximum: 1, default: 0.25,
                     description: "gauss_newton: initial trust-region half-width, fraction of each bound range"}
      chi2_tol: {type: number, exclusiveMinimum: 0, default: 0.01,
                 description: "gauss_newton: stop when the next step predicts a chi2 decrease below this many residual variances"}
      max_evaluations: {type: integer, minimum: 2, maximum: 500,
                        description: "gauss_newton: most FE evaluations, profile checks included (default: 8 steps of k + 1 runs for the search, and 2k runs per round of profile_checks)"}
      profile_checks:
        type: integer
        minimum: 0
        maximum: 6
        default: 3
        description: >
          gauss_newton: rounds of FE runs at the ends of the profile-likelihood intervals (the
          search's final mesh; one optimiser step each): the intervals expand the FE at the
          estimate, and where the FE finds an end lower than that expansion puts it, the end is
          moved out along the valley (never in).  0 leaves the intervals on the expansion
          (docs/estimation.md)
      rmse_max:
        type: number
        exclusiveMinimum: 0
        default: 0.5
        description: RMSE constraint (g/cm3) of the r objective.
      compare:
        type: object
        properties:
          variable:
            enum: [density, density_pl]
            default: density
            description: >
              FE density compared with the map: density (fill mass over current volume, exact mass
              balance) or density_pl (rho0 exp(ev_pl - ev_pl0), what an ABAQUS user gets from PEQC4).
          fit:
            type: boolean
            default: false
            description: >
              Compare the polynomial fits of both maps (the seed's choice) instead of the photo values.
          n_sub: {type: integer, minimum: 1, maximum: 50, default: 10,
                  description: samples per photo side for the FE area average}
          at:
            enum: [final, pressed, unloaded, ejected]
            default: final
            description: >
              The FE configuration the micrographs are compared with: final (the end of the case's last
              step; a case with steps [pressing, unloading, ejection] gives the ejected part, which is
              what is cut and photographed), or the end of a named step the case runs (docs/cases.md).
        default: {variable: density, fit: false, n_sub: 10, at: final}
        additionalProperties: false
      absobj: {type: number, exclusiveMinimum: 0, default: 0.001,
               description: "ABSOBJ: stop when the objective improves by less (objective units)"}
      dvconv: {type: number, exclusiveMinimum: 0, default: 0.001,
               description: "DVCONV: stop when the region or step is smaller (coded units of the bounds)"}
      maxdes: {type: integer, minimum: 3, maximum: 500,
               description: "MAXDES: most FE evaluations (default 25 for two parameters, scaled with their number)"}
      lab_tests:
        type: string
        description: >
          gauss_newton: a lab-test sheet (CSV test,preload_MPa,pressure_MPa,strain,quantity,value,sigma;
          docs/estimation.md) of material tests whose values join the map in the fit, each with its
          sigma; simulated at every design point by the material-point driver.  Constant-p shear
          below the cap separates R from alpha, which the map alone does not.
      press_record:
        type: string
        description: >
          gauss_newton: a press record (CSV punch,displacement_mm,force_kN,sigma_kN; punch names as in
          the FE case, lower_0, upper_0, ...) whose forces join the map in the fit, each with its
          sigma; compared at the record's displacements (docs/estimation.md).
      mesh_check:
        type: object
        description: >
          gauss_newton: search on the case's mesh coarsened by `search_coarsening` (element size times
          it), then repeat the search from that estimate on the case's own mesh and report its
          estimate, the intervals widened by the discretisation allowance (grid convergence index of
          the two meshes, order 1, safety factor 1.25; docs/estimation.md).  Disabled, the search
          runs on the case's mesh and the intervals leave the discretisation error out.  Ignored by
          method rsm.
        properties:
          enabled: {type: boolean, default: true, description: run the search on two meshes}
          search_coarsening: {type: number, minimum: 1.5, maximum: 4, default: 2,
                              description: "element size of the search mesh / that of the case's mesh"}
          third_mesh:
            type: boolean
            default: true
            description: >
              also run the case at the search's estimate on the case's mesh refined by
              search_coarsening (one more FE run, the dearest of the calibration, beside the refined
              search): with the two searches' runs there, its changes give the map's observed order of
              convergence, and the discretisation allowance is the estimate's shift that the
              extrapolated error of the case's mesh would cause, where larger than the two searches'
              (docs/estimation.md)
        additionalProperties: false
        default: {enabled: true, search_coarsening: 2}
      max_rounds: {type: integer, minimum: 1, maximum: 200, default: 60,
                   description: most optimiser rounds or steps (Snakemake checkpoints) the workflow walks}
      region_half: {type: number, exclusiveMinimum: 0, maximum: 0.5, default: 0.1,
                    description: initial half-width of the region of interest, fraction of each bound range}
      n_boot: {type: integer, minimum: 100, maximum: 100000, default: 2000,
               description: bootstrap resamples of the measurement for the confidence region}
    required: [fe_case, measurement, parameters]
    additionalProperties: false
  verification:
    type: object
    description: The calibrated parameters run on a second geometry and compared with its measured map.
    properties:
      fe_case: {type: string, description: case file of the verification part}
      mesh_size: {type: number, exclusiveMinimum: 0,
                  description: "element size (mm) of the verification runs instead of the case file's mesh.size"}
      measurement: {$ref: "#/definitions/measurement"}
    required: [fe_case, measurement]
    additionalProperties: false
  material_tests:
    type: object
    description: >
      Material-test sheets (docs/material-tests.md); when given, the workflow builds
      results/<case>/material.yaml from them and every FE case uses it instead of its own card.
    properties:
      bars: {type: string, description: resonant-frequency sheet (CSV)}
      strength: {type: string, description: uniaxial + Brazilian-disc sheet (CSV)}
      isostatic: {type: string, description: isostatic compaction sheet (CSV)}
      closed_die: {type: string, description: closed-die compaction sheet (CSV); converted with R and alpha}
      fill_density: {type: number, exclusiveMinimum: 0, description: g/cm3}
      theoretical_density: {type: number, exclusiveMinimum: 0, description: g/cm3}
      R: {type: number, exclusiveMinimum: 0, description: cap eccentricity (start value; overridden per design point)}
      alpha: {type: number, minimum: 0, description: transition parameter (start value)}
      K: {type: number, minimum: 0.778, maximum: 1, default: 1.0}
      ev_pl0: {type: number, minimum: 0, exclusiveMaximum: 1, default: 0.0}
      E: {type: number, exclusiveMinimum: 0, description: MPa, when no bars sheet}
      nu: {type: number, exclusiveMinimum: -1, exclusiveMaximum: 0.5, description: when no bars sheet}
      d: {type: number, minimum: 0, description: MPa, when no strength sheet}
      beta: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 90, description: degrees, when no strength sheet}
      modulus_law: {enum: [exponential, power, table], default: exponential}
      poisson_law: {enum: [constant, linear, table], default: constant}
      hardening_law: {enum: [table, equation12, exponential], default: table}
      under_load: {type: boolean, default: false, description: densities measured under load (elastic part removed)}
      pb_initial: {type: number, exclusiveMinimum: 0, description: MPa, first table pressure at ev_pl0}
    required: [fill_density, theoretical_density, R, alpha]
    oneOf: [{required: [isostatic]}, {required: [closed_die]}]
    additionalProperties: false
  fe:
    type: object
    properties:
      time_limit_s:
        type: integer
        minimum: 1
        default: 600
        description: >
          Wall-clock limit of one FE run, whole seconds (a Snakemake resource, and resources are
          integers: 0.3 became 0); past it the run is recorded as failed.
      runtime_min:
        type: integer
        minimum: 1
        default: 15
        description: Scheduler runtime request of one FE job, minutes (above the time limit).
      mem_mb: {type: integer, minimum: 100, default: 1000,
               description: "memory request of one FE job, MB (a default-mesh ring run peaks at 245 MB)"}
      server:
        type: boolean
        default: true
        description: >-
          Run local FE jobs in a warm solver process (solver/server.py, docs/solver-server.md): each
          job forks it instead of importing the solver and loading the numba kernels anew, 1.5 s or more
          each; results are bit-identical.  The optimiser's steps and the calibration record use a
          warm process too (capfit.served).  Never used inside SLURM jobs.  Changing it reruns nothing.
    default: {time_limit_s: 600, runtime_min: 15, mem_mb: 1000, server: true}
    additionalProperties: false
  search_space:
    type: object
    description: The seed's Tables 7/8 study (target `search_space`, not part of the default run).
    properties:
      R: {type: array, items: {type: number, exclusiveMinimum: 0}, default: [0.01, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0, 1.2, 1.5, 1.7, 2.0]}
      alpha: {type: array, items: {type: number, minimum: 0}, default: [0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.22]}
      R_at: {type: number, default: 0.7, description: R of the alpha sweep (the seed's Table 8)}
      alpha_at: {type: number, default: 0.01, description: alpha of the R sweep (the seed's Table 7)}
    default: {R: [0.01, 0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0, 1.2, 1.5, 1.7, 2.0], alpha: [0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.22], R_at: 0.7, alpha_at: 0.01}
    additionalProperties: false
required: [case, calibration]
additionalProperties: false
