"""The record of a finished calibration: calibration.yaml (the parameters with their intervals,
identifiability, fit and provenance) and evaluations.csv (every FE evaluation of the search and
of the mesh check).  The workflow's calibration rule calls :func:`write_calibration`."""
from __future__ import annotations

import csv
import io
from importlib import metadata
from pathlib import Path

import yaml

from solver.atomic_io import sha256_of, write_text_atomic

from .estimate.gauss_newton import GaussNewton
from .estimate.loading import load_optimiser
from .estimate.report import calibration_entries
from .rsm.report import rsm_entries
from .workflow_io import point_string, to_builtins

#: the packages whose versions calibration.yaml records
RECORDED_PACKAGES = ("dpc-capfit", "numpy", "scipy", "numba", "xarray", "snakemake")
#: the values of an evaluation written to evaluations.csv and calibration.yaml's at_best
VALUE_COLUMNS = ("r", "ssr", "rmse", "bias", "wls")


def _lab_model(inputs, params):
    """The material tests' simulator for the profile-likelihood intervals, None without lab tests."""
    lab_tests = getattr(inputs, "lab_tests", None)
    if lab_tests is None:
        return None
    from solver.fe.case import load_case

    from .labtests import case_simulator, read_lab_tests

    return case_simulator(load_case(inputs.case), read_lab_tests(lab_tests), params.fixed)


def finest_comparison(inputs) -> tuple[dict | None, list[str]]:
    """The comparison of the mesh check's third-mesh run (inputs.finest_fields), or None (with why,
    for the warnings) when there is none or its FE run failed."""
    import json

    path = getattr(inputs, "finest_fields", None)
    if path is None:
        return None, []
    with open(path) as fh:
        comparison = json.load(fh)
    if comparison.get("status") != "ok":
        return comparison, [f"the mesh check's third mesh is not used: {path}: {comparison.get('reason')}"]
    return comparison, []


def code_identity() -> dict:
    """Which code made the record: the solver's build (version and source hash, as in the FE run
    keys) and the calibration package's source hash (its version alone does not change between
    commits, and the search's rules do)."""
    from solver import build

    root = Path(__file__).parent
    return {"solver_build": build(), "capfit_sources_sha256": sha256_of(sorted(root.rglob("*.py")), root)[:16]}


def record_code(state: dict) -> None:
    """Add this code's calibration-package hash to an optimiser state's ``made_by`` (in place)."""
    here = code_identity()["capfit_sources_sha256"]
    state["made_by"] = sorted(set(state.get("made_by", [])) | {here})


def code_warnings(states, folders, here: str) -> list[str]:
    """A warning when the optimiser ``states`` were made, step by step, by other code than ``here``
    (this code's calibration-package hash; a chain kept from before an update and continued): the
    record then mixes their rules.  ``folders``: where the steps' states lie (removing them redoes the
    steps, not the FE runs)."""
    made = sorted({h for st in states for h in st.get("made_by", [])})
    if not made or made == [here]:
        return []
    return [f"the optimiser's steps were made by calibration code {', '.join(made)}, this record by {here}: "
            f"remove {' and '.join(str(f) for f in folders)} and run again to redo the steps with this code (the "
            "FE runs are kept and reused)"]


def map_warnings(path) -> list[str]:
    """The measurement's photo-quality warnings held by the measured map at ``path`` (none without it,
    or from a map written before it held them), each prefixed with what they are."""
    if path is None:
        return []
    import xarray as xr

    with xr.open_dataset(path, engine="netcdf4") as ds:
        text = str(ds.attrs.get("warnings", ""))
    return [f"measurement: {w}" for w in text.splitlines() if w.strip()]


def calibration_document(opt, fine, params, rounds: int, checksums, lab_model=None, third_mesh=None,
                         third_mesh_runs: int = 0) -> dict:
    """calibration.yaml as data: the record of search ``opt``, with ``fine`` the
    mesh check's search (Gauss-Newton) or None; ``params``: case, fixed, n_boot, precision,
    refinement; ``checksums``: the input files whose SHA-256 the record keeps; third_mesh: the FE
    fields at the coarse estimate on three meshes (capfit.estimate.discretisation.third_mesh_fields),
    from ``third_mesh_runs`` FE runs (one where it ran, used or not)."""
    gauss_newton = isinstance(opt, GaussNewton)
    if gauss_newton:
        entries = calibration_entries(opt, params.precision, fine=fine, refinement=params.refinement,
                                      lab_model=lab_model, third_mesh=third_mesh)
        best = entries["estimator"].best()     # the refined search's estimate when the mesh check ran
    else:
        entries, best = rsm_entries(opt, params.n_boot), opt.best()
    values = best["values"] if best else {}
    doc = {
        "case": params.case,
        "parameters": entries["parameters"],
        "fixed": dict(params.fixed),
        "correlation": {"names": opt.names, "matrix": entries["correlation"]},
        "method": "gauss_newton" if gauss_newton else "rsm",
        "objective": "wls" if gauss_newton else opt.state["settings"]["objective"],
        "at_best": {k: values.get(k) for k in ("r", "ssr", "rmse", "bias", "n")},
        "run_key": point_string({**(best["point"] if best else {}), **params.fixed}),
        "fe_evaluations": opt.n_evaluations,
        "fe_failed": sum(e["status"] != "ok" for e in opt.state["evaluations"]),
        "mesh_check_evaluations": fine.n_evaluations if fine is not None else 0,
        "third_mesh_evaluations": third_mesh_runs,
        # every FE run of the calibration, both searches and the third mesh (issue 12's count)
        "fe_evaluations_total": opt.n_evaluations + (fine.n_evaluations if fine is not None else 0)
        + third_mesh_runs,
        "rounds": rounds,
        "stopping_reason": opt.stopping_reason,
        # why the search whose estimate is reported (the mesh check's, when it ran) stopped
        "mesh_check_stopping_reason": fine.stopping_reason if fine is not None else None,
        "warnings": entries["warnings"],
        "provenance": {"software": {pkg: metadata.version(pkg) for pkg in RECORDED_PACKAGES},
                       "code": code_identity(),
                       "inputs_sha256": {str(f): sha256_of([f], names=False) for f in checksums}},
    }
    if gauss_newton:
        doc["determined"] = entries["determined"]
        doc["information"] = entries["information"]
        doc["measurement_bias"] = entries["offset"]
        for key in ("fit", "discretisation", "lab_tests", "press_record"):
            doc[key] = entries[key]
        doc["precision"] = dict(params.precision)
        doc["at_best"]["wls"] = values.get("wls")
    return doc


def evaluations_csv(opt, fine, third_mesh=()) -> str:
    """One row per FE evaluation: the search's, then the mesh check's, then its third mesh's
    (``third_mesh``: the comparison of the run at the coarse estimate on the finest mesh)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["evaluation", "stage", "round", *opt.names, "status", *VALUE_COLUMNS, "reason"])
    stages = [("search", opt)] + ([("mesh_check", fine)] if fine is not None else [])
    rows = [(stage, e["round"], e["point"], e["status"], e["values"], e["reason"])
            for stage, search in stages for e in search.state["evaluations"]]
    last = fine.state["rounds"] if fine is not None else ""
    rows += [("third_mesh", last, [c.get("point", {}).get(n) for n in opt.names], c.get("status"), c,
              c.get("reason", "")) for c in third_mesh]
    for number, (stage, rnd, point, status, v, reason) in enumerate(rows, 1):
        w.writerow([number, stage, rnd, *[repr(x) for x in point], status,
                    *["" if v.get(k) is None else v[k] for k in VALUE_COLUMNS], reason])
    return buf.getvalue()


def write_calibration(inputs, outputs, params) -> None:
    """The calibration rule: inputs state (the last step's optimiser state, named ``step_<k>``),
    optional fine_state (the mesh check), finest_fields (its third mesh's comparison), lab_tests
    and case, checksums, map (the measured map, whose photo-quality warnings the record repeats);
    outputs calibration, evaluations."""
    if "state" not in inputs.keys():
        # Snakemake (--forcerun of an optimiser step) started the job before its inputs were known
        raise SystemExit("the calibration record was started before the optimiser's final state was known "
                         "(a --forcerun of an optimiser step?): run snakemake again")
    opt = load_optimiser(inputs.state)
    fine_state = getattr(inputs, "fine_state", None)
    fine = load_optimiser(fine_state) if fine_state is not None else None
    lab_model = _lab_model(inputs, params) if isinstance(opt, GaussNewton) else None
    rounds = int(Path(inputs.state).stem.split("_")[-1])
    finest, why = finest_comparison(inputs)
    third_mesh = None
    if finest is not None and not why and fine is not None and isinstance(opt, GaussNewton):
        from .estimate.discretisation import third_mesh_fields

        third_mesh = third_mesh_fields(opt, fine, finest)
    doc = calibration_document(opt, fine, params, rounds, inputs.checksums, lab_model, third_mesh,
                               int(finest is not None))
    searches = [(opt, inputs.state)] + ([(fine, fine_state)] if fine is not None else [])
    doc["warnings"] += why + map_warnings(getattr(inputs, "map", None)) + code_warnings(
        [o.state for o, _ in searches], [Path(f).parent for _, f in searches],
        doc["provenance"]["code"]["capfit_sources_sha256"])
    write_text_atomic(outputs.calibration, yaml.safe_dump(to_builtins(doc, nonfinite_to_none=True), sort_keys=False))
    write_text_atomic(outputs.evaluations, evaluations_csv(opt, fine, [finest] if finest is not None else []))
