"""Trust-region Gauss-Newton search on finite-difference and secant sensitivities, as ask/tell.

The start is evaluated with its k forward-difference neighbours (k + 1 FE runs that can run
in parallel).  From the accepted centre x with residuals r and sensitivities J (coded units
u = (x - lower) / (upper - lower)), the candidate is the box-constrained linear least-squares
step

    min ||r + J d||^2   subject to  bounds and  |d|_inf <= Delta

(scipy.optimize.lsq_linear; a trust region of half-width Delta, i.e. Levenberg-Marquardt
behaviour without a damping parameter to tune).  Each candidate is one FE run.  A candidate
whose chi^2 is lower is accepted, and the sensitivities are carried to it by Broyden's secant
update (no new difference runs); the trust region grows when the linear model predicted the
decrease well (rho > 0.75) and the step reached its boundary.  A candidate that does not
decrease chi^2 is rejected, the region shrinks to a quarter of its step, and secant
sensitivities are replaced by forward differences at the centre before the next try; so are
they after MAX_SECANT_STEPS updates (a column stays stale while its parameter does not move).

Stopping (noise-scaled, never a raw objective difference): the full Gauss-Newton step from
the centre predicts a chi^2 decrease below ``chi2_tol`` residual variances, i.e. the estimate
is within about sqrt(chi2_tol) standard errors of the least-squares optimum, or a step promised
and gained less than one residual variance (below what the data and the FE map's roughness
resolve), or a rejected step had promised less than one.  Before that is
believed, the sensitivities at the centre are recomputed by central differences
(``central_at_estimate``: the k forward and k backward neighbours, reusing any already run),
unless the centre is one step from central differences whose gain was below resolution
(:func:`below_resolution`), or two steps with the second promising less than one residual
variance (their secant update stands for new ones there);
if the step they predict is still larger than chi2_tol it is taken as one last candidate,
and the search stops CONVERGED with the covariance resting on central differences.  Otherwise: the trust region
has shrunk below the finite-difference step (NO_DECREASE), or the next batch would pass
``max_evaluations`` (MAXEVAL).  The estimate is always the accepted centre.

``sensitivities`` at create (e.g. the coarse mesh's at its estimate, for the mesh check's
second search) replace the start's difference runs: the start is then a single run.  With
``central_at_estimate`` and ``confirm_convergence`` off (the mesh check's first, coarse search)
the search stops on its secant sensitivities.
"""
from __future__ import annotations

import json
import math
from collections.abc import Mapping

import numpy as np
from scipy.optimize import lsq_linear

from ..rsm.strategy import StateOptimiser, point_key
from ..workflow_io import to_builtins
from .observables import KnownNoiseObservable, MapObservable
from .profile_check import ProfileChecks, widen

__all__ = ["GaussNewton", "DEFAULTS", "FORMAT", "default_max_evaluations"]

FORMAT = "capfit.gauss_newton.state/1"
DEFAULTS = {"fd_step": 0.01, "trust_radius": 0.25, "chi2_tol": 0.01, "max_evaluations": None,
            "round_rel": 1e-6, "offset": True, "scale": True, "central_at_estimate": True,
            "confirm_convergence": True, "start_central": False, "curvature_probe": True,
            "profile_checks": 3}


#: measured blocks with a stated noise beside the map: material tests, press records
KNOWN = ("lab", "press")
#: largest predicted chi2 decrease (residual variances; about 2 standard errors from the optimum) of
#: the step from central differences that ends the search when the FE confirms it, or when it gains
#: less than one residual variance (:func:`below_resolution`)
ONE_STEP_MAX = 4.0
#: sensitivities as accurate as central differences (three-point: one parameter, :func:`three_point_slope`)
SECOND_ORDER = ("central", "three-point")
#: secant updates after which the sensitivities are measured again by forward differences
MAX_SECANT_STEPS = 3
#: secant steps from central differences after which their update still stands for new ones at an
#: estimate whose last step promised less than one residual variance (:meth:`GaussNewton._near_central`)
SECANT_NEAR_CENTRAL = 2


def below_resolution(promised: float, gained: float, after_central: bool) -> bool:
    """A step whose chi2 gain is below what the data resolve (one residual variance, about the FE
    outputs' roughness at the difference step): it promised less than one too, or it was taken on
    central differences and promised at most ONE_STEP_MAX (the linear model, as good as the data make
    it, put the optimum within about two standard errors, and the FE found less than one to gain:
    the virtual labs' searches spent 10 to 13 more runs there to gain 0.4 residual variances)."""
    return gained < 1.0 and (promised < 1.0 or (after_central and promised <= ONE_STEP_MAX))


def default_max_evaluations(k: int) -> int:
    """Eight steps of k + 1 runs (the search's; the profile checks get their own, see create)."""
    return 8 * (k + 1)


def three_point_slope(x, f) -> tuple[np.ndarray, str]:
    """The slope at x[2] of f along one parameter, from runs at x = (start, start + h, end of a
    step) with values f (3 arrays of one shape): the derivative of their interpolating quadratic,
    f[x2, x0] + f[x2, x1] - f[x0, x1] (error f''' (x2 - x0)(x2 - x1) / 6: second order, where the
    secant's, Broyden's update in one dimension, is f'' (x2 - x0) / 2), where x2 lies at least h / 2
    from both others; nearer one of them the secant to the farther (first order, its spacing at
    least h / 2: a quotient over a shorter one would magnify the FE outputs' roughness).
    Returns (slope, 'three-point' | 'secant')."""
    x0, x1, x2 = (float(v) for v in x)
    f0, f1, f2 = (np.asarray(v, float) for v in f)
    h = abs(x1 - x0)
    if min(abs(x2 - x0), abs(x2 - x1)) >= 0.5 * h:
        return (f2 - f0) / (x2 - x0) + (f2 - f1) / (x2 - x1) - (f1 - f0) / (x1 - x0), "three-point"
    far, f_far = (x0, f0) if abs(x2 - x0) > abs(x2 - x1) else (x1, f1)
    return (f2 - f_far) / (x2 - far), "secant"


class GaussNewton(ProfileChecks, StateOptimiser):
    """Ask/tell trust-region Gauss-Newton.  Construct with :meth:`create` or :meth:`from_state`."""

    def __init__(self, state: dict):
        if state.get("format") != FORMAT:
            raise ValueError(f"not a Gauss-Newton state: format {state.get('format')!r}, expected {FORMAT!r}")
        self._adopt(state)
        #: {name: value} -> the material tests simulated there, or None: the profile checks evaluate the
        #: lab block exactly with it (set by the caller; not part of the state)
        self.lab_model = None

    # ------------------------------------------------------------------ construction and I/O
    @classmethod
    def create(cls, parameters: Mapping, start: Mapping, measurement, lab=None, press=None, sensitivities=None,
               **settings) -> "GaussNewton":
        """parameters {name: (lower, upper)}; start {name: value}; measurement: the map's
        (specimen, photo) densities at the photos used (NaN = missing); lab: measured values with
        known noise, {'value': (n,), 'sigma': (n,), 'label': (n,)} (material tests,
        :mod:`capfit.labtests`); press: the same for a press record (:mod:`capfit.press`);
        sensitivities: {'sim': (P, k), 'lab': (n, k), 'press': (m, k)} d/dx at the start
        (natural units) to start from instead of difference runs; settings: any of DEFAULTS."""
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
        checks = s["profile_checks"]
        if (isinstance(checks, bool) or not isinstance(checks, (int, float)) or not float(checks).is_integer()
                or not 0 <= checks <= 6):
            raise ValueError(f"profile_checks must be a whole number of rounds in [0, 6], got {checks!r}")
        s["profile_checks"] = int(checks)
        # the default budget is the search's; the profile checks' rounds get 2k runs each on top, so
        # that a search which used most of it still has its interval ends checked (a budget given
        # explicitly is the whole)
        check_allowance = 2 * len(names) * s["profile_checks"] if s["max_evaluations"] is None else 0
        if s["max_evaluations"] is None:
            s["max_evaluations"] = default_max_evaluations(len(names))
        obs = MapObservable(measurement, offset=s["offset"], scale=s["scale"])   # validates it
        if obs.n <= len(names) + obs.n_nuisance:
            raise ValueError(f"{obs.n} photos cannot determine {len(names)} parameters"
                             + (" and a bias" if obs.offset else ""))
        meas = [[None if not np.isfinite(v) else float(v) for v in row]
                for row in np.atleast_2d(np.asarray(measurement, float))]
        measured = {"map": meas}
        for name, block in (("lab", lab), ("press", press)):
            if block is not None:
                measured[name] = KnownNoiseObservable(block["value"], block["sigma"]).to_state(block.get("label"))
        state = {"format": FORMAT, "parameters": params, "start": x0, "settings": s,
                 "measurement": measured, "trust": float(s["trust_radius"]), "centre": None,
                 "batch": None, "pending": [], "evaluations": [], "path": [], "log": [], "done": False,
                 "stopping_reason": None, "rounds": 0, "check_allowance": check_allowance}
        opt = cls(state)
        if sensitivities is not None:
            sens = {"sim": np.asarray(sensitivities["sim"], float).reshape(len(meas[0]), len(names)).tolist()}
            for name in KNOWN:
                if name in measured:
                    sens[name] = np.asarray(sensitivities[name], float).reshape(
                        len(measured[name]["value"]), len(names)).tolist()
            state["inherited"] = sens
        opt._start(opt._round(np.array(x0)))
        opt._normalise()
        return opt

    # ------------------------------------------------------------------ public interface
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

    def known_observables(self) -> dict:
        """{block name: KnownNoiseObservable} of the measured blocks with a stated noise, in KNOWN order."""
        m = self.state["measurement"]
        return {n: KnownNoiseObservable(m[n]["value"], m[n]["sigma"]) for n in KNOWN if n in m}

    def abandon(self, reason: str) -> None:
        """Stop now (no pending points), e.g. a mesh check without an estimate to check."""
        self.state.update(done=True, stopping_reason=reason, pending=[], batch=None)
        self._log("stop: " + reason)

    def evaluation_at(self, point: Mapping) -> dict | None:
        """The evaluation record at ``point`` ({name: value}), or None where none was made."""
        return self._ev([point[n] for n in self.names])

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
        r, J = self._linearise()[:2]
        return np.array(c["point"]), r, J

    def centre_residual(self, fields: Mapping | None = None) -> np.ndarray | None:
        """The stacked residual (n,) at the accepted centre in its noise units (the rows of
        :meth:`centre_linearisation`), with the FE fields of ``fields`` ({'sim': (P,), 'press': ...},
        e.g. the same point on another mesh) in place of the centre's own; None before a centre."""
        c = self.state["centre"]
        if c is None:
            return None
        e0 = self._ev(c["point"])["values"]
        return self._stacked({**e0, **(fields or {})}, self._map_sd(e0)[1])

    def sensitivities(self) -> dict | None:
        """The raw sensitivities at the centre, {'sim': (P, k), 'lab': (n, k)} (natural units), and
        how they were obtained ('kind': forward, central, three-point (one parameter), secant or inherited)."""
        c = self.state["centre"]
        return None if c is None else {**c["sens"], "kind": c["kind"]}

    def optimum(self):
        """The linearised least-squares optimum (k,) from the accepted centre: the centre plus the full
        box-constrained Gauss-Newton step (natural units), or None before a centre."""
        lin = self.centre_linearisation()
        if lin is None:
            return None
        x, r, J = lin
        lo, hi = self._bounds
        return x + lsq_linear(J, -r, bounds=(lo - x, hi - x), method="bvls").x

    def summary(self, precision=None, level: float = 0.95, systematic=None, lab_model=None) -> dict | None:
        """Inference at the estimate (:func:`.inference.summarise`), with the profiled bias and
        profile-likelihood intervals (:mod:`.profile`); systematic (k,): a 95 % allowance for the
        discretisation error (:mod:`.discretisation`); lab_model: {name: value} -> the material
        tests simulated there (n,), or None where they cannot be: the profiles then evaluate the
        tests exactly (without it they are linearised with the FE blocks)."""
        from .inference import summarise

        c = self.state["centre"]
        if c is None:
            return None
        r, J, raw, sim0, s2 = self._linearise()
        lo, hi = self._bounds
        obs = self.observable
        # the blocks are in units of their noise: unit variance, the t quantile on the map's dof
        out = summarise(c["point"], r, J, self.names, list(zip(lo, hi)), precision=precision, level=level,
                        n_nuisance=obs.n_nuisance, systematic=systematic, s2=1.0, dof=self._dof(),
                        offset_info=(obs.count, obs._sim(raw), obs.bias(sim0), s2)
                        if obs.offset and not obs.scale else None,
                        profile=self._profile(c["point"], r, J, lab_model))
        if obs.scale and "offset" not in out:
            # the affine bias b + c f at the estimate (profiled, no standard error of its own)
            b, c_scale = obs.nuisance(sim0)
            out["offset"] = {"value": b, "scale": c_scale, "se": None}
        values = self._index[point_key(self.names, c["point"])]["values"]
        out["residual_variance"], out["chi2"], out["n"] = s2, values["wls"], obs.n
        for name, block in self.known_observables().items():
            out[name] = {"n": block.n, "chi2": values[f"{name}_chi2"],
                         "residual": block.residual(values[name]).tolist()}
        out["pure_error_variance"] = obs.pure_error_var
        out["pure_error_dof"] = obs.pure_error_dof
        # each block's share of the information along each determined combination: which data
        # determine it (a lab test whose path ends on the shear line at both ends of a valley adds none)
        rows = self._block_rows()
        for combo in out.get("determined", []):
            cvec = np.array([combo["coefficients"][n] for n in self.names], float)
            total = float(np.sum((J @ cvec) ** 2))
            combo["information_share"] = {b: float(np.sum((J[sl] @ cvec) ** 2)) / total if total > 0 else 0.0
                                          for b, sl in rows.items()}
        out["stopping_reason"] = self.stopping_reason
        out["sensitivities"] = c["kind"]
        return out

    def _profile(self, x, r, J, lab_model):
        """The profile-likelihood callable of :func:`.inference.summarise` at the centre x."""
        from .profile import profile_intervals

        lo, hi = self._bounds
        rows, exact, sensitive = self._exact_block(r.size, J, lab_model)
        J, curvature = self._profile_model(x, r, J)
        if curvature is not None:
            curvature = (curvature[0], curvature[1][rows], curvature[2])

        def run(threshold, wald_half):
            out = profile_intervals(np.asarray(x, float), r[rows], J[rows], list(zip(lo, hi)), threshold,
                                    np.asarray(wald_half, float), J, exact=exact, curvature=curvature,
                                    exact_sensitive=sensitive)
            out = widen(out, self._check_rays(threshold, lab_model), x, lo, hi)
            return self._refute_lower(out)
        return run

    def _exact_block(self, n, J, lab_model):
        """(rows (n,) bool: the stacked rows expanded, exact: theta -> the lab block's residual or
        None, sensitive (k,) bool or None): the material tests evaluated exactly with lab_model
        (all rows expanded without it)."""
        blocks = self.known_observables()
        rows = np.ones(n, bool)
        if lab_model is None or "lab" not in blocks:
            return rows, None, None
        rows[self._block_rows()["lab"]] = False
        lab, names = blocks["lab"], self.names

        def exact(theta):
            sim = lab_model(dict(zip(names, (float(v) for v in theta))))
            return None if sim is None else lab.residual(sim)
        return rows, exact, np.any(J[~rows] != 0.0, axis=0)

    def _profile_model(self, x, r, J):
        """(J', curvature): the stacked Jacobian with the probe's slope along the least determined
        direction g, and the probe's curvature (g, c (n,), a), or (J, None) without a probe."""
        curvature = self._curvature(x, r)
        if curvature is None:
            return J, None
        g, slope, c, a = curvature
        # the probe's central difference replaces the Jacobian's slope along the least determined
        # direction: over its 2a it sees past the FE outputs' roughness at the difference step
        # (the map and forces move by a fraction of chi2 at 1 % of the bounds; along the valley
        # that roughness is all the finite differences see)
        lo, hi = self._bounds
        span = hi - lo
        return J + np.outer(slope - J @ (g * span * span), g), (g, c, a)

    def _curvature(self, x, r):
        """(g (k,), b (n,), c (n,), a) from the probe runs: along the least determined direction the
        stacked residual is r + b t + c t^2 / 2 (t = g . d, d natural units, t the distance along it in
        coded units), measured at t = +-a; None without probe runs."""
        probe = self.state["centre"].get("probe")
        if probe is None:
            return None
        evs = [self._ev(q) for q in probe["points"]]
        if any(e is None or e["status"] != "ok" for e in evs):
            return None
        lo, hi = self._bounds
        span = hi - lo
        sd = math.sqrt(self._ev(self.state["centre"]["point"])["values"]["wls"] / self._dof())
        # the distances actually stepped (the points are rounded)
        w = np.array(probe["direction"], float)
        t = [float(w @ ((np.array(e["point"]) - x) / span)) for e in evs]
        rp, rm = (self._stacked(e["values"], sd) for e in evs)
        # the second divided difference on the (possibly unequal) steps: t[0] > 0 > t[1], or both on one side
        c = 2.0 * ((rp - r) / t[0] - (rm - r) / t[1]) / (t[0] - t[1])
        b = (rp - r) / t[0] - 0.5 * c * t[0]       # the slope at t = 0 of the parabola through the three
        # the parabola is measured out to the nearer probe on both sides, or to the farther on one
        reach = min(abs(t[0]), abs(t[1])) if t[0] * t[1] < 0 else max(abs(t[0]), abs(t[1]))
        return w / span, b, c, reach

    def tell(self, results) -> None:
        """Results of the pending points, in the order of :meth:`ask` or as {key: result}: each a dict
        with 'sim' (simulated map at the measurement's photos, g/cm3) and any reported metrics, or
        None / {'status': 'failed', 'reason': ...}."""
        keys, pending, results = self._pending_results(results)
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
    def _log(self, msg: str) -> None:
        self.state["log"].append(f"[{self.n_evaluations}] {msg}")

    def _normalise(self) -> None:
        self.state = json.loads(json.dumps(to_builtins(self.state, nonfinite_to_none=True), allow_nan=False))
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
        known = self.known_observables()
        for name, block in known.items():
            ls = result.get(name)
            if ls is None or len(ls) != block.n or not np.all(np.isfinite(np.asarray(ls, float))):
                raise ValueError(f"result for {key}: {name!r} must be {block.n} finite simulated values")
        values = to_builtins(result, nonfinite_to_none=True)
        obs = self.observable
        res = obs.residual(sim)
        values["wls"] = float(res @ res)
        values["offset"], values["scale"] = obs.nuisance(sim)
        for name, block in known.items():
            rl = block.residual(result[name])
            values[f"{name}_chi2"] = float(rl @ rl)
        return {**rec, "status": "ok", "reason": "", "values": values}

    def _ev(self, point) -> dict | None:
        return self._index.get(point_key(self.names, point))

    def _fields(self, point) -> dict:
        v = self._ev(point)["values"]
        out = {"sim": np.array(v["sim"], float)}
        for name in KNOWN:
            if name in self.state["measurement"]:
                out[name] = np.array(v[name], float)
        return out

    def _dof(self) -> int:
        obs = self.observable
        return obs.n - len(self.names) - obs.n_nuisance

    def _merit(self, values, s2) -> float:
        """The weighted least-squares merit of an evaluation with the map's variance s2 of a centre."""
        return values["wls"] / s2 + sum(values.get(f"{n}_chi2", 0.0) for n in KNOWN)

    def _linearise(self):
        """At the centre: the stacked residual (n,) and its Jacobian (n, k) (natural units), each block
        in units of its noise -- the map's weighted residuals divided by the map's residual standard
        deviation s (s^2 = wls / dof), the lab tests' by their sigma -- the raw map sensitivities
        (P, k), the simulated map (P,) and s^2."""
        c = self.state["centre"]
        obs = self.observable
        e0 = self._ev(c["point"])["values"]
        sim0 = np.array(e0["sim"], float)
        raw = np.array(c["sens"]["sim"], float)
        s2, sd = self._map_sd(e0)
        J = obs.jacobian(raw, sim0) / sd
        for name, block in self.known_observables().items():
            J = np.vstack([J, block.jacobian(np.array(c["sens"][name], float))])
        return self._stacked(e0, sd), J, raw, sim0, s2

    def _map_sd(self, values) -> tuple[float, float]:
        """The map's residual variance s^2 = wls / dof of an evaluation's values, and s (1 where 0)."""
        s2 = values["wls"] / self._dof()
        return s2, math.sqrt(s2) if s2 > 0 else 1.0

    def _block_rows(self) -> dict:
        """{block name: slice} of the stacked residual's rows (:meth:`_stacked`): 'map', then the known
        blocks in KNOWN order."""
        rows, at = {"map": slice(0, self.observable.n)}, self.observable.n
        for name, block in self.known_observables().items():
            rows[name] = slice(at, at + block.n)
            at += block.n
        return rows

    def _stacked(self, values, sd) -> np.ndarray:
        """An evaluation's stacked residual (n,): the map's weighted residuals over sd, then the known
        blocks' in units of their sigma."""
        r = self.observable.residual(np.array(values["sim"], float)) / sd
        for name, block in self.known_observables().items():
            r = np.concatenate([r, block.residual(values[name])])
        return r

    # ---- batches: start, candidate, jacobian (forward differences), refine (central differences)
    def _offsets(self, x, sign=1.0) -> list[list[float] | None]:
        """The difference points of x: x + sign h e_j (h = fd_step of the bound range), turned to the
        other side at a bound; None where neither side fits."""
        lo, hi = self._bounds
        h = self.state["settings"]["fd_step"] * (hi - lo)
        pts = []
        for j in range(len(x)):
            p = np.array(x, float)
            for cand in (p[j] + sign * h[j], p[j] - sign * h[j]):
                if lo[j] <= cand <= hi[j]:
                    p[j] = cand
                    break
            q = self._round(p)
            pts.append(q.tolist() if q[j] != x[j] else None)
        return pts

    def _submit(self, batch: dict, points) -> None:
        """Queue the batch's points not evaluated yet; decide at once when there are none."""
        s = self.state
        todo, seen = [], set()
        for p in points:
            if p is None:
                continue
            k = point_key(self.names, p)
            if k not in self._index and k not in seen:
                todo.append(list(p))
                seen.add(k)
        if todo and self.n_evaluations + len(todo) > s["settings"]["max_evaluations"]:
            left = s["settings"]["max_evaluations"] - self.n_evaluations
            return self._stop(f"MAXEVAL: the next batch needs {len(todo)} evaluations, {left} of "
                              f"max_evaluations={s['settings']['max_evaluations']} remain (not converged)")
        s["batch"], s["pending"] = batch, todo
        if not todo:
            self._advance()

    def _start(self, x) -> None:
        fd = None if "inherited" in self.state else self._offsets(x)
        back = None
        batch = {"kind": "start", "point": x.tolist(), "fd_points": fd}
        if fd is not None and self.state["settings"]["start_central"]:
            if len(x) == 1 and fd[0] is not None:
                # one parameter: the start, its forward difference and the step's run are three points
                # on a line, whose quadratic gives the slope at the step's end to second order
                # (:func:`three_point_slope`); a backward run would add nothing the step does not
                batch["one_step"] = True
            else:
                back = [b if b is not None and f is not None and b != f else None
                        for f, b in zip(fd, self._offsets(x, -1.0))]
        batch["back_points"] = back
        self._submit(batch, [x.tolist()] + (fd or []) + (back or []))

    def _jacobian(self, why: str, central: bool, then_stop: str | None = None) -> None:
        """Measure the sensitivities at the centre: forward, or central differences (a refine batch,
        which stops the search with reason ``then_stop`` when given)."""
        c = self.state["centre"]
        x = np.array(c["point"])
        fwd = self._offsets(x)
        back = self._offsets(x, -1.0) if central else [None] * len(fwd)
        # central differences need the two sides distinct
        back = [b if b is not None and f is not None and b != f else None for f, b in zip(fwd, back)]
        batch = {"kind": "refine" if central else "jacobian", "point": c["point"], "fd_points": fwd,
                 "back_points": back}
        if then_stop:
            batch["then_stop"] = then_stop
            self._log(f"{why}; central differences at the estimate")
        else:
            self._log(f"{why}: {'central' if central else 'forward'} differences at the centre")
        self._submit(batch, fwd + back)

    def _difference_sens(self, x, fwd, back):
        """Sensitivities from evaluated difference points (central where both sides are ok), or the
        index of a parameter without any."""
        f0 = self._fields(x)
        cols = {k: [] for k in f0}
        for j in range(len(x)):
            ok = [q for q in (fwd[j], back[j] if back else None)
                  if q is not None and (e := self._ev(q)) is not None and e["status"] == "ok"]
            if not ok:
                return j
            if len(ok) == 2:
                fa, fb = self._fields(ok[0]), self._fields(ok[1])
                for k in cols:
                    cols[k].append((fa[k] - fb[k]) / (ok[0][j] - ok[1][j]))
            else:
                fa = self._fields(ok[0])
                for k in cols:
                    cols[k].append((fa[k] - f0[k]) / (ok[0][j] - x[j]))
        return {k: np.column_stack(v).tolist() for k, v in cols.items()}

    def _secant(self, c, x_new) -> dict:
        """Broyden's update of the centre's sensitivities to x_new (coded inner product)."""
        lo, hi = self._bounds
        span = hi - lo
        x0 = np.array(c["point"])
        du = (np.asarray(x_new) - x0) / span
        f0, f1 = self._fields(x0), self._fields(x_new)
        out = {}
        for k in f0:
            S = np.array(c["sens"][k], float) * span           # d f / d u
            S = S + np.outer(f1[k] - f0[k] - S @ du, du) / float(du @ du)
            out[k] = (S / span).tolist()
        return out

    def _advance(self) -> None:
        s = self.state
        b = s["batch"]
        names = self.names
        x = np.array(b["point"], float)
        e0 = self._ev(b["point"])
        if b["kind"] == "probe":
            return self._after_probe(b)
        if b["kind"] == "profile_check":
            return self._after_check(b)
        if b["kind"] == "start":
            if e0["status"] != "ok":
                return self._stop(f"the start point's FE run failed: {e0['reason']}")
            if b["fd_points"] is None:
                sens, kind = s["inherited"], "inherited"
            else:
                back = b.get("back_points")
                sens = self._difference_sens(x, b["fd_points"], back)
                kind = "central" if back is not None else "forward"
                if isinstance(sens, int):
                    if self._retry(b, sens):
                        return None
                    return self._stop(f"no sensitivity of {names[sens]} at the start: difference runs failed")
            s["centre"] = {"point": b["point"], "sens": sens, "kind": kind}
            if b.get("one_step"):
                s["centre"]["difference_point"] = b["fd_points"][0]
            self._log(f"start {dict(zip(names, b['point']))}: wls {e0['values']['wls']:.6g}"
                      + (" (central differences)" if kind == "central" else ""))
        elif b["kind"] in ("jacobian", "refine"):
            sens = self._difference_sens(x, b["fd_points"], b["back_points"])
            if isinstance(sens, int):
                if self._retry(b, sens):
                    return None
                return self._stop(f"no sensitivity of {names[sens]} at the estimate: difference runs failed")
            s["centre"].update(sens=sens, kind="central" if b["kind"] == "refine" else "forward")
        else:   # candidate
            c = s["centre"]
            if e0["status"] != "ok":
                return self._reject(b, f"FE run failed: {e0['reason']}")
            m_c, (m,) = self._merits_in_centre_units([e0["values"]])
            if not m < m_c:
                return self._reject(b, f"chi2 {m:.6g} >= {m_c:.6g} (in units of the centre's variances)")
            rho = (m_c - m) / b["predicted"] if b["predicted"] else 1.0
            lo, hi = self._bounds
            step = np.max(np.abs((x - c["point"]) / (hi - lo)))
            if rho < 0.25:
                s["trust"] = max(0.5 * step, s["settings"]["fd_step"])
            elif rho > 0.75 and step >= 0.9 * s["trust"]:
                s["trust"] = min(2 * s["trust"], 1.0)
            age = c.get("age", 0) + 1 if c["kind"] in ("secant", "inherited") else 1
            after_central = c["kind"] == "central"
            self._move_centre(b["point"], age, f": chi2 {m_c:.6g} -> {m:.6g}, rho {rho:.3f}, trust {s['trust']:.4g}",
                              promised=b["predicted"], gained=m_c - m)
            if b.get("one_step") and c["kind"] == "forward" and c.get("difference_point") is not None:
                self._three_point_centre(c)
        self._record_path()
        if b["kind"] == "refine" and b.get("then_stop"):
            return self._polish(b["then_stop"])
        if b["kind"] == "start" and (s["centre"]["kind"] == "central" or b.get("one_step")):
            return self._propose(one_step=True)
        if b["kind"] == "candidate" and b.get("final"):
            return self._stop(b["final"])
        if b["kind"] == "candidate" and b.get("one_step") and (
                below_resolution(b["predicted"], m_c - m, after_central)
                or (b["predicted"] <= ONE_STEP_MAX and 0.5 <= rho <= 2.0)):
            # a start close to the optimum (a coarse mesh's estimate): one step on central
            # differences that the FE confirmed is the one-step estimator; its sensitivities are the
            # start's, carried along the step by the secant update (one parameter: the three runs' slope)
            on = ("central differences" if c["kind"] == "central"
                  else "the start's forward difference (one parameter: the slope at the step's end from the three runs)")
            return self._stop(f"CONVERGED: one Gauss-Newton step on {on} from the start "
                              f"(promised {b['predicted']:.3g}, gained {m_c - m:.3g} residual variances)")
        c = s["centre"]
        if b["kind"] == "candidate" and c["kind"] == "secant" and c["age"] >= MAX_SECANT_STEPS:
            # Broyden's update leaves a parameter's column as it was while the steps do not move it
            # (e.g. at a bound): measure the sensitivities again
            return self._jacobian(f"{c['age']} secant updates", central=False)
        if b["kind"] == "candidate" and below_resolution(b["predicted"], m_c - m, after_central):
            # what is left is below what the data resolve (and the FE map's own roughness at this scale)
            return self._finish(f"CONVERGED: the last step promised {b['predicted']:.3g} and gained "
                                f"{m_c - m:.3g} residual variances")
        self._propose()

    def _retry(self, b, j) -> bool:
        """One retry of a failed forward-difference point on the other side of the centre."""
        if b.get(f"retried_{j}") or b["fd_points"][j] is None:
            return False
        lo, hi = self._bounds
        q = np.array(b["fd_points"][j], float)
        m = self._round(2 * np.array(b["point"]) - q)
        if not (lo[j] <= m[j] <= hi[j]) or m[j] == q[j]:
            return False
        b["fd_points"][j] = m.tolist()
        b[f"retried_{j}"] = True
        self._log(f"difference point of {self.names[j]} failed; trying the other side")
        self._submit(b, [m.tolist()])
        return True

    def _finish(self, reason: str) -> None:
        """Stop with reason, after central differences at the estimate (central_at_estimate), unless
        the estimate is one short step from central differences (:meth:`_near_central`)."""
        c = self.state["centre"]
        if self.state["settings"]["central_at_estimate"] and c is not None and c["kind"] not in SECOND_ORDER:
            if self._near_central(c):
                self._log(f"{reason}; {c['age']} step(s) from central differences, the last promising "
                          f"{c['promised']:.3g} residual variances: their secant update stands for new ones")
                return self._stop(reason)
            return self._jacobian(reason, central=True, then_stop=reason)
        self._stop(reason)

    @staticmethod
    def _near_central(c) -> bool:
        """The centre was reached by one step from central differences whose gain was below what the
        data resolve (:func:`below_resolution`; it lies within about one or two standard errors of
        their centre): their secant update is as good as new central differences there, which would
        cost 2k runs (on the virtual lab, new ones proposed steps promising 2.8 that gained 0.03, the
        FE outputs' roughness)."""
        promised = c.get("promised")
        if c["kind"] != "secant" or promised is None:
            return False
        if c.get("age") == 1 and c.get("after") == "central":
            return promised < 1.0 or below_resolution(promised, c.get("gained", math.inf), True)
        # two steps from central differences, the second promising less than one residual variance
        # (a first one that gained a variance or more, then one below resolution): new central
        # differences there promised 0.02 to 0.3 on the virtual labs (replicates 13 and 36)
        return c.get("age") == SECANT_NEAR_CENTRAL and bool(c.get("from_central")) and promised < 1.0

    def _polish(self, reason: str) -> None:
        """After central differences at the estimate: stop, or when their Gauss-Newton step still
        promises more than chi2_tol, take it as one last candidate (kept if it lowers chi2)."""
        s = self.state
        lo, hi = self._bounds
        x, r, J = self.centre_linearisation()
        u, Jc = (x - lo) / (hi - lo), J * (hi - lo)
        d = lsq_linear(Jc, -r, bounds=(-u, 1 - u), method="bvls").x
        cand = self._round(x + d * (hi - lo))
        predicted = float(r @ r) - float(np.sum((r + Jc @ ((cand - x) / (hi - lo))) ** 2))
        if predicted <= s["settings"]["chi2_tol"] or np.array_equal(cand, x):
            return self._stop(reason)
        self._log(f"{reason}; the central differences' step promises {predicted:.3g} residual variances: "
                  "one last candidate")
        self._submit({"kind": "candidate", "point": cand.tolist(), "predicted": predicted, "final": reason},
                     [cand.tolist()])

    def _stop(self, reason: str) -> None:
        s = self.state
        if (s["settings"]["curvature_probe"] and s["centre"] is not None and "probe" not in s["centre"]
                and reason.startswith(("CONVERGED", "NO_DECREASE"))):
            points = self._probe_points()
            if points is not None:
                s["centre"]["probe"] = points
                self._log(f"{reason}; two runs along the least determined direction, for the intervals")
                s["batch"], s["pending"] = {"kind": "probe", "point": s["centre"]["point"], "then_stop": reason}, [
                    q for q in points["points"] if self._ev(q) is None]
                if not s["pending"]:
                    return self._advance()
                return None
        if self._profile_check(reason):
            return None
        s.update(done=True, stopping_reason=reason, pending=[], batch=None)
        self._log("stop: " + reason)

    def _after_probe(self, b) -> None:
        """The probe's runs done: stop, or, where one of them lowers chi2 by a residual variance or
        more (the finite differences misjudged the valley: the FE outputs' roughness at their step),
        go on searching from it, its sensitivities the centre's carried there by the secant update."""
        s = self.state
        c = s["centre"]
        evs = [self._ev(q) for q in c["probe"]["points"]]
        if not all(e is not None and e["status"] == "ok" for e in evs):
            self._log("a run along the least determined direction failed: the intervals use the linear FE model")
            return self._stop(b["then_stop"])
        m_c, merits = self._merits_in_centre_units([e["values"] for e in evs])
        self._log("along the least determined direction: chi2 " + ", ".join(f"{m:.6g}" for m in merits)
                  + f" against the centre's {m_c:.6g}")
        best = int(np.argmin(merits))
        if not m_c - merits[best] >= 1.0:
            return self._stop(b["then_stop"])
        self._move_centre(evs[best]["point"], 1, f" from the probe: chi2 {m_c:.6g} -> {merits[best]:.6g}; "
                          "the search goes on")
        self._record_path()
        self._propose()

    def _merits_in_centre_units(self, values) -> tuple[float, list[float]]:
        """chi2 of the centre and of each run's values, all in units of the centre's residual variance."""
        vc = self._ev(self.state["centre"]["point"])["values"]
        s2 = self._map_sd(vc)[0]
        return self._merit(vc, s2), [self._merit(v, s2) for v in values]

    def _move_centre(self, point, age: int, note: str, promised=None, gained=None) -> None:
        """The run at point becomes the centre, with the old centre's sensitivities carried there by the
        secant (Broyden) update; ``after``: their kind before, ``promised`` and ``gained``: the chi2
        decrease the step there promised and gained (residual variances); ``from_central``: the chain
        of secant steps started at central differences (:meth:`_near_central`)."""
        s = self.state
        prev = s["centre"]
        from_central = prev["kind"] == "central" or (prev["kind"] == "secant" and bool(prev.get("from_central")))
        s["centre"] = {"point": point, "sens": self._secant(prev, np.array(point, float)),
                       "kind": "secant", "age": age, "after": prev["kind"], "promised": promised,
                       "gained": gained, "from_central": from_central}
        self._log(f"accepted {dict(zip(self.names, point))}{note}")

    def _three_point_centre(self, start: dict) -> None:
        """One parameter, one step from a forward-difference start: the new centre's sensitivities
        from the three runs on the line (the start, its difference point, the centre), by
        :func:`three_point_slope`, in place of the secant's slope at the step's midpoint."""
        c = self.state["centre"]
        xs = [float(start["point"][0]), float(start["difference_point"][0]), float(c["point"][0])]
        fields = [self._fields([v]) for v in xs]
        slope, kind = {}, "secant"
        for k in fields[0]:
            slope[k], kind = three_point_slope(xs, [f[k] for f in fields])
        c.update(sens={k: np.asarray(v, float).reshape(-1, 1).tolist() for k, v in slope.items()}, kind=kind)
        self._log(f"the slope at the centre from the start, its difference point and the centre ({kind})")

    def _record_path(self) -> None:
        s = self.state
        s["path"].append({"point": s["centre"]["point"], "wls": self._ev(s["centre"]["point"])["values"]["wls"],
                          "trust": s["trust"], "sensitivities": s["centre"]["kind"]})

    def _probe_points(self) -> dict | None:
        """Two points along the least determined direction w (unit, coded units) of the centre's
        linearisation, whose FE runs give the curvature of the FE blocks along w (:mod:`.profile`):
        x +- a w, a its 95 % half-width there (shortened to stay inside the bounds); where a bound
        leaves no room on one side (an estimate on a bound), x + a w and x + a w / 2 on the other.
        None when neither fits."""
        lo, hi = self._bounds
        span = hi - lo
        x, r, J = self.centre_linearisation()
        lam, V = np.linalg.eigh((J * span).T @ (J * span))
        w = V[:, 0] / np.linalg.norm(V[:, 0])
        u = (x - lo) / span
        a = min(2.0 / math.sqrt(max(lam[0], 1e-300)), 0.5)     # about the 95 % half-width along w
        room = {}
        for sign in (1.0, -1.0):                        # largest distance keeping x + sign t w inside [0, 1]
            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.where(sign * w > 0, (1 - u) / (sign * w), np.where(sign * w < 0, -u / (sign * w), np.inf))
            room[sign] = float(np.min(t))
        least = 5 * self.state["settings"]["fd_step"]
        if min(a, room[1.0], room[-1.0]) > least:
            a = min(a, room[1.0], room[-1.0])
            steps = (a, -a)
        else:
            sign = max(room, key=room.get)
            a = min(a, room[sign])
            if not a > 2 * least:
                return None                             # no room along w on either side
            steps = (sign * a, sign * a / 2)
        pts = [self._round(x + t * w * span).tolist() for t in steps]
        return {"points": pts, "direction": w.tolist(), "step": a}

    def _reject(self, b, why) -> None:
        s = self.state
        c = s["centre"]
        lo, hi = self._bounds
        step = np.max(np.abs((np.array(b["point"]) - c["point"]) / (hi - lo)))
        s["trust"] = 0.25 * step
        self._log(f"rejected {dict(zip(self.names, b['point']))} ({why}); trust {s['trust']:.4g}")
        if b.get("final"):
            return self._stop(b["final"])
        if c["kind"] in ("secant", "inherited"):
            # the linear model may have been wrong: measure the sensitivities before trusting it again
            return self._jacobian("secant sensitivities failed a step", central=False)
        if b["predicted"] is not None and b["predicted"] < 1.0:
            # the linear model promised less than one residual variance and the FE disagreed:
            # the remaining improvement is below what the data resolve
            return self._finish(f"CONVERGED: the rejected step had promised a chi2 decrease of only "
                                f"{b['predicted']:.3g} residual variances")
        if s["trust"] < s["settings"]["fd_step"]:
            return self._finish("NO_DECREASE: no lower chi2 within the finite-difference resolution "
                                "(the estimate is the last accepted point)")
        self._propose()

    def _propose(self, one_step: bool = False) -> None:
        s = self.state
        c = s["centre"]
        lo, hi = self._bounds
        span = hi - lo
        x, r, J = self.centre_linearisation()
        u = (x - lo) / span
        Jc = J * span
        chi2 = float(r @ r)       # in units of the residual variances (see _linearise)
        full = lsq_linear(Jc, -r, bounds=(-u, 1 - u), method="bvls").x
        pred_full = chi2 - float(np.sum((r + Jc @ full) ** 2))
        t = s["trust"]
        d = lsq_linear(Jc, -r, bounds=(np.maximum(-u, -t), np.minimum(1 - u, t)), method="bvls").x
        cand = self._round(x + d * span)
        if pred_full <= s["settings"]["chi2_tol"] or np.array_equal(cand, x):
            why = (f"CONVERGED: the Gauss-Newton step predicts a chi2 decrease of {pred_full:.3g} residual "
                   f"variances (< chi2_tol={s['settings']['chi2_tol']})" if pred_full <= s["settings"]["chi2_tol"]
                   else "CONVERGED: the step is below the point resolution")
            if c["kind"] not in SECOND_ORDER and s["settings"]["central_at_estimate"]:
                return self._jacobian(why + "; checking", central=True)
            if c["kind"] in ("secant", "inherited") and s["settings"]["confirm_convergence"]:
                return self._jacobian(why + " with secant sensitivities; checking", central=False)
            return self._stop(why)
        da = (cand - x) / span
        predicted = chi2 - float(np.sum((r + Jc @ da) ** 2))
        batch = {"kind": "candidate", "point": cand.tolist(), "predicted": predicted}
        if one_step:
            batch["one_step"] = True
        self._submit(batch, [cand.tolist()])
