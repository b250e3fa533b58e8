"""``python -m capfit synth``: synthetic micrographs of a density field, with manifest and case file."""
from __future__ import annotations


import numpy as np

from .synth import (Grid, Optics, PoreModel, VirtualExperiment, field_from_netcdf, photo_average_from_netcdf,
                    specimens_with_scatter)

#: Names an --field expression may use besides r and z (mm).
FIELD_NAMES = {name: getattr(np, name) for name in
               ("exp", "log", "sqrt", "sin", "cos", "tanh", "abs", "minimum", "maximum", "clip", "pi", "where")}


def field_from_expression(text: str):
    """rho(r, z) from a numpy expression such as '6.4 + 0.05*(z - 11)'."""
    code = compile(text, "--field", "eval")
    for name in code.co_names:
        if name not in FIELD_NAMES and name not in ("r", "z"):
            raise ValueError(f"--field: unknown name {name!r}; allowed r, z, {', '.join(FIELD_NAMES)}")

    def density(r, z):
        value = eval(code, {"__builtins__": {}}, {**FIELD_NAMES, "r": r, "z": z})
        return np.broadcast_to(np.asarray(value, float), np.shape(r))
    return density


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("synth", help="synthetic micrographs of a density field (docs/micrographs.md)",
                              description=__doc__)
    p.add_argument("outdir", help="folder for the photos, manifest.csv, truth.csv, case.yaml")
    f = p.add_mutually_exclusive_group(required=True)
    f.add_argument("--field", help="density expression in r, z (mm) -> g/cm3, e.g. '6.4 + 0.05*(z - 11)'")
    f.add_argument("--field-nc", help="netCDF with a density variable and r, z (an FE result)")
    p.add_argument("--variable", default="density", help="variable of --field-nc (default density)")
    p.add_argument("--theoretical-density", type=float, required=True, metavar="RHO", help="g/cm3")
    p.add_argument("--r", nargs=2, type=float, required=True, metavar=("LO", "HI"), help="measured region, mm")
    p.add_argument("--z", nargs=2, type=float, required=True, metavar=("LO", "HI"), help="measured region, mm")
    p.add_argument("--symmetry", nargs="*", default=[], choices=("r_min", "r_max", "z_min", "z_max"),
                   help="region boundaries that are symmetry lines")
    p.add_argument("--photo", nargs=2, type=float, default=(0.65, 0.50), metavar=("W", "H"), help="mm")
    p.add_argument("--pixels", nargs=2, type=int, default=(400, 300), metavar=("W", "H"), help="px per photo")
    p.add_argument("--specimens", nargs="+", default=["A"], help="specimen names")
    p.add_argument("--specimen-scatter", type=float, default=0.0,
                   help="SD of each specimen's relative-density offset (drawn from the seed)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--format", choices=("png", "tif", "jpg"), default="png")
    p.add_argument("--bit-depth", type=int, choices=(8, 16), default=8)
    p.add_argument("--rgb", action="store_true", help="tinted RGB photos (solid yellowish)")
    o = Optics()
    p.add_argument("--illumination", type=float, default=o.illumination, help="+- relative gradient across a photo")
    p.add_argument("--gain", type=float, default=o.gain, help="+- photo-to-photo gain")
    p.add_argument("--contrast-jitter", type=float, default=o.contrast_jitter, help="+- photo-to-photo contrast")
    p.add_argument("--blur", type=float, default=o.blur, help="Gaussian blur sigma, px")
    p.add_argument("--noise", type=float, default=o.noise, help="sensor noise SD, fraction of full scale")
    p.add_argument("--pore-radius", type=float, default=PoreModel().median_radius, help="median pore radius, px")
    p.set_defaults(func=run)


def _check_options(args) -> None:
    """Options the generator would misread, named by flag before any file is written."""
    from .cli import UserError

    for flag, (lo, hi) in (("--r", args.r), ("--z", args.z)):
        if not lo < hi:
            raise UserError(f"{flag} {lo:g} {hi:g}: the first value must be the smaller (the region, mm)")
    if not args.theoretical_density > 0:
        raise UserError(f"--theoretical-density {args.theoretical_density:g}: must be > 0 g/cm3")
    if min(args.photo) <= 0:
        raise UserError(f"--photo {args.photo[0]:g} {args.photo[1]:g}: photo sizes must be > 0 mm")


def run(args) -> int:
    _check_options(args)
    density = field_from_expression(args.field) if args.field else field_from_netcdf(args.field_nc, args.variable)
    specimens = specimens_with_scatter(args.specimens, args.specimen_scatter, args.seed)
    optics = Optics(illumination=args.illumination, gain=args.gain, contrast_jitter=args.contrast_jitter,
                    blur=args.blur, noise=args.noise, bit_depth=args.bit_depth,
                    tint=(1.0, 0.93, 0.62) if args.rgb else None)
    exp = VirtualExperiment(density=density, theoretical_density=args.theoretical_density,
                            grid=Grid(tuple(args.r), tuple(args.z), args.photo[0], args.photo[1], tuple(args.pixels)),
                            specimens=specimens, pores=PoreModel(median_radius=args.pore_radius), optics=optics,
                            seed=args.seed, image_format=args.format, symmetry=tuple(args.symmetry),
                            photo_average=None if args.field else photo_average_from_netcdf(args.field_nc, args.variable))
    manifest = exp.write(args.outdir)
    print(f"{manifest}: {len(exp.photos())} photos; truth in {manifest.with_name('truth.csv')}, "
          f"registration in {manifest.with_name('case.yaml')}")
    return 0
