"""``python -m capfit labtests``: simulate or synthesise material tests of a lab-test sheet.

    python -m capfit labtests simulate SHEET --material CARD [--set R=0.88 ...]
    python -m capfit labtests synth PLAN --material CARD --set R=0.88 --set alpha=0.09 --seed 1 -o OUT.csv
    python -m capfit labtests synth PLAN --case CASE --set R=0.88 ... --seed 1 -o OUT.csv

``simulate`` prints each test's simulated value (and the measured one, with its residual in
sigma; for a strength test also the compact's density and where its peak lies: on the shear
line, on the transition arc or at the cap's corner); ``synth`` writes the plan's tests as measured on the virtual material (simulated values
plus Gaussian noise of each row's sigma, seeded): a virtual lab's material tests.
"""
from __future__ import annotations

from .cli import UserError


def _card(args):
    """The material card of --material, or of the FE case --case (whose --set may also name its design
    values mu, mu_scale, hardening_scale), with the --set values."""
    from solver.card import CardError, load_material
    from solver.fe.cli import number_assignments

    if (args.material is None) == (args.case is None):
        raise UserError("give exactly one of --material CARD and --case CASE")
    try:
        values = number_assignments(args.set or [])
        if args.case is not None:
            from solver.fe.case import load_case, with_design_values   # its errors are CardErrors

            return with_design_values(load_case(args.case), values).material
        card = load_material(args.material)
        return card.with_values(**values) if values else card
    except CardError as exc:
        raise UserError(str(exc)) from None


def _run(args) -> int:
    from .labtests import LabTestError, check_lab_tests, read_lab_tests, simulate_details, synthesise, write_lab_tests

    try:
        card = _card(args)
        tests = read_lab_tests(args.sheet, require_values=False)
        check_lab_tests(tests, card)        # what the workflow refuses before any work
        if args.action == "simulate":
            for t, d in zip(tests, simulate_details(card, tests)):
                q = d[t.quantity]
                extra = "" if t.value != t.value else f"  measured {t.value:.4g}, residual {(q - t.value) / t.sigma:+.2f} sigma"
                if "surface" in d:
                    where = {"shear": "on the shear line", "transition": "on the transition arc",
                             "cap": "at the cap's corner"}[d["surface"]]
                    extra += f"  (compact {d['compact_density_g_cm3']:.4g} g/cm3; peak {where})"
                print(f"line {t.line}: {t.label} = {q:.6g}{extra}")
            return 0
        if args.output is None or args.seed is None:
            raise UserError("synth needs -o OUT.csv and --seed N")
        tests = synthesise(card, tests, args.seed)
        write_lab_tests(tests, args.output)
        print(f"wrote {len(tests)} tests to {args.output}")
        return 0
    except LabTestError as exc:
        raise UserError(str(exc)) from None


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("labtests", help="simulate or synthesise material tests (lab-test sheets)",
                              description=__doc__.splitlines()[0])
    p.add_argument("action", choices=("simulate", "synth"))
    p.add_argument("sheet", help="lab-test sheet (CSV: test,preload_MPa,pressure_MPa,strain,quantity,value,sigma; test one of "
                        "constant_p_shear, triaxial, closed_die, uniaxial, brazilian)")
    p.add_argument("--material", help="material card (YAML)")
    p.add_argument("--case", help="FE case (YAML) whose material to use, instead of --material")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help="replace a card value (repeatable)")
    p.add_argument("--seed", type=int, help="seed of the measurement noise (synth)")
    p.add_argument("-o", "--output", help="measured sheet to write (synth)")
    p.set_defaults(func=_run)
