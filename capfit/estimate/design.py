"""Measurement design: the 95 % intervals other data sets would give, predicted at the estimate.

From a finished Gauss-Newton search, the stacked sensitivities at its estimate (each block in
units of its noise, :mod:`.gauss_newton`) give the Fisher information of every block.  A
candidate data set changes the blocks -- drop one, repeat one (more specimens: the map's
information times the factor), sharpen one (sigma / 2: information times 4), or add lab tests
whose sensitivities the material-point driver computes at the estimate by central
differences -- and its predicted half-widths are t sqrt(diag(I^-1)), combined with the
calibration's discretisation allowance in quadrature (the allowance does not shrink with more
data).  Linear prediction at the current estimate: a guide for what to measure next, not an
interval.
"""
from __future__ import annotations

import numpy as np
from scipy import stats

#: the grid of candidate lab tests: isostatic pre-compaction (MPa) x unloading pressure (MPa)
CANDIDATE_PRELOADS = (200.0, 300.0, 400.0)
CANDIDATE_PRESSURES = (20.0, 30.0, 40.0, 50.0, 60.0, 80.0, 100.0)
CANDIDATE_KINDS = (("constant_p_shear", 0.01), ("triaxial", 0.02))


def _blocks(opt):
    """{name: J block (rows, k)} at the estimate, in units of the noise, with the map first."""
    r, J = opt.centre_linearisation()[1:]
    blocks, start = {}, 0
    sizes = [("map", opt.observable.n)] + [(n, b.n) for n, b in opt.known_observables().items()]
    for name, size in sizes:
        blocks[name] = J[start:start + size]
        start += size
    return blocks


def _half_widths(info, tq, allowance):
    lam = np.linalg.eigvalsh(info)
    if lam.min() <= 1e-12 * max(lam.max(), 1e-300):
        return np.full(info.shape[0], np.inf)
    stat = tq * np.sqrt(np.diag(np.linalg.inv(info)))
    return np.sqrt(stat ** 2 + allowance ** 2)


def lab_test_sensitivities(card_at, x, names, bounds, tests, rel_step: float = 0.01) -> np.ndarray:
    """(n_tests, k) d q / d x / sigma at x by central differences of the material-point driver;
    card_at(values) -> MaterialCard."""
    from ..labtests import simulate

    out = np.zeros((len(tests), len(names)))
    sigma = np.array([t.sigma for t in tests])
    for j, n in enumerate(names):
        h = rel_step * (bounds[j][1] - bounds[j][0])
        up, dn = dict(zip(names, x)), dict(zip(names, x))
        up[n], dn[n] = min(x[j] + h, bounds[j][1]), max(x[j] - h, bounds[j][0])
        out[:, j] = (simulate(card_at(up), tests) - simulate(card_at(dn), tests)) / (up[n] - dn[n]) / sigma
    return out


def design_table(opt, card_at, precision=None, allowance=None, lab_sigma: float = 3.0, level: float = 0.95) -> dict:
    """Predicted 95 % half-widths of every parameter for the configured data and candidates.

    opt: a finished GaussNewton; card_at(values) -> MaterialCard (for candidate lab tests);
    allowance {name: discretisation half-width}.  Returns {'names', 'rows': [{'data', 'half_width',
    'meets'}], 'smallest': the first row meeting every precision (fewest additions), or None}.
    """
    from ..labtests import LabTest

    names = opt.names
    x = opt.centre_linearisation()[0]
    lo, hi = (np.array(b) for b in zip(*[(p["lower"], p["upper"]) for p in opt.state["parameters"]]))
    bounds = list(zip(lo, hi))
    tq = float(stats.t.ppf(0.5 + level / 2, opt._dof()))
    allow = np.array([float((allowance or {}).get(n, 0.0)) for n in names])
    precision = dict(precision or {})
    blocks = _blocks(opt)

    def info(**weights):
        return sum(weights.get(n, 1.0) * B.T @ B for n, B in blocks.items())

    candidates = [("configured data", info(), 0)]
    for name in blocks:
        if name != "map" and len(blocks) > 1:
            candidates.append((f"without the {name} block", info(**{name: 0.0}), -1))
    candidates.append(("twice the specimens of the map", info(map=2.0), 1))
    for name in blocks:
        if name != "map":
            candidates.append((f"{name} sigma halved", info(**{name: 4.0}), 1))
    plan = [LabTest(kind, pre, p, strain, "q_MPa", np.nan, lab_sigma, 0)
            for kind, strain in CANDIDATE_KINDS for pre in CANDIDATE_PRELOADS for p in CANDIDATE_PRESSURES if p < pre]
    S = lab_test_sensitivities(card_at, x, names, bounds, plan)
    base = info()
    for i, t in enumerate(plan):
        candidates.append((f"+ {t.kind} {t.preload:g}/{t.pressure:g} MPa at {t.strain:g}, sigma {lab_sigma:g}",
                           base + np.outer(S[i], S[i]), 1))
    # the best pair of candidate tests (an exhaustive search over pairs is cheap: information adds)
    best = None
    for i in range(len(plan)):
        for j in range(i + 1, len(plan)):
            h = _half_widths(base + np.outer(S[i], S[i]) + np.outer(S[j], S[j]), tq, allow)
            score = max(h[m] / precision.get(n, h[m] if h[m] > 0 else 1.0) for m, n in enumerate(names))
            if best is None or score < best[0]:
                best = (score, i, j)
    if best is not None:
        i, j = best[1:]
        candidates.append((f"+ best pair: {plan[i].kind} {plan[i].preload:g}/{plan[i].pressure:g} and "
                           f"{plan[j].kind} {plan[j].preload:g}/{plan[j].pressure:g} MPa",
                           base + np.outer(S[i], S[i]) + np.outer(S[j], S[j]), 2))
    candidates.append((f"+ all {len(plan)} candidate tests", base + S.T @ S, len(plan)))
    rows = []
    for label, I, added in candidates:
        half = _half_widths(I, tq, allow)
        meets = all(half[j] <= precision[n] for j, n in enumerate(names) if n in precision)
        rows.append({"data": label, "half_width": dict(zip(names, half.tolist())), "meets": bool(meets),
                     "added": added})
    ok = [r for r in rows if r["meets"]]
    smallest = min(ok, key=lambda r: r["added"]) if ok else None
    return {"names": names, "estimate": dict(zip(names, x.tolist())), "precision": precision,
            "discretisation_95": dict(zip(names, allow.tolist())), "rows": rows,
            "smallest": smallest["data"] if smallest else None,
            "sensitivity_of_candidates": {f"{t.kind} {t.preload:g}/{t.pressure:g} MPa":
                                          dict(zip(names, (S[i] * lab_sigma).tolist())) for i, t in enumerate(plan)}}
