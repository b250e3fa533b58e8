"""A dimensioned drawing of a prismatic case: top view of the outline and side view of the punches.

``draw(case, path)`` writes a PNG: left, the outline in (x, y) with its holes,
punch regions (shaded by column), mirror planes (dash-dot) and the section
line of the measurement if given; every circular arc and circle labelled with
its radius and centre, every straight edge's end points listed in a table.
Right, per column, the punch-face heights at fill and at the end of pressing
(bars from lower to upper face), with the compression ratio.  The drawing is
made from the case file alone, so it is the part the solver meshes.
"""
from __future__ import annotations

import numpy as np

#: colours of the columns' regions (cycled)
COLOURS = ("#9ecae1", "#fdae6b", "#a1d99b", "#bcbddc", "#fdd0a2", "#c7e9c0")


def _loop_xy(loop, n=64):
    pts = []
    for seg in loop.segments:
        ts = np.linspace(0.0, 1.0, n if seg.is_arc else 2)[:-1]
        pts += list(seg.point(ts))
    pts.append(pts[0])
    return np.array(pts)


def draw(case, path, section=None) -> None:
    """Write the drawing of ``case`` (a prismatic case) to ``path`` (PNG).  ``section``: optional
    (point (2,), direction (2,)) of the measured section line."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = case.geometry
    fig, (top, side) = plt.subplots(1, 2, figsize=(13, 6), gridspec_kw={"width_ratios": [1.6, 1.0]})
    for k, region in enumerate(g.regions):
        xy = _loop_xy(region)
        top.fill(xy[:, 0], xy[:, 1], color=COLOURS[k % len(COLOURS)], alpha=0.6, lw=0,
                 label=f"region {k}: lower_{k} / upper_{k}")
    # regions listed later may lie inside earlier ones; redraw the inner loops on top
    for k, inner in enumerate(g.region_inner):
        for kind, i in inner:
            if kind == "region":
                xy = _loop_xy(g.regions[i])
                top.fill(xy[:, 0], xy[:, 1], color=COLOURS[i % len(COLOURS)], alpha=1.0, lw=0)
    for hole in g.holes:
        xy = _loop_xy(hole)
        top.fill(xy[:, 0], xy[:, 1], color="white", lw=0)
    for loop, style in [(g.outline, "k-")] + [(h, "k-") for h in g.holes] + [(r, "k:") for r in g.regions]:
        xy = _loop_xy(loop)
        top.plot(xy[:, 0], xy[:, 1], style, lw=1.0)
    labelled = set()
    for loop in (g.outline, *g.holes, *g.regions):
        for seg in loop.segments:
            if not seg.is_arc:
                continue
            key = (round(seg.centre[0], 6), round(seg.centre[1], 6), round(seg.radius, 6))
            if key in labelled:
                continue
            labelled.add(key)
            mid = seg.point(0.5)[0]
            top.annotate(f"R {seg.radius:g}\nabout ({seg.centre[0]:g}, {seg.centre[1]:g})", mid,
                         xytext=(6, 6), textcoords="offset points", fontsize=7)
    span = g.scale
    for m in g.mirrors:
        q, n = np.asarray(m.point), np.asarray(m.normal)
        t = np.array([-n[1], n[0]])
        ends = np.array([q - span * t, q + span * t])
        top.plot(ends[:, 0], ends[:, 1], "-.", color="tab:red", lw=1.0)
        top.annotate(m.key, q + 0.45 * span * t, color="tab:red", fontsize=7)
    if section is not None:
        q, d = np.asarray(section[0], float), np.asarray(section[1], float)
        d = d / np.linalg.norm(d)
        ends = np.array([q - span * d, q + span * d])
        top.plot(ends[:, 0], ends[:, 1], "--", color="tab:blue", lw=1.2, label="measured section")
    xy = _loop_xy(g.outline)
    pad = 0.08 * span
    top.set_xlim(xy[:, 0].min() - pad, xy[:, 0].max() + pad)
    top.set_ylim(xy[:, 1].min() - pad, xy[:, 1].max() + pad)
    top.set_aspect("equal")
    top.set_xlabel("x, mm")
    top.set_ylabel("y, mm")
    top.set_title(f"outline (area {g.full_area:.1f} mm2; modelled fraction {g.area_fraction:g})")
    top.legend(loc="lower left", fontsize=7)
    top.grid(alpha=0.3)
    for k, c in enumerate(case.columns):
        for x0, lo, hi, label in ((k - 0.2, c.fill_lo, c.fill_hi, "fill"), (k + 0.2, c.final_lo, c.final_hi, "final")):
            side.bar(x0, hi - lo, bottom=lo, width=0.35, color=COLOURS[k % len(COLOURS)],
                     edgecolor="k", alpha=0.5 if label == "fill" else 1.0)
            side.annotate(f"{hi:g}", (x0, hi), ha="center", va="bottom", fontsize=7)
            side.annotate(f"{lo:g}", (x0, lo), ha="center", va="top", fontsize=7)
        side.annotate(f"CR {c.compression_ratio:.3g}", (k, c.final_hi), xytext=(0, 14),
                      textcoords="offset points", ha="center", fontsize=8)
    side.set_xticks(range(len(case.columns)))
    side.set_xticklabels([f"region {k}\nfill | final" for k in range(len(case.columns))], fontsize=8)
    side.set_ylabel("z of the punch faces, mm")
    side.set_title("punch faces: fill (light) and end of pressing")
    side.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    from ..atomic_io import save_figure

    save_figure(fig, path, close=True, dpi=130, format="png")
