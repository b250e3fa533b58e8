"""``python -m capfit rsm``: the Box-Wilson optimiser, one round per call.

    python -m capfit rsm init -o STATE.json --param R=0.01:1.5 --param alpha=0.01:0.22 \\
                              --start R=0.3 --start alpha=0.05 [--objective ssr|r]
                              [--constraint rmse=0.05] [--maxdes N] [--absobj A] [--dvconv D]
                              [--region-half F] [--ccd face|inscribed] [--map map.nc]
    python -m capfit rsm ask STATE.json -o design.csv      # pending points (header only when done)
    python -m capfit rsm compare RESULT.nc MAP.nc --point R=0.3 --point alpha=0.05 -o values.json
    python -m capfit rsm tell STATE.json values.json ...   # one file per pending point
    python -m capfit rsm status STATE.json                 # JSON summary on stdout
    python -m capfit rsm region STATE.json -o region.json [--n-boot 1000] [--seed 0]

See docs/optimiser.md.
"""
from __future__ import annotations

import csv
import io
import json

from solver.atomic_io import write_text_atomic
from solver.validation import name_value_pairs

from .rsm.optimizer import DEFAULTS, Optimizer, point_key
from .workflow_io import to_builtins, write_json


def _float(text: str, what: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"{what}: {text!r} is not a number") from None


def _measurement(map_path):
    from .compare import measurement_matrix
    from .measure.densitymap import read_map

    return measurement_matrix(read_map(map_path))


def _init(args) -> int:
    bounds = {}
    for name, text in name_value_pairs(args.param, "--param").items():
        lo, sep, hi = text.partition(":")
        if not sep:
            raise ValueError(f"--param {name}={text}: expected NAME=LOWER:UPPER")
        bounds[name] = (_float(lo, f"--param {name} lower"), _float(hi, f"--param {name} upper"))
    start = {n: _float(v, f"--start {n}") for n, v in name_value_pairs(args.start, "--start").items()}
    settings = {k: getattr(args, k) for k in ("objective", "maxdes", "absobj", "dvconv", "region_half", "ccd")
                if getattr(args, k) is not None}
    con = name_value_pairs(args.constraint, "--constraint")
    if con:
        settings["constraint"] = {k: _float(v, f"--constraint {k}") for k, v in con.items()}
    meas = _measurement(args.map) if args.map else None
    opt = Optimizer.create(bounds, start, measurement=meas, **settings)
    opt.save(args.output)
    print(f"wrote {args.output}: {len(opt.ask())} points pending")
    return 0


def _ask(args) -> int:
    opt = Optimizer.from_state(args.state)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["key"] + opt.names)
    for k, p in zip(opt.keys(), opt.ask()):
        w.writerow([k] + [repr(p[n]) for n in opt.names])
    write_text_atomic(args.output, buf.getvalue())
    print(f"done: {opt.stopping_reason}" if opt.done else f"wrote {args.output}: {len(opt.ask())} points")
    return 0


def _compare(args) -> int:
    from solver.fe.result import read_result

    from .compare import compare
    from .measure.densitymap import read_map
    point = {n: _float(v, f"--point {n}") for n, v in name_value_pairs(args.point, "--point").items()}
    res, mp = read_result(args.result), read_map(args.map)
    try:
        out = compare(res, mp, n_sub=args.n_sub, method=args.method, measured=args.measured, at=args.at)
    except ValueError as exc:
        raise ValueError(f"{args.result} against {args.map}: {exc}") from None
    out = {"point": point, **out}
    # rsm tell would read a NaN as a value: refuse it, naming the quantities it reached
    finite = to_builtins(out, nonfinite_to_none=True)
    nonfinite = [k for k in sorted(out) if finite[k] != to_builtins(out[k], nonfinite_to_none=False)]
    if nonfinite:
        raise ValueError(f"{args.output} not written: the comparison of {args.result} against {args.map} "
                         f"gave non-finite {', '.join(nonfinite)} (a NaN in the simulated density?)")
    write_json(args.output, out)
    print(f"wrote {args.output}: {out['status']}")
    return 0


def _tell(args) -> int:
    opt = Optimizer.from_state(args.state)
    results = {}
    for path in args.values:
        with open(path) as fh:
            try:
                v = json.load(fh)
            except json.JSONDecodeError as exc:
                raise ValueError(f"{path}: not JSON ({exc})") from None
        pt = v.get("point")
        if not isinstance(pt, dict) or set(pt) != set(opt.names):
            raise ValueError(f"{path}: 'point' must give the parameters {opt.names}")
        v = {k: x for k, x in v.items() if k != "point"}
        results[point_key(opt.names, [float(pt[n]) for n in opt.names])] = v
    extra = sorted(set(results) - set(opt.keys()))
    if extra:
        raise ValueError(f"values for points that are not pending: {extra}")
    opt.tell(results)
    opt.save(args.output or args.state)
    print(f"done: {opt.stopping_reason}" if opt.done else f"{len(opt.ask())} points pending")
    return 0


def _status(args) -> int:
    opt = Optimizer.from_state(args.state)
    st = opt.state
    print(json.dumps({"done": opt.done, "stopping_reason": opt.stopping_reason, "phase": st["phase"],
                      "evaluations": opt.n_evaluations, "maxdes": st["settings"]["maxdes"],
                      "pending": opt.keys(), "best": opt.best()["point"] if opt.best() else None},
                     indent=1, sort_keys=True))
    return 0


def _region(args) -> int:
    opt = Optimizer.from_state(args.state)
    reg = opt.confidence_region(level=args.level, n_boot=args.n_boot, seed=args.seed)
    write_json(args.output, to_builtins(reg, nonfinite_to_none=True))
    for w in reg["warnings"]:
        print("warning:", w)
    print(f"wrote {args.output}")
    return 0


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("rsm", help="Box-Wilson response-surface optimiser (ask/tell rounds)",
                              description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="rsm_command", required=True)

    i = sub.add_parser("init", help="new optimiser state")
    i.add_argument("-o", "--output", required=True, help="state file to write (JSON)")
    i.add_argument("--param", action="append", required=True, metavar="NAME=LOWER:UPPER")
    i.add_argument("--start", action="append", required=True, metavar="NAME=VALUE")
    i.add_argument("--objective", choices=("ssr", "r"), help="minimise SSR (default) or maximise r")
    i.add_argument("--constraint", action="append", metavar="KEY=MAX", help="e.g. rmse=0.05")
    i.add_argument("--maxdes", type=int, help="evaluation budget (default 25 for k=2, scaled with k)")
    i.add_argument("--absobj", type=float, help=f"objective improvement tolerance (default {DEFAULTS['absobj']})")
    i.add_argument("--dvconv", type=float, help=f"step/region tolerance, coded (default {DEFAULTS['dvconv']})")
    i.add_argument("--region-half", type=float, help="initial half-width, fraction of each range (default 0.1)")
    i.add_argument("--ccd", choices=("face", "inscribed"))
    i.add_argument("--map", help="measured map (map.nc): stores density_by_specimen for the bootstrap")
    i.set_defaults(func=_init)

    a = sub.add_parser("ask", help="write the pending design points")
    a.add_argument("state")
    a.add_argument("-o", "--output", required=True, help="design CSV: key, then one column per parameter")
    a.set_defaults(func=_ask)

    c = sub.add_parser("compare", help="measures of one FE result against the measured map")
    c.add_argument("result", help="FE result (netCDF)")
    c.add_argument("map", help="measured map (netCDF)")
    c.add_argument("--point", action="append", required=True, metavar="NAME=VALUE")
    c.add_argument("-o", "--output", required=True, help="values JSON for 'rsm tell'")
    c.add_argument("--n-sub", type=int, default=10, help="sub-grid per photo side (default 10)")
    c.add_argument("--method", choices=("mesh", "interpolate"), help="default: mesh if polygons present")
    c.add_argument("--at", default="final", choices=("final", "pressed", "unloaded", "ejected"),
                   help="FE configuration: the result's last step (default) or the end of a named step")
    c.add_argument("--measured", default="density", choices=("density", "density_fit"),
                   help="measured map variable: specimen mean (default) or its polynomial fit")
    c.set_defaults(func=_compare)

    t = sub.add_parser("tell", help="report the pending points' values")
    t.add_argument("state")
    t.add_argument("values", nargs="+", help="values JSON files (from 'rsm compare'), one per pending point")
    t.add_argument("-o", "--output", help="state file to write (default: update STATE in place)")
    t.set_defaults(func=_tell)

    s = sub.add_parser("status", help="print a JSON summary of a state")
    s.add_argument("state")
    s.set_defaults(func=_status)

    r = sub.add_parser("region", help="confidence region of the calibrated parameters")
    r.add_argument("state")
    r.add_argument("-o", "--output", required=True, help="region JSON")
    r.add_argument("--level", type=float, default=0.95)
    r.add_argument("--n-boot", type=int, default=1000)
    r.add_argument("--seed", type=int, default=0)
    r.set_defaults(func=_region)
