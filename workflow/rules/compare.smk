# Comparisons of FE runs with measured maps, in two stages: extraction (an FE run at a measurement
# plan's photo footprints, keyed by the plan: results/plans/<plan key>/) and correlation (the
# extracted map against the measured one).  New micrographs at the same positions rerun only the
# correlations.  The optimiser steps do both for their own points in one process (batched), through
# the same extraction files.


rule extract:
    input:
        result=f"{RUNS}/{{fekey}}/{{point}}/result.nc",
        plan=ancient(f"{PLANS}/{{plankey}}/plan.json"),
    output:
        f"{PLANS}/{{plankey}}/{{fekey}}/{{point}}.nc",
    log:
        f"{PLANS}/{{plankey}}/{{fekey}}/{{point}}.log",
    benchmark:
        f"{OUT}/benchmarks/extract/{{plankey}}/{{fekey}}/{{point}}.tsv"
    conda:
        "../../envs/capfit.yaml"
    script:
        "../scripts/extract.py"


rule correlate:
    input:
        unpack(correlate_inputs),
    output:
        f"{OUT}/{{role}}/compare/{{fekey}}/{{point}}.json",
    params:
        fit=CAL["compare"]["fit"],
        order=lambda wc: measurement(wc.role)["order"],
    log:
        f"{OUT}/logs/{{role}}/compare/{{fekey}}/{{point}}.log",
    benchmark:
        f"{OUT}/benchmarks/correlate/{{role}}/{{fekey}}/{{point}}.tsv"
    conda:
        "../../envs/capfit.yaml"
    script:
        "../scripts/correlate.py"
