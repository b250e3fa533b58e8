# DPC calibration by inverse FE analysis (README.md, docs/estimation.md):
# micrographs -> measured map; FE run per design point -> comparison -> optimiser steps
# (checkpoints) -> calibrated parameters -> verification on a second part -> report.
from snakemake.utils import min_version

min_version("9.0")


# the default case unless --configfile names another (config files merge key by key, so a
# test or site config must not inherit the default's parameter list)
if not config:

    configfile: "config/config.yaml"


include: "workflow/rules/common.smk"
include: "workflow/rules/material.smk"
include: "workflow/rules/measure.smk"
include: "workflow/rules/fe.smk"
include: "workflow/rules/compare.smk"
include: "workflow/rules/optimise.smk"
include: "workflow/rules/report.smk"
include: "workflow/rules/studies.smk"


# the report's first page: the finished run's results (rule report_page), or before there are any
# the plain description (an absolute path: the report directive's is taken from the Snakefile's folder)
report: os.path.abspath(FIRST_PAGE) if os.path.exists(FIRST_PAGE) else "workflow/report/workflow.rst"


localrules:
    all,
    extract,
    correlate,
    calibration_step,
    mesh_check_step,
    calibration,
    material_card,
    verification,
    plots,
    report_page,
    identifiability,
    search_space,
    design,


wildcard_constraints:
    role="calibration|verification",
    fekey="[0-9a-f]{12}",
    plankey="[0-9a-f]{12}",
    point="[A-Za-z0-9_]+=[-+0-9.e]+(@[A-Za-z0-9_]+=[-+0-9.e]+)*",
    k="[0-9]+",


rule all:
    input:
        # the numba cache: in the DAG from the start (not only once the first step names its FE runs),
        # so that it compiles beside the virtual experiments and image analysis
        NUMBA_READY,
        f"{OUT}/calibration.yaml",
        f"{OUT}/evaluations.csv",
        # the verification part is optional (config key verification)
        [f"{OUT}/verification.yaml"] if VERIFICATION else [],
        f"{OUT}/plots/maps.png",
        FIRST_PAGE,
        RECOMPARE,
        # the mesh check's third-mesh run, asked for as soon as the search has its estimate: it then
        # runs beside the refined search instead of after it
        unpack(third_mesh_comparisons),
    default_target: True
