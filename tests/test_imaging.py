"""Image analysis: accuracy on synthetic micrographs of two independent pore models, and exact unit cases."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage
from skimage import io

from capfit.measure import imaging
from capfit.measure.imaging import Image, ImageError, Segmentation
from capfit.synth import Optics, PoreModel, render_photo, render_pores

SHAPE = (300, 400)  # rows, columns


def _as_image(raw: np.ndarray, depth: int = 8) -> Image:
    return Image(raw.astype(np.float32) / (2**depth - 1), depth, "<memory>")


# ---- accuracy against the rendered truth ---------------------------------------------------------

#: Generator settings of the accuracy test (issue 4, section 5): +-35 % illumination gradient,
#: +-8 % photo-to-photo gain, +-5 % contrast change, blur sigma 1.2 px, noise SD 0.02 of full
#: scale, 8-bit; pores of median radius 7 px (log-normal sigma 0.35, aspect up to 1.8),
#: about 50-200 pores per photo at porosity 0.05-0.30.
GENERATOR_OPTICS = Optics(solid_level=0.62, pore_level=0.12, blur=1.2, illumination=0.35, gain=0.08,
                          contrast_jitter=0.05, noise=0.02, bit_depth=8)
GENERATOR_PORES = PoreModel(median_radius=7.0, sigma_log=0.35, max_aspect=1.8, roughness=0.15)


def _errors(pairs, seg=Segmentation()):
    err = []
    for raw, truth in pairs:
        err.append(imaging.analyse(_as_image(raw), seg)["solid_fraction"] - truth)
    return np.abs(np.array(err))


def test_accuracy_on_generator_photos():
    pairs = []
    for k in range(24):
        rng = np.random.default_rng([11, k])
        pores = render_pores(SHAPE, 0.05 + 0.25 * k / 23, GENERATOR_PORES, rng)
        pairs.append((render_photo(pores, GENERATOR_OPTICS, rng), 1.0 - pores.mean()))
    for seg in (Segmentation("isodata"), Segmentation("otsu")):
        err = _errors(pairs, seg)
        assert err.mean() <= 0.005, (seg.method, err.mean())
        assert err.max() <= 0.015, (seg.method, err.max())


def _gaussian_field_photo(porosity: float, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """A second, independent pore model and optics: a thresholded Gaussian random field
    (correlation length 6 px, pores of a size like the generator's: 50-80 per photo) lit by
    a +-35 % linear gradient times a 10 % vignetting, gain +-8 %, 3x3 box blur, noise SD
    0.025 of full scale, 16-bit.  (At correlation length 3 px, features the size of the
    blur, midpoint thresholding reads about 0.005 too porous.)"""
    h, w = SHAPE
    field = ndimage.gaussian_filter(rng.standard_normal(SHAPE), 6.0, mode="wrap")
    pores = field < np.quantile(field, porosity)
    scene = ndimage.uniform_filter(np.where(pores, 0.15, 0.7), 3)  # box blur, not the generator's Gaussian
    yy, xx = np.mgrid[-1:1:h * 1j, -1:1:w * 1j]
    light = (1.0 + 0.35 * xx) * (1.0 - 0.1 * (xx**2 + yy**2))
    gain = 1.0 + rng.uniform(-0.08, 0.08)
    img = scene * light * gain + rng.normal(0.0, 0.025, SHAPE)
    return np.clip(np.rint(img * 65535), 0, 65535).astype(np.uint16), 1.0 - pores.mean()


def test_accuracy_on_gaussian_random_field_photos():
    pairs = [_gaussian_field_photo(0.05 + 0.25 * k / 15, np.random.default_rng([12, k])) for k in range(16)]
    err = []
    for raw, truth in pairs:
        err.append(imaging.analyse(_as_image(raw, 16), Segmentation())["solid_fraction"] - truth)
    err = np.abs(np.array(err))
    assert err.mean() <= 0.005, err.mean()
    assert err.max() <= 0.015, err.max()


# ---- exact cases --------------------------------------------------------------------------------

def _blocks():
    """(H, W) uint8 photo: solid 200, a 10x10 pore (50) and three one-pixel specks (50)."""
    raw = np.full((40, 60), 200, np.uint8)
    raw[5:15, 5:15] = 50
    for y, x in ((30, 30), (30, 40), (35, 50)):
        raw[y, x] = 50
    return raw


def test_solid_fraction_count_and_specks_exact():
    raw = _blocks()
    seg = Segmentation("fixed", value=0.5, background_order=0)
    res = imaging.analyse(_as_image(raw), seg)
    assert res["solid_fraction"] == 1.0 - 103 / 2400
    assert res["pore_count"] == 4
    res = imaging.analyse(_as_image(raw), Segmentation("fixed", value=0.5, background_order=0, min_pore_area=2))
    assert res["solid_fraction"] == 1.0 - 100 / 2400
    assert res["pore_count"] == 1
    # contrast comes from the flattened histogram (bins of HIST_MAX / HIST_BINS): (200 - 50) / 200
    assert res["contrast"] == pytest.approx((200 - 50) / 200, abs=imaging.HIST_MAX / imaging.HIST_BINS)
    assert res["saturated_fraction"] == 0.0


def test_mask_pixels_count_as_neither():
    raw = _blocks()
    mask = np.zeros(raw.shape, bool)
    mask[:, :20] = True  # hides the 10x10 pore
    res = imaging.analyse(_as_image(raw), Segmentation("fixed", value=0.5, background_order=0), mask)
    assert res["solid_fraction"] == 1.0 - 3 / (40 * 40)
    assert res["valid_fraction"] == 40 * 40 / 2400


def test_saturated_fraction():
    raw = _blocks()
    raw[0, :12] = 255
    res = imaging.analyse(_as_image(raw), Segmentation("fixed", value=0.5, background_order=0))
    assert res["saturated_fraction"] == 12 / 2400


def test_illumination_recovers_a_linear_gradient():
    h, w = 120, 160
    x = np.linspace(-1.0, 1.0, w)[None, :]
    y = np.linspace(-1.0, 1.0, h)[:, None]
    light = 0.6 * (1.0 + 0.35 * x - 0.2 * y) * np.ones((h, w))
    scene = light.copy()
    scene[40:60, 50:90] *= 0.2  # a pore must not pull the background down
    bg = imaging.illumination(scene.astype(np.float32), order=2)
    np.testing.assert_allclose(bg, light, rtol=1e-5)
    flat = imaging.flatten(scene.astype(np.float32), bg)
    solid = flat[scene > 0.3 * light]
    np.testing.assert_allclose(solid, solid.mean(), rtol=1e-5)


def test_rgb_channel_threshold_as_simplepci():
    raw = np.zeros((20, 20, 3), np.uint8)
    raw[...] = (220, 200, 120)   # yellowish solid
    raw[:5] = (150, 140, 90)     # red below 180: pore under (180, 255, 255)
    seg = Segmentation("rgb", rgb=(180, 255, 255), background_order=0)
    assert imaging.analyse(_as_image(raw), seg)["solid_fraction"] == 0.75
    with pytest.raises(ImageError, match="needs an RGB image"):
        imaging.analyse(_as_image(raw[..., 0]), seg)


# ---- file formats and bad files -------------------------------------------------------------------

@pytest.mark.parametrize("name, dtype, rgb", [("a.png", np.uint8, False), ("b.png", np.uint16, False),
                                              ("c.tif", np.uint16, True), ("d.tif", np.uint8, False),
                                              ("e.jpg", np.uint8, True)])
def test_read_formats(tmp_path, name, dtype, rgb):
    full = np.iinfo(dtype).max
    raw = np.full((30, 40), full // 2, dtype)
    raw[:10] = full // 8
    if rgb:
        raw = np.stack([raw] * 3, axis=2)
    io.imsave(tmp_path / name, raw, check_contrast=False)
    img = imaging.read_image(tmp_path / name)
    assert img.bit_depth == (16 if dtype == np.uint16 else 8)
    assert img.channels == (3 if rgb else 1)
    res = imaging.analyse(img, Segmentation(background_order=0))
    assert res["solid_fraction"] == pytest.approx(2 / 3, abs=0.02 if name.endswith("jpg") else 0)


def test_corrupt_and_missing_image(tmp_path):
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\nnot really")
    with pytest.raises(ImageError, match="broken.png: cannot read image"):
        imaging.read_image(bad)
    with pytest.raises(ImageError, match="nothere.png: image not found"):
        imaging.read_image(tmp_path / "nothere.png")


def test_segmentation_settings_are_checked():
    with pytest.raises(ValueError, match="allowed isodata"):
        Segmentation("triangle")
    with pytest.raises(ValueError, match="fixed threshold"):
        Segmentation("fixed", value=None)


# ---- what a lab's exports look like ----------------------------------------------------------------
def _lab_photo(porosity=0.2, seed=5):
    """(8-bit gray photo with dark pores, true solid fraction)."""
    rng = np.random.default_rng(seed)
    pores = render_pores(SHAPE, porosity, GENERATOR_PORES, rng)
    return render_photo(pores, GENERATOR_OPTICS, rng), 1.0 - pores.mean()


def test_bright_pores_are_refused_with_the_setting_that_reads_them(tmp_path):
    """An inverted photo (bright pores) read as dark pores would report its pore fraction as its
    density; it is refused with the hint, and read right with pores: bright."""
    raw, truth = _lab_photo()
    path = tmp_path / "inverted.png"
    io.imsave(path, 255 - raw, check_contrast=False)
    img = imaging.read_image(path)
    with pytest.raises(ImageError, match=r"inverted.png: solid fraction 0\.[0-4].*pores: bright.*--pores bright"):
        imaging.analyse(img, Segmentation())
    got = imaging.analyse(img, Segmentation(pores="bright"))["solid_fraction"]
    assert abs(got - truth) <= 0.01, (got, truth)
    with pytest.raises(ValueError, match="pores 'grey': allowed dark, bright"):
        Segmentation(pores="grey")


def test_transparent_pixels_are_not_powder(tmp_path):
    """A cropped RGBA export whose empty strip is transparent black: the strip is left out, as a
    mask would, instead of counting as pores; an opaque alpha channel changes nothing."""
    raw, _ = _lab_photo()
    rgb = np.repeat(raw[..., None], 3, axis=2)
    alpha = np.full(SHAPE, 255, np.uint8)
    opaque = tmp_path / "opaque.png"
    io.imsave(opaque, np.dstack([rgb, alpha]), check_contrast=False)
    plain = imaging.analyse(_as_image(raw), Segmentation())
    assert imaging.read_image(opaque).transparent is None
    assert imaging.analyse(imaging.read_image(opaque), Segmentation())["solid_fraction"] == plain["solid_fraction"]
    cropped = rgb.copy()
    cropped[:, -40:] = 0
    alpha[:, -40:] = 0
    path = tmp_path / "cropped.png"
    io.imsave(path, np.dstack([cropped, alpha]), check_contrast=False)
    img = imaging.read_image(path)
    assert img.transparent.sum() == 40 * SHAPE[0]
    out = imaging.analyse(img, Segmentation())
    visible = imaging.analyse(_as_image(raw[:, :-40]), Segmentation(), threshold=out["threshold"])
    assert out["valid_fraction"] == pytest.approx(1 - 40 / SHAPE[1])
    assert abs(out["solid_fraction"] - visible["solid_fraction"]) <= 0.01
    # gray + alpha reads the same way
    la = tmp_path / "la.png"
    io.imsave(la, np.dstack([cropped[..., 0], alpha]), check_contrast=False)
    assert imaging.read_image(la).transparent.sum() == 40 * SHAPE[0]


def test_a_one_bit_export_reads_as_its_two_levels(tmp_path):
    """A binary (1-bit) image, as ImageJ or GIMP export a thresholded photo: True is bright (solid)."""
    raw, _ = _lab_photo()
    solid = raw > 0.5 * raw.max()
    path = tmp_path / "binary.png"
    from PIL import Image as PILImage

    PILImage.fromarray(solid).convert("1").save(path)      # a 1-bit PNG
    assert io.imread(path).dtype == np.bool_
    img = imaging.read_image(path)
    assert img.bit_depth == 1 and img.pixels.max() == 1.0
    got = imaging.analyse(img, Segmentation(background_order=0))["solid_fraction"]
    assert got == pytest.approx(solid.mean(), abs=1e-12)
