"""The calibration.yaml entries of a Gauss-Newton estimate."""
from __future__ import annotations

from .discretisation import mesh_check_summary
from .gauss_newton import GaussNewton


#: a known-noise block whose chi2 at the estimate is this improbable for its stated sigma is not fitted
MISFIT_PROBABILITY = 1e-3
BLOCK_WORDS = {"lab": ("material tests", "tests", "calibration.lab_tests"),
               "press": ("press record's readings", "readings", "calibration.press_record")}


def misfit_warnings(entries: dict) -> list[str]:
    """A warning for each known-noise block (lab tests, press record) that the estimate does not fit:
    chi2 above its chi2(n) quantile at 1 - MISFIT_PROBABILITY.  Wrong units, a sigma far too small or
    an FE case that is not the part pressed give such a misfit, and the intervals then mean nothing."""
    from scipy.stats import chi2 as chi2_dist

    out = []
    for name, (what, rows, key) in BLOCK_WORDS.items():
        e = entries.get(name)
        if not e or not e["n"]:
            continue
        limit = float(chi2_dist.isf(MISFIT_PROBABILITY, e["n"]))
        if not e["chi2"] > limit:
            continue
        worst = max(e["rows"], key=lambda r: abs(r["residual_sigma"]))
        out.append(f"the {what} ({key}) are not fitted at the estimate: chi2 {e['chi2']:.4g} over {e['n']} {rows} "
                   f"(above {limit:.3g}, which readings with the stated sigma pass with probability "
                   f"{1 - MISFIT_PROBABILITY:.3g}); the worst, {worst['what']}, is off by "
                   f"{worst['residual_sigma']:+.3g} sigma.  Check the units, the sigma and that the FE case is "
                   "the part measured: the intervals assume the model fits")
    return out


def map_misfit_warnings(fit: dict) -> list[str]:
    """A warning when the map scatters about the fit more than its specimens repeat, beyond what
    chance gives (F test of the residual variance against the specimens' pure error at probability
    MISFIT_PROBABILITY): a mesh too coarse for the photos, a case that is not the part, a wrong
    registration; the intervals, computed from that scatter, then describe a model that does not fit."""
    from scipy.stats import f as f_dist

    res, pe, dof, pe_dof = (fit.get(k) for k in ("residual_sd", "specimen_sd", "dof", "specimen_sd_dof"))
    if not (res and pe and dof and pe_dof):
        return []
    ratio = (res / pe) ** 2
    limit = float(f_dist.isf(MISFIT_PROBABILITY, dof, pe_dof))
    if not ratio > limit:
        return []
    return [f"the map is not fitted at the estimate: it scatters about the fit {res / pe:.3g} times as much as the "
            f"specimens repeat ({res:.3g} against {pe:.3g} g/cm3; a variance ratio of {ratio:.3g}, above {limit:.3g}, "
            f"which chance exceeds with probability {MISFIT_PROBABILITY:g}).  Check that the FE mesh resolves the "
            "photos, that the case is the part measured and the photos' registration: the intervals assume the "
            "model reproduces the map"]


def _known_entries(opt, summ, name):
    """A known-noise block's fit at the estimate (lab tests, press record): per row its label,
    value, sigma and residual (in sigma)."""
    block = opt.state["measurement"].get(name)
    if block is None or name not in summ:
        return None
    rows = [{"what": lb, "value": v, "sigma": sg, "residual_sigma": r}
            for lb, v, sg, r in zip(block["label"], block["value"], block["sigma"], summ[name]["residual"])]
    return {"chi2": summ[name]["chi2"], "n": summ[name]["n"], "rows": rows}


#: the data that determine a parameter the map does not (docs/identifiability.md, docs/estimation.md)
WHAT_DETERMINES = {
    "R": "a Brazilian disc or constant-p shear test of a compact whose peak lies on the transition arc "
         "(calibration.lab_tests; a virtual lab's demo.lab_test_plan) separates R from alpha",
    "alpha": "a Brazilian disc or constant-p shear test of a compact whose peak lies on the transition arc "
             "(calibration.lab_tests; a virtual lab's demo.lab_test_plan) separates alpha from R",
    "mu": "the press record of the punch forces (calibration.press_record) determines the wall friction",
    "mu_scale": "the press record of the punch forces (calibration.press_record) determines the wall friction",
    "hardening_scale": "the press record (calibration.press_record) or a closed-die test (calibration.lab_tests) "
                       "determines the hardening",
    "d": "strength tests on the shear line (Brazilian discs above the transition range) determine d and beta",
    "beta": "strength tests on the shear line (Brazilian discs above the transition range) determine d and beta",
}


def _advice(name, summ) -> str:
    """What would narrow the interval: the larger of its two shares decides."""
    stat = (summ.get("statistical_half_width") or {}).get(name)
    prof = (summ.get("profile_interval") or {}).get(name)
    if prof is not None and stat is not None:
        # the data's share is the profile's where it is wider than the linearisation's (a valley that the
        # map leaves open: an audit's R [0.07, 1.5] was advised a finer mesh for its +-0.03 allowance)
        stat = max(stat, 0.5 * (prof[1] - prof[0]))
    disc = (summ.get("discretisation") or {}).get("half_width_95", {}).get(name)
    if disc is not None and stat is not None and disc > stat:
        return (f"the FE discretisation dominates (allowance ±{disc:.3g} against ±{stat:.3g} from the data): "
                "a finer mesh in the FE case (mesh.size) shrinks it")
    what = WHAT_DETERMINES.get(name, "more or other data")
    return (f"fix {name} (calibration.fixed: {{{name}: VALUE}}) or add data that determine it: {what}; "
            "more photos or specimens narrow the map's share; `snakemake --cores 2 design` predicts the "
            "interval each candidate measurement would give (docs/identifiability.md)")


#: a measured block with less than this share of the information along every determined combination
#: carries almost none at the estimate
UNINFORMATIVE_SHARE = 0.02


def uninformative_warnings(shares) -> list[str]:
    """A warning for each block with stated noise (lab tests, press record) whose share of the
    information is below UNINFORMATIVE_SHARE along every combination the data determine: it was
    measured, and it tells the calibration almost nothing there."""
    out = []
    for name, (what, _, key) in BLOCK_WORDS.items():
        got = [s["information_share"].get(name) for s in shares]
        if not got or any(v is None for v in got) or max(got) >= UNINFORMATIVE_SHARE:
            continue
        why = ("a material test whose path ends on the shear line or the cap at every point of the interval "
               "does not separate the parameters" if name == "lab" else
               "the punch forces hardly move with the calibrated parameters (the wall friction moves them most)")
        out.append(f"the {what} ({key}) carry almost no information at the estimate: at most {100 * max(got):.2g} % "
                   f"along any combination the data determine; {why}.  `snakemake --cores 2 design` predicts what "
                   "each candidate measurement would add (docs/identifiability.md)")
    return out


def interval_end_checks(names, profile) -> dict:
    """{name: {'lower': how, 'upper': how}}: what each end of the profile interval rests on (the FE
    runs at the ends, :mod:`.profile_check`); {} without a profile."""
    if not profile or profile.get("ends") is None:
        return {}
    runs = {(c["param"], c["side"]): c for c in profile.get("checks", [])}
    words = {"confirmed": "confirmed by", "bracketed": "bracketed by", "bracketed wide": "bracketed (outer end) by",
             "extrapolated": "extrapolated beyond", "at the bound": "at the bound, inside at",
             "failed": "failed: its FE runs failed"}
    out = {}
    for i, n in enumerate(names):
        out[n] = {}
        for j, side in enumerate(("lower", "upper")):
            c = runs.get((i, -1 if j == 0 else 1))
            if c is not None:
                how = words[c["status"]] + ("" if c["status"] == "failed" else
                                            f" {c['runs']} FE run{'s' if c['runs'] != 1 else ''}")
            elif profile["ends"][i][j] is None:
                how = "at the bound"
            elif profile["checked"][i][j]:
                how = "near the estimate (the difference runs)"
            else:
                how = "not checked"
            out[n][side] = how
    return out


def reported_search(opt: GaussNewton, fine: GaussNewton | None = None) -> GaussNewton:
    """The search whose estimate is reported: the mesh check's refined search where it and the search
    both have an estimate, else the search.  The workflow starts the verification run from it
    without waiting for the intervals."""
    if fine is not None and opt.optimum() is not None and fine.optimum() is not None:
        return fine
    return opt


def calibration_entries(opt: GaussNewton, precision=None, fine: GaussNewton | None = None,
                        refinement: float = 2.0, lab_model=None, third_mesh=None) -> dict:
    """{'parameters': {name: {...}}, 'correlation', 'determined', 'offset', 'fit', 'discretisation',
    'warnings'}.  ``fine``: the mesh check's search on the refined mesh (:mod:`.discretisation`),
    whose estimate is then the one reported; lab_model: the material tests' simulator
    ({name: value} -> (n,) or None), which the profile-likelihood intervals evaluate exactly;
    third_mesh: the FE fields at the coarse estimate on three meshes (or None).

    Every reported interval contains its value (asserted); a parameter not identifiable keeps
    its estimate and interval, with the reason and the combinations the data do determine.
    """
    summ, warnings = None, []
    if fine is not None:
        if reported_search(opt, fine) is fine:
            summ = mesh_check_summary(opt, fine, precision, refinement, lab_model=lab_model,
                                      third_mesh=third_mesh)
            if not str(fine.stopping_reason).startswith("CONVERGED"):
                warnings.append(f"the mesh check's search did not converge ({fine.stopping_reason})")
            opt = fine
        else:
            warnings.append(f"mesh check without result ({fine.stopping_reason}): the intervals leave "
                            "out the discretisation error")
    if summ is None:
        summ = opt.summary(precision=precision, lab_model=lab_model)
    lo = {q["name"]: q["lower"] for q in opt.state["parameters"]}
    hi = {q["name"]: q["upper"] for q in opt.state["parameters"]}
    if summ is None:
        params = {n: {"value": None, "interval_95": None, "identifiable": None, "bounds": [lo[n], hi[n]],
                      "reason": f"no estimate: {opt.stopping_reason}"} for n in opt.names}
        return {"parameters": params, "correlation": None, "determined": [], "information": [], "offset": None, "fit": None,
                "discretisation": None, "lab_tests": None, "press_record": None, "estimator": opt,
                "warnings": warnings + [f"no estimate: {opt.stopping_reason}"]}
    if not str(opt.stopping_reason).startswith("CONVERGED"):
        warnings.append(f"the search did not converge ({opt.stopping_reason}); the estimate is the last "
                        "accepted point and its interval is computed there")
    if "warning" in summ:
        warnings.append(summ["warning"])
    lower = (summ.get("profile") or {}).get("lower")
    if lower is not None:
        warnings.append(f"a profile found a lower chi2 ({lower['chi2']:.4g} against {summ['profile']['reference_chi2']:.4g}) "
                        f"at {dict(zip(opt.names, lower['point']))}: the search may have ended in a local minimum; "
                        "start it there (calibration.parameters.<name>.start) to check")
    determined = [c["text"] for c in summ.get("determined", [])]
    shares = [{"combination": c["text"], "information_share": c["information_share"]}
              for c in summ.get("determined", []) if "information_share" in c]
    warnings += uninformative_warnings(shares)
    ends = interval_end_checks(opt.names, summ.get("profile"))
    for n, sides in ends.items():
        for side, how in sides.items():
            if how.startswith(("extrapolated", "not checked", "failed")):
                warnings.append(f"the {side} end of {n}'s 95 % profile interval rests on no FE run at its place "
                                f"({how}): more rounds of calibration.profile_checks (or max_evaluations) run it")
    params = {}
    for n in opt.names:
        x = summ["estimate"][n] if "estimate" in summ else None
        iv = summ.get("interval", {}).get(n)
        if iv is not None and not (iv[0] <= x <= iv[1]):
            raise AssertionError(f"{n}: interval {iv} does not contain the estimate {x}")
        entry = {"value": x, "interval_95": iv, "identifiable": bool(summ["identifiable"][n]),
                 "se": summ.get("se", {}).get(n), "bounds": [lo[n], hi[n]]}
        if "linearised_interval" in summ:
            # the Wald interval beside the profile's: what snakemake design predicts
            entry["linearised_interval_95"] = summ["linearised_interval"][n]
        if "discretisation" in summ:
            entry["discretisation_95"] = summ["discretisation"]["half_width_95"][n]
        if n in ends:
            # the statistical profile interval whose ends these are (interval_95 adds the allowance)
            entry["profile_interval_95"] = summ["profile_interval"][n]
            entry["interval_ends"] = ends[n]
        if not entry["identifiable"]:
            entry["reason"] = summ.get("reason", {}).get(n)
            entry["advice"] = (determined[0] + "; " if determined else "") + _advice(n, summ)
        params[n] = entry
    # the map's weighted sum of squares, (g/cm3)^2 x the photo weights: not a chi2 in noise units (the
    # map's noise is estimated from it, so in those units it is its dof by construction)
    fit = {"n": summ.get("n"), "dof": summ.get("dof"), "map_weighted_ss": summ.get("chi2")}
    fit["residual_sd"] = summ["residual_variance"] ** 0.5 if "residual_variance" in summ else None
    pe = summ.get("pure_error_variance")
    fit["specimen_sd"] = pe ** 0.5 if pe is not None else None
    fit["specimen_sd_dof"] = summ.get("pure_error_dof")
    known = {"lab": _known_entries(opt, summ, "lab"), "press": _known_entries(opt, summ, "press")}
    warnings += misfit_warnings(known) + map_misfit_warnings(fit)
    return {"parameters": params, "correlation": summ.get("correlation"), "determined": determined,
            "information": shares,
            "offset": summ.get("offset"), "fit": fit, "discretisation": summ.get("discretisation"),
            "lab_tests": known["lab"], "press_record": known["press"],
            "warnings": warnings, "estimator": opt}
