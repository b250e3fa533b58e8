"""Unloading and ejection of the ring (config/cases/ring.yaml at R 0.88, alpha 0.09): what the steps
cost, what they change, and how that converges.

    python bench/bench_steps.py [--sizes 0.49 0.245] [--maxima 0.1 0.05 0.025] [--increment-size MM]
        [--ejection-only] [--frictionless] [--corners]
        [--elastic-slip 0.005] [--against-stick]

Prints, per mesh size: the solver wall time pressing only and with [pressing, unloading,
ejection] (die top at the fill's top, 31 mm), the added fraction, the axial and radial
spring-back, the largest ejection force (in the increment study also the force as the push starts,
the sliding force, and the step time of the largest), the elements at crack risk, and the difference of the
simulated map (the default config's photo grid, 0.50 x 0.65 mm over r 7.35-11.2, z 15.5-23.25)
pressed vs ejected (RMS, max), the plastic loosening (the smallest and largest loss of plastic volume
strain of an element after pressing), and the mean element density change of unloading and of ejection
(the push out of the die and the free part after it), and the increments and Newton iterations of each
step; then the same on the default mesh for increasing increment maxima, with the observed order of the
spring-back's increment convergence (for every three successive maxima; on the mesh of
--increment-size, default the case's own; with --ejection-only the maxima are the ejection's alone);
with three or more sizes halving, the maps' mesh convergence (RMS of the successive maps' changes,
pressed and ejected) and the observed order and extrapolated value of the scalar results;
with --against-stick, the pressed ring with the elastic slip
against exact stick; with --corners, every corner of the default config's search box
through all steps on the first size (converged, or the run's reason).
--frictionless sets the die and core-rod friction to 0 (the release is then elastic); --elastic-slip
sets friction.elastic_slip (0: exact stick).
"""
from __future__ import annotations

import argparse
import itertools
import math
import time
from pathlib import Path

import numpy as np
import yaml

from capfit.compare import area_average, at_step
from solver.fe.case import EJECTION_SPAN, load_case, with_design_values
from solver.fe.mesh import build_mesh
from solver.fe.result import to_dataset
from solver.fe.solve import solve

ROOT = Path(__file__).resolve().parents[1]
REGION = {"r": (7.35, 11.2), "z": (15.5, 23.25)}
PHOTO = (0.50, 0.65)
STEPS = ("pressing", "unloading", "ejection")


def ring(size=None, maximum=None, steps=("pressing",), frictionless=False, elastic_slip=None, ejection_only=False):
    data = yaml.safe_load((ROOT / "config/cases/ring.yaml").read_text())
    if frictionless:
        data["friction"] = {**data["friction"], "die": 0.0, "core_rod": 0.0}
    if elastic_slip is not None:
        data["friction"] = {**data["friction"], "elastic_slip": elastic_slip}
    data["material"] = str((ROOT / "config/cases" / data["material"]).resolve())
    data.pop("unloading", None)
    data["steps"] = list(steps)
    if "ejection" in steps:
        data["die_top"] = max(c["fill"][1] for c in data["columns"])
    if size is not None:
        data["mesh"]["size"] = size
    if maximum is not None and ejection_only:
        data.setdefault("increments", {})["ejection"] = {"maximum": maximum}
    elif maximum is not None:
        data.setdefault("increments", {})["maximum"] = maximum
        data["increments"]["initial"] = min(data["increments"].get("initial", 0.01), maximum)
    return load_case(data)


def run(case, must_converge=True):
    """(result dataset, solver wall time s, {step: [increments, Newton iterations]}, solution)."""
    mesh = build_mesh(case)
    rows = []
    t0 = time.perf_counter()
    sol = solve(case, mesh, progress=rows.append)
    wall = time.perf_counter() - t0
    assert sol.status == "converged" or not must_converge, sol.message
    per_step = {}
    for row in rows:
        t = row["time_fraction"]
        step = "pressing" if t <= 1 + 1e-12 else "unloading" if t <= 2 + 1e-12 else "ejection"
        count = per_step.setdefault(step, [0, 0])
        count[0] += 1
        count[1] += row["newton_iterations"]
    ds = to_dataset(case, mesh, sol) if sol.status == "converged" else None
    return ds, wall, per_step, sol


def effort(per_step):
    return ", ".join(f"{k} {n}/{i}" for k, (n, i) in per_step.items())


def corners(size, walls):
    """Every corner of the default config's search box through all steps: converged, or why not."""
    bounds = yaml.safe_load((ROOT / "config/config.yaml").read_text())["calibration"]["parameters"]
    names = list(bounds)
    print(f"\ncorners of the search box ({', '.join(names)}), mesh {size} mm: status, increments/iterations per step")
    for corner in itertools.product(*[(bounds[n]["lower"], bounds[n]["upper"]) for n in names]):
        point = dict(zip(names, corner))
        _, wall, per_step, sol = run(with_design_values(ring(size, steps=STEPS, **walls), point), must_converge=False)
        print(f"  {point}: {sol.status} in {wall:.1f} s ({effort(per_step)})"
              + ("" if sol.status == "converged" else f": {sol.message}"))


def against_stick(sizes, walls):
    """Pressing only, the case's elastic slip against exact stick: the map on the photo grid, the
    element densities and the punch forces."""
    r, z, w, h = photo_grid()
    print("\npressing only, elastic slip - exact stick (elastic_slip 0): map max |d| (g/cm3), elements max |d|, "
          "punch forces (kN) and their relative difference, increments/iterations")
    for size in sizes:
        out = []
        for es in (walls["elastic_slip"], 0.0):
            ds, _, per_step, sol = run(ring(size, **{**walls, "elastic_slip": es}))
            out.append((area_average(ds, r, z, w, h), sol.density, sol.punch_force[-1], effort(per_step)))
        (m, rho, F, e), (m0, rho0, F0, e0) = out
        print(f"  {size:g} mm: map {np.abs(m - m0).max():.2e}, elements {np.abs(rho - rho0).max():.2e}, punch forces "
              + ", ".join(f"{a:.4f} against {b:.4f} ({a / b - 1:+.1e})" for a, b in zip(F, F0))
              + f"; {e} against {e0}")


def photo_grid():
    nr = int(round((REGION["r"][1] - REGION["r"][0]) / PHOTO[0]))
    nz = int(round((REGION["z"][1] - REGION["z"][0]) / PHOTO[1]))
    r = REGION["r"][0] + (np.arange(nr) + 0.5) * (REGION["r"][1] - REGION["r"][0]) / nr
    z = REGION["z"][0] + (np.arange(nz) + 0.5) * (REGION["z"][1] - REGION["z"][0]) / nz
    R, Z = np.meshgrid(r, z, indexing="ij")
    w = np.full(R.size, (REGION["r"][1] - REGION["r"][0]) / nr)
    h = np.full(R.size, (REGION["z"][1] - REGION["z"][0]) / nz)
    return R.ravel(), Z.ravel(), w, h


def summary(ds):
    r, z, w, h = photo_grid()
    pressed = area_average(at_step(ds, "pressed"), r, z, w, h)
    ejected = area_average(at_step(ds, "ejected"), r, z, w, h)
    d = ejected - pressed
    a = ds.attrs
    rho = {name: np.asarray(ds["step_density"].sel(step=name), float) for name in ("pressed", "unloaded", "ejected")}
    steps = {"unload": rho["unloaded"] - rho["pressed"], "eject": rho["ejected"] - rho["unloaded"]}
    # plastic loosening: the plastic volume strain each element lost after pressing
    loosening = np.asarray(ds["step_ev_pl"].sel(step="pressed"), float) - np.asarray(ds["ev_pl"], float)
    # the ejection's history: the force as the push starts (the sliding force) and where it peaks
    t = np.asarray(ds["time"], float)
    push = (t > EJECTION_SPAN[0]) & (t <= EJECTION_SPAN[1])
    lower = [k for k, n in enumerate(ds["punch"].values) if str(n).startswith("lower")]
    force = np.asarray(ds["punch_force"], float)[push][:, lower].sum(axis=1)
    return {"pressed_map": pressed, "ejected_map": ejected, "eject_start": float(force[0]), "eject_peak_t": float(t[push][np.argmax(force)]),
            "axial": a["springback_axial_percent"], "radial": a["springback_radial_percent"],
            "eject": a["ejection_force_max_kN"], "crack": a["crack_risk_elements"], "n_el": ds.sizes["element"],
            "rms": float(np.sqrt(np.mean(d ** 2))), "max": float(np.abs(d).max()), "mean": float(d.mean()),
            "loosen_min": float(loosening.min()), "loosen_max": float(loosening.max()),
            **{f"d_{k}": float(v.mean()) for k, v in steps.items()}}


def order(a, b, c):
    """Observed order of three results at steps h, h/2, h/4."""
    return math.log(abs(a - b) / abs(b - c), 2) if abs(b - c) > 0 else float("nan")


def mesh_convergence(sizes, rows):
    """The maps' convergence with the mesh (sizes halving): RMS of the difference of successive maps
    (pressed, ejected), and the observed order and Richardson-extrapolated value of the scalar
    results, for every three successive sizes."""
    print("\nmesh convergence (successive sizes): RMS of the map's change (g/cm3), pressed / ejected")
    for i in range(len(rows) - 1):
        d = [float(np.sqrt(np.mean((rows[i + 1][k] - rows[i][k]) ** 2))) for k in ("pressed_map", "ejected_map")]
        print(f"  {sizes[i]:g} -> {sizes[i + 1]:g} mm: {d[0]:.4f} / {d[1]:.4f}")
    for i in range(len(rows) - 2):
        if not math.isclose(sizes[i] / sizes[i + 1], 2.0) or not math.isclose(sizes[i + 1] / sizes[i + 2], 2.0):
            continue
        print(f"  sizes {sizes[i]:g}, {sizes[i + 1]:g}, {sizes[i + 2]:g} mm: observed order, extrapolated value")
        for key in ("mean", "rms", "d_eject", "axial", "radial", "eject_start"):
            a, b, c = (r[key] for r in rows[i:i + 3])
            p = order(a, b, c)
            limit = c + (c - b) / (2.0 ** p - 1.0) if math.isfinite(p) and p > 0 else float("nan")
            print(f"    {key:12s} {a:+.4f} {b:+.4f} {c:+.4f}  order {p:5.2f}  extrapolated {limit:+.4f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=float, nargs="+", default=[0.49, 0.245])
    ap.add_argument("--maxima", type=float, nargs="+", default=[0.1, 0.05, 0.025])
    ap.add_argument("--increment-size", type=float, default=None,
                    help="mesh size (mm) of the increment study (default: the case's own mesh)")
    ap.add_argument("--ejection-only", action="store_true",
                    help="the increment study's maxima for the ejection step only (the others keep the case's)")
    ap.add_argument("--frictionless", action="store_true", help="die and core-rod friction 0")
    ap.add_argument("--corners", action="store_true",
                    help="also run every corner of the config's search box on the first size")
    ap.add_argument("--elastic-slip", type=float, default=None,
                    help="friction.elastic_slip (default: the case's, i.e. the solver's default)")
    ap.add_argument("--against-stick", action="store_true",
                    help="also compare pressing with that elastic slip against exact stick, per size")
    args = ap.parse_args()
    walls = {"frictionless": args.frictionless, "elastic_slip": args.elastic_slip}
    print("size_mm elements press_s steps_s added  axial_% radial_% eject_kN crack  map_d_rms map_d_max map_d_mean"
          "  rho_d_unload rho_d_eject  loosening_min loosening_max")
    run(ring(args.sizes[0], **walls))      # loads the numba kernels, so that the first timing is the solver's
    efforts, by_size = [], []
    for size in args.sizes:
        _, t_press, _, _ = run(ring(size, **walls))
        ds, t_steps, per_step, _ = run(ring(size, steps=STEPS, **walls))
        efforts.append(f"{size:g} mm: {effort(per_step)}")
        s = summary(ds)
        by_size.append(s)
        print(f"{size:7.4f} {s['n_el']:8d} {t_press:7.2f} {t_steps:7.2f} {t_steps / t_press - 1:5.0%} "
              f"{s['axial']:8.4f} {s['radial']:8.4f} {s['eject']:8.3f} {s['crack']:5d}  "
              f"{s['rms']:9.4f} {s['max']:9.4f} {s['mean']:+10.4f}  {s['d_unload']:+12.4f} {s['d_eject']:+11.4f}"
              f"  {s['loosen_min']:13.5f} {s['loosen_max']:13.5f}")
    print("increments/Newton iterations per step (the ejection's include the free part):")
    for line in efforts:
        print("  " + line)
    if len(by_size) >= 3:
        mesh_convergence(args.sizes, by_size)
    print(f"\nincrement convergence on the {'default mesh' if args.increment_size is None else f'{args.increment_size:g} mm mesh'}")
    print("maximum  axial_%  radial_%  eject_kN  map_d_rms  eject_start_kN  peak_at")
    rows = []
    for m in args.maxima:
        ds, _, _, _ = run(ring(args.increment_size, maximum=m, steps=STEPS, ejection_only=args.ejection_only, **walls))
        rows.append(summary(ds))
        print(f"{m:7.4f} {rows[-1]['axial']:8.4f} {rows[-1]['radial']:9.4f} {rows[-1]['eject']:9.3f} {rows[-1]['rms']:10.4f}"
              f" {rows[-1]['eject_start']:15.3f} {rows[-1]['eject_peak_t']:8.4f}")
    if len(rows) >= 3:     # every three successive maxima (halvings): the order as the increments shrink
        for key in ("axial", "radial", "eject", "eject_start"):
            orders = [order(*(r[key] for r in rows[i:i + 3])) for i in range(len(rows) - 2)]
            print(f"observed order of {key}: {', '.join(f'{o:.2f}' for o in orders)}")
    if args.against_stick:
        against_stick(args.sizes, walls)
    if args.corners:
        corners(args.sizes[0], walls)


if __name__ == "__main__":
    main()
