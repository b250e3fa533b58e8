"""The 3-D solver against the axisymmetric one, and the verification part's cost; prints its figures.

    python bench/bench_fe3d.py sector [--size 0.49] [--angle 5]     # ring as a wedge vs axisymmetric
    python bench/bench_fe3d.py hub [--size 0.7] [--angle 8]         # multi-level hub as a wedge
    python bench/bench_fe3d.py lug [--size 1.5] [--whole]           # the verification part (--whole: no mirror planes)
    python bench/bench_fe3d.py slip [--size 1.5] [--elastic-slip 0.005]   # elastic slip against exact stick

``sector`` and ``hub``: the axisymmetric case (config/cases/ring.yaml or hub.yaml at the given
element size) and the same part as a 3-D wedge between two mirror planes through the axis, meshed
structured (``mesh.structured``: the wedge's nodes at the axisymmetric mesh's radii); the
3-D element densities are compared with the axisymmetric field at the element centres' (r, z)
(linear interpolation between the axisymmetric centroids), and with a fine axisymmetric
reference (element size / 4) to show how much of the difference is discretisation.  ``lug``:
the verification part's run with the time per Newton iteration and its parts.  ``slip``: the
lug with exact stick (``friction.elastic_slip: 0``) and with the given elastic slip, and the
differences of their punch forces and densities.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]


def _interpolate(centres, values, points):
    from scipy.interpolate import LinearNDInterpolator, NearestNDInterpolator

    out = LinearNDInterpolator(centres, values)(points)
    miss = np.isnan(out)
    out[miss] = NearestNDInterpolator(centres, values)(points[miss])
    return out


def _wedge(columns_regions, outline, holes, angle, friction, process, size, material):
    t = math.radians(angle)
    return {"geometry": "prismatic", "material": material, "outline": outline, "holes": holes,
            **({"regions": columns_regions[1]} if columns_regions[1] else {}),
            "mirror": [{"point": [0, 0], "normal": [0, -1]}, {"point": [0, 0], "normal": [-math.sin(t), math.cos(t)]}],
            "columns": columns_regions[0], "friction": friction, "process": process,
            "mesh": {"size": size, "structured": True}}


def _circle(r):
    return {"circle": {"centre": [0.0, 0.0], "radius": r}}


def compare(name, size, angle):
    from solver.fe.case import load_case
    from solver.fe.mesh import build_mesh, element_centre
    from solver.fe.solve import solve

    path = ROOT / "config" / "cases" / f"{name}.yaml"
    data = yaml.safe_load(path.read_text())
    data["material"] = str(path.parent / data["material"])
    data["mesh"] = {"size": size}
    for k in ("unloading", "steps", "die_top"):
        data.pop(k, None)
    cols = data["columns"]
    radii = [c["r"] for c in cols]
    regions = [_circle(r[1]) for r in radii] if len(cols) > 1 else None
    holes = [_circle(radii[0][0])] if data.get("core_rod") else []
    prism = _wedge(([{k: v for k, v in c.items() if k != "r"} for c in cols], regions), _circle(radii[-1][1]),
                   holes, angle, data["friction"], data.get("process", "double"), size, data["material"])
    axi_case = load_case(data)
    axi_mesh = build_mesh(axi_case)
    t0 = time.perf_counter()
    axi = solve(axi_case, axi_mesh)
    t_axi = time.perf_counter() - t0
    fine_case = load_case({**data, "mesh": {"size": size / 4}})
    fine_mesh = build_mesh(fine_case)
    fine = solve(fine_case, fine_mesh)
    p_case = load_case(prism)
    p_mesh = build_mesh(p_case)
    t0 = time.perf_counter()
    p = solve(p_case, p_mesh)
    t_p = time.perf_counter() - t0
    print(f"{name}: element size {size} mm, wedge {angle} deg")
    print(f"  axisymmetric: {axi_mesh.n_elements} elements, {axi.status}, {axi.n_increments} increments, {t_axi:.1f} s")
    print(f"  3-D wedge:    {p_mesh.n_elements} hexahedra, {p.status} ({p.message}), {p.n_increments} increments, "
          f"{p.n_newton_iterations} iterations, {t_p:.1f} s, min scaled jacobian {p_mesh.min_scaled_jacobian:.3f}")
    if p.status != "converged" or axi.status != "converged":
        return
    from solver.fe3d.element import volumes
    c3 = p.nodes_final[p_mesh.elements].mean(axis=1)
    rz = np.column_stack([np.hypot(c3[:, 0], c3[:, 1]), c3[:, 2]])
    ca = element_centre(axi.nodes_final, axi_mesh.elements)
    cf = element_centre(fine.nodes_final, fine_mesh.elements)
    d = p.density - _interpolate(ca, axi.density, rz)
    df = p.density - _interpolate(cf, fine.density, rz)
    da = axi.density - _interpolate(cf, fine.density, ca)
    V0 = volumes(np.ascontiguousarray(p_mesh.nodes), np.ascontiguousarray(p_mesh.elements))[0]
    V1 = volumes(np.ascontiguousarray(p.nodes_final), np.ascontiguousarray(p_mesh.elements))[0]
    mass = (p.density * V1).sum() / (p_case.material.fill_density * V0.sum()) - 1.0
    print(f"  density, 3-D - axisymmetric at the 3-D centres: RMS {np.sqrt(np.mean(d ** 2)):.4f}, "
          f"max {np.abs(d).max():.4f} g/cm3")
    print(f"  against the fine axisymmetric reference ({fine_mesh.n_elements} elements): 3-D RMS "
          f"{np.sqrt(np.mean(df ** 2)):.4f}, axisymmetric RMS {np.sqrt(np.mean(da ** 2)):.4f} g/cm3")
    for k, n in enumerate(axi.punch_names):
        print(f"  {n}: axisymmetric {axi.punch_force[-1, k]:.3f} kN, 3-D {p.punch_force[-1, k]:.3f} kN "
              f"({100 * (p.punch_force[-1, k] / axi.punch_force[-1, k] - 1):+.3f} %)")
    print(f"  mass of the 3-D run, relative change {mass:.2e}")


def lug(size, values=None, elastic_slip=None, whole=False):
    """Press the lug (design values over the case's, friction.elastic_slip if given; ``whole``: the
    whole part, without the case's mirror planes), print its figures; returns the Solution."""
    from solver.fe.case import load_case, with_design_values
    from solver.fe.mesh import build_mesh
    from solver.fe.solve import solve

    path = ROOT / "config" / "cases" / "lug.yaml"
    data = yaml.safe_load(path.read_text())
    data["material"] = str((path.parent / data["material"]).resolve())
    if whole:
        del data["mirror"]
        print("the whole part (no mirror planes)")
    case = load_case(data)
    case = dataclasses.replace(case, mesh=dataclasses.replace(case.mesh, size=size))
    if values:
        case = with_design_values(case, values)
        print(f"lug at {values}")
    if elastic_slip is not None:
        case = dataclasses.replace(case, friction=dataclasses.replace(case.friction, elastic_slip=elastic_slip))
    print(f"friction.elastic_slip {case.friction.elastic_slip:g}")
    t0 = time.perf_counter()
    mesh = build_mesh(case)
    t_mesh = time.perf_counter() - t0
    t0 = time.perf_counter()
    sol = solve(case, mesh)
    wall = time.perf_counter() - t0
    n_it = max(sol.n_newton_iterations, 1)
    print(f"lug: element size {size} mm, {mesh.n_elements} hexahedra, {3 * mesh.n_nodes} dofs, mesh {t_mesh:.1f} s, "
          f"min scaled jacobian {mesh.min_scaled_jacobian:.3f}")
    print(f"  {sol.status} ({sol.message}): {sol.n_increments} increments, {sol.n_newton_iterations} iterations, "
          f"{wall:.1f} s; per iteration {wall / n_it:.2f} s of which linear solve "
          f"{sol.timings['linear_solve'] / n_it:.2f} s, assembly {sol.timings['assembly'] / n_it:.2f} s, "
          f"material {sol.timings['return_mapping'] / n_it:.2f} s, contact {sol.timings['contact'] / n_it:.2f} s")
    if sol.status == "converged":
        print("  punch forces, kN: " + ", ".join(f"{n} {f:.1f}" for n, f in zip(sol.punch_names, sol.punch_force[-1])))
        print(f"  density {sol.density.min():.3f} .. {sol.density.max():.3f} g/cm3")
    e = sol.energy
    if sol.linear_stats:
        print("  linear solver: " + ", ".join(f"{k} {v}" for k, v in sol.linear_stats.items()))
    print(f"  linear solver {linear_name()}; internal work "
          f"{e['internal'] / 1000:.1f} J of the modelled part, hourglass {e['hourglass'] / 1000:.4f} J = "
          f"{100 * e['hourglass'] / e['internal']:.3f} % of it")
    return sol


def slip(size, values, elastic_slip):
    """The lug with exact stick and with elastic slip: punch-force and density differences."""
    stick = lug(size, values, 0.0)
    elastic = lug(size, values, elastic_slip)
    if "converged" != stick.status or "converged" != elastic.status:
        print("  no comparison: a run failed")
        return
    for k, n in enumerate(stick.punch_names):
        a, b = stick.punch_force[-1, k], elastic.punch_force[-1, k]
        print(f"  {n}: exact stick {a:.3f} kN, elastic slip {b:.3f} kN ({100 * (b / a - 1):+.3f} %)")
    d = elastic.density - stick.density
    print(f"  density, elastic slip - exact stick: RMS {np.sqrt(np.mean(d ** 2)):.2e}, max {np.abs(d).max():.2e} "
          f"g/cm3 (range {stick.density.min():.3f} .. {stick.density.max():.3f})")


def linear_name():
    """The 3-D linear solver this process uses (solver.fe.linear)."""
    from solver.fe.linear import linear_solver

    class _Disc:
        dim, permc_spec = 3, "MMD_AT_PLUS_A"
    return linear_solver(_Disc()).name


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("sector", "hub", "lug", "slip"))
    ap.add_argument("--size", type=float)
    ap.add_argument("--angle", type=float)
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="lug, slip: a design value (R, alpha, mu, ...) over the case's; repeatable")
    ap.add_argument("--elastic-slip", type=float,
                    help="lug: friction.elastic_slip over the case's; slip: the one compared "
                         "(default: the case's default)")
    ap.add_argument("--whole", action="store_true", help="lug: the whole part, without the mirror planes")
    a = ap.parse_args(argv)
    if a.what == "sector":
        compare("ring", a.size or 0.49, a.angle or 5.0)
    elif a.what == "hub":
        compare("hub", a.size or 0.7, a.angle or 8.0)
    else:
        values = {k: float(v) for k, v in (kv.split("=", 1) for kv in a.set)}
        if a.what == "lug":
            lug(a.size or 1.5, values, a.elastic_slip, a.whole)
        else:
            from solver.fe.case import ELASTIC_SLIP
            slip(a.size or 1.5, values, ELASTIC_SLIP if a.elastic_slip is None else a.elastic_slip)


if __name__ == "__main__":
    main()
