"""The 3-D solver (hexahedra, prismatic tooling) through the shared Newton driver.

- frictionless closed die of a prism (a rectangle): uniform to 1e-10, the punch stress equal to
  the material-point driver's on the same logarithmic strain increments (1e-6), mass exact;
- objectivity: the whole part (mesh, walls) turned by 30 degrees about z, with wall friction,
  gives the turned result (1e-8);
- the die walls of a rotated rectangle expressed in local axes hold the nodes on them;
- the lug at its softest corner (R 1.5, alpha 0.22): the first increments converge with the default
  elastic slip at 1.5 mm, where exact stick chattered.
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


def _wedge_and_axisymmetric(size, angle=5.0, mu=0.17):
    """The ring of config/cases/ring.yaml as a 3-D wedge between two mirror planes, and axisymmetric."""
    t = math.radians(angle)
    circle = lambda r: {"circle": {"centre": [0.0, 0.0], "radius": r}}      # noqa: E731
    common = {"material": MATERIAL, "friction": {"die": mu, "core_rod": mu, "punch": "tied"},
              "process": "double", "mesh": {"size": size}}
    wedge = load_case({"geometry": "prismatic", "outline": circle(11.2), "holes": [circle(7.35)],
                       "mirror": [{"point": [0, 0], "normal": [0, -1]},
                                  {"point": [0, 0], "normal": [-math.sin(t), math.cos(t)]}],
                       "columns": [{"fill": [0.0, 31.0], "final": [7.75, 23.25]}], **common})
    axi = lambda s: load_case({"columns": [{"r": [7.35, 11.2], "fill": [0.0, 31.0], "final": [7.75, 23.25]}],  # noqa: E731
                               "core_rod": True, **{**common, "mesh": {"size": s}}})
    return wedge, axi


def _at(mesh, sol, points):
    from scipy.interpolate import LinearNDInterpolator, NearestNDInterpolator

    from solver.fe.mesh import element_centre
    c = element_centre(sol.nodes_final, mesh.elements)
    out = LinearNDInterpolator(c, sol.density)(points)
    miss = np.isnan(out)
    out[miss] = NearestNDInterpolator(c, sol.density)(points[miss])
    return out


def test_ring_wedge_matches_the_axisymmetric_solver():
    """Punch force within 1 %, mass exact, and the 3-D density as close to a fine axisymmetric
    reference as the axisymmetric run at the same element size (their difference from each
    other is the two meshes' discretisation: see bench/bench_fe3d.py sector)."""
    from solver.fe3d.element import volumes

    wedge_case, axi = _wedge_and_axisymmetric(0.7)
    wedge_mesh = build_mesh(wedge_case)
    wedge = solve(wedge_case, wedge_mesh)
    axi_case, fine_case = axi(0.7), axi(0.175)
    axi_mesh, fine_mesh = build_mesh(axi_case), build_mesh(fine_case)
    ring, fine = solve(axi_case, axi_mesh), solve(fine_case, fine_mesh)
    assert wedge.status == ring.status == fine.status == "converged"
    assert np.abs(wedge.punch_force[-1] / ring.punch_force[-1] - 1).max() < 0.01
    V0 = volumes(np.ascontiguousarray(wedge_mesh.nodes), np.ascontiguousarray(wedge_mesh.elements))[0]
    V1 = volumes(np.ascontiguousarray(wedge.nodes_final), np.ascontiguousarray(wedge_mesh.elements))[0]
    assert abs((wedge.density * V1).sum() / (wedge_case.material.fill_density * V0.sum()) - 1) < 1e-9
    c3 = wedge.nodes_final[wedge_mesh.elements].mean(axis=1)
    rz = np.column_stack([np.hypot(c3[:, 0], c3[:, 1]), c3[:, 2]])
    from solver.fe.mesh import element_centre
    err_3d = np.sqrt(np.mean((wedge.density - _at(fine_mesh, fine, rz)) ** 2))
    ca = element_centre(ring.nodes_final, axi_mesh.elements)
    err_axi = np.sqrt(np.mean((ring.density - _at(fine_mesh, fine, ca)) ** 2))
    assert err_3d <= 1.15 * err_axi, (err_3d, err_axi)
    # the wedge's two elements through the angle see the same state (axisymmetry)
    assert np.sqrt(np.mean((wedge.density - _at(axi_mesh, ring, rz)) ** 2)) < 0.05


def test_section_of_a_prismatic_result_reads_as_a_map(tmp_path):
    from capfit.compare import area_average
    from solver.fe.result import read_result, write_result
    from solver.fe3d.section import section

    case = prism_case(mu=0.2)
    mesh = build_mesh(case)
    sol = solve(case, mesh)
    path = tmp_path / "result.nc"
    write_result(to_dataset(case, mesh, sol), path)
    ds = read_result(path)
    sec = section(ds, (0.0, 1.5), (1.0, 0.0))
    assert float(sec["node_r"].min()) == pytest.approx(0.0, abs=1e-12)
    assert float(sec["node_r"].max()) == pytest.approx(4.0, abs=1e-9)
    assert float(sec["node_z"].max()) == pytest.approx(H1, abs=1e-9)
    # every cell's value is that of the hexahedron containing its centre
    src = np.asarray(sec["source_element"])
    assert np.array_equal(np.asarray(sec["density"]), sol.density[src])
    # a photo's average over the section is the mean, over its sample points, of the hexahedron
    # each lies in (up to the section's cell size: the samples take their cell's element)
    from capfit.compare import sample_points
    from solver.fe3d.section import locate
    r, z, w, h = np.array([1.0, 3.0]), np.array([2.0, 2.0]), np.array([0.5, 0.5]), np.array([0.65, 0.65])
    v = area_average(sec, r, z, w, h)
    pts = sample_points(r, z, w, h, 10)
    for k in range(2):
        p3 = np.column_stack([pts[k, :, 0], np.full(len(pts[k]), 1.5), pts[k, :, 1]])
        owner = locate(sol.nodes_final, mesh.elements, p3)
        assert np.all(owner >= 0)
        assert v[k] == pytest.approx(sol.density[owner].mean(), abs=0.05 * np.ptp(sol.density))
    with pytest.raises(ValueError, match="misses the part"):
        section(ds, (0.0, 10.0), (1.0, 0.0))


def test_compare_takes_a_prismatic_result_on_its_measured_section():
    import xarray as xr

    from capfit.compare import compare

    case = prism_case(mu=0.2)
    mesh = build_mesh(case)
    ds = to_dataset(case, mesh, solve(case, mesh))
    plane = {"point": [0.0, 1.5], "direction": [1.0, 0.0]}
    r, z = np.meshgrid(np.linspace(0.5, 3.5, 4), np.linspace(0.6, 3.9, 4))
    n = r.size
    empty = xr.Dataset({"r": ("photo", r.ravel()), "z": ("photo", z.ravel()), "width": ("photo", np.full(n, 0.5)),
                        "height": ("photo", np.full(n, 0.65)), "density": ("photo", np.zeros(n))})
    sim = compare(ds, empty, section=plane)["sim"]
    measured = empty.assign(density=("photo", np.asarray(sim)))
    out = compare(ds, measured, section=plane)
    assert out["status"] == "ok" and out["rmse"] == pytest.approx(0.0, abs=1e-12) and out["r"] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="measurement.section"):
        compare(ds, measured)


def _punch_work(sol, name):
    """Work of a punch on the part (N mm) from its force (kN) - travel (mm) history."""
    j = sol.punch_names.index(name)
    d = np.concatenate([[0.0], sol.punch_displacement[:, j]])
    F = np.concatenate([[0.0], sol.punch_force[:, j]])
    return 1000.0 * float(np.sum(0.5 * (F[1:] + F[:-1]) * np.diff(d)))


def test_energy_balance_and_hourglass_share(closed_die):
    """Without friction the internal work equals the punch's work (round-off) and a uniform
    deformation excites no hourglass; with die friction the punch also pays the friction's
    dissipation, and the hourglass forces do a small share of the internal work (ALLAE / ALLIE)."""
    case, mesh, sol = closed_die
    W = _punch_work(sol, "upper_0")
    assert abs(sol.energy["internal"] / W - 1.0) < 1e-10
    assert abs(sol.energy["hourglass"]) < 1e-12 * sol.energy["internal"]
    case = prism_case(mu=0.15)
    fr = solve(case, build_mesh(case))
    assert fr.status == "converged", fr.message
    W = _punch_work(fr, "upper_0")
    share = fr.energy["hourglass"] / fr.energy["internal"]
    print(f"with friction 0.15: internal {fr.energy['internal']:.1f} N mm, punch {W:.1f}, hourglass share {share:.2e}")
    assert fr.energy["internal"] < W
    assert 0.0 < share < 0.01


def _lug_corner(size, elastic_slip=None):
    """The lug at (R, alpha) = (1.5, 0.22), a corner of the calibration's search box, at element size
    ``size`` (mm), with ``friction.elastic_slip`` if given."""
    from solver.fe.case import with_design_values

    case = with_design_values(load_case(Path(__file__).resolve().parents[1] / "config" / "cases" / "lug.yaml"),
                              {"R": 1.5, "alpha": 0.22})
    friction = (case.friction if elastic_slip is None
                else dataclasses.replace(case.friction, elastic_slip=elastic_slip))
    return dataclasses.replace(case, mesh=dataclasses.replace(case.mesh, size=size), friction=friction)


def test_lug_corner_first_increments_converge_with_elastic_slip():
    """The lug's softest corner at 1.5 mm: with exact stick, neighbouring die and core-rod nodes
    alternated stick and slip at every converged iterate (slips of 0.03 to 0.5 um, reaction 1.02 to
    2.8 mu N at release) until the increment of 0.000625 failed at the second increment, and the
    run at its minimum increment.  With the default elastic slip (0.005 of the element length,
    7.5 um here) stick or slip follows the iterate and three increments of that size converge
    without a cutback."""
    case = _lug_corner(size=1.5)
    dt = 0.000625
    inc = dataclasses.replace(case.increments, initial=dt, minimum=dt, maximum=dt, max_increments=3)
    sol = solve(dataclasses.replace(case, increments=inc), build_mesh(case))
    assert sol.n_increments == 3, sol.message
    assert "maximum number of increments (3) reached" in sol.message


def test_lug_first_increment_converges_where_the_wall_slip_turns():
    """The lug at (R, alpha) = (1.5, 0.22), a corner of the calibration's search box: the powder is
    soft in shear there, so the slip of ~100 wall nodes turns within the first increment.  With the
    slip direction re-set only between Newton solves, every re-solve turned it again (0.1 to 15
    degrees) and the increment failed at any size; with the direction linearised in the Newton
    (``Tooling3D.follow_slip``) the first increment converges at the run's initial size.  Exact
    stick (``friction.elastic_slip: 0``), the friction this linearisation serves."""
    case = _lug_corner(size=2.0, elastic_slip=0.0)
    inc = dataclasses.replace(case.increments, minimum=case.increments.initial, max_increments=1)
    case = dataclasses.replace(case, increments=inc)
    sol = solve(case, build_mesh(case))
    assert sol.n_increments == 1, sol.message
    assert sol.time[0] == pytest.approx(case.increments.initial)
    assert "maximum number of increments (1) reached" in sol.message
