# FE compaction runs: one per design point, keyed by content (results/runs/<case key>/<point>/)


rule warm_numba:
    # a cluster job, not a local rule: numba's cache is specific to the CPU model of the nodes;
    # first in the queue, since every FE run and optimiser step waits for it and the virtual
    # experiments and image analysis do not
    output:
        touch(NUMBA_READY),
    priority: 100
    threads: 1
    resources:
        runtime=10,
        mem_mb=1000,
        cpus_per_task=1,
    params:
        cache=lambda wc, output: os.path.dirname(output[0]),
    log:
        f"{OUT}/logs/warm_numba.log",
    benchmark:
        f"{OUT}/benchmarks/warm_numba/warm_numba.tsv"
    conda:
        "../../envs/capfit.yaml"
    shell:
        "NUMBA_CACHE_DIR={params.cache} NUMBA_NUM_THREADS=1 python -m solver warm > {log} 2>&1"


rule mesh:
    # the fill mesh of a case key, built once and read by every design point's FE run (the design
    # values are material and friction values: they do not change the mesh)
    input:
        case=ancient(f"{RUNS}/{{fekey}}/case.yaml"),
    output:
        f"{RUNS}/{{fekey}}/mesh.nc",
    priority: 50  # the FE runs wait for it, as for the numba cache
    resources:
        runtime=10,
        mem_mb=2000,
    log:
        f"{RUNS}/{{fekey}}/mesh.log",
    benchmark:
        f"{OUT}/benchmarks/mesh/{{fekey}}.tsv"
    conda:
        "../../envs/capfit.yaml"
    shell:
        "python -m solver mesh {input.case} -o {output} > {log} 2>&1"


rule fe_run:
    # A finished run is never recomputed: its inputs are content-addressed (the frozen case and its
    # mesh) or irrelevant to the result once present (the numba cache), hence ancient(); the time
    # limit and the warm solver server (fe.server) are resources, not params, so changing them
    # reruns nothing already computed.
    input:
        case=ancient(f"{RUNS}/{{fekey}}/case.yaml"),
        mesh=ancient(f"{RUNS}/{{fekey}}/mesh.nc"),
        numba=ancient(NUMBA_READY),
    output:
        f"{RUNS}/{{fekey}}/{{point}}/result.nc",
    params:
        sets=lambda wc: " ".join(f"--set {kv}" for kv in wc.point.split("@")),
    threads: 1
    resources:
        runtime=lambda wc, attempt: config["fe"]["runtime_min"] * attempt,
        mem_mb=config["fe"]["mem_mb"],
        cpus_per_task=1,
        fe_time_limit_s=config["fe"]["time_limit_s"],
        fe_server=int(config["fe"]["server"]),
    priority: 10  # ahead of the verification part's image analysis, which waits for a free core
    log:
        f"{RUNS}/{{fekey}}/{{point}}/run.log",
    benchmark:
        f"{OUT}/benchmarks/fe_run/{{fekey}}/{{point}}.tsv"
    conda:
        "../../envs/capfit.yaml"
    shell:
        "export NUMBA_CACHE_DIR=$(dirname {input.numba}) NUMBA_NUM_THREADS=1 OMP_NUM_THREADS=1"
        " OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 CAPFIT_SOLVER_SERVER={resources.fe_server};"
        " python -m solver run {input.case} --mesh {input.mesh} {params.sets} --time-limit {resources.fe_time_limit_s} --quiet"
        " -o {output} > {log} 2>&1"

