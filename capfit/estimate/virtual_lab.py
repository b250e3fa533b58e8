"""An in-process virtual lab: FE maps at photo footprints and Gaussian measurement noise.

For studies of the estimator itself (recovery, coverage: tests/ and bench/), where the
image synthesis and analysis of the workflow's virtual experiment (``capfit synth`` +
``capfit measure``) would only add run time: a measured map is the truth run's area
average over each photo's footprint, plus a bias shared by all photos of a specimen
and independent Gaussian photo noise, both seeded.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class PhotoPlan:
    """A grid of photos: region r, z (mm), photo size (mm), both centred in their cells."""

    r: tuple[float, float]
    z: tuple[float, float]
    photo: tuple[float, float]

    def footprints(self):
        nr = int(round((self.r[1] - self.r[0]) / self.photo[0]))
        nz = int(round((self.z[1] - self.z[0]) / self.photo[1]))
        rc = self.r[0] + (np.arange(nr) + 0.5) * (self.r[1] - self.r[0]) / nr
        zc = self.z[0] + (np.arange(nz) + 0.5) * (self.z[1] - self.z[0]) / nz
        R, Z = np.meshgrid(rc, zc, indexing="ij")
        w = np.full(R.size, (self.r[1] - self.r[0]) / nr)
        h = np.full(R.size, (self.z[1] - self.z[0]) / nz)
        return R.ravel(), Z.ravel(), w, h


class FEMap:
    """f(theta): the FE density averaged over each photo of ``plan`` for case_path at values."""

    def __init__(self, case_path: str | Path, plan: PhotoPlan, mesh_size: float | None = None,
                 fixed: dict | None = None):
        from solver.fe.case import load_case

        case = load_case(case_path)
        if mesh_size is not None:
            case = dataclasses.replace(case, mesh=dataclasses.replace(case.mesh, size=float(mesh_size)))
        self.case, self.plan, self.fixed = case, plan, dict(fixed or {})
        self.runs = 0

    def card(self, values: dict):
        """The case's material card at values (and the fixed ones; mu is not a card value)."""
        from solver.fe.case import with_design_values

        return with_design_values(self.case, {**self.fixed, **values}).material

    def refined(self, refinement: float = 2.0) -> "FEMap":
        """The same model on the mesh refined by ``refinement`` (size / refinement)."""
        out = FEMap.__new__(FEMap)
        out.case = dataclasses.replace(self.case, mesh=dataclasses.replace(
            self.case.mesh, size=self.case.mesh.size / refinement))
        out.plan, out.fixed, out.runs = self.plan, self.fixed, 0
        return out

    def run(self, values: dict):
        """The FE result Dataset at values (and the fixed ones), or None when the run does not converge."""
        from solver.fe.mesh import build_mesh
        from solver.fe.result import to_dataset
        from solver.fe.solve import solve

        from solver.fe.case import with_design_values

        case = with_design_values(self.case, {**self.fixed, **values})
        mesh = build_mesh(case)
        sol = solve(case, mesh)
        self.runs += 1
        if sol.status != "converged":
            return None
        return to_dataset(case, mesh, sol)

    def photo_map(self, ds):
        from capfit.compare import area_average

        return area_average(ds, *self.plan.footprints())

    def __call__(self, values: dict):
        """Simulated map (P,) or None when the FE run does not converge."""
        ds = self.run(values)
        return None if ds is None else self.photo_map(ds)


def noisy_map(truth, specimens: int, photo_sigma: float, specimen_sigma: float, bias: float,
              seed: int, porosity_error: float = 0.0, theoretical_density: float = 7.85) -> np.ndarray:
    """(specimens, P) measured densities (g/cm3): truth + bias + specimen offset + photo noise, with
    the pore fraction misjudged by the factor 1 + porosity_error (a biased threshold)."""
    rng = np.random.default_rng(seed)
    truth = np.asarray(truth, float)
    seen = truth - porosity_error * (theoretical_density - truth)
    spec = rng.normal(0.0, specimen_sigma, size=(specimens, 1))
    return seen[None, :] + bias + spec + rng.normal(0.0, photo_sigma, size=(specimens, truth.size))


def calibrate(model, measurement, parameters: dict, start: dict, precision=None, fine_model=None,
              refinement: float = 2.0, lab_tests=None, press_record=None, third_mesh: bool = True,
              **settings) -> dict:
    """Run the Gauss-Newton search to the end with ``model`` (values -> map or None) in process;
    with ``fine_model`` (the same on the mesh refined by ``refinement``), repeat it there from the
    estimate and include the discretisation allowance (:mod:`.discretisation`; ``third_mesh``: with
    a run at the coarse estimate on the mesh refined once more); ``lab_tests``:
    measured material tests (capfit.labtests), simulated with ``model.card(values)``;
    ``press_record``: measured press readings (capfit.press), from each run's force history."""
    from ..labtests import LabTestError, lab_measurement, simulate
    from ..press import press_measurement, simulate_press
    from .discretisation import COARSE_SEARCH, REFINED_SEARCH, mesh_check_summary, third_mesh_fields
    from .gauss_newton import GaussNewton

    lab = lab_measurement(lab_tests) if lab_tests else None
    press = press_measurement(press_record) if press_record else None

    def evaluate(m, p):
        ds = m.run(p)
        if ds is None:
            return None
        out = {"sim": m.photo_map(ds).tolist()}
        if press_record:
            out["press"] = simulate_press(ds, press_record).tolist()
        if lab is not None:
            try:
                out["lab"] = simulate(m.card(p), lab_tests).tolist()
            except LabTestError as exc:
                return {"status": "failed", "reason": str(exc)}
        return out

    def search(m, x0, sens=None, **extra):
        opt = GaussNewton.create(parameters, x0, measurement, lab=lab, press=press, sensitivities=sens,
                                 **{**settings, **extra})
        opt.lab_model = lab_values if lab_tests else None      # the profile checks' material tests
        while not opt.done:
            opt.tell([evaluate(m, p) for p in opt.ask()])
        return opt

    def lab_values(p):
        try:
            return simulate(model.card(p), lab_tests)
        except LabTestError:
            return None

    if lab_tests:
        from .prefit import lab_start

        start = lab_start(list(parameters), parameters, start, [t.value for t in lab_tests],
                          [t.sigma for t in lab_tests], lab_values)[0]
    opt = search(model, start, **(COARSE_SEARCH if fine_model is not None else {}))
    out, fine, extra_runs = None, None, 0
    if fine_model is not None and opt.best() is not None:
        fine = search(fine_model, opt.best()["point"], **REFINED_SEARCH)
        fields = None
        if third_mesh:
            finest = evaluate(fine_model.refined(refinement), opt.best()["point"])
            extra_runs = 1
            ok = finest is not None and finest.get("status") != "failed"
            fields = third_mesh_fields(opt, fine, finest) if ok else None
        out = mesh_check_summary(opt, fine, precision, refinement, lab_model=lab_values if lab_tests else None,
                                 third_mesh=fields)
    if out is None:
        out = opt.summary(precision=precision, lab_model=lab_values if lab_tests else None) or {}
    out["evaluations"] = opt.n_evaluations
    out["refined_evaluations"] = fine.n_evaluations if fine is not None else 0
    out["third_mesh_evaluations"] = extra_runs
    out["log"] = opt.state["log"] + (fine.state["log"] if fine is not None else [])
    return out
