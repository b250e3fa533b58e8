"""solver.mesh_store: a case's mesh written once (python -m solver mesh -o mesh.nc) and read by its runs."""
import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from solver.fe.case import load_case, with_design_values
from solver.fe.mesh import build_mesh
from solver.fe.result import to_dataset
from solver.fe.solve import solve
from solver.mesh_store import MeshFileError, mesh_dataset, mesh_from_dataset, read_mesh_file, write_mesh_file

ROOT = Path(__file__).resolve().parents[1]
MATERIAL = str(ROOT / "config" / "ring-material.yaml")
RING = {"material": MATERIAL, "columns": [{"r": [7.35, 11.2], "fill": [0.0, 8.0], "final": [2.0, 6.0]}],
        "core_rod": True, "friction": {"die": 0.17, "core_rod": 0.17, "punch": "tied"}, "mesh": {"size": 1.0}}
HUB = ROOT / "config" / "cases" / "hub.yaml"
PRISM = {"geometry": "prismatic", "material": MATERIAL,
         "outline": {"path": [[0, 0], [6, 0], [6, 4], {"arc": {"centre": [4, 4], "ccw": True}}, [4, 6], [0, 6]]},
         "holes": [{"circle": {"centre": [2, 3], "radius": 0.8}}],
         "columns": [{"fill": [0.0, 4.0], "final": [1.0, 3.0]}],
         "friction": {"die": 0.1, "core_rod": 0.1, "punch": "tied"}, "mesh": {"size": 1.0}}


def same_mesh(a, b):
    """Every field equal, arrays with their dtypes (nested wall entries and side faces too)."""
    assert type(a) is type(b)
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "node_sets":
            assert list(x) == list(y)
            for k in x:
                assert x[k].dtype == y[k].dtype and np.array_equal(x[k], y[k]), k
        elif f.name in ("walls", "side_faces"):
            for u, v in (zip(x, y) if f.name == "side_faces" else [(x, y)]):
                for g in dataclasses.fields(u):
                    p, q = getattr(u, g.name), getattr(v, g.name)
                    assert (np.array_equal(p, q) and np.asarray(p).dtype.kind == np.asarray(q).dtype.kind
                            if isinstance(p, np.ndarray) else p == q), (f.name, g.name)
            assert len(x) == len(y)
        elif isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y), f.name
        else:
            assert x == y, f.name


@pytest.mark.parametrize("data", [RING, HUB, PRISM], ids=["ring", "hub", "prism"])
def test_round_trip_is_exact(tmp_path, data):
    case_file = tmp_path / "case.yaml"
    case_file.write_text(yaml.safe_dump(data) if isinstance(data, dict) else Path(data).read_text())
    if not isinstance(data, dict):   # the hub's card path is relative to its folder
        case_file = Path(data)
    mesh = build_mesh(load_case(case_file))
    write_mesh_file(mesh, case_file, tmp_path / "mesh.nc")
    same_mesh(mesh, read_mesh_file(tmp_path / "mesh.nc", case_file))
    same_mesh(mesh, mesh_from_dataset(mesh_dataset(mesh, "x")))


def test_a_mesh_of_another_case_file_is_refused(tmp_path):
    case_file = tmp_path / "case.yaml"
    case_file.write_text(yaml.safe_dump(RING))
    write_mesh_file(build_mesh(load_case(case_file)), case_file, tmp_path / "mesh.nc")
    case_file.write_text(yaml.safe_dump({**RING, "mesh": {"size": 0.5}}))
    with pytest.raises(MeshFileError, match="built from another case file.*rebuild it with python -m solver mesh"):
        read_mesh_file(tmp_path / "mesh.nc", case_file)
    (tmp_path / "bad.nc").write_text("not netcdf")
    with pytest.raises(MeshFileError, match="bad.nc: not a readable mesh file"):
        read_mesh_file(tmp_path / "bad.nc", case_file)


def run_cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "solver", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=600)


def test_a_run_on_the_stored_mesh_is_the_run_that_meshes_itself(tmp_path):
    """python -m solver mesh -o mesh.nc, then the run on it: bit-identical to the run that meshes;
    run --mesh with the mesh of another case file exits 2 naming the option, before any work."""
    case_file = tmp_path / "case.yaml"
    case_file.write_text(yaml.safe_dump(RING))
    proc = run_cli("mesh", case_file, "-o", "mesh.nc", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    case = with_design_values(load_case(case_file), {"R": 0.8})
    own = to_dataset(case, build_mesh(case), solve(case, build_mesh(case)))
    stored_mesh = read_mesh_file(tmp_path / "mesh.nc", case_file)
    stored = to_dataset(case, stored_mesh, solve(case, stored_mesh))
    for v in ("density", "stress", "node_r", "node_z", "punch_force"):
        assert np.array_equal(own[v].values, stored[v].values), v
    other = tmp_path / "other.yaml"
    other.write_text(yaml.safe_dump({**RING, "columns": [{**RING["columns"][0], "fill": [0.0, 9.0]}]}))
    proc = run_cli("run", other, "--mesh", "mesh.nc", "-o", "x.nc", cwd=tmp_path)
    assert proc.returncode == 2 and "--mesh mesh.nc: built from another case file" in proc.stderr
    assert not (tmp_path / "x.nc").exists()
