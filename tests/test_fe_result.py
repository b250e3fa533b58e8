"""The result Dataset: names, units, final-configuration coordinates, netCDF round trip, atomic writes.

The solution here is a hand-made homogeneous double-action compression of the ring
(z -> 7.75 + z/2, r unchanged), so every expected value follows by hand.
"""
import json
import math
from pathlib import Path
from types import SimpleNamespace

import meshio
import numpy as np
import pytest
import xarray as xr
import yaml

from solver.fe.case import load_case
from solver.fe.mesh import build_mesh
from solver.fe.result import read_result, to_dataset, write_result, write_result_vtu

ROOT = Path(__file__).resolve().parents[1]
RING = ROOT / "config" / "cases" / "ring.yaml"

ELEMENT_VARS = ("density", "density_pl", "ev_pl", "eq_plastic_strain", "p", "q", "pb", "surface",
                "jacobian_ratio")


@pytest.fixture(scope="module")
def ring():
    data = yaml.safe_load(RING.read_text())
    data["material"] = str(ROOT / "config" / "ring-material.yaml")
    data["mesh"] = {"size": 1.0}            # 4 x 31 elements
    case = load_case(data)
    return case, build_mesh(case)


def homogeneous(case, mesh, n_inc=4, status="converged"):
    n_el = mesh.n_elements
    final = mesh.nodes.copy()
    final[:, 1] = 7.75 + 0.5 * mesh.nodes[:, 1]
    t = np.arange(1, n_inc + 1) / n_inc
    stroke = np.stack([7.75 * t, 7.75 * t], axis=1)
    ev = np.full(n_el, 0.01 + math.log(2.0))
    return SimpleNamespace(
        nodes_final=final, density=np.full(n_el, 6.4), density_pl=np.full(n_el, 6.4), ev_pl=ev,
        eq_plastic_strain=np.full(n_el, 0.5), p=np.full(n_el, 300.0), q=np.full(n_el, 200.0),
        pb=np.full(n_el, 350.0), surface=np.full(n_el, 2, np.int8), jacobian_ratio=np.full(n_el, 0.5),
        stress=np.tile([-200.0, -400.0, -200.0, 0.0], (n_el, 1)), time=t, punch_displacement=stroke,
        punch_force=np.stack([100 * t, 100 * t], axis=1), punch_names=["lower_0", "upper_0"], status=status,
        message="pressing completed", n_increments=n_inc, n_newton_iterations=3 * n_inc, wall_time_s=1.5,
        timings={"assembly": 0.5, "return_mapping": 0.25, "contact": 0.125, "linear_solve": 0.5})


def test_names_dims_units(ring):
    case, mesh = ring
    ds = to_dataset(case, mesh, homogeneous(case, mesh))
    for name in ELEMENT_VARS + ("stress", "volume", "column"):
        assert ds[name].dims[0] == "element"
    for name in ("node_r", "node_z", "node_r0", "node_z0"):
        assert ds[name].dims == ("node",)
    assert ds["connectivity"].dims == ("element", "corner")
    assert ds["time"].dims == ("increment",)
    assert ds["punch_displacement"].dims == ds["punch_force"].dims == ("increment", "punch")
    assert set(ds.coords) == {"r", "z", "punch", "component"}
    assert ds.sizes == {"element": 124, "node": 160, "corner": 4, "component": 4, "increment": 4, "punch": 2}
    for name in list(ds.data_vars) + list(ds.coords):
        assert "units" in ds[name].attrs, name
    units = {k: ds[k].attrs["units"] for k in ("density", "density_pl", "p", "q", "pb", "r", "z", "punch_force",
                                                "punch_displacement", "node_r0", "volume")}
    assert units == {"density": "g/cm3", "density_pl": "g/cm3", "p": "MPa", "q": "MPa", "pb": "MPa", "r": "mm",
                     "z": "mm", "punch_force": "kN", "punch_displacement": "mm", "node_r0": "mm", "volume": "mm3"}
    assert ds["surface"].dtype == np.int8
    assert ds["surface"].attrs["flag_meanings"].split() == ["elastic", "shear", "cap", "transition", "corner",
                                                            "apex"]
    assert ds["punch"].values.tolist() == ["lower_0", "upper_0"]
    assert ds.attrs["status"] == "converged" and ds.attrs["configuration"] == "end of pressing"
    assert ds.attrs["n_increments"] == 4 and ds.attrs["n_newton_iterations"] == 12
    assert ds.attrs["wall_time_s"] == 1.5 and ds.attrs["timing_linear_solve_s"] == 0.5
    assert json.loads(ds.attrs["parameters"]) == case.material.to_dict()
    assert load_case(json.loads(ds.attrs["case"])).columns == case.columns


def test_final_configuration_by_hand(ring):
    case, mesh = ring
    ds = to_dataset(case, mesh, homogeneous(case, mesh))
    # element 0: r 7.35..8.2125 (3.85/4), z 0..1 at fill -> 7.75..8.25 at the end
    assert math.isclose(float(ds["r"][0]), 7.35 + 3.85 / 8, rel_tol=1e-14)
    assert math.isclose(float(ds["z"][0]), 8.0, rel_tol=1e-14)
    assert float(ds["node_z"].min()) == 7.75 and float(ds["node_z"].max()) == 23.25
    assert float(ds["node_z0"].max()) == 31.0
    # final volume pi (11.2^2 - 7.35^2) 15.5: the fill mass over it is the mean density 6.4
    final_volume = math.pi * (11.2 ** 2 - 7.35 ** 2) * 15.5
    assert math.isclose(float(ds["volume"].sum()), final_volume, rel_tol=1e-13)
    mass = 3.2 * math.pi * (11.2 ** 2 - 7.35 ** 2) * 31.0
    assert math.isclose(float((ds["density"] * ds["volume"]).sum() / ds["volume"].sum()), mass / final_volume,
                        rel_tol=1e-13)
    assert np.array_equal(ds["connectivity"].values, mesh.elements)


def test_roundtrip_and_bitwise_determinism(ring, tmp_path):
    case, mesh = ring
    ds = to_dataset(case, mesh, homogeneous(case, mesh))
    a, b = tmp_path / "a.nc", tmp_path / "b.nc"
    write_result(ds, a)
    write_result(to_dataset(case, mesh, homogeneous(case, mesh)), b)
    assert a.read_bytes() == b.read_bytes()
    back = read_result(a)
    xr.testing.assert_identical(back, ds)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.nc", "b.nc"]     # no temporaries left


def test_write_is_atomic(ring, tmp_path):
    case, mesh = ring
    out = tmp_path / "result.nc"
    write_result(to_dataset(case, mesh, homogeneous(case, mesh)), out)
    before = out.read_bytes()
    bad = to_dataset(case, mesh, homogeneous(case, mesh))
    bad.attrs["not_serialisable"] = {"a": 1}            # netCDF attributes cannot hold a dict
    with pytest.raises(Exception):
        write_result(bad, out)
    assert out.read_bytes() == before                   # the old file is untouched
    assert [p.name for p in tmp_path.iterdir()] == ["result.nc"]


def test_failed_run_without_increments(ring, tmp_path):
    case, mesh = ring
    sol = homogeneous(case, mesh, n_inc=0, status="failed")
    sol.nodes_final = mesh.nodes.copy()
    sol.message = "no convergence at the minimum increment 1e-05; lower R or raise increments.max_newton"
    for k in ELEMENT_VARS[:-2]:
        setattr(sol, k, np.full(mesh.n_elements, np.nan))
    ds = to_dataset(case, mesh, sol)
    assert ds.sizes["increment"] == 0 and ds.attrs["configuration"] == "fill (no increment converged)"
    write_result(ds, tmp_path / "failed.nc")
    back = read_result(tmp_path / "failed.nc")
    assert back.attrs["status"] == "failed" and back.attrs["message"] == sol.message
    assert np.isnan(back["density"].values).all()


def test_bad_solution_is_named(ring):
    case, mesh = ring
    sol = homogeneous(case, mesh)
    sol.density = sol.density[:-1]
    with pytest.raises(ValueError, match=r"solution.density: expected shape \(124,\)"):
        to_dataset(case, mesh, sol)
    sol = homogeneous(case, mesh)
    sol.status = "ok"
    with pytest.raises(ValueError, match="solution.status"):
        to_dataset(case, mesh, sol)


def test_vtu_of_result(ring, tmp_path):
    case, mesh = ring
    ds = to_dataset(case, mesh, homogeneous(case, mesh))
    write_result_vtu(ds, tmp_path / "r.vtu")
    back = meshio.read(tmp_path / "r.vtu")
    assert np.array_equal(back.points[:, 1], ds["node_z"].values)
    assert np.array_equal(back.cell_data["density"][0], ds["density"].values)
    assert np.array_equal(back.cell_data["stress_z"][0], np.full(mesh.n_elements, -400.0))
    disp = back.point_data["displacement"]
    assert np.allclose(disp[:, 1], 7.75 - 0.5 * mesh.nodes[:, 1], rtol=0, atol=1e-14) and not disp[:, 0].any()


# ---------------------------------------------------------------------------
# the CLI end to end (a coarse ring: 4 x 31 elements)
# ---------------------------------------------------------------------------
def _coarse_ring(tmp_path, **extra):
    data = yaml.safe_load(RING.read_text())
    data["material"] = str(ROOT / "config" / "ring-material.yaml")
    data["mesh"] = {"size": 1.0}
    data.update(extra)
    path = tmp_path / "ring.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_cli_run_writes_result(tmp_path, capsys):
    from solver.cli import main

    case = _coarse_ring(tmp_path)
    out, vtu = tmp_path / "ring.nc", tmp_path / "ring.vtu"
    assert main(["run", str(case), "-o", str(out), "--vtu", str(vtu), "--set", "R=0.9"]) == 0
    printed = capsys.readouterr().out
    assert "increment" in printed and "newton" in printed and "residual" in printed
    ds = read_result(out)
    assert ds.attrs["status"] == "converged", ds.attrs["message"]
    assert json.loads(ds.attrs["parameters"])["R"] == 0.9
    # mass conservation: volume-weighted mean density = fill mass / final volume (= 3.2 x 2)
    mean = float((ds["density"] * ds["volume"]).sum() / ds["volume"].sum())
    assert abs(mean / 6.4 - 1) < 1e-9
    assert float(ds["node_z"].min()) == pytest.approx(7.75, abs=1e-12)
    assert float(ds["node_z"].max()) == pytest.approx(23.25, abs=1e-12)
    assert ds["time"].values[-1] == 1.0
    assert meshio.read(vtu).cells_dict["quad"].shape == (124, 4)


def test_cli_notes_elements_above_the_theoretical_density(tmp_path, capsys):
    """A flanged bushing (two levels, a core rod; a user's part) pressed hard: elements end above
    7.85 g/cm3 by their elastic compression under load, which the run says (it was silent)."""
    from solver.cli import main

    material = str(ROOT / "config" / "ring-material.yaml")
    case = tmp_path / "bushing.yaml"
    case.write_text(yaml.safe_dump({
        "material": material, "core_rod": True, "process": "double", "mesh": {"size": 0.5},
        "columns": [{"r": [4.0, 6.0], "fill": [0.0, 20.0], "final": [5.0, 15.0]},
                    {"r": [6.0, 12.0], "fill": [6.0, 16.0], "final": [8.5, 13.5]}],
        "friction": {"die": 0.17, "core_rod": 0.17, "side": 0.17, "punch": "tied"}}))
    out = tmp_path / "bushing.nc"
    assert main(["run", str(case), "-o", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    ds = read_result(out)
    rho = ds["density"].values
    assert ds.attrs["status"] == "converged" and rho.max() > 7.85 and ds["density_pl"].values.max() <= 7.85
    assert f"note: {int((rho > 7.85).sum())} element(s) end above the theoretical density 7.85" in printed, printed
    assert "elastic compression" in printed
    capsys.readouterr()
    ring = _coarse_ring(tmp_path)
    assert main(["run", str(ring), "-o", str(tmp_path / "ring.nc"), "--quiet"]) == 0
    assert "theoretical density" not in capsys.readouterr().out


def test_cli_recorded_failure_exits_zero(tmp_path):
    from solver.cli import main

    case = _coarse_ring(tmp_path, time_limit_s=1e-9)
    out = tmp_path / "ring.nc"
    assert main(["run", str(case), "-o", str(out), "--quiet"]) == 0
    ds = read_result(out)
    assert ds.attrs["status"] == "failed" and "time_limit_s" in ds.attrs["message"]


def test_a_run_timed_out_below_todays_limit_is_made_again(tmp_path):
    """fe.time_limit_s raised, as a timed-out run's message advises: the rerun's check at start sets
    the run aside (result.nc.timed_out) and removes its comparison, so that it is made again.
    Before, the failed result was reused and the advice did nothing (a rerun audit)."""
    from solver.cli import main
    from capfit.run_store import recover_runs

    case = _coarse_ring(tmp_path, time_limit_s=1e-9)
    run = tmp_path / "runs" / "abc123abc123" / "R=0.88"
    run.mkdir(parents=True)
    assert main(["run", str(case), "-o", str(run / "result.nc"), "--quiet"]) == 0
    comparison = tmp_path / "out" / "calibration" / "compare" / "abc123abc123" / "R=0.88.json"
    comparison.parent.mkdir(parents=True)
    comparison.write_text("{}")
    # the same limit: the failure stands
    assert recover_runs(tmp_path / "out", tmp_path / "runs", time_limit_s=1e-9) == []
    lines = recover_runs(tmp_path / "out", tmp_path / "runs", time_limit_s=600)
    assert len(lines) == 1 and "below fe.time_limit_s = 600" in lines[0][1], lines
    assert not comparison.exists() and not (run / "result.nc").exists() and (run / "result.nc.timed_out").exists()


@pytest.mark.parametrize("args, words", [
    (["run", "{case}", "-o", "{tmp}/missing/r.nc"], ["-o", "does not exist"]),
    (["run", "{case}", "-o", "{tmp}/r.csv"], ["-o", ".nc"]),
    (["run", "{case}", "-o", "{tmp}/r.nc", "--vtu", "{tmp}/r.vtk"], ["--vtu", ".vtu"]),
    (["run", "{case}", "-o", "{tmp}/r.nc", "--set", "R"], ["--set 'R'", "NAME=NUMBER"]),
    (["run", "{case}", "-o", "{tmp}/r.nc", "--set", "X=1"], ["--set X", "not a material parameter"]),
    (["run", "{case}", "-o", "{tmp}/r.nc", "--set", "alpha=0.3"], ["'alpha'", "0.234961"]),
    (["run", "{case}", "-o", "{tmp}/r.nc", "--set", "R=nan"], ["'R'", "finite number in (0, inf)"]),
    (["run", "{case}", "-o", "{tmp}/r.nc", "--set", "mu=1e999"], ["'mu'", "finite number in [0, 1]"]),
    (["run", "{case}", "-o", "{tmp}/r.nc", "--set", "mu_scale=inf"], ["'mu_scale'", "in [0.1, 10]"]),
    (["run", "{tmp}/none.yaml", "-o", "{tmp}/r.nc"], ["none.yaml", "cannot read case file"]),
    (["mesh", "{case}", "-o", "{tmp}/m.txt"], ["-o", ".vtu or .xdmf"]),
])
def test_cli_bad_input_exits_2(tmp_path, capsys, args, words):
    from solver.cli import main

    case = _coarse_ring(tmp_path)
    argv = [a.format(case=case, tmp=tmp_path) for a in args]
    assert main(argv) == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err, (w, err)
    assert not (tmp_path / "r.nc").exists()


def test_cli_mesh(tmp_path):
    from solver.cli import main

    out = tmp_path / "hub.vtu"
    assert main(["mesh", str(ROOT / "config" / "cases" / "hub.yaml"), "-o", str(out)]) == 0
    back = meshio.read(out)
    mesh = build_mesh(load_case(ROOT / "config" / "cases" / "hub.yaml"))
    assert np.array_equal(back.cells_dict["quad"], mesh.elements)
