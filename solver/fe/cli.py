"""``python -m solver run`` and ``python -m solver mesh``: the FE solver's command line.

``run CASE.yaml -o RESULT.nc [--mesh MESH.nc] [--vtu RESULT.vtu] [--material CARD.yaml] [--set R=0.88 ...] [--quiet]``
presses the case and writes the result Dataset (:mod:`solver.fe.result`),
printing one progress line per converged increment (increment, step-time
fraction, increment size, Newton iterations, residual over the force scale).
A run that fails is a result: the dataset says ``status = failed`` and why,
and the exit code is 0.  Only bad input (case, card, options, output folder)
exits non-zero (2).

``mesh CASE.yaml -o MESH.vtu`` writes the fill mesh with its node sets, to
check a case in ParaView before running it; ``-o MESH.nc`` writes the dataset
``run --mesh MESH.nc`` reads (:mod:`solver.mesh_store`), so that the runs of one
case mesh it once.
"""
from __future__ import annotations

import sys
from pathlib import Path

from ..card import CardError
from ..validation import name_value_pairs


def add_parser(subparsers) -> None:
    run = subparsers.add_parser(
        "run", help="press a case and write the result dataset (netCDF)",
        description="Press a compaction case; write the result dataset (netCDF) and optionally a VTU.")
    run.add_argument("case", type=Path, metavar="CASE.yaml", help="case file")
    run.add_argument("-o", "--output", required=True, type=Path, metavar="RESULT.nc", help="result dataset")
    run.add_argument("--vtu", type=Path, metavar="RESULT.vtu", help="also write the final mesh and fields")
    run.add_argument("--material", type=Path, metavar="CARD.yaml", help="use this card instead of the case's")
    run.add_argument("--mesh", type=Path, metavar="MESH.nc",
                     help="the case's fill mesh, written by `python -m solver mesh CASE.yaml -o MESH.nc` "
                          "(refused if built from another case file); default: meshed here")
    run.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                     help="override a scalar material parameter (e.g. R=0.88 alpha=0.09) or mu, the "
                          "Coulomb friction of every wall; repeatable")
    run.add_argument("--time-limit", type=float, metavar="SECONDS",
                     help="wall-clock limit: the run ends as status=failed past it (overrides the case's time_limit_s)")
    run.add_argument("--quiet", action="store_true", help="no progress lines")
    run.set_defaults(func=_run)
    mesh = subparsers.add_parser("mesh", help="write a case's fill mesh (VTU/XDMF, or netCDF for --mesh) with its "
                                              "node sets",
                                 description="Write the fill mesh of a case with its node sets: VTU or XDMF to "
                                             "look at, netCDF (.nc) for `run --mesh`.")
    mesh.add_argument("case", type=Path, metavar="CASE.yaml", help="case file")
    mesh.add_argument("-o", "--output", required=True, type=Path, metavar="MESH.vtu|MESH.nc", help="mesh file")
    mesh.set_defaults(func=_mesh)
    warm = subparsers.add_parser("warm", help="compile the numba kernels into the cache (NUMBA_CACHE_DIR)",
                                 description="Press a tiny built-in ring so every kernel is compiled and cached; "
                                             "run once before FE jobs fan out.")
    warm.set_defaults(func=_warm)


def number_assignments(pairs) -> dict[str, float]:
    """--set NAME=NUMBER items -> {NAME: NUMBER} (raises CardError naming the item)."""
    expected = "NAME=NUMBER, e.g. R=0.88"
    out = {}
    for name, value in name_value_pairs(pairs, "--set", CardError, expected).items():
        try:
            out[name] = float(value)
        except ValueError:
            raise CardError(f"--set '{name}={value}': expected {expected}") from None
    return out


def _check_output(path: Path, suffixes, option: str):
    if path.suffix.lower() not in suffixes:
        raise CardError(f"{option} {path}: the file name must end in {' or '.join(suffixes)}")
    if not path.parent.resolve().is_dir():
        raise CardError(f"{option} {path}: folder {str(path.parent)!r} does not exist")


def load(args):
    """The case of ``args`` with the --material and --set overrides applied (raises CardError)."""
    import dataclasses

    from ..card import load_material
    from .case import DESIGN_PARAMETERS, load_case, with_design_values

    case = load_case(args.case)
    material = case.material
    if getattr(args, "material", None) is not None:
        material = load_material(args.material)
    values = number_assignments(getattr(args, "set", []))
    case = dataclasses.replace(case, material=material)
    if values:
        allowed = list(material.to_dict()) + list(DESIGN_PARAMETERS)
        unknown = sorted(set(values) - set(allowed))
        if unknown:
            raise CardError(f"--set {unknown[0]}: not a material parameter, mu or mu_scale (wall friction) or "
                            f"hardening_scale; allowed: "
                            f"{', '.join(allowed)}")
        case = with_design_values(case, values)
    limit = getattr(args, "time_limit", None)
    if limit is not None:
        if not limit > 0:
            raise CardError(f"--time-limit {limit:g}: must be > 0 seconds")
        case = dataclasses.replace(case, time_limit_s=float(limit))
    return case


def print_progress(info: dict) -> None:
    """One line per converged increment (the ``progress`` callback of ``solve``)."""
    print(f"increment {info['increment']:5d}  time {info['time_fraction']:.5f}  dt {info.get('dt', float('nan')):.3g}"
          f"  newton {info['newton_iterations']:3d}  residual {info['residual']:.3e}", flush=True)


def _run(args) -> int:
    from .mesh import build_mesh
    from .result import to_dataset, write_result, write_result_vtu
    from .solve import solve

    _check_output(args.output, (".nc",), "-o")
    if args.vtu is not None:
        _check_output(args.vtu, (".vtu",), "--vtu")
    case = load(args)
    if args.mesh is not None:
        from ..mesh_store import MeshFileError, read_mesh_file

        try:
            mesh = read_mesh_file(args.mesh, args.case)
        except MeshFileError as exc:
            raise CardError(f"--mesh {exc}") from None
    else:
        mesh = build_mesh(case)
    if not args.quiet:
        print(f"{args.case}: {mesh.n_elements} elements, {mesh.n_nodes} nodes, punches "
              f"{', '.join(case.punch_names)}", flush=True)
    solution = solve(case, mesh, progress=None if args.quiet else print_progress)
    ds = to_dataset(case, mesh, solution)
    write_result(ds, args.output)
    if args.vtu is not None:
        write_result_vtu(ds, args.vtu)
    print(f"{solution.status}: {solution.message} ({solution.n_increments} increments, "
          f"{solution.n_newton_iterations} Newton iterations, {solution.wall_time_s:.2f} s) -> {args.output}",
          file=sys.stdout if solution.status == "converged" else sys.stderr, flush=True)
    note = _above_full_density(ds, case.material.theoretical_density)
    if note:
        print(note, flush=True)
    return 0


def _above_full_density(ds, theoretical: float) -> str | None:
    """A note when elements end above the theoretical density: the plastic density cannot pass it,
    the elastic volume strain under load can (the card's E(rho) at the pressure reached)."""
    import numpy as np

    density = np.asarray(ds["density"], float)
    above = np.flatnonzero(density > theoretical)
    if above.size == 0:
        return None
    k = int(above[np.argmax(density[above])])
    return (f"note: {above.size} element(s) end above the theoretical density {theoretical:g} g/cm3 (highest "
            f"{density[k]:.4g} in element {k}, plastic density {float(ds['density_pl'][k]):.4g}): elastic "
            f"compression under a mean pressure of {float(ds['p'][k]):.4g} MPa with the card's E(rho); the "
            "unloaded part gives it back")


def _mesh(args) -> int:
    from .case import load_case
    from .mesh import build_mesh, write_mesh

    _check_output(args.output, (".vtu", ".xdmf", ".nc"), "-o")
    mesh = build_mesh(load_case(args.case))
    try:
        if args.output.suffix.lower() == ".nc":  # the dataset FE runs read (--mesh)
            from ..mesh_store import write_mesh_file

            write_mesh_file(mesh, args.case, args.output)
        elif mesh.nodes.shape[1] == 3:            # a prismatic part's hexahedra
            mesh.write(args.output)
        else:
            write_mesh(mesh, args.output)
    except ValueError as exc:       # e.g. XDMF without h5py
        raise CardError(str(exc)) from None
    print(f"{mesh.n_elements} elements, {mesh.n_nodes} nodes, node sets {', '.join(sorted(mesh.node_sets))}"
          f" -> {args.output}")
    return 0


#: a 2 x 8-element ring: enough to reach every kernel (cap, shear side, contact, friction)
WARM_CASE = {
    "material": "__bundled__",
    "columns": [{"r": [7.35, 11.2], "fill": [0.0, 8.0], "final": [2.0, 6.0]}],
    "core_rod": True,
    "friction": {"die": 0.17, "core_rod": 0.17, "punch": "tied"},
    "mesh": {"size": 1.0},
}


def _warm(args) -> int:
    import time
    from importlib import resources

    from ..card import load_material
    from .case import load_case
    from .mesh import build_mesh
    from .solve import solve

    t0 = time.perf_counter()
    card = load_material(str(resources.files("solver") / "examples" / "ring-material.yaml"))
    case = load_case({**WARM_CASE, "material": card.to_dict()})
    sol = solve(case, build_mesh(case))
    # the material-point driver's specialisations (lab tests are simulated in the optimiser steps)
    from ..driver import run_path
    run_path(card, [{"steps": 4, "stress": {"xx": -60.0, "yy": -60.0, "zz": -60.0}},
                    {"steps": 4, "strain": {"xy": 0.002}, "stress": {"xx": -20.0, "yy": -20.0, "zz": -20.0}}])
    print(f"numba kernels ready in {time.perf_counter() - t0:.1f} s (warm-up run {sol.status})", flush=True)
    return 0 if sol.status == "converged" else 1
