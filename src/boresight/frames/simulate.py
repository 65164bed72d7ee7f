"""Simulated star-tracker frames from the real catalog, with exact ground truth.

The frame is built as a sensor records it, in electrons, then read out:

1. Deep-list stars (G < 10) in the cone around the optical axis ``R[2]`` go to the
   camera frame, ``f = R @ e`` (paper 000, (16)), and to pixels by
   :meth:`~boresight.camera.CameraModel.project` (pinhole (18), distortion, parity).
2. A star's total signal ``flux_e = flux_g0_e · 10^(−0.4 G)`` is spread by a Gaussian
   PSF integrated exactly over each pixel (erf differences, separable), so the
   true photocentre is exactly the projected (x, y).
3. Sky (level, linear gradient about the frame centre, optional long waves) is
   added, and stars plus sky are multiplied by the flat (PRNU times vignetting).
4. Read-out: Poisson and Gaussian read noise, gain, bias, hot pixels (added) and
   cold pixels (multiplied), rounding, clipping at full scale ``2**bit_depth − 1``.

``seed`` drives what changes per exposure (noise, false objects, sky structure),
``sensor_seed`` the sensor (PRNU, defects: shared by frames at different pointings).
Each part draws from its own child of ``numpy.random.SeedSequence(seed)``.

The defaults (16-bit, full scale 16,384 e-, sky 150 e-, read noise 5 e-, PSF σ 1.2 px,
``flux_g0_e`` 2.5·10⁶ e-) saturate a G = 3 star centred on a pixel; G = 9 has SNR ≈ 10.
"""

import json
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy.special import ndtr

from boresight.camera import CameraModel
from boresight.errors import InputError
from boresight.fileio import atomic_path
from boresight.frames.image import Frame, frame_from_array, write_frame
from boresight.geometry import pointing_from_camera

if TYPE_CHECKING:  # pragma: no cover
    from boresight.catalog.starcatalog import StarCatalog

IMAGE_SUFFIXES = (".fits", ".fit", ".fts", ".png", ".tif", ".tiff")
"""The image files :meth:`SimulatedFrame.write` writes (by extension)."""

TRUTH_FORMAT = "boresight-simulated-frame-truth/1"
"""The ``format`` entry of a truth file; the number changes with its layout."""

STAMP_SIGMAS = 5.0
"""A star is rendered on ±(ceil(5σ) + 1) pixels: the flux lost beyond is < 1e-8."""

_SKY_WAVES = 4


@dataclass(frozen=True)
class SimulationSettings:
    """How a frame is simulated: optics, sky, sensor and defects.

    Parameters
    ----------
    mag_limit : float, optional
        Render only stars with G below this (default: the whole deep list, G < 10).
    psf_sigma_px, flux_g0_e : float
        Gaussian PSF sigma (pixels) and the total signal of a G = 0 star (electrons).
    sky_e, sky_gradient_e_per_px, sky_structure_e
        Sky at the frame centre (e-/pixel), its change per pixel along x and y, and
        the RMS of smooth large-scale structure (e-); the sky is clipped at 0.
    prnu, vignetting : float
        Pixel response non-uniformity (RMS fraction), and the fractional loss of
        response at the corner farthest from the principal point, quadratic in radius.
    read_noise_e, has_shot_noise
        Gaussian read noise (e- RMS), and whether to add Poisson noise: with
        ``has_shot_noise=False, read_noise_e=0`` the frame is noiseless (but rounded).
    full_well_e : float
        Electrons at the ADC's full scale, used when ``gain_e_per_adu`` is None.
    gain_e_per_adu, bias_adu : float, optional
        Electrons per ADU (default ``full_well_e / (2**bit_depth − 1)``) and the
        read-out offset (default ``round((2**bit_depth − 1) / 256)`` ADU).
    bit_depth : int
        8 or 16; values are clipped at ``2**bit_depth − 1``.
    hot_pixels_per_mp, cold_pixels_per_mp : float
        Defects per megapixel (the count is rounded).
    hot_pixel_range_adu : (float, float), optional
        Range of the log-uniform hot-pixel excess, ADU, added after the noise;
        default 1/128 to 1/2 of full scale.
    false_objects : float
        Extra Gaussian blobs not in the catalog, as a fraction of the number of
        stars inside the frame (rounded), with the fluxes of random in-frame stars.
    """

    mag_limit: float | None = None
    psf_sigma_px: float = 1.2
    flux_g0_e: float = 2.5e6
    sky_e: float = 150.0
    sky_gradient_e_per_px: tuple[float, float] = (0.0, 0.0)
    sky_structure_e: float = 0.0
    prnu: float = 0.01
    vignetting: float = 0.0
    read_noise_e: float = 5.0
    has_shot_noise: bool = True
    full_well_e: float = 16384.0
    gain_e_per_adu: float | None = None
    bias_adu: float | None = None
    bit_depth: int = 16
    hot_pixels_per_mp: float = 0.0
    cold_pixels_per_mp: float = 0.0
    hot_pixel_range_adu: tuple[float, float] | None = None
    false_objects: float = 0.0

    def __post_init__(self):
        for name in ("sky_gradient_e_per_px", "hot_pixel_range_adu"):
            value = getattr(self, name)
            try:
                if value is not None:
                    object.__setattr__(self, name, tuple(float(v) for v in value))
            except (TypeError, ValueError):
                raise InputError(f"{name}={value!r} must be a pair of numbers") from None
        _check_settings(self)

    @property
    def full_scale_adu(self) -> int:
        """The largest value a pixel can hold, ``2**bit_depth − 1``."""
        return 2**self.bit_depth - 1

    @property
    def effective_gain_e_per_adu(self) -> float:
        """The gain used: ``gain_e_per_adu`` or ``full_well_e / full_scale_adu``."""
        return float(self.gain_e_per_adu or self.full_well_e / self.full_scale_adu)

    @property
    def effective_bias_adu(self) -> float:
        """The bias used: ``bias_adu`` or ``round(full_scale_adu / 256)``."""
        return float(round(self.full_scale_adu / 256) if self.bias_adu is None else self.bias_adu)

    @property
    def effective_hot_pixel_range_adu(self) -> tuple[float, float]:
        """The hot-pixel range used: ``hot_pixel_range_adu`` or 1/128 to 1/2 of full scale."""
        return self.hot_pixel_range_adu or (self.full_scale_adu / 128, self.full_scale_adu / 2)


@dataclass(frozen=True, eq=False)
class StarTruth:
    """The catalog stars whose PSF touches the frame, one row a star.

    Attributes
    ----------
    catalog_row, source_id : numpy.ndarray
        int64 row in ``catalog.stars`` and Gaia DR3 ``source_id``.
    x, y, g_mag : numpy.ndarray
        float64 true photocentre (pixels, the camera module's convention) and Gaia G.
    flux_e : numpy.ndarray
        Total signal before the flat, electrons: ``flux_g0_e · 10^(−0.4 G)``.
    snr : numpy.ndarray
        ``S / sqrt(S + 4πσ² (B + read_noise_e²))``, S = ``flux_e`` and B the sky, both
        times the flat at the star's pixel (4πσ²: the Gaussian's noise-equivalent area).
    is_inside, is_saturated : numpy.ndarray
        bool: the photocentre lies on the sensor (−0.5 ≤ x < width − 0.5, and y), and
        the noiseless value of the pixel holding it reaches full scale.
    """

    catalog_row: np.ndarray
    source_id: np.ndarray
    x: np.ndarray
    y: np.ndarray
    g_mag: np.ndarray
    flux_e: np.ndarray
    snr: np.ndarray
    is_inside: np.ndarray
    is_saturated: np.ndarray


@dataclass(frozen=True, eq=False)
class FalseObjects:
    """Gaussian blobs that are not in the catalog: positions (pixels) and fluxes (e-)."""

    x: np.ndarray
    y: np.ndarray
    flux_e: np.ndarray


@dataclass(frozen=True, eq=False)
class SensorDefects:
    """Hot pixels (an excess in ADU) and cold pixels (a factor in [0, 0.3]), int (x, y)."""

    hot_x: np.ndarray
    hot_y: np.ndarray
    hot_adu: np.ndarray
    cold_x: np.ndarray
    cold_y: np.ndarray
    cold_factor: np.ndarray

    def mask(self, height: int, width: int) -> np.ndarray:
        """Return a bool ``(height, width)`` image, True at every defect."""
        mask = np.zeros((height, width), dtype=bool)
        mask[np.r_[self.hot_y, self.cold_y], np.r_[self.hot_x, self.cold_x]] = True
        return mask


@dataclass(frozen=True, eq=False)
class FrameTruth:
    """Everything a simulated frame was made of.

    ``flat`` (response, 1 = nominal) and ``sky_e`` (electrons, before the flat) are
    float32 ``(height, width)`` maps; ``camera_from_icrs`` is the paper's R.
    """

    stars: StarTruth
    false_objects: FalseObjects
    defects: SensorDefects
    flat: np.ndarray
    sky_e: np.ndarray
    camera: CameraModel
    camera_from_icrs: np.ndarray
    settings: SimulationSettings
    seed: int
    sensor_seed: int

    def pointing_rad(self) -> tuple[float, float, float]:
        """Return (RA, Dec, roll) of the optical axis, radians (see ``camera_from_pointing``)."""
        return pointing_from_camera(self.camera_from_icrs)

    def scorable(self, margin_px: float) -> np.ndarray:
        """Which stars a photocentre can be scored on: inside the frame and more than
        ``margin_px`` from its edges, unsaturated, and with no neighbour (star or false
        object) carrying over 1 % of its light within 5 PSF sigmas + 2 px."""
        stars, others = self.stars, self.false_objects
        x, y = np.r_[stars.x, others.x], np.r_[stars.y, others.y]
        flux = np.r_[stars.flux_e, others.flux_e]
        distance = np.hypot(stars.x[:, None] - x[None, :], stars.y[:, None] - y[None, :])
        np.fill_diagonal(distance[:, : len(stars.x)], np.inf)
        blend = 5.0 * self.settings.psf_sigma_px + 2.0
        blended = ((distance < blend) & (flux[None, :] > 0.01 * stars.flux_e[:, None])).any(axis=1)
        width, height = self.camera.width, self.camera.height
        away = ((stars.x > margin_px) & (stars.x < width - 1 - margin_px)
                & (stars.y > margin_px) & (stars.y < height - 1 - margin_px))
        return stars.is_inside & away & ~stars.is_saturated & ~blended

    def is_real(self, x, y) -> np.ndarray:
        """Whether each detection at (x, y) is the light of real objects: within 2 px of a
        star (any SNR) or false object, or of the light-weighted centre of the objects
        within 3 PSF sigmas + 2 px (neighbours blended into one)."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        real_x = np.r_[self.stars.x, self.false_objects.x]
        real_y = np.r_[self.stars.y, self.false_objects.y]
        flux = np.r_[self.stars.flux_e, self.false_objects.flux_e]
        distance = np.hypot(x[:, None] - real_x[None, :], y[:, None] - real_y[None, :])
        near = distance < 3 * self.settings.psf_sigma_px + 2
        weight = np.where(near, flux[None, :], 0.0)
        total = np.maximum(weight.sum(axis=1), 1e-300)
        cx, cy = weight @ real_x / total, weight @ real_y / total
        blend = near.any(axis=1) & (np.hypot(x - cx, y - cy) < 2.0)
        return (distance.min(axis=1, initial=np.inf) < 2.0) | blend


@dataclass(frozen=True, eq=False)
class SimulatedFrame:
    """A simulated image, ``pixels[y, x]`` (uint16 or uint8, ADU), and its truth."""

    pixels: np.ndarray
    truth: FrameTruth

    def to_frame(self) -> Frame:
        """Return the image as a :class:`~boresight.frames.image.Frame`."""
        settings = self.truth.settings
        return frame_from_array(self.pixels, settings.bit_depth, float(settings.full_scale_adu),
                                source="<simulated>")

    def write(self, image_path, truth_path=None) -> tuple[Path, Path]:
        """Write the image (FITS, PNG or TIFF by extension) and the truth JSON, atomically.

        ``truth_path`` defaults to ``<name>.truth.json`` beside the image; returns both.
        """
        image_path = Path(image_path)
        if not image_path.name.lower().endswith(IMAGE_SUFFIXES):
            raise InputError(f"{image_path}: write a frame ending in {', '.join(IMAGE_SUFFIXES)}")
        truth_path = Path(truth_path) if truth_path else _default_truth_path(image_path)
        ra, dec, roll = np.degrees(self.truth.pointing_rad())
        header = {"ORIGIN": "boresight simulate", "SATURATE": self.truth.settings.full_scale_adu,
                  "RA_DEG": float(ra), "DEC_DEG": float(dec), "ROLL_DEG": float(roll),
                  "SEED": self.truth.seed, "SENSSEED": self.truth.sensor_seed}
        write_frame(image_path, self.pixels, header)
        _write_text_atomically(truth_path, _json_text(_truth_as_dict(self.truth, image_path.name)))
        return image_path, truth_path


def simulate_frame(catalog: "StarCatalog", camera: CameraModel, camera_from_icrs,
                   settings: SimulationSettings | None = None, *, seed: int = 0,
                   sensor_seed: int = 0) -> SimulatedFrame:
    """Render the star field seen by ``camera`` at attitude ``camera_from_icrs``.

    Parameters
    ----------
    catalog : StarCatalog
        From :func:`~boresight.catalog.starcatalog.load_catalog`; its deep list is drawn.
    camera : CameraModel
        Frame size, focal length, principal point, distortion and parity.
    camera_from_icrs : array_like
        ``(3, 3)`` rotation R, ``f = R @ e``; R[2] is the optical axis in ICRS.
    settings : SimulationSettings, optional
        Default ``SimulationSettings()``.
    seed, sensor_seed : int
        Seed of what changes per exposure, and of the sensor (PRNU, defects).

    Returns
    -------
    SimulatedFrame

    Examples
    --------
    >>> from boresight.catalog.starcatalog import load_catalog
    >>> from boresight.geometry import camera_from_pointing
    >>> camera = CameraModel(5100.0, 1024, 768)
    >>> R = camera_from_pointing(np.radians(84.0), np.radians(-3.0), 0.0)
    >>> frame = simulate_frame(load_catalog(), camera, R, seed=1)
    >>> frame.pixels.shape, frame.pixels.dtype.name
    ((768, 1024), 'uint16')
    >>> int(frame.truth.stars.is_inside.sum())
    1470
    """
    settings = settings or SimulationSettings()
    R = _checked_rotation(camera_from_icrs)
    rows, x, y = _stars_in_view(catalog, camera, R, settings)
    g_mag = catalog.stars.g_mag[rows].astype(np.float64)
    flux_e = settings.flux_g0_e * 10.0 ** (-0.4 * g_mag)
    inside = (x >= -0.5) & (x < camera.width - 0.5) & (y >= -0.5) & (y < camera.height - 0.5)
    noise_rng, false_rng, sky_rng = (np.random.default_rng(s)
                                     for s in np.random.SeedSequence(seed).spawn(3))
    false_objects = _false_objects(camera, flux_e[inside], settings.false_objects, false_rng)
    flat = sensor_flat(camera, settings, sensor_seed)
    sky_e = _sky_background_e(camera, settings, sky_rng)
    stars_e = render_stars(camera.width, camera.height, np.concatenate([x, false_objects.x]),
                           np.concatenate([y, false_objects.y]),
                           np.concatenate([flux_e, false_objects.flux_e]), settings.psf_sigma_px)
    signal_e = (stars_e + sky_e) * flat
    defects = sensor_defects(camera, settings, sensor_seed)
    pixels = _read_out(signal_e, settings, defects, noise_rng)
    snr, is_saturated = _photometry(flux_e, x, y, flat, sky_e, signal_e, settings)
    stars = StarTruth(rows.astype(np.int64), catalog.stars.source_id[rows].astype(np.int64),
                      x, y, g_mag, flux_e, snr, inside, inside & is_saturated)
    truth = FrameTruth(stars, false_objects, defects, flat, sky_e, camera, R, settings,
                       int(seed), int(sensor_seed))
    return SimulatedFrame(pixels, truth)


def render_stars(width: int, height: int, x, y, flux_e, psf_sigma_px: float) -> np.ndarray:
    """Return the noiseless image (electrons) of Gaussian stars, integrated over each pixel.

    Pixel ``(i, j)`` covers ``[i − 0.5, i + 0.5] × [j − 0.5, j + 0.5]`` and receives
    ``flux · [Φ((i + ½ − x)/σ) − Φ((i − ½ − x)/σ)] · [Φ((j + ½ − y)/σ) − Φ((j − ½ − y)/σ)]``,
    so the photocentre of each star is exactly (x, y).  Each star is drawn on
    ±(ceil(5σ) + 1) pixels around its nearest pixel.

    Examples
    --------
    >>> image = render_stars(32, 24, [10.3], [12.7], [1000.0], 1.2)
    >>> rows, cols = np.mgrid[0:24, 0:32]
    >>> round(float(image.sum()), 5), round(float((image * cols).sum() / image.sum()), 6)
    (1000.0, 10.3)
    """
    x, y, flux_e = (np.atleast_1d(np.asarray(a, dtype=np.float64)) for a in (x, y, flux_e))
    radius = _stamp_radius_px(psf_sigma_px)
    cols, weight_x = _pixel_weights(x, radius, psf_sigma_px)
    rows, weight_y = _pixel_weights(y, radius, psf_sigma_px)
    values = flux_e[:, None, None] * weight_y[:, :, None] * weight_x[:, None, :]
    valid = ((rows >= 0) & (rows < height))[:, :, None] & ((cols >= 0) & (cols < width))[:, None, :]
    index = rows[:, :, None] * width + cols[:, None, :]
    image = np.bincount(index[valid], weights=values[valid], minlength=width * height)
    return image.reshape(height, width)


def sensor_flat(camera: CameraModel, settings: SimulationSettings, sensor_seed: int) -> np.ndarray:
    """Return the sensor's response map (float32, 1 = nominal): PRNU times vignetting.

    Examples
    --------
    >>> flat = sensor_flat(CameraModel(500.0, 64, 48), SimulationSettings(vignetting=0.2), 7)
    >>> round(float(flat.std()), 2), round(float(flat[0, 0]), 1)
    (0.05, 0.8)
    """
    prnu_rng = np.random.default_rng(np.random.SeedSequence(sensor_seed).spawn(2)[0])
    response = 1.0 + settings.prnu * prnu_rng.standard_normal((camera.height, camera.width))
    cx, cy = camera.principal_point_px
    rows, cols = np.mgrid[0:camera.height, 0:camera.width]
    r2_max = max([(cx - a) ** 2 + (cy - b) ** 2 for a in (0, camera.width - 1)
                  for b in (0, camera.height - 1)] + [1.0])
    vignetting = 1.0 - settings.vignetting * ((cols - cx) ** 2 + (rows - cy) ** 2) / r2_max
    return np.clip(response * vignetting, 0.0, None).astype(np.float32)


def sensor_defects(camera: CameraModel, settings: SimulationSettings,
                   sensor_seed: int) -> SensorDefects:
    """Return the hot and cold pixels of the sensor ``sensor_seed`` (disjoint positions).

    Examples
    --------
    >>> settings = SimulationSettings(hot_pixels_per_mp=100, cold_pixels_per_mp=20)
    >>> defects = sensor_defects(CameraModel(5100.0, 1000, 1000), settings, 3)
    >>> len(defects.hot_x), len(defects.cold_x), bool(defects.cold_factor.max() <= 0.3)
    (100, 20, True)
    """
    rng = np.random.default_rng(np.random.SeedSequence(sensor_seed).spawn(2)[1])
    pixels = camera.width * camera.height
    n_hot = min(int(round(settings.hot_pixels_per_mp * pixels / 1e6)), pixels)
    n_cold = min(int(round(settings.cold_pixels_per_mp * pixels / 1e6)), pixels - n_hot)
    where = rng.choice(pixels, size=n_hot + n_cold, replace=False)
    y, x = np.divmod(where.astype(np.int64), camera.width)
    hot_adu = np.exp(rng.uniform(*np.log(settings.effective_hot_pixel_range_adu), n_hot))
    cold_factor = rng.uniform(0.0, 0.3, n_cold)
    return SensorDefects(x[:n_hot], y[:n_hot], hot_adu, x[n_hot:], y[n_hot:], cold_factor)


def _sky_background_e(camera: CameraModel, settings: SimulationSettings,
                      rng: np.random.Generator) -> np.ndarray:
    """Return the sky, float32 e-/pixel ≥ 0: level, gradient and a few long waves.

    The structure sums cosines of random phases and wavelengths longer than about
    2/3 of the frame, scaled to an RMS of about ``sky_structure_e``.  It draws from
    ``rng`` even when it is zero, so that the other draws do not depend on it.
    """
    rows, cols = np.mgrid[0:camera.height, 0:camera.width].astype(np.float64)
    gx, gy = settings.sky_gradient_e_per_px
    sky = (settings.sky_e + gx * (cols - (camera.width - 1) / 2)
           + gy * (rows - (camera.height - 1) / 2))
    waves = rng.uniform(-1.5, 1.5, (_SKY_WAVES, 2))
    phases = rng.uniform(0.0, 2 * np.pi, _SKY_WAVES)
    if settings.sky_structure_e > 0:
        structure = sum(np.cos(2 * np.pi * (u * cols / camera.width + v * rows / camera.height)
                               + phase) for (u, v), phase in zip(waves, phases, strict=True))
        sky = sky + settings.sky_structure_e * structure / np.sqrt(_SKY_WAVES / 2)
    return np.clip(sky, 0.0, None).astype(np.float32)


def _default_truth_path(image_path: Path) -> Path:
    """``frame.fits`` → ``frame.truth.json``."""
    return image_path.with_suffix(".truth.json")


def _truth_as_dict(truth: FrameTruth, image_name: str = "") -> dict:
    """Return the truth as JSON-ready values; R row-major, the pointing in degrees.

    The flat and sky maps are left out: :func:`read_truth` regenerates them exactly.
    """
    ra, dec, roll = (float(np.degrees(a)) for a in truth.pointing_rad())
    settings = truth.settings
    return {
        "format": TRUTH_FORMAT, "image": image_name,
        "seed": truth.seed, "sensor_seed": truth.sensor_seed,
        "pointing_deg": {"ra_deg": ra, "dec_deg": dec, "roll_deg": roll},
        "camera_from_icrs": np.asarray(truth.camera_from_icrs).tolist(),
        "camera": asdict(truth.camera),
        "settings": asdict(settings),
        "effective": {"gain_e_per_adu": settings.effective_gain_e_per_adu,
                      "bias_adu": settings.effective_bias_adu,
                      "full_scale_adu": settings.full_scale_adu,
                      "hot_pixel_range_adu": list(settings.effective_hot_pixel_range_adu)},
        **{name: _columns(getattr(truth, name)) for name in ("stars", "false_objects", "defects")},
    }


def read_truth(path) -> FrameTruth:
    """Read a truth file written by :meth:`SimulatedFrame.write`.

    The flat and sky maps are recomputed from the settings and seeds, bit for bit.

    Raises
    ------
    InputError
        If the file is missing or not a simulated-frame truth file.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: cannot read the truth file ({exc})") from exc
    if not isinstance(data, dict) or data.get("format") != TRUTH_FORMAT:
        raise InputError(f"{path}: not a truth file of 'boresight simulate' ({TRUTH_FORMAT})")
    camera = CameraModel(**_tuples(data["camera"]))
    settings = SimulationSettings(**_tuples(data["settings"]))
    sky_rng = np.random.default_rng(np.random.SeedSequence(data["seed"]).spawn(3)[2])
    return FrameTruth(_table(StarTruth, data["stars"]), _table(FalseObjects, data["false_objects"]),
                      _table(SensorDefects, data["defects"]),
                      sensor_flat(camera, settings, data["sensor_seed"]),
                      _sky_background_e(camera, settings, sky_rng), camera,
                      np.asarray(data["camera_from_icrs"], dtype=np.float64), settings,
                      int(data["seed"]), int(data["sensor_seed"]))


def _stars_in_view(catalog, camera: CameraModel, R: np.ndarray,
                   settings: SimulationSettings) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the rows, x and y of the stars whose stamp touches the frame."""
    radius = _stamp_radius_px(settings.psf_sigma_px)
    rows = catalog.cone(R[2], _cone_radius_rad(camera, radius + 1), settings.mag_limit)
    x, y = camera.project(catalog.stars.vectors[rows] @ R.T)
    ix, iy = np.rint(x), np.rint(y)  # NaN (behind the camera) compares False
    touches = ((ix + radius >= 0) & (ix - radius <= camera.width - 1)
               & (iy + radius >= 0) & (iy - radius <= camera.height - 1))
    return rows[touches], x[touches], y[touches]


def _cone_radius_rad(camera: CameraModel, margin_px: float) -> float:
    """Return the angle from the axis to the farthest corner or edge of the frame, plus a margin."""
    x = np.array([-0.5 - margin_px, (camera.width - 1) / 2, camera.width - 0.5 + margin_px])
    y = np.array([-0.5 - margin_px, (camera.height - 1) / 2, camera.height - 0.5 + margin_px])
    x, y = np.meshgrid(x, y)
    angles = np.arccos(np.clip(camera.unproject(x.ravel(), y.ravel())[:, 2], -1.0, 1.0))
    # The pinhole half-diagonal guards against an undistortion that fails far out.
    radius = max(float(np.nanmax(angles, initial=0.0)), camera.fov_rad()[2] / 2)
    return min(radius + 1e-3, np.pi / 2)


def _stamp_radius_px(psf_sigma_px: float) -> int:
    return int(np.ceil(STAMP_SIGMAS * psf_sigma_px)) + 1


def _pixel_weights(center: np.ndarray, radius: int, sigma: float):
    """Return the pixel indices ``(n, 2r+1)`` near each centre and their PSF fractions."""
    pixels = np.rint(center).astype(np.int64)[:, None] + np.arange(-radius, radius + 1)
    weights = np.maximum(ndtr((pixels + 0.5 - center[:, None]) / sigma)
                         - ndtr((pixels - 0.5 - center[:, None]) / sigma), 0.0)
    return pixels, weights


def _false_objects(camera: CameraModel, inside_flux_e: np.ndarray, fraction: float,
                   rng: np.random.Generator) -> FalseObjects:
    count = int(round(fraction * len(inside_flux_e)))
    x = rng.uniform(0.0, camera.width - 1.0, count)
    y = rng.uniform(0.0, camera.height - 1.0, count)
    flux_e = rng.choice(inside_flux_e, size=count) if count else np.zeros(0)
    return FalseObjects(x, y, flux_e.astype(np.float64))


def _read_out(signal_e: np.ndarray, settings: SimulationSettings, defects: SensorDefects,
              rng: np.random.Generator) -> np.ndarray:
    """Return the digitised image: noise, gain, bias, defects, rounding, clipping."""
    electrons = rng.poisson(signal_e) if settings.has_shot_noise else signal_e.copy()
    if settings.read_noise_e > 0:
        electrons = electrons + rng.normal(0.0, settings.read_noise_e, signal_e.shape)
    adu = electrons / settings.effective_gain_e_per_adu + settings.effective_bias_adu
    adu[defects.hot_y, defects.hot_x] += defects.hot_adu
    adu[defects.cold_y, defects.cold_x] *= defects.cold_factor
    dtype = np.uint8 if settings.bit_depth == 8 else np.uint16
    return np.clip(np.rint(adu), 0, settings.full_scale_adu).astype(dtype)


def _photometry(flux_e, x, y, flat, sky_e, signal_e, settings: SimulationSettings):
    """Return each star's SNR and whether the pixel holding its photocentre saturates."""
    iy = np.clip(np.rint(y), 0, flat.shape[0] - 1).astype(np.int64)
    ix = np.clip(np.rint(x), 0, flat.shape[1] - 1).astype(np.int64)
    response = flat[iy, ix].astype(np.float64)
    signal, sky = flux_e * response, sky_e[iy, ix] * response
    area = 4 * np.pi * settings.psf_sigma_px**2
    with np.errstate(invalid="ignore", divide="ignore"):
        snr = np.nan_to_num(signal / np.sqrt(signal + area * (sky + settings.read_noise_e**2)))
    peak_adu = signal_e[iy, ix] / settings.effective_gain_e_per_adu + settings.effective_bias_adu
    return snr, np.rint(peak_adu) >= settings.full_scale_adu


def _checked_rotation(camera_from_icrs) -> np.ndarray:
    R = np.asarray(camera_from_icrs, dtype=np.float64)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise InputError(f"camera_from_icrs must be a finite 3x3 rotation, got shape {R.shape}")
    if np.abs(R @ R.T - np.eye(3)).max() > 1e-9 or np.linalg.det(R) < 0:
        raise InputError("camera_from_icrs is not a proper rotation (R Rᵀ = I, det R = +1): "
                         "use geometry.camera_from_pointing; a mirror is the camera's parity=-1")
    return R


_AT_LEAST_ZERO = ("sky_e", "sky_structure_e", "read_noise_e", "hot_pixels_per_mp",
                  "cold_pixels_per_mp", "false_objects")


def _check_settings(s: SimulationSettings) -> None:
    for field in fields(s):
        value = getattr(s, field.name)
        if not all(v is None or isinstance(v, int | float | np.number) and np.isfinite(v)
                   for v in (value if isinstance(value, tuple) else (value,))):
            raise InputError(f"{field.name}={value!r} must be a finite number")
    hot = s.effective_hot_pixel_range_adu
    rules = [(name, getattr(s, name) >= 0, "must be >= 0") for name in _AT_LEAST_ZERO] + [
        ("psf_sigma_px", 0.1 <= s.psf_sigma_px <= 50, "must lie in [0.1, 50] pixels"),
        ("flux_g0_e", s.flux_g0_e > 0, "must be a positive number of electrons"),
        ("full_well_e", s.full_well_e > 0, "must be a positive number of electrons"),
        ("gain_e_per_adu", s.gain_e_per_adu is None or s.gain_e_per_adu > 0, "must be > 0 e-/ADU"),
        ("prnu", 0 <= s.prnu < 1, "is an RMS fraction in [0, 1), typically 0.005-0.02"),
        ("vignetting", 0 <= s.vignetting < 1, "is the loss at the corner, in [0, 1)"),
        ("bit_depth", s.bit_depth in (8, 16), "must be 8 or 16"),
        ("bias_adu", 0 <= s.effective_bias_adu < s.full_scale_adu, "must be in [0, full scale)"),
        ("sky_gradient_e_per_px", len(s.sky_gradient_e_per_px) == 2, "must be (GX, GY) e-/pixel"),
        ("hot_pixel_range_adu", len(hot) == 2 and 0 < hot[0] <= hot[1],
         "must be (LOW, HIGH) ADU with 0 < LOW <= HIGH"),
        ("mag_limit", s.mag_limit is None or s.mag_limit > -2, "must be above -2 (Sirius: -1.1)"),
    ]
    for name, is_valid, rule in rules:
        if not is_valid:
            raise InputError(f"{name}={getattr(s, name)!r} {rule}")


def _columns(table) -> dict:
    return {field.name: getattr(table, field.name).tolist() for field in fields(table)}


_DTYPES = {"is_inside": bool, "is_saturated": bool, **dict.fromkeys(
    ("catalog_row", "source_id", "hot_x", "hot_y", "cold_x", "cold_y"), np.int64)}


def _table(cls, columns: dict):
    return cls(**{f.name: np.asarray(columns[f.name], _DTYPES.get(f.name, np.float64))
                  for f in fields(cls)})


def _tuples(values: dict) -> dict:
    return {key: tuple(v) if isinstance(v, list) else v for key, v in values.items()}


def _json_text(data: dict, indent: str = " ") -> str:
    """Return JSON with a line per entry of the top two levels (so a column is one line)."""
    lines = [f"{indent}{json.dumps(key)}: " + (_json_text(value, indent + " ")
             if isinstance(value, dict) and len(indent) < 2 else json.dumps(value, allow_nan=False))
             for key, value in data.items()]
    return "{\n" + ",\n".join(lines) + "\n" + indent[:-1] + "}"


def _write_text_atomically(path: Path, text: str) -> None:
    with atomic_path(path) as temporary:
        Path(temporary).write_text(text + "\n")
