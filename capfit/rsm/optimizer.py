"""Ask/tell interface and JSON state of the Box-Wilson optimiser (:mod:`.strategy`).

All of the optimiser's state is one JSON-able dict (``Optimizer.state``); the
proposal for the next round is computed at ``tell`` time and stored as
``pending``, so ``ask`` is a pure read and a saved state resumes anywhere.
Points are rounded to a decimal quantum <= ``round_rel`` x (upper - lower), so
proposals are canonical and can key FE runs (:func:`point_key`).
"""
from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from .design import place_region
from .strategy import OBJECTIVES, BoxWilson, point_key

__all__ = ["Optimizer", "default_maxdes", "point_key", "DEFAULTS", "FORMAT"]

FORMAT = "capfit.rsm.state/1"
DEFAULTS = {"objective": "ssr", "constraint": None, "absobj": 1e-3, "dvconv": 1e-3, "maxdes": None,
            "region_half": 0.1, "ccd": "face", "lof_ratio": 0.25, "max_halvings": 3, "round_rel": 1e-6}


def default_maxdes(k: int) -> int:
    """MAXDES: 25 for k = 2 (the seed's), scaled by the CCD size 2**k + 2k + 1 for other k."""
    size = lambda n: 2 ** n + 2 * n + 1
    return math.ceil(25 * size(k) / size(2))


class Optimizer(BoxWilson):
    """Ask/tell Box-Wilson optimiser.  Construct with :meth:`create` or :meth:`from_state`."""

    def __init__(self, state: dict):
        if state.get("format") != FORMAT:
            raise ValueError(f"not an optimiser state: format {state.get('format')!r}, expected {FORMAT!r}")
        self._adopt(state)

    # ------------------------------------------------------------------ construction
    @classmethod
    def create(cls, parameters: Mapping, start: Mapping, measurement=None, **settings) -> "Optimizer":
        """New optimiser.

        parameters: {name: (lower, upper)} natural units, 1 <= k <= 4, in order;
        start: {name: value} inside the bounds; measurement: optional
        (specimen, photo) array of measured densities for the bootstrap (NaN = missing);
        settings: any of ``DEFAULTS`` -- objective 'ssr' (minimise) or 'r'
        (maximise); constraint {value_key: upper_limit} e.g. {'rmse': 0.05};
        absobj; dvconv (coded units of the bounds); maxdes (None -> default_maxdes(k));
        region_half (initial half-width, fraction of each bound range); ccd 'face'
        or 'inscribed'; lof_ratio; max_halvings; round_rel.
        """
        unknown = set(settings) - set(DEFAULTS)
        if unknown:
            raise ValueError(f"unknown optimiser settings {sorted(unknown)}; allowed {sorted(DEFAULTS)}")
        s = {**DEFAULTS, **settings}
        names = list(parameters)
        if not 1 <= len(names) <= 4:
            raise ValueError(f"need 1..4 parameters, got {len(names)}")
        params = []
        for n in names:
            lo, hi = (float(v) for v in parameters[n])
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"parameter {n!r}: bounds must be finite with lower < upper, got ({lo}, {hi})")
            params.append({"name": n, "lower": lo, "upper": hi})
        if set(start) != set(names):
            raise ValueError(f"start must give exactly the parameters {names}, got {sorted(start)}")
        x0 = []
        for p in params:
            v = float(start[p["name"]])
            if not p["lower"] <= v <= p["upper"]:
                raise ValueError(f"start {p['name']}={v} outside the bounds [{p['lower']}, {p['upper']}]")
            x0.append(v)
        if s["objective"] not in OBJECTIVES:
            raise ValueError(f"objective must be one of {sorted(OBJECTIVES)}, got {s['objective']!r}")
        if s["constraint"] is not None and (not isinstance(s["constraint"], Mapping) or len(s["constraint"]) != 1):
            raise ValueError(f"constraint must be one {{value_key: upper_limit}}, got {s['constraint']!r}")
        if s["ccd"] not in ("face", "inscribed"):
            raise ValueError(f"ccd must be 'face' or 'inscribed', got {s['ccd']!r}")
        if not 0 < s["region_half"] <= 0.5:
            raise ValueError(f"region_half must be in (0, 0.5], got {s['region_half']}")
        if s["maxdes"] is None:
            s["maxdes"] = default_maxdes(len(names))
        if s["constraint"] is not None:
            s["constraint"] = {str(k): float(v) for k, v in s["constraint"].items()}
        meas = None
        if measurement is not None:
            m = np.asarray(measurement, dtype=float)
            if m.ndim != 2:
                raise ValueError(f"measurement must be a (specimen, photo) array, got shape {m.shape}")
            meas = [[None if not np.isfinite(v) else float(v) for v in row] for row in m]
        state = {"format": FORMAT, "parameters": params, "start": x0, "settings": s, "measurement": meas,
                 "phase": "first_order", "region": None, "line": None, "confirm": None, "last_fit": None,
                 "pending": [], "evaluations": [], "log": [], "done": False, "stopping_reason": None,
                 "rounds": 0}
        opt = cls(state)
        lo, hi = opt._bounds
        x0 = opt._round(np.array(x0))
        reg = place_region(x0, s["region_half"] * (hi - lo), lo, hi)
        # the start point is the first region's centre unless the region had to shift
        state["region"] = {"centre": opt._round(reg.centre).tolist(), "half": reg.half.tolist()}
        opt._advance()
        opt._normalise()
        return opt

    # ------------------------------------------------------------------ public interface
    @property
    def done(self) -> bool:
        return self.state["done"]

    @property
    def stopping_reason(self) -> str | None:
        return self.state["stopping_reason"]

    @property
    def n_evaluations(self) -> int:
        return len(self.state["evaluations"])

    def evaluation(self, key: str) -> dict:
        """The evaluation record told under ``key`` (see :meth:`keys`): point, values, status."""
        return self._index[key]

    def ask(self) -> list[dict]:
        """The pending batch: list of {name: value} (natural, rounded); [] when done."""
        return [dict(zip(self.names, p)) for p in self.state["pending"]]

    def keys(self) -> list[str]:
        """Canonical keys of the pending batch, same order as :meth:`ask`."""
        return [point_key(self.names, p) for p in self.state["pending"]]

    def tell(self, results) -> None:
        """Report the pending batch's results.

        results: a list in the order of :meth:`ask`, or a mapping {key: result};
        each result is a dict of values (the objective's key -- 'ssr' or 'r' --,
        the constraint's key, and optionally 'n' (photos), 'rmse', 'bias',
        'sim' (simulated map at the photos), 'by_specimen', ...), or None / a dict
        with ``status='failed'`` (and a 'reason') for a failed evaluation.
        """
        keys, pending, results = self._pending_results(results)
        records = [self._record(k, p, r) for k, p, r in zip(keys, pending, results)]
        for rec in records:
            self.state["evaluations"].append(rec)
            self._index[rec["key"]] = rec
        self.state["pending"] = []
        self.state["rounds"] += 1
        self._advance()
        self._normalise()

    def confidence_region(self, level: float = 0.95, n_boot: int = 1000, seed: int = 0, measurement=None) -> dict:
        """Confidence region for the parameters (see :mod:`.uncertainty`)."""
        from .uncertainty import confidence_region
        return confidence_region(self, level=level, n_boot=n_boot, seed=seed, measurement=measurement)
