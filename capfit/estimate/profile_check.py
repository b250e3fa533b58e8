"""FE runs at the ends of the profile-likelihood intervals.

The profiles (:mod:`.profile`) expand the FE blocks at the estimate x: linear, with the probe's
curvature along the least determined direction.  The valley a map leaves open can bend away from
that direction, and then the expansion misjudges the merit at an interval's end.  Measured on the
default ring with a virtual lab at R 0.45, alpha 0.03, mu 0.19: the expansion put the truth 16 chi^2
units above the estimate where the FE gave 0.8, and R's interval [0.208, 0.439] missed 0.45.

So each end that lies away from the estimate is run by the FE.  An end's first run is at theta_e,
the profile's minimiser there (the model's); s measures a run's displacement in the end's parameter
in units of theta_e's (s = 1 at the first run).  Each run is judged by rho(s) = sqrt(rise(s) /
threshold), rise the profile's rise above the estimate's merit (chi^2 units, below), which is
linear in s where the rise is quadratic:

- rho(1) >= 1 - TOL: the model's end stands (``confirmed``).  The FE profile there, a minimum over
  the other parameters, lies at or below the ray, so this does not show the end to be nearer, and
  a check never narrows an interval;
- rho(1) < 1 - TOL: the end lies further out.  The next run goes to the secant's crossing (at most
  GROWTH times further, inside the bounds); the end is where rho crosses 1 between two runs
  (``bracketed``; where the outer one is far past the threshold, rho turns up steeply between
  them, and the bracket is halved by one more run, its outer end taken: ``bracketed wide``), or,
  when the rounds run out first, the secant's extrapolation beyond the last run, the farther of the
  two secants, at most GROWTH times as far (``extrapolated``); a run at the parameter's own bound
  still inside says the interval reaches it (``at the bound``).  Where the line leaves the box
  before the parameter's bound, the runs slide along the box's face.

The rise at a run is not its own merit but the profile's estimated from it: the other parameters
moved to their optimum about the run (its FE residual expanded with the estimate's Jacobian, the
material tests simulated exactly, the move within TRUST_FRACTION of the run's distance from the
estimate and inside the bounds), and the next run lies on the line from the estimate through that
point, so that the runs follow the valley where it bends.

A check run that lowers the merit by a residual variance or more moves the search (as the probe's
do, :mod:`.gauss_newton`).
"""
from __future__ import annotations

import math

import numpy as np

from ..rsm.strategy import point_key
from .profile import LOWER_BY, profile_about

#: rho within this of 1 confirms an end (a rise of 81 % of the threshold or more)
TOL = 0.1
#: a ray's next run at most this many times as far out as its last, and an extrapolation no further
GROWTH = 3.0
#: a profile end this close to the estimate (coded units, Euclidean) is not run: within five
#: difference steps the expansion is what the difference runs measured
NEAR_ESTIMATE = 0.05
#: an evaluation this close to an end (coded units) stands for its run, and so does a run of the same
#: round for another end (two parameters in a valley: R's lower end and alpha's upper one are one
#: point, 0.001 apart on the default ring)
NEAR_RUN = 0.02
#: the others move about a run by at most this fraction of its distance from the estimate (coded; at
#: least NEAR_ESTIMATE): the expansion about the run uses the estimate's Jacobian, and the material
#: tests' paths change surfaces (a move predicted on their linearisation fell on a bound, where
#: their exact chi2 was 600 to 7000 against 5.5)
TRUST_FRACTION = 0.5


def rho(rise: float, threshold: float) -> float:
    return math.sqrt(max(rise, 0.0) / threshold)


def ray_end(samples, reach: float = math.inf) -> tuple[float, str, int]:
    """(s_end, status, anchor) of a ray's runs [(s, rho)] sorted by s (s > 0): see the module text;
    reach: the s at which the end's parameter meets its bound; anchor: the index of the run inside
    the interval nearest the end (-1: none), whose profile point sets the line the end lies on."""
    pts = [(0.0, 0.0)] + list(samples)
    for j in range(1, len(pts)):
        (sa, ra), (sb, rb) = pts[j - 1], pts[j]
        if rb >= 1.0 - TOL:
            if j == 1:                  # the first run, at the model's end, is at the threshold or past it
                return sb, "confirmed", -1
            if rb <= 1.0 + 2 * TOL:
                return sa + (1.0 - ra) * (sb - sa) / (rb - ra), "bracketed", j - 2
            # far past the threshold: a secant across the bracket would put the end too near where
            # rho turns up steeply (a bound, a test changing surfaces); its outer end is the safe side
            return sb, "bracketed wide", j - 2
    (s0, r0), (s1, r1) = pts[-2], pts[-1]
    if s1 >= reach * (1.0 - 1e-9):
        return reach, "at the bound", len(samples) - 1       # inside at the bound: the interval reaches it
    ends = [s1 / r1 if r1 > 0 else math.inf]
    ends.append(s1 + (1.0 - r1) * (s1 - s0) / (r1 - r0) if r1 > r0 else math.inf)
    return min(max(ends), GROWTH * s1, reach), "extrapolated", len(samples) - 1


def bound_reach(x, direction, i, lo, hi) -> float:
    """The s at which x + s direction meets parameter i's bound (inf where it does not move)."""
    d = float(direction[i])
    if d > 0:
        return float((hi[i] - x[i]) / d)
    if d < 0:
        return float((lo[i] - x[i]) / d)
    return math.inf


def next_run(samples, reach: float) -> tuple[float, int] | None:
    """(s, anchor) of a ray's next run, or None where its end is settled: past the last run by the
    secant (at most GROWTH times as far, not past the end parameter's bound at ``reach``), or the
    middle of a wide bracket.  The point lies on the anchor's line, clipped to the bounds (where the
    line leaves the box, the runs slide along its face)."""
    s_end, status, anchor = ray_end(samples, reach)
    if status == "bracketed wide":
        sa, sb = samples[anchor][0], s_end
        return (0.5 * (sa + sb), anchor) if sb - sa > 0.02 * sb else None
    if status != "extrapolated":
        return None
    return min(s_end, GROWTH * samples[-1][0], reach), anchor


def widen(prof: dict, rays, x, lo, hi) -> dict:
    """The profile's answer (:func:`.profile.profile_intervals`) with each checked end moved out to
    where its FE runs put it (never in).  rays: [{'param': i, 'side': -1 | 1, 'direction': (k,) the
    first run's displacement from x, 'samples': [(s, rho, point*)]}], s the run's displacement in
    parameter i over direction[i], point* the run with the others at their optimum.  Adds 'checks':
    [{'param', 'side', 'status', 'runs'}], 'checked' [[bool, bool]]*k (the end rests on FE runs:
    confirmed or bracketed, or it lies within NEAR_ESTIMATE of x) and 'region': points (k,) inside the
    95 % confidence region on the FE's word (the profile points of the check runs at or below the
    threshold, bracketed ends) or the expansion's near x, where a combination's interval must reach."""
    x, lo, hi = (np.asarray(v, float) for v in (x, lo, hi))
    span = hi - lo
    interval = [list(p) for p in prof["interval"]]
    at_bound = [list(p) for p in prof["at_bound"]]
    ends = [list(p) for p in prof["ends"]]
    checked = [[e is None or float(np.linalg.norm((np.asarray(e) - x) / span)) <= NEAR_ESTIMATE for e in pair]
               for pair in ends]
    region = [e for pair, ok in zip(ends, checked) for e, c in zip(pair, ok) if e is not None and c]
    notes = []
    for ray in rays:
        i, side = ray["param"], int(ray["side"])
        j = 0 if side < 0 else 1
        if not ray["samples"]:
            notes.append({"param": i, "side": side, "status": "failed", "runs": 0})
            continue
        samples = sorted(ray["samples"])
        d0 = np.asarray(ray["direction"], float)
        s_end, status, anchor = ray_end([smp[:2] for smp in samples], bound_reach(x, d0, i, lo, hi))
        notes.append({"param": i, "side": side, "status": status, "runs": len(samples)})
        checked[i][j] = status != "extrapolated"
        region += [list(moved) for _, r, moved in samples if r <= 1.0 + TOL]
        if status == "confirmed":
            continue
        s_in, _, moved = samples[anchor]
        d = (np.asarray(moved, float) - x) / s_in        # through the profile point of the run inside
        point = np.clip(x + s_end * d, lo, hi)
        if status in ("bracketed", "extrapolated"):
            region.append(point.tolist())
        v = float(point[i])
        if side * (v - interval[i][j]) <= 0:
            continue
        bound = hi[i] if side > 0 else lo[i]
        if status == "at the bound" or side * (v - bound) >= 0:
            interval[i][j], at_bound[i][j], ends[i][j] = float(bound), True, None
        else:
            interval[i][j] = v
            ends[i][j] = point.tolist()
    return {**prof, "interval": [tuple(p) for p in interval], "at_bound": [tuple(p) for p in at_bound],
            "ends": [tuple(p) for p in ends], "checked": checked, "checks": notes, "region": region}


class ProfileChecks:
    """The profile checks' steps of :class:`.gauss_newton.GaussNewton` (a mixin on its state: the
    centre's ``checks`` {'threshold', 'rounds', 'rays': [{'param', 'side', 'direction', 'runs':
    [[s, point]]}], 'lower'}), and what they do to its profile intervals."""

    def _refute_lower(self, prof: dict) -> dict:
        """The profile's answer without its ``lower`` point where the profile checks ran the FE there
        and it is not lower than the estimate by LOWER_BY (kept as ``lower_refuted`` with both chi2)."""
        checks = self.state["centre"].get("checks") or {}
        low = prof.get("lower")
        if low is None or not checks.get("lower"):
            return prof
        e = self._ev(checks["lower"])
        same = point_key(self.names, self._round(np.array(low["point"], float)).tolist()) == \
            point_key(self.names, checks["lower"])
        if e is None or e["status"] != "ok" or not same:
            return prof
        m_c, (m,) = self._merits_in_centre_units([e["values"]])
        if m < m_c - LOWER_BY:
            return prof
        return {**prof, "lower": None, "lower_refuted": {"point": low["point"], "chi2_expansion": low["chi2"],
                                                          "chi2_fe": m, "reference": m_c}}

    def _check_rays(self, threshold, lab_model=None) -> list[dict]:
        """The centre's profile checks (:meth:`_profile_check`), each run with its (s, rho, point*):
        the profile's rise at the run's value of the parameter, estimated about the run -- its FE
        residual expanded with the profiles' Jacobian (the probe's slope in it), the material tests
        exact (with lab_model), the others moved to their optimum within TRUST_FRACTION of the run's
        distance from the estimate and inside the bounds -- and that point.  Memoised on the state it
        reads: a step's check, stop and next round ask for the same rays."""
        checks = self.state["centre"].get("checks")
        if not checks:
            return []
        key = (tuple(self.state["centre"]["point"]), self.n_evaluations, checks["rounds"],
               sum(len(ray["runs"]) for ray in checks["rays"]), threshold, id(lab_model))
        memo = getattr(self, "_rays_memo", None)
        if memo is not None and memo[0] == key:
            return memo[1]
        lo, hi = self._bounds
        span = hi - lo
        x, r, J = self.centre_linearisation()
        J = self._profile_model(x, r, J)[0]
        vc = self._ev(self.state["centre"]["point"])["values"]
        sd = self._map_sd(vc)[1]
        m_c = self._merits_in_centre_units([])[0]
        rows, exact, sensitive = self._exact_block(J.shape[0], J, lab_model)
        rays = []
        for ray in checks["rays"]:
            i, d = ray["param"], np.array(ray["direction"], float)
            samples = []
            for _, q in ray["runs"]:
                e = self._ev(q)
                if e is None or e["status"] != "ok":
                    continue
                q = np.array(q, float)
                rq = self._stacked(e["values"], sd)
                trust = max(NEAR_ESTIMATE, TRUST_FRACTION * float(np.linalg.norm((q - x) / span))) * span
                bounds = list(zip(np.maximum(lo, q - trust), np.minimum(hi, q + trust)))
                s_q, moved = profile_about(q, rq[rows], J[rows], bounds, i, exact, sensitive)
                samples.append(((q[i] - x[i]) / d[i], rho(s_q - m_c, threshold), moved.tolist()))
            rays.append({**ray, "samples": samples})
        self._rays_memo = (key, rays)
        return rays

    def _profile_check(self, reason: str) -> bool:
        """FE runs at the ends of the profile-likelihood intervals (:mod:`.profile_check`), in up to
        ``profile_checks`` rounds at one centre: the first at each end away from the estimate, the
        next further out along the ends whose FE rise fell short of the threshold.  Returns whether a
        batch was queued (or handled)."""
        s = self.state
        c = s["centre"]
        rounds = s["settings"].get("profile_checks", 0)
        if not rounds or c is None or not reason.startswith(("CONVERGED", "NO_DECREASE")):
            return False
        checks = c.get("checks")
        if checks is not None and checks["rounds"] >= rounds:
            return False
        lo, hi = self._bounds
        span = hi - lo
        x = np.array(c["point"], float)
        extend = []         # (ray, run) of a later round, recorded once the round is queued
        if checks is None:
            summ = self.summary(lab_model=self.lab_model)
            prof = (summ or {}).get("profile")
            if prof is None or prof.get("ends") is None:
                return False
            taken = [e["point"] for e in self.state["evaluations"] if e["status"] == "ok"]
            checks = {"threshold": summ["t_quantile"] ** 2, "rounds": 0, "rays": []}
            for i, pair in enumerate(prof["ends"]):
                for side, end in zip((-1, 1), pair):
                    if end is None or np.linalg.norm((np.array(end) - x) / span) <= NEAR_ESTIMATE:
                        continue            # at a bound, or where the difference runs measured the model
                    q = self._round(np.array(end, float))
                    near = min(taken, key=lambda t: np.linalg.norm((np.array(t) - q) / span))
                    if np.linalg.norm((np.array(near) - q) / span) <= NEAR_RUN:
                        q = np.array(near, float)      # an evaluation, or another end's run, stands for it
                    else:
                        taken.append(q.tolist())
                    checks["rays"].append({"param": i, "side": side, "direction": (q - x).tolist(),
                                           "runs": [[1.0, q.tolist()]]})
            points = [ray["runs"][0][1] for ray in checks["rays"]]
            if prof.get("lower") is not None:
                # a point the expansion puts below the estimate: the FE says whether the search goes on
                q = self._round(np.array(prof["lower"]["point"], float)).tolist()
                checks["lower"] = q
                points.append(q)
        else:
            points = []
            for stored, ray in zip(checks["rays"], self._check_rays(checks["threshold"], self.lab_model)):
                if not ray["samples"]:
                    continue
                samples = sorted(ray["samples"])
                i = ray["param"]
                nxt = next_run([smp[:2] for smp in samples],
                               bound_reach(x, np.array(ray["direction"], float), i, lo, hi))
                if nxt is not None:
                    # along the line from the estimate through the profile point of the run nearest
                    # the end inside the interval, clipped to the bounds
                    s_in, _, moved = samples[nxt[1]]
                    d = (np.array(moved, float) - x) / s_in
                    q = self._round(np.clip(x + nxt[0] * d, lo, hi)).tolist()
                    extend.append((stored, [nxt[0], q]))
                    points.append(q)
        if not points:
            return False
        new, keys = [], set()
        for q in points:
            key = point_key(self.names, q)
            if self._ev(q) is None and key not in keys:
                new.append(q)
                keys.add(key)
        budget = s["settings"]["max_evaluations"] + s.get("check_allowance", 0)
        if self.n_evaluations + len(new) > budget:
            self._log(f"no profile check: {len(new)} runs would pass max_evaluations="
                      f"{s['settings']['max_evaluations']}"
                      + (f" and the checks' {s['check_allowance']}" if s.get("check_allowance") else "")
                      + "; the intervals rest on the FE model at the estimate")
            return False
        for stored, run in extend:
            stored["runs"].append(run)
        checks["rounds"] += 1
        c["checks"] = checks
        self._log(f"{reason}; {len(new)} run{'s' if len(new) != 1 else ''} at the ends of the profile intervals "
                  f"(round {checks['rounds']} of {rounds})")
        s["batch"], s["pending"] = {"kind": "profile_check", "point": c["point"], "then_stop": reason}, new
        if not new:
            self._after_check(s["batch"])
        return True

    def _after_check(self, b) -> None:
        """A round of profile checks done: log each end's FE rise against the threshold; where a run
        lowers chi2 by a residual variance or more the search goes on from it (as after the probe),
        otherwise the next round or the stop."""
        s = self.state
        c = s["centre"]
        checks = c["checks"]
        x = np.array(c["point"], float)
        lo, hi = self._bounds
        rays = self._check_rays(checks["threshold"], self.lab_model)
        words = []
        for ray in rays:
            last = ray["samples"][-1][1] if ray["samples"] else None
            reach = bound_reach(x, np.array(ray["direction"], float), ray["param"], lo, hi)
            status = ray_end([smp[:2] for smp in sorted(ray["samples"])], reach)[1] if ray["samples"] else "failed"
            words.append(f"{self.names[ray['param']]} {'upper' if ray['side'] > 0 else 'lower'} "
                         + ("failed" if last is None else f"rho {last:.3g} ({status})"))
        self._log("profile ends on the FE (rho = sqrt(rise / threshold)): " + ", ".join(words))
        runs = [q for ray in checks["rays"] for _, q in ray["runs"]] + ([checks["lower"]] if checks.get("lower") else [])
        evs = [e for e in (self._ev(q) for q in {point_key(self.names, q): q for q in runs}.values())
               if e is not None and e["status"] == "ok"]
        m_c, merits = self._merits_in_centre_units([e["values"] for e in evs])
        if merits and m_c - min(merits) >= 1.0:
            best = int(np.argmin(merits))
            self._move_centre(evs[best]["point"], 1, f" from a profile check: chi2 {m_c:.6g} -> {merits[best]:.6g}; "
                              "the search goes on")
            self._record_path()
            return self._propose()
        return self._stop(b["then_stop"])
