"""Suite-wide pytest hooks: the order of the heavy files, and one numba cache compiled once."""
import os
import subprocess
import sys
import time
from pathlib import Path

from capfit.workflow_io import solver_build

ROOT = Path(__file__).resolve().parents[1]

#: files of end-to-end runs, minutes each: collected first (in this order), so that with
#: ``--dist loadfile`` (one file, one worker) the two workers start on them while the many short
#: files fill the gaps, instead of both heavy files starting last and one worker running the tail
HEAVY = ("test_workflow.py", "test_workflow_inputs.py", "test_slurm.py")


def pytest_configure(config):
    """Compile the numba kernels once, before any worker starts, into the workflow's cache folder
    (``.numba_cache/<solver build>``, with the ``ready`` mark its ``warm_numba`` rule writes), and
    point every test process at it.  Otherwise each pytest-xdist worker compiles them for itself,
    and so does the first Snakemake run of each worker: four compiles of about 40 s in a fresh
    clone.  The 3-D kernels are compiled beside the axisymmetric ones, in a second process."""
    cache = ROOT / ".numba_cache" / solver_build()
    os.environ["NUMBA_CACHE_DIR"] = str(cache)   # inherited by the workers and every subprocess
    if hasattr(config, "workerinput") or (cache / "ready").exists():
        return
    cache.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    jobs = [subprocess.Popen([sys.executable, "-m", "solver", "warm", *extra], cwd=ROOT, stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True) for extra in ([], ["--prismatic"])]
    for job in jobs:
        out = job.communicate()[0]
        if job.returncode != 0:
            raise RuntimeError(f"numba warm-up {' '.join(job.args[1:])} failed:\n{out}")
    (cache / "ready").touch()
    config.stash_warm_seconds = time.perf_counter() - t0  # for the header line below


def pytest_report_header(config):
    seconds = getattr(config, "stash_warm_seconds", None)
    where = os.environ.get("NUMBA_CACHE_DIR")
    return f"numba cache {where}" + (f" (compiled here in {seconds:.1f} s)" if seconds is not None else " (ready)")


def pytest_collection_modifyitems(config, items):
    def rank(item):
        name = item.path.name
        return HEAVY.index(name) if name in HEAVY else len(HEAVY)

    items.sort(key=rank)      # stable: the order within each file, and of the other files, is kept
