"""Single-pass star detection, for tracking at high frame rates.

:func:`~boresight.frames.detect.detect_stars` measures each star with a
Gaussian-windowed centroid, the best photocentre background noise allows; this
module trades some of that precision for speed.  Every pixel is read once:

1. Defects known from a map are repaired first and the flat field divided out
   (as in :mod:`boresight.frames.detect`).
2. The background and the noise come from a coarse mesh (64-pixel cells by
   default): the median and 1.4826·MAD of every second pixel of every sixteenth
   row of each cell (128 samples; clipped where the sky is crowded), median-filtered
   3×3 across cells and interpolated bilinearly (:mod:`boresight.frames.background`).
3. One sweep flags the pixels above background + ``pixel_sigma`` noise sigmas
   (3 by default) and groups them into 8-connected regions
   (:mod:`boresight.frames.regions`).
4. A region is a star when the 3×3 sum around its highest pixel stands
   ``threshold_sigma`` noise sigmas of that sum above the background (the test
   :func:`detect_stars` makes on every pixel, made here on each region's peak
   only); one whose highest pixel stands alone — its four
   neighbours carry far less light than the sharpest PSF spreads there — is a
   hot pixel and is reported among the defects, never as a star.  The test is
   made first for any PSF (sigma 0.4 px and up), then again with the PSF sigma
   the brightest regions' second moments give, as in :mod:`~boresight.frames.detect`
   (and, for a region of one pixel, a faint star whose neighbours all fell below
   the threshold, with that PSF and not a sharper one).
5. The photocentre is the region's centre of light (background subtracted).

A per-pixel threshold needs noise close to Gaussian and independent between pixels.
Where the background samples show a skewed upper tail, or the noise lights far more
pixels than Gaussian noise would (clipped or debayered frames), the frame is handed
to :func:`detect_stars`, whose threshold is set on a smoothed frame against that
frame's own noise.

The centre of light of a region cut at a threshold leans towards the star's core
when the star is faint; on simulated frames its RMS error is about 25 % larger than
the windowed centroid's for bright stars and 14-100 % larger at SNR 10 (PSF sigma
0.7-1.5 px; ``bench/bench_detect.py``, README).  Use :func:`detect_stars` for
calibration.
"""

import logging

import numpy as np
from scipy.special import erfc

from boresight.errors import InputError
from boresight.frames.background import CROWDED_EXCESS, Mesh, pixel_axis, robust_statistics
from boresight.frames.detect import (
    PIXEL_VARIANCE,
    StarList,
    _kernels,
    _median,
    _neighbour_ratio,
    check_list_options,
    detect_stars,
    warn_if_compiling,
)

log = logging.getLogger(__name__)

SKEWED_TAIL = 0.10
"""Frames with more of their background samples 2 sigmas above their cell's median
are handed to :func:`detect_stars` before the pass: Gaussian noise puts 2.3 % there,
and the stars of the richest simulated fields 2-3 % more; the openstartracker frames,
whose 8-bit noise is clipped at zero, put 13-14 %."""

NOISE_EXCESS = 4.0
"""Frames whose noise lights over this many times the pixels Gaussian noise would
(those in no region that counts as a star) are handed to :func:`detect_stars`: their
noise is skewed, clipped or correlated between pixels, which a per-pixel threshold
cannot take (the openstartracker frames: 13 % of their pixels above 3σ, against
0.13 % for Gaussian noise)."""

LIT_FRACTION = 1 / 16
"""The most pixels the pass keeps (or twice NOISE_EXCESS times the share Gaussian
noise lights, whichever is more); a frame with more is handed over at once."""

ROW_STEP, COLUMN_STEP = 16, 2
"""The mesh samples every 16th row and every second pixel of it: 128 samples in a
64-pixel cell, read from a sixteenth of the rows (a frame fresh from the camera is
not in the cache, and every fourth pixel of every fourth row had cost as much as a
quarter of the frame's pass)."""

FIRST_ROOM = 16384
"""Lit pixels the pass first makes room for: arrays of 64 kB, which the allocator
hands out at once; ``capacity``'s take a fresh mapping of memory, a few tens of µs,
and are made only when this was not enough."""

SHARPEST_PSF_PX = 0.4
"""No star's PSF is taken to be sharper than this Gaussian sigma (the hot-pixel test)."""

HOT_RATIO = _neighbour_ratio(SHARPEST_PSF_PX) / 3.0
"""A peak whose direct neighbours hold less than this share of it is a hot pixel (a
third of what the sharpest PSF puts there, as :mod:`boresight.frames.detect`'s first
pass tests)."""

MOMENT_STARS = 20
"""The PSF sigma is the median over up to this many of the brightest unsaturated
regions of at least nine pixels of their second moments (cut at the threshold, so a
little low for faint stars), the pixel's own 1/12 px² removed."""

DEFAULT_PSF_PX = 1.2
"""The PSF sigma taken without three such regions (as :func:`detect_stars` takes it)."""


def detect_stars_fast(frame, *, threshold_sigma: float = 5.0, pixel_sigma: float = 3.0,
                      defects=None, cell_px: int = 64, max_stars: int | None = None,
                      gain_e_per_adu: float | None = None) -> StarList:
    """Find the stars of a frame in one pass over its pixels.

    Parameters
    ----------
    frame : Frame
        From :func:`~boresight.frames.image.read_frame` or ``frame_from_array``.
    threshold_sigma : float
        A region is a star when the 3×3 sum around its highest pixel is this many
        noise sigmas of that sum above the background.
    pixel_sigma : float
        Pixels above the background by this many noise sigmas make the regions.
    defects : DefectMap, optional
        Known defective pixels (and flat field) of this sensor, repaired first.
    cell_px : int
        Background mesh cell, pixels (a multiple of 16, at least 16).
    max_stars : int, optional
        Keep only this many of the brightest.
    gain_e_per_adu : float, optional
        Electrons per ADU, to include the stars' own shot noise in ``snr``.

    Returns
    -------
    StarList
        As :func:`~boresight.frames.detect.detect_stars` gives it: x, y the centre
        of light of each region; ``brightness`` its background-subtracted sum (the
        paper's Bri over the region); ``size_px`` its pixel count; ``snr`` the
        brightness over its noise; ``psf_sigma_px`` from the second moments of the
        brightest unsaturated regions (1.2 px when fewer than three).

    Examples
    --------
    >>> from boresight.frames.image import frame_from_array
    >>> y, x = np.mgrid[0:128, 0:128]
    >>> star = 1000 * np.exp(-((x - 60.3) ** 2 + (y - 70.8) ** 2) / (2 * 1.2**2))
    >>> noise = np.random.default_rng(1).normal(0, 5, x.shape)
    >>> stars = detect_stars_fast(frame_from_array((100 + star + noise).astype(np.float32)))
    >>> round(float(stars.x[0]), 1), round(float(stars.y[0]), 1)
    (60.3, 70.8)
    """
    for name, value in (("threshold_sigma", threshold_sigma), ("pixel_sigma", pixel_sigma)):
        if not (np.isfinite(value) and value > 0):
            raise InputError(f"{name}={value!r} must be a positive number")
    check_list_options(max_stars, gain_e_per_adu)
    image = np.ascontiguousarray(frame.pixels, dtype=np.float32)
    if defects is not None:
        image = defects.correct(image)
    height, width = image.shape
    mesh = Mesh.for_frame(image.shape, cell_px, ROW_STEP, COLUMN_STEP)
    regions = _regions()
    samples, boxes = regions.mesh_samples(image, mesh.rows, mesh.columns)
    samples.sort(axis=-1)
    boxes.sort(axis=-1)
    level, noise, is_flat, tail, box_factor = regions.cell_background(samples, boxes, 2.0,
                                                                     CROWDED_EXCESS)
    if is_flat:  # quantised or noiseless: the MAD is 0 somewhere; never crowded
        level, noise = robust_statistics(samples)
        box_factor = max(float(_median(robust_statistics(boxes)[1] / (3.0 * noise))), 1.0)
        tail = regions.upper_tail(samples, level, noise, 2.0)
    if tail > SKEWED_TAIL:
        log.info("%s: %.0f %% of the background samples lie 2 sigmas above their cell's "
                 "median; detect_stars takes over", frame.source, 100 * tail)
        return _windowed(frame, threshold_sigma, defects, max_stars, gain_e_per_adu)
    expected = image.size * 0.5 * erfc(pixel_sigma / np.sqrt(2))  # lit by Gaussian noise
    capacity = max(int(image.size * LIT_FRACTION), int(2 * NOISE_EXCESS * expected), 1024)
    status, *columns, psf_sigma, typical = regions.find_stars(
        image, level, noise, *pixel_axis(width, mesh.x_centres),
        *pixel_axis(height, mesh.y_centres), float(pixel_sigma), float(threshold_sigma),
        float(box_factor), FIRST_ROOM, capacity, NOISE_EXCESS * expected + 100, HOT_RATIO,
        float(frame.saturation_level), float(gain_e_per_adu or 0.0),
        -1 if max_stars is None else int(max_stars), SHARPEST_PSF_PX, PIXEL_VARIANCE,
        MOMENT_STARS, DEFAULT_PSF_PX)
    if status:
        log.info("%s: the noise puts far more pixels above %g sigmas than Gaussian noise "
                 "would; detect_stars takes over", frame.source, pixel_sigma)
        return _windowed(frame, threshold_sigma, defects, max_stars, gain_e_per_adu)
    x, y, light, n, peak, background, snr, saturated, defect_x, defect_y = columns
    return StarList(x=x, y=y, brightness=light.astype(np.float32),
                    peak=peak.astype(np.float32), size_px=n.astype(np.int64),
                    is_saturated=saturated, snr=snr, background=background,
                    defect_x=defect_x, defect_y=defect_y, noise=float(typical),
                    psf_sigma_px=float(psf_sigma))


def _windowed(frame, threshold_sigma, defects, max_stars, gain_e_per_adu) -> StarList:
    return detect_stars(frame, threshold_sigma=threshold_sigma, defects=defects,
                        max_stars=max_stars, gain_e_per_adu=gain_e_per_adu)


def _regions():
    """The compiled region kernels, imported on first use (numba costs 0.5 s to import);
    says so when they compile (the first run after installation)."""
    _kernels()  # says so when the detection kernels compile
    from boresight.frames import regions

    if not _regions.checked:
        _regions.checked = True
        warn_if_compiling(regions.find_stars, "the single-pass detection kernels", 15)
    return regions


_regions.checked = False
