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


def cut_stamps(image: np.ndarray, x0: np.ndarray, y0: np.ndarray, radius: int):
    """Return stamps ``(n, 2r+1, 2r+1)`` centred on integer pixels, and an in-frame mask.

    Pixels outside the frame are 0 with ``inside`` False.
    """
    offsets = np.arange(-radius, radius + 1)
    rows = y0[:, None] + offsets[None, :]
    cols = x0[:, None] + offsets[None, :]
    inside = ((rows >= 0) & (rows < image.shape[0]))[:, :, None] & (
        (cols >= 0) & (cols < image.shape[1]))[:, None, :]
    stamps = image[np.minimum(np.maximum(rows, 0), image.shape[0] - 1)[:, :, None],
                   np.minimum(np.maximum(cols, 0), image.shape[1] - 1)[:, None, :]]
    return np.where(inside, stamps, 0.0).astype(np.float32), inside


def windowed_centroids(stamps: np.ndarray, weight_mask: np.ndarray, psf_sigma_px: float,
                       iterations: int = 8, tolerance_px: float = 3e-4):
    """Return windowed centroids (dx, dy) of stamps, relative to their centre pixels.

    Parameters
    ----------
    stamps : numpy.ndarray
        ``(n, m, m)`` background-subtracted pixels, ``m = 2r + 1``.
    weight_mask : numpy.ndarray
        ``(n, m, m)`` bool: pixels that may be used.  The others (outside the
        frame, defective) are reconstructed at every iteration from the pixel
        opposite them through the current centroid, by bilinear interpolation:
        a PSF is symmetric about its centre, so a star cut by the frame edge or
        sitting on a defect keeps an unbiased centroid.
    psf_sigma_px : float
        Window sigma; the PSF's.

    Returns
    -------
    dx, dy : numpy.ndarray
        Offsets from the centre pixel, pixels.  Where the window wanders off the
        stamp or the weighted flux is not positive, the first-moment centroid
        of the positive pixels is returned instead.
    """
    n, m, _ = stamps.shape
    radius = m // 2
    grid = np.arange(m, dtype=np.float32) - radius
    values = np.where(weight_mask, stamps, 0.0).astype(np.float32)
    missing = np.nonzero(~weight_mask)
    positive = np.clip(values, 0, None)
    total = positive.sum(axis=(1, 2))
    safe = np.where(total > 0, total, 1.0)
    x = np.where(total > 0, (positive.sum(axis=1) * grid).sum(axis=1) / safe, 0.0)
    y = np.where(total > 0, (positive.sum(axis=2) * grid).sum(axis=1) / safe, 0.0)
    fallback_x, fallback_y = x.copy(), y.copy()
    inverse = 1.0 / (2.0 * psf_sigma_px**2)
    active = np.ones(n, dtype=bool)
    for iteration in range(iterations):
        # The fill follows the centroid; after a few steps it no longer moves.
        if len(missing[0]) and iteration < 4:
            _mirror_fill(values, stamps, weight_mask, missing, x, y, radius)
        gx = grid[None, :] - x[:, None]
        gy = grid[None, :] - y[:, None]
        wx, wy = np.exp(-gx * gx * inverse), np.exp(-gy * gy * inverse)
        weighted = values * wy[:, :, None] * wx[:, None, :]
        flux = weighted.sum(axis=(1, 2))
        ok = flux > 0
        safe_flux = np.where(ok, flux, 1.0)
        step_x = 2.0 * (weighted.sum(axis=1) * gx).sum(axis=1) / safe_flux
        step_y = 2.0 * (weighted.sum(axis=2) * gy).sum(axis=1) / safe_flux
        step_x, step_y = np.where(active & ok, step_x, 0.0), np.where(active & ok, step_y, 0.0)
        x, y = x + step_x, y + step_y
        active &= ok & (np.abs(step_x) + np.abs(step_y) > tolerance_px)
        if not active.any():
            break
    lost = (np.abs(x) > radius - 0.5) | (np.abs(y) > radius - 0.5) | ~np.isfinite(x + y)
    return np.where(lost, fallback_x, x), np.where(lost, fallback_y, y)


def _mirror_fill(values, stamps, usable, missing, x, y, radius) -> None:
    """Set each unusable pixel to the value at its mirror image through (x, y).

    The value there is interpolated with Keys' cubic convolution (a = −1/2) from
    the 4×4 pixels around it — a PSF core is curved enough that bilinear
    interpolation would move a centroid by a few hundredths of a pixel.  Where
    one of those pixels is itself unusable, its current reconstruction is used
    (the iterations of the centroid converge on a consistent fill); near the
    stamp's edge the usable pixels of the 2×2 are interpolated bilinearly.
    """
    star, row, col = missing
    m = values.shape[1]
    mirror_col = 2.0 * (x[star] + radius) - col
    mirror_row = 2.0 * (y[star] + radius) - row
    c0 = np.floor(mirror_col).astype(np.intp)
    r0 = np.floor(mirror_row).astype(np.intp)
    tc, tr = mirror_col - c0, mirror_row - r0
    within = (c0 >= 0) & (r0 >= 0) & (c0 + 1 < m) & (r0 + 1 < m)
    cubic = within & (c0 >= 1) & (r0 >= 1) & (c0 + 2 < m) & (r0 + 2 < m)
    source = np.where(usable, stamps, values)
    wr, wc = _keys_weights(tr), _keys_weights(tc)
    rows = np.minimum(np.maximum(r0[:, None] + np.arange(-1, 3)[None, :], 0), m - 1)
    cols = np.minimum(np.maximum(c0[:, None] + np.arange(-1, 3)[None, :], 0), m - 1)
    patch = source[star[:, None, None], rows[:, :, None], cols[:, None, :]]
    total = np.einsum("kji,kj,ki->k", patch, np.stack(wr, axis=1), np.stack(wc, axis=1))
    fill = np.where(cubic, total, np.nan)
    total, weight = np.zeros(len(star)), np.zeros(len(star))
    for r, c, w in ((r0, c0, (1 - tr) * (1 - tc)), (r0, c0 + 1, (1 - tr) * tc),
                    (r0 + 1, c0, tr * (1 - tc)), (r0 + 1, c0 + 1, tr * tc)):
        r, c = np.minimum(np.maximum(r, 0), m - 1), np.minimum(np.maximum(c, 0), m - 1)
        good = usable[star, r, c]
        total += np.where(good, stamps[star, r, c] * w, 0.0)
        weight += np.where(good, w, 0.0)
    linear = within & ~cubic & (weight > 0.5)
    fill = np.where(linear, total / np.maximum(weight, 1e-12), fill)
    ok = np.isfinite(fill)
    values[star[ok], row[ok], col[ok]] = fill[ok]


def _keys_weights(t: np.ndarray) -> list[np.ndarray]:
    """Keys (1981) cubic convolution weights, a = −1/2, for samples at −1, 0, 1, 2."""
    a = -0.5
    distances = (1 + t, t, 1 - t, 2 - t)
    weights = []
    for d in distances:
        near = (a + 2) * d**3 - (a + 3) * d**2 + 1
        far = a * d**3 - 5 * a * d**2 + 8 * a * d - 4 * a
        weights.append(np.where(d <= 1, near, far))
    return weights
