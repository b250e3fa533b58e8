"""Trust-region Gauss-Newton search on finite-difference sensitivities, as ask/tell.

Each step evaluates one point and its k forward-difference neighbours (k + 1 FE runs
that can run in parallel): the start, then each candidate.  From the accepted centre
x with weighted residuals r and sensitivities J (coded units u = (x - lower) /
(upper - lower)), the candidate is the box-constrained linear least-squares step

    min ||r + J d||^2   subject to  bounds and  |d|_inf <= Delta

(scipy.optimize.lsq_linear; a trust region of half-width Delta, i.e. Levenberg-Marquardt
behaviour without a damping parameter to tune).  A candidate whose chi^2 is lower is
accepted and the trust region grows when the linear model predicted the decrease well
(rho > 0.75) and the step reached the trust boundary; a candidate that does not decrease
chi^2 is rejected and the region shrinks to a quarter of its step.

Stopping (noise-scaled, never a raw objective difference): the full Gauss-Newton step
from the centre predicts a chi^2 decrease below ``chi2_tol`` residual variances, i.e.
the estimate is within about sqrt(chi2_tol) standard errors of the least-squares
optimum (CONVERGED); or the trust region has shrunk below the finite-difference step
(NO_DECREASE); or the next step would pass ``max_evaluations`` (MAXEVAL).  The
estimate is always the accepted centre, where the sensitivities were computed.  On
convergence the k mirrored difference points are run too (``central_at_estimate``), so
that the covariance uses central differences.
"""
from __future__ import annotations

import json
import math
from collections.abc import Mapping

import numpy as np
from scipy.optimize import lsq_linear

from ..rsm.strategy import _plain, point_key
from .observables import KnownNoiseObservable, MapObservable

__all__ = ["GaussNewton", "DEFAULTS", "FORMAT", "default_max_evaluations"]

FORMAT = "capfit.gauss_newton.state/1"
DEFAULTS = {"fd_step": 0.01, "trust_radius": 0.25, "chi2_tol": 0.01, "max_evaluations": None,
            "round_rel": 1e-6, "offset": True, "scale": True, "central_at_estimate": True}


def default_max_evaluations(k: int) -> int:
    """Eight steps of k + 1 runs."""
    return 8 * (k + 1)


class GaussNewton:
    """Ask/tell trust-region Gauss-Newton.  Construct with :meth:`create` or :meth:`from_state`."""

    def __init__(self, state: dict):
        if state.get("format") != FORMAT:
            raise ValueError(f"not a Gauss-Newton state: format {state.get('format')!r}, expected {FORMAT!r}")
        self.state = state
        self._index = {e["key"]: e for e in state["evaluations"]}

    # ------------------------------------------------------------------ construction and I/O
    @classmethod
    def create(cls, parameters: Mapping, start: Mapping, measurement, lab=None, **settings) -> "GaussNewton":
        """parameters {name: (lower, upper)}; start {name: value}; measurement: the map's
        (specimen, photo) densities at the photos used (NaN = missing); lab: measured values with
        known noise, {'value': (n,), 'sigma': (n,), 'label': (n,)} (material tests,
        :mod:`capfit.labtests`); settings: any of DEFAULTS."""
        unknown = set(settings) - set(DEFAULTS)
        if unknown:
            raise ValueError(f"unknown Gauss-Newton settings {sorted(unknown)}; allowed {sorted(DEFAULTS)}")
        s = {**DEFAULTS, **settings}
        names = list(parameters)
        if not names:
            raise ValueError("need at least one parameter to calibrate")
        params = []
        for n in names:
            lo, hi = (float(v) for v in parameters[n])
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"parameter {n!r}: bounds must be finite with lower < upper, got ({lo}, {hi})")
            params.append({"name": n, "lower": lo, "upper": hi})
        if set(start) != set(names):
            raise ValueError(f"start must give exactly the parameters {names}, got {sorted(start)}")
        x0 = [float(start[n]) for n in names]
        for p, v in zip(params, x0):
            if not p["lower"] <= v <= p["upper"]:
                raise ValueError(f"start {p['name']}={v} outside the bounds [{p['lower']}, {p['upper']}]")
        if not 0 < s["fd_step"] <= 0.1:
            raise ValueError(f"fd_step must be in (0, 0.1] (fraction of the bound range), got {s['fd_step']}")
        if not s["fd_step"] < s["trust_radius"] <= 1:
            raise ValueError(f"trust_radius must be in (fd_step, 1], got {s['trust_radius']}")
        if not s["chi2_tol"] > 0:
            raise ValueError(f"chi2_tol must be > 0, got {s['chi2_tol']}")
        if s["max_evaluations"] is None:
            s["max_evaluations"] = default_max_evaluations(len(names))
        obs = MapObservable(measurement, offset=s["offset"], scale=s["scale"])   # validates it
        if obs.n <= len(names) + obs.n_nuisance:
            raise ValueError(f"{obs.n} photos cannot determine {len(names)} parameters"
                             + (" and a bias" if obs.offset else ""))
        meas = [[None if not np.isfinite(v) else float(v) for v in row]
                for row in np.atleast_2d(np.asarray(measurement, float))]
        measured = {"map": meas}
        if lab is not None:
            measured["lab"] = KnownNoiseObservable(lab["value"], lab["sigma"]).to_state(lab.get("label"))
        state = {"format": FORMAT, "parameters": params, "start": x0, "settings": s,
                 "measurement": measured, "trust": float(s["trust_radius"]), "centre": None,
                 "batch": None, "pending": [], "evaluations": [], "path": [], "log": [], "done": False,
                 "stopping_reason": None, "rounds": 0}
        opt = cls(state)
        opt._new_batch("start", opt._round(np.array(x0)), predicted=None)
        opt._normalise()
        return opt

    @classmethod
    def from_state(cls, path) -> "GaussNewton":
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
        from ..workflow_io import write_json
        write_json(path, self.state)

    # ------------------------------------------------------------------ public interface
    @property
    def names(self) -> list[str]:
        return [p["name"] for p in self.state["parameters"]]

    @property
    def done(self) -> bool:
        return self.state["done"]

    @property
    def stopping_reason(self):
        return self.state["stopping_reason"]

    @property
    def n_evaluations(self) -> int:
        return len(self.state["evaluations"])

    @property
    def observable(self) -> MapObservable:
        m = np.array([[np.nan if v is None else v for v in row] for row in self.state["measurement"]["map"]], float)
        st = self.state["settings"]
        return MapObservable(m, offset=st["offset"], scale=st["scale"])

    @property
    def lab_observable(self) -> KnownNoiseObservable | None:
        lab = self.state["measurement"].get("lab")
        return None if lab is None else KnownNoiseObservable(lab["value"], lab["sigma"])

    def abandon(self, reason: str) -> None:
        """Stop now (no pending points), e.g. a mesh check without an estimate to check."""
        self.state.update(done=True, stopping_reason=reason, pending=[], batch=None)
        self._log("stop: " + reason)

    def evaluation(self, key: str) -> dict:
        return self._index[key]

    def ask(self) -> list[dict]:
        return [dict(zip(self.names, p)) for p in self.state["pending"]]

    def keys(self) -> list[str]:
        return [point_key(self.names, p) for p in self.state["pending"]]

    def best(self) -> dict | None:
        """The accepted centre (the estimate): {'point', 'key', 'values'}, or None before one."""
        c = self.state["centre"]
        if c is None:
            return None
        e = self._index[point_key(self.names, c["point"])]
        return {"point": dict(zip(self.names, e["point"])), "key": e["key"], "values": e["values"],
                "feasible": True}

    def centre_linearisation(self):
        """(x natural (k,), residual (n,), J natural (n, k)) at the accepted centre, or None."""
        c = self.state["centre"]
        if c is None:
            return None
        r, J = self._linearise(c["point"], c["fd_points"], c.get("back_points"))[:2]
        return np.array(c["point"]), r, J

    def optimum(self):
        """The linearised least-squares optimum (k,) from the accepted centre: the centre plus the full
        box-constrained Gauss-Newton step (natural units), or None before a centre."""
        lin = self.centre_linearisation()
        if lin is None:
            return None
        x, r, J = lin
        lo, hi = self._bounds
        return x + lsq_linear(J, -r, bounds=(lo - x, hi - x), method="bvls").x

    def summary(self, precision=None, level: float = 0.95, systematic=None) -> dict | None:
        """Inference at the estimate (:func:`.inference.summarise`), with the profiled bias;
        systematic (k,): a 95 % allowance for the discretisation error (:mod:`.discretisation`)."""
        from .inference import summarise

        c = self.state["centre"]
        if c is None:
            return None
        r, J, raw, sim0, s2 = self._linearise(c["point"], c["fd_points"], c.get("back_points"))
        lo, hi = self._bounds
        obs, lab = self.observable, self.lab_observable
        # the blocks are in units of their noise: unit variance, the t quantile on the map's dof
        out = summarise(c["point"], r, J, self.names, list(zip(lo, hi)), precision=precision, level=level,
                        n_nuisance=obs.n_nuisance, systematic=systematic, s2=1.0, dof=self._dof(),
                        offset_info=(obs.count, obs._sim(raw), obs.bias(sim0), s2)
                        if obs.offset and not obs.scale else None)
        values = self._index[point_key(self.names, c["point"])]["values"]
        out["residual_variance"], out["chi2"], out["n"] = s2, values["wls"], obs.n
        if lab is not None:
            out["lab"] = {"n": lab.n, "chi2": values["lab_chi2"],
                          "residual": lab.residual(values["lab"]).tolist()}
        out["pure_error_variance"] = obs.pure_error_var
        out["pure_error_dof"] = obs.pure_error_dof
        out["stopping_reason"] = self.stopping_reason
        return out

    def tell(self, results) -> None:
        """Results of the pending points, in the order of :meth:`ask` or as {key: result}: each a dict
        with 'sim' (simulated map at the measurement's photos, g/cm3) and any reported metrics, or
        None / {'status': 'failed', 'reason': ...}."""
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
        n_photo = len(self.state["measurement"]["map"][0])
        for k, p, r in zip(keys, pending, results):
            rec = self._record(k, p, r, n_photo)
            self.state["evaluations"].append(rec)
            self._index[k] = rec
        self.state["pending"] = []
        self.state["rounds"] += 1
        self._advance()
        self._normalise()

    # ------------------------------------------------------------------ internals
    @property
    def _bounds(self):
        P = self.state["parameters"]
        return np.array([p["lower"] for p in P]), np.array([p["upper"] for p in P])

    def _round(self, x) -> np.ndarray:
        lo, hi = self._bounds
        out = []
        for v, a, b in zip(np.asarray(x, float), lo, hi):
            e = math.floor(math.log10(self.state["settings"]["round_rel"] * (b - a)))
            q, digits = 10.0 ** e, max(0, -e)
            out.append(min(max(float(f"{round(v / q) * q:.{digits}f}"), a), b))
        return np.array(out)

    def _log(self, msg: str) -> None:
        self.state["log"].append(f"[{self.n_evaluations}] {msg}")

    def _stop(self, reason: str) -> None:
        s = self.state
        c = s["centre"]
        if (reason.startswith("CONVERGED") and s["settings"]["central_at_estimate"] and c is not None
                and "back_points" not in c):
            # the intervals use central differences at the estimate: the forward difference's
            # O(h) error would otherwise pass for information (e.g. between confounded parameters)
            lo, hi = self._bounds
            back = []
            for j, q in enumerate(c["fd_points"]):
                m = self._round(2 * np.array(c["point"]) - np.array(q))
                back.append(m.tolist() if lo[j] <= m[j] <= hi[j] and m[j] != q[j] else None)
            c["back_points"] = back
            todo = [b for b in back if b is not None and point_key(self.names, b) not in self._index]
            if todo:
                s["batch"] = {"kind": "refine", "reason": reason}
                s["pending"] = todo
                self._log(f"{reason}; central differences at the estimate: {len(todo)} runs")
                return
        s.update(done=True, stopping_reason=reason, pending=[], batch=None)
        self._log("stop: " + reason)

    def _normalise(self) -> None:
        self.state = json.loads(json.dumps(_plain(self.state), allow_nan=False))
        self._index = {e["key"]: e for e in self.state["evaluations"]}

    def _record(self, key, point, result, n_photo) -> dict:
        rec = {"key": key, "point": list(point), "round": self.state["rounds"]}
        if result is None or (isinstance(result, Mapping) and result.get("status") == "failed"):
            reason = "" if result is None else str(result.get("reason", ""))
            return {**rec, "status": "failed", "reason": reason, "values": {}}
        if not isinstance(result, Mapping):
            raise ValueError(f"result for {key}: expected a dict or None, got {type(result).__name__}")
        sim = result.get("sim")
        if sim is None or len(sim) != n_photo or not np.all(np.isfinite(np.asarray(sim, float))):
            raise ValueError(f"result for {key}: 'sim' must be {n_photo} finite simulated densities")
        lab = self.lab_observable
        if lab is not None:
            ls = result.get("lab")
            if ls is None or len(ls) != lab.n or not np.all(np.isfinite(np.asarray(ls, float))):
                raise ValueError(f"result for {key}: 'lab' must be {lab.n} finite simulated test values")
        values = _plain(result)
        obs = self.observable
        res = obs.residual(sim)
        values["wls"] = float(res @ res)
        values["offset"], values["scale"] = obs.nuisance(sim)
        if lab is not None:
            rl = lab.residual(result["lab"])
            values["lab_chi2"] = float(rl @ rl)
        return {**rec, "status": "ok", "reason": "", "values": values}

    def _fd_points(self, x) -> list[list[float]]:
        lo, hi = self._bounds
        h = self.state["settings"]["fd_step"] * (hi - lo)
        pts = []
        for j in range(len(x)):
            p = np.array(x, float)
            p[j] = p[j] + h[j] if p[j] + h[j] <= hi[j] else p[j] - h[j]
            pts.append(self._round(p).tolist())
        return pts

    def _new_batch(self, kind, x, predicted) -> None:
        x = self._round(x)
        fd = self._fd_points(x)
        pts = [x.tolist()] + fd
        todo, seen = [], set()
        for p in pts:
            k = point_key(self.names, p)
            if k not in self._index and k not in seen:
                todo.append(p)
                seen.add(k)
        s = self.state
        if todo and self.n_evaluations + len(todo) > s["settings"]["max_evaluations"]:
            self._stop(f"MAXEVAL: the next step needs {len(todo)} evaluations, "
                       f"{s['settings']['max_evaluations'] - self.n_evaluations} of "
                       f"max_evaluations={s['settings']['max_evaluations']} remain (not converged)")
            return
        s["batch"] = {"kind": kind, "point": x.tolist(), "fd_points": fd, "predicted": predicted}
        s["pending"] = todo
        if not todo:            # all known (revisited point): decide at once
            self._advance()

    def _column(self, field, point, q, j, back):
        """Difference quotient of evaluation field ('sim' or 'lab') along parameter j."""
        names = self.names
        f0 = np.array(self._index[point_key(names, point)]["values"][field], float)
        fq = np.array(self._index[point_key(names, q)]["values"][field], float)
        e = self._index.get(point_key(names, back)) if back else None
        if e is not None and e["status"] == "ok":      # central difference
            return (fq - np.array(e["values"][field], float)) / (q[j] - back[j])
        return (fq - f0) / (q[j] - point[j])

    def _linearise(self, point, fd_points, back_points=None):
        """At point: the stacked residual (n,) and its Jacobian (n, k) (natural units), each block in
        units of its noise -- the map's weighted residuals divided by the map's residual standard
        deviation s at point (s^2 = wls / dof), the lab tests' by their sigma -- the raw map
        sensitivities (P, k), the simulated map (P,) and s^2."""
        obs, lab = self.observable, self.lab_observable
        names = self.names
        e0 = self._index[point_key(names, point)]["values"]
        sim0 = np.array(e0["sim"], float)
        backs = back_points or [None] * len(fd_points)
        raw = np.column_stack([self._column("sim", point, q, j, backs[j]) for j, q in enumerate(fd_points)])
        s2 = e0["wls"] / self._dof()
        s = math.sqrt(s2) if s2 > 0 else 1.0
        r, J = obs.residual(sim0) / s, obs.jacobian(raw, sim0) / s
        if lab is not None:
            dl = np.column_stack([self._column("lab", point, q, j, backs[j]) for j, q in enumerate(fd_points)])
            r = np.concatenate([r, lab.residual(e0["lab"])])
            J = np.vstack([J, lab.jacobian(dl)])
        return r, J, raw, sim0, s2

    def _merit(self, values, s2) -> float:
        """The weighted least-squares merit of an evaluation with the map's variance s2 of a centre."""
        return values["wls"] / s2 + values.get("lab_chi2", 0.0)

    def _dof(self) -> int:
        obs = self.observable
        return obs.n - len(self.names) - obs.n_nuisance

    def _advance(self) -> None:
        s = self.state
        b = s["batch"]
        names = self.names
        if b["kind"] == "refine":
            return self._stop(b["reason"])
        evs = [self._index[point_key(names, p)] for p in [b["point"]] + b["fd_points"]]
        if evs[0]["status"] != "ok":
            if b["kind"] == "start":
                return self._stop(f"the start point's FE run failed: {evs[0]['reason']}")
            return self._reject(b, f"FE run failed: {evs[0]['reason']}")
        for j, e in enumerate(evs[1:]):
            if e["status"] != "ok":
                # one retry on the other side of the point
                lo, hi = self._bounds
                q = np.array(b["fd_points"][j], float)
                mirrored = self._round(2 * np.array(b["point"]) - q)
                if mirrored[j] != q[j] and lo[j] <= mirrored[j] <= hi[j] and not b.get(f"retried_{j}"):
                    b["fd_points"][j] = mirrored.tolist()
                    b[f"retried_{j}"] = True
                    self._log(f"difference point of {names[j]} failed ({e['reason']}); trying the other side")
                    k = point_key(names, mirrored)
                    s["pending"] = [] if k in self._index else [mirrored.tolist()]
                    return None if s["pending"] else self._advance()
                if b["kind"] == "start":
                    return self._stop(f"no sensitivity of {names[j]} at the start: difference runs failed")
                return self._reject(b, f"difference runs of {names[j]} failed")
        chi2 = evs[0]["values"]["wls"]
        if b["kind"] == "candidate":
            c = s["centre"]
            vc = self._index[point_key(names, c["point"])]["values"]
            s2 = vc["wls"] / self._dof()
            chi2_c, chi2 = self._merit(vc, s2), self._merit(evs[0]["values"], s2)
            if not chi2 < chi2_c:
                return self._reject(b, f"chi2 {chi2:.6g} >= {chi2_c:.6g} (in units of the centre's variances)")
            rho = (chi2_c - chi2) / b["predicted"] if b["predicted"] else 1.0
            lo, hi = self._bounds
            step = np.max(np.abs((np.array(b["point"]) - c["point"]) / (hi - lo)))
            if rho < 0.25:
                s["trust"] = max(0.5 * step, s["settings"]["fd_step"])
            elif rho > 0.75 and step >= 0.9 * s["trust"]:
                s["trust"] = min(2 * s["trust"], 1.0)
            self._log(f"accepted {dict(zip(names, b['point']))}: chi2 {chi2_c:.6g} -> {chi2:.6g}, "
                      f"rho {rho:.3f}, trust {s['trust']:.4g}")
        else:
            self._log(f"start {dict(zip(names, b['point']))}: chi2 {chi2:.6g}")
        s["centre"] = {"point": b["point"], "fd_points": b["fd_points"]}
        s["path"].append({"point": b["point"], "chi2": chi2, "trust": s["trust"]})
        self._propose()

    def _reject(self, b, why) -> None:
        s = self.state
        lo, hi = self._bounds
        step = np.max(np.abs((np.array(b["point"]) - s["centre"]["point"]) / (hi - lo)))
        s["trust"] = 0.25 * step
        self._log(f"rejected {dict(zip(self.names, b['point']))} ({why}); trust {s['trust']:.4g}")
        if b["predicted"] is not None and b["predicted"] < 1.0:
            # the linear model promised less than one residual variance and the FE disagreed:
            # the remaining improvement is below what the data resolve
            return self._stop(f"CONVERGED: the rejected step had promised a chi2 decrease of only "
                              f"{b['predicted']:.3g} residual variances")
        if s["trust"] < s["settings"]["fd_step"]:
            return self._stop("NO_DECREASE: no lower chi2 within the finite-difference resolution "
                              "(the estimate is the last accepted point)")
        self._propose()

    def _propose(self) -> None:
        s = self.state
        lo, hi = self._bounds
        span = hi - lo
        x, r, J = self.centre_linearisation()
        u = (x - lo) / span
        Jc = J * span
        chi2 = float(r @ r)       # in units of the residual variances (see _linearise)
        full = lsq_linear(Jc, -r, bounds=(-u, 1 - u), method="bvls").x
        pred_full = chi2 - float(np.sum((r + Jc @ full) ** 2))
        if pred_full <= s["settings"]["chi2_tol"]:
            return self._stop(f"CONVERGED: the Gauss-Newton step predicts a chi2 decrease of "
                              f"{pred_full:.3g} residual variances (< chi2_tol={s['settings']['chi2_tol']})")
        t = s["trust"]
        d = lsq_linear(Jc, -r, bounds=(np.maximum(-u, -t), np.minimum(1 - u, t)), method="bvls").x
        cand = self._round(x + d * span)
        if np.array_equal(cand, x):
            return self._stop("CONVERGED: the step is below the point resolution")
        da = (cand - x) / span
        predicted = chi2 - float(np.sum((r + Jc @ da) ** 2))
        self._new_batch("candidate", cand, predicted)
