"""``python -m capfit``: the calibration tools' command line.

Each subcommand lives in its own module, which provides ``add_parser(subparsers)``
registering a parser whose ``func`` default takes the parsed args and returns an
exit code.
"""
from __future__ import annotations

import argparse
import importlib
import sys

#: the subcommands and their modules, each providing add_parser(subparsers)
SUBCOMMANDS = {"measure": "capfit.measure_cli", "synth": "capfit.synth_cli", "material": "capfit.material_cli",
               "abaqus": "capfit.abaqus_cli", "rsm": "capfit.rsm_cli", "labtests": "capfit.labtests_cli",
               "press": "capfit.press_cli"}


class UserError(Exception):
    """A bad input the user can fix: printed as one line, exit status 2."""


def build_parser(argv=None) -> argparse.ArgumentParser:
    """The parser; for a command line naming a subcommand (``argv``, default sys.argv[1:]) only its
    module is imported (all of them cost about 0.75 s more than measure's own, per workflow job)."""
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(prog="python -m capfit", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    named = argv[0] if argv and argv[0] in SUBCOMMANDS else None
    for command, module in SUBCOMMANDS.items():
        if named in (None, command):
            importlib.import_module(module).add_parser(sub)
    return parser


def main(argv=None) -> int:
    args = build_parser(argv).parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (UserError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
