"""Which lab tests separate R from alpha: finite-difference sensitivities of every lab-test kind.

    python bench/labtest_sensitivity.py [--card config/ring-material.yaml] [--R 0.88] [--alpha 0.09]
                                        [--set beta=60 ...]

Prints, for the card at (R, alpha), each test's simulated value, the central differences
d(value)/dR (step +-0.02) and d(value)/dalpha (step +-0.005), their ratio dalpha/dR, where a
strength test's peak lies, and the time of one simulation.  At the end of die pressing every FE
observable moves about 5.0 times more with alpha than with R (issue 12): a test whose ratio
differs from 5 (or that sees only one of the two) separates them.  Strength tests a card cannot
fail on its shear surface are listed with the reason.  Nothing is tuned here.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from capfit.labtests import LabTest, LabTestError, simulate, simulate_details  # noqa: E402
from solver.card import load_material  # noqa: E402

NAN = math.nan
STEP = {"R": 0.02, "alpha": 0.005}


def plan():
    rows = []
    for P in (100.0, 300.0, 600.0):
        for q in ("radial_stress_MPa", "density_g_cm3", "residual_radial_stress_MPa"):
            rows.append(LabTest("closed_die", NAN, P, NAN, q, NAN, 1.0, 0))
    for P in (50.0, 80.0, 100.0, 200.0, 300.0, 600.0):
        rows.append(LabTest("brazilian", P, NAN, NAN, "strength_MPa", NAN, 1.0, 0))
    for P in (300.0, 600.0):
        rows.append(LabTest("uniaxial", P, NAN, NAN, "strength_MPa", NAN, 1.0, 0))
    rows.append(LabTest("constant_p_shear", 300.0, 40.0, 0.01, "q_MPa", NAN, 1.0, 0))   # reference (issue 12: 7.4)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--card", default=str(ROOT / "config/ring-material.yaml"))
    ap.add_argument("--R", type=float, default=0.88)
    ap.add_argument("--alpha", type=float, default=0.09)
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="replace another card value (e.g. beta=60, for which a uniaxial test can fail)")
    args = ap.parse_args(argv)
    extra = {k.strip(): float(v) for k, _, v in (kv.partition("=") for kv in args.set)}
    card = load_material(args.card).with_values(R=args.R, alpha=args.alpha, **extra)
    at = {"R": args.R, "alpha": args.alpha}
    simulate(card, [LabTest("closed_die", NAN, 10.0, NAN, "radial_stress_MPa", NAN, 1.0, 0)])   # compile
    extra_text = "".join(f", {k} = {v:g}" for k, v in extra.items())
    print(f"card {args.card} at R = {args.R:g}, alpha = {args.alpha:g}{extra_text}; central differences "
          f"(R +-{STEP['R']:g}, alpha +-{STEP['alpha']:g})")
    print(f"{'test':<48} {'value':>10} {'d/dR':>10} {'d/dalpha':>10} {'ratio':>8}  {'peak':<22} {'s':>5}")
    for t in plan():
        try:
            t0 = time.perf_counter()
            detail = simulate_details(card, [t])[0]
            seconds = time.perf_counter() - t0
            v = detail[t.quantity]
            grad = {}
            for name, h in STEP.items():
                up = simulate(card.with_values(**{**at, name: at[name] + h}), [t])[0]
                dn = simulate(card.with_values(**{**at, name: at[name] - h}), [t])[0]
                grad[name] = (up - dn) / (2 * h)
        except LabTestError as exc:
            reason = str(exc).split(": ", 1)[-1]
            print(f"{t.label:<48} refused: {reason[:110]}...")
            continue
        ratio = grad["alpha"] / grad["R"] if abs(grad["R"]) > 1e-9 * max(1.0, abs(v)) else math.inf
        where = ""
        if "surface" in detail:
            where = {"shear": "shear line", "transition": "transition arc", "cap": "cap"}[detail["surface"]]
            where += f", {detail['compact_density_g_cm3']:.3f} g/cm3"
        print(f"{t.label:<48} {v:>10.4f} {grad['R']:>10.4g} {grad['alpha']:>10.4g} {ratio:>8.3g}  {where:<22} "
              f"{seconds:>5.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
