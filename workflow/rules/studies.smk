# Side studies on the calibration case (not part of the default run); they use the same FE
# runs as the calibration, so every point they compute is reused by later calibrations.

rule identifiability:
    input:
        map=f"{OUT}/calibration/map.nc",
        compares=lambda wc: [compare_path("calibration", p, study=True) for p in identifiability_points()],
    output:
        summary=f"{OUT}/studies/identifiability.yaml",
        plot=report(f"{OUT}/studies/identifiability.png", caption="../report/identifiability.rst",
                    category="Studies"),
    params:
        truth=TRUTH,
        steps=STEPS,
        grid=GRID,
    log:
        f"{OUT}/logs/studies/identifiability.log",
    conda:
        "../../envs/capfit.yaml"
    script:
        "../scripts/identifiability.py"


rule search_space:
    input:
        results=search_space_results,
    output:
        table=report(f"{OUT}/studies/search_space.csv", caption="../report/search_space.rst", category="Studies"),
        summary=f"{OUT}/studies/search_space.yaml",
    params:
        points=search_space_points(),
        min_jacobian_ratio=0.2,
    log:
        f"{OUT}/logs/studies/search_space.log",
    conda:
        "../../envs/capfit.yaml"
    script:
        "../scripts/search_space.py"


rule design:
    # what to measure next: predicted 95 % intervals of candidate data sets at the estimate
    input:
        unpack(final_states),
        calibration=f"{OUT}/calibration.yaml",
        case=lambda wc: frozen_case("calibration")[1],
    output:
        summary=f"{OUT}/design.yaml",
        table=report(f"{OUT}/design.csv", caption="../report/design.rst", category="Calibration"),
        figure=report(f"{OUT}/design.png", caption="../report/design.rst", category="Calibration"),
    params:
        fixed=FIXED,
        precision=CAL["precision"],
    log:
        f"{OUT}/logs/design.log",
    conda:
        "../../envs/capfit.yaml"
    script:
        "../scripts/design.py"
