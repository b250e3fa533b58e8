"""Snakemake script: one step of the optimiser (ask/tell).

Step 0 creates the optimiser (Gauss-Newton or Box-Wilson, config calibration.method) from
the config and the measured map; step k tells it the comparisons of step k-1's points
and saves the state with the next points.  The mesh check's step 0 (input ``coarse``, the
search's final state) starts the same search at the search's estimate.
"""
import json

import numpy as np
import xarray as xr

from capfit.compare import photo_footprints
from capfit.estimate.gauss_newton import GaussNewton
from capfit.estimate.loading import load_optimiser
from capfit.rsm.optimizer import Optimizer

sm = snakemake  # noqa: F821  (injected by Snakemake)
p = sm.params
k = int(sm.wildcards.k)
if k == 0:
    with xr.open_dataset(sm.input.map) as mp:
        idx = photo_footprints(mp)["index"]
        measurement = np.asarray(mp["density_by_specimen"], float)[:, idx]
    cls = GaussNewton if p.method == "gauss_newton" else Optimizer
    coarse = load_optimiser(sm.input.coarse).best() if "coarse" in sm.input.keys() else None
    opt = cls.create(p.bounds, coarse["point"] if coarse else p.start, measurement=measurement, **dict(p.settings))
    if "coarse" in sm.input.keys() and coarse is None:
        opt.abandon("mesh check not run: the search has no estimate")
else:
    opt = load_optimiser(sm.input.state)
    results = []
    for path in sm.input.compares:
        with open(path) as fh:
            v = json.load(fh)
        results.append(v if v["status"] == "ok" else {"status": "failed", "reason": v.get("reason")})
    opt.tell(results)
with open(sm.log[0], "w") as log:
    log.write(f"step {k}: {opt.n_evaluations} evaluations, "
              f"{'done: ' + str(opt.stopping_reason) if opt.done else str(len(opt.ask())) + ' points pending'}\n")
    for line in opt.state["log"][-5:]:
        log.write(f"  {line}\n")
opt.save(sm.output[0])
