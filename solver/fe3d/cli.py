"""``python -m solver drawing`` and ``python -m solver section``: the prismatic parts' commands.

``drawing CASE.yaml -o PART.png [--section X,Y,DX,DY]`` draws a prismatic case (outline, holes,
punch regions, mirror planes, radii and centres; punch-face heights at fill and final), with the
measured section line if given.

``section RESULT.nc --plane X,Y,DX,DY -o SECTION.nc [--spacing MM]`` cuts a prismatic result by the
vertical plane through (X, Y) along (DX, DY) and writes the density on it as a section dataset
in (s, z) that the comparison stage reads like an axisymmetric result (:mod:`solver.fe3d.section`).
"""
from __future__ import annotations

from pathlib import Path

from ..card import CardError


def _plane(text: str, option: str):
    try:
        x, y, dx, dy = (float(v) for v in text.split(","))
    except ValueError:
        raise CardError(f"{option} {text!r}: expected X,Y,DX,DY (mm; a point and a direction in the plane)") from None
    if dx == 0.0 and dy == 0.0:
        raise CardError(f"{option} {text!r}: the direction DX,DY must not be zero")
    return (x, y), (dx, dy)


def add_parser(subparsers) -> None:
    d = subparsers.add_parser("drawing", help="draw a prismatic case (PNG)",
                              description="Draw a prismatic case: outline, regions, radii, punch heights.")
    d.add_argument("case", type=Path, metavar="CASE.yaml")
    d.add_argument("-o", "--output", required=True, type=Path, metavar="PART.png")
    d.add_argument("--section", metavar="X,Y,DX,DY", help="the measured section line to draw")
    d.set_defaults(func=_drawing)
    s = subparsers.add_parser("section", help="density of a prismatic result on a vertical plane",
                              description="Cut a prismatic result by a vertical plane; write the section dataset.")
    s.add_argument("result", type=Path, metavar="RESULT.nc")
    s.add_argument("--plane", required=True, metavar="X,Y,DX,DY", help="point (mm) and in-plane direction")
    s.add_argument("-o", "--output", required=True, type=Path, metavar="SECTION.nc")
    s.add_argument("--spacing", type=float, metavar="MM", help="sampling cell size (default: a quarter element)")
    s.set_defaults(func=_section)


def _drawing(args) -> int:
    from ..fe.case import load_case
    from .drawing import draw

    if args.output.suffix.lower() != ".png":
        raise CardError(f"-o {args.output}: the drawing is a .png")
    case = load_case(args.case)
    if getattr(case, "geometry", None) is None:
        raise CardError(f"{args.case}: not a prismatic case (geometry: prismatic); draw axisymmetric cases "
                        "with python -m solver mesh")
    draw(case, args.output, section=_plane(args.section, "--section") if args.section else None)
    print(f"-> {args.output}")
    return 0


def _section(args) -> int:
    from ..fe.result import ResultFileError, read_result, write_result
    from .section import section

    point, direction = _plane(args.plane, "--plane")
    if args.output.suffix.lower() != ".nc":
        raise CardError(f"-o {args.output}: the section dataset is a .nc")
    try:
        ds = read_result(args.result)
    except ResultFileError as exc:
        raise CardError(str(exc)) from None
    try:
        out = section(ds, point, direction, args.spacing)
    except ValueError as exc:
        raise CardError(f"{args.result}: {exc}") from None
    write_result(out, args.output)
    print(f"{out.sizes['element']} section cells -> {args.output}")
    return 0
