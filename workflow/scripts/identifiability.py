"""Snakemake script: identifiability of the calibrated parameters from the measured map.

At the truth: the map's sensitivity J = d sim / d theta (central differences of FE
runs), the conditioning of J^T J in units scaled by the bound ranges, and the
standard errors each objective can reach with the measured photo noise:
- least squares (SSR): cov = s^2 (J^T J)^-1, s^2 the variance of a photo mean
  (the specimens' scatter about their mean, over the number of specimens);
- Pearson r ignores the map's mean and scale, so it sees only J with its mean and
  its projection on the map itself removed: cov = s^2 (Jc^T Jc)^-1 with Jc
  the part of J orthogonal to (1, sim).
Over the grid: the SSR and r landscapes, plotted.
"""
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402

from capfit.compare import measurement_matrix  # noqa: E402
from capfit.measure.densitymap import read_map  # noqa: E402
from solver.atomic_io import save_figure  # noqa: E402
from solver.atomic_io import write_text_atomic  # noqa: E402

sm = snakemake  # noqa: F821  (injected by Snakemake)
p = sm.params
runs = {}
for path in sm.input.compares:
    with open(path) as fh:
        v = json.load(fh)
    runs[tuple(sorted(v["point"].items()))] = v


def sim_at(point):
    v = runs[tuple(sorted(point.items()))]
    if v["status"] != "ok":
        raise SystemExit(f"FE run at {point} failed: {v.get('reason')}")
    return np.asarray(v["sim"], float)


mp = read_map(sm.input.map)
by_spec = measurement_matrix(mp)
n_spec = np.isfinite(by_spec).sum(axis=0)
resid = by_spec - np.nanmean(by_spec, axis=0)
s2 = float(np.nansum(resid ** 2) / np.sum(np.maximum(n_spec - 1, 0)) / np.mean(n_spec))
names = list(p.truth)
centre = sim_at(dict(p.truth))
J = np.column_stack([(sim_at({**p.truth, n: round(p.truth[n] + p.steps[n], 6)})
                      - sim_at({**p.truth, n: round(p.truth[n] - p.steps[n], 6)})) / (2 * p.steps[n])
                     for n in names])
basis = np.column_stack([np.ones_like(centre), centre])
Q, _ = np.linalg.qr(basis)
Jc = J - Q @ (Q.T @ J)


def summary(A):
    JTJ = A.T @ A
    cov = s2 * np.linalg.inv(JTJ)
    se = np.sqrt(np.diag(cov))
    ranges = np.array([max(p.grid[n]) - min(p.grid[n]) for n in names])
    scaled = JTJ * np.outer(ranges, ranges)
    return {"standard_error": dict(zip(names, se.tolist())),
            "ci95_half_width": dict(zip(names, (1.96 * se).tolist())),
            "correlation": float(cov[0, 1] / (se[0] * se[1])) if len(names) > 1 else None,
            "condition_number_scaled": float(np.linalg.cond(scaled))}


doc = {"truth": dict(p.truth), "photos": int(centre.size), "photo_noise_sd": float(np.sqrt(s2)),
       "sensitivity": {n: {"rms": float(np.sqrt(np.mean(J[:, i] ** 2))), "units": "g/cm3 per unit"}
                       for i, n in enumerate(names)},
       "least_squares": summary(J), "pearson_r": summary(Jc)}
grid = [{"R": r, "alpha": a} for r in p.grid["R"] for a in p.grid["alpha"]]
ssr = np.array([runs[tuple(sorted(g.items()))].get("ssr", np.nan) for g in grid]).reshape(len(p.grid["R"]), -1)
rr = np.array([runs[tuple(sorted(g.items()))].get("r") or np.nan for g in grid]).reshape(ssr.shape)
doc["grid_minimum_ssr"] = grid[int(np.nanargmin(ssr))]
doc["grid_maximum_r"] = grid[int(np.nanargmax(rr))]
write_text_atomic(sm.output.summary, yaml.safe_dump(doc, sort_keys=False))
fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
for ax, val, title in ((axes[0], np.log10(ssr), "log10 SSR (g²/cm⁶)"), (axes[1], rr, "Pearson r")):
    c = ax.contourf(p.grid["R"], p.grid["alpha"], val.T, 20)
    fig.colorbar(c, ax=ax)
    ax.plot([p.truth["R"]], [p.truth["alpha"]], "r*", ms=12, label="truth")
    ax.set_xlabel("R")
    ax.set_ylabel("alpha")
    ax.set_title(title)
    ax.legend()
save_figure(fig, sm.output.plot, dpi=110)
plt.close(fig)
with open(sm.log[0], "w") as log:
    log.write(yaml.safe_dump(doc, sort_keys=False))
