"""Virtual experiments: synthetic micrographs of a known density field, with their manifest.

A density field rho(r, z) (g/cm3; an FE result or an analytic field) is sampled
at the centre of each photo of a measurement grid; the photo's target porosity
is 1 - rho / rho_theoretical.  Pores are irregular star-shaped polygons with
log-normal sizes and random elongation and orientation, added (overlapping)
until the rendered pore fraction reaches the target.  The rendered mask's solid
fraction is the truth the analysis is judged against (a photo of ~100 pores
cannot hit the target to better than about 0.01, so the target is not the truth).

The optics turn the mask into a photo: reflectances of solid and pore, Gaussian
blur (px), a linear illumination gradient of +-`illumination` across the photo
in a random direction, a photo-to-photo gain in +-`gain` and contrast change in
+-`contrast_jitter`, Gaussian sensor noise, quantisation to 8 or 16 bits, and an
optional colour tint (RGB).  Each photo has its own generator, seeded from
(seed, photo number), so outputs do not depend on order or worker count.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import yaml

from solver.atomic_io import atomic_output, write_text_atomic


@dataclass(frozen=True)
class PoreModel:
    """median_radius: px (equivalent-circle radius); sigma_log: log-normal spread;
    max_aspect: largest axis ratio; roughness: relative amplitude of boundary wiggles."""

    median_radius: float = 12.0
    sigma_log: float = 0.35
    max_aspect: float = 1.8
    roughness: float = 0.15
    vertices: int = 24


@dataclass(frozen=True)
class Optics:
    """Reflectances and brightness as fractions of full scale; blur in px (Gaussian sigma)."""

    solid_level: float = 0.62
    pore_level: float = 0.12
    blur: float = 1.2
    illumination: float = 0.35
    gain: float = 0.08
    contrast_jitter: float = 0.05
    noise: float = 0.02
    bit_depth: int = 8
    tint: tuple[float, float, float] | None = None  # RGB channel factors; None: grayscale


@dataclass(frozen=True)
class Grid:
    """The measured region of the section (mm) tiled by photos from its (r_min, z_max) corner.

    Photos are width (along r, image columns) x height (along z, image rows) mm,
    pixels = (columns, rows) per photo.
    """

    r: tuple[float, float]
    z: tuple[float, float]
    width: float = 0.65
    height: float = 0.50
    pixels: tuple[int, int] = (400, 300)

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """(n,) r and (n,) z of the photo centres, rows from the top, columns from r_min."""
        n_col = int(np.floor((self.r[1] - self.r[0]) / self.width + 1e-9))
        n_row = int(np.floor((self.z[1] - self.z[0]) / self.height + 1e-9))
        if n_col < 1 or n_row < 1:
            raise ValueError(f"grid r={self.r} z={self.z} holds no {self.width}x{self.height} mm photo")
        rc = self.r[0] + self.width * (np.arange(n_col) + 0.5)
        zc = self.z[1] - self.height * (np.arange(n_row) + 0.5)
        zz, rr = np.meshgrid(zc, rc, indexing="ij")
        return rr.ravel(), zz.ravel()


def _pore_polygon(rng: np.random.Generator, model: PoreModel) -> tuple[np.ndarray, np.ndarray]:
    """Vertex offsets (dy, dx) in px of one pore centred on the origin."""
    radius = model.median_radius * np.exp(model.sigma_log * rng.standard_normal())
    aspect = rng.uniform(1.0, model.max_aspect)
    a, b = radius * np.sqrt(aspect), radius / np.sqrt(aspect)
    phi = np.linspace(0.0, 2.0 * np.pi, model.vertices, endpoint=False)
    # three low harmonics of random phase make the outline irregular but star-shaped
    wiggle = sum(rng.uniform(-1, 1) * np.cos(k * phi + rng.uniform(0, 2 * np.pi)) for k in (2, 3, 5))
    rho = a * b / np.hypot(b * np.cos(phi), a * np.sin(phi)) * (1.0 + model.roughness * wiggle / 3.0)
    turn = rng.uniform(0.0, np.pi)
    return rho * np.sin(phi + turn), rho * np.cos(phi + turn)


def render_pores(shape: tuple[int, int], porosity: float, model: PoreModel,
                 rng: np.random.Generator) -> np.ndarray:
    """(H, W) bool pore mask whose pore fraction first reaches `porosity` (0 <= porosity < 0.9)."""
    if not 0.0 <= porosity < 0.9:
        raise ValueError(f"porosity {porosity:.4f}: allowed 0 <= porosity < 0.9")
    from skimage import draw   # here: the measurement plan (frames, write_plan) needs no imaging

    h, w = shape
    mask = np.zeros(shape, bool)
    target = porosity * h * w
    filled = 0
    while filled < target:
        dy, dx = _pore_polygon(rng, model)
        cy, cx = rng.uniform(0, h), rng.uniform(0, w)
        rr, cc = draw.polygon(cy + dy, cx + dx, shape)
        new = ~mask[rr, cc]
        added = int(np.count_nonzero(new))
        if filled + added > target and filled + added - target > target - filled:
            break  # this pore would overshoot more than stopping short undershoots
        filled += added
        mask[rr[new], cc[new]] = True
    return mask


def render_photo(pores: np.ndarray, optics: Optics, rng: np.random.Generator) -> np.ndarray:
    """(H, W) or (H, W, 3) uint8/uint16 photo of a pore mask (True = pore)."""
    h, w = pores.shape
    contrast = 1.0 + rng.uniform(-optics.contrast_jitter, optics.contrast_jitter)
    pore_level = optics.solid_level - (optics.solid_level - optics.pore_level) * contrast
    scene = np.where(pores, np.float32(pore_level), np.float32(optics.solid_level))
    if optics.blur > 0:
        from scipy import ndimage

        scene = ndimage.gaussian_filter(scene, optics.blur, mode="reflect")
    angle = rng.uniform(0.0, 2.0 * np.pi)
    c, s = np.cos(angle), np.sin(angle)
    y = np.linspace(-1.0, 1.0, h, dtype=np.float32)[:, None]
    x = np.linspace(-1.0, 1.0, w, dtype=np.float32)[None, :]
    light = 1.0 + optics.illumination * (c * x + s * y) / (abs(c) + abs(s))  # +-illumination at the corners
    gain = 1.0 + rng.uniform(-optics.gain, optics.gain)
    image = scene * (light * np.float32(gain))
    channels = [1.0] if optics.tint is None else list(optics.tint)
    full = 2**optics.bit_depth - 1
    dtype = np.uint8 if optics.bit_depth == 8 else np.uint16
    planes = []
    for k in channels:
        noisy = image * np.float32(k) + np.float32(optics.noise) * rng.standard_normal((h, w), dtype=np.float32)
        planes.append(np.clip(np.rint(noisy * full), 0, full).astype(dtype))
    return planes[0] if optics.tint is None else np.stack(planes, axis=2)


@dataclass(frozen=True)
class Specimen:
    """A cut specimen: stage_offset (mm) is the photo-frame position of the section point
    (r_min, z_max); relative_offset shifts the specimen's relative density (specimen scatter)."""

    name: str
    stage_offset: tuple[float, float] = (0.0, 0.0)
    relative_offset: float = 0.0


def specimens_with_scatter(names, scatter: float, seed: int) -> tuple[Specimen, ...]:
    """Specimens staged 0.1 mm (x) and 0.05 mm (y) apart, each with a relative-density offset of
    standard deviation ``scatter`` drawn from ``seed``."""
    rng = np.random.default_rng([seed, 2**31])  # a stream apart from the photos'
    return tuple(Specimen(str(name), stage_offset=(round(0.1 * k, 3), round(0.05 * k, 3)),
                          relative_offset=float(scatter * rng.standard_normal()))
                 for k, name in enumerate(names))


#: points per side of the midpoint rule that averages the field over a photo's footprint
FOOTPRINT_SAMPLES = 9


@dataclass
class VirtualExperiment:
    """Synthetic micrographs of `density(r, z)` (vectorised, g/cm3, r and z in mm)."""

    density: Callable[[np.ndarray, np.ndarray], np.ndarray]
    theoretical_density: float
    grid: Grid
    specimens: tuple[Specimen, ...] = (Specimen("A"),)
    pores: PoreModel = field(default_factory=PoreModel)
    optics: Optics = field(default_factory=Optics)
    seed: int = 0
    image_format: str = "png"
    edges: dict | None = None  # section edges for the case file; default: the grid's region
    symmetry: tuple[str, ...] = ()
    exclude: dict = field(default_factory=lambda: {"columns": 0, "rows": 0})  # the case file's edge exclusion
    #: (r, z, width, height) (n,) each, mm -> (n,) the field's average over those photos (g/cm3): the
    #: FE result's own area average (capfit.compare.area_average), as the calibration's extraction
    #: takes it; None: the midpoint rule over ``density``
    photo_average: Callable | None = None

    def frames(self) -> list[dict]:
        """One dict per photo, without its content: specimen, image name, x, y (photo frame, mm),
        width, height (mm), r, z (section, mm), and k, its grid position."""
        r, z = self.grid.centres()
        out = []
        for spec in self.specimens:
            for k in range(len(r)):
                x = r[k] - self.grid.r[0] + spec.stage_offset[0]
                y = self.grid.z[1] - z[k] + spec.stage_offset[1]
                out.append({"specimen": spec.name, "image": f"{spec.name}_{k:03d}.{self.image_format}",
                            "x": round(float(x), 6), "y": round(float(y), 6),
                            "width": self.grid.width, "height": self.grid.height,
                            "r": float(r[k]), "z": float(z[k]), "k": k})
        return out

    def photos(self) -> list[dict]:
        """:meth:`frames` with each photo's target relative density: the field averaged over the photo's
        footprint, as a photo measures it (and as the calibration's extraction averages the FE field),
        plus its specimen's offset (the field at the photo's centre differs from that average where the
        gradient bends)."""
        r, z = self.grid.centres()
        rel = self.footprint_average(r, z) / self.theoretical_density
        offset = {spec.name: spec.relative_offset for spec in self.specimens}
        return [{**f, "target_relative_density": float(rel[f["k"]] + offset[f["specimen"]])} for f in self.frames()]

    def render(self, number: int, photo: dict) -> tuple[np.ndarray, float]:
        """(image, rendered solid fraction) of photo `number`."""
        rng = np.random.default_rng([self.seed, number])
        w, h = self.grid.pixels
        pores = render_pores((h, w), 1.0 - photo["target_relative_density"], self.pores, rng)
        return render_photo(pores, self.optics, rng), 1.0 - float(pores.mean())

    def footprint_average(self, r, z) -> np.ndarray:
        """(n,) the field (g/cm3) averaged over the photos centred at r, z (n,): ``photo_average``, or
        the midpoint rule on FOOTPRINT_SAMPLES x FOOTPRINT_SAMPLES points of each width x height footprint
        (the extraction's sub-cells, capfit.compare.sample_points)."""
        from .compare import sample_points

        r, z = np.asarray(r, float), np.asarray(z, float)
        w, h = np.full(r.shape, self.grid.width), np.full(r.shape, self.grid.height)
        if self.photo_average is not None:
            return np.asarray(self.photo_average(r, z, w, h), float)
        pts = sample_points(r, z, w, h, FOOTPRINT_SAMPLES)
        return np.asarray(self.density(pts[..., 0].ravel(), pts[..., 1].ravel()), float).reshape(pts.shape[:2]).mean(axis=1)

    def case(self) -> dict:
        """The case-file `measurement:` mapping that registers these photos (docs/micrographs.md)."""
        edges = self.edges or {"r": list(self.grid.r), "z": list(self.grid.z)}
        return {"measurement": {
            "theoretical_density": self.theoretical_density,
            "tolerance": 0.05,
            "edges": {k: [float(v) for v in edges[k]] for k in ("r", "z")},
            "symmetry": list(self.symmetry),
            "exclude": dict(self.exclude),
            "specimens": {s.name: {"origin": [round(self.grid.r[0] - s.stage_offset[0], 9),
                                              round(self.grid.z[1] + s.stage_offset[1], 9)],
                                   "axes": [1, -1]} for s in self.specimens},
        }}

    def write(self, outdir: str | Path) -> Path:
        """Write the photos, manifest.csv, truth.csv and case.yaml into outdir; return the manifest path.

        The manifest, truth and case files are written last, each to a temporary
        name and renamed, so a half-finished run leaves no manifest.
        """
        outdir = Path(outdir)
        outdir.mkdir(parents=True, exist_ok=True)
        rows = self.photos()
        for number, photo in enumerate(rows):
            image, solid = self.render(number, photo)
            photo["solid_fraction"] = solid
            with atomic_output(outdir / photo["image"]) as tmp:
                write_photo(tmp, image, self.image_format)
        _write_csv(outdir / "truth.csv", rows, MANIFEST_COLUMNS + ("r", "z", "target_relative_density", "solid_fraction"))
        return self.write_plan(outdir, rows)

    def write_plan(self, outdir: str | Path, rows: list[dict] | None = None) -> Path:
        """Write case.yaml and manifest.csv (the photos' positions, not the photos) into outdir; return
        the manifest path: the measurement plan, which needs neither the field nor the images."""
        outdir = Path(outdir)
        outdir.mkdir(parents=True, exist_ok=True)
        write_text_atomic(outdir / "case.yaml", yaml.safe_dump(self.case(), sort_keys=False))
        _write_csv(outdir / "manifest.csv", self.frames() if rows is None else rows, MANIFEST_COLUMNS)
        return outdir / "manifest.csv"


MANIFEST_COLUMNS = ("image", "specimen", "x", "y", "width", "height")


def write_photo(path, image: np.ndarray, image_format: str) -> None:
    """One photo file, (H, W) grey or (H, W, 3) RGB, 8 or 16 bit: PNG at zlib level 1 (a quarter of the
    default level's time, 14 -> 3 ms per 260 x 338 photo, for a quarter more bytes and the same pixels),
    JPEG at quality 95, TIFF by tifffile (RGB when the last axis holds three channels).  imageio and
    tifffile directly: skimage.io.imsave's writer keywords are deprecated (removed in scikit-image 0.27)."""
    if image_format == "tif":
        import tifffile

        tifffile.imwrite(path, image, **({"photometric": "rgb"} if image.ndim == 3 else {}))
        return
    import imageio.v3 as iio

    iio.imwrite(path, image, extension=f".{image_format}",
                **({"quality": 95} if image_format == "jpg" else {"compress_level": 1}))


def _write_csv(path: Path, rows: list[dict], columns: list[str]) -> None:
    with atomic_output(path) as tmp, open(tmp, "w", newline="") as fh:
        writer = csv.DictWriter(fh, columns, extrasaction="ignore", lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)


def field_from_netcdf(path: str, variable: str):
    """rho(r, z) interpolated linearly (nearest outside the hull) from a dataset's variable and its r, z."""
    import xarray as xr
    from scipy.interpolate import LinearNDInterpolator, NearestNDInterpolator

    with xr.open_dataset(path) as ds:
        for name in (variable, "r", "z"):
            if name not in ds.variables:
                raise ValueError(f"{path}: no variable {name!r} (need {variable}, r, z)")
        v, r, z = xr.broadcast(ds[variable], ds["r"], ds["z"])
        pts = np.c_[r.values.ravel(), z.values.ravel()]
        vals = v.values.ravel().astype(float)
    ok = np.isfinite(vals)
    lin, near = LinearNDInterpolator(pts[ok], vals[ok]), NearestNDInterpolator(pts[ok], vals[ok])

    def density(rq, zq):
        out = lin(rq, zq)
        return np.where(np.isfinite(out), out, near(rq, zq))
    return density


def photo_average_from_netcdf(path: str, variable: str):
    """(r, z, width, height) -> the photos' area average of a dataset's element field, by the
    calibration's own operator (capfit.compare.area_average: the element-constant field where the
    dataset has its mesh, an FE result; interpolated between element centres otherwise)."""
    import xarray as xr

    from .compare import area_average

    with xr.open_dataset(path) as ds:
        data = ds.load()

    def average(r, z, width, height):
        return area_average(data, r, z, width, height, variable=variable)
    return average


def demo_experiment(demo: dict, exclude: dict, theoretical_density: float, density=None) -> VirtualExperiment:
    """The virtual experiment of a workflow config's ``measurement.demo`` and ``measurement.exclude``
    (config/schema.yaml); without ``density`` (rho(r, z)) only its plan (frames, write_plan) is usable."""
    r_range, z_range = (tuple(float(v) for v in demo["region"][k]) for k in ("r", "z"))
    return VirtualExperiment(
        density=density, theoretical_density=float(theoretical_density),
        grid=Grid(r_range, z_range, float(demo["photo"][0]), float(demo["photo"][1]),
                  tuple(int(n) for n in demo["pixels"])),
        specimens=specimens_with_scatter(demo["specimens"], float(demo["specimen_scatter"]), int(demo["seed"])),
        pores=PoreModel(median_radius=float(demo["pore_radius"])), seed=int(demo["seed"]),
        symmetry=tuple(demo["symmetry"] or ()), exclude=dict(exclude))
