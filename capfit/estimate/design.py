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

Every candidate lab test, whatever its kind, is a group of :class:`capfit.labtests.LabTest`
rows; its information is S^T S with S (rows, k) the rows' sensitivities in units of their sigma,
added to the configured data's (the same code for every kind).  The built-in candidates:

- constant-p shear (strain 0.01) and triaxial (strain 0.02) tests on a grid of pre-compactions
  (:data:`CANDIDATE_PRELOADS`) and unloading pressures (:data:`CANDIDATE_PRESSURES`), sigma
  ``lab_sigma`` (SHEAR_SIGMA, 3 MPa);
- a closed (instrumented, lubricated) die to each axial stress of :data:`CANDIDATE_DIE_PRESSURES`,
  measuring its three quantities (die-wall stress, density under load, residual die-wall stress);
- (those grids and that sigma were chosen for the bundled ring, whose compaction pressure -- the
  card's pb at the part's mean density -- is 481 MPa; another part's are them times its own
  compaction pressure over 481, rounded to numbers a lab would set: a tablet pressed at 150 MPa
  gets pre-compactions of 60-120 MPa, not 200-400)
- uniaxial and Brazilian strength tests at preloads chosen from the card at the estimate
  (:func:`transition_preloads`): inside the range whose peak lies on the transition arc
  (:data:`TRANSITION_FRACTIONS` of it, on a log scale) and one above it, on the shear line.

The rows: the configured data; each block dropped, the map's specimens doubled, each block's sigma
halved; each candidate added; the best pair of candidates (exhaustive); when no pair meets
``precision``, the greedy forward selection of candidates until it is met (a row only if it is);
all candidates; and, when a lab block is configured, the best candidate of each kind in place of
the configured lab tests (what each kind determines with the other blocks alone).  Each row gives
the half-widths, the predicted correlations of the estimates and whether it meets ``precision``;
``smallest`` is the meeting row with the fewest added tests.

Sigma of the closed-die and strength candidates (:func:`candidate_sigma`): the configured
lab-test rows' median sigma / value for the same kind and quantity when the configured data have
such rows, else :data:`REL_SIGMA` (2 %) of the value simulated at the estimate -- an assumed
typical lab scatter, stated in the output.  A candidate the card cannot follow (a uniaxial test
when tan(beta) >= 3, a compact too weak, a die whose radial stress turns tensile, ...) is listed
under ``not_possible`` with the reason (:class:`capfit.labtests.LabTestError`'s message), never
an error.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
from scipy import stats

#: the grid of candidate lab tests: isostatic pre-compaction (MPa) x unloading pressure (MPa), and
#: the shear tests' sigma (MPa), for a part whose compaction pressure (the card's pb_at_density)
#: is REFERENCE_PRESSURE; another part's grid is this one scaled by its own (:func:`scaled`)
CANDIDATE_PRELOADS = (200.0, 300.0, 400.0)
CANDIDATE_PRESSURES = (20.0, 30.0, 40.0, 50.0, 60.0, 80.0, 100.0)
CANDIDATE_KINDS = (("constant_p_shear", 0.01), ("triaxial", 0.02))
#: closed-die candidates: the axial stresses (MPa); each candidate measures all three quantities
CANDIDATE_DIE_PRESSURES = (100.0, 300.0, 600.0)
SHEAR_SIGMA = 3.0
#: MPa: the bundled ring's compaction pressure (pb at its mean density 6.4 g/cm3: 481 MPa), for
#: which the grids above were chosen
REFERENCE_PRESSURE = 481.0
#: the values a scaled grid is rounded to (times powers of ten): round numbers a lab would set
NICE = (1.0, 1.2, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0)
#: strength candidates: the kinds, and the positions of their preloads in the card's transition
#: range [lo, hi] (lo (hi / lo)^f); one more candidate at SHEAR_LINE_FACTOR x hi, on the shear line
CANDIDATE_STRENGTH_KINDS = ("brazilian", "uniaxial")
TRANSITION_FRACTIONS = (0.25, 0.5, 0.75, 0.9)
SHEAR_LINE_FACTOR = 1.5
#: the assumed sigma of a closed-die or strength candidate: this fraction of its value at the
#: estimate (a typical lab scatter), unless the configured data have rows of its kind and quantity
REL_SIGMA = 0.02
#: the scan of preloads for the transition range: points of the log grid, relative resolution
SCAN_POINTS = 24
SCAN_RTOL = 2e-3


@dataclass
class Candidate:
    """A candidate addition: one lab test (one path), measured by one or more rows."""
    label: str
    tests: list          # LabTest rows; sigma filled in by candidate_sigma when NaN
    group: str           # its kind (constant_p_shear, ..., uniaxial): the figure's colour, best of each kind
    note: str = ""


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


def _correlations(info, names) -> dict:
    """{'A,B': predicted correlation of the estimates of A and B} from the information (NaN when singular)."""
    k = len(names)
    lam = np.linalg.eigvalsh(info)
    if lam.min() <= 1e-12 * max(lam.max(), 1e-300):
        C = None
    else:
        C = np.linalg.inv(info)
    out = {}
    for i in range(k):
        for j in range(i + 1, k):
            out[f"{names[i]},{names[j]}"] = (float(C[i, j] / math.sqrt(C[i, i] * C[j, j])) if C is not None
                                             else math.nan)
    return out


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


# ---- the strength tests' transition range ------------------------------------------------------
def _compact(card, preload):
    """The compact of a strength test: isostatic pre-compaction to preload and unloading to zero
    (the first two segments of capfit.labtests' strength path)."""
    from ..labtests import STRENGTH_PRE_STEPS
    from solver.driver import run_path

    P = float(preload)
    pre = [{"steps": STRENGTH_PRE_STEPS[0], "stress": {"xx": -P, "yy": -P, "zz": -P}},
           {"steps": STRENGTH_PRE_STEPS[1], "stress": {"xx": 0.0, "yy": 0.0, "zz": 0.0}}]
    return run_path(card, pre).iloc[-1]


def peak_class(card, kind: str, preload: float) -> str:
    """Where a strength test of a compact pre-compacted to ``preload`` peaks, from the model's
    closed forms at the compact's state (:mod:`capfit.labtests`): 'never' (the ray never meets the
    shear line at the compact's density), 'weak' (pa below the cap corner's, corner_pa: the path
    yields on the compact's cap; refused), 'transition' (the shear-line failure point lies right of
    the transition arc's tangent point: the peak is on the arc and depends on R and alpha), 'shear'
    (the peak is on the shear line: d and beta only) or 'fails' (the driver cannot follow the
    pre-compaction)."""
    from ..labtests import _cap_state, _density, _peak_surface, corner_pa, shear_line_strength
    from solver.driver import MaterialPointError

    try:
        row = _compact(card, preload)
    except MaterialPointError:
        return "fails"
    s = shear_line_strength(card, kind, _density(card, row))
    if math.isinf(s):
        return "never"
    if _cap_state(card, row)[0] < corner_pa(card, kind, row):
        return "weak"
    return "shear" if _peak_surface(card, kind, s, row) == "shear" else "transition"


def transition_preloads(card, kind: str) -> dict:
    """The preloads (MPa) for which a ``kind`` strength test on ``card`` peaks on the transition arc.

    A log grid of SCAN_POINTS preloads from just above the card's initial cap (pb at ev_pl0) to
    :data:`capfit.labtests.MAX_PRESSURE` is classified by :func:`peak_class`, and the ends of the
    transition run are refined by bisection to SCAN_RTOL.  Returns {'range': [lo, hi] or None,
    'shear_from': the smallest preload whose peak is on the shear line, or None, 'reason': why
    there is no range ('' when there is one)}."""
    from ..labtests import MAX_PRESSURE, shear_line_strength

    densities = np.linspace(card.fill_density, card.theoretical_density, 33)
    if all(math.isinf(shear_line_strength(card, kind, r)) for r in densities):
        return {"range": None, "shear_from": None, "reason": _never_reason(card, kind)}
    p0 = max(1.05 * card.pb(card.ev_pl0), 1.0)
    grid = np.geomspace(p0, MAX_PRESSURE, SCAN_POINTS)
    cls = [peak_class(card, kind, P) for P in grid]

    def edge(i, j):
        """Bisect between grid[i] (class cls[i]) and grid[j] (another class), on a log scale."""
        a, b, ca = grid[i], grid[j], cls[i]
        while b / a - 1.0 > SCAN_RTOL:
            m = math.sqrt(a * b)
            if peak_class(card, kind, m) == ca:
                a = m
            else:
                b = m
        return a, b

    idx = [i for i, c in enumerate(cls) if c == "transition"]
    out = {"range": None, "shear_from": None, "reason": ""}
    if idx:
        # the first contiguous run (the classes are monotone in the preload for a card with
        # density-independent parameters: weak, transition, shear)
        i0 = i1 = idx[0]
        while i1 + 1 < len(cls) and cls[i1 + 1] == "transition":
            i1 += 1
        lo = grid[i0] if i0 == 0 else edge(i0 - 1, i0)[1]
        hi = grid[i1] if i1 == len(cls) - 1 else edge(i1, i1 + 1)[0]
        out["range"] = [float(lo), float(hi)]
        if i1 + 1 < len(cls) and cls[i1 + 1] == "shear":
            out["shear_from"] = float(hi)
    shear = [i for i, c in enumerate(cls) if c == "shear"]
    if out["shear_from"] is None and shear:
        i = shear[0]
        out["shear_from"] = float(grid[i] if i == 0 else edge(i - 1, i)[1])
    if out["range"] is None:
        if shear:
            out["reason"] = (f"no preload puts the peak on the transition arc: every compact strong enough for a "
                             f"{kind} test (preload above {out['shear_from']:.4g} MPa) fails on the shear line, "
                             f"where the strength depends on d and beta only")
        elif "weak" in cls:
            out["reason"] = (f"a compact pre-compacted to any preload up to {MAX_PRESSURE:g} MPa is too weak for a "
                             f"{kind} test with this card: its path reaches the compact's cap before the shear side")
        else:
            out["reason"] = f"the material point cannot follow the pre-compaction of a {kind} compact"
    return out


def _never_reason(card, kind) -> str:
    from ..labtests import LabTest, LabTestError, check_lab_tests

    try:
        check_lab_tests([LabTest(kind, 300.0, math.nan, math.nan, "strength_MPa", math.nan, 1.0, 0)], card)
    except LabTestError as exc:
        return _reason(exc)
    return f"a {kind} path never meets the shear line of this card"


def _reason(exc) -> str:
    """A LabTestError's message without the where/which prefix of a test made in code."""
    msg = str(exc)
    return re.sub(r"^lab test on line \d+(, column \w+| \([^)]*\))?: ", "", msg)


def _round_preload(P, lo, hi) -> float:
    """P to two significant digits (three, or none, if that leaves (lo, hi))."""
    for digits in (2, 3):
        r = float(f"{P:.{digits}g}")
        if lo < r < hi:
            return r
    return float(P)


# ---- the candidates ----------------------------------------------------------------------------
def nice(value: float) -> float:
    """``value`` rounded to the nearest (in ratio) of NICE times a power of ten."""
    exp = math.floor(math.log10(value))
    options = [m * 10.0 ** e for e in (exp - 1, exp, exp + 1) for m in NICE]
    return float(min(options, key=lambda v: abs(math.log(v / value))))


def scaled(values, pressure: float | None) -> tuple[float, ...]:
    """A grid of REFERENCE_PRESSURE's part scaled to a part of compaction pressure ``pressure``
    (None: as it is), rounded by :func:`nice` (the bundled ring's grid is its own scaled)."""
    if pressure is None:
        return tuple(values)
    return tuple(nice(v * pressure / REFERENCE_PRESSURE) for v in values)


def builtin_candidates(card, lab_sigma: float | None = None, pressure: float | None = None):
    """(candidates, not_possible, transition) for the card at the estimate: the shear grid, the
    closed dies, the strength tests at preloads from :func:`transition_preloads`; not_possible
    [{'data', 'reason'}] the kinds the card refuses; transition {kind: transition_preloads(...)}.
    pressure: the part's compaction pressure (MPa), which scales the shear and closed-die grids and
    the shear tests' sigma (unless lab_sigma is given); None keeps them as chosen for the ring."""
    from ..labtests import MAX_PRESSURE, QUANTITIES, LabTest

    nan = math.nan
    cands, refused, transition = [], [], {}
    if lab_sigma is None:
        lab_sigma = scaled((SHEAR_SIGMA,), pressure)[0]
    for kind, strain in CANDIDATE_KINDS:
        for pre in scaled(CANDIDATE_PRELOADS, pressure):
            for p in scaled(CANDIDATE_PRESSURES, pressure):
                if p < pre:
                    t = LabTest(kind, pre, p, strain, "q_MPa", nan, lab_sigma, 0)
                    cands.append(Candidate(f"+ {kind} {pre:g}/{p:g} MPa at {strain:g}, sigma {lab_sigma:g}", [t],
                                           kind))
    for P in scaled(CANDIDATE_DIE_PRESSURES, pressure):
        rows = [LabTest("closed_die", nan, P, nan, q, nan, nan, 0) for q in QUANTITIES["closed_die"]]
        cands.append(Candidate(f"+ closed_die to {P:g} MPa (radial stress, density, residual radial stress)",
                               rows, "closed_die"))
    for kind in CANDIDATE_STRENGTH_KINDS:
        tr = transition_preloads(card, kind)
        transition[kind] = tr
        preloads = []
        if tr["range"] is not None:
            lo, hi = tr["range"]
            preloads += [(_round_preload(lo * (hi / lo) ** f, lo, hi), "peak on the transition arc")
                         for f in TRANSITION_FRACTIONS]
        if tr["shear_from"] is not None:
            P = SHEAR_LINE_FACTOR * tr["shear_from"]
            if P <= MAX_PRESSURE:
                preloads.append((_round_preload(P, tr["shear_from"], MAX_PRESSURE), "peak on the shear line"))
        if tr["range"] is None:
            what = "test (any preload)" if tr["shear_from"] is None else "test, peak on the transition arc"
            refused.append({"data": f"+ {kind} strength {what}",
                            "reason": f"not possible for this card: {tr['reason']}"})
        for P, where in preloads:
            cands.append(Candidate(f"+ {kind} after {P:g} MPa ({where})",
                                   [LabTest(kind, P, nan, nan, "strength_MPa", nan, nan, 0)], kind, where))
    return cands, refused, transition


def configured_rel_sigma(opt) -> dict:
    """{(kind, quantity): median sigma / |value|} of the configured lab-test rows (their labels,
    capfit.labtests.LabTest.label, name the kind first and the quantity last)."""
    lab = opt.state["measurement"].get("lab")
    if not lab:
        return {}
    ratios: dict[tuple, list] = {}
    for v, s, label in zip(lab["value"], lab["sigma"], lab.get("label") or []):
        kind, quantity = label.split(" ", 1)[0], label.rsplit(": ", 1)[-1]
        if v:
            ratios.setdefault((kind, quantity), []).append(s / abs(v))
    return {k: float(np.median(r)) for k, r in ratios.items()}


def candidate_sigma(cand: Candidate, values, configured: dict):
    """The candidate's rows with sigma (NaN sigma: from the configured rows of the same kind and
    quantity, else REL_SIGMA of the value at the estimate) and a note saying which."""
    from dataclasses import replace

    rows, notes = [], set()
    vmax = float(np.max(np.abs(values))) if len(values) else 1.0
    for t, v in zip(cand.tests, values):
        if t.sigma == t.sigma:
            rows.append(t)
            continue
        rel = configured.get((t.kind, t.quantity))
        notes.add(f"{100 * rel:.3g} % of the value (the configured {t.kind} rows)" if rel is not None
                  else f"{100 * REL_SIGMA:g} % of the value (assumed lab scatter)")
        rel = REL_SIGMA if rel is None else rel
        rows.append(replace(t, sigma=rel * (abs(v) if v != 0.0 else vmax or 1.0)))
    return rows, "; ".join(sorted(notes))


def design_table(opt, card_at, precision=None, allowance=None, lab_sigma: float | None = None,
                 level: float = 0.95, candidates=None, part_density: float | None = None) -> dict:
    """Predicted 95 % half-widths of every parameter for the configured data and candidates.

    opt: a finished GaussNewton; card_at(values) -> MaterialCard (for candidate lab tests);
    allowance {name: discretisation half-width}; candidates: a list of :class:`Candidate` instead
    of :func:`builtin_candidates`; part_density: the part's (densest column's) mean density at the
    end of pressing, g/cm3, whose compaction pressure at the estimate scales the candidate grids.  Returns {'names', 'rows': [{'data', 'half_width', 'correlation',
    'meets', 'added'}], 'not_possible': [{'data', 'reason'}], 'smallest': the first row meeting
    every precision (fewest additions), or None, ...}.
    """
    from ..labtests import LabTestError, simulate

    names = opt.names
    x = opt.centre_linearisation()[0]
    lo, hi = (np.array(b) for b in zip(*[(p["lower"], p["upper"]) for p in opt.state["parameters"]]))
    bounds = list(zip(lo, hi))
    tq = float(stats.t.ppf(0.5 + level / 2, opt._dof()))
    allow = np.array([float((allowance or {}).get(n, 0.0)) for n in names])
    precision = dict(precision or {})
    blocks = _blocks(opt)
    card = card_at(dict(zip(names, x)))

    def info(**weights):
        return sum(weights.get(n, 1.0) * B.T @ B for n, B in blocks.items())

    def score(I):
        """the largest half-width / precision over the parameters with a precision (inf without any)"""
        h = _half_widths(I, tq, allow)
        return max(h[m] / precision[n] for m, n in enumerate(names) if n in precision) if precision else math.inf

    def merit(I):
        """for ranking: half-width / precision, a parameter without a precision counting 1"""
        h = _half_widths(I, tq, allow)
        return max(h[m] / precision.get(n, h[m] if h[m] > 0 else 1.0) for m, n in enumerate(names))

    rows_in = [("configured data", info(), 0, "blocks")]
    for name in blocks:
        if name != "map" and len(blocks) > 1:
            rows_in.append((f"without the {name} block", info(**{name: 0.0}), -1, "blocks"))
    rows_in.append(("twice the specimens of the map", info(map=2.0), 1, "blocks"))
    for name in blocks:
        if name != "map":
            rows_in.append((f"{name} sigma halved", info(**{name: 4.0}), 1, "blocks"))

    pressure = card.pb_at_density(part_density) if part_density is not None else None
    if lab_sigma is None:
        lab_sigma = scaled((SHEAR_SIGMA,), pressure)[0]
    if candidates is None:
        candidates, not_possible, transition = builtin_candidates(card, lab_sigma, pressure)
    else:
        not_possible, transition = [], {}
    configured = configured_rel_sigma(opt)
    base = info()
    used, G, details = [], [], {}
    for cand in candidates:
        try:
            values = simulate(card, cand.tests)
            tests, sigma_note = candidate_sigma(cand, values, configured)
            S = lab_test_sensitivities(card_at, x, names, bounds, tests)
        except LabTestError as exc:
            not_possible.append({"data": cand.label, "reason": f"not possible for this card: {_reason(exc)}"})
            continue
        label = cand.label + (f", sigma {sigma_note}" if sigma_note else "")
        used.append((label, cand))
        G.append(S.T @ S)
        for t, v, s in zip(tests, values, S):
            details[t.label] = {"value": float(v), "sigma": float(t.sigma),
                                "sensitivity": dict(zip(names, (s * t.sigma).tolist()))}
        rows_in.append((label, base + G[-1], 1, cand.group))
    # the best pair of candidate tests (an exhaustive search over pairs is cheap: information adds)
    best = None
    for i in range(len(used)):
        for j in range(i + 1, len(used)):
            sc = merit(base + G[i] + G[j])
            if best is None or sc < best[0]:
                best = (sc, i, j)
    if best is not None:
        i, j = best[1:]
        rows_in.append((f"+ best pair: {_short(used[i][1])} and {_short(used[j][1])}", base + G[i] + G[j], 2,
                        "sets"))
    # more than two: greedy forward selection until every precision is met
    if precision and used and best is not None and best[0] > 1.0:
        chosen, I = [], base.copy()
        while len(chosen) < len(used) and score(I) > 1.0:
            k = min((m for m in range(len(used)) if m not in chosen), key=lambda m: score(I + G[m]))
            chosen.append(k)
            I = I + G[k]
        if score(I) <= 1.0 and len(chosen) > 2:
            rows_in.append((f"+ greedy set of {len(chosen)} tests: " + "; ".join(_short(used[m][1]) for m in chosen),
                            I, len(chosen), "sets"))
    if used:
        rows_in.append((f"+ all {len(used)} candidate tests", base + sum(G), len(used), "sets"))
    # instead of the configured lab tests: the best candidate of each kind on the other blocks alone
    # (what each kind determines by itself, e.g. with the map only)
    if "lab" in blocks and len(blocks) > 1:
        rest = info(lab=0.0)
        for group in dict.fromkeys(c.group for _, c in used):
            members = [m for m, (_, c) in enumerate(used) if c.group == group]
            m = min(members, key=lambda m: merit(rest + G[m]))
            rows_in.append((f"without the lab block, + {used[m][0][2:]}", rest + G[m], 1, group))
    rows = []
    for label, I, added, group in rows_in:
        half = _half_widths(I, tq, allow)
        meets = all(half[j] <= precision[n] for j, n in enumerate(names) if n in precision)
        rows.append({"data": label, "half_width": dict(zip(names, half.tolist())),
                     "correlation": _correlations(I, names), "meets": bool(meets), "added": added, "group": group})
    ok = [r for r in rows if r["meets"]]
    smallest = min(ok, key=lambda r: r["added"]) if ok else None
    sigma_rule = (f"shear and triaxial grid: sigma {lab_sigma:g} MPa; closed-die and strength candidates: the "
                  f"configured lab-test rows' median sigma/value for the same kind and quantity, else "
                  f"{100 * REL_SIGMA:g} % of the value simulated at the estimate (an assumed typical lab scatter)")
    return {"names": names, "estimate": dict(zip(names, x.tolist())), "precision": precision,
            "discretisation_95": dict(zip(names, allow.tolist())), "rows": rows,
            "smallest": smallest["data"] if smallest else None,
            "not_possible": not_possible, "sigma": sigma_rule,
            "transition_preloads": transition,
            "sensitivity_of_candidates": details}


def _short(cand: Candidate) -> str:
    """A candidate's label without the leading '+ ' and its sigma."""
    return cand.label[2:] if cand.label.startswith("+ ") else cand.label


# ---- output ------------------------------------------------------------------------------------
def design_csv(out) -> str:
    """The table: one line per row, then one per candidate that is not possible (empty half-widths)."""
    import csv
    import io

    names = out["names"]
    pairs = [f"{names[i]},{names[j]}" for i in range(len(names)) for j in range(i + 1, len(names))]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["data", *[f"half_width_{n}" for n in names], "meets_precision",
                *[f"correlation_{p.replace(',', '_')}" for p in pairs], "note"])
    for r in out["rows"]:
        w.writerow([r["data"], *[f"{r['half_width'][n]:.6g}" for n in names], r["meets"],
                    *[f"{r['correlation'][p]:.4f}" for p in pairs], ""])
    for r in out.get("not_possible", []):
        w.writerow([r["data"], *["" for _ in names], "", *["" for _ in pairs], r["reason"]])
    return buf.getvalue()


GROUP_COLOURS = {"blocks": "0.45", "constant_p_shear": "tab:blue", "triaxial": "tab:cyan",
                 "closed_die": "tab:orange", "brazilian": "tab:green", "uniaxial": "tab:purple", "sets": "k"}


def design_figure(out, path) -> None:
    """A bar chart of every row's predicted half-width per parameter (log scale), the precision and the
    configured data's half-width as lines; the candidates that are not possible listed below it."""
    import textwrap

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names, rows, refused = out["names"], out["rows"], out.get("not_possible", [])
    notes = [textwrap.fill(f"{r['data'].lstrip('+ ')}: {r['reason'].replace('not possible for this card: ', '')}",
                           150, subsequent_indent="    ")
             for r in refused]
    n_note = sum(t.count("\n") + 1 for t in notes)
    n = len(rows)
    height = 1.3 + 0.17 * n + 0.13 * n_note
    fig, axes = plt.subplots(1, len(names), figsize=(8.5 + 3.2 * len(names), height), sharey=True, squeeze=False)
    y = np.arange(n)[::-1]
    conf = rows[0]["half_width"]
    for ax, name in zip(axes[0], names):
        h = np.array([r["half_width"][name] for r in rows], float)
        finite = np.isfinite(h)
        top = (h[finite].max() if finite.any() else 1.0) * 3
        ax.barh(y, np.where(finite, h, top), color=[GROUP_COLOURS.get(r.get("group"), "0.7") for r in rows])
        for yi in y[~finite]:
            ax.text(top, yi, " not determined", va="center", fontsize=6)
        if name in out["precision"]:
            ax.axvline(out["precision"][name], color="r", lw=1, label="precision")
        if np.isfinite(conf[name]):
            ax.axvline(conf[name], color="0.3", ls="--", lw=0.8, label="configured data")
        ax.set_xscale("log")
        ax.set_xlabel(f"predicted 95 % half-width of {name}")
        ax.legend(fontsize=7, loc="lower right")
    axes[0][0].set_yticks(y)
    short = [re.sub(r", sigma [^()]*?(\([^)]*\))?(?= and |$)", "", r["data"]).replace(
        " (radial stress, density, residual radial stress)", "") for r in rows]
    axes[0][0].set_yticklabels([textwrap.shorten(t, 110) for t in short], fontsize=6)
    bottom = (0.15 + 0.13 * n_note) / height if notes else 0.0
    if notes:
        fig.text(0.01, 0.01, "not possible for this card:\n" + "\n".join(notes), fontsize=6, va="bottom")
    fig.suptitle("measurement design at the estimate " +
                 ", ".join(f"{k} = {v:.4g}" for k, v in out["estimate"].items()) +
                 " (sigma of the candidate tests: see design.yaml)", fontsize=9)
    fig.tight_layout(rect=(0, bottom, 1, 0.97))
    from pathlib import Path

    from solver.atomic_io import save_figure

    save_figure(fig, path, close=True, dpi=130, format=Path(path).suffix.lstrip(".") or "png")
