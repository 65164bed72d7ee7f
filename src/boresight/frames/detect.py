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
   from the brighter stars.
"""

from dataclasses import dataclass, fields

import numpy as np
from scipy.special import erf

from boresight.errors import InputError
from boresight.frames.background import (
    MAD_TO_SIGMA,
    _interpolate,
    _median3,
)
from boresight.frames.centroid import cut_stamps, stamp_radius, windowed_centroids

PIXEL_VARIANCE = 1.0 / 12.0
"""Variance (px²) that integration over a square pixel adds to a PSF."""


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

    def columns(self) -> dict[str, np.ndarray]:
        """Return the per-star columns by name (for tables, CSV and JSON)."""
        skip = {"defect_x", "defect_y", "noise", "psf_sigma_px"}
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name not in skip}


def detect_stars(frame, *, threshold_sigma: float = 5.0, psf_sigma_px: float | None = None,
                 defects=None, cell_px: int = 32, max_stars: int | None = None,
                 gain_e_per_adu: float | None = None) -> StarList:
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

    Returns
    -------
    StarList
    """
    if not (np.isfinite(threshold_sigma) and threshold_sigma > 0):
        raise InputError(f"threshold_sigma={threshold_sigma!r} must be a positive number")
    if psf_sigma_px is not None and not (0.3 <= psf_sigma_px <= 20):
        raise InputError(f"psf_sigma_px={psf_sigma_px!r} must lie in [0.3, 20] pixels")
    image = frame.pixels
    if defects is not None:
        image = defects.correct(image)
    smooth = _box3(image)
    mesh = _mesh_statistics(image, smooth, cell_px)
    threshold = _interpolate(mesh.level_smooth + threshold_sigma * mesh.noise_smooth,
                             image.shape, cell_px)
    peaks = _peaks(smooth, np.flatnonzero(smooth > threshold))
    width = image.shape[1]
    py, px = np.divmod(peaks, width)
    background = mesh.at(mesh.level, px, py)
    noise = mesh.at(mesh.noise, px, py)
    sigma = 1.2 if psf_sigma_px is None else psf_sigma_px
    px, py, background, noise = _merge_close(px, py, smooth.ravel()[peaks], background, noise,
                                             2.0 * sigma + 1.0)
    is_hot = _is_hot_pixel(image, px, py, background, noise, sigma)
    defect_x, defect_y = px[is_hot].astype(float), py[is_hot].astype(float)
    px, py, background, noise = px[~is_hot], py[~is_hot], background[~is_hot], noise[~is_hot]
    if psf_sigma_px is None:
        sigma = _estimate_psf_sigma(image, px, py, background, frame.saturation_level, sigma)
    stars = _measure(image, px, py, background, noise, sigma, threshold_sigma,
                     frame.saturation_level, gain_e_per_adu)
    order = np.argsort(-stars["brightness"], kind="stable")[:max_stars]
    return StarList(**{k: v[order] for k, v in stars.items()}, defect_x=defect_x,
                    defect_y=defect_y, noise=float(np.median(mesh.noise)),
                    psf_sigma_px=float(sigma))


@dataclass(frozen=True)
class _Mesh:
    level: np.ndarray
    noise: np.ndarray
    level_smooth: np.ndarray
    noise_smooth: np.ndarray
    cell_px: int

    def at(self, mesh: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bilinear value of a mesh at pixels (x, y)."""
        fx = np.clip((x + 0.5) / self.cell_px - 0.5, 0, mesh.shape[1] - 1)
        fy = np.clip((y + 0.5) / self.cell_px - 0.5, 0, mesh.shape[0] - 1)
        x0 = np.minimum(fx.astype(int), mesh.shape[1] - 2) if mesh.shape[1] > 1 else 0 * fx.astype(int)
        y0 = np.minimum(fy.astype(int), mesh.shape[0] - 2) if mesh.shape[0] > 1 else 0 * fy.astype(int)
        tx = np.clip(fx - x0, 0, 1) if mesh.shape[1] > 1 else 0.0
        ty = np.clip(fy - y0, 0, 1) if mesh.shape[0] > 1 else 0.0
        x1 = np.minimum(x0 + 1, mesh.shape[1] - 1)
        y1 = np.minimum(y0 + 1, mesh.shape[0] - 1)
        top = mesh[y0, x0] * (1 - tx) + mesh[y0, x1] * tx
        bottom = mesh[y1, x0] * (1 - tx) + mesh[y1, x1] * tx
        return (top * (1 - ty) + bottom * ty).astype(np.float64)


def _mesh_statistics(image: np.ndarray, smooth: np.ndarray, cell_px: int) -> _Mesh:
    """Median and robust sigma per mesh cell, of the frame and of its 3×3 mean."""
    if cell_px < 8 or cell_px % 2:
        raise InputError(f"cell_px={cell_px!r} must be an even number of at least 8 pixels")
    level, noise = _cell_statistics(image, cell_px)
    level_s, noise_s = _cell_statistics(smooth, cell_px)
    return _Mesh(_median3(level), _median3(noise), _median3(level_s), _median3(noise_s), cell_px)


def _cell_statistics(values: np.ndarray, cell_px: int) -> tuple[np.ndarray, np.ndarray]:
    """Median and 1.4826·MAD of every second pixel of each cell (edge cells padded)."""
    sample = values[::2, ::2]
    per = cell_px // 2
    ny, nx = -(-sample.shape[0] // per), -(-sample.shape[1] // per)
    pad = ((0, ny * per - sample.shape[0]), (0, nx * per - sample.shape[1]))
    if pad[0][1] or pad[1][1]:
        sample = np.pad(sample, pad, mode="reflect" if min(sample.shape) > per else "edge")
    cells = sample.reshape(ny, per, nx, per).transpose(0, 2, 1, 3).reshape(ny, nx, -1)
    middle = cells.shape[2] // 2
    median = np.partition(cells, middle, axis=2)[..., middle]
    deviation = np.abs(cells - median[..., None])
    mad = np.partition(deviation, middle, axis=2)[..., middle]
    # Quantised frames (8-bit, few counts) can have MAD 0: fall back to the std.
    sigma = np.where(mad > 0, MAD_TO_SIGMA * mad, cells.std(axis=2))
    return median.astype(np.float32), np.maximum(sigma, 1e-6).astype(np.float32)


def _box3(image: np.ndarray) -> np.ndarray:
    """Mean over each pixel's 3×3 neighbourhood (edges: the neighbours that exist)."""
    rows = image.copy()
    rows[1:] += image[:-1]
    rows[:-1] += image[1:]
    out = rows.copy()
    out[:, 1:] += rows[:, :-1]
    out[:, :-1] += rows[:, 1:]
    count = np.full(image.shape[0], 3.0, dtype=np.float32)
    count[[0, -1]] = 2.0
    count_x = np.full(image.shape[1], 3.0, dtype=np.float32)
    count_x[[0, -1]] = 2.0
    out /= count[:, None] * count_x[None, :]
    return out


_NEIGHBOURS = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


def _peaks(smooth: np.ndarray, candidates: np.ndarray) -> np.ndarray:
    """Candidates that are local maxima of the smoothed frame (ties: the first in raster order)."""
    height, width = smooth.shape
    flat = smooth.ravel()
    y, x = np.divmod(candidates, width)
    value = flat[candidates]
    is_peak = np.ones(len(candidates), dtype=bool)
    for dy, dx in _NEIGHBOURS:
        ny, nx = np.clip(y + dy, 0, height - 1), np.clip(x + dx, 0, width - 1)
        neighbour = ny * width + nx
        other = flat[neighbour]
        earlier = neighbour < candidates
        is_peak &= (value > other) | ((value == other) & ~earlier) | (neighbour == candidates)
    return candidates[is_peak]


def _merge_close(x, y, strength, background, noise, radius_px: float):
    """Drop peaks within ``radius_px`` of a stronger one (one star, several maxima)."""
    if len(x) < 2:
        return x, y, background, noise
    from scipy.spatial import cKDTree

    order = np.argsort(-strength, kind="stable")
    x, y, background, noise = x[order], y[order], background[order], noise[order]
    pairs = cKDTree(np.column_stack([x, y])).query_pairs(radius_px, output_type="ndarray")
    keep = np.ones(len(x), dtype=bool)
    keep[np.max(pairs, axis=1)] = False if len(pairs) else keep[:0]
    return x[keep], y[keep], background[keep], noise[keep]


def _neighbour_ratio(psf_sigma_px: float) -> float:
    """Light in an edge neighbour relative to the peak pixel, for a centred Gaussian PSF."""
    scale = 1.0 / (psf_sigma_px * np.sqrt(2.0))
    centre = erf(0.5 * scale)
    edge = 0.5 * (erf(1.5 * scale) - centre)
    return float(edge / centre)


def _is_hot_pixel(image, x, y, background, noise, sigma) -> np.ndarray:
    """Whether each peak is a lone bright pixel rather than a star of PSF sigma ``sigma``."""
    height, width = image.shape
    peak = image[y, x] - background
    around = [image[np.clip(y + dy, 0, height - 1), np.clip(x + dx, 0, width - 1)]
              for dy, dx in ((-1, 0), (1, 0), (0, -1), (0, 1))]
    neighbours = np.mean(around, axis=0) - background
    # A star puts at least a third of what a centred PSF of half the sigma would
    # (sharper than any real PSF) into its neighbours; a hot pixel puts noise there.
    expected = min(_neighbour_ratio(max(0.5 * sigma, 0.4)), 0.5) / 3.0
    return (neighbours < expected * peak) & (neighbours < peak - 3.0 * noise)


def _estimate_psf_sigma(image, x, y, background, saturation, first_guess) -> float:
    """PSF sigma from the windowed second moments of up to 30 bright unsaturated stars."""
    if len(x) == 0:
        return first_guess
    radius = stamp_radius(2.5)
    stamps, inside = cut_stamps(image, x, y, radius)
    saturated = (np.where(inside, stamps, 0) >= saturation).any(axis=(1, 2))
    stamps = stamps - background[:, None, None].astype(np.float32)
    flux = np.where(inside, stamps, 0).sum(axis=(1, 2))
    usable = np.flatnonzero(~saturated & (flux > 0))
    usable = usable[np.argsort(-flux[usable])][:30]
    if len(usable) < 3:
        return first_guess
    window = 2.0
    grid = np.arange(2 * radius + 1) - radius
    dx, dy = windowed_centroids(stamps[usable], inside[usable], window)
    gx, gy = grid[None, :] - dx[:, None], grid[None, :] - dy[:, None]
    w = np.exp(-(gy[:, :, None] ** 2 + gx[:, None, :] ** 2) / (2 * window**2))
    weighted = np.where(inside[usable], stamps[usable], 0) * w
    total = weighted.sum(axis=(1, 2))
    second = (weighted * (gy[:, :, None] ** 2 + gx[:, None, :] ** 2)).sum(axis=(1, 2)) / (
        2 * total)
    second = second[(total > 0) & (second > 0) & (second < 0.95 * window**2)]
    if len(second) < 3:
        return first_guess
    # For a Gaussian PSF of variance s² seen through a Gaussian window of variance
    # w²: the windowed variance is s²w²/(s² + w²).  Pixels add 1/12 px².
    variance = np.median(second) * window**2 / (window**2 - np.median(second))
    return float(np.clip(np.sqrt(max(variance - PIXEL_VARIANCE, 0.09)), 0.4, 10.0))


def _measure(image, px, py, background, noise, sigma, threshold_sigma, saturation, gain):
    radius = stamp_radius(sigma)
    stamps, inside = cut_stamps(image, px, py, radius)
    saturated = (np.where(inside, stamps, -np.inf) >= saturation).any(axis=(1, 2))
    stamps = stamps - background[:, None, None].astype(np.float32)
    stamps, usable = _repair_stamps(stamps, inside, noise, sigma)
    dx, dy = windowed_centroids(stamps, usable, sigma)
    grid = np.arange(2 * radius + 1) - radius
    r2 = (grid[None, :, None] - dy[:, None, None]) ** 2 + (grid[None, None, :] - dx[:, None, None]) ** 2
    aperture = usable & (r2 <= (STAMP_RADIUS := 3.0 * sigma) ** 2)
    brightness = np.where(aperture, stamps, 0).sum(axis=(1, 2))
    peak = np.where(usable, stamps, -np.inf).max(axis=(1, 2))
    size = (usable & (stamps > threshold_sigma * noise[:, None, None])).sum(axis=(1, 2))
    area = np.maximum(aperture.sum(axis=(1, 2)), 1)
    variance = noise**2 * np.minimum(area, 4 * np.pi * sigma**2)
    if gain:
        variance = variance + np.clip(brightness, 0, None) / gain
    snr = brightness / np.sqrt(np.maximum(variance, 1e-12))
    del STAMP_RADIUS
    return {"x": px + dx, "y": py + dy, "brightness": brightness, "peak": peak,
            "size_px": size, "is_saturated": saturated, "snr": snr, "background": background}


def _repair_stamps(stamps, inside, noise, sigma):
    """Replace pixels that no PSF of this sigma could make (hot or cold) by their neighbours."""
    padded = np.pad(np.where(inside, stamps, np.nan), ((0, 0), (1, 1), (1, 1)),
                    constant_values=np.nan)
    neighbours = np.stack([padded[:, :-2, 1:-1], padded[:, 2:, 1:-1],
                           padded[:, 1:-1, :-2], padded[:, 1:-1, 2:]])
    mean4 = np.nanmean(neighbours, axis=0) if np.isnan(neighbours).any() else neighbours.mean(0)
    allowed = 1.0 - _neighbour_ratio(sigma) + 0.15
    level = 5.0 * noise[:, None, None]
    excess = stamps - mean4
    hot = excess > allowed * np.clip(stamps, 0, None) + level
    cold = excess < -(0.5 * np.clip(mean4, 0, None) + level)
    bad = (hot | cold) & inside & np.isfinite(mean4)
    repaired = np.where(bad, mean4, stamps)
    return np.where(inside, repaired, 0.0).astype(np.float32), inside
