"""Regenerate the default demo's press record: data/ring/press_record.csv.

    python data/make_press_record.py          # about a minute

The virtual press of the bundled ring: the FE run of config/cases/ring.yaml at the demo's truth
(R = 0.88, alpha = 0.09) on the truth field's finer mesh (0.15 mm, data/make_truth.py), read at
the travels of data/ring/press_plan.csv with each reading's sigma_kN (python -m capfit press
synth, seed 2013).
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

from capfit.press import read_press_record, synthesise_press, write_press_record
from solver.fe.case import load_case
from solver.fe.mesh import build_mesh
from solver.fe.result import to_dataset
from solver.fe.solve import solve

HERE = Path(__file__).resolve().parent
from make_truth import TRUTH  # noqa: E402  (the demo's truth values, in one place)
SEED = 2013


def main() -> None:
    case = load_case(HERE / "../config/cases/ring.yaml")
    case = dataclasses.replace(case, material=case.material.with_values(**TRUTH),
                               mesh=dataclasses.replace(case.mesh, size=0.15))
    mesh = build_mesh(case)
    sol = solve(case, mesh)
    if sol.status != "converged":
        raise SystemExit(f"truth run failed: {sol.message}")
    ds = to_dataset(case, mesh, sol)
    plan = read_press_record(HERE / "ring/press_plan.csv", punch_names=case.punch_names, require_values=False)
    out = HERE / "ring/press_record.csv"
    write_press_record(synthesise_press(ds, plan, SEED), out)
    print(f"{out}: {len(plan)} readings")


if __name__ == "__main__":
    main()
