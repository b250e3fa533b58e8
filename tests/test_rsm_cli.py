"""python -m capfit rsm: init / ask / compare / tell / status / region, in process."""
import csv
import json

import numpy as np
import pytest
import xarray as xr

from capfit.cli import main
from capfit.rsm import Optimizer
from solver.fe.result import RESULT_VARIABLES

P = {"R": (0.01, 1.5), "alpha": (0.01, 0.22)}
START = {"R": 0.3, "alpha": 0.05}


def ssr(p):
    return float((p["R"] - 0.9) ** 2 / 0.5 + (p["alpha"] - 0.1) ** 2 / 0.01 + 0.2)


def test_cli_rounds_match_the_library(tmp_path, capsys):
    state = tmp_path / "state.json"
    assert main(["rsm", "init", "-o", str(state), "--param", "R=0.01:1.5", "--param", "alpha=0.01:0.22",
                 "--start", "R=0.3", "--start", "alpha=0.05"]) == 0
    lib = Optimizer.create(P, START)
    for rnd in range(100):
        design = tmp_path / "design.csv"
        assert main(["rsm", "ask", str(state), "-o", str(design)]) == 0
        rows = list(csv.DictReader(design.open()))
        pts = [{"R": float(r["R"]), "alpha": float(r["alpha"])} for r in rows]
        assert pts == lib.ask() and [r["key"] for r in rows] == lib.keys()
        if not pts:
            break
        files = []
        for i, p in enumerate(reversed(pts)):              # any file order
            f = tmp_path / f"v{rnd}_{i}.json"
            f.write_text(json.dumps({"point": p, "ssr": ssr(p), "n": 20}))
            files.append(str(f))
        assert main(["rsm", "tell", str(state)] + files) == 0
        lib.tell([{"ssr": ssr(p), "n": 20} for p in pts])
    assert Optimizer.from_state(state).state == lib.state
    capsys.readouterr()
    assert main(["rsm", "status", str(state)]) == 0
    status = json.loads(capsys.readouterr().out)
    assert status["done"] and status["best"] == lib.best()["point"]
    region = tmp_path / "region.json"
    assert main(["rsm", "region", str(state), "-o", str(region)]) == 0
    assert json.loads(region.read_text())["beale"]["identifiable"] is True


def test_cli_bad_input_is_one_clear_line(tmp_path, capsys):
    state = tmp_path / "s.json"
    rc = main(["rsm", "init", "-o", str(state), "--param", "R=1.5:0.01", "--start", "R=0.3"])
    assert rc == 2 and "parameter 'R': bounds must be finite with lower < upper" in capsys.readouterr().err
    assert not state.exists()
    rc = main(["rsm", "init", "-o", str(state), "--param", "R=0.01-1.5", "--start", "R=0.3"])
    assert rc == 2 and "expected NAME=LOWER:UPPER" in capsys.readouterr().err
    main(["rsm", "init", "-o", str(state), "--param", "R=0.01:1.5", "--start", "R=0.3"])
    bad = tmp_path / "v.json"
    bad.write_text(json.dumps({"point": {"R": 0.123}, "ssr": 1.0}))
    assert main(["rsm", "tell", str(state), str(bad)]) == 2
    assert "not pending" in capsys.readouterr().err


def complete_result(res):
    """A hand-made result given the variables and attributes the compare does not read (zeros),
    which every result of python -m solver run has."""
    n_el = res.sizes["element"]
    shapes = {"stress": (("element", "component"), (n_el, 4)), "time": (("increment",), (1,)),
              "punch_displacement": (("increment", "punch"), (1, 1)), "punch_force": (("increment", "punch"), (1, 1))}
    for name in RESULT_VARIABLES:
        if name not in res:
            dims, shape = shapes.get(name, (("element",), (n_el,)))
            res[name] = (dims, np.zeros(shape))
    return res.assign_attrs(message="", case="{}", parameters="{}")


def write_compare_inputs(tmp_path, nan_element=None):
    """result.nc: one square element per mm on [0, 4] x [0, 3], density 6 + 0.1 r (NaN in element
    nan_element); map.nc: three photos of two specimens, each photo exactly one element.
    Returns the photos' r and the (specimen, photo) measurement."""
    n_r, n_z = 4, 3
    R, Z = np.meshgrid(np.arange(n_r + 1.0), np.arange(n_z + 1.0), indexing="ij")
    node = lambda i, j: i * (n_z + 1) + j
    conn = np.array([[node(i, j), node(i + 1, j), node(i + 1, j + 1), node(i, j + 1)]
                     for i in range(n_r) for j in range(n_z)])
    rc, zc = R.ravel()[conn].mean(1), Z.ravel()[conn].mean(1)
    density = 6.0 + 0.1 * rc
    if nan_element is not None:
        density[nan_element] = np.nan
    res = xr.Dataset({"density": ("element", density), "density_pl": ("element", 6.0 + 0.1 * rc),
                      "node_r": ("node", R.ravel()), "node_z": ("node", Z.ravel()),
                      "connectivity": (("element", "corner"), conn)},
                     coords={"r": ("element", rc), "z": ("element", zc)}, attrs={"status": "converged"})
    complete_result(res).to_netcdf(tmp_path / "result.nc")
    pr, pz = np.array([0.5, 1.5, 2.5]), np.array([1.5, 1.5, 1.5])
    meas = np.array([[6.0, 6.2, 6.3], [6.1, 6.2, 6.2]])
    mp = xr.Dataset({"density": ("photo", meas.mean(0)), "density_by_specimen": (("specimen", "photo"), meas),
                     "excluded": ("photo", [False, False, False])},
                    coords={"r": ("photo", pr), "z": ("photo", pz), "width": ("photo", [1.0] * 3),
                            "height": ("photo", [1.0] * 3)})
    mp.to_netcdf(tmp_path / "map.nc")
    return pr, meas


def test_cli_compare_writes_values_for_tell(tmp_path):
    pr, meas = write_compare_inputs(tmp_path)
    out = tmp_path / "values.json"
    assert main(["rsm", "compare", str(tmp_path / "result.nc"), str(tmp_path / "map.nc"),
                 "--point", "R=0.3", "-o", str(out)]) == 0
    v = json.loads(out.read_text())
    # each photo covers exactly one element: sim = 6 + 0.1 r
    assert np.allclose(v["sim"], 6.0 + 0.1 * pr)
    d = 6.0 + 0.1 * pr - meas.mean(0)
    assert v["ssr"] == pytest.approx(d @ d) and v["point"] == {"R": 0.3}


def test_cli_compare_refuses_a_nan_instead_of_writing_invalid_json(tmp_path, capsys):
    write_compare_inputs(tmp_path, nan_element=1)      # element 1 (r 0.5, z 1.5) holds photo 0
    out = tmp_path / "values.json"
    assert main(["rsm", "compare", str(tmp_path / "result.nc"), str(tmp_path / "map.nc"),
                 "--point", "R=0.3", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{out} not written" in err and "non-finite" in err and "ssr" in err and "sim" in err
    assert not out.exists()
