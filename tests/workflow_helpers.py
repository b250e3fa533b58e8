"""Shared by the workflow tests (test_workflow*.py): copies of the workflow, Snakemake runs in them,
and the jobs a run executed, from its log."""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = "config/tests/coarse.yaml"
RUNS = "results/runs"


def workdir(base: Path) -> Path:
    """A copy of the workflow (Snakefile, rules, config, data, profiles) sharing the repository's numba cache."""
    base.mkdir(parents=True, exist_ok=True)
    shutil.copy2(ROOT / "Snakefile", base / "Snakefile")
    for name in ("workflow", "config", "data", "envs", "profiles"):
        shutil.copytree(ROOT / name, base / name, dirs_exist_ok=True)
    cache = ROOT / ".numba_cache"
    cache.mkdir(exist_ok=True)
    (base / ".numba_cache").symlink_to(cache)
    return base


def snakemake_cmd(*args, config=CONFIG):
    # targets before --configfile, which takes every following word as a config file
    return [sys.executable, "-m", "snakemake", "--cores", "2", *args, "--configfile", config]


#: seconds a workflow run in a test may take: the coarse run took nearly 10 minutes at nice 19 on
#: 2 cores shared with other work (420 s was not enough); a hang still fails, with the log so far
RUN_TIMEOUT = 1200


def snakemake(wd: Path, *args, config=CONFIG, timeout=RUN_TIMEOUT) -> str:
    try:
        proc = subprocess.run(snakemake_cmd(*args, config=config), cwd=wd, capture_output=True, text=True,
                              timeout=timeout)
    except subprocess.TimeoutExpired as exc:
        so_far = "".join(s.decode() if isinstance(s, bytes) else s for s in (exc.stdout, exc.stderr) if s)
        raise AssertionError(f"snakemake {' '.join(args)} in {wd} still running after {timeout} s "
                             f"(a hang?); its log so far:\n{so_far[-4000:]}") from None
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-4000:]
    return out


def executed(log: str, rule: str) -> list[str]:
    """Outputs of the jobs of `rule` that Snakemake started, from its log."""
    jobs = re.findall(rf"^(?:local)?(?:rule|checkpoint) {rule}:\n(.*?)(?=\n\S|\Z)", log, flags=re.M | re.S)
    return [m.group(1).strip() for job in jobs for m in [re.search(r"output: (\S+)", job)] if m]


def rules_run(log: str) -> set[str]:
    """The rules of the jobs Snakemake started, from its log."""
    return set(re.findall(r"^(?:local)?(?:rule|checkpoint) (\w+):$", log, flags=re.M))


def results(wd: Path) -> set[str]:
    return {str(p.relative_to(wd)) for p in (wd / RUNS).glob("*/*/result.nc")}
