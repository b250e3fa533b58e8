"""``python -m capfit abaqus``: material keywords out/in, and ``.dat`` element prints in.

    python -m capfit abaqus export CARD.yaml -o material.inp
    python -m capfit abaqus import DECK.inp -o CARD.yaml [--material NAME]
                                 [--fill-density RHO0] [--theoretical-density RHO_TH]
    python -m capfit abaqus dat JOB.dat -o map.nc [--length-unit mm|m|cm|in]
                                 [--card CARD.yaml | --fill-density RHO0 [--ev-pl0 EV0]]

See docs/abaqus.md.
"""
from __future__ import annotations

import sys

from solver.atomic_io import write_text_atomic
from solver.card import load_material

from .abaqus.datprint import LENGTH_UNITS, simulated_map, write_netcdf
from .abaqus.export import HARDENING_POINTS, MODULUS_POINTS, export_text
from .abaqus.import_ import import_card


def _export(args) -> int:
    card = load_material(args.card)
    text = export_text(card, name=args.name, modulus_points=args.modulus_points,
                       hardening_points=args.hardening_points, source=str(args.card))
    write_text_atomic(args.output, text)
    print(f"wrote {args.output}")
    return 0


def _import(args) -> int:
    notes = []
    card = import_card(args.deck, args.material, args.fill_density, args.theoretical_density, notes)
    for note in notes:
        print(f"note: {note}", file=sys.stderr)
    write_text_atomic(args.output, f"# imported from {args.deck} by python -m capfit abaqus import\n"
                      + card.to_yaml())
    print(f"wrote {args.output}")
    return 0


def _dat(args) -> int:
    rho0, ev0 = args.fill_density, args.ev_pl0
    if args.card:
        card = load_material(args.card)
        rho0, ev0 = card.fill_density, card.ev_pl0
    ds = simulated_map(args.dat, args.length_unit, rho0, ev0 if ev0 is not None else 0.0)
    write_netcdf(ds, args.output)
    print(f"wrote {args.output}: {ds.sizes['element']} elements (step {ds.attrs['step']},"
          f" increment {ds.attrs['increment']})")
    return 0


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("abaqus", help="ABAQUS material keywords and .dat element prints",
                              description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="abaqus_command", required=True)

    e = sub.add_parser("export", help="material card -> *Elastic, *Cap Plasticity, *Cap Hardening")
    e.add_argument("card", help="material card (YAML)")
    e.add_argument("-o", "--output", required=True, help="keyword file to write (.inp)")
    e.add_argument("--name", default="POWDER", help="*Material name (default POWDER)")
    e.add_argument("--modulus-points", type=int, default=MODULUS_POINTS,
                   help=f"relative densities tabulating E = a exp(b rho) (default {MODULUS_POINTS})")
    e.add_argument("--hardening-points", type=int, default=HARDENING_POINTS,
                   help=f"pressures tabulating the (W, D) law (default {HARDENING_POINTS})")
    e.set_defaults(func=_export)

    i = sub.add_parser("import", help="ABAQUS deck -> material card")
    i.add_argument("deck", help="ABAQUS input file (.inp)")
    i.add_argument("-o", "--output", required=True, help="material card to write (YAML)")
    i.add_argument("--material", help="*Material name, when the deck has several")
    i.add_argument("--fill-density", type=float, help="g/cm3; overrides the deck's capfit comment")
    i.add_argument("--theoretical-density", type=float, help="g/cm3; overrides the deck's capfit comment")
    i.set_defaults(func=_import)

    d = sub.add_parser("dat", help=".dat element print of COORD, PEQC4 -> simulated-map dataset")
    d.add_argument("dat", help="ABAQUS .dat file")
    d.add_argument("-o", "--output", required=True, help="netCDF dataset to write")
    d.add_argument("--length-unit", choices=sorted(LENGTH_UNITS), default="mm",
                   help="length unit of the deck's coordinates (default mm)")
    d.add_argument("--card", help="material card giving fill_density and ev_pl0 (for density_pl)")
    d.add_argument("--fill-density", type=float, help="g/cm3, for density_pl")
    d.add_argument("--ev-pl0", type=float, help="initial ev_pl (default 0)")
    d.set_defaults(func=_dat)
