"""Sub-pixel photocentres: the Gaussian-windowed centroid, on stamps of many stars at once.

The estimator is the iterative windowed centroid of SExtractor's XWIN/YWIN
(Bertin 2009, SExtractor documentation §"Windowed positional parameters"):

    x_{k+1} = x_k + 2 Σ w_i I_i (x_i − x_k) / Σ w_i I_i,   w_i = exp(−r_i² / 2σ_w²)

with ``I`` the background-subtracted pixels and ``σ_w`` the PSF's Gaussian sigma.
Why this and not a plain intensity-weighted centroid or a PSF fit: the plain
centroid weighs the noisy wings as much as the core, and its error grows with
the aperture; a full PSF fit is optimal but costs an iterative least-squares
solve per star.  The Gaussian window gives almost the precision of a PSF fit
(for a Gaussian PSF it is the matched filter) at the cost of a few weighted
sums, it is unbiased for any symmetric PSF, and it vectorises across stars.
"""

import numpy as np

STAMP_RADIUS_SIGMAS = 3.0
"""Half-size of a stamp, in PSF sigmas (at least 2 pixels)."""


def stamp_radius(psf_sigma_px: float) -> int:
    """Return the half-size in pixels of the stamps used for a PSF of this sigma."""
    return max(2, int(np.ceil(STAMP_RADIUS_SIGMAS * psf_sigma_px)))


def windowed_centroids(stamps: np.ndarray, weight_mask: np.ndarray, psf_sigma_px: float,
                       iterations: int = 8, tolerance_px: float = 3e-4):
    """Return windowed centroids (dx, dy) of stamps, relative to their centre pixels.

    Parameters
    ----------
    stamps : numpy.ndarray
        ``(n, m, m)`` background-subtracted pixels, ``m = 2r + 1``.
    weight_mask : numpy.ndarray
        ``(n, m, m)`` bool: pixels that may be used.  The others (outside the
        frame, defective) are reconstructed during the first iterations from the
        pixel opposite them through the current centroid, by Keys cubic
        interpolation: a PSF is symmetric about its centre, so a star cut by the
        frame edge or sitting on a defect keeps an unbiased centroid (bilinear
        interpolation there moved centroids by up to 0.03 px; cubic, under 0.01).
    psf_sigma_px : float
        Window sigma; the PSF's.
    iterations, tolerance_px
        At most this many steps; stop when a step is smaller.

    Returns
    -------
    dx, dy : numpy.ndarray
        Offsets from the centre pixel, pixels.  Where the window wanders off the
        stamp or the weighted flux is not positive, the first-moment centroid of
        the positive pixels is returned instead.  (More iterations or a tighter
        tolerance let the windows of noise-floor detections wander off their stars:
        on the openstartracker frames they lost reference stars.)

    Examples
    --------
    >>> grid = np.arange(-6, 7)
    >>> star = np.exp(-((grid[:, None] - 0.3) ** 2 + (grid[None, :] + 0.2) ** 2) / 4.5)
    >>> dx, dy = windowed_centroids(star[None], np.ones((1, 13, 13), bool), 1.5)
    >>> round(float(dx[0]), 3), round(float(dy[0]), 3)
    (-0.2, 0.3)
    """
    from boresight.frames.kernels import windowed_centroids as kernel

    radius = stamps.shape[1] // 2
    return kernel(np.ascontiguousarray(stamps, dtype=np.float32),
                  np.ascontiguousarray(weight_mask, dtype=np.bool_), float(psf_sigma_px),
                  int(iterations), float(tolerance_px), radius - 0.5)
