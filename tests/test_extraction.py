"""capfit.extraction: the measurement plan, extraction at it, and correlation with a measured map."""
import os

import numpy as np
import pytest
import xarray as xr
from test_compare import grid_result, linear, map_dataset

from capfit.compare import compare
from capfit.extraction import (PlanMismatch, correlate, extract, extraction_file, make_plan, plan_from_manifest,
                               plan_key, plan_of_map)
from capfit.measure.densitymap_measure import Settings, measure
from capfit.measure.manifest import read_plan
from capfit.press import Reading, simulate_press
from capfit.synth import Grid, PoreModel, VirtualExperiment, specimens_with_scatter


def small_map():
    r = np.array([1.0, 1.5, 2.0, 2.5])
    z = np.array([1.0, 1.2, 1.4, 1.6])
    truth = linear(r, z)
    by_spec = np.array([truth + 0.1, truth - 0.1 + np.array([0, 0.05, 0, 0]), truth + [np.nan, 0, 0, 0.2]])
    return map_dataset(r, z, by_spec, [False, False, True, False])


def test_extract_then_correlate_is_the_comparison():
    res, mp = grid_result(linear), small_map()
    whole = compare(res, mp)
    out = correlate(extract(res, plan_of_map(mp)), mp)
    for key in ("n", "r", "ssr", "rmse", "bias", "sim", "photo", "by_specimen", "status"):
        assert out[key] == whole[key], key
    assert out["photo"] == [0, 1, 3]


def test_new_measurements_at_the_same_places_keep_the_plan():
    """Another map at the same photos (other densities) has the same plan and key; moving one photo,
    another setting, or excluding another photo each make another plan."""
    mp = small_map()
    other = mp.copy()
    other["density"] = other["density"] + 0.3
    other["density_by_specimen"] = other["density_by_specimen"] - 0.2
    assert plan_key(plan_of_map(mp)) == plan_key(plan_of_map(other))
    moved = mp.assign_coords(r=("photo", mp["r"].values + [0, 1e-6, 0, 0]))
    keys = {plan_key(plan_of_map(mp)), plan_key(plan_of_map(moved)), plan_key(plan_of_map(mp, n_sub=12)),
            plan_key(plan_of_map(mp.assign(excluded=("photo", np.array([False, True, False, False])))))}
    assert len(keys) == 4
    # the correlation of the old extraction with the new map is the comparison with it
    ex = extract(grid_result(linear), plan_of_map(mp))
    assert correlate(ex, other)["ssr"] == pytest.approx(compare(grid_result(linear), other)["ssr"], rel=1e-15)


def test_a_map_at_other_places_is_refused():
    mp = small_map()
    ex = extract(grid_result(linear), plan_of_map(mp))
    moved = mp.assign_coords(z=("photo", mp["z"].values + [0, 0, 0, 0.01]))
    with pytest.raises(PlanMismatch, match=r"photo 3: z is 1\.61 mm in the measured map and 1\.6 mm"):
        correlate(ex, moved)
    fewer = mp.assign(excluded=("photo", np.array([True, False, True, False])))
    with pytest.raises(PlanMismatch, match=r"uses photos \[1, 3\].*extracted at photos \[0, 1, 3\]"):
        correlate(ex, fewer)


def test_a_failed_run_is_extracted_as_failed():
    res = grid_result(linear, status="failed")
    res.attrs["message"] = "Newton did not converge"
    ex = extract(res, plan_of_map(small_map()))
    assert "sim" not in ex and ex.attrs["status"] == "failed"
    out = correlate(ex, small_map())
    assert out["status"] == "failed" and out["reason"] == "FE run failed: Newton did not converge"
    assert out["fe"]["status"] == "failed"


def test_unknown_setting_is_refused():
    with pytest.raises(ValueError, match="unknown comparison setting.*n_subs; allowed: variable, n_sub, at, section"):
        make_plan([0], [1.0], [1.0], [0.5], [0.5], n_subs=3)


def with_press(res):
    return res.assign(time=("increment", [0.25, 0.5, 1.0]),
                      punch_force=(("increment", "punch"), np.array([[10.0, 9.0], [30.0, 28.0], [80.0, 75.0]])),
                      punch_displacement=(("increment", "punch"), np.array([[1.0, 0.5], [2.0, 1.0], [4.0, 2.0]]))
                      ).assign_coords(punch=["lower_0", "upper_0"])


def test_the_press_record_is_read_from_the_extraction():
    res = with_press(grid_result(linear))
    ex = extract(res, plan_of_map(small_map()))
    readings = [Reading("upper_0", 1.5, np.nan, 1.0, 2), Reading("lower_0", 3.0, np.nan, 1.0, 3)]
    assert simulate_press(ex, readings).tolist() == simulate_press(res, readings).tolist() == [51.5, 55.0]


def test_extraction_file_is_made_once_and_reused(tmp_path, monkeypatch):
    res, mp = with_press(grid_result(linear)), small_map()
    res.attrs.update(wall_time_s=1.5, n_increments=12, message="converged")
    result, path = tmp_path / "result.nc", tmp_path / "plan" / "ex.nc"
    path.parent.mkdir()
    res.to_netcdf(result)
    reads = []
    # the test's field is no full FE result (solver.fe.result.read_result would refuse it)
    monkeypatch.setattr("capfit.compare.read_result_file", lambda p: reads.append(p) or xr.load_dataset(p))
    plan = plan_of_map(mp)
    first = extraction_file(result, plan, path)
    stamp = path.stat().st_mtime_ns
    os.remove(result)                        # the extraction no longer needs the FE result
    again = extraction_file(result, plan, path)
    assert path.stat().st_mtime_ns == stamp and len(reads) == 1
    xr.testing.assert_identical(first, again)
    assert correlate(again, mp) == correlate(extract(res, plan), mp)
    # another plan (another setting) is extracted anew over the old file
    res.to_netcdf(result)
    other = plan_of_map(mp, n_sub=4)
    assert extraction_file(result, other, path).attrs["plan_key"] == plan_key(other) != plan_key(plan)
    # a damaged extraction is made again
    path.write_bytes(b"not netcdf")
    assert extraction_file(result, plan, path).attrs["plan_key"] == plan_key(plan)
    assert len(reads) == 3


def test_the_plan_of_a_manifest_is_the_measured_maps(tmp_path):
    """The plan from the manifest and the registration alone (no image read; the photos need not
    exist yet) is exactly the plan of the map measured from the photos."""
    experiment = VirtualExperiment(
        density=lambda r, z: 6.0 + 0.1 * r - 0.05 * z, theoretical_density=7.85,
        grid=Grid((7.0, 9.0), (1.0, 3.0), 0.5, 0.5, (48, 48)),
        specimens=specimens_with_scatter(["A", "B"], 0.0, 1), pores=PoreModel(median_radius=2.0), seed=3,
        symmetry=("z_min",), exclude={"columns": 1, "rows": 1})
    plan_only = experiment.write_plan(tmp_path / "plan")
    manifest = experiment.write(tmp_path / "photos")
    settings = {"variable": "density", "n_sub": 6, "at": "final", "section": None}
    before_photos = plan_from_manifest(plan_only, tmp_path / "plan" / "case.yaml", **settings)
    mp, _ = measure(manifest, read_plan(tmp_path / "photos" / "case.yaml"), Settings(order=1, compare_orders=(1,)))
    assert before_photos == plan_from_manifest(manifest, tmp_path / "photos" / "case.yaml", **settings)
    assert before_photos == plan_of_map(mp, **settings)
    # 4 x 4 photos, one column next to r = 7 and r = 9 and one row at z = 3 excluded (z = 1 is symmetry)
    assert len(before_photos["photo"]) == 2 * 3


def test_a_swapped_registration_gives_the_footprint_along_r_and_z(tmp_path):
    """swap: true (the photos' x along z): the plan's footprint along r is the photo's height, along z
    its width (the plan took width along r whatever the registration), as the measured map's dr, dz
    and photo_footprints of that map give it."""
    import xarray as xr
    import yaml

    from capfit.compare import photo_footprints
    from capfit.extraction import plan_from_manifest

    rows = ["image,specimen,x,y,width,height"] + [f"A_{k}.png,A,{x},0.4,0.5,0.8" for k, x in enumerate([0.25, 0.75])]
    (tmp_path / "manifest.csv").write_text("\n".join(rows) + "\n")
    (tmp_path / "case.yaml").write_text(yaml.safe_dump({"measurement": {
        "theoretical_density": 7.85, "specimens": {"A": {"origin": [8.0, 16.0], "axes": [1, 1], "swap": True}}}}))
    plan = plan_from_manifest(tmp_path / "manifest.csv", tmp_path / "case.yaml")
    assert plan["width"] == [0.8, 0.8] and plan["height"] == [0.5, 0.5]
    assert sorted(plan["z"]) == [16.25, 16.75] and plan["r"] == [8.4, 8.4]
    mp = xr.Dataset({"density": ("photo", [6.5, 6.6])},
                    coords={"r": ("photo", [8.4, 8.4]), "z": ("photo", [16.25, 16.75]),
                            "width": ("photo", [0.5, 0.5]), "height": ("photo", [0.8, 0.8]),
                            "dr": ("photo", [0.8, 0.8]), "dz": ("photo", [0.5, 0.5])})
    fp = photo_footprints(mp)
    assert fp["width"].tolist() == [0.8, 0.8] and fp["height"].tolist() == [0.5, 0.5]
