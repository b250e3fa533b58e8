"""The cluster path: Snakemake's SLURM executor plugin against a real one-node SLURM.

The fixture starts a throw-away SLURM (tests/slurm_cluster.py) once for the
module and skips, with the reason, where this machine cannot host one.  The
default-suite tests run a stand-in workflow written into a temporary folder:
material-point runs of the bundled ring card along variants of the bundled
closed-die path (parallel jobs), one run of an invalid card (a failing job)
and a gather step; it has the real workflow's shape (parallel solver jobs,
local light rules) at a cost of seconds.  The calibration workflow's coarse
end-to-end case, on SLURM and locally, takes about three minutes.  Every
subprocess has a timeout; the fixture's teardown cancels all jobs and stops
the daemons.
"""
from __future__ import annotations

import contextlib
import csv
import filecmp
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from slurm_cluster import PARTITION, ClusterUnavailable, SlurmCluster

REPO = Path(__file__).resolve().parents[1]
PROFILE = REPO / "profiles" / "slurm"
EXAMPLES = REPO / "solver" / "examples"
RUN_TIMEOUT = 240  # s, any single snakemake invocation of the stand-in
COARSE_TIMEOUT = 1800  # s, one run of the coarse calibration

# Path variants: the bundled path with its loading segment's step count
# changed, so every job has its own, different result.
STEPS = (50, 100, 150)

SNAKEFILE = """\
# Stand-in for the calibration workflow: parallel solver runs, then a gather.
STEPS = {steps}

localrules: all, gather

rule all:
    input:
        "results/summary.csv",
        {extra}

rule point:
    input:
        material="materials/{{card}}.yaml",
        path="paths/steps{{n}}.yaml",
    output:
        "results/{{card}}_{{n}}.csv",
    log:
        "logs/{{card}}_{{n}}.log",
    resources:
        runtime=5, mem_mb=500, cpus_per_task=1,
    shell:
        "{python} -m solver material-point --material {{input.material}}"
        " --path {{input.path}} -o {{output}} > {{log}} 2>&1"

rule gather:
    input:
        expand("results/ring_{{n}}.csv", n=STEPS),
    output:
        "results/summary.csv",
    shell:
        "for f in {{input}}; do tail -n 1 $f; done > {{output}}"
"""


def write_standin(workdir: Path, failing: bool) -> Path:
    """Write the stand-in workflow; ``failing`` adds a job on an invalid card."""
    (workdir / "materials").mkdir(parents=True)
    (workdir / "paths").mkdir()
    card = (EXAMPLES / "ring-material.yaml").read_text()
    (workdir / "materials" / "ring.yaml").write_text(card)
    bad = card.replace("\nnu: 0.29", "\nnu: 0.7")  # Poisson's ratio outside (-1, 0.5)
    assert bad != card
    (workdir / "materials" / "bad.yaml").write_text(bad)
    path = yaml.safe_load((EXAMPLES / "closed-die-path.yaml").read_text())
    for n in STEPS:
        variant = [dict(segment) for segment in path]
        variant[0]["steps"] = n
        (workdir / "paths" / f"steps{n}.yaml").write_text(yaml.safe_dump(variant))
    extra = f'"results/bad_{STEPS[0]}.csv",' if failing else ""
    (workdir / "Snakefile").write_text(
        SNAKEFILE.format(steps=list(STEPS), extra=extra, python=sys.executable))
    return workdir


def local_command() -> list[str]:
    return [sys.executable, "-m", "snakemake", "--cores", "2", "--keep-going", "--nocolor"]


def cluster_command(jobs: int | None = None) -> list[str]:
    """The documented command, plus this test site's settings.

    squeue: the test cluster has no accounting (a site setting, docs/cluster.md).
    1 s first status poll: only to keep the test short.  ``jobs`` overrides
    the profile's limit on jobs in SLURM.
    """
    return [sys.executable, "-m", "snakemake", "--profile", str(PROFILE), "--nocolor",
            "--slurm-status-command", "squeue", "--slurm-init-seconds-before-status-checks", "1",
            *(["--jobs", str(jobs)] if jobs else [])]


def site_env(cluster: SlurmCluster) -> dict[str, str]:
    return dict(cluster.env, DPC_SLURM_PARTITION=PARTITION, DPC_SLURM_ACCOUNT="")


def run(cmd, cwd: Path, env=None, log_name="snakemake.out", timeout=RUN_TIMEOUT) -> tuple[int, str]:
    """Run to completion; returns (exit code, combined output, also kept in cwd/log_name)."""
    log = cwd / log_name
    with open(log, "w") as out:
        code = subprocess.run(cmd, cwd=cwd, env=env, stdout=out, stderr=subprocess.STDOUT,
                              timeout=timeout).returncode
    return code, log.read_text()


def job_outputs(log: str, rule: str = "point") -> tuple[dict[str, str], set[str]]:
    """From a cluster run's output: ({jobid: output} of the ``point`` jobs
    submitted to SLURM, {outputs of those that finished}).

    Only jobs with a "submitted with SLURM jobid" line count: failed jobs'
    SLURM logs, printed into the output, carry the job-side Snakemake's own
    rule blocks.
    """
    submitted = set(re.findall(r"^Job (\d+) has been submitted with SLURM jobid \d+", log, re.M))
    started = {}
    for block in re.finditer(rf"^rule {rule}:\n((?:    .*\n)+)", log, re.M):
        fields = dict(re.findall(r"^    (\w+): (.*)$", block.group(1), re.M))
        if fields["jobid"] in submitted:
            started[fields["jobid"]] = fields["output"]
    finished = {started[j] for j in re.findall(rf"Finished jobid: (\d+) \(Rule: {rule}\)", log)
                if j in started}
    return started, finished


def tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def assert_no_jobs_left(cluster: SlurmCluster, within: float = 10.0) -> None:
    """squeue lists no pending/running job (cancelled ones may take KillWait to go)."""
    deadline = time.monotonic() + within
    while (left := cluster.jobs()) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert left == [], f"orphaned SLURM jobs: {left}"


def _interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


@pytest.fixture(scope="module")
def cluster():
    # SIGTERM (`timeout`, a CI runner) would end pytest without teardown and
    # orphan the daemons: make it unwind like Ctrl-C while the cluster is up.
    previous = signal.signal(signal.SIGTERM, _interrupt)
    stack = contextlib.ExitStack()
    stack.callback(signal.signal, signal.SIGTERM, previous)
    try:
        started = stack.enter_context(SlurmCluster.started())
    except ClusterUnavailable as why:
        stack.close()
        pytest.skip(f"cannot host a test SLURM here: {why}")
    with stack:
        yield started
        strays = started.stop()
    assert strays == [], f"processes left behind by the test cluster: {strays}"


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    """The stand-in (with its failing job) run locally: the reference."""
    workdir = write_standin(tmp_path_factory.mktemp("local"), failing=True)
    code, log = run(local_command(), workdir)
    return workdir, code, log


def test_cluster_run_equals_local_run_and_failure_is_recorded(cluster, local_run, tmp_path):
    local_dir, local_code, _ = local_run
    workdir = write_standin(tmp_path, failing=True)
    # --retries 0 as locally: the profile's one retry is for node failures,
    # and would only resubmit this deterministic failure once more.
    code, log = run(cluster_command() + ["--retries", "0"], workdir, env=site_env(cluster))

    # The failing job fails in both runs, so both exit non-zero; the rest went on.
    assert local_code == 1 and code == 1, log[-3000:]
    assert (workdir / "results" / "summary.csv").is_file(), log[-3000:]
    # Same results, byte for byte; the failed job left no output, only its log.
    assert tree(workdir / "results") == tree(local_dir / "results")
    assert not (workdir / "results" / f"bad_{STEPS[0]}.csv").exists()
    for where in (workdir, local_dir):
        assert "key 'nu': must lie in (-1, 0.5)" in (where / "logs" / f"bad_{STEPS[0]}.log").read_text()
    # Recorded: Snakemake reports the failed SLURM job, and only that one.
    started, finished = job_outputs(log)
    assert sorted(started.values()) == sorted([f"results/bad_{STEPS[0]}.csv"]
                                              + [f"results/ring_{n}.csv" for n in STEPS])
    assert finished == {f"results/ring_{n}.csv" for n in STEPS}
    assert len(re.findall(r"SLURM-job '\d+' failed", log)) == 1
    assert_no_jobs_left(cluster)


def interrupt(cluster, workdir: Path, sig: signal.Signals, log_name: str,
              after_finish: bool, cmd=None, rule: str = "point",
              timeout: float = RUN_TIMEOUT) -> tuple[str, set[str]]:
    """Start the cluster run ``cmd`` (default: the stand-in with --jobs 1) and send it ``sig``
    once a job is in SLURM and, if ``after_finish``, a job of ``rule`` has finished.

    Returns the run's output and the outputs it had finished when signalled.
    Asserts that the run was interrupted, not completed.
    """
    log_path = workdir / log_name
    with open(log_path, "w") as out:
        # --jobs 1: one point job in SLURM at a time, so when one has finished
        # the next is in SLURM.
        proc = subprocess.Popen(cmd or cluster_command(jobs=1), cwd=workdir, env=site_env(cluster),
                                stdout=out, stderr=subprocess.STDOUT, preexec_fn=default_sigint)
    finished_then: set[str] = set()
    signalled = None
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and proc.poll() is None:
            finished_then = job_outputs(log_path.read_text(), rule)[1]
            if (finished_then or not after_finish) and (in_slurm := cluster.jobs()):
                proc.send_signal(sig)
                signalled = f"{sig.name} sent at {time.strftime('%H:%M:%S')} with {in_slurm} in SLURM"
                break
            time.sleep(0.1)
        proc.wait(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    log = log_path.read_text()
    if signalled is None and proc.returncode == 0:
        # the jobs came and went between two looks (a loaded machine): no signal was sent
        raise WindowMissed(log[-3000:])
    assert proc.returncode != 0, (f"run ended although {signalled} (this process's SIGINT handler: "
                                  f"{signal.getsignal(signal.SIGINT)}):\n" + log[-3000:])
    return log, finished_then


def default_sigint() -> None:
    """In the child before exec: SIGINT to its default, so that Python there installs its
    KeyboardInterrupt handler (a child inherits an ignored SIGINT, and Python leaves it ignored).
    In CI this test's SIGINT went unheeded three times, late in the suite, and was heeded whenever
    the file ran alone; an inherited disposition is the suspected cause, not a confirmed one."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class WindowMissed(Exception):
    """The run finished before :func:`interrupt` saw a job in SLURM at the moment it wanted."""


def test_interrupted_runs_restart_without_recomputing(cluster, local_run, tmp_path):
    """SIGINT, restart, SIGTERM, restart: each restart runs only what had not finished.

    SIGINT (after a job has finished, the next one in SLURM): Snakemake
    scancels the jobs it has in SLURM.  SIGTERM (as soon as the restarted run
    has a job in SLURM): Snakemake submits nothing more, waits for the jobs in
    SLURM to finish and records them.  Neither leaves a job in SLURM.
    """
    local_dir = local_run[0]
    workdir = write_standin(tmp_path, failing=False)
    points = {f"results/ring_{n}.csv" for n in STEPS}
    done: set[str] = set()
    mtimes: dict[str, int] = {}

    def check_restart(log: str) -> tuple[dict[str, str], set[str]]:
        started, finished = job_outputs(log)
        assert set(started.values()).isdisjoint(done), "finished jobs were recomputed"
        assert {out: (workdir / out).stat().st_mtime_ns for out in done} == mtimes
        return started, finished

    for attempt in range(3):        # a fresh stand-in when the moment to interrupt was missed
        try:
            log, finished_then = interrupt(cluster, workdir, signal.SIGINT, "SIGINT.out", after_finish=True)
            break
        except WindowMissed:
            if attempt == 2:
                raise
            workdir = write_standin(tmp_path / f"again{attempt}", failing=False)
    assert_no_jobs_left(cluster)
    started, finished = check_restart(log)
    assert "Terminating processes on user request" in log
    assert finished == finished_then and finished, log[-3000:]  # the job in SLURM was cancelled
    assert len(started) == len(finished) + 1
    done |= finished
    mtimes = {out: (workdir / out).stat().st_mtime_ns for out in done}

    log, _ = interrupt(cluster, workdir, signal.SIGTERM, "SIGTERM.out", after_finish=False)
    assert_no_jobs_left(cluster)
    started, finished = check_restart(log)
    assert "Will exit after finishing currently running jobs" in log
    assert finished == set(started.values()) and finished, log[-3000:]  # waited for it
    assert done | finished != points, "SIGTERM did not stop the run"
    done |= finished
    mtimes = {out: (workdir / out).stat().st_mtime_ns for out in done}

    # The documented restart: the same command (rerun-incomplete is in the profile).
    code, log = run(cluster_command(), workdir, env=site_env(cluster), log_name="final.out")
    assert code == 0, log[-3000:]
    started, finished = check_restart(log)
    assert done | finished == points
    for name in [f"ring_{n}.csv" for n in STEPS] + ["summary.csv"]:
        assert filecmp.cmp(workdir / "results" / name, local_dir / "results" / name, shallow=False), name
    assert_no_jobs_left(cluster)


def test_after_sigkill_the_documented_cleanup_leaves_nothing(cluster, tmp_path):
    """SIGKILL cannot be caught: the jobs stay in SLURM and the lock stays.

    docs/cluster.md: ``scancel --name <SLURM run ID>`` (printed at start), then
    ``--unlock``; the restart itself is the one the interruption test checks.
    """
    workdir = write_standin(tmp_path, failing=False)
    log_path = workdir / "killed.out"
    with open(log_path, "w") as out:
        proc = subprocess.Popen(cluster_command(), cwd=workdir, env=site_env(cluster),
                                stdout=out, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + RUN_TIMEOUT
        while time.monotonic() < deadline and proc.poll() is None and not cluster.jobs():
            time.sleep(0.1)
    finally:
        proc.kill()
        proc.wait(timeout=10)
    assert cluster.jobs(), "no job reached SLURM before the kill"
    run_id = re.search(r"^SLURM run ID: (\S+)$", log_path.read_text(), re.M).group(1)
    names = cluster.run(["squeue", "-h", "-o", "%j"]).stdout.split()
    assert names and set(names) == {run_id}  # every job of the run carries its run ID
    assert cluster.run(["scancel", "--name", run_id]).returncode == 0
    assert_no_jobs_left(cluster)
    locks = workdir / ".snakemake" / "locks"
    assert any(locks.iterdir()), "the killed run left no lock"
    unlocked, log = run(cluster_command() + ["--unlock"], workdir, env=site_env(cluster))
    assert unlocked == 0, log[-2000:]
    assert not locks.exists() or not any(locks.iterdir())


# -- the calibration workflow's coarse end-to-end case ------------------------
#: the coarse calibration with an increment cap: some design points fail (recorded, not fatal)
COARSE = "config/tests/coarse-failing.yaml"


def copy_checkout(dest: Path) -> Path:
    """The repository's files as git sees them (tracked and untracked, minus ignored)."""
    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                            cwd=REPO, capture_output=True, timeout=30, check=True).stdout
    for name in filter(None, listed.decode().split("\0")):
        if (REPO / name).is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / name, dest / name)
    return dest


def without_wall_time(obj):
    """A parsed JSON/YAML document without its ``wall_time_s`` entries (measured, not computed)."""
    if isinstance(obj, dict):
        return {k: without_wall_time(v) for k, v in obj.items() if k != "wall_time_s"}
    if isinstance(obj, list):
        return [without_wall_time(v) for v in obj]
    return obj


def assert_same_calibration(local_out: Path, cluster_out: Path) -> None:
    """Same evaluations and calibration byte for byte; the same verification and
    per-point comparisons apart from the FE wall times they report."""
    for name in ("calibration.yaml", "evaluations.csv"):
        assert filecmp.cmp(local_out / name, cluster_out / name, shallow=False), name
    documents = ["verification.yaml"] + sorted(
        str(p.relative_to(local_out)) for p in local_out.rglob("*.json"))
    assert documents[1:] == sorted(str(p.relative_to(cluster_out)) for p in cluster_out.rglob("*.json"))
    for rel in documents:
        local_doc, cluster_doc = (yaml.safe_load((d / rel).read_text()) for d in (local_out, cluster_out))
        assert without_wall_time(local_doc) == without_wall_time(cluster_doc), rel


def coarse_local_then_cluster(cluster, workdir: Path, local_results: Path) -> None:
    """Run the coarse case locally, then on SLURM, in the same checkout ``workdir``
    (run keys and recorded paths depend on it), starting afresh; compare."""
    case = yaml.safe_load((workdir / COARSE).read_text())["case"]
    code, log = run([sys.executable, "-m", "snakemake", "--cores", "2", "--nocolor",
                     "--configfile", COARSE], workdir, log_name="local.out", timeout=COARSE_TIMEOUT)
    assert code == 0, log[-3000:]
    shutil.move(workdir / "results", local_results)
    for state in (".snakemake", ".numba_cache"):
        shutil.rmtree(workdir / state, ignore_errors=True)
    # on SLURM: interrupted with SIGINT once an FE run has finished and another is in SLURM,
    # then the documented restart (the same command)
    log, _ = interrupt(cluster, workdir, signal.SIGINT, "cluster-interrupted.out", after_finish=True,
                       cmd=cluster_command() + ["--configfile", COARSE], rule="fe_run", timeout=COARSE_TIMEOUT)
    assert_no_jobs_left(cluster)
    finished = job_outputs(log, "fe_run")[1]
    mtimes = {out: (workdir / out).stat().st_mtime_ns for out in finished}
    assert mtimes
    code, log = run(cluster_command() + ["--configfile", COARSE], workdir, env=site_env(cluster),
                    log_name="cluster.out", timeout=COARSE_TIMEOUT)
    assert code == 0, log[-3000:]
    assert re.search(r"^Job \d+ has been submitted with SLURM jobid", log, re.M)
    assert_no_jobs_left(cluster)
    started = set(job_outputs(log, "fe_run")[0].values())
    assert not started & finished, "FE runs finished before the interruption were recomputed"
    assert {out: (workdir / out).stat().st_mtime_ns for out in finished} == mtimes
    assert_same_calibration(local_results / case, workdir / "results" / case)
    # failed FE runs are recorded results on the cluster as locally, and the search went on
    rows = list(csv.DictReader((workdir / "results" / case / "evaluations.csv").open()))
    failed = [r for r in rows if r["status"] == "failed"]
    assert failed and all("maximum number of increments" in r["reason"] for r in failed), rows
    assert sum(r["status"] == "ok" for r in rows) > len(failed)
    cal = yaml.safe_load((workdir / "results" / case / "calibration.yaml").read_text())
    assert cal["fe_failed"] == len(failed) and cal["parameters"]["R"]["value"] is not None


@pytest.fixture
def coarse_case():
    tracked = subprocess.run(["git", "ls-files", "--error-unmatch", COARSE], cwd=REPO,
                             capture_output=True, timeout=30)
    if tracked.returncode != 0:
        pytest.skip(f"the coarse end-to-end case {COARSE} is not committed yet")


@pytest.mark.slow
def test_coarse_calibration_on_cluster_equals_local(coarse_case, cluster, tmp_path):
    """The coarse end-to-end calibration, with design points that fail: on SLURM, interrupted
    with SIGINT and restarted, as locally.  Slow (12 min on 2 cores, most of it waiting for the
    plugin's status polls between the optimiser's sequential steps): the tests above cover the same
    machinery -- a cluster run equal to the local one with a failure recorded, a restart after an
    interruption recomputing nothing -- on a smaller target."""
    coarse_local_then_cluster(cluster, copy_checkout(tmp_path / "checkout"), tmp_path / "local-results")
