"""Snakemake script: one step of the optimiser (ask/tell).

Step 0 creates the optimiser (Gauss-Newton or Box-Wilson, config calibration.method) from
the config and the measured map; step k tells it the comparisons of step k-1's points
and saves the state with the next points.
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
    opt = cls.create(p.bounds, p.start, measurement=measurement, **dict(p.settings))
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
