"""``python -m solver``: the solver's command line.

Subcommands live in their own modules, each providing ``add_parser(subparsers)``
with a ``func`` default that returns an exit code.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from .card import CardError

SUBCOMMANDS = ("solver.driver", "solver.fe.cli", "solver.fe3d.cli")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m solver", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name in SUBCOMMANDS:
        importlib.import_module(name).add_parser(sub)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except CardError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
