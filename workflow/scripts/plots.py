"""Snakemake script: the report's figures (matplotlib, PNG).

maps: measured and simulated maps side by side at the optimum (the seed's Figure 67),
for the calibration and the verification part; surface: the evaluated design
points over the parameter plane with the search path (Figures 59 and 66), with the mesh check
both searches, the reported estimate circled; objective: the objective per evaluation.
"""
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from capfit.measure.densitymap import read_map  # noqa: E402
from capfit.estimate.loading import load_optimiser  # noqa: E402
from solver.atomic_io import save_figure  # noqa: E402

sm = snakemake  # noqa: F821  (injected by Snakemake)


#: horizontal axis of a map: r (axisymmetric) or s, the distance along a prismatic part's section
AXIS_LABEL = {"radius": "r (mm)", "section": "s along the section (mm)"}


def map_panels(map_path, compare_path, out, title, axis="radius"):
    with open(compare_path) as fh:
        cmp = json.load(fh)
    with read_map(map_path) as mp:
        idx = np.asarray(cmp.get("photo", []), int)
        r, z = np.asarray(mp["r"])[idx], np.asarray(mp["z"])[idx]
        w, h = np.asarray(mp["width"])[idx], np.asarray(mp["height"])[idx]
        measured = np.asarray(mp["density"], float)[idx]
    sim = np.asarray(cmp.get("sim", []), float)
    fig, axes = plt.subplots(1, 2, figsize=(9, 5), sharey=True, constrained_layout=True)
    if sim.size == 0:
        for ax in axes:
            ax.text(0.5, 0.5, f"FE run failed:\n{cmp.get('reason')}", ha="center", va="center", wrap=True)
    else:
        vmin, vmax = float(min(measured.min(), sim.min())), float(max(measured.max(), sim.max()))
        cmap = plt.get_cmap("viridis")
        for ax, vals, name in ((axes[0], measured, "measured"), (axes[1], sim, "simulated")):
            for ri, zi, wi, hi, v in zip(r, z, w, h, vals):
                ax.add_patch(Rectangle((ri - wi / 2, zi - hi / 2), wi, hi,
                                       color=cmap((v - vmin) / max(vmax - vmin, 1e-12))))
            ax.set_xlim((r - w / 2).min(), (r + w / 2).max())
            ax.set_ylim((z - h / 2).min(), (z + h / 2).max())
            ax.set_aspect("equal")
            ax.set_xlabel(AXIS_LABEL[axis])
            ax.set_title(name)
        axes[0].set_ylabel("z (mm)")
        sm_ = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(vmin, vmax))
        fig.colorbar(sm_, ax=axes, label="density (g/cm³)", shrink=0.8)
        r_text = "undefined" if cmp.get("r") is None else f"{cmp['r']:.3f}"
        fig.suptitle(f"{title}: r = {r_text}, RMSE = {cmp['rmse']:.4f} g/cm³, bias = {cmp['bias']:+.4f} g/cm³")
    save_figure(fig, out, dpi=110)
    plt.close(fig)


def _search_series(opt):
    """(points (n, k), ok (n,), objective values (n,)) of a search's evaluations, in their order."""
    obj = opt.state["settings"].get("objective", "wls")    # Gauss-Newton: weighted least squares
    evs = opt.state["evaluations"]
    pts = np.array([e["point"] for e in evs], float).reshape(len(evs), len(opt.names))
    ok = np.array([e["status"] == "ok" for e in evs], bool)
    val = np.array([e["values"].get(obj, np.nan) if e["status"] == "ok" else np.nan for e in evs], float)
    return pts, ok, val


def search_plots(searches, surface_out, objective_out):
    """searches: [(label, optimiser)] in the order they ran, the last the one whose estimate is reported
    (with the mesh check: the search on the coarsened mesh, then its repeat on the case's mesh; their
    objectives are on different meshes, so each has its own series)."""
    label_r, reported = searches[-1]
    names = reported.names
    obj = reported.state["settings"].get("objective", "wls")
    best = reported.best()
    fig, ax = plt.subplots(figsize=(6, 5), constrained_layout=True)
    for i, (label, opt) in enumerate(searches):
        pts, ok, val = _search_series(opt)
        last = i == len(searches) - 1
        x = pts[:, 0]
        y = pts[:, 1] if len(names) > 1 else val
        ax.plot(x, y, "-", color="0.7" if last else "0.85", lw=0.8, zorder=1)
        if last:
            s = ax.scatter(x[ok], y[ok], c=val[ok], cmap="viridis" if obj == "r" else "viridis_r", zorder=2,
                           label=label)
        else:
            ax.scatter(x[ok], y[ok], marker="s", s=18, color="0.6", zorder=2, label=label)
        ax.scatter(x[~ok], y[~ok], marker="x", color="red", label="failed FE run" if last else None, zorder=3)
    if best:
        bx = best["point"][names[0]]
        by = best["point"][names[1]] if len(names) > 1 else best["values"][obj]
        ax.scatter([bx], [by], s=160, facecolors="none", edgecolors="k", label="reported estimate", zorder=4)
    lo = [q["lower"] for q in reported.state["parameters"]]
    hi = [q["upper"] for q in reported.state["parameters"]]
    ax.set_xlim(lo[0], hi[0])
    if len(names) > 1:
        ax.set_ylim(lo[1], hi[1])
    ax.set_xlabel(names[0])
    ax.set_ylabel(names[1] if len(names) > 1 else obj)
    fig.colorbar(s, ax=ax, label=f"{obj} ({label_r})")
    ax.legend(loc="best", fontsize=8)
    ax.set_title("design points and search path")
    save_figure(fig, surface_out, dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 3.5), constrained_layout=True)
    first = 1
    for label, opt in searches:
        _, ok, val = _search_series(opt)
        n = np.arange(first, first + len(val))
        first += len(val)
        line, = ax.plot(n[ok], val[ok], "o-", label=label)
        ax.plot(n[~ok], np.full((~ok).sum(), np.nanmax(val) if ok.any() else 0), "rx")
        running = np.fmin.accumulate(np.where(ok, val, np.inf)) if obj != "r" else \
            np.fmax.accumulate(np.where(ok, val, -np.inf))
        ax.step(n, running, where="post", color=line.get_color(), lw=0.8, ls="--")
    ax.set_xlabel("FE evaluation")
    ax.set_ylabel(f"{obj} (dashed: best so far)")
    ax.legend(fontsize=8)
    save_figure(fig, objective_out, dpi=110)
    plt.close(fig)

map_panels(sm.input.cal_map, sm.input.cal_compare, sm.output.maps, "calibration at the optimum", sm.params.cal_axis)
if "ver_map" in sm.input.keys():       # the verification part is optional
    map_panels(sm.input.ver_map, sm.input.ver_compare, sm.output.verification_maps, "verification part",
               sm.params.ver_axis)
if "fine_state" in sm.input.keys():
    from capfit.estimate.report import reported_search

    coarse, fine = load_optimiser(sm.input.state), load_optimiser(sm.input.fine_state)
    searches = [("search on the coarsened mesh", coarse)]
    if reported_search(coarse, fine) is fine:
        searches.append(("repeat on the case's mesh (mesh check)", fine))
else:
    searches = [("search", load_optimiser(sm.input.state))]
search_plots(searches, sm.output.surface, sm.output.objective)
