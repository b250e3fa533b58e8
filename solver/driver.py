"""The material-point driver: one DPC point taken along a strain/stress path.

``python -m solver material-point --material MAT.yaml --path PATH.yaml -o OUT.csv``

A path is a YAML list of segments::

    - steps: 100
      strain: {xx: -0.15, yy: -0.15, zz: -0.15}   # total logarithmic strains
    - steps: 200
      strain: {zz: -0.30}
      stress: {xx: -40, yy: -40}                  # MPa, tension positive

Each segment ramps linearly over ``steps`` increments from the end of the
previous segment to its targets.  A component named under ``strain`` is
strain controlled, one named under ``stress`` is stress controlled (mixed
control); a component not named keeps its control mode and holds its value
(strain at the start: zero).  Strains are tensor components (the material
takes engineering shear, gamma = 2 eps); no rotation is applied, strains add.
Segments are numbered from 1 in error messages.
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np
import pandas as pd

from .atomic_io import atomic_output
from .card import CardError, MaterialCard, load_material, read_yaml
from .material import (STATUS_NAMES, SURFACE_NAMES, Status, pack, pressure_and_mises, update_contiguous,
                       update_outputs)
from .validation import Validator

#: Voigt order of the six components (tensor strains in the CSV).
COMPONENTS = ("xx", "yy", "zz", "xy", "yz", "xz")
#: Tensor -> engineering strain factors (the material API takes gamma = 2 eps).
ENGINEERING = np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0])
ENGINEERING_FACTORS = ENGINEERING.tolist()
SEGMENT_KEYS = ("steps", "strain", "stress")
COLUMNS = ("step", "exx", "eyy", "ezz", "exy", "eyz", "exz", "sxx", "syy", "szz", "sxy", "syz", "sxz",
           "p", "q", "ev_pl", "pb", "surface")

#: Mixed control: the stress residual tolerance, relative to max(1 MPa, |stress|).
NEWTON_RTOL = 1.0e-10
#: the material's ok status as a plain int: comparing a numpy int8 with the IntEnum member costs
#: about 16 us, a third of a lab test's simulation time when done per trial
OK = int(Status.OK)
NEWTON_MAX_ITER = 50
LINE_SEARCH_HALVINGS = 30


class PathError(CardError):
    """An invalid loading path; the message names the file, the segment and the key."""


class MaterialPointError(RuntimeError):
    """The material point could not follow the path; the message names the step.

    ``completed`` (set by run_path) is the DataFrame of the increments before that step.
    """

    completed: pd.DataFrame | None = None


@dataclass(frozen=True)
class Segment:
    """One ramp: ``steps`` increments to the targets (strain: tensor, -; stress: MPa)."""

    steps: int
    strain: Mapping[str, float]
    stress: Mapping[str, float]


# ---------------------------------------------------------------------------
# reading and validating a path
# ---------------------------------------------------------------------------
def load_path(path_or_list, source: str | None = None) -> list[Segment]:
    """Read a path from a YAML file or a list of mappings; validate it; return its Segments."""
    data, src = read_yaml(path_or_list, "loading path", PathError, source)
    if not isinstance(data, (list, tuple)) or len(data) == 0:
        raise PathError(f"{src}: a loading path is a non-empty list of segments "
                        f"(mappings of {', '.join(SEGMENT_KEYS)}); got {type(data).__name__}")
    return [_segment(src, i, seg) for i, seg in enumerate(data, start=1)]


def _segment(src: str, index: int, seg) -> Segment:
    if isinstance(seg, Segment):
        seg = {"steps": seg.steps, "strain": dict(seg.strain), "stress": dict(seg.stress)}
    if not isinstance(seg, dict):
        raise PathError(f"{src}: segment {index}: must be a mapping of {', '.join(SEGMENT_KEYS)} (got {seg!r})")
    v = Validator(f"{src}: segment {index}", PathError)
    for key in seg:
        if key not in SEGMENT_KEYS:
            v.fail(key, f"unknown key; allowed keys are {', '.join(SEGMENT_KEYS)}")
    if "steps" not in seg:
        v.fail("steps", "is required (a positive integer)")
    steps = v.integer("steps", seg["steps"], 1)
    targets = {}
    for kind in ("strain", "stress"):
        block = seg.get(kind, {})
        if not isinstance(block, dict):
            v.fail(kind, f"must be a mapping of components {', '.join(COMPONENTS)} to numbers (got {block!r})")
        for comp in block:
            if comp not in COMPONENTS:
                v.fail(f"{kind}.{comp}", f"unknown component; allowed components are {', '.join(COMPONENTS)}")
        targets[kind] = {comp: v.number(f"{kind}.{comp}", value, unit="MPa" if kind == "stress" else "")
                         for comp, value in block.items()}
    both = sorted(set(targets["strain"]) & set(targets["stress"]), key=COMPONENTS.index)
    if both:
        v.fail(f"stress.{both[0]}", f"also named under strain; a component is strain- or stress-controlled "
               f"in one segment, not both (named under both: {', '.join(both)})")
    return Segment(steps, targets["strain"], targets["stress"])


# ---------------------------------------------------------------------------
# running a path
# ---------------------------------------------------------------------------
class _Point:
    """The committed state of the material point and the increment call on it.

    Six-component vectors the driver computes with (strains, increments, targets) are lists of
    floats: per-element float arithmetic gives numpy's bits at a fraction of its per-call cost on
    six numbers.
    """

    def __init__(self, card: MaterialCard):
        self.arrays = pack(card)          # packed once, not per step
        self.rho_fill = card.fill_density
        self.eps = [0.0] * 6               # total tensor strain
        self.stress = np.zeros((1, 6))
        self.ev_pl = np.array([card.ev_pl0], dtype=float)
        self.eps_pl = np.zeros((1, 6))
        # trials write in turn into two result buffers: a trial's result stays valid through the next trial
        # (Newton keeps the last accepted one while it tries the next), not beyond; commit copies
        self._outputs = (update_outputs(1), update_outputs(1))
        self._next_output = 0

    def density(self) -> float:
        """Density (g/cm3) at the start of the increment: fill_density exp(-tr eps)."""
        return self.rho_fill * math.exp(-(self.eps[0] + self.eps[1] + self.eps[2]))

    def trial(self, de: list, density: np.ndarray):
        """The material's answer to the tensor strain increment de (six floats) from the committed state."""
        engineering = np.array([[d * f for d, f in zip(de, ENGINEERING_FACTORS)]])
        out = self._outputs[self._next_output]
        self._next_output ^= 1
        return update_contiguous(self.arrays, engineering, self.stress, self.ev_pl, self.eps_pl, density, out=out)

    def commit(self, eps: list, res) -> None:
        self.eps = eps
        self.stress, self.ev_pl, self.eps_pl = res.stress.copy(), res.ev_pl.copy(), res.eps_pl.copy()


class _MixedControl:
    """A segment's stress-controlled components u and what Newton indexes with them, built once."""

    def __init__(self, u: np.ndarray):
        self.u = u.tolist()
        self.tangent_index = 6 * u[:, None] + u[None, :]   # rows and columns u of the flat tangent (36,)
        self.engineering = ENGINEERING[u]
        self.names = ", ".join(COMPONENTS[i] for i in u)

    def residual(self, res, target_u: list) -> list:
        """stress[u] - target[u] of an update result."""
        stress = res.stress[0].tolist()
        return [stress[i] - t for i, t in zip(self.u, target_u)]


def _abs_max(values: list) -> float:
    """max |v| of a few floats, NaN if one is NaN (as ndarray.max: a NaN tolerance passes nothing)."""
    magnitudes = [abs(v) for v in values]
    return math.nan if math.isnan(sum(magnitudes)) else max(magnitudes)


def _solve_mixed(point: _Point, de: list, target: list, control: _MixedControl,
                 density: np.ndarray, where: str):
    """Newton on the stress-controlled components u: find de[u] with stress[u] = target[u].

    Every iteration restarts from the committed state (the update is a pure
    function of (increment, state_n)); a backtracking line search on |residual|
    keeps it from cycling across a surface switch.  Returns (de, result).
    """
    u = control.u
    res = point.trial(de, density)
    if res.status[0] != OK:
        de = [0.0 if i in u else d for i, d in enumerate(de)]   # the extrapolated guess failed: from zero
        res = point.trial(de, density)
    target_u = [target[i] for i in u]
    target_scale = max(1.0, _abs_max(target_u))
    for _ in range(NEWTON_MAX_ITER):
        if res.status[0] != OK:
            return de, res
        r = control.residual(res, target_u)
        tol = NEWTON_RTOL * max(target_scale, _abs_max(res.stress[0].tolist()))
        norm = _abs_max(r)
        if norm <= tol:
            return de, res
        jac = res.tangent.take(control.tangent_index) * control.engineering  # d stress_u / d tensor strain_u
        try:
            delta = np.linalg.solve(jac, np.array([-x for x in r])).tolist()
        except np.linalg.LinAlgError:
            raise MaterialPointError(f"{where}: the tangent is singular on the stress-controlled "
                                     f"components ({control.names}): the stress "
                                     "target cannot be reached (beyond the limit surface?)") from None
        de_u = [de[i] for i in u]
        lam = 1.0
        for _ in range(LINE_SEARCH_HALVINGS):
            trial_de = list(de)
            for i, d, step in zip(u, de_u, delta):
                trial_de[i] = d + lam * step
            trial = point.trial(trial_de, density)
            if trial.status[0] == OK and _abs_max(control.residual(trial, target_u)) < (1.0 - 1e-4 * lam) * norm:
                break
            lam *= 0.5
        else:
            raise MaterialPointError(
                f"{where}: the line search cannot reduce the stress residual on the stress-controlled "
                f"components ({control.names}) below {norm:.3g} MPa (tolerance "
                f"{tol:.3g} MPa): the stress target looks unreachable from this state")
        de, res = trial_de, trial
    raise MaterialPointError(f"{where}: mixed control did not converge in {NEWTON_MAX_ITER} Newton "
                             f"iterations (stress residual {norm:.3g} MPa, tolerance {tol:.3g} MPa)")


def _ramp(seg: Segment, point: _Point, stress_mode: np.ndarray, held: np.ndarray):
    """A segment's control modes (6,) bool (True: stress) and ramp ends start, end (six floats each)."""
    mode = stress_mode.copy()
    end = np.full(6, np.nan)
    for controlled, block in ((False, seg.strain), (True, seg.stress)):
        for comp, value in block.items():
            mode[COMPONENTS.index(comp)] = controlled
            end[COMPONENTS.index(comp)] = value
    # a component that changes mode ramps from its actual value, the others from their target
    start = np.where(mode != stress_mode, np.where(mode, point.stress[0], point.eps), held)
    return mode, start.tolist(), np.where(np.isnan(end), start, end).tolist()


def _table(card: MaterialCard, strains, stresses, ev_pl, surface) -> pd.DataFrame:
    """The result rows (columns COLUMNS) from strains, stresses (m, 6), ev_pl (m,), surface codes (m,)."""
    p, q = pressure_and_mises(stresses)
    # the float columns as one block: a DataFrame of 16 separate columns costs a quarter more
    values = np.column_stack([strains, stresses, p, q, ev_pl, [card.pb(e) for e in ev_pl.tolist()]])
    frame = pd.DataFrame(values, columns=list(COLUMNS[1:-1]))
    frame.insert(0, "step", np.arange(1, len(ev_pl) + 1))
    frame["surface"] = [SURFACE_NAMES[s] for s in surface.tolist()]
    return frame


def run_path(card: MaterialCard, segments) -> pd.DataFrame:
    """Drive one material point along ``segments``; one row per increment, columns COLUMNS.

    Strains are total logarithmic tensor components (-), stresses MPa tension
    positive, p compression positive, ev_pl the state variable (starts at
    ev_pl0), pb = card.pb(ev_pl) in MPa, surface a name (elastic, cap, ...).
    Raises MaterialPointError, naming the step, when the material reports a
    status other than ok or mixed control fails; its ``completed`` attribute
    holds the rows of the increments before that step.
    """
    segments = load_path(list(segments))
    point = _Point(card)
    stress_mode = np.zeros(6, dtype=bool)    # False: strain controlled
    held = [0.0] * 6                         # each component's current target (strain or stress)
    last_de = [0.0] * 6                      # predictor for stress-controlled components
    n_total = sum(s.steps for s in segments)
    strains, stresses = np.empty((n_total, 6)), np.empty((n_total, 6))
    ev_pl, surface = np.empty(n_total), np.empty(n_total, dtype=np.int8)
    step = 0
    try:
        for iseg, seg in enumerate(segments, start=1):
            stress_mode, start, end = _ramp(seg, point, stress_mode, held)
            u, controlled = np.flatnonzero(stress_mode), stress_mode.tolist()
            control = _MixedControl(u) if u.size else None
            for k in range(1, seg.steps + 1):
                where = f"step {step + 1} (segment {iseg}, increment {k} of {seg.steps})"
                w = k / seg.steps
                target = [(1.0 - w) * a + w * b for a, b in zip(start, end)]   # exact at both ends
                de = [d if c else t - e for c, t, e, d in zip(controlled, target, point.eps, last_de)]
                density = np.array([point.density()])
                if control is not None:
                    de, res = _solve_mixed(point, de, target, control, density, where)
                else:
                    res = point.trial(de, density)
                status = int(res.status[0])
                if status != OK:
                    raise MaterialPointError(f"{where}: material status {STATUS_NAMES.get(status, status)} "
                                             f"(ev_pl {float(res.ev_pl[0]):.6g}, density {density[0]:.6g} g/cm3)")
                # strain-controlled totals land exactly on their targets (no drift from eps + (t - eps))
                point.commit([e + d if c else t for c, t, e, d in zip(controlled, target, point.eps, de)], res)
                last_de = de
                held = [t if c else e for c, t, e in zip(controlled, target, point.eps)]
                strains[step], stresses[step] = point.eps, point.stress[0]
                ev_pl[step], surface[step] = point.ev_pl[0], res.surface[0]
                step += 1
    except MaterialPointError as exc:
        exc.completed = _table(card, strains[:step], stresses[:step], ev_pl[:step], surface[:step])
        raise
    return _table(card, strains, stresses, ev_pl, surface)


def write_csv(frame: pd.DataFrame, out: str | Path) -> None:
    """Write frame to out through a temporary name and a rename (nothing half-written)."""
    with atomic_output(out) as tmp:
        frame.to_csv(tmp, index=False)


# ---------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------
def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "material-point", help="drive one DPC material point along a strain/stress path",
        description="Drive one DPC material point along a strain/stress path; write one CSV row per increment.")
    parser.add_argument("--material", required=True, type=Path, metavar="MAT.yaml", help="material card")
    parser.add_argument("--path", required=True, type=Path, metavar="PATH.yaml", help="loading path")
    parser.add_argument("-o", "--output", required=True, type=Path, metavar="OUT.csv", help="result table")
    parser.set_defaults(func=_main)


def _main(args) -> int:
    card = load_material(args.material)       # CardError -> solver.cli prints it, exit 2
    segments = load_path(args.path)           # PathError is a CardError
    try:
        frame = run_path(card, segments)
    except MaterialPointError as exc:
        print(f"error: {args.path}: {exc}", file=sys.stderr)
        return 1
    write_csv(frame, args.output)
    return 0
