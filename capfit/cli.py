"""``python -m capfit``: the calibration tools' command line.

Each subcommand lives in its own module, which provides ``add_parser(subparsers)``
registering a parser whose ``func`` default takes the parsed args and returns an
exit code.
"""
from __future__ import annotations

import argparse
import importlib
import sys

#: the modules of the subcommands, each providing add_parser(subparsers)
SUBCOMMANDS = ("capfit.measure_cli", "capfit.synth_cli", "capfit.material_cli", "capfit.abaqus_cli",
               "capfit.rsm_cli", "capfit.labtests_cli",
               "capfit.press_cli")


class UserError(Exception):
    """A bad input the user can fix: printed as one line, exit status 2."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m capfit", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name in SUBCOMMANDS:
        importlib.import_module(name).add_parser(sub)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (UserError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
