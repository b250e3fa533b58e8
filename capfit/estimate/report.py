"""The calibration.yaml entries of a Gauss-Newton estimate."""
from __future__ import annotations

from .gauss_newton import GaussNewton


def calibration_entries(opt: GaussNewton, precision=None) -> dict:
    """{'parameters': {name: {...}}, 'correlation', 'determined', 'offset', 'fit', 'warnings'}.

    Every reported interval contains its value (asserted); a parameter not identifiable keeps
    its estimate and interval, with the reason and the combinations the data do determine.
    """
    summ = opt.summary(precision=precision)
    lo = {q["name"]: q["lower"] for q in opt.state["parameters"]}
    hi = {q["name"]: q["upper"] for q in opt.state["parameters"]}
    warnings = []
    if summ is None:
        params = {n: {"value": None, "interval_95": None, "identifiable": None, "bounds": [lo[n], hi[n]],
                      "reason": f"no estimate: {opt.stopping_reason}"} for n in opt.names}
        return {"parameters": params, "correlation": None, "determined": [], "offset": None, "fit": None,
                "warnings": [f"no estimate: {opt.stopping_reason}"]}
    if not str(opt.stopping_reason).startswith("CONVERGED"):
        warnings.append(f"the search did not converge ({opt.stopping_reason}); the estimate is the last "
                        "accepted point and its interval is computed there")
    if "warning" in summ:
        warnings.append(summ["warning"])
    determined = [c["text"] for c in summ.get("determined", [])]
    params = {}
    for n in opt.names:
        x = summ["estimate"][n] if "estimate" in summ else None
        iv = summ.get("interval", {}).get(n)
        if iv is not None and not (iv[0] <= x <= iv[1]):
            raise AssertionError(f"{n}: interval {iv} does not contain the estimate {x}")
        entry = {"value": x, "interval_95": iv, "identifiable": bool(summ["identifiable"][n]),
                 "se": summ.get("se", {}).get(n), "bounds": [lo[n], hi[n]]}
        if not entry["identifiable"]:
            entry["reason"] = summ.get("reason", {}).get(n)
            entry["advice"] = ((determined[0] + "; " if determined else "")
                               + f"fix {n} (calibration.fixed: {{{n}: VALUE}}) or add data that determine it "
                               "(snakemake design)")
        params[n] = entry
    fit = {k: summ.get(k) for k in ("n", "dof", "chi2")}
    fit["residual_sd"] = summ["residual_variance"] ** 0.5 if "residual_variance" in summ else None
    pe = summ.get("pure_error_variance")
    fit["specimen_sd"] = pe ** 0.5 if pe is not None else None
    fit["specimen_sd_dof"] = summ.get("pure_error_dof")
    return {"parameters": params, "correlation": summ.get("correlation"), "determined": determined,
            "offset": summ.get("offset"), "fit": fit, "warnings": warnings}
