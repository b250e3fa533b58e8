"""Snakemake script: one step of the optimiser (ask/tell).

Step 0 creates the optimiser (Gauss-Newton or Box-Wilson, config calibration.method) from
the config and the measured map; step k compares step k-1's FE results with the map (in this
one process, for all its points: each result extracted at the measurement plan, or its extraction
read when made already, then correlated: capfit.extraction), tells it the comparisons and saves the state
with the next points.  The mesh check's step 0 (input ``coarse``, the search's final state)
starts the same search at the search's estimate.
"""
import os

# the lab tests' material-point kernels come from the workflow's numba cache (rule warm_numba)
os.environ.setdefault("NUMBA_CACHE_DIR", os.path.abspath(snakemake.params.numba_cache))  # noqa: F821
# the step in the warm process when one is up (its imports done there once: capfit.served)
from capfit.served import serve_this_script, served  # noqa: E402

serve_this_script(__real_file__, bool(snakemake.resources.fe_server))  # noqa: F821

from capfit.calibration_record import record_code
from capfit.compare import DamagedResult, measurement_matrix
from capfit.extraction import correlate, extraction_file, read_plan_file
from capfit.measure.densitymap import read_map
from capfit.estimate.gauss_newton import GaussNewton
from capfit.estimate.loading import load_optimiser
from capfit.labtests import LabTestError, case_simulator, lab_measurement, read_lab_tests
from capfit.press import press_measurement, read_press_record
from capfit.rsm.optimizer import Optimizer
from solver.fe.case import load_case
from solver.server import SERVED

sm = snakemake  # noqa: F821  (injected by Snakemake)
p = sm.params
k = int(sm.wildcards.k)
tests = read_lab_tests(sm.input.lab_tests) if "lab_tests" in sm.input.keys() else None
case = load_case(sm.input.case) if tests else None
lab_values = case_simulator(case, tests, p.fixed) if tests else None
lab_strict = case_simulator(case, tests, p.fixed, strict=True) if tests else None


def with_lab(point, result):
    """A comparison's result plus the lab tests simulated at its point (a failed test fails the point)."""
    if tests is None or result.get("status") == "failed":
        return result
    try:
        return {**result, "lab": lab_strict(point).tolist()}
    except LabTestError as exc:
        return {"status": "failed", "reason": str(exc)}


if k == 0:
    mp = read_map(sm.input.map)
    measurement = measurement_matrix(mp)
    cls = GaussNewton if p.method == "gauss_newton" else Optimizer
    extra = {"lab": lab_measurement(tests)} if tests else {}
    if "press_record" in sm.input.keys():
        extra["press"] = press_measurement(read_press_record(sm.input.press_record))
    coarse = None
    if "coarse" in sm.input.keys():
        # the mesh check: the search again on the case's mesh, from the coarse estimate (which measures
        # its own sensitivities there: settings REFINED_SEARCH)
        coarse = load_optimiser(sm.input.coarse).best()
    start = coarse["point"] if coarse else dict(p.start)
    prefit_log = None
    if tests and cls is GaussNewton and "coarse" not in sm.input.keys():
        # the start moved onto the material tests (capfit.estimate.prefit): no FE run
        from capfit.estimate.prefit import lab_start

        moved, chi0, chi1, n_sim = lab_start(list(p.bounds), p.bounds, start, [t.value for t in tests],
                                             [t.sigma for t in tests], lab_values)
        prefit_log = (f"start {start} -> {moved} on the lab tests (chi2 {chi0:.4g} -> {chi1:.4g}, "
                      f"{n_sim} material-point simulations)")
        start = moved
    opt = cls.create(p.bounds, start, measurement=measurement, **extra, **dict(p.settings))
    if prefit_log:
        opt.state["log"].insert(0, f"[0] {prefit_log}")
    if "coarse" in sm.input.keys() and coarse is None:
        opt.abandon("mesh check not run: the search has no estimate")
else:
    opt = load_optimiser(sm.input.state)
if isinstance(opt, GaussNewton):
    opt.lab_model = lab_values      # the profile checks evaluate the material tests exactly
if k > 0 and opt.done:
    # a step past where the search stopped: one of an earlier run's longer search, which Snakemake can
    # keep in the DAG of a rerun whose search stops sooner.  It has nothing to tell: the state is
    # carried over, with a note in its log (the workflow reads the first state that is done)
    opt.state["log"].append(f"[{opt.n_evaluations}] step {k}: the search had stopped at step {k - 1}; state carried over")
elif k > 0:
    mp = read_map(sm.input.map)
    press = sm.input.press_record if "press_record" in sm.input.keys() else None
    plan = read_plan_file(sm.input.plan)
    results = []
    for point, path, extracted in zip(opt.ask(), sm.input.results, p.extractions):
        try:
            v = correlate(extraction_file(path, plan, extracted), mp, press_record=press, **p.compare)
        except DamagedResult as exc:
            raise SystemExit(str(exc)) from None
        results.append(with_lab(point, v) if v["status"] == "ok" else {"status": "failed", "reason": v.get("reason")})
    opt.tell(results)
# the FE results this step compared, as the workflow named them: a rerun checks these for damage
# (with the config of then; today's fixed values or mesh would name other runs)
opt.state["compared_results"] = list(sm.input.results) if "results" in sm.input.keys() else []
# which code made the steps: a chain continued by another version says so in the record
record_code(opt.state)
with open(sm.log[0], "w") as log:
    log.write(f"step {k}: {opt.n_evaluations} evaluations, "
              f"{'done: ' + str(opt.stopping_reason) if opt.done else str(len(opt.ask())) + ' points pending'}\n")
    for line in opt.state["log"][-5:]:
        log.write(f"  {line}\n")
    if served():
        log.write(f"  ({SERVED})\n")
opt.save(sm.output[0])
