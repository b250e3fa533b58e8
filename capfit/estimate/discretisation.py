"""The FE discretisation error of an estimate: a mesh check.

The calibration's FE model on mesh size h is not the continuum the measurement saw: its map
differs by a discretisation error, which a least-squares fit reads partly as a parameter
shift and which no residual reveals where it looks like one.  The check runs the search
twice: on a coarse mesh (the workflow: the case's mesh coarsened by ``search_coarsening``,
settings COARSE_SEARCH), then on the mesh ``refinement`` times finer (the case's own),
started at the coarse estimate (settings REFINED_SEARCH: the start and its central differences
in one batch of 2k + 1 runs, then one Gauss-Newton step, more only when the FE does not confirm
it), and reports the refined estimate.  Its own
discretisation error is bounded as in Roache's grid convergence index (GCI):

    allowance_95 = safety |x_f - x_h| / (refinement^p - 1),

x_h and x_f being the linearised optima of the two searches (each search stops within about
0.1 standard errors of its optimum, so that a search that stops at once does not pass for
a mesh-independent estimate).

with the density map's observed order p = 1 (the ring's map differences 0.7 -> 0.35 -> 0.175 ->
0.0875 mm fall by 0.98 and 1.08 powers of 2, docs/estimation.md) and the GCI's safety factor
1.25 for an order established on three or more grids.  The allowance joins the statistical
half-width in quadrature (:func:`.inference.summarise`).

A one-step correction with the coarse sensitivities is not enough: the map's sensitivity to R
is small against the bias it is projected off, so on coarse meshes it changes with the mesh
and the step overshoots (R 0.73 for an estimate of 0.96 on the refined mesh, ring at 0.7 mm).
"""
from __future__ import annotations

import numpy as np

#: settings of the first, coarse search: it only has to bring the second one close (within about
#: half a standard error); it confirms its convergence with forward differences (a stop on secant
#: sensitivities alone left R 0.5 from the truth with alpha on its bound, coarse ring, R 0.9 / alpha 0.06)
COARSE_SEARCH = {"chi2_tol": 0.25, "central_at_estimate": False, "curvature_probe": False}
#: settings of the second search, on the refined mesh: central differences at its start (the coarse
#: estimate; the coarse mesh's sensitivities differ from the refined one's too much to step with)
REFINED_SEARCH = {"start_central": True}
#: observed order of the density map's mesh convergence (ring, 0.7 -> 0.0875 mm)
ORDER = 1.0
#: Roache's GCI safety factor for an order established on three or more grids
SAFETY = 1.25


def mesh_allowance(x_coarse, x_fine, refinement: float = 2.0, order: float = ORDER,
                   safety: float = SAFETY) -> np.ndarray:
    """95 % allowance (k,) for the discretisation error of the refined estimate x_fine (k,), signed
    as the shift x_fine - x_coarse (its magnitude is the allowance; a combination c of the
    parameters gets |c . allowance|)."""
    if not refinement > 1:
        raise ValueError(f"mesh refinement must be > 1, got {refinement}")
    d = np.asarray(x_fine, float) - np.asarray(x_coarse, float)
    return safety * d / (refinement ** order - 1.0)


def mesh_check_summary(coarse, fine, precision=None, refinement: float = 2.0, lab_model=None) -> dict | None:
    """Inference at the refined estimate of ``fine`` (a GaussNewton run on the refined mesh from
    the estimate of ``coarse``), its intervals widened by the discretisation allowance;
    lab_model: as for :meth:`.GaussNewton.summary`."""
    xc, xf = coarse.optimum(), fine.optimum()
    if xc is None or xf is None:
        return None
    allowance = mesh_allowance(xc, xf, refinement)
    out = fine.summary(precision=precision, systematic=allowance, lab_model=lab_model)
    out["discretisation"] = {
        "refinement": float(refinement), "order": ORDER, "safety_factor": SAFETY,
        "coarse_estimate": dict(zip(coarse.names, xc.tolist())),
        "shift": dict(zip(coarse.names, (xf - xc).tolist())),
        "half_width_95": dict(zip(coarse.names, np.abs(allowance).tolist())),
        "coarse_evaluations": coarse.n_evaluations, "refined_evaluations": fine.n_evaluations}
    return out
