# Verification on a second geometry, and the report's figures and first page.

FIRST_PAGE = f"{OUT}/report/first_page.rst"


rule verification:
    input:
        compare=best_compare("verification"),
        calibration=f"{OUT}/calibration.yaml",
    output:
        f"{OUT}/verification.yaml",
    params:
        fe_case=config["verification"]["fe_case"] if VERIFICATION else None,
        # what its map is: micrographs, or a virtual experiment (then of which truth)
        measurement=lambda wc: measurement("verification") if VERIFICATION else None,
    log:
        f"{OUT}/logs/verification.log",
    conda:
        "../../envs/capfit.yaml"
    script:
        "../scripts/verification.py"


rule plots:
    input:
        unpack(search_states),
        cal_map=f"{OUT}/calibration/map.nc",
        cal_compare=best_compare("calibration"),
        **verification_plot_inputs(),
    output:
        maps=report(f"{OUT}/plots/maps.png", caption="../report/maps.rst", category="Calibration"),
        surface=report(f"{OUT}/plots/surface.png", caption="../report/surface.rst", category="Calibration"),
        objective=report(f"{OUT}/plots/objective.png", caption="../report/objective.rst", category="Calibration"),
        **verification_plot_outputs(),
    params:
        # the map's horizontal axis: r of an axisymmetric part, s along a prismatic part's section
        cal_axis="section" if measurement("calibration").get("section") else "radius",
        ver_axis="section" if VERIFICATION and measurement("verification").get("section") else "radius",
    log:
        f"{OUT}/logs/plots.log",
    conda:
        "../../envs/capfit.yaml"
    script:
        "../scripts/plots.py"


rule report_page:
    # the first page of `snakemake --report` (the Snakefile's report directive)
    input:
        template=workflow.source_path("../report/first_page.rst"),
        calibration=f"{OUT}/calibration.yaml",
        maps=f"{OUT}/plots/maps.png",
        surface=f"{OUT}/plots/surface.png",
        **(
            {"verification": f"{OUT}/verification.yaml", "verification_maps": VERIFICATION_MAPS}
            if VERIFICATION
            else {}
        ),
    output:
        FIRST_PAGE,
    log:
        f"{OUT}/logs/report_page.log",
    conda:
        "../../envs/capfit.yaml"
    script:
        "../scripts/report_page.py"
