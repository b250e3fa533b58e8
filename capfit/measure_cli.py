"""``python -m capfit measure``: micrographs + manifest -> map.nc (+ map.png)."""
from __future__ import annotations

import sys
from pathlib import Path

from .measure.imaging import Segmentation
from .measure.manifest import Plan, read_plan, with_exclusion


def segmentation_from(text: str, min_pore_area: int, background_order: int, pores: str = "dark") -> Segmentation:
    """--threshold isodata | otsu | fixed:VALUE | rgb:R,G,B; pores: dark | bright."""
    method, _, arg = text.partition(":")
    common = {"min_pore_area": min_pore_area, "background_order": background_order, "pores": pores}
    try:
        if method == "fixed":
            return Segmentation("fixed", value=float(arg), **common)
        if method == "rgb":
            return Segmentation("rgb", rgb=tuple(float(v) for v in arg.split(",")), **common)
    except ValueError:
        raise ValueError(f"--threshold {text!r}: use fixed:VALUE (fraction of the solid brightness) or rgb:R,G,B (0-255)") from None
    if arg:
        raise ValueError(f"--threshold {text!r}: {method} takes no value")
    return Segmentation(method, **common)


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("measure", help="measured density map from micrographs (docs/micrographs.md)",
                              description=__doc__)
    p.add_argument("manifest", help="manifest CSV (image, specimen, x, y, width, height[, row, col, mask])")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--case", help="case YAML with a measurement: mapping (registration, edges, exclusion)")
    src.add_argument("--theoretical-density", type=float, metavar="RHO",
                     help="g/cm3; the photo frame is taken as the section frame, no edge exclusion")
    p.add_argument("--exclude", type=int, nargs=2, metavar=("COLUMNS", "ROWS"),
                   help="edge exclusion where the case file gives none (the workflow's measurement.exclude); "
                        "a different one in the case file is refused")
    p.add_argument("-o", "--output", required=True, help="map.nc to write")
    p.add_argument("--png", help="picture of the map (default: the output's name with .png)")
    p.add_argument("--threshold", default="isodata", help="isodata (default) | otsu | fixed:VALUE | rgb:R,G,B")
    p.add_argument("--scope", choices=("image", "set"), default="image", help="automatic threshold per image or per set")
    p.add_argument("--pores", choices=("dark", "bright"), default="dark",
                   help="pores dark on bright solid (default, a bright-field section) or bright (inverted, dark field)")
    p.add_argument("--min-pore-area", type=int, default=0, metavar="PX", help="pores smaller than this count as solid")
    p.add_argument("--background-order", type=int, default=2, help="illumination polynomial order (0: none)")
    p.add_argument("--order", type=int, default=4, help="polynomial map order (default 4, Equation 27)")
    p.add_argument("--contrast-margin", type=float, default=0.15, help="warn when a photo's contrast departs "
                   "from the set's median by more than this fraction")
    p.add_argument("--threshold-margin", type=float, default=0.10, help="same for the threshold")
    p.add_argument("--outlier-k", type=float, default=3.5, help="outlier limit in robust standard deviations")
    p.add_argument("--drop-outliers", action="store_true", help="leave flagged specimen values out of the mean")
    p.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    p.set_defaults(func=run)


def run(args) -> int:
    from .measure.densitymap import write_dataset, write_png
    from .measure.densitymap_measure import Settings, measure

    if args.case:
        plan = read_plan(args.case)
        if args.exclude is not None:
            plan = with_exclusion(plan, dict(zip(("columns", "rows"), args.exclude)), "--exclude")
    else:
        if not 0 < args.theoretical_density <= 30:
            raise ValueError(f"--theoretical-density {args.theoretical_density}: allowed (0, 30] g/cm3")
        plan = Plan(theoretical_density=args.theoretical_density)
    seg = segmentation_from(args.threshold, args.min_pore_area, args.background_order, args.pores)
    settings = Settings(segmentation=seg, threshold_scope=args.scope, order=args.order,
                        contrast_margin=args.contrast_margin, threshold_margin=args.threshold_margin,
                        outlier_k=args.outlier_k, drop_outliers=args.drop_outliers, workers=args.workers)
    ds, warnings = measure(args.manifest, plan, settings)
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)
    out = Path(args.output)
    write_dataset(ds, out)
    write_png(ds, args.png or out.with_suffix(".png"))
    n_out = int(ds["outlier"].sum())
    print(f"{out}: {ds.sizes['photo']} positions x {ds.sizes['specimen']} specimens, "
          f"{int(ds['excluded'].sum())} edge-excluded, {n_out} outlier values flagged; "
          f"order-{ds.attrs['fit_order']} fit R2={ds.attrs['fit_r2']:.4f} RMSE={ds.attrs['fit_rmse']:.4f} g/cm3")
    cv = ", ".join(f"{int(o)}: {v:.4f}" for o, v in zip(ds["order"].values, ds["cv_rmse"].values) if v == v)
    print(f"leave-one-out RMSE by order (g/cm3): {cv or 'no order supported'}")
    return 0
