"""``python -m capfit measure`` end to end on virtual experiments, and its bad-input errors."""
from __future__ import annotations

import shutil

import numpy as np
import pandas as pd
import pytest
import xarray as xr
import yaml
from skimage import io

from capfit.cli import main
from capfit.synth import Grid, Optics, PoreModel, Specimen, VirtualExperiment

RHO_T = 7.85


def _field(r, z):
    """g/cm3; a smooth 2nd-order field over the 3.25 x 3.0 mm region."""
    return 6.3 + 0.08 * z - 0.03 * (r - 1.6) ** 2


@pytest.fixture(scope="module")
def photo_set(tmp_path_factory):
    folder = tmp_path_factory.mktemp("set")
    exp = VirtualExperiment(
        density=_field, theoretical_density=RHO_T,
        grid=Grid(r=(0.0, 3.25), z=(0.0, 3.0), width=0.65, height=0.5, pixels=(240, 180)),
        specimens=(Specimen("A"), Specimen("B", stage_offset=(0.2, 0.1)), Specimen("C", stage_offset=(-0.1, 0.3))),
        pores=PoreModel(median_radius=7.0), optics=Optics(), seed=7, symmetry=("r_min",))
    exp.write(folder)
    return folder


@pytest.fixture
def work(photo_set, tmp_path):
    dst = tmp_path / "set"
    shutil.copytree(photo_set, dst)
    return dst


def _run(work, *extra, case=True):
    out = work / "map.nc"
    src = ["--case", str(work / "case.yaml")] if case else ["--theoretical-density", str(RHO_T)]
    code = main(["measure", str(work / "manifest.csv"), *src, "-o", str(out), "--order", "2", *extra])
    return code, out


def test_map_matches_the_rendered_truth(work):
    code, out = _run(work, "--workers", "2")
    assert code == 0
    assert (work / "map.png").stat().st_size > 0
    ds = xr.open_dataset(out)
    truth = pd.read_csv(work / "truth.csv")
    assert ds.sizes["photo"] == 30 and list(ds["specimen"].values) == ["A", "B", "C"]
    for name in ("r", "z", "x", "y", "row", "col", "width", "height"):
        assert name in ds.coords
    for name in ("density", "density_by_specimen", "relative_density", "density_fit", "excluded",
                 "threshold", "contrast", "saturated_fraction", "pore_count", "fit_coefficient"):
        assert name in ds
    assert ds["density"].attrs["units"] == "g/cm3" and ds["r"].attrs["units"] == "mm"
    # every specimen value against its own rendered solid fraction, matched by section position
    for _, row in truth.iterrows():
        k = int(np.argmin(np.hypot(ds["r"].values - row["r"], ds["z"].values - row["z"])))
        measured = float(ds["density_by_specimen"].sel(specimen=row["specimen"])[k])
        assert abs(measured / RHO_T - row["solid_fraction"]) <= 0.015
    mean_truth = truth.groupby(["r", "z"])["solid_fraction"].mean()
    err = [abs(float(ds["relative_density"][int(np.argmin(np.hypot(ds["r"].values - r, ds["z"].values - z)))]) - v)
           for (r, z), v in mean_truth.items()]
    assert np.mean(err) <= 0.005
    assert ds.attrs["fit_order"] == 2 and 0.0 < ds.attrs["fit_r2"] <= 1.0
    # x, y are the first specimen's (A) photo frame, r = x, z = 3.0 - y
    np.testing.assert_allclose(ds["r"], ds["x"], atol=1e-9)
    np.testing.assert_allclose(ds["z"], 3.0 - ds["y"], atol=1e-9)


def test_same_inputs_same_map_for_any_worker_count(work):
    _, out = _run(work, "--workers", "1")
    one, png = out.read_bytes(), (work / "map.png").read_bytes()
    _, out = _run(work, "--workers", "2")
    assert out.read_bytes() == one  # bit for bit
    assert (work / "map.png").read_bytes() == png


def test_one_threshold_for_the_set(work):
    code, out = _run(work, "--scope", "set", "--threshold", "otsu")
    assert code == 0
    ds = xr.open_dataset(out)
    t = ds["threshold"].values
    assert np.all(t == t[0, 0])
    truth = pd.read_csv(work / "truth.csv")
    err = [abs(float(ds["density_by_specimen"].sel(specimen=row["specimen"])[
        int(np.argmin(np.hypot(ds["r"].values - row["r"], ds["z"].values - row["z"])))]) / RHO_T
        - row["solid_fraction"]) for _, row in truth.iterrows()]
    assert np.mean(err) <= 0.005 and max(err) <= 0.015


def test_edge_exclusion_from_the_case(work):
    case = yaml.safe_load((work / "case.yaml").read_text())
    case["measurement"]["exclude"] = {"columns": 1, "rows": 1}
    (work / "case.yaml").write_text(yaml.safe_dump(case))
    code, out = _run(work)
    assert code == 0
    ds = xr.open_dataset(out)
    ex = ds["excluded"].values.astype(bool)
    col, row = ds["col"].values, ds["row"].values
    # r_min is a symmetry line: only the last column (r_max) and the top and bottom rows go
    np.testing.assert_array_equal(ex, (col == 4) | (row == 0) | (row == 5))
    assert ds.attrs["fit_n_points"] == 16


def test_bulk_density_gives_the_implied_threshold_bias(work):
    case = yaml.safe_load((work / "case.yaml").read_text())
    case["measurement"]["specimens"]["A"]["bulk_density"] = 7.0
    (work / "case.yaml").write_text(yaml.safe_dump(case))
    _, out = _run(work)
    ds = xr.open_dataset(out).sel(specimen="A")
    w = ds["dr"].values * ds["dz"].values  # not axisymmetric: plain areas
    mean = np.sum(w * ds["density_by_specimen"].values) / w.sum()
    slope = np.sum(w * ds["slope"].values) / w.sum()
    assert float(ds["map_mean_density"]) == pytest.approx(mean, rel=1e-12)
    # the map reads low of 7.0, so the threshold is too high by (7.0 - mean) / rho_t / slope
    assert float(ds["implied_threshold_bias"]) == pytest.approx((7.0 - mean) / RHO_T / slope, rel=1e-12)
    assert float(ds["implied_threshold_bias"]) > 0


def test_contrast_warning_names_the_photo(work, capsys):
    img = io.imread(work / "B_007.png").astype(float)
    io.imsave(work / "B_007.png", np.clip(0.5 * img + 0.5 * img.mean(), 0, 255).astype(np.uint8),
              check_contrast=False)
    code, out = _run(work)
    assert code == 0
    err = capsys.readouterr().err
    assert "B_007.png" in err and "contrast" in err
    ds = xr.open_dataset(out)
    assert int(ds["quality_warning"].sum()) >= 1
    # the map keeps the warnings for the calibration record, which repeats them (they were in the
    # measurement's log alone)
    from capfit.calibration_record import map_warnings

    kept = map_warnings(out)
    assert kept and all(w.startswith("measurement: ") for w in kept)
    assert any("B_007.png" in w and "contrast" in w for w in kept)
    assert [w.removeprefix("measurement: ") for w in kept] == [
        line.removeprefix("warning: ") for line in err.splitlines() if line.startswith("warning: ")]


def test_photo_sizes_that_the_images_pixels_contradict_are_warned_of(work, capsys):
    """One camera and magnification give every photo the same square pixels: a mistyped width on one
    row, and width and height swapped on every row, are each one warning naming the lines (an audit's
    manifests were measured without a word)."""
    m = pd.read_csv(work / "manifest.csv")
    m.loc[3, "width"] = 0.75                     # 0.65 mm elsewhere
    m.to_csv(work / "manifest.csv", index=False)
    code, out = _run(work)
    assert code == 0
    err = capsys.readouterr().err
    said = [line for line in err.splitlines() if "departs from the set's 0.65 x 0.5 mm" in line]
    assert len(said) == 1 and "1 photo(s) (line 5)" in said[0], err
    assert "not square" not in err
    m.loc[3, "width"] = 0.65
    m["width"], m["height"] = m["height"].copy(), m["width"].copy()
    m.to_csv(work / "manifest.csv", index=False)
    code, out = _run(work)
    err = capsys.readouterr().err
    said = [line for line in err.splitlines() if "are not square" in line]
    assert len(said) == 1 and f"{len(m)} photo(s) (line 2, 3, 4, 5, 6, ...)" in said[0], err


def test_mask_column(work):
    img = io.imread(work / "A_000.png")
    mask = np.zeros(img.shape, np.uint8)
    mask[:, : img.shape[1] // 2] = 255
    io.imsave(work / "mask_A_000.png", mask, check_contrast=False)
    m = pd.read_csv(work / "manifest.csv")
    m["mask"] = ["mask_A_000.png"] + [""] * (len(m) - 1)
    m.to_csv(work / "manifest.csv", index=False)
    _, out = _run(work)
    vf = xr.open_dataset(out)["valid_fraction"].sel(specimen="A").values
    assert sorted(vf)[:2] == [0.5, 1.0]


def test_theoretical_density_instead_of_a_case(work):
    m = pd.read_csv(work / "manifest.csv")
    m[m["specimen"] == "A"].to_csv(work / "manifest.csv", index=False)
    code, out = _run(work, case=False)
    assert code == 0
    ds = xr.open_dataset(out)
    np.testing.assert_allclose(ds["r"], ds["x"])  # photo frame is the section frame
    np.testing.assert_allclose(ds["z"], ds["y"])


# ---- bad inputs: a clear error naming file or row, and nothing written -----------------------------

def _edit_manifest(work, fn):
    m = pd.read_csv(work / "manifest.csv", dtype=str, keep_default_na=False)
    fn(m)
    m.to_csv(work / "manifest.csv", index=False)


def _bad(work, capsys, pattern, *extra):
    code, out = _run(work, *extra)
    err = capsys.readouterr().err
    assert code == 2
    assert pattern in err, err
    assert not out.exists() and not (work / "map.png").exists()
    assert not list(work.glob(".*"))              # no temporary file of an atomic write left
    return err


def test_missing_image(work, capsys):
    (work / "B_003.png").unlink()
    err = _bad(work, capsys, "B_003.png")
    assert "line 35" in err and "not found" in err  # B starts on line 32


def test_corrupt_image(work, capsys):
    (work / "C_010.png").write_bytes(b"\x89PNG\r\n\x1a\ntruncated")
    _bad(work, capsys, "C_010.png: cannot read image")


def test_image_of_the_wrong_size(work, capsys):
    img = io.imread(work / "A_004.png")
    io.imsave(work / "A_004.png", img[:-10], check_contrast=False)
    _bad(work, capsys, "A_004.png: 240x170 px, 8-bit, grayscale, but the set's photos are 240x180 px")


def test_image_of_the_wrong_bit_depth(work, capsys):
    img = io.imread(work / "A_005.png")
    io.imsave(work / "A_005.png", img.astype(np.uint16) * 257, check_contrast=False)
    _bad(work, capsys, "A_005.png: 240x180 px, 16-bit")


def test_missing_position(work, capsys):
    _edit_manifest(work, lambda m: m.__setitem__("x", ["" if i == 6 else v for i, v in enumerate(m["x"])]))
    _bad(work, capsys, "manifest.csv: line 8: missing x")


def test_duplicate_position(work, capsys):
    def dup(m):
        m.loc[3, ["x", "y"]] = m.loc[2, ["x", "y"]].values
    _edit_manifest(work, dup)
    _bad(work, capsys, "lines 4 and 5: specimen 'A' has two photos at the same position")


def test_unknown_specimen(work, capsys):
    _edit_manifest(work, lambda m: m.__setitem__("specimen", ["D" if i == 40 else v for i, v in enumerate(m["specimen"])]))
    _bad(work, capsys, "line 42: specimen 'D' has no registration")


def test_photo_outside_the_section(work, capsys):
    _edit_manifest(work, lambda m: m.__setitem__("x", ["5.0" if i == 2 else v for i, v in enumerate(m["x"])]))
    _bad(work, capsys, "line 4: photo centre r=5.0000 mm lies outside the section")


def test_too_few_positions_for_the_order(work, capsys):
    # 5 columns, minus one at r_max -> 4 distinct r: order 4 needs 5
    case = yaml.safe_load((work / "case.yaml").read_text())
    case["measurement"]["exclude"] = {"columns": 1, "rows": 0}
    (work / "case.yaml").write_text(yaml.safe_dump(case))
    code = main(["measure", str(work / "manifest.csv"), "--case", str(work / "case.yaml"), "-o",
                 str(work / "map.nc"), "--order", "4"])
    err = capsys.readouterr().err
    assert code == 2 and "order 4" in err and "4 along r" in err and "support order 3 at most" in err
    assert not (work / "map.nc").exists()


def test_bad_case_key(work, capsys):
    case = yaml.safe_load((work / "case.yaml").read_text())
    case["measurement"]["specimens"]["B"]["axes"] = [1, 2]
    (work / "case.yaml").write_text(yaml.safe_dump(case))
    _bad(work, capsys, "case.yaml: key 'measurement.specimens.B.axes': must be two entries, each 1 or -1 (got [1, 2])")


def test_row_col_given_or_derived(work, capsys):
    from capfit.measure.manifest import read_manifest, read_plan
    plan = read_plan(work / "case.yaml")
    derived = read_manifest(work / "manifest.csv", plan)
    a = derived[derived["specimen"] == "A"]
    np.testing.assert_array_equal(a["col"], np.tile(np.arange(5), 6))  # x grows along a row
    np.testing.assert_array_equal(a["row"], np.repeat(np.arange(6), 5))
    _edit_manifest(work, lambda m: m.__setitem__("row", ["1"] * len(m)))
    _bad(work, capsys, "row and col must be both given on every line, or both left out")


def test_the_configs_edge_exclusion_applies_where_the_plan_gives_none(tmp_path):
    """The workflow passes its measurement.exclude: used by a plan file without one, accepted when
    the same, refused when different (it was ignored without a word)."""
    import dataclasses

    import yaml

    from capfit.measure.manifest import ManifestError, read_plan, with_exclusion

    m = {"theoretical_density": 7.85, "edges": {"r": [7.35, 11.2], "z": [15.5, 23.25]},
         "specimens": {"A": {"origin": [7.35, 23.25], "axes": [1, -1]}}}
    bare, own = tmp_path / "bare.yaml", tmp_path / "own.yaml"
    bare.write_text(yaml.safe_dump({"measurement": m}))
    own.write_text(yaml.safe_dump({"measurement": {**m, "exclude": {"columns": 0, "rows": 1}}}))
    applied = with_exclusion(read_plan(bare), {"columns": 1, "rows": 2}, "config calibration.measurement.exclude")
    assert (applied.exclude_columns, applied.exclude_rows) == (1, 2)
    same = with_exclusion(read_plan(own), {"columns": 0, "rows": 1}, "--exclude")
    assert (same.exclude_columns, same.exclude_rows) == (0, 1)
    with pytest.raises(ManifestError) as exc:
        with_exclusion(read_plan(own), {"columns": 1, "rows": 2}, "config calibration.measurement.exclude")
    msg = str(exc.value)
    assert str(own) in msg and "{columns: 0, rows: 1}" in msg and "config calibration.measurement.exclude" in msg
    # no edges declared: nothing to exclude next to, whatever the config says
    no_edges = dataclasses.replace(read_plan(bare), edges=None)
    assert with_exclusion(no_edges, {"columns": 1, "rows": 2}, "x").exclude_columns == 0


def test_a_subcommand_imports_only_its_own_module():
    """`python -m capfit press ...` builds its parser without the other subcommands' modules (measure's
    imports scikit-image); a command line without a known subcommand lists them all."""
    import subprocess
    import sys

    code = ("import sys; from capfit.cli import SUBCOMMANDS, build_parser; p = build_parser({argv}); "
            "print(sorted(m for m in SUBCOMMANDS.values() if m in sys.modules), 'skimage' in sys.modules)")
    one = subprocess.run([sys.executable, "-c", code.format(argv="['press', 'synth', '--help']")],
                         capture_output=True, text=True, check=True).stdout.split()
    assert one == ["['capfit.press_cli']", "False"]
    every = subprocess.run([sys.executable, "-c", code.format(argv="['--help']")], capture_output=True, text=True,
                           check=True).stdout
    from capfit.cli import SUBCOMMANDS

    assert all(m in every for m in SUBCOMMANDS.values())
