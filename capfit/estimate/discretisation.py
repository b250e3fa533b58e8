"""The FE discretisation error of an estimate: a mesh check.

The calibration's FE model on mesh size h is not the continuum the measurement saw: its map
differs by a discretisation error, which a least-squares fit reads partly as a parameter
shift and which no residual reveals where it looks like one.  The check runs the search
twice: on a coarse mesh (the workflow: the case's mesh coarsened by ``search_coarsening``,
settings COARSE_SEARCH), then on the mesh ``refinement`` times finer (the case's own),
started at the coarse estimate (settings REFINED_SEARCH: the start and its central differences
in one batch of 2k + 1 runs, 2 for one parameter, then one Gauss-Newton step, more only when the FE does not confirm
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

The two searches' estimates can agree while both are far from the continuum's: on the default ring
(0.49 and 0.245 mm) at R 1.25, alpha 0.14, mu 0.09 their R differed by 0.01 to 0.06 while a truth
on 0.1225 mm lay 0.4 away, since the map there converges at an observed order of about 0.25, not
1 (RMS changes 0.0161 then 0.0135 g/cm3 per halving).  So the check also runs the case at the
coarse estimate on the mesh refined once more (``third mesh``, :func:`three_mesh_allowance`;
with the two searches' runs there, three meshes at one point): the FE observables' changes (in
noise units) give the observed order p, the refined model's error is extrapolated from the finest change,
e = (f_ff - f_f) r^p / (r^p - 1), and the estimate's shift that e would cause, -J^+ e, times the
safety factor (1.25 where p lies in ORDER_RANGE, Roache's 3 where it does not and is clipped to
it), is the allowance, where it is larger (in noise units) than the two searches' one.

A one-step correction with the coarse sensitivities is not enough: the map's sensitivity to R
is small against the bias it is projected off, so on coarse meshes it changes with the mesh
and the step overshoots (R 0.73 for an estimate of 0.96 on the refined mesh, ring at 0.7 mm).
"""
from __future__ import annotations

import math

import numpy as np

#: settings of the first, coarse search: it only has to bring the second one close (within about
#: half a standard error); it confirms its convergence with forward differences (a stop on secant
#: sensitivities alone left R 0.5 from the truth with alpha on its bound, coarse ring, R 0.9 / alpha 0.06)
COARSE_SEARCH = {"chi2_tol": 0.25, "central_at_estimate": False, "curvature_probe": False, "profile_checks": 0}
#: settings of the second search, on the refined mesh: central differences at its start (the coarse
#: estimate; the coarse mesh's sensitivities differ from the refined one's too much to step with);
#: one parameter: the forward difference, the step's run making the slope second order
REFINED_SEARCH = {"start_central": True}
#: observed order of the density map's mesh convergence (ring, 0.7 -> 0.0875 mm)
ORDER = 1.0
#: Roache's GCI safety factor for an order established on three or more grids
SAFETY = 1.25
#: ... and for one that is not (the third mesh's observed order outside ORDER_RANGE)
SAFETY_UNSETTLED = 3.0
#: observed orders taken as asymptotic (the third mesh); outside, the order is clipped to this range
ORDER_RANGE = (0.5, 2.0)


def mesh_allowance(x_coarse, x_fine, refinement: float = 2.0, order: float = ORDER,
                   safety: float = SAFETY) -> np.ndarray:
    """95 % allowance (k,) for the discretisation error of the refined estimate x_fine (k,), signed
    as the shift x_fine - x_coarse (its magnitude is the allowance; a combination c of the
    parameters gets |c . allowance|)."""
    if not refinement > 1:
        raise ValueError(f"mesh refinement must be > 1, got {refinement}")
    d = np.asarray(x_fine, float) - np.asarray(x_coarse, float)
    return safety * d / (refinement ** order - 1.0)


def third_mesh_fields(coarse, fine, finest_fields) -> dict | None:
    """The FE fields ({'sim', 'press'}) at the coarse search's estimate on the three meshes: the coarse
    search's own evaluation there, the refined search's (its start), and ``finest_fields`` (the run
    on the mesh refined once more); None where one is missing."""
    best = coarse.best()
    at_start = fine.evaluation_at(best["point"]) if best is not None else None
    if best is None or at_start is None or at_start["status"] != "ok" or finest_fields is None:
        return None
    return {"coarse": _fe_fields(best["values"]), "case": _fe_fields(at_start["values"]),
            "finest": _fe_fields(finest_fields)}


def _fe_fields(values: dict) -> dict:
    """The FE blocks of an evaluation's values (the material tests do not depend on the mesh)."""
    return {k: values[k] for k in ("sim", "press") if k in values}


def three_mesh_allowance(fine, fields: dict, refinement: float = 2.0) -> tuple[np.ndarray, dict]:
    """95 % allowance (k,), signed, for the discretisation error of the refined estimate of ``fine``
    (a GaussNewton search), from the FE fields at one point on three meshes (``fields``: coarse,
    case, finest, as :func:`third_mesh_fields` gives them), and what it was computed from.  The
    changes are taken in the noise units of the refined estimate's residual; the point is the coarse
    search's estimate, the refined search's start (within about half a standard error of its end),
    so that the finest run can start while the refined search runs."""
    J = fine.centre_linearisation()[2]
    r_coarse, r_case, r_finest = (fine.centre_residual(fields[m]) for m in ("coarse", "case", "finest"))
    coarse_change, finest_change = r_case - r_coarse, r_finest - r_case
    n1, n2 = float(np.linalg.norm(coarse_change)), float(np.linalg.norm(finest_change))
    p = math.log(n1 / n2) / math.log(refinement) if n1 > 0 and n2 > 0 else float("nan")
    settled = ORDER_RANGE[0] <= p <= ORDER_RANGE[1]
    p_used = float(np.clip(p, *ORDER_RANGE)) if math.isfinite(p) else ORDER_RANGE[0]
    error = finest_change * refinement ** p_used / (refinement ** p_used - 1.0)
    shift = -np.linalg.lstsq(J, error, rcond=None)[0]
    safety = SAFETY if settled else SAFETY_UNSETTLED
    info = {"coarse_change": n1, "finest_change": n2, "observed_order": p, "order_used": p_used,
            "safety_factor": safety, "shift": dict(zip(fine.names, shift.tolist()))}
    return safety * shift, info


def mesh_check_summary(coarse, fine, precision=None, refinement: float = 2.0, lab_model=None,
                       third_mesh=None) -> dict | None:
    """Inference at the refined estimate of ``fine`` (a GaussNewton run on the refined mesh from
    the estimate of ``coarse``), its intervals widened by the discretisation allowance;
    lab_model: as for :meth:`.GaussNewton.summary`; third_mesh: the fields of
    :func:`three_mesh_allowance`, or None (the two searches' allowance alone)."""
    xc, xf = coarse.optimum(), fine.optimum()
    if xc is None or xf is None:
        return None
    allowance = mesh_allowance(xc, xf, refinement)
    disc = {"refinement": float(refinement), "order": ORDER, "safety_factor": SAFETY,
            "coarse_estimate": dict(zip(coarse.names, xc.tolist())),
            "shift": dict(zip(coarse.names, (xf - xc).tolist())),
            "coarse_evaluations": coarse.n_evaluations, "refined_evaluations": fine.n_evaluations,
            "used": "two searches"}
    if third_mesh is not None:
        three, info = three_mesh_allowance(fine, third_mesh, refinement=refinement)
        J = fine.centre_linearisation()[2]
        info["two_searches_half_width_95"] = dict(zip(coarse.names, np.abs(allowance).tolist()))
        disc["third_mesh"] = info
        # the larger in noise units: what the data would see of either error
        if np.linalg.norm(J @ three) > np.linalg.norm(J @ allowance):
            allowance, disc["used"] = three, "third mesh"
            # the top level says what the reported allowance rests on; the two searches' own beside it
            info["two_searches_order"], info["two_searches_safety_factor"] = ORDER, SAFETY
            disc["order"], disc["safety_factor"] = info["order_used"], info["safety_factor"]
    out = fine.summary(precision=precision, systematic=allowance, lab_model=lab_model)
    disc["half_width_95"] = dict(zip(coarse.names, np.abs(allowance).tolist()))
    out["discretisation"] = disc
    return out
