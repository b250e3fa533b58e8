"""Finished FE runs that went missing or were damaged, set up to be recomputed by an ordinary rerun.

Snakemake recomputes a missing file only for a job that must run anyway: while the comparison
made from a run exists, a deleted or truncated ``results/runs/<key>/<point>/result.nc`` is
never made again, and a damaged one breaks whichever job reads it next.  So at the start of a
workflow run, :func:`recover_runs` looks at the runs behind every comparison of the case
(``results/<case>/<role>/compare/<key>/<point>.json``) and every optimiser step (which compares
the previous step's runs itself): a damaged result is moved aside to ``result.nc.damaged`` (kept
for inspection, never read again), and the file made from a missing or damaged result is removed
(it is derived and recomputed identically).  Snakemake runs
a job whose output is missing only when a job that needs it runs, so the workflow also makes each
removed file a target of its default rule: the FE run and the file are recomputed, and the
optimiser steps after them rerun only if it came out different (Snakemake compares
the checksums of small inputs).  Only the opening of each file is
checked (about 2 ms: HDF5 refuses a truncated file at open); damage deeper inside is found
where the fields are read, and :func:`quarantine` serves there too.
"""
from __future__ import annotations

import re
from pathlib import Path

from solver.fe.result import result_damage


def quarantine(result: str | Path, suffix: str = "damaged") -> Path:
    """Move a damaged result aside (``result.nc.damaged``, numbered if taken; or another ``suffix``);
    the new path."""
    result = Path(result)
    target = result.with_name(f"{result.name}.{suffix}")
    n = 1
    while target.exists():
        target = result.with_name(f"{result.name}.{suffix}.{n}")
        n += 1
    result.rename(target)
    return target


def dry_run_requested(argv) -> bool:
    """Whether Snakemake's command line asks for a dry run (``-n``, ``--dry-run``, ``--dryrun`` or a
    cluster of short flags such as ``-np``): the Snakefile is read before Snakemake says so."""
    for arg in argv[1:]:
        if arg in ("--dry-run", "--dryrun"):
            return True
        if arg.startswith("-") and not arg.startswith("--") and arg[1:].isalpha() and "n" in arg[1:]:
            return True
    return False


#: how a run that stopped at its wall-clock limit says so (solver.fe.solve)
TIME_LIMIT_MESSAGE = re.compile(r"wall-clock limit of ([0-9.eE+-]+) s reached")


def timed_out_below(result: Path, limit_s: float | None) -> str | None:
    """Why a finished run is to be made again under today's ``limit_s``: it failed at a wall-clock
    limit lower than that (the message says "raise time_limit_s"); None otherwise."""
    if limit_s is None:
        return None
    import netCDF4

    try:
        with netCDF4.Dataset(result, "r") as nc:
            status = nc.getncattr("status") if "status" in nc.ncattrs() else None
            message = nc.getncattr("message") if "message" in nc.ncattrs() else ""
    except (OSError, RuntimeError):
        return None
    m = TIME_LIMIT_MESSAGE.search(str(message)) if status == "failed" else None
    if m and float(m.group(1)) < float(limit_s):
        return f"failed at the wall-clock limit of {float(m.group(1)):g} s, below fe.time_limit_s = {float(limit_s):g}"
    return None


def derived_damage(path: Path) -> str | None:
    """Why a comparison (JSON) or an extraction or mesh (netCDF) cannot be read, or None (only opened)."""
    try:
        if path.suffix == ".json":
            import json

            with open(path) as fh:
                json.load(fh)
        elif path.suffix == ".nc":
            import netCDF4

            with netCDF4.Dataset(path, "r"):
                pass
    except (OSError, RuntimeError, ValueError) as exc:
        return f"not readable ({type(exc).__name__}: {exc})"
    return None


def damaged_meshes(runs_dir, dry_run: bool = False) -> list[str]:
    """The case keys' meshes (``<runs_dir>/<key>/mesh.nc``) that cannot be read (cut short by a full
    disk, say): moved aside (``mesh.nc.damaged``) unless ``dry_run``, so that rule mesh builds them
    again before the next FE run of that key reads one; a report line each.  The mesher is
    deterministic: the runs made on the old mesh stay valid."""
    lines = []
    for mesh in sorted(Path(runs_dir).glob("*/mesh.nc")):
        why = derived_damage(mesh)
        if why is None:
            continue
        if dry_run:
            lines.append(f"mesh {mesh}: damaged, {why}; would be built again")
        else:
            moved = quarantine(mesh)
            lines.append(f"mesh {mesh}: damaged, {why}; moved to {moved.name}, built again for the next run of its key")
    return lines


def _verdict(result: Path, time_limit_s: float | None) -> tuple[str, str] | None:
    """(why the run is made again, the suffix it is set aside with), or None for a sound run."""
    reason = "missing" if not result.exists() else result_damage(result)
    if reason is not None:
        return reason, "damaged"
    reason = timed_out_below(result, time_limit_s)
    return None if reason is None else (reason, "timed_out")


def recover_runs(out_dir, runs_dir, dry_run: bool = False, consumers=(), plan_dirs=(),
                 time_limit_s: float | None = None) -> list[tuple[str, str]]:
    """Find derived files whose FE result is missing or damaged; unless ``dry_run``, quarantine the
    damaged results and remove those files.  The derived files are the comparisons under
    ``out_dir`` (``<role>/compare/<key>/<point>.json``, one run each), the extractions in
    ``plan_dirs`` (the current measurement plans' ``<key>/<point>.nc``, of run keys whose folder
    still exists: removed too, so that the FE run, which is the part's record, is made again
    rather than left aside) and ``consumers``: (optimiser step, [the FE results it compared])
    pairs.  A run that failed at a wall-clock limit below ``time_limit_s`` is set aside
    (``result.nc.timed_out``) and made again like a damaged one.  (derived path, report line) per
    removed file."""
    pairs = []
    for comparison in sorted(Path(out_dir).glob("*/compare/*/*.json")):
        pairs.append((comparison, [Path(runs_dir) / comparison.parent.name / comparison.stem / "result.nc"]))
    for plan_dir in plan_dirs:
        for extraction in sorted(Path(plan_dir).glob("*/*.nc")):
            key = Path(runs_dir) / extraction.parent.name
            if (key / "case.yaml").exists():      # a run key removed as a whole is not brought back
                pairs.append((extraction, [key / extraction.stem / "result.nc"]))
    pairs += [(Path(path), [Path(r) for r in results]) for path, results in consumers]
    lines, moved, verdicts = [], {}, {}
    for derived, results in pairs:
        if not derived.exists():
            continue
        own = derived_damage(derived)
        if own is not None:     # the derived file itself cut short: made again from its run
            if not dry_run:
                derived.unlink()
            again = ("would be made again by a real run (not in this dry run's plan)" if dry_run
                     else "removed and made again")
            lines.append((str(derived), f"{derived}: {own}; {again}"))
            continue
        bad = []
        for result in results:
            if result in moved:
                bad.append((result, moved[result]))
                continue
            if result not in verdicts:      # a run read by several derived files is opened once
                verdicts[result] = _verdict(result, time_limit_s)
            if verdicts[result] is None:
                continue
            reason, suffix = verdicts[result]
            # a dry run removes nothing, so Snakemake's plan below it cannot show these jobs
            action = ("would be recomputed by a real run (this dry run removes nothing, so its plan does not "
                      "list the jobs)" if dry_run else "is recomputed")
            if not dry_run and result.exists():
                action = f"moved to {quarantine(result, suffix).name}; the run {action}"
            moved[result] = (reason, action)
            bad.append((result, moved[result]))
        if not bad:
            continue
        if not dry_run:
            derived.unlink()
        what = ("the comparison" if derived.parent.parent.name == "compare" else
                "the extraction" if derived.suffix == ".nc" else "the optimiser step")
        for result, (reason, action) in bad:
            lines.append((str(derived), f"FE result {result}: {reason}; {action}, with {what} {derived}"))
    return lines
