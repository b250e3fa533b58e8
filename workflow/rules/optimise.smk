# The search: one checkpoint per step (Gauss-Newton) or round (response surfaces) drives the
# optimiser's ask/tell state; each step's FE runs are separate jobs.


checkpoint calibration_step:
    input:
        unpack(step_inputs),
    output:
        STEP,
    params:
        method=METHOD,
        bounds={n: (p["lower"], p["upper"]) for n, p in CAL["parameters"].items()},
        start={n: p["start"] for n, p in CAL["parameters"].items()},
        settings=optimiser_settings(),
        fixed=FIXED,
        numba_cache=NUMBA_CACHE,
        compare={k: v for k, v in comparison_settings().items() if k in ("fit", "order")},
        extractions=step_extractions,
    priority: 20  # the search is the critical path: its steps first, then its FE runs
    resources:
        fe_server=int(config["fe"]["server"]),  # the step in the warm process (capfit.served)
    log:
        f"{OUT}/logs/steps/step_{{k}}.log",
    benchmark:
        f"{OUT}/benchmarks/calibration_step/step_{{k}}.tsv"
    conda:
        "../../envs/capfit.yaml"
    script:
        "../scripts/calibration_step.py"


checkpoint mesh_check_step:
    # the search repeated on the case's mesh from the estimate on the coarsened one (calibration.mesh_check)
    input:
        unpack(fine_step_inputs),
    output:
        FINE_STEP,
    params:
        method=METHOD,
        bounds={n: (p["lower"], p["upper"]) for n, p in CAL["parameters"].items()},
        start={n: p["start"] for n, p in CAL["parameters"].items()},
        settings=optimiser_settings("mesh_check"),
        fixed=FIXED,
        numba_cache=NUMBA_CACHE,
        compare={k: v for k, v in comparison_settings().items() if k in ("fit", "order")},
        extractions=step_extractions,
    priority: 20  # as calibration_step
    resources:
        fe_server=int(config["fe"]["server"]),
    log:
        f"{OUT}/logs/mesh_check/step_{{k}}.log",
    benchmark:
        f"{OUT}/benchmarks/mesh_check_step/step_{{k}}.tsv"
    conda:
        "../../envs/capfit.yaml"
    script:
        "../scripts/calibration_step.py"


checkpoint calibration:
    input:
        unpack(final_states),
        checksums=input_checksums,
        map=f"{OUT}/calibration/map.nc",
    output:
        calibration=f"{OUT}/calibration.yaml",
        evaluations=report(
            f"{OUT}/evaluations.csv",
            caption="../report/evaluations.rst",
            category="Calibration",
        ),
    params:
        case=CASE,
        fixed=FIXED,
        n_boot=CAL["n_boot"],
        precision=CAL["precision"],
        refinement=COARSENING,
        numba_cache=NUMBA_CACHE,
    priority: 10
    resources:
        fe_server=int(config["fe"]["server"]),
    log:
        f"{OUT}/logs/calibration.log",
    benchmark:
        f"{OUT}/benchmarks/calibration/calibration.tsv"
    conda:
        "../../envs/capfit.yaml"
    script:
        "../scripts/calibration.py"
