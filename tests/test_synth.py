"""The virtual-experiment generator: reproducibility, porosity, optics, written files, CLI."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import xarray as xr

from capfit.measure import imaging
from capfit.cli import main
from capfit.measure.manifest import read_manifest, read_plan
from capfit.synth import (Grid, Optics, PoreModel, Specimen, VirtualExperiment, field_from_netcdf, render_photo,
                          render_pores, specimens_with_scatter)
from capfit.synth_cli import field_from_expression


def _exp(**kw):
    base = dict(density=lambda r, z: 6.2 + 0.1 * z + 0.0 * r, theoretical_density=7.85,
                grid=Grid(r=(0.0, 1.3), z=(0.0, 1.0), pixels=(160, 120)), pores=PoreModel(median_radius=4.0),
                specimens=(Specimen("A"), Specimen("B", stage_offset=(0.3, -0.2))), seed=3)
    base.update(kw)
    return VirtualExperiment(**base)


def test_same_seed_same_photos_any_order():
    exp = _exp()
    photos = exp.photos()
    forward = [exp.render(k, p) for k, p in enumerate(photos)]
    backward = [exp.render(k, photos[k]) for k in reversed(range(len(photos)))][::-1]
    for (a, fa), (b, fb) in zip(forward, backward):
        np.testing.assert_array_equal(a, b)
        assert fa == fb
    other = _exp(seed=4).render(0, photos[0])[0]
    assert not np.array_equal(other, forward[0][0])


def test_rendered_porosity_close_to_target():
    # ~100 pores per photo: the rendered fraction stops within about one pore of the target
    shape = (300, 400)
    for k, target in enumerate((0.05, 0.12, 0.2, 0.3)):
        pores = render_pores(shape, target, PoreModel(median_radius=7.0), np.random.default_rng(k))
        assert abs(pores.mean() - target) <= 0.01


def test_porosity_range_checked():
    with pytest.raises(ValueError, match="allowed 0 <= porosity < 0.9"):
        render_pores((10, 10), 0.95, PoreModel(), np.random.default_rng(0))


def test_illumination_gradient_reaches_the_stated_range():
    solid = np.zeros((90, 120), bool)
    optics = Optics(solid_level=0.6, blur=0.0, illumination=0.35, gain=0.0, contrast_jitter=0.0, noise=0.0,
                    bit_depth=16)
    img = render_photo(solid, optics, np.random.default_rng(1)).astype(float) / 65535
    # linear in x and y, extreme at opposite corners: 0.6 (1 -+ 0.35)
    assert img.max() == pytest.approx(0.6 * 1.35, abs=1 / 65535)
    assert img.min() == pytest.approx(0.6 * 0.65, abs=1 / 65535)


def test_gain_stays_within_its_range():
    solid = np.zeros((20, 20), bool)
    optics = Optics(solid_level=0.5, blur=0.0, illumination=0.0, gain=0.08, contrast_jitter=0.0, noise=0.0,
                    bit_depth=16)
    means = np.array([render_photo(solid, optics, np.random.default_rng(k)).mean() / 65535 for k in range(200)])
    assert means.min() >= 0.5 * 0.92 - 1e-4 and means.max() <= 0.5 * 1.08 + 1e-4
    assert means.max() - means.min() > 0.5 * 0.12  # it does vary across photos


def test_written_set_registers_back_onto_the_section(tmp_path):
    exp = _exp(optics=Optics(bit_depth=16, tint=(1.0, 0.9, 0.6)), image_format="tif")
    manifest = exp.write(tmp_path)
    assert not list(tmp_path.glob(".*"))          # no temporary file of an atomic write left
    truth = pd.read_csv(tmp_path / "truth.csv")
    table = read_manifest(manifest, read_plan(tmp_path / "case.yaml"))
    np.testing.assert_allclose(table["r"], truth["r"], atol=1e-9)
    np.testing.assert_allclose(table["z"], truth["z"], atol=1e-9)
    img = imaging.read_image(tmp_path / truth["image"][0])
    assert img.bit_depth == 16 and img.channels == 3 and img.shape == (120, 160)
    # the target follows the field at the photo centre
    np.testing.assert_allclose(truth["target_relative_density"], (6.2 + 0.1 * truth["z"]) / 7.85)
    assert (truth["solid_fraction"] - truth["target_relative_density"]).abs().max() < 0.03


def test_the_plan_carries_the_edge_exclusion(tmp_path):
    _exp(exclude={"columns": 1, "rows": 2}).write(tmp_path)
    plan = read_plan(tmp_path / "case.yaml")
    assert (plan.exclude_columns, plan.exclude_rows) == (1, 2)
    _exp().write(tmp_path / "none")
    assert read_plan(tmp_path / "none" / "case.yaml").exclude_rows == 0


def test_specimen_scatter_is_seeded_and_staged():
    first, again = (specimens_with_scatter(["A", "B", "C"], 0.01, seed=5) for _ in range(2))
    assert first == again
    assert [s.stage_offset for s in first] == [(0.0, 0.0), (0.1, 0.05), (0.2, 0.1)]
    assert len({s.relative_offset for s in first}) == 3
    assert all(s.relative_offset == 0.0 for s in specimens_with_scatter(["A", "B"], 0.0, seed=5))


def test_field_expression():
    f = field_from_expression("6.4 + 0.05*(z - 11) - 0.01*exp(-r)")
    r, z = np.array([1.0, 2.0]), np.array([11.0, 12.0])
    np.testing.assert_allclose(f(r, z), 6.4 + 0.05 * (z - 11) - 0.01 * np.exp(-r))
    np.testing.assert_allclose(field_from_expression("6.5")(r, z), [6.5, 6.5])
    with pytest.raises(ValueError, match="unknown name 'open'"):
        field_from_expression("open('x')")


def test_field_from_netcdf_interpolates_a_plane_exactly(tmp_path):
    rr, zz = np.meshgrid(np.linspace(0, 4, 9), np.linspace(0, 3, 7))
    xr.Dataset({"density": (("a", "b"), 6.0 + 0.1 * rr - 0.2 * zz)},
               coords={"r": (("a", "b"), rr), "z": (("a", "b"), zz)}).to_netcdf(tmp_path / "fe.nc")
    f = field_from_netcdf(str(tmp_path / "fe.nc"), "density")
    rq, zq = np.array([0.3, 2.7, 5.0]), np.array([0.1, 2.2, 1.0])
    np.testing.assert_allclose(f(rq, zq)[:2], 6.0 + 0.1 * rq[:2] - 0.2 * zq[:2], atol=1e-12)
    assert f(rq, zq)[2] == pytest.approx(6.0 + 0.1 * 4.0 - 0.2 * 1.0)  # nearest outside the hull


def test_synth_cli_then_measure(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["synth", str(out), "--field", "6.3 + 0.05*z", "--theoretical-density", "7.85",
                 "--r", "0", "1.95", "--z", "0", "1.5", "--pixels", "200", "150", "--pore-radius", "7",
                 "--specimens", "A", "B", "--seed", "1"]) == 0
    assert len(pd.read_csv(out / "manifest.csv")) == 18
    assert main(["measure", str(out / "manifest.csv"), "--case", str(out / "case.yaml"), "-o",
                 str(out / "map.nc"), "--order", "2", "--workers", "1"]) == 0
    ds = xr.open_dataset(out / "map.nc")
    truth = pd.read_csv(out / "truth.csv").groupby(["r", "z"])["solid_fraction"].mean()
    assert ds.sizes["photo"] == 9
    got = {(round(float(r), 6), round(float(z), 6)): float(v)
           for r, z, v in zip(ds["r"], ds["z"], ds["relative_density"])}
    err = [abs(got[(round(r, 6), round(z, 6))] - v) for (r, z), v in truth.items()]
    assert max(err) <= 0.015 and np.mean(err) <= 0.005


def test_a_photo_shows_the_field_averaged_over_its_footprint():
    """Each photo's target density is the field's average over the photo (the calibration's extraction
    averages the FE field the same way), not its value at the centre: exact for a field linear in r
    and z, and for a field quadratic in r the average adds curvature x width^2 / 12 (the midpoint rule
    of FOOTPRINT_SAMPLES points: (1 - 1 / n^2) of it)."""
    from capfit.synth import FOOTPRINT_SAMPLES

    grid = Grid(r=(0.0, 1.3), z=(0.0, 1.0), width=0.65, height=0.5, pixels=(160, 120))
    r, z = grid.centres()
    linear = _exp(grid=grid, density=lambda r, z: 6.0 + 0.3 * r - 0.2 * z)
    assert np.allclose(linear.footprint_average(r, z), 6.0 + 0.3 * r - 0.2 * z, rtol=0, atol=1e-12)
    bent = _exp(grid=grid, density=lambda r, z: 6.0 + 0.4 * r ** 2)
    n = FOOTPRINT_SAMPLES
    expected = 6.0 + 0.4 * (r ** 2 + grid.width ** 2 / 12 * (1 - 1 / n ** 2))
    assert np.allclose(bent.footprint_average(r, z), expected, rtol=0, atol=1e-12)
    targets = [p["target_relative_density"] * 7.85 for p in bent.photos() if p["specimen"] == "A"]
    assert np.allclose(targets, expected, rtol=0, atol=1e-12)
    # an area-average operator given (the FE result's own): used as it is, with each photo's size
    seen = []
    op = _exp(grid=grid, photo_average=lambda r, z, w, h: seen.append((w, h)) or np.full(r.shape, 6.3))
    assert np.all(op.footprint_average(r, z) == 6.3)
    assert np.all(seen[0][0] == 0.65) and np.all(seen[0][1] == 0.5)
