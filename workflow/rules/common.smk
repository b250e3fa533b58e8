# Helpers shared by the rules: configuration, run keys, frozen cases, checksums, input functions.
import functools
import hashlib
import json
import os
import sys
from pathlib import Path

import numpy as np
import yaml
from snakemake.utils import validate

from capfit.config_check import ConfigError, check_config, files_giving, schema_error
from capfit.workflow_io import point_string, write_json
from solver import build as solver_build
from solver.atomic_io import sha256_of
from solver.atomic_io import write_text_atomic


SCHEMA = str(Path(workflow.basedir) / "config" / "schema.yaml")


def refuse(message):
    """A bad configuration: one line naming the config file that gives the key (all of them when
    none does) and the key, no traceback."""
    hits = files_giving(message, workflow.configfiles)
    files = os.path.relpath(hits[0]) if hits else ", ".join(os.path.relpath(f) for f in workflow.configfiles)
    sys.exit(f"error in {files or 'the config'}: {message}")


def drop_nulls(mapping):
    """Remove, in place, every key whose value is null: a later config file (--configfile A B,
    merged key by key) removes a key of an earlier one by giving it as null."""
    for key in [k for k, v in mapping.items() if v is None]:
        del mapping[key]
    for value in mapping.values():
        if isinstance(value, dict):
            drop_nulls(value)


# the schema's violation in one line (Snakemake's own message dumps the schema), then its
# defaults filled in, then what the schema cannot express (capfit.config_check)
drop_nulls(config)
_problem = schema_error(config, SCHEMA)
if _problem:
    refuse(_problem)
# measurement.exclude as the config files give it, before the schema's default fills it in: with a
# manifest, only an exclusion the config gives applies to the plan file (manifest_exclusion)
EXCLUDE_GIVEN = {
    role: "exclude" in ((config.get(role) or {}).get("measurement") or {}) for role in ("calibration", "verification")
}
validate(config, SCHEMA)
try:
    check_config(config)
except ConfigError as exc:
    refuse(exc)


CASE = config["case"]
OUT = f"results/{CASE}"
RUNS = "results/runs"              # FE runs of every case, keyed by content: reused across cases and reruns
ROLES = [r for r in ("calibration", "verification") if r in config]
VERIFICATION = "verification" in config   # a second part to verify the calibration on (optional)

CAL = config["calibration"]
NAMES = list(CAL["parameters"])    # calibrated parameters, in config order
FIXED = {k: float(v) for k, v in CAL.get("fixed", {}).items()}
OVERRIDDEN = sorted(set(NAMES) | set(FIXED))
METHOD = CAL["method"]
# the mesh check (Gauss-Newton only): the search on the case's mesh coarsened by COARSENING, then
# repeated from its estimate on the case's own mesh
MESH_CHECK = METHOD == "gauss_newton" and CAL["mesh_check"]["enabled"]
COARSENING = float(CAL["mesh_check"]["search_coarsening"])
# ... and one run at the search's estimate on the case's mesh refined by COARSENING (the third mesh)
THIRD_MESH = MESH_CHECK and CAL["mesh_check"]["third_mesh"]
SEARCH_REFINEMENT = 1.0 / COARSENING if MESH_CHECK else 1.0   # mesh of the search, relative to the case's
DEMO = CAL["measurement"].get("demo", {})
# a virtual lab (demo.truth_parameters) may measure its own material tests and press record on the
# truth (rules virtual_lab_tests, virtual_press_record) instead of reading measured sheets
VIRTUAL_LAB_TESTS = f"{OUT}/calibration/virtual_lab/lab_tests.csv"
VIRTUAL_PRESS_RECORD = f"{OUT}/calibration/virtual_lab/press_record.csv"
# material tests fitted with the map (simulated inside the optimiser steps)
LAB_TESTS = CAL.get("lab_tests") or (VIRTUAL_LAB_TESTS if "lab_test_plan" in DEMO else None)
# punch forces fitted with the map (extracted by the compare jobs)
PRESS_RECORD = CAL.get("press_record") or (VIRTUAL_PRESS_RECORD if "press_plan" in DEMO else None)


def virtual_lab_seed(generator):
    """The seed of the virtual lab's material tests or press record ("lab_tests", "press_record"):
    drawn from demo.seed's own stream for that generator.  demo.seed + 1 and + 2 were the streams of
    the photos and material tests of the configs seeded one and two higher (numpy's default_rng(s)
    is default_rng([s, 0]), the stream of photo 0), so replicates seeded 1, 2, 3, ... shared noise."""
    stream = {"lab_tests": 2**31 + 1, "press_record": 2**31 + 2}[generator]
    return int(np.random.SeedSequence([DEMO.get("seed", 0), stream]).generate_state(1)[0])


def photos_priority(wc):
    """The calibration's virtual experiment and image analysis ahead of the verification's: its first
    optimiser step waits for them, the verification's are only needed at the end."""
    return 30 if wc.role == "calibration" else 0


SOLVER_BUILD = solver_build()
NUMBA_CACHE = f".numba_cache/{SOLVER_BUILD}"
NUMBA_READY = f"{NUMBA_CACHE}/ready"


def write_if_changed(path, text):
    """Write text unless the file already holds it: its mtime then changes only with its content."""
    p = Path(path)
    if p.exists() and p.read_text() == text:
        return
    write_text_atomic(p, text)


MATERIAL_TESTS = config.get("material_tests")
#: config key of material_tests -> option of `python -m capfit material card` (docs/material-tests.md)
MATERIAL_CARD_FLAGS = {
    "bars": "--bars", "strength": "--strength", "isostatic": "--isostatic", "closed_die": "--closed-die",
    "fill_density": "--fill-density", "theoretical_density": "--theoretical-density", "R": "--R",
    "alpha": "--alpha", "K": "--K", "ev_pl0": "--ev-pl0", "E": "--E", "nu": "--nu", "d": "--d",
    "beta": "--beta", "modulus_law": "--modulus-law", "poisson_law": "--poisson-law",
    "hardening_law": "--hardening-law", "pb_initial": "--pb-initial",
}
SHEET_KEYS = ("bars", "strength", "isostatic", "closed_die")


def material_card_options(tests):
    """Command-line options of `python -m capfit material card` for config['material_tests']."""
    import shlex

    opts = [f"{MATERIAL_CARD_FLAGS[k]} {shlex.quote(str(v))}" for k, v in tests.items() if k in MATERIAL_CARD_FLAGS]
    if tests.get("under_load"):
        opts.append("--under-load")
    return " ".join(opts)


def built_material():
    """The card built from material-test sheets (a checkpoint), or None: the case files' own cards."""
    if not MATERIAL_TESTS:
        return None
    from solver.card import load_material

    return load_material(checkpoints.material_card.get().output.card).to_dict()


def frozen_case(role, refinement=1.0, mesh_size=None, material=None):
    """(run key, path) of the role's case, material inlined, frozen under results/runs/<key>/case.yaml.

    The key hashes everything an FE run depends on except the design parameters (which the
    run key's point string carries): geometry, process, tooling, mesh, the material card's other
    values and the solver build.  Written when absent only, so a touched source file reruns nothing.
    ``refinement``: the mesh's element size divided by it (the mesh check's case); ``mesh_size``:
    the element size itself; ``material``: card values replaced (a virtual experiment's truth).
    """
    case_file = config[role]["fe_case"]
    # keyed on the mtimes of the file and of its material card too: either edited while Snakemake
    # runs is read again
    return _frozen_case(role, case_file, _case_stamps(case_file), float(refinement), mesh_size,
                        tuple(sorted((material or {}).items())))


def _case_stamps(case_file):
    """(mtime of the case file, mtime of the material card file it names, or None)."""
    stamp = os.stat(case_file).st_mtime_ns
    card = _card_file(case_file, stamp)
    return stamp, (os.stat(card).st_mtime_ns if card is not None and card.exists() else None)


@functools.lru_cache(maxsize=None)
def _card_file(case_file, case_mtime_ns):
    """The material card file a case file names (read once per version of it), or None for an
    inline card (the case file's mtime covers it) or a file load_case will refuse."""
    try:
        with open(case_file) as fh:
            card = (yaml.safe_load(fh) or {}).get("material")
    except (OSError, yaml.YAMLError, AttributeError):
        return None
    return Path(case_file).parent / card if isinstance(card, str) else None


@functools.lru_cache(maxsize=None)
def _frozen_case(role, case_file, stamps, refinement, mesh_size, material):
    """frozen_case, read and validated once per (role, case file, its and its card's mtimes,
    refinement, mesh_size, material items)."""
    material = dict(material)
    from solver.fe.case import load_case

    case = load_case(case_file).to_dict()
    if mesh_size is None:
        mesh_size = config[role].get("mesh_size")      # the config's element size over the case file's
    if mesh_size is not None:
        case["mesh"]["size"] = float(mesh_size)
    if refinement != 1.0:
        case["mesh"]["size"] = case["mesh"]["size"] / refinement
    card = built_material()
    if card is not None:
        case["material"] = card
    if material:            # card values, and the walls' and hardening's design values (solver.fe.case)
        from solver.fe.case import with_design_values

        case = with_design_values(load_case(case), material).to_dict()
    case.pop("time_limit_s", None)
    keyed = json.loads(json.dumps(case))
    for name in OVERRIDDEN:
        keyed["material"].pop(name, None)
        if name == "mu":        # every wall's friction comes from the point string
            for wall in ("die", "core_rod", "side"):
                keyed["friction"].pop(wall, None)
    digest = hashlib.sha256(json.dumps({"case": keyed, "design": OVERRIDDEN, "solver": SOLVER_BUILD},
                                       sort_keys=True).encode()).hexdigest()[:12]
    path = Path(RUNS) / digest / "case.yaml"
    if not path.exists():
        write_text_atomic(path, yaml.safe_dump(case, sort_keys=False))
    return digest, str(path)


def fe_key(role, refinement=1.0):
    return frozen_case(role, refinement)[0]


def run_point(values):
    """The run key's point string of optimiser values plus the fixed ones."""
    return point_string({**values, **FIXED})


def result_path(role, values, refinement=1.0):
    """The role's FE result at optimiser values (plus the fixed ones)."""
    return f"{RUNS}/{fe_key(role, refinement)}/{run_point(values)}/result.nc"


def compare_path(role, values, refinement=1.0, study=False):
    """The comparison of the role's FE run at values; ``study``: the values win over calibration.fixed
    (a side study's sweep of a fixed parameter stays a sweep)."""
    point = point_string({**FIXED, **values}) if study else run_point(values)
    return f"{OUT}/{role}/compare/{fe_key(role, refinement)}/{point}.json"


# ---- measurement --------------------------------------------------------------------------------
def measurement(role):
    return config[role]["measurement"]


def truth_run(role):
    """The FE result a virtual experiment photographs: the truth file, or the truth run's result.nc
    (the case on mesh truth_mesh, default half its size, at truth_parameters)."""
    demo = measurement(role)["demo"]
    if "truth" in demo:
        return demo["truth"]
    from solver.fe.case import load_case

    values = {**FIXED, **demo["truth_parameters"]}
    overridden = {n: v for n, v in values.items() if n in OVERRIDDEN}
    other = {n: v for n, v in values.items() if n not in OVERRIDDEN}
    size = demo.get("truth_mesh", 0.5 * config[role].get("mesh_size", load_case(config[role]["fe_case"]).mesh.size))
    key = frozen_case(role, mesh_size=size, material=other)[0]
    return f"{RUNS}/{key}/{point_string({n: overridden[n] for n in OVERRIDDEN})}/result.nc"


def micrograph_checksum(role):
    """A checksum file of the user's manifest and images, rewritten only when their content changes,
    so that copied micrographs with old modification times still rerun the measurement."""
    from capfit.csv_rows import read_rows
    from capfit.measure.manifest import ManifestError

    m = measurement(role)
    manifest = Path(m["manifest"])
    try:
        # the measurement's own reader: comment and blank lines skipped, line numbers the file's
        rows = read_rows(manifest, ("image",), "manifest", ManifestError, optional=("mask",), extra_ok=True,
                         rows_are="photos")
    except ManifestError as exc:
        refuse(f"{role}.measurement: {exc}")
    files = [manifest]
    for line, cells in rows:
        for col in ("image", "mask"):
            name = cells.get(col, "").strip()
            if not name:
                continue
            f = manifest.parent / name
            if not f.is_file():
                # before any job: a missing image is the manifest's error, not a traceback
                sys.exit(f"error in {manifest}, line {line}, column {col}: {name!r} not found "
                         f"(looked for {f}; names are relative to the manifest's folder)")
            files.append(f)
    path = f"{OUT}/{role}/micrographs.sha256"
    write_if_changed(path, sha256_of(files) + "\n")
    return path


# ---- measurement plans: where the photos are, not what they show (capfit.extraction) ------------
PLANS = "results/plans"   # plan.json and the FE results extracted at it, keyed by the plan's content


def measurement_plan(role):
    """(key, path) of the role's measurement plan, written under results/plans/<key>/plan.json when
    absent: from the manifest's positions and the plan's registration (no image read), or from the
    virtual experiment's frames.  New micrographs at the same positions keep the key, and with it
    every extraction made."""
    m = measurement(role)
    stamps = tuple(os.stat(m[k]).st_mtime_ns for k in ("manifest", "plan")) if "manifest" in m else ()
    return _measurement_plan(role, stamps)


@functools.lru_cache(maxsize=None)
def _measurement_plan(role, stamps):
    """measurement_plan, computed once per role and (with real photos) the manifest's and plan's mtimes."""
    from capfit.extraction import SETTINGS, plan_from_manifest, plan_key

    settings = {k: v for k, v in comparison_settings(role).items() if k in SETTINGS}
    m = measurement(role)
    if "manifest" in m:
        from capfit.measure.manifest import ManifestError

        from solver.fe.case import CaseError, load_case

        try:
            plan = plan_from_manifest(m["manifest"], m["plan"], exclude=manifest_exclusion(role),
                                      exclude_given_as=f"config {role}.measurement.exclude",
                                      part=load_case(config[role]["fe_case"]), order=m["order"], **settings)
        except (ManifestError, CaseError) as exc:      # before any job: the photos' positions are the plan
            refuse(f"{role}.measurement: {exc}")
    else:
        import tempfile

        from capfit.synth import demo_experiment
        from solver.fe.case import load_case

        rho_th = load_case(config[role]["fe_case"]).material.theoretical_density
        with tempfile.TemporaryDirectory() as tmp:
            manifest = demo_experiment(m["demo"], m["exclude"], rho_th).write_plan(tmp)
            plan = plan_from_manifest(manifest, Path(tmp) / "case.yaml", **settings)
    key = plan_key(plan)
    path = Path(PLANS) / key / "plan.json"
    if not path.exists() or _unreadable_json(path):
        # written when absent only (its mtime then changes with its content), and again when cut short
        write_json(path, plan)
    return key, str(path)


def _unreadable_json(path):
    """Whether a JSON file cannot be read (cut short by a full disk, say): named, to be written again."""
    from capfit.run_store import derived_damage

    why = derived_damage(path)
    if why is not None:
        print(f"{path}: damaged, {why}; written again", file=sys.stderr)
    return why is not None


def extraction_path(role, fekey, point):
    """The role's FE run (fekey, point) extracted at the role's measurement plan."""
    return f"{PLANS}/{measurement_plan(role)[0]}/{fekey}/{point}.nc"


def extraction_of_result(role, result):
    """extraction_path of an FE result's path (results/runs/<fekey>/<point>/result.nc)."""
    fekey, point = Path(result).parts[-3:-1]
    return extraction_path(role, fekey, point)


def correlate_inputs(wc):
    """The FE run extracted at the role's plan and the measured map; for the calibration part also
    the press record."""
    inputs = {"extraction": extraction_path(wc.role, wc.fekey, wc.point), "map": f"{OUT}/{wc.role}/map.nc"}
    if PRESS_RECORD and wc.role == "calibration":
        inputs["press_record"] = PRESS_RECORD
    return inputs


def measure_inputs(wc):
    m = measurement(wc.role)
    if "manifest" in m:
        return {"manifest": m["manifest"], "plan": m["plan"], "checksum": micrograph_checksum(wc.role)}
    folder = f"{OUT}/{wc.role}/micrographs"
    return {"folder": folder}


def manifest_exclusion(role):
    """The edge exclusion the config gives for a role's manifest, or None: the plan file's own then
    decides (capfit.measure.manifest.with_exclusion; a different one in both was refused)."""
    return measurement(role)["exclude"] if EXCLUDE_GIVEN[role] else None


def measure_args(wc, input):
    if "manifest" in input.keys():
        ex = manifest_exclusion(wc.role)
        return f"{input.manifest} --case {input.plan}" + (f" --exclude {ex['columns']} {ex['rows']}" if ex else "")
    return f"{input.folder}/manifest.csv --case {input.folder}/case.yaml"


# ---- the report's verification part (optional) ---------------------------------------------------
VERIFICATION_MAPS = f"{OUT}/plots/verification_maps.png"


def verification_plot_inputs():
    """The verification part's measured map and best comparison, when the config has that part."""
    if not VERIFICATION:
        return {}
    return {"ver_map": f"{OUT}/verification/map.nc", "ver_compare": best_compare("verification")}


def verification_plot_outputs():
    if not VERIFICATION:
        return {}
    return {
        "verification_maps": report(
            f"{OUT}/plots/verification_maps.png", caption="../report/verification.rst", category="Verification"
        )
    }


# ---- optimiser steps ----------------------------------------------------------------------------
STEP = f"{OUT}/calibration/steps/step_{{k}}.json"   # one checkpoint per step (GN) or round (RSM)
FINE_STEP = f"{OUT}/calibration/mesh_check/step_{{k}}.json"   # the same on the case's mesh


def comparison_settings(role="calibration"):
    """How an FE result is compared with the role's map (calibration.compare, the measurement's order
    and section): the keyword arguments of capfit.compare.compare_result_file."""
    m = measurement(role)
    return {"variable": CAL["compare"]["variable"], "fit": CAL["compare"]["fit"], "n_sub": CAL["compare"]["n_sub"],
            "at": CAL["compare"]["at"], "order": m["order"], "section": m.get("section")}


def optimiser_settings(stage="search"):
    """The optimiser's settings from the config; with the mesh check the first (coarse) search only
    brings the second close (capfit.estimate.discretisation.COARSE_SEARCH)."""
    if METHOD == "gauss_newton":
        from capfit.estimate.discretisation import COARSE_SEARCH, REFINED_SEARCH

        s = {k: CAL[k] for k in ("fd_step", "trust_radius", "chi2_tol", "offset", "scale", "profile_checks")
             if k in CAL}
        if "max_evaluations" in CAL:
            s["max_evaluations"] = CAL["max_evaluations"]
        if MESH_CHECK:
            s.update(COARSE_SEARCH if stage == "search" else REFINED_SEARCH)
        return s
    s = {k: CAL[k] for k in ("absobj", "dvconv", "region_half") if k in CAL}
    if "maxdes" in CAL:
        s["maxdes"] = CAL["maxdes"]
    s["objective"] = CAL["objective"]
    if CAL["objective"] == "r":
        s["constraint"] = {"rmse": CAL["rmse_max"]}
    return s


def _checkpoint(stage):
    return checkpoints.calibration_step if stage == "search" else checkpoints.mesh_check_step


def step_state(k, stage="search"):
    with open(_checkpoint(stage).get(k=k).output[0]) as fh:
        return json.load(fh)


def _stage_inputs(wc, stage):
    k = int(wc.k)
    inputs = {"map": f"{OUT}/calibration/map.nc", "plan": ancient(measurement_plan("calibration")[1])}
    if PRESS_RECORD:
        inputs["press_record"] = PRESS_RECORD
    if LAB_TESTS:
        # the material the lab tests are simulated with: the frozen case's card (any mesh)
        inputs["lab_tests"] = LAB_TESTS
        inputs["case"] = frozen_case("calibration")[1]
        inputs["numba"] = ancient(NUMBA_READY)
    if k == 0 and stage == "mesh_check":
        inputs["coarse"] = final_step(wc)
    if k > 0:
        prev = _checkpoint(stage).get(k=k - 1).output[0]
        inputs["state"] = prev
        # the step compares its points' FE results with the map itself: one process per step, not one
        # per point (a comparison's own work is a fraction of a Python start-up with xarray)
        inputs["results"] = pending_results(prev, SEARCH_REFINEMENT if stage == "search" else 1.0)
    return inputs


@functools.lru_cache(maxsize=None)
def _pending_points(state_file, mtime_ns):
    """(parameter names, the points a saved optimiser state waits for); keyed by the file's mtime, so a
    rewritten state is read again."""
    with open(state_file) as fh:
        state = json.load(fh)
    return [p["name"] for p in state["parameters"]], [tuple(x) for x in state["pending"]]


def pending_results(state_file, refinement):
    """The FE result files of the points an optimiser state waits for: what the next step compares."""
    names, pending = _pending_points(str(state_file), os.stat(state_file).st_mtime_ns)
    return [result_path("calibration", dict(zip(names, x)), refinement) for x in pending]


def step_extractions(wc, input):
    """Where a step's FE results are extracted at the calibration's plan (the step extracts them, or
    reads the extractions already made)."""
    return [extraction_of_result("calibration", r) for r in (input.results if "results" in input.keys() else [])]


def step_inputs(wc):
    return _stage_inputs(wc, "search")


def fine_step_inputs(wc):
    return _stage_inputs(wc, "mesh_check")


def final_step(wc, stage="search"):
    """The state of the step where the optimiser stopped (a bounded walk over the checkpoints)."""
    for k in range(CAL["max_rounds"]):
        if step_state(k, stage)["done"]:
            return (STEP if stage == "search" else FINE_STEP).format(k=k)
    raise ValueError(f"config calibration.max_rounds = {CAL['max_rounds']}: the optimiser has not stopped; "
                     "raise max_rounds or lower maxdes / max_evaluations")


def search_states(wc):
    """The final state of the search and, with the mesh check, of its repeat on the case's mesh."""
    out = {"state": final_step(wc)}
    if MESH_CHECK:
        out["fine_state"] = final_step(wc, "mesh_check")
    return out


def third_mesh_comparisons(wc=None):
    """With calibration.mesh_check.third_mesh, the comparison of the search's estimate on the case's mesh
    refined by search_coarsening ({} before an estimate): with the two searches' runs at that point
    (the refined search starts there), three meshes at one point.  Needs only the search, so that
    rule all asks for it while the refined search runs."""
    from capfit.estimate.loading import load_optimiser

    best = load_optimiser(final_step(None)).best() if THIRD_MESH else None
    if best is None:
        return {}
    from solver.fe.case import element_count, load_case

    case = load_case(frozen_case("calibration")[1])     # the refined one is refused past max_elements
    if element_count(case.columns, case.mesh.size / COARSENING) > case.mesh.max_elements:
        print(f"calibration.mesh_check.third_mesh: the case's mesh refined by {COARSENING:g} would have more than "
              f"mesh.max_elements = {case.mesh.max_elements} elements; the allowance is the two searches'",
              file=sys.stderr)
        return {}
    return {"finest_fields": compare_path("calibration", best["point"], COARSENING)}


def final_states(wc):
    """The search's final state and, with the mesh check, the refined search's (and the comparisons
    of its third mesh); with lab tests, the sheet and the case they are simulated on."""
    out = search_states(wc)
    out.update(third_mesh_comparisons())
    if LAB_TESTS and METHOD == "gauss_newton":
        # the profile-likelihood intervals simulate the material tests (the frozen case's card)
        out.update(lab_tests=LAB_TESTS, case=frozen_case("calibration")[1], numba=ancient(NUMBA_READY))
    return out


def calibrated_point():
    """The point calibration.yaml reports (its run_key), from the searches' final states: the runs at
    the estimate (verification, the maps) need not wait for the intervals."""
    from capfit.estimate.loading import load_optimiser
    from capfit.estimate.report import reported_search

    opt = load_optimiser(final_step(None))
    if MESH_CHECK:
        opt = reported_search(opt, load_optimiser(final_step(None, "mesh_check")))
    best = opt.best()
    if best is None:
        checkpoints.calibration.get()     # calibration.yaml first: it records why there is no estimate
        raise ValueError(f"the calibration has no estimate ({opt.stopping_reason}): see {OUT}/calibration.yaml")
    return {**best["point"], **FIXED}


def best_compare(role):
    def inputs(wc):
        return compare_path(role, calibrated_point())

    return inputs


def input_checksums(wc):
    """Files whose checksums go into calibration.yaml's provenance."""
    files = [CAL["fe_case"], frozen_case("calibration")[1]] + [f for f in (LAB_TESTS, PRESS_RECORD) if f]
    if MATERIAL_TESTS:
        files += [MATERIAL_TESTS[k] for k in SHEET_KEYS if k in MATERIAL_TESTS]
    m = measurement("calibration")
    files += [m["manifest"], m["plan"]] if "manifest" in m else [truth_run("calibration")]
    return files


# ---- side studies -------------------------------------------------------------------------------
def demo_truth():
    """The sensitivity study's centre: the virtual experiment's truth_parameters, or the R and alpha a
    committed truth field was computed at (its attributes, data/make_truth.py), or the case card's."""
    from solver.fe.case import load_case

    demo = measurement("calibration").get("demo", {})
    card = load_case(config["calibration"]["fe_case"]).material
    out = {"R": float(card.R(1.0)), "alpha": float(card.alpha)}
    if "truth" in demo and Path(demo["truth"]).is_file():
        import xarray as xr

        with xr.open_dataset(demo["truth"]) as ds:
            out.update({n: float(ds.attrs[n]) for n in ("R", "alpha") if n in ds.attrs})
    out.update({n: float(v) for n, v in demo.get("truth_parameters", {}).items() if n in ("R", "alpha")})
    return out


TRUTH = demo_truth()
STEPS = {"R": 0.04, "alpha": 0.02}   # central-difference steps of the sensitivity study
GRID = {"R": [0.5, 0.6, 0.7, 0.8, 0.88, 0.96, 1.05, 1.2], "alpha": [0.01, 0.05, 0.09, 0.13, 0.17, 0.21]}


def identifiability_points():
    pts = [dict(TRUTH)]
    for n, h in STEPS.items():
        for s in (-1, 1):
            pts.append({**TRUTH, n: round(TRUTH[n] + s * h, 6)})
    pts += [{"R": r, "alpha": a} for r in GRID["R"] for a in GRID["alpha"]]
    return pts


def search_space_points():
    """The Tables 7/8 study's design points: R swept at alpha_at, alpha swept at R_at (config search_space)."""
    ss = config["search_space"]
    pts = [{"R": float(r), "alpha": float(ss["alpha_at"])} for r in ss["R"]]
    pts += [{"R": float(ss["R_at"]), "alpha": float(a)} for a in ss["alpha"]]
    return pts


def search_space_results(wc):
    # the study's own values win over calibration.fixed (an alpha sweep stays a sweep)
    return [f"{RUNS}/{fe_key('calibration')}/{point_string({**FIXED, **p})}/result.nc"
            for p in search_space_points()]


# ---- recovery of finished runs ------------------------------------------------------------------
def step_files():
    """The optimiser step files on disk, per stage: {pattern: [k, ...]}."""
    out = {}
    for pattern in [STEP] + ([FINE_STEP] if MESH_CHECK else []):
        steps = Path(pattern.format(k=0)).parent
        found = [p.stem.split("_")[-1] for p in steps.glob("step_*.json")] if steps.is_dir() else []
        out[pattern] = sorted(int(k) for k in found if k.isdigit())
    return out


def step_consumers():
    """(optimiser step file, the FE results it compared, as its state records them): a step whose state
    does not say (written before 2026-12-25) or cannot be read is left out; a damaged one is removed,
    named, so that it is made again."""
    out = []
    for pattern, ks in step_files().items():
        for k in ks:
            path = Path(pattern.format(k=k))
            try:
                with open(path) as fh:
                    compared = json.load(fh).get("compared_results")
            except (OSError, ValueError) as exc:
                if not dry_run_requested(sys.argv):
                    path.unlink()
                print(f"optimiser step {path}: damaged ({type(exc).__name__}: {exc}); "
                      f"{'would be' if dry_run_requested(sys.argv) else 'removed and'} made again", file=sys.stderr)
                continue
            if compared:
                out.append((str(path), compared))
    return out


def _stopped(step_path):
    """Whether the optimiser state of a step file has stopped (unreadable: not; step_consumers names it)."""
    try:
        with open(step_path) as fh:
            return bool(json.load(fh).get("done"))
    except (OSError, ValueError):
        return False


def remove_stale_record():
    """calibration.yaml made from a chain of optimiser steps one of which is gone (deleted, damaged, or
    removed by the recovery of a damaged run): removed, so that any target that needs it makes the chain
    and the record again (Snakemake takes an existing target whose checkpoint is missing as done)."""
    record = Path(f"{OUT}/calibration.yaml")
    if not record.exists():
        return
    for pattern, ks in step_files().items():
        gap = next((k for k in range(max(ks) + 1) if k not in ks), None) if ks else 0
        if gap is None and not _stopped(pattern.format(k=max(ks))):
            gap = max(ks) + 1            # the chain's last steps are gone: its last present one goes on
        if gap is not None:
            why = f"optimiser step {pattern.format(k=gap)} is missing"
            if dry_run_requested(sys.argv):
                print(f"{record}: {why}; it would be made again", file=sys.stderr)
            else:
                record.unlink()
                print(f"{record}: {why}; removed, and made again", file=sys.stderr)
            return


# a finished run deleted or damaged since a comparison or an optimiser step read it is recomputed
# (capfit.run_store): the derived file is removed and made a target of rule all; only the main
# process looks (cluster jobs parse this file too)
RECOMPARE = []
if workflow.is_main_process:
    from capfit.run_store import damaged_meshes, dry_run_requested, recover_runs

    for _line in damaged_meshes(RUNS, dry_run=dry_run_requested(sys.argv)):
        print(_line, file=sys.stderr)

    for _role in ROLES:
        if "manifest" in measurement(_role) and measurement(_role).get("demo"):
            # an overlay giving micrographs over the default config's virtual experiment: say which is used
            print(f"{_role}.measurement: the micrographs of {measurement(_role)['manifest']} are measured; "
                  f"the virtual experiment ({_role}.measurement.demo) is not used", file=sys.stderr)

    for _path, _line in recover_runs(OUT, RUNS, dry_run=dry_run_requested(sys.argv), consumers=step_consumers(),
                                     plan_dirs=[Path(measurement_plan(r)[1]).parent for r in ROLES],
                                     time_limit_s=config["fe"]["time_limit_s"]):
        print(_line, file=sys.stderr)
        if _path not in RECOMPARE:
            RECOMPARE.append(_path)
    remove_stale_record()


# the micrographs' checksums: after the plans' checks above (a refused plan writes nothing) and while the
# workflow is read, before Snakemake looks for any job's inputs (written from an input function, the
# first run of a new case found the file missing: Snakemake had already looked)
for _role in ROLES:
    if "manifest" in measurement(_role):
        micrograph_checksum(_role)
