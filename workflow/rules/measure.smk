# Measured density maps: a virtual experiment (demo) or the user's micrographs -> map.nc


rule virtual_experiment:
    input:
        truth=lambda wc: truth_run(wc.role),
        case=lambda wc: config[wc.role]["fe_case"],
    output:
        directory(f"{OUT}/{{role}}/micrographs"),
    priority: photos_priority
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


rule virtual_lab_tests:
    # the virtual lab's material tests: the plan's tests simulated on the truth's material, plus noise
    input:
        plan=DEMO.get("lab_test_plan", "lab_test_plan"),
        case=lambda wc: frozen_case("calibration")[1],
        numba=ancient(NUMBA_READY),
    output:
        VIRTUAL_LAB_TESTS,
    params:
        sets=lambda wc: " ".join(f"--set {n}={v!r}" for n, v in {**FIXED, **DEMO["truth_parameters"]}.items()),
        seed=virtual_lab_seed("lab_tests"),
    resources:
        runtime=10,
        mem_mb=1000,
    log:
        f"{OUT}/logs/calibration/virtual_lab_tests.log",
    benchmark:
        f"{OUT}/benchmarks/virtual_lab_tests/calibration.tsv"
    conda:
        "../../envs/capfit.yaml"
    shell:
        "NUMBA_CACHE_DIR=$(dirname {input.numba}) python -m capfit labtests synth {input.plan} --case {input.case}"
        " {params.sets} --seed {params.seed} -o {output} > {log} 2>&1"


rule virtual_press_record:
    # the virtual lab's press record: the truth run's punch forces at the plan's travels, plus noise
    input:
        plan=DEMO.get("press_plan", "press_plan"),
        truth=lambda wc: truth_run("calibration"),
    output:
        VIRTUAL_PRESS_RECORD,
    params:
        seed=virtual_lab_seed("press_record"),
    resources:
        runtime=10,
        mem_mb=1000,
    log:
        f"{OUT}/logs/calibration/virtual_press_record.log",
    benchmark:
        f"{OUT}/benchmarks/virtual_press_record/calibration.tsv"
    conda:
        "../../envs/capfit.yaml"
    shell:
        "python -m capfit press synth {input.plan} --result {input.truth} --seed {params.seed} -o {output} > {log} 2>&1"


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
        pores=lambda wc: measurement(wc.role)["pores"],
        order=lambda wc: measurement(wc.role)["order"],
    # one core by default: on two, the calibration's map is then measured while numba compiles and the
    # verification's in the gaps of the search; more for many photos: --set-threads measure=N
    threads: 1
    priority: photos_priority
    resources:
        runtime=10,
        mem_mb=4000,
    log:
        f"{OUT}/logs/{{role}}/measure.log",
    benchmark:
        f"{OUT}/benchmarks/measure/{{role}}.tsv"
    conda:
        "../../envs/capfit.yaml"
    shell:
        "OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python -m capfit measure {params.args}"
        " --threshold {params.threshold} --pores {params.pores} --order {params.order} --workers {threads}"
        " -o {output.map} --png {output.png} > {log} 2>&1"
