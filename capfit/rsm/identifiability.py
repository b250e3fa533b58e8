"""The identifiability study (``snakemake identifiability``): what the map can determine at the truth.

At the truth: the map's sensitivity J = d sim / d theta (central differences of FE runs), the
conditioning of J^T J in units scaled by the grid's ranges, and the standard errors each
objective can reach with the measured photo noise:

- least squares (SSR): cov = s^2 (J^T J)^-1, s^2 the variance of a photo mean (the specimens'
  scatter about their mean, over the number of specimens);
- Pearson r ignores the map's mean and scale, so it sees only J with its mean and its
  projection on the map itself removed: cov = s^2 (Jc^T Jc)^-1 with Jc the part of J
  orthogonal to (1, sim).

Over the (R, alpha) grid: the SSR and r landscapes.
"""
from __future__ import annotations

import numpy as np

from ..compare import measurement_matrix
from ..workflow_io import point_string


def photo_mean_variance(map_ds) -> float:
    """Variance of a photo's specimen mean, g2/cm6: the specimens' pooled scatter about their
    mean over the mean number of specimens per photo."""
    by_spec = measurement_matrix(map_ds)
    n_spec = np.isfinite(by_spec).sum(axis=0)
    resid = by_spec - np.nanmean(by_spec, axis=0)
    return float(np.nansum(resid ** 2) / np.sum(np.maximum(n_spec - 1, 0)) / np.mean(n_spec))


def identifiability(compares: list[dict], map_ds, truth: dict, steps: dict, grid: dict) -> tuple[dict, dict]:
    """The study's summary and its landscapes.

    ``compares``: the comparison records of the study's FE runs (``point``, ``status``, ``sim``,
    ``ssr``, ``r``); ``truth`` the centre, ``steps`` the central-difference step per parameter,
    ``grid`` the R and alpha values of the landscape.  Returns (summary, {"ssr", "r"}: arrays
    (len(grid R), len(grid alpha))).  A failed FE run needed for the sensitivities raises
    RuntimeError with its point and reason.
    """
    runs = {point_string(v["point"]): v for v in compares}

    def sim_at(point):
        v = runs[point_string(point)]
        if v["status"] != "ok":
            raise RuntimeError(f"FE run at {point} failed: {v.get('reason')}")
        return np.asarray(v["sim"], float)

    s2 = photo_mean_variance(map_ds)
    names = list(truth)
    centre = sim_at(dict(truth))
    J = np.column_stack([(sim_at({**truth, n: round(truth[n] + steps[n], 6)})
                          - sim_at({**truth, n: round(truth[n] - steps[n], 6)})) / (2 * steps[n]) for n in names])
    Q, _ = np.linalg.qr(np.column_stack([np.ones_like(centre), centre]))
    Jc = J - Q @ (Q.T @ J)
    ranges = np.array([max(grid[n]) - min(grid[n]) for n in names])

    def summary(A):
        JTJ = A.T @ A
        cov = s2 * np.linalg.inv(JTJ)
        se = np.sqrt(np.diag(cov))
        return {"standard_error": dict(zip(names, se.tolist())),
                "ci95_half_width": dict(zip(names, (1.96 * se).tolist())),
                "correlation": float(cov[0, 1] / (se[0] * se[1])) if len(names) > 1 else None,
                "condition_number_scaled": float(np.linalg.cond(JTJ * np.outer(ranges, ranges)))}

    doc = {"truth": dict(truth), "photos": int(centre.size), "photo_noise_sd": float(np.sqrt(s2)),
           "sensitivity": {n: {"rms": float(np.sqrt(np.mean(J[:, i] ** 2))), "units": "g/cm3 per unit"}
                           for i, n in enumerate(names)},
           "least_squares": summary(J), "pearson_r": summary(Jc)}
    points = [{"R": r, "alpha": a} for r in grid["R"] for a in grid["alpha"]]
    shape = (len(grid["R"]), len(grid["alpha"]))
    ssr = np.array([runs[point_string(g)].get("ssr", np.nan) for g in points], float).reshape(shape)
    rr = np.array([runs[point_string(g)].get("r") or np.nan for g in points], float).reshape(shape)
    doc["grid_minimum_ssr"] = points[int(np.nanargmin(ssr))]
    doc["grid_maximum_r"] = points[int(np.nanargmax(rr))]
    return doc, {"ssr": ssr, "r": rr}


def plot_landscapes(path, grid: dict, truth: dict, landscapes: dict) -> None:
    """The SSR (log10) and Pearson r landscapes over the grid, the truth marked, to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from solver.atomic_io import save_figure

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for ax, val, title in ((axes[0], np.log10(landscapes["ssr"]), "log10 SSR (g²/cm⁶)"),
                           (axes[1], landscapes["r"], "Pearson r")):
        c = ax.contourf(grid["R"], grid["alpha"], val.T, 20)
        fig.colorbar(c, ax=ax)
        ax.plot([truth["R"]], [truth["alpha"]], "r*", ms=12, label="truth")
        ax.set_xlabel("R")
        ax.set_ylabel("alpha")
        ax.set_title(title)
        ax.legend()
    save_figure(fig, path, dpi=110)
    plt.close(fig)
