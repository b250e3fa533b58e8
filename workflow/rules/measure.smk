# Measured density maps: a virtual experiment (demo) or the user's micrographs -> map.nc


rule virtual_experiment:
    input:
        truth=lambda wc: truth_run(wc.role),
        case=lambda wc: config[wc.role]["fe_case"],
    output:
        directory(f"{OUT}/{{role}}/micrographs"),
    resources:
        runtime=10,
        mem_mb=2000,
    params:
        demo=lambda wc: measurement(wc.role)["demo"],
        exclude=lambda wc: measurement(wc.role)["exclude"],
        section=lambda wc: measurement(wc.role).get("section"),
    log:
        f"{OUT}/logs/{{role}}/virtual_experiment.log",
    benchmark:
        f"{OUT}/benchmarks/virtual_experiment/{{role}}.tsv"
    conda:
        "../../envs/capfit.yaml"
    script:
        "../scripts/virtual_experiment.py"


rule measure:
    input:
        unpack(measure_inputs),
    output:
        map=f"{OUT}/{{role}}/map.nc",
        png=report(
            f"{OUT}/{{role}}/map.png",
            caption="../report/map.rst",
            category="Measured maps",
            labels={"part": "{role}"},
        ),
    params:
        args=measure_args,
        threshold=lambda wc: measurement(wc.role)["threshold"],
        order=lambda wc: measurement(wc.role)["order"],
    threads: 2
    resources:
        runtime=10,
        mem_mb=4000,
        cpus_per_task=2,
    log:
        f"{OUT}/logs/{{role}}/measure.log",
    benchmark:
        f"{OUT}/benchmarks/measure/{{role}}.tsv"
    conda:
        "../../envs/capfit.yaml"
    shell:
        "OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python -m capfit measure {params.args}"
        " --threshold {params.threshold} --order {params.order} --workers {threads}"
        " -o {output.map} --png {output.png} > {log} 2>&1"
