"""The material-point driver (solver.driver): ramps, mixed control, CSV, validation.

The driver's logic is tested against stand-in material kernels defined here
(isotropic linear elasticity and a nonlinear variant), so the closed forms
are those of elasticity and the tests do not depend on the DPC kernel.
Tests that use the real DPC kernel are at the end.
"""
from __future__ import annotations

import math
import numpy as np
import pandas as pd
import pytest
import yaml

from solver import driver
from solver.card import CardError, load_material
from solver.cli import main
from solver.driver import COLUMNS, MaterialPointError, PathError, load_path, run_path
from solver.material import PointUpdate, Status, Surface
from solver.material.arrays import P_E, P_NU

E, NU = 1000.0, 0.25
LAM = E * NU / ((1 + NU) * (1 - 2 * NU))
MU = E / (2 * (1 + NU))

CARD = {
    "d": 10.0, "beta": 60.0, "R": 0.8, "alpha": 0.02, "K": 1.0, "ev_pl0": 0.0,
    "hardening": {"pb": [5.0, 50.0, 500.0], "ev_pl": [0.0, 0.2, 0.6]},
    "E": E, "nu": NU, "fill_density": 3.0, "theoretical_density": 7.5,
}


@pytest.fixture
def card():
    return load_material(dict(CARD))


def elastic_matrix(arrays) -> np.ndarray:
    """Isotropic D (6, 6) for engineering shear, from the card's constant E and nu."""
    e, nu = arrays.dens_y[P_E, 0], arrays.dens_y[P_NU, 0]
    lam, mu = e * nu / ((1 + nu) * (1 - 2 * nu)), e / (2 * (1 + nu))
    d = np.zeros((6, 6))
    d[:3, :3] = lam
    d[range(3), range(3)] += 2 * mu
    d[range(3, 6), range(3, 6)] = mu
    return d


def linear_elastic(arrays, de, stress_n, ev_pl_n, eps_pl_n, density_n, substeps=0, out=None):
    """Stand-in kernel: rate-form linear elasticity, every point elastic and ok (fresh outputs, out unused)."""
    d = elastic_matrix(arrays)
    de = np.asarray(de).reshape(-1, 6)
    n = de.shape[0]
    return PointUpdate(stress_n + de @ d.T, np.array(ev_pl_n, float), np.array(eps_pl_n, float),
                       np.broadcast_to(d, (n, 6, 6)).copy(), np.full(n, Surface.ELASTIC, np.int8),
                       np.zeros(n, np.int8), np.ones(n, np.int32))


CUBIC = 0.05   # 1/MPa^2: strong enough that Newton needs several iterations


def cubic_elastic(arrays, de, stress_n, ev_pl_n, eps_pl_n, density_n, substeps=0, out=None):
    """Stand-in kernel with a nonlinear response: ds = y + c y^3, y = D de (componentwise)."""
    d = elastic_matrix(arrays)
    de = np.asarray(de).reshape(-1, 6)
    y = de @ d.T
    tangent = (1 + 3 * CUBIC * y**2)[:, :, None] * d[None]
    base = linear_elastic(arrays, de, stress_n, ev_pl_n, eps_pl_n, density_n)
    return base._replace(stress=stress_n + y + CUBIC * y**3, tangent=tangent)


@pytest.fixture
def elastic(monkeypatch):
    monkeypatch.setattr(driver, "update_contiguous", linear_elastic)


def path(*segments):
    return load_path(list(segments))


# ---------------------------------------------------------------------------
# ramps under strain control
# ---------------------------------------------------------------------------
def test_columns_rows_and_linear_strain_ramp(card, elastic):
    out = run_path(card, path({"steps": 4, "strain": {"zz": -0.02}}, {"steps": 2, "strain": {"xx": 0.01}}))
    assert list(out.columns) == list(COLUMNS)
    assert out["step"].tolist() == [1, 2, 3, 4, 5, 6]
    ezz = [-0.005, -0.01, -0.015, -0.02, -0.02, -0.02]   # held after segment 1
    exx = [0, 0, 0, 0, 0.005, 0.01]                       # zero until named
    np.testing.assert_allclose(out["ezz"], ezz, rtol=1e-15, atol=1e-18)
    np.testing.assert_allclose(out["exx"], exx, rtol=1e-15, atol=1e-18)
    assert out["ezz"].iloc[3] == -0.02 and out["exx"].iloc[5] == 0.01   # targets exact at segment ends
    assert (out[["eyy", "exy", "eyz", "exz"]] == 0).all().all()
    ex, ez = np.array(exx), np.array(ezz)
    np.testing.assert_allclose(out["szz"], LAM * (ex + ez) + 2 * MU * ez, rtol=1e-12)
    np.testing.assert_allclose(out["sxx"], LAM * (ex + ez) + 2 * MU * ex, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(out["syy"], LAM * (ex + ez), rtol=1e-12, atol=1e-12)
    # p compression positive, q von Mises, from the closed-form stresses
    sx, sy, sz = LAM * (ex + ez) + 2 * MU * ex, LAM * (ex + ez), LAM * (ex + ez) + 2 * MU * ez
    np.testing.assert_allclose(out["p"], -(sx + sy + sz) / 3, rtol=1e-12)
    q = np.sqrt(0.5 * ((sx - sy) ** 2 + (sy - sz) ** 2 + (sz - sx) ** 2))
    np.testing.assert_allclose(out["q"], q, rtol=1e-12)
    assert (out["surface"] == "elastic").all()
    assert (out["ev_pl"] == 0.0).all() and (out["pb"] == 5.0).all()


def test_shear_columns_are_tensor_components(card, monkeypatch):
    seen = []

    def recording(arrays, de, *rest, **kw):
        seen.append(np.array(de).ravel())
        return linear_elastic(arrays, de, *rest, **kw)

    monkeypatch.setattr(driver, "update_contiguous", recording)
    out = run_path(card, path({"steps": 2, "strain": {"xy": 0.001, "xz": -0.002}}))
    np.testing.assert_allclose(out["exy"], [0.0005, 0.001], rtol=1e-15)
    # the material sees engineering shear gamma = 2 eps; sxy = 2 mu exy
    np.testing.assert_allclose(seen[0][[3, 5]], [0.001, -0.002], rtol=1e-15)
    np.testing.assert_allclose(out["sxy"], 2 * MU * out["exy"], rtol=1e-12)
    np.testing.assert_allclose(out["sxz"], [-2 * MU * 0.001, -2 * MU * 0.002], rtol=1e-12)
    # pure shear: p = 0 and q = sqrt(3) |tau|
    np.testing.assert_allclose(out["p"], 0.0, atol=1e-12)
    tau = np.hypot(out["sxy"], out["sxz"])
    np.testing.assert_allclose(out["q"], math.sqrt(3) * tau, rtol=1e-12)


def test_density_and_committed_state_passed_to_material(card, monkeypatch):
    seen = []

    def recording(arrays, de, stress_n, ev_pl_n, eps_pl_n, density_n, substeps=0, out=None):
        seen.append((float(density_n[0]), np.array(stress_n).ravel().copy(), float(ev_pl_n[0])))
        return linear_elastic(arrays, de, stress_n, ev_pl_n, eps_pl_n, density_n, substeps)

    monkeypatch.setattr(driver, "update_contiguous", recording)
    out = run_path(card, path({"steps": 3, "strain": {"xx": -0.03, "zz": -0.06}}))
    traces = [0.0, -0.03, -0.06]              # tr(eps) at the start of increments 1..3
    np.testing.assert_allclose([s[0] for s in seen], [3.0 * math.exp(-t) for t in traces], rtol=1e-15)
    # each increment starts from the previous row's stress; ev_pl starts at ev_pl0
    assert np.all(seen[0][1] == 0.0) and seen[0][2] == CARD["ev_pl0"]
    for k in (1, 2):
        np.testing.assert_array_equal(seen[k][1], out.loc[k - 1, ["sxx", "syy", "szz", "sxy", "syz", "sxz"]])


def test_card_is_packed_once(card, elastic, monkeypatch):
    calls = []
    original = driver.pack
    monkeypatch.setattr(driver, "pack", lambda c: calls.append(1) or original(c))
    run_path(card, path({"steps": 50, "strain": {"zz": -0.1}}, {"steps": 10, "stress": {"xx": -1.0}}))
    assert len(calls) == 1


# ---------------------------------------------------------------------------
# mixed control
# ---------------------------------------------------------------------------
def test_uniaxial_stress(card, elastic):
    out = run_path(card, path({"steps": 5, "strain": {"zz": -0.01}, "stress": {"xx": 0.0, "yy": 0.0}}))
    ezz = -0.01 * np.arange(1, 6) / 5
    np.testing.assert_allclose(out["exx"], -NU * ezz, rtol=1e-9)
    np.testing.assert_allclose(out["eyy"], -NU * ezz, rtol=1e-9)
    np.testing.assert_allclose(out["szz"], E * ezz, rtol=1e-9)
    assert np.max(np.abs(out[["sxx", "syy"]].to_numpy())) <= 1e-10 * E * 0.01


def test_triaxial_confinement_ramp_hold_and_release(card, elastic):
    segs = path(
        {"steps": 2, "strain": {"xx": -0.01, "yy": -0.01, "zz": -0.01}},
        {"steps": 4, "strain": {"zz": -0.02}, "stress": {"xx": -40.0, "yy": -40.0}},
        {"steps": 2, "strain": {"zz": -0.03}},       # xx, yy stay stress controlled at -40
        {"steps": 2, "strain": {"xx": 0.0}},         # xx back to strain control, from its current strain
    )
    out = run_path(card, segs)
    s0 = (3 * LAM + 2 * MU) * -0.01                  # hydrostatic stress after segment 1
    sxx = np.r_[s0 + (-40.0 - s0) * np.arange(1, 5) / 4, [-40.0, -40.0]]
    ezz = np.r_[-0.01 - 0.01 * np.arange(1, 5) / 4, [-0.025, -0.03]]
    # sxx = syy = lam (2 exx + ezz) + 2 mu exx  ->  exx
    exx = (sxx - LAM * ezz) / (2 * (LAM + MU))
    rows = slice(2, 8)
    np.testing.assert_allclose(out["sxx"][rows], sxx, rtol=1e-10)
    np.testing.assert_allclose(out["syy"][rows], sxx, rtol=1e-10)
    np.testing.assert_allclose(out["exx"][rows], exx, rtol=1e-9)
    np.testing.assert_allclose(out["ezz"][rows], ezz, rtol=1e-14)
    # segment 4: exx ramps from exx(step 8) to 0 and yy keeps sigma = -40
    np.testing.assert_allclose(out["exx"][8:], [exx[-1] / 2, 0.0], rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(out["syy"][8:], -40.0, rtol=1e-10)


def test_stress_controlled_shear(card, elastic):
    out = run_path(card, path({"steps": 2, "stress": {"xy": 10.0}}))
    np.testing.assert_allclose(out["sxy"], [5.0, 10.0], rtol=1e-10)
    np.testing.assert_allclose(out["exy"], [5.0 / (2 * MU), 10.0 / (2 * MU)], rtol=1e-9)


def test_mixed_control_newton_on_a_nonlinear_material(card, monkeypatch):
    """Newton with the tangent sub-block meets the stress targets to the stated tolerance."""
    monkeypatch.setattr(driver, "update_contiguous", cubic_elastic)
    out = run_path(card, path({"steps": 3, "strain": {"zz": -0.02}, "stress": {"xx": -5.0, "yy": 0.0}}))
    scale = np.maximum(1.0, np.abs(out[["sxx", "syy", "szz"]].to_numpy()).max(axis=1))
    np.testing.assert_array_less(np.abs(out["sxx"] - (-5.0 * np.arange(1, 4) / 3)), 1e-10 * scale * 1.0001)
    np.testing.assert_array_less(np.abs(out["syy"]), 1e-10 * scale * 1.0001)
    # the nonlinearity matters: the lateral strains differ from the linear-elastic answer
    monkeypatch.setattr(driver, "update_contiguous", linear_elastic)
    lin = run_path(card, path({"steps": 3, "strain": {"zz": -0.02}, "stress": {"xx": -5.0, "yy": 0.0}}))
    assert np.max(np.abs(out["eyy"] - lin["eyy"]) / np.abs(lin["eyy"])) > 0.01


def test_unreachable_stress_target_is_an_error(card, monkeypatch):
    def perfectly_plastic(arrays, de, stress_n, *rest, **kw):
        res = linear_elastic(arrays, de, stress_n, *rest, **kw)
        stress = np.clip(res.stress, -10.0, 10.0)     # a 10 MPa limit on every component
        tangent = res.tangent * (np.abs(res.stress) < 10.0)[:, :, None]
        return res._replace(stress=stress, tangent=tangent)

    monkeypatch.setattr(driver, "update_contiguous", perfectly_plastic)
    with pytest.raises(MaterialPointError, match=r"step 1 \(segment 1, increment 1 of 2\)"):
        run_path(card, path({"steps": 2, "stress": {"xy": 30.0}}))


def test_material_failure_names_the_step(card, monkeypatch):
    def failing(arrays, de, stress_n, ev_pl_n, eps_pl_n, density_n, substeps=0, out=None):
        res = linear_elastic(arrays, de, stress_n, ev_pl_n, eps_pl_n, density_n)
        bad = density_n > 3.0 * math.exp(0.025)      # past the second increment
        return res._replace(status=np.where(bad, Status.NOT_CONVERGED, Status.OK).astype(np.int8))

    monkeypatch.setattr(driver, "update_contiguous", failing)
    segs = path({"steps": 5, "strain": {"zz": -0.1}})
    with pytest.raises(MaterialPointError, match=r"step 3 \(segment 1.*not_converged") as err:
        run_path(card, segs)
    # the increments before the failure come with the error
    monkeypatch.setattr(driver, "update_contiguous", linear_elastic)
    pd.testing.assert_frame_equal(err.value.completed, run_path(card, segs).iloc[:2], check_exact=True)


def test_deterministic(card, monkeypatch, tmp_path):
    monkeypatch.setattr(driver, "update_contiguous", cubic_elastic)
    segs = path({"steps": 7, "strain": {"zz": -0.02, "xy": 0.003}, "stress": {"xx": -3.0, "yy": 0.0}})
    a, b = run_path(card, segs), run_path(card, segs)
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    driver.write_csv(a, tmp_path / "a.csv")
    driver.write_csv(b, tmp_path / "b.csv")
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    back = pd.read_csv(tmp_path / "a.csv")
    pd.testing.assert_frame_equal(back, a, check_exact=True)   # the CSV round-trips exactly


# ---------------------------------------------------------------------------
# path validation
# ---------------------------------------------------------------------------
GOOD = {"steps": 3, "strain": {"zz": -0.1}}
BAD_SEGMENTS = [
    ({"steps": 3, "strain": {"zx": -0.1}}, "strain.zx", "allowed components are xx, yy, zz, xy, yz, xz"),
    ({"steps": 3, "stress": {"rr": 1.0}}, "stress.rr", "allowed components"),
    ({"steps": 3, "strain": {"xx": 0.0, "zz": -0.1}, "stress": {"xx": -4.0}}, "stress.xx", "not both"),
    ({"steps": 0, "strain": {"zz": -0.1}}, "steps", "must lie in [1, inf) (got 0)"),
    ({"steps": -2, "strain": {"zz": -0.1}}, "steps", "must lie in [1, inf) (got -2)"),
    ({"steps": 2.5, "strain": {"zz": -0.1}}, "steps", "must be an integer in [1, inf) (got 2.5)"),
    ({"steps": "10", "strain": {"zz": -0.1}}, "steps", "must be an integer in [1, inf) (got '10', text"),
    ({"steps": True, "strain": {"zz": -0.1}}, "steps", "must be an integer in [1, inf) (got True)"),
    ({"strain": {"zz": -0.1}}, "steps", "is required"),
    ({"steps": 3, "strian": {"zz": -0.1}}, "strian", "allowed keys are steps, strain, stress"),
    ({"steps": 3, "strain": [-0.1]}, "strain", "mapping of components"),
    ({"steps": 3, "strain": {"zz": "1e-3"}}, "strain.zz", "finite number (got '1e-3', text: write numbers unquoted; "
                                                       "YAML 1.1 reads 2e5 as text"),
    ({"steps": 3, "stress": {"zz": float("nan")}}, "stress.zz", "finite number in MPa (got nan)"),
]


@pytest.mark.parametrize("bad, key, allowed", BAD_SEGMENTS)
def test_bad_path_names_file_segment_and_key(tmp_path, bad, key, allowed):
    f = tmp_path / "path.yaml"
    f.write_text(yaml.safe_dump([GOOD, bad]))
    with pytest.raises(PathError) as err:
        load_path(f)
    msg = str(err.value)
    assert msg.startswith(f"{f}: segment 2: key '{key}': ")
    assert allowed in msg
    assert isinstance(err.value, CardError)       # the CLI reports both kinds alike


@pytest.mark.parametrize("data, fragment", [
    ({"steps": 3}, "non-empty list of segments"),
    ([], "non-empty list of segments"),
    ([GOOD, 7], "segment 2: must be a mapping"),
])
def test_bad_path_structure(tmp_path, data, fragment):
    f = tmp_path / "p.yaml"
    f.write_text(yaml.safe_dump(data))
    with pytest.raises(PathError, match=str(f).replace(".", r"\.") + ".*" + fragment):
        load_path(f)


def test_good_path_and_bundled_example():
    from importlib.resources import files

    segs = load_path(files("solver") / "examples" / "closed-die-path.yaml")
    assert [(s.steps, dict(s.strain), dict(s.stress)) for s in segs] == \
        [(200, {"zz": -0.7}, {}), (20, {}, {"zz": -1.0})]
    segs = load_path([{"steps": 1}, {"steps": 4, "stress": {"xy": 2}}])   # a hold is valid
    assert segs[1].stress == {"xy": 2.0} and isinstance(segs[1].stress["xy"], float)


# ---------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------
def write_inputs(tmp_path, card=None, segments=None):
    mat, pth = tmp_path / "mat.yaml", tmp_path / "path.yaml"
    mat.write_text(yaml.safe_dump(card or CARD))
    pth.write_text(yaml.safe_dump(segments or [{"steps": 4, "strain": {"zz": -0.02}},
                                               {"steps": 2, "stress": {"zz": 0.0}}]))
    return mat, pth, tmp_path / "out" / "result.csv"


def test_cli_writes_the_table(tmp_path, elastic):
    mat, pth, out = write_inputs(tmp_path)
    assert main(["material-point", "--material", str(mat), "--path", str(pth), "-o", str(out)]) == 0
    table = pd.read_csv(out)
    assert list(table.columns) == list(COLUMNS) and len(table) == 6
    np.testing.assert_allclose(table["szz"].iloc[-1], 0.0, atol=1e-10 * (LAM + 2 * MU) * 0.02)
    assert sorted(p.name for p in out.parent.iterdir()) == ["result.csv"]


def test_cli_material_failure_writes_nothing(tmp_path, capsys, monkeypatch):
    def failing(arrays, de, *rest, **kw):
        res = linear_elastic(arrays, de, *rest, **kw)
        return res._replace(status=np.full(1, Status.THEORETICAL_DENSITY, np.int8))

    monkeypatch.setattr(driver, "update_contiguous", failing)
    mat, pth, out = write_inputs(tmp_path)
    assert main(["material-point", "--material", str(mat), "--path", str(pth), "-o", str(out)]) == 1
    assert "step 1 (segment 1, increment 1 of 4): material status theoretical_density" in capsys.readouterr().err
    assert not out.parent.exists()


# ---------------------------------------------------------------------------
# with the DPC kernel (solver.material.kernels)
# ---------------------------------------------------------------------------
DPC = {"d": 26.2, "beta": 77.1, "R": 0.88, "alpha": 0.09, "K": 1.0, "E": 20000.0, "nu": 0.29,
       "fill_density": 3.2, "theoretical_density": 7.85}
TABLE = {"pb": [5.0, 100.0, 400.0, 900.0], "ev_pl": [0.0, 0.3, 0.6, 0.85]}
HYDROSTATIC = [{"steps": 100, "strain": {"xx": -0.15, "yy": -0.15, "zz": -0.15}}]


@pytest.mark.parametrize("ev_pl0, hardening", [
    (0.0, TABLE), (0.05, TABLE),
    (0.0, {"W": math.log(7.85 / 3.2), "D": 0.0031}), (0.01, {"W": 0.9, "D": 0.0031}),
], ids=["table", "table-ev0", "exponential", "exponential-ev0"])
def test_dpc_hydrostatic_compaction(ev_pl0, hardening):
    pytest.importorskip("solver.material.kernels")
    card = load_material({**DPC, "ev_pl0": ev_pl0, "hardening": hardening})
    out = run_path(card, load_path(HYDROSTATIC))
    assert list(out.columns) == list(COLUMNS) and len(out) == 100
    assert (out["surface"] == "cap").all()
    np.testing.assert_allclose(out["p"], out["pb"], rtol=1e-8)
    assert np.all(out["q"] <= 1e-10 * out["p"])
    np.testing.assert_allclose(out["sxx"], out["szz"], rtol=1e-13)   # isotropic to round-off
    assert np.all(np.diff(out["ev_pl"]) > 0) and out["ev_pl"].iloc[0] > ev_pl0
    # total volumetric strain = (ev_pl - ev_pl0) + p / K_bulk, constant K_bulk = E / (3 (1 - 2 nu))
    k_bulk = DPC["E"] / (3 * (1 - 2 * DPC["nu"]))
    ev = -(out["exx"] + out["eyy"] + out["ezz"])
    np.testing.assert_allclose(ev, (out["ev_pl"] - ev_pl0) + out["p"] / k_bulk, rtol=1e-10)


def test_dpc_triaxial_path_of_the_issue():
    pytest.importorskip("solver.material.kernels")
    card = load_material(files_example("ring-material.yaml"))
    segs = load_path(HYDROSTATIC + [{"steps": 200, "strain": {"zz": -0.30}, "stress": {"xx": -40, "yy": -40}}])
    out = run_path(card, segs)
    assert list(out.columns) == list(COLUMNS) and len(out) == 300
    assert set(out["surface"]) <= {"elastic", "cap", "shear", "transition", "corner", "apex"}
    # segment 2: the lateral stress ramps linearly from the hydrostatic state to -40 MPa
    s0 = out["sxx"].iloc[99]
    lateral = s0 + (-40.0 - s0) * np.arange(1, 201) / 200
    scale = np.maximum(1.0, np.abs(out[["sxx", "syy", "szz"]].to_numpy()[100:]).max(axis=1))
    assert np.all(np.abs(out["sxx"].to_numpy()[100:] - lateral) <= 1e-10 * scale)
    assert np.all(np.abs(out["syy"].to_numpy()[100:] - lateral) <= 1e-10 * scale)
    np.testing.assert_allclose(out["ezz"].to_numpy()[100:], -0.15 - 0.15 * np.arange(1, 201) / 200, rtol=1e-14)
    # the axial stress exceeds the lateral one in compression; p and q follow from the stresses
    assert np.all(out["szz"].to_numpy()[100:] < out["sxx"].to_numpy()[100:])
    np.testing.assert_allclose(out["q"].to_numpy()[100:], (out["sxx"] - out["szz"]).to_numpy()[100:], rtol=1e-12)
    np.testing.assert_allclose(out["pb"], [card.pb(e) for e in out["ev_pl"]], rtol=0)


def test_dpc_bundled_closed_die_example(tmp_path):
    pytest.importorskip("solver.material.kernels")
    out = tmp_path / "cd.csv"
    assert main(["material-point", "--material", str(files_example("ring-material.yaml")),
                 "--path", str(files_example("closed-die-path.yaml")), "-o", str(out)]) == 0
    table = pd.read_csv(out)
    assert len(table) == 220 and table["ezz"].iloc[199] == -0.7
    assert (table[["exx", "eyy"]] == 0).all().all()                    # lateral strains held at zero
    assert abs(table["szz"].iloc[-1] + 1.0) <= 1e-10 * np.abs(table["sxx"].iloc[-1])   # unloaded to -1 MPa
    assert (table["surface"].iloc[200:] == "elastic").all()             # unloading is elastic
    assert (table["ev_pl"].iloc[200:] == table["ev_pl"].iloc[199]).all()


def files_example(name):
    from importlib.resources import files

    return files("solver") / "examples" / name


SOFT = {"d": 10.0, "beta": 60.0, "R": 0.5, "alpha": 0.03, "K": 1.0, "ev_pl0": 0.0,
        "hardening": {"pb": [200.0, 400.0, 800.0], "ev_pl": [0.0, 0.2, 0.5]},
        "E": 20000.0, "nu": 0.3, "fill_density": 3.2, "theoretical_density": 7.85}


def test_dpc_uniaxial_tension_strength():
    """Mixed control on the shear surface: sigma_t = d / (1 + tan(beta)/3) (K = 1, dpc-model.md)."""
    pytest.importorskip("solver.material.kernels")
    out = run_path(load_material(SOFT), load_path([{"steps": 100, "strain": {"zz": 0.005},
                                                    "stress": {"xx": 0.0, "yy": 0.0}}]))
    sigma_t = 10.0 / (1 + math.tan(math.radians(60.0)) / 3)
    shear = out["surface"] == "shear"
    assert shear.sum() > 50 and (out["surface"][~shear] == "elastic").all()
    np.testing.assert_allclose(out["szz"][shear], sigma_t, rtol=1e-9)
    assert np.max(np.abs(out[["sxx", "syy"]].to_numpy())) <= 1e-10 * sigma_t


def test_dpc_uniaxial_compression_past_the_strength_is_unreachable():
    """Far left of the cap the shear flow Gs is so dilatant that plastic flow lengthens the specimen.

    At the strength point (p = sc/3, t = sc) the axial flow component is
    m_zz = (pa - p) tan^2(beta) / (3 G) - t / (c^2 G) (c = 1 + alpha - alpha/cos(beta)),
    positive here, so no further axial shortening exists at zero lateral stress:
    the driver says so, naming the step, and hands back the rows before it.
    """
    pytest.importorskip("solver.material.kernels")
    tb, c = math.tan(math.radians(60.0)), 1 + 0.03 - 0.03 / math.cos(math.radians(60.0))
    sc = 10.0 / (1 - tb / 3)
    pa = (200.0 - 0.5 * 10.0) / (1 + 0.5 * tb)
    assert (pa - sc / 3) * tb**2 / 3 > sc / c**2        # m_zz > 0
    with pytest.raises(MaterialPointError, match=r"step \d+ .*unreachable") as err:
        run_path(load_material(SOFT), load_path([{"steps": 200, "strain": {"zz": -0.02},
                                                  "stress": {"xx": 0.0, "yy": 0.0}}]))
    rows = err.value.completed
    assert len(rows) > 0 and (rows["surface"] == "elastic").all()
    assert -sc < rows["szz"].iloc[-1] < -sc + (SOFT["E"] * 0.02 / 200)   # within one increment of it
