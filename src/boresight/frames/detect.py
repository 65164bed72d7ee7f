"""Star detection: background, threshold, peaks, defect rejection and photocentres.

The steps, each chosen for what real star-tracker frames do:

1. Defects known from a map (:mod:`boresight.frames.defects`) are repaired first
   and the flat field divided out, so nothing downstream sees them.
2. The frame is smoothed by a 3×3 box (a cheap matched filter: it holds 47–75 %
   of a star's light for PSF sigmas of 1.5–1 px while averaging nine noise
   samples) and the background and the noise of that smoothed image are
   estimated on a mesh (:mod:`boresight.frames.background`).
3. Pixels above ``threshold_sigma`` noise sigmas are candidates; each local
   maximum among them is a star candidate.  Peaks closer than a PSF width to a
   brighter one are merged (no deblending yet).
4. A candidate whose peak pixel stands alone — its four neighbours carry far
   less light than any PSF spreads there — is a hot pixel, not a star: it is
   reported among ``defects`` and never as a star.  Inside each star's stamp,
   pixels that break the smoothness a PSF allows (hot or cold) are repaired
   from their neighbours before the centroid is measured.
5. The photocentre is the Gaussian-windowed centroid
   (:mod:`boresight.frames.centroid`) with the PSF sigma given or estimated
   from the core curvature of the brighter stars (a first pass of steps 3-4
   with a guess of 1.2 px picks them; steps 3-4 are then redone with it).
"""

import logging
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, fields

import numpy as np
from scipy.special import erf

from boresight.errors import InputError
from boresight.frames.background import (
    CellStatistics,
    Mesh,
    cell_statistics,
    median3,
    pixel_axis,
    sky_statistics,
)
from boresight.frames.centroid import stamp_radius

log = logging.getLogger(__name__)

PIXEL_VARIANCE = 1.0 / 12.0
"""Variance (px²) that integration over a square pixel adds to a PSF."""

MIN_WINDOW_PX = 1.2
"""Narrowest centroid window.  For undersampled stars a window as narrow as the PSF
sees a few pixels and the centroid is pulled towards pixel centres: 0.038 px at
most for a PSF sigma of 0.7 px (the tetra3 camera's), 0.002 px with this window,
which costs about 13 % of the precision there (``tests/test_kernels.py``)."""


@dataclass(frozen=True, eq=False)
class StarList:
    """Stars found in a frame, sorted by decreasing brightness.

    Pixel coordinates follow the paper: (0, 0) is the centre of the first
    pixel, x along columns, y along rows.

    Attributes
    ----------
    x, y : numpy.ndarray
        Photocentres, pixels.
    brightness : numpy.ndarray
        The paper's Bri: background-subtracted sum over a radius of 3 PSF
        sigmas, in pixel units (ADU).
    peak : numpy.ndarray
        Highest background-subtracted pixel.
    size_px : numpy.ndarray
        Pixels of the star above the detection threshold.
    is_saturated : numpy.ndarray
        Whether a pixel of the star reached the saturation level.
    snr : numpy.ndarray
        Signal-to-noise ratio of ``brightness`` (background noise only unless
        a gain was given).
    background : numpy.ndarray
        Local background under each star.
    defect_x, defect_y : numpy.ndarray
        Peaks rejected as single-pixel defects (hot pixels).
    noise : float
        Typical per-pixel background noise.
    psf_sigma_px : float
        PSF sigma used for the window (given or estimated).
    """

    x: np.ndarray
    y: np.ndarray
    brightness: np.ndarray
    peak: np.ndarray
    size_px: np.ndarray
    is_saturated: np.ndarray
    snr: np.ndarray
    background: np.ndarray
    defect_x: np.ndarray
    defect_y: np.ndarray
    noise: float
    psf_sigma_px: float

    def __len__(self) -> int:
        return len(self.x)

    def position_sigma_px(self, floor_px: float = 0.03) -> np.ndarray:
        """One-sigma error of each photocentre per axis, pixels.

        ``√2·σ_PSF/snr``, the Cramér–Rao bound of a Gaussian star in background
        noise, with ``floor_px`` added in quadrature for what the background
        noise does not explain (the star's own shot noise when no gain was
        given, pixel phase, PSF shape).  On simulated frames the errors divided
        by it have an RMS of 0.7-1.4 per axis from SNR 5 to 100
        (``tests/test_detect_simulated.py``).  It weights the stars in
        :func:`~boresight.solve.lost_in_space.solve_lost_in_space`.
        """
        snr = np.maximum(np.asarray(self.snr, dtype=np.float64), 1e-3)
        return np.hypot(floor_px, np.sqrt(2.0) * self.psf_sigma_px / snr)

    def columns(self) -> dict[str, np.ndarray]:
        """Return the per-star columns by name (for tables, CSV and JSON)."""
        skip = {"defect_x", "defect_y", "noise", "psf_sigma_px"}
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name not in skip}


def check_list_options(max_stars, gain_e_per_adu) -> None:
    """Refuse a ``max_stars`` or ``gain_e_per_adu`` that would make a wrong list silently
    (a negative count slices stars off its end, a gain of 0 is no gain)."""
    if max_stars is not None and (isinstance(max_stars, bool | np.bool_)
                                  or not isinstance(max_stars, int | np.integer)
                                  or max_stars < 1):
        raise InputError(f"max_stars={max_stars!r} must be a whole number of at least 1 "
                         "(None keeps every star)")
    if gain_e_per_adu is not None and not (isinstance(gain_e_per_adu, int | float | np.number)
                                           and np.isfinite(gain_e_per_adu)
                                           and gain_e_per_adu > 0):
        raise InputError(f"gain_e_per_adu={gain_e_per_adu!r} must be a positive number of "
                         "electrons per ADU (None when it is not known)")


def detect_stars(frame, *, threshold_sigma: float = 5.0, psf_sigma_px: float | None = None,
                 defects=None, cell_px: int = 32, max_stars: int | None = None,
                 gain_e_per_adu: float | None = None, threads: int | None = 1) -> StarList:
    """Find the stars of a frame and measure their photocentres.

    Parameters
    ----------
    frame : Frame
        From :func:`~boresight.frames.image.read_frame` or ``frame_from_array``.
    threshold_sigma : float
        Detection threshold in noise sigmas of the smoothed frame.
    psf_sigma_px : float, optional
        Gaussian sigma of the PSF; estimated from the frame when not given.
    defects : DefectMap, optional
        Known defective pixels (and flat field) of this sensor, repaired first.
    cell_px : int
        Background mesh cell, pixels.
    max_stars : int, optional
        Keep only this many of the brightest.
    gain_e_per_adu : float, optional
        Electrons per ADU, to include the stars' own shot noise in ``snr``.
    threads : int, optional
        Threads for the two passes over the frame (the mesh statistics and the
        peak search); None for all cores (at most 8).  The result does not depend
        on it.  One by default: on the 2-core shared machine of the benchmark two
        threads were slower than one (``make bench``).

    Returns
    -------
    StarList
    """
    if not (np.isfinite(threshold_sigma) and threshold_sigma > 0):
        raise InputError(f"threshold_sigma={threshold_sigma!r} must be a positive number")
    check_list_options(max_stars, gain_e_per_adu)
    if psf_sigma_px is not None and not (0.3 <= psf_sigma_px <= 20):
        raise InputError(f"psf_sigma_px={psf_sigma_px!r} must lie in [0.3, 20] pixels")
    image = np.asarray(frame.pixels, dtype=np.float32)
    if defects is not None:
        image = defects.correct(image)
    pool = _Threads.get(threads)
    mesh = _mesh_statistics(image, cell_px, pool)
    peaks, strength = _peaks_above_threshold(image, mesh, threshold_sigma, pool)
    # A lone hot pixel makes a flat 3×3 plateau in the smoothed frame, whose maximum
    # may sit beside it; the raw maximum is the pixel itself.
    py, px = np.divmod(peaks, image.shape[1])
    px, py = _kernels().brightest_nearby(image, px, py)
    # The mesh is extrapolated linearly beyond its outer cells' centres: never below
    # the floor of its cells there.
    background, noise = mesh.at(np.stack([mesh.level, mesh.noise]), px, py)
    noise = np.maximum(noise, 1e-6)
    sigma = psf_sigma_px
    if sigma is None:
        # A first pass with a first guess picks the stars the PSF is measured on.
        keep, is_hot = _apart_and_hot(image, px, py, strength, background, noise, 1.2,
                                      measured=False)
        keep = keep[~is_hot]
        sigma, margin = _psf_core(image, px[keep], py[keep], background[keep], noise[keep],
                                  frame.saturation_level, None)
    keep, is_hot = _apart_and_hot(image, px, py, strength, background, noise, sigma)
    px, py, background, noise = px[keep], py[keep], background[keep], noise[keep]
    defect_x, defect_y = px[is_hot].astype(float), py[is_hot].astype(float)
    px, py, background, noise = px[~is_hot], py[~is_hot], background[~is_hot], noise[~is_hot]
    if psf_sigma_px is not None:  # the margin from the stars, as the estimate gives it
        _, margin = _psf_core(image, px, py, background, noise, frame.saturation_level, sigma)
    stars = _measure(image, px, py, background, noise, sigma, margin, threshold_sigma,
                     frame.saturation_level, gain_e_per_adu,
                     None if defects is None else defects.defective)
    order = np.argsort(-stars["brightness"], kind="stable")
    order = order[_strongest_apart(stars["x"][order], stars["y"][order], None,
                                   max(1.0, sigma))][:max_stars]
    return StarList(**{k: v[order] for k, v in stars.items()}, defect_x=defect_x,
                    defect_y=defect_y, noise=float(_median(mesh.noise)),
                    psf_sigma_px=float(sigma))


_CORES = min(len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
             else os.cpu_count() or 1, 8)


class _Threads:
    """A pool of threads kept between calls, and how many parts to split the work in.

    The compiled kernels release the GIL and numpy's partition does too, so the
    parts run in parallel.
    """

    _pools: dict = {}
    _lock = threading.Lock()

    def __init__(self, parts: int, executor):
        self.parts, self.executor = parts, executor

    @classmethod
    def get(cls, threads: int | None) -> "_Threads":
        if threads is None:
            threads = _CORES
        if not (isinstance(threads, int | np.integer) and threads >= 1):
            raise InputError(f"threads={threads!r} must be a positive whole number")
        threads = int(threads)
        with cls._lock:
            if threads not in cls._pools:
                executor = (None if threads == 1 else
                            ThreadPoolExecutor(threads, thread_name_prefix="boresight-detect"))
                cls._pools[threads] = cls(threads, executor)
            return cls._pools[threads]

    def map(self, task) -> list:
        if self.executor is None:
            return [task(0)]
        return list(self.executor.map(task, range(self.parts)))


def _kernels():
    """The compiled kernels, imported on first use (numba costs 0.5 s to import).

    The first run after installation compiles them, which takes about ten
    seconds; say so rather than seem to hang.
    """
    from boresight.frames import kernels

    if not _kernels.checked:
        _kernels.checked = True
        warn_if_compiling(kernels.measure_stars, "the detection kernels", 10)
    return kernels


_kernels.checked = False


def warn_if_compiling(kernel, what: str, seconds: float) -> None:
    """Log that ``what`` is being compiled when the numba cache holds no build of
    ``kernel`` (a dispatcher compiled with ``cache=True``) yet."""
    folder = getattr(getattr(kernel, "_cache", None), "_cache_path", None)
    if not folder:
        return
    stem = f"{kernel.__module__.rsplit('.', 1)[-1]}.{kernel.__name__}"
    if not any(name.startswith(stem) and name.endswith(".nbi")
               for name in (os.listdir(folder) if os.path.isdir(folder) else ())):
        log.warning("compiling %s (first run only, about %g s)", what, seconds)


def _peaks_above_threshold(image, mesh: "_MeshStatistics", threshold_sigma: float, pool):
    """Flat indices, and 3×3 sums, of the local maxima of the 3×3 sum above background
    + k noise sigmas.

    The threshold is the bilinear interpolation of the mesh (values at cell
    centres, extrapolated over the outer half cells): interpolated along x once
    per mesh row here, blended between two rows per image row in the kernel.
    """
    height, width = image.shape
    level = mesh.level_smooth + threshold_sigma * mesh.noise_smooth
    along_x = mesh.mesh.along_x(level, width)
    rows, row_fraction = pixel_axis(height, mesh.mesh.y_centres)
    find = _kernels().find_peaks
    edges = np.linspace(0, height, pool.parts + 1).astype(int)
    strips = pool.map(lambda k: find(image, along_x, rows, row_fraction, edges[k], edges[k + 1]))
    return np.concatenate([s[0] for s in strips]), np.concatenate([s[1] for s in strips])


@dataclass(frozen=True)
class _MeshStatistics:
    mesh: Mesh
    level: np.ndarray
    noise: np.ndarray
    level_smooth: np.ndarray
    noise_smooth: np.ndarray

    def at(self, values: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return self.mesh.at(values, x, y)


def _mesh_statistics(image: np.ndarray, cell_px: int, pool) -> _MeshStatistics:
    """Background and noise per mesh cell, of the frame and of its 3×3 sum.

    The threshold is set against the noise of the 3×3 sum, measured on the sum
    itself (at the mesh's sample pixels only), so that noise correlated between
    neighbours (debayered colour frames) or far from Gaussian (8-bit frames
    clipped at zero) is taken as it is; the frame's own per-pixel noise is
    measured on the frame.
    """
    mesh = Mesh.for_frame(image.shape, cell_px)
    _kernels()  # says so when they compile
    edges = np.linspace(0, mesh.shape[0], pool.parts + 1).astype(int)
    parts = pool.map(lambda k: cell_statistics(image, mesh, slice(edges[k], edges[k + 1])))
    (_, level_s), (noise, noise_s) = sky_statistics(CellStatistics.joined(parts))
    level_s, noise_s, noise = median3(np.stack([level_s, noise_s, noise]))
    return _MeshStatistics(mesh, level_s / 9.0, noise, level_s, noise_s)


def _median(values: np.ndarray):
    """``np.median`` of a small 1-D array, to the bit (the mean of the two middle values
    for an even count), without its 25-30 µs of overhead."""
    ordered = np.sort(values, axis=None)
    middle = len(ordered) // 2
    # (a + b)·0.5 in the values' own precision is what np.mean of the two gives.
    return ordered[middle] if len(ordered) % 2 else (ordered[middle - 1] + ordered[middle]) * 0.5


def _strongest_apart(x, y, strength, radius_px: float) -> np.ndarray:
    """Indices that keep, of any points closer than ``radius_px``, only the strongest.

    With ``strength`` None the points are taken to be sorted strongest first.
    Returns indices in order of decreasing strength.
    """
    order = np.arange(len(x)) if strength is None else np.argsort(-strength, kind="stable")
    if len(x) < 2:
        return order
    weaker = _kernels().has_stronger_neighbour(np.asarray(x, np.float64)[order],
                                               np.asarray(y, np.float64)[order],
                                               float(radius_px))
    return order[~weaker]


def _apart_and_hot(image, px, py, strength, background, noise, sigma, measured=True):
    """The peaks kept apart from stronger ones (within 2σ + 1 px, a PSF's core), strongest
    first, and which of those are lone hot pixels.

    A star of any PSF puts light into its peak's neighbours; a lone hot pixel does
    not.  The test assumes only that no PSF is sharper than half the sigma given:
    undersampled star trackers (tetra3's camera: sigma 0.7 px) keep their stars.
    With ``measured`` (sigma given or estimated, not the first guess) a peak whose
    neighbours are significantly darker than that sharpest PSF allows is hot too.
    """
    keep = _strongest_apart(px, py, strength, 2.0 * sigma + 1.0)
    sharpest = _sharpest_neighbour_ratio(sigma)
    return keep, _is_hot_pixel(image, px[keep], py[keep], background[keep], noise[keep],
                               sharpest / 3.0, sharpest if measured else 0.0)


def _sharpest_neighbour_ratio(psf_sigma_px: float) -> float:
    """:func:`_neighbour_ratio` of the sharpest PSF taken possible for stars of PSF
    sigma ``psf_sigma_px``: half of it, never below 0.4 px; at most 0.5."""
    return min(_neighbour_ratio(max(0.5 * psf_sigma_px, 0.4)), 0.5)


def _neighbour_ratio(psf_sigma_px: float) -> float:
    """Light in an edge neighbour relative to the peak pixel, for a centred Gaussian PSF."""
    scale = 1.0 / (psf_sigma_px * np.sqrt(2.0))
    centre = erf(0.5 * scale)
    edge = 0.5 * (erf(1.5 * scale) - centre)
    return float(edge / centre)


def _is_hot_pixel(image, x, y, background, noise, limit_ratio: float,
                  star_ratio: float = 0.0) -> np.ndarray:
    """Whether each peak is a lone bright pixel rather than a star.

    A star puts light into the four direct neighbours of its peak pixel (for a
    Gaussian PSF of sigma s, a fraction :func:`_neighbour_ratio(s)` of the peak
    in each); a hot pixel puts none.  A peak whose neighbours' median (a median,
    so that a second hot pixel beside it does not hide it) stays below
    ``limit_ratio`` of the peak, or three sigmas below ``star_ratio`` of it, is hot
    (:func:`~boresight.frames.kernels.lone_peaks`).
    """
    return _kernels().lone_peaks(image, x, y, background, noise, float(limit_ratio),
                                 float(star_ratio))


def _psf_core(image, x, y, background, noise, saturation, sigma):
    """The PSF sigma (estimated when ``sigma`` is None) from the core curvature of up
    to 20 high-SNR unsaturated stars, and the margin of the hot-pixel test.

    Around each star's peak pixel the ``(2h+1)``-row sums of the columns at
    offsets −h, 0, +h are, for a separable PSF, proportional to its profile
    along x at those offsets (likewise along y); for a Gaussian of sigma s,
    ``ln S₋ₕ + ln Sₕ − 2 ln S₀ = −h²/s²`` whatever the sub-pixel phase.  Pixel
    integration makes it s² + 1/12 (to 0.01 px for s ≥ 0.5 at any phase), which
    is removed at the end.  It measures the core: real PSFs have wider wings
    than a Gaussian (the windowed second moments grew from 0.7 to 2.2 px with the
    window on the openstartracker frames, whose cores are 0.5-0.6 px), and the
    core is what the merge radius, the hot-pixel test and the centroid window
    need.  Only three sums near the peak enter, so the background's residual
    structure barely does.  The step h follows the PSF (h ≈ s, the most
    sensitive).  Without three usable stars the first guess, 1.2 px, stands.

    The margin is how far the sharpest tenth of these stars stand above what the
    sigma predicts from a pixel's neighbours (at least 5 %, 25 % without stars):
    the hot-pixel test of :func:`~boresight.frames.kernels.measure_stars` flags a
    pixel only beyond it, so that real stars sharper than the median keep their
    cores, and a weak hot pixel on the slope of a star is still found where the
    stars agree with each other (simulated frames).
    """
    estimate = None if sigma is None else float(np.sqrt(sigma**2 + PIXEL_VARIANCE))
    if len(x) == 0:
        return (1.2 if sigma is None else sigma), 0.25
    peak_snr = (image[y, x] - background) / noise
    chosen = np.flatnonzero(peak_snr > 10)
    chosen = chosen[np.argsort(-peak_snr[chosen], kind="stable")][:60]
    x, y, background = x[chosen], y[chosen], background[chosen]
    step = 1 if estimate is None else max(1, int(round(estimate)))
    curvature = np.zeros(0)
    for _ in range(4):
        if step > 1:  # one peak per star: noise makes several in a wide core
            apart = _strongest_apart(x, y, None, 2.0 * step + 1.0)
            x, y, background = x[apart], y[apart], background[apart]
        curvature = _core_curvature(image, x, y, background, step, saturation)
        if len(curvature) < 3 or sigma is not None:
            break
        estimate = step / np.sqrt(-_median(curvature))
        wanted = max(1, int(round(estimate)))
        if wanted == step:
            break
        step = wanted
    if estimate is None:
        return 1.2, 0.25
    if sigma is None:
        sigma = float(np.clip(np.sqrt(max(estimate**2 - PIXEL_VARIANCE, 0.09)), 0.4, 10.0))
    if len(curvature) < 3:
        return sigma, 0.25
    sharpest = -np.sort(curvature)[len(curvature) // 10] / step**2  # the 10th percentile
    margin = np.expm1(0.5 * (sharpest - 1.0 / (sigma**2 + PIXEL_VARIANCE)))
    return sigma, float(np.clip(margin, 0.05, 1.0))


def _core_curvature(image, x, y, background, step, saturation) -> np.ndarray:
    """``ln S₋ₕ + ln Sₕ − 2 ln S₀`` along x and y of up to 20 unsaturated stars whose
    three sums are positive and peaked (see :func:`_psf_core`)."""
    height, width = image.shape
    inside = (x >= step) & (x < width - step) & (y >= step) & (y < height - step)
    x, y, background = x[inside], y[inside], background[inside]
    offsets = np.arange(-step, step + 1)
    stamps = image[(y[:, None] + offsets)[:, :, None], (x[:, None] + offsets)[:, None, :]]
    usable = ~(stamps >= saturation).any(axis=(1, 2))
    stamps = stamps[usable][:20].astype(np.float64) - background[usable][:20, None, None]
    values = []
    for sums in (stamps.sum(axis=1), stamps.sum(axis=2)):  # along x, along y
        low, centre, high = sums[:, 0], sums[:, step], sums[:, -1]
        good = (low > 0) & (high > 0) & (centre > np.maximum(low, high))
        values.append(np.log(low[good]) + np.log(high[good]) - 2.0 * np.log(centre[good]))
    return np.concatenate(values)


def _measure(image, px, py, background, noise, sigma, margin, threshold_sigma, saturation,
             gain, known_bad=None):
    kernels = _kernels()
    window = max(sigma, MIN_WINDOW_PX)
    radius = stamp_radius(window)
    x, y, brightness, peak, size, saturated = kernels.measure_stars(
        image, px.astype(np.int64), py.astype(np.int64), background.astype(np.float64),
        noise.astype(np.float64),
        np.zeros((0, 0), np.bool_) if known_bad is None else known_bad,
        radius, window, 1.0 - _neighbour_ratio(sigma) + 0.15,
        1.0 / (sigma**2 + PIXEL_VARIANCE), float(margin), float(threshold_sigma),
        float(saturation), 3.0 * sigma, 8, 3e-4)
    area = np.pi * (3.0 * sigma) ** 2
    variance = noise**2 * min(area, 4 * np.pi * sigma**2)
    if gain:
        variance = variance + np.clip(brightness, 0, None) / gain
    snr = brightness / np.sqrt(np.maximum(variance, 1e-12))
    return {"x": x, "y": y, "brightness": brightness.astype(np.float32),
            "peak": peak.astype(np.float32), "size_px": size, "is_saturated": saturated,
            "snr": snr, "background": background}
