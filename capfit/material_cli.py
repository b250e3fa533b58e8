"""``python -m capfit material``: material cards from test sheets (docs/material-tests.md).

    python -m capfit material elastic BARS.csv [--theoretical-density 7.85] [--law exponential|power]
    python -m capfit material strength STRENGTH.csv
    python -m capfit material card --fill-density 3.2 --theoretical-density 7.85 --R 0.88 --alpha 0.05
        [--bars BARS.csv | --E MPA --nu NU] [--strength STRENGTH.csv | --d MPA --beta DEG]
        (--isostatic ISO.csv | --closed-die DIE.csv) [--ev-pl0 0.01] [--K 1]
        [--modulus-law exponential|power|table] [--poisson-law constant|linear|table]
        [--hardening-law table|equation12|exponential] [--under-load] [--pb-initial MPA]
        -o CARD.yaml [--report REPORT.json]
"""
from __future__ import annotations

import json
import sys

import pandas as pd

from solver.atomic_io import write_text_atomic

from .reductions.build import build_card, reduce_bars, reduce_strength
from .reductions.elastic import EDITION, fit_modulus, fit_poisson
from .reductions.sheets import read_sheet
from .workflow_io import to_builtins, write_json


def _elastic(args) -> int:
    bars, table = reduce_bars(read_sheet(args.bars, "bars"), str(args.bars))
    print(f"# {EDITION}: E, G in MPa, density in g/cm3")
    pd.DataFrame([b.__dict__ for b in bars]).to_csv(sys.stdout, index=False, float_format="%.6g")
    print("# per density")
    pd.DataFrame({k: getattr(table, k) for k in ("density", "E", "G", "nu", "count")}).to_csv(
        sys.stdout, index=False, float_format="%.6g")
    if table.density.size >= 2:
        print("# fits:", json.dumps(fit_modulus(table.density, table.E, args.law).to_dict()))
        print("# fits:", json.dumps(fit_poisson(table.density, table.nu).to_dict()))
    return 0


def _strength(args) -> int:
    st = reduce_strength(read_sheet(args.strength, "strength"), str(args.strength))
    print("# stresses and d in MPa, beta in degrees, density in g/cm3")
    pd.DataFrame({k: getattr(st, k) for k in ("density", "sigma_c", "sigma_t", "d", "beta")}).to_csv(
        sys.stdout, index=False, float_format="%.6g")
    return 0


def _card(args) -> int:
    sheets, sources = {}, {}
    for kind, path in (("bars", args.bars), ("strength", args.strength), ("isostatic", args.isostatic),
                       ("closed_die", args.closed_die)):
        if path:
            sheets[kind], sources[kind] = read_sheet(path, kind), str(path)
    card, report = build_card(
        fill_density=args.fill_density, theoretical_density=args.theoretical_density, R=args.R,
        alpha=args.alpha, K=args.K, ev_pl0=args.ev_pl0, sources=sources, E=args.E, nu=args.nu, d=args.d,
        beta=args.beta, modulus_law=args.modulus_law, poisson_law=args.poisson_law,
        hardening_law=args.hardening_law, under_load=args.under_load, pb_initial=args.pb_initial, **sheets)
    from solver.card import load_material

    text = load_material(card, source=str(args.output)).to_yaml()
    header = "# built by python -m capfit material card from " + ", ".join(sources.values()) + "\n"
    write_text_atomic(args.output, header + text)
    if args.report:
        write_json(args.report, to_builtins(report, nonfinite_to_none=True))
    print(f"wrote {args.output}")
    return 0


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("material", help="material cards from test sheets",
                              description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="material_command", required=True)

    e = sub.add_parser("elastic", help=f"E, G, nu from resonant frequencies ({EDITION})")
    e.add_argument("bars")
    e.add_argument("--law", choices=("exponential", "power"), default="exponential")
    e.set_defaults(func=_elastic)

    s = sub.add_parser("strength", help="d, beta from uniaxial + Brazilian-disc strengths")
    s.add_argument("strength")
    s.set_defaults(func=_strength)

    c = sub.add_parser("card", help="build a material card from test sheets")
    c.add_argument("--fill-density", type=float, required=True, help="g/cm3")
    c.add_argument("--theoretical-density", type=float, required=True, help="g/cm3")
    c.add_argument("--R", type=float, required=True, help="cap eccentricity (calibrated later)")
    c.add_argument("--alpha", type=float, required=True, help="transition parameter (calibrated later)")
    c.add_argument("--K", type=float, default=1.0)
    c.add_argument("--ev-pl0", type=float, default=0.0)
    c.add_argument("--bars", help="resonant-frequency sheet")
    c.add_argument("--E", type=float, help="MPa, when no bars sheet")
    c.add_argument("--nu", type=float, help="when no bars sheet")
    c.add_argument("--strength", help="uniaxial + Brazilian sheet")
    c.add_argument("--d", type=float, help="MPa, when no strength sheet")
    c.add_argument("--beta", type=float, help="degrees, when no strength sheet")
    c.add_argument("--isostatic", help="isostatic compaction sheet")
    c.add_argument("--closed-die", help="closed-die compaction sheet (uses R and alpha)")
    c.add_argument("--modulus-law", choices=("exponential", "power", "table"), default="exponential")
    c.add_argument("--poisson-law", choices=("constant", "linear", "table"), default="constant")
    c.add_argument("--hardening-law", choices=("table", "equation12", "exponential"), default="table")
    c.add_argument("--under-load", action="store_true",
                   help="densities were measured under load: remove the elastic strain p/K_bulk")
    c.add_argument("--pb-initial", type=float, help="MPa, first table pressure at ev_pl0")
    c.add_argument("-o", "--output", required=True, help="material card to write (YAML)")
    c.add_argument("--report", help="JSON report of the reductions and fits")
    c.set_defaults(func=_card)
