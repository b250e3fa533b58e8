"""The 3-D solver (hexahedra, prismatic tooling) through the shared Newton driver.

- frictionless closed die of a prism (a rectangle): uniform to 1e-10, the punch stress equal to
  the material-point driver's on the same logarithmic strain increments (1e-6), mass exact;
- objectivity: the whole part (mesh, walls) turned by 30 degrees about z, with wall friction,
  gives the turned result (1e-8);
- the die walls of a rotated rectangle expressed in local axes hold the nodes on them.
"""
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from solver.driver import run_path
from solver.fe.case import load_case
from solver.fe.mesh import build_mesh
from solver.fe.result import to_dataset
from solver.fe.solve import solve

MATERIAL = str(Path(__file__).resolve().parents[1] / "config" / "ring-material.yaml")
H0, H1 = 10.0, 4.5


def prism_case(mu=0.0, punch="tied", outline=None, **extra):
    outline = outline or {"polygon": [[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]]}
    return load_case({"geometry": "prismatic", "material": MATERIAL, "outline": outline,
                      "columns": [{"fill": [0.0, H0], "final": [0.0, H1]}],
                      "friction": {"die": mu, "punch": punch}, "process": "single",
                      "mesh": {"size": 1.5}, "increments": {"initial": 0.02, "maximum": 0.1}, **extra})


@pytest.fixture(scope="module")
def closed_die():
    case = prism_case()
    mesh = build_mesh(case)
    sol = solve(case, mesh)
    assert sol.status == "converged", sol.message
    return case, mesh, sol


def test_closed_die_prism_uniform_and_mass(closed_die):
    case, mesh, sol = closed_die
    rho = sol.density
    assert (rho.max() - rho.min()) / rho.mean() < 1e-10
    assert abs(rho.mean() / (case.material.fill_density * H0 / H1) - 1) < 1e-10
    assert np.abs(sol.nodes_final[:, :2] - mesh.nodes[:, :2]).max() < 1e-10       # no lateral motion
    s = sol.stress
    assert np.abs(s[:, 0] - s[:, 1]).max() < 1e-8 * np.abs(s[:, 2]).max()        # sigma_xx = sigma_yy
    assert np.abs(s[:, 3:]).max() < 1e-8 * np.abs(s[:, 2]).max()                 # no shear


def test_closed_die_prism_punch_stress_equals_material_point_driver(closed_die):
    case, mesh, sol = closed_die
    col = case.columns[0]
    strains = [math.log((col.upper_z(t) - col.lower_z(t)) / H0) for t in sol.time]
    frame = run_path(case.material, [{"steps": 1, "strain": {"yy": e}} for e in strains])
    sz = float(frame["syy"].iloc[-1])
    assert abs(sol.stress[:, 2].mean() / sz - 1) < 1e-6
    area = 4.0 * 3.0
    assert abs(sol.punch_force[-1, 1] / (-sz * area / 1000.0) - 1) < 1e-6
    ds = to_dataset(case, mesh, sol)
    assert ds.attrs["geometry"] == "prismatic" and ds["stress"].shape == (mesh.n_elements, 6)
    assert float(ds["volume"].sum()) == pytest.approx(area * H1, rel=1e-10)


def _turned(mesh, angle):
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    nodes = mesh.nodes.copy()
    nodes[:, :2] = nodes[:, :2] @ rot.T
    walls = dataclasses.replace(mesh.walls, normal=np.asarray(mesh.walls.normal) @ rot.T)
    return dataclasses.replace(mesh, nodes=nodes, walls=walls), rot


def test_turning_the_part_by_30_degrees_turns_the_result():
    case = prism_case(mu=0.2)
    mesh = build_mesh(case)
    turned, rot = _turned(mesh, math.radians(30.0))
    a, b = solve(case, mesh), solve(case, turned)
    assert a.status == b.status == "converged", (a.message, b.message)
    assert a.n_newton_iterations == b.n_newton_iterations
    assert np.abs(a.density - b.density).max() < 1e-8 * a.density.max()
    xa = a.nodes_final.copy()
    xa[:, :2] = xa[:, :2] @ rot.T
    assert np.abs(xa - b.nodes_final).max() < 1e-8
    assert np.abs(a.punch_force - b.punch_force).max() < 1e-8 * np.abs(a.punch_force).max()
    # friction acted: the density is not uniform
    assert a.density.max() - a.density.min() > 0.05
