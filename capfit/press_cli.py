"""``python -m capfit press``: simulate or synthesise a press record from an FE result.

    python -m capfit press simulate RECORD --result RESULT.nc
    python -m capfit press synth PLAN --result RESULT.nc --seed 1 -o RECORD.csv

``simulate`` prints each reading's FE force beside the measured one; ``synth`` writes the plan's
readings as measured on the FE result (a virtual part): FE force plus Gaussian noise of each
row's sigma_kN, seeded.
"""
from __future__ import annotations

from .cli import UserError


def _run(args) -> int:
    from solver.fe.result import read_result

    from .press import (PressRecordError, read_press_record, record_names, simulate_press, synthesise_press,
                        write_press_record)

    if args.action == "synth" and (args.output is None or args.seed is None):
        raise UserError("synth needs -o RECORD.csv and --seed N")
    res = read_result(args.result)
    if args.action == "synth" and res.attrs["status"] != "converged":
        raise UserError(f"{args.result}: the FE run did not converge ({res.attrs['message']}); no press record "
                        "can be synthesised from it")
    try:
        record = read_press_record(args.record, punch_names=record_names(res), require_values=args.action == "simulate")
    except PressRecordError as exc:
        raise UserError(str(exc)) from None
    if args.action == "simulate":
        for rd, f in zip(record, simulate_press(res, record, str(args.record))):
            print(f"line {rd.line}: {rd.label}: FE {f:.4g} kN, measured {rd.force:.4g} kN, "
                  f"residual {(f - rd.force) / rd.sigma:+.2f} sigma")
        return 0
    write_press_record(synthesise_press(res, record, args.seed), args.output)
    print(f"wrote {len(record)} readings to {args.output}")
    return 0


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("press", help="simulate or synthesise a press record (punch force vs travel)",
                              description=__doc__.splitlines()[0])
    p.add_argument("action", choices=("simulate", "synth"))
    p.add_argument("record", help="press record or plan (CSV: punch,displacement_mm,force_kN,sigma_kN)")
    p.add_argument("--result", required=True, help="FE result (result.nc of python -m solver run)")
    p.add_argument("--seed", type=int, help="seed of the measurement noise (synth)")
    p.add_argument("-o", "--output", help="record to write (synth)")
    p.set_defaults(func=_run)
