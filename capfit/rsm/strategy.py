"""The Box-Wilson sequential strategy: phase decisions on the optimiser's state.

The strategy (Box & Wilson 1951; Myers & Montgomery 1995, chs. 5-6; the seed's
section 3.9) in a region of interest that moves and shrinks inside the bounds:

1. ``first_order``: two-level factorial + centre, first-order fit.  Adequate
   (no curvature, small PRESS) -> 2; else -> 3.
2. ``line_search``: steepest descent from the centre (components that would
   leave through a bound the region touches are dropped: projected gradient),
   one point per round at 1, 2, 4, 8 ... steps (a step = the region
   half-width along the largest component), while every point improves on the
   best so far by more than ABSOBJ (the classic "first drop" rule, Myers &
   Montgomery 1995 ch. 5; Del Castillo 1997 shows it stops early under noise,
   which deterministic FE responses lack); then a
   new first-order design about the best point (with the region's half-width
   doubled, up to its initial size, after two or more improving steps).
3. ``second_order``: central composite design (face-centred or inscribed),
   quadratic fit, canonical/ridge analysis (:mod:`.surrogate`) -> a candidate
   (for least squares with stored maps and measurement: the per-photo
   quadratic map surrogate's least-squares optimum instead);
4. ``confirm``: the candidate is evaluated.  A candidate inside the region
   (or on a face that is a parameter bound): stop when it improves on the best
   point so far by less than ABSOBJ, or when the model predicted it within
   ABSOBJ; otherwise halve the region about it and repeat 3.  ("Best" is the best
   point so far, so the incumbent improves monotonically.)  A candidate on a
   face of the region (the optimum lies beyond): if it improves, or else if the
   best point so far lies on the face, move the region by whole half-widths
   towards it (so the new designs reuse old points; a region halved earlier is
   doubled back instead, up to its initial size) and go to 1; otherwise halve
   the region about the best point and repeat 3.

Failures and infeasible points are never fitted as objective values: a failed
design point halves the region about its centre; a failed line step ends the
line and halves the region; a failed or infeasible candidate is replaced by the
half step towards the reference point (up to ``max_halvings`` times).
"""
from __future__ import annotations

import json
import math
from collections.abc import Mapping

import numpy as np

from ..workflow_io import point_string, to_builtins, write_json
from .design import Region, ccd, first_order_design, place_region
from .model import fit_polynomial
from .surrogate import map_candidate, map_press_rms, on_region_face, surrogate_optimum

OBJECTIVES = {"ssr": ("ssr", 1.0), "r": ("r", -1.0)}    # name -> (value key, sign: minimise sign*value)


def _quantum(lower: float, upper: float, rel: float) -> tuple[float, int]:
    e = math.floor(math.log10(rel * (upper - lower)))
    return 10.0 ** e, max(0, -e)


def point_key(names, values) -> str:
    """Canonical key of a (rounded) point: the FE run key's point string
    (:func:`capfit.workflow_io.point_string`, ``R=0.88@alpha=0.09``)."""
    return point_string(dict(zip(names, values)))


def _renamed(obj, new_of: dict):
    """obj (JSON-plain) with every string that is a key of new_of replaced by its value."""
    if isinstance(obj, str):
        return new_of.get(obj, obj)
    if isinstance(obj, list):
        return [_renamed(v, new_of) for v in obj]
    if isinstance(obj, dict):
        return {k: _renamed(v, new_of) for k, v in obj.items()}
    return obj


class StateOptimiser:
    """What every ask/tell optimiser with a JSON-plain ``self.state`` shares: parameter names and
    bounds, point rounding (``settings.round_rel`` of each bound range) and loading a saved state."""

    state: dict

    def _adopt(self, state: dict) -> None:
        """Take ``state`` as this optimiser's, its evaluations keyed by :func:`point_key`: a state
        saved before the keys became the run keys' point strings (``name=value`` joined by ``,``
        in parameter order) has them renamed, with every reference to them."""
        names = [p["name"] for p in state["parameters"]]
        new_of = {e["key"]: point_key(names, e["point"]) for e in state["evaluations"]}
        new_of = {old: new for old, new in new_of.items() if old != new}
        self.state = _renamed(state, new_of) if new_of else state
        self._index = {e["key"]: e for e in self.state["evaluations"]}

    @classmethod
    def from_state(cls, path):
        """Load a state file written by ``save``."""
        with open(path) as fh:
            try:
                state = json.load(fh)
            except json.JSONDecodeError as exc:
                raise ValueError(f"{path}: not a JSON optimiser state ({exc})") from None
        try:
            return cls(state)
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None

    def save(self, path) -> None:
        """Write the state to ``path`` as strict JSON, atomically (temporary file, then rename)."""
        write_json(path, self.state)

    @property
    def names(self) -> list[str]:
        return [p["name"] for p in self.state["parameters"]]

    def _pending_results(self, results):
        """(keys, pending points, results) of a tell: results in the order of ask or as {key: result}."""
        pending = self.state["pending"]
        if not pending:
            raise ValueError("no pending points: the optimiser is done" if self.done else "no pending points")
        keys = self.keys()
        if isinstance(results, Mapping):
            missing = [k for k in keys if k not in results]
            if missing:
                raise ValueError(f"results lack pending points {missing}")
            results = [results[k] for k in keys]
        results = list(results)
        if len(results) != len(pending):
            raise ValueError(f"expected {len(pending)} results (one per pending point), got {len(results)}")
        return keys, pending, results

    @property
    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        P = self.state["parameters"]
        return np.array([p["lower"] for p in P]), np.array([p["upper"] for p in P])

    def _round(self, x) -> np.ndarray:
        lo, hi = self._bounds
        out = []
        for v, a, b in zip(np.asarray(x, dtype=float), lo, hi):
            q, digits = _quantum(a, b, self.state["settings"]["round_rel"])
            v = float(f"{round(v / q) * q:.{digits}f}")
            out.append(min(max(v, a), b))
        return np.array(out)


class BoxWilson(StateOptimiser):
    """The strategy, as methods on ``self.state`` (a JSON-plain dict) and ``self._index``
    (evaluations by key); :class:`.optimizer.Optimizer` adds construction and ask/tell."""

    _index: dict

    def best(self) -> dict | None:
        """The best evaluation so far (feasible first): {'point', 'key', 'values', 'feasible'}, or None."""
        ok = [e for e in self.state["evaluations"] if e["status"] == "ok"]
        if not ok:
            return None
        e = min(ok, key=self._score)
        return {"point": dict(zip(self.names, e["point"])), "key": e["key"], "values": e["values"],
                "feasible": self._score(e)[0] == 0}

    def _region(self) -> Region:
        r = self.state["region"]
        return Region(np.array(r["centre"]), np.array(r["half"]))

    def _set_region(self, centre, half) -> None:
        lo, hi = self._bounds
        reg = place_region(centre, half, lo, hi)
        self.state["region"] = {"centre": self._round(reg.centre).tolist(), "half": reg.half.tolist()}

    def _coded_global(self, x) -> np.ndarray:
        lo, hi = self._bounds
        return (np.asarray(x, dtype=float) - 0.5 * (lo + hi)) / (0.5 * (hi - lo))

    def _log(self, msg: str) -> None:
        self.state["log"].append(f"[{len(self.state['evaluations'])}] {msg}")

    def _stop(self, reason: str) -> None:
        self.state["done"] = True
        self.state["stopping_reason"] = reason
        self.state["phase"] = "done"
        self.state["pending"] = []
        self._log("stop: " + reason)

    def _normalise(self) -> None:
        # the in-memory state is exactly what a saved file would restore
        self.state = json.loads(json.dumps(self.state, allow_nan=False))
        self._index = {e["key"]: e for e in self.state["evaluations"]}

    def _record(self, key, point, result) -> dict:
        rec = {"key": key, "point": list(point), "round": self.state["rounds"]}
        if result is None or (isinstance(result, Mapping) and result.get("status") == "failed"):
            reason = "" if result is None else str(result.get("reason", ""))
            return {**rec, "status": "failed", "reason": reason, "values": {}}
        if not isinstance(result, Mapping):
            raise ValueError(f"result for {key}: expected a dict of values or None, got {type(result).__name__}")
        s = self.state["settings"]
        needed = [OBJECTIVES[s["objective"]][0]] + list(s["constraint"] or {})
        for name in needed:
            v = result.get(name)
            if v is None:
                return {**rec, "status": "failed", "values": to_builtins(result, nonfinite_to_none=True),
                        "reason": f"value {name!r} missing or undefined" + (f": {result.get('r_undefined')}"
                                                                            if result.get("r_undefined") else "")}
            if not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(float(v)):
                raise ValueError(f"result for {key}: {name!r} must be a finite number, got {v!r}")
        return {**rec, "status": "ok", "reason": "", "values": to_builtins(result, nonfinite_to_none=True)}

    def _score(self, e) -> tuple[int, float]:
        """(0, merit) for a feasible evaluation, (1, violation) for an infeasible one; lower is better."""
        s = self.state["settings"]
        key, sign = OBJECTIVES[s["objective"]]
        if s["constraint"]:
            (ck, cmax), = s["constraint"].items()
            viol = float(e["values"][ck]) - cmax
            if viol > 0:
                return (1, viol)
        return (0, sign * float(e["values"][key]))

    def _merit(self, e) -> float:
        key, sign = OBJECTIVES[self.state["settings"]["objective"]]
        return sign * float(e["values"][key])

    def _violation(self, e) -> float:
        (ck, cmax), = self.state["settings"]["constraint"].items()
        return float(e["values"][ck]) - cmax

    def _improves(self, a, b) -> bool:
        """Evaluation a beats b by more than ABSOBJ (feasible beats infeasible)."""
        sa, sb = self._score(a), self._score(b)
        if sa[0] != sb[0]:
            return sa[0] < sb[0]
        return sb[1] - sa[1] > self.state["settings"]["absobj"]

    # ------------------------------------------------------------------ the strategy
    def _design(self) -> np.ndarray:
        """Natural points (n, k) the current phase needs."""
        st, k = self.state, len(self.names)
        phase = st["phase"]
        if phase == "first_order":
            return np.array([self._round(p) for p in self._region().to_natural(first_order_design(k))])
        if phase == "second_order":
            return np.array([self._round(p) for p in self._region().to_natural(ccd(k, st["settings"]["ccd"]))])
        if phase == "line_search":
            return np.array([st["line"]["point"]])
        if phase == "confirm":
            return np.array([st["confirm"]["point"]])
        raise AssertionError(phase)

    def _advance(self) -> None:
        """Process phases whose points are all evaluated until new points are needed or done."""
        maxdes = self.state["settings"]["maxdes"]
        for _ in range(10000):
            if self.state["done"]:
                return
            pts = self._design()
            keys = [point_key(self.names, p) for p in pts]
            missing, seen = [], set()
            for k, p in zip(keys, pts):
                if k not in self._index and k not in seen:
                    missing.append(p.tolist())
                    seen.add(k)
            if missing:
                n = len(self.state["evaluations"])
                if n + len(missing) > maxdes:
                    self._stop(f"MAXDES: the next {self.state['phase']} design needs {len(missing)} "
                               f"evaluations, {maxdes - n} of MAXDES={maxdes} remain")
                else:
                    self.state["pending"] = missing
                return
            getattr(self, "_after_" + self.state["phase"])(pts, [self._index[k] for k in keys])
        self._stop("internal: 10000 decisions without a new point (a bug, please report the state file)")

    def _shrink(self, centre, why: str) -> None:
        reg = self._region()
        half = 0.5 * reg.half
        lo, hi = self._bounds
        if np.max(half / (0.5 * (hi - lo))) < self.state["settings"]["dvconv"]:
            self._stop(f"DVCONV: region half-width would fall below {self.state['settings']['dvconv']} "
                       f"coded units ({why})")
            return
        self._set_region(centre, half)
        self._log(f"{why}: region halved about {_fmt(centre)}")

    def _after_first_order(self, pts, evs) -> None:
        centre = evs[-1]
        if centre["status"] != "ok":
            best = self.best()
            if best is None:
                self._stop(f"the first design's centre {centre['key']} failed ({centre['reason']}) and no "
                           "other point succeeded: no feasible start")
                return
            self._shrink(np.array(list(best["point"].values())), f"design centre {centre['key']} failed")
            return
        if any(e["status"] != "ok" for e in evs):
            self._shrink(pts[-1], f"{sum(e['status'] != 'ok' for e in evs)} first-order point(s) failed")
            return
        restoring = self._score(centre)[0] == 1
        y = np.array([self._violation(e) if restoring else self._merit(e) for e in evs])
        reg = self._region()
        fit = fit_polynomial(reg.to_coded(pts), y, 1)
        curvature = float(np.mean(y[:-1]) - y[-1])
        # projected gradient: components pushing out through a bound the region touches are dropped
        g = -fit.b.copy()
        at = self._at_bound(reg)
        g[((g > 0) & at[:, 1]) | ((g < 0) & at[:, 0])] = 0.0
        linear = float(np.sum(np.abs(fit.b)))            # half the range of the plane over the region
        s = self.state["settings"]
        noise = max(abs(curvature), fit.press_rms if np.isfinite(fit.press) else 0.0)
        # the plane must dominate curvature and lack of fit, and so must its part that can still move
        adequate = linear > s["absobj"] and noise <= s["lof_ratio"] * linear and noise <= 0.5 * np.sum(np.abs(g))
        self._log(f"first order{' (restoring feasibility)' if restoring else ''}: gradient {_fmt(fit.b)}"
                  f"{'' if np.array_equal(g, -fit.b) else f' (projected {_fmt(-g)})'}, "
                  f"curvature {curvature:.6g}, PRESS rms {fit.press_rms:.6g} -> "
                  f"{'steepest descent' if adequate else 'second order'}")
        if adequate:
            step = reg.half * g / np.max(np.abs(g))
            self.state["line"] = {"origin": pts[-1].tolist(), "origin_key": centre["key"], "step": step.tolist(),
                                  "t": 1, "best_key": centre["key"], "restoring": restoring}
            if self._line_next(1.0):
                self.state["phase"] = "line_search"
            else:
                self._log("steepest descent blocked by the bounds")
                self.state["line"] = None
                self.state["phase"] = "second_order"
        else:
            self.state["phase"] = "second_order"

    def _line_next(self, t: float) -> bool:
        """Set the line's next point at step t (truncated at the bounds); False if it cannot move."""
        line = self.state["line"]
        o, s = np.array(line["origin"]), np.array(line["step"])
        lo, hi = self._bounds
        with np.errstate(divide="ignore", invalid="ignore"):
            tmax = np.where(s > 0, (hi - o) / s, np.where(s < 0, (lo - o) / s, np.inf))
        t_eff = min(t, float(np.min(tmax)))
        p = self._round(o + t_eff * s)
        prev = self._index[line["best_key"]]["point"]
        if point_key(self.names, p) in (point_key(self.names, prev), line["origin_key"]):
            return False
        line.update(t=t, point=p.tolist(), last=bool(t_eff < t))
        return True

    def _after_line_search(self, pts, evs) -> None:
        line, e = self.state["line"], evs[0]
        best = self._index[line["best_key"]]
        halve = False
        if e["status"] != "ok":
            self._log(f"line step {line['t']:g} failed: stepping back")
            cont, halve = False, True
        elif self._improves(e, best):
            line["best_key"] = e["key"]
            line["improved"] = line.get("improved", 0) + 1
            cont = not line["last"] and self._line_next(2 * line["t"])
        else:
            cont = False
        if cont:
            return
        self.state["line"] = None
        if line["best_key"] == line["origin_key"]:
            self._log("steepest descent made no progress: second order")
            self.state["phase"] = "second_order"
            return
        p = np.array(self._index[line["best_key"]]["point"])
        self._log(f"steepest descent ended at {_fmt(p)}")
        self.state["phase"] = "first_order"
        if halve:
            self._shrink(p, "failed line step")
        elif line.get("improved", 0) >= 2:
            # planar over several region widths: undo earlier halvings (up to the initial size)
            lo, hi = self._bounds
            half = np.minimum(2 * self._region().half, self.state["settings"]["region_half"] * (hi - lo))
            self._set_region(p, half)
        else:
            self._set_region(p, self._region().half)

    def _after_second_order(self, pts, evs) -> None:
        reg, s, k = self._region(), self.state["settings"], len(self.names)
        ok = [(p, e) for p, e in zip(pts, evs) if e["status"] == "ok"]
        # the reference is the best point so far (not just of this design): every move must
        # improve on it, so the incumbent sequence is monotone and regions cannot cycle
        ref = min((e for e in self.state["evaluations"] if e["status"] == "ok"), key=self._score, default=None)
        centre_ref = np.array(ref["point"]) if ref else reg.centre
        x = reg.to_coded(np.array([p for p, _ in ok])) if ok else np.zeros((0, k))
        try:
            fit = fit_polynomial(x, [self._merit(e) for _, e in ok], 2)
            con = fit_polynomial(x, [self._violation(e) for _, e in ok], 2) if s["constraint"] else None
        except ValueError as exc:
            self._shrink(centre_ref, f"second-order design unusable after failures ({exc})")
            return
        y = fit.residuals + fit.predict(x)
        spread = float(np.ptp(y))
        maps = self._maps([e for _, e in ok])
        if maps is not None:        # least squares with stored maps: the map is the surface
            press, what = map_press_rms(x, maps[0], maps[1], y), "map surrogate"
        else:
            press, what = (fit.press_rms if fit.dof > 0 else 0.0), "second-order model"
        if press > max(s["lof_ratio"] * spread, s["absobj"]):
            self._shrink(centre_ref, f"{what} inadequate (PRESS rms {press:.6g}, response spread {spread:.6g})")
            return
        self.state["last_fit"] = {"centre": reg.centre.tolist(), "half": reg.half.tolist(),
                                  "keys": [e["key"] for _, e in ok]}
        if maps is not None:
            z0 = x[int(np.argmin(y))]
            cand = map_candidate(x, maps[0], maps[1], z0)
        else:
            cand = surrogate_optimum(fit, con)
        point = self._round(reg.to_natural(cand.x))
        interior = not on_region_face(cand.x, self._at_bound(reg))
        self._log(f"second order: surface {cand.surface}, candidate ({cand.how}) {_fmt(point)}, "
                  f"predicted {cand.predicted:.6g}{'' if interior else ', on the region face'}")
        step = float(np.max(np.abs(self._coded_global(point) - self._coded_global(ref["point"]))))
        if step < s["dvconv"]:
            if interior:
                self._stop(f"DVCONV: the candidate moves {step:.3g} < {s['dvconv']} coded units from the best point")
            else:
                self._move(reg, ref["point"], "best point on the region face")
            return
        self.state["confirm"] = {"point": point.tolist(), "ref_key": ref["key"], "predicted": cand.predicted,
                                 "interior": interior, "halvings": 0}
        self.state["phase"] = "confirm"

    def _maps(self, evs):
        """(sims (E, P), measured mean (P,)) when the objective is unconstrained least squares,
        the state holds the measurement and every evaluation its simulated map; else None."""
        s, meas = self.state["settings"], self.state.get("measurement")
        if s["objective"] != "ssr" or s["constraint"] or meas is None:
            return None
        sims = [e["values"].get("sim") for e in evs]
        m = np.array([[np.nan if v is None else v for v in row] for row in meas], dtype=float)
        if any(v is None or len(v) != m.shape[1] for v in sims):
            return None
        ok = np.isfinite(m)
        mean = np.where(ok.any(0), np.where(ok, m, 0).sum(0) / np.maximum(ok.sum(0), 1), np.nan)
        return np.array(sims, dtype=float), mean

    def _after_confirm(self, pts, evs) -> None:
        c, e, s = self.state["confirm"], evs[0], self.state["settings"]
        ref = self._index[c["ref_key"]]
        bad = e["status"] != "ok" or (self._score(e)[0] == 1 and self._score(ref)[0] == 0)
        if bad:
            c["halvings"] += 1
            what = "failed" if e["status"] != "ok" else "is infeasible"
            if c["halvings"] > s["max_halvings"]:
                self.state["confirm"] = None
                self.state["phase"] = "second_order"
                self._shrink(np.array(ref["point"]), f"candidate {what} after {s['max_halvings']} half steps")
                return
            half = self._round(0.5 * (np.array(ref["point"]) + np.array(c["point"])))
            self._log(f"candidate {e['key']} {what}: half step to {_fmt(half)}")
            if point_key(self.names, half) == ref["key"]:
                self._stop(f"DVCONV: half steps from {ref['key']} reached the rounding quantum")
                return
            c.update(point=half.tolist(), interior=False)
            return
        reg = self._region()
        if not self._improves(e, ref):
            self.state["confirm"] = None
            if c["interior"]:
                self._stop(f"ABSOBJ: the candidate improves on the best point so far by less than "
                           f"ABSOBJ={s['absobj']}")
            elif on_region_face(reg.to_coded(np.array(ref["point"])), self._at_bound(reg)):
                self._move(reg, ref["point"], "best point on the region face")
            else:
                self.state["phase"] = "second_order"
                self._shrink(np.array(ref["point"]), "candidate on the region face does not improve")
            return
        if c["interior"] and abs(self._merit(e) - c["predicted"]) <= s["absobj"]:
            self._stop(f"model optimum inside the region confirmed: observed {self._merit(e):.6g}, "
                       f"predicted {c['predicted']:.6g} (within ABSOBJ={s['absobj']})")
            return
        self.state["confirm"] = None
        if c["interior"]:
            self.state["phase"] = "second_order"
            self._shrink(np.array(c["point"]), "interior optimum not predicted within ABSOBJ")
        else:
            self._move(reg, c["point"], "improving candidate on the region face")

    def _at_bound(self, reg: Region) -> np.ndarray:
        """(k, 2) bool: the region's low/high face lies on a parameter bound."""
        lo, hi = self._bounds
        return np.column_stack([reg.centre - reg.half <= lo + 1e-12 * (hi - lo),
                                reg.centre + reg.half >= hi - 1e-12 * (hi - lo)])

    def _move(self, reg: Region, towards, why: str) -> None:
        """First-order design in the region moved by whole half-widths towards a face point
        (the new designs then share points with the old); a region halved earlier is
        doubled back first (trust-region expansion on success), up to its initial size."""
        lo, hi = self._bounds
        shift = np.round(reg.to_coded(np.array(towards)))
        half = np.minimum(2 * reg.half, self.state["settings"]["region_half"] * (hi - lo))
        if np.allclose(half, reg.half):
            self._set_region(reg.centre + reg.half * shift, reg.half)
        else:
            self._set_region(np.array(towards), half)
        self.state["phase"] = "first_order"
        self._log(f"{why}: region moved by {_fmt(shift)} half-widths towards {_fmt(towards)}")


def _fmt(x) -> str:
    return "(" + ", ".join(f"{float(v):.6g}" for v in np.atleast_1d(x)) + ")"
