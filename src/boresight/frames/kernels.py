"""Compiled loops of detection (numba): the frame-wide passes and the per-star centroid.

As numpy expressions these cost a dozen passes over memory or a dozen small-array
operations per iteration where one loop will do.  Each kernel computes exactly
what its docstring says; ``tests/test_kernels.py`` checks each against a plain
numpy expression of the same thing.  Compiled on first use and cached (numba
``cache=True``: beside this file, or in the user's cache when that is read-only).
"""

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def box3_sum(image, out, row):
    """Sum over each pixel's 3×3 neighbourhood into ``out``; at the edges, the sum of
    the neighbours that exist scaled to nine pixels.  ``row`` is scratch of width W."""
    height, width = image.shape
    for y in range(height):
        rows = 1 + (y > 0) + (y < height - 1)
        for x in range(width):
            value = image[y, x]
            if y > 0:
                value += image[y - 1, x]
            if y < height - 1:
                value += image[y + 1, x]
            row[x] = value
        for x in range(width):
            value = row[x]
            columns = 1
            if x > 0:
                value += row[x - 1]
                columns += 1
            if x < width - 1:
                value += row[x + 1]
                columns += 1
            out[y, x] = value * (9.0 / (rows * columns))
    return out


@numba.njit(cache=True, nogil=True)
def peaks_above(smooth, along_x, row_lower, row_fraction):
    """Flat indices (raster order) of the local maxima of ``smooth`` above a threshold.

    The threshold at (y, x) blends two rows of ``along_x`` (a mesh already
    interpolated along x): ``along_x[j, x]·(1 − t) + along_x[j + 1, x]·t`` with
    ``j = row_lower[y]``, ``t = row_fraction[y]`` (t may fall outside [0, 1] at the
    edges: extrapolation).  A pixel is a local maximum when no 8-neighbour is
    larger, nor equal and earlier in raster order (so a plateau yields one peak).
    """
    height, width = smooth.shape
    last = along_x.shape[0] - 1
    found = np.empty(height * width // 64 + 1024, dtype=np.int64)
    threshold = np.empty(width, dtype=np.float32)
    count = 0
    for y in range(height):
        j = row_lower[y]
        k = min(j + 1, last)
        t = np.float32(row_fraction[y])
        for x in range(width):  # a loop the compiler vectorises
            threshold[x] = along_x[j, x] * (np.float32(1.0) - t) + along_x[k, x] * t
        for x in range(width):
            value = smooth[y, x]
            if value <= threshold[x]:
                continue
            is_peak = True
            for dy in range(-1, 2):
                yy = y + dy
                if yy < 0 or yy >= height:
                    continue
                for dx in range(-1, 2):
                    xx = x + dx
                    if (dy == 0 and dx == 0) or xx < 0 or xx >= width:
                        continue
                    other = smooth[yy, xx]
                    if other > value or (other == value and (dy < 0 or (dy == 0 and dx < 0))):
                        is_peak = False
                        break
                if not is_peak:
                    break
            if is_peak:
                if count == found.shape[0]:
                    grown = np.empty(2 * count, dtype=np.int64)
                    grown[:count] = found
                    found = grown
                found[count] = y * width + x
                count += 1
    return found[:count]


@numba.njit(cache=True, nogil=True)
def _keys(d):
    """Keys (1981) cubic convolution kernel, a = −1/2, at distance |d|."""
    d = abs(d)
    if d <= 1.0:
        return (1.5 * d - 2.5) * d * d + 1.0
    if d < 2.0:
        return ((-0.5 * d + 2.5) * d - 4.0) * d + 2.0
    return 0.0


@numba.njit(cache=True, nogil=True)
def windowed_centroids(stamps, usable, sigma, iterations, tolerance, wander):
    """Gaussian-windowed centroids of ``(n, m, m)`` stamps, offsets from their centres.

    The algorithm of :func:`boresight.frames.centroid.windowed_centroids`: a first
    moment of the positive usable pixels, then ``x += 2 Σ w I (x_i − x) / Σ w I``
    with ``w = exp(−r²/2σ²)``, unusable pixels rebuilt during the first four
    iterations from the point opposite them through the current centroid (Keys
    cubic interpolation on the 4×4 around it, the current fill where a source is
    itself unusable; bilinear from usable 2×2 corners near the stamp's edge).
    Where the window wanders more than ``wander`` pixels from the stamp's centre
    (its edge, as called) or its flux is not positive, the first moment is returned.
    """
    n, m, _ = stamps.shape
    out_x = np.empty(n)
    out_y = np.empty(n)
    values = np.empty((m, m))
    wx = np.empty(m)
    wy = np.empty(m)
    for k in range(n):
        out_x[k], out_y[k] = _centroid_one(stamps[k], usable[k], sigma, iterations, tolerance,
                                           wander, values, wx, wy)
    return out_x, out_y


@numba.njit(cache=True, nogil=True)
def _centroid_one(stamp, usable, sigma, iterations, tolerance, wander, values, wx, wy):
    m = stamp.shape[0]
    radius = m // 2
    inverse = 1.0 / (2.0 * sigma * sigma)
    total = 0.0
    sx = 0.0
    sy = 0.0
    any_missing = False
    for j in range(m):
        for i in range(m):
            v = stamp[j, i] if usable[j, i] else 0.0
            values[j, i] = v
            if not usable[j, i]:
                any_missing = True
            if v > 0:
                total += v
                sx += v * (i - radius)
                sy += v * (j - radius)
    x0 = sx / total if total > 0 else 0.0
    y0 = sy / total if total > 0 else 0.0
    x, y = x0, y0
    for iteration in range(iterations):
        if any_missing and iteration < 4:
            _mirror_fill(values, stamp, usable, x, y, radius)
        for i in range(m):
            g = i - radius - x
            wx[i] = np.exp(-g * g * inverse)
            g = i - radius - y
            wy[i] = np.exp(-g * g * inverse)
        flux = 0.0
        mx = 0.0
        my = 0.0
        for j in range(m):
            for i in range(m):
                w = values[j, i] * wy[j] * wx[i]
                flux += w
                mx += w * (i - radius - x)
                my += w * (j - radius - y)
        if flux <= 0:
            break
        step_x = 2.0 * mx / flux
        step_y = 2.0 * my / flux
        x += step_x
        y += step_y
        if abs(step_x) + abs(step_y) <= tolerance:
            break
    if abs(x) > wander or abs(y) > wander or not np.isfinite(x + y):
        return x0, y0
    return x, y


@numba.njit(cache=True, nogil=True)
def measure_stars(image, px, py, background, noise, known_bad, radius, window, allowed,
                  threshold_sigma, saturation, aperture_px, iterations, tolerance):
    """Photocentre and photometry of the stars whose brightest pixels are (px, py).

    For each star, on the ``(2r+1)²`` stamp around its brightest pixel, less its
    background: pixels that no PSF could make are repaired from the median of
    their four direct neighbours (hot: above it by more than ``allowed`` of their
    value plus 5 noise sigmas; cold: below it by more than half of it plus 5
    sigmas) and, with the pixels off the frame and those of ``known_bad`` (an
    empty array for none), left out of the centroid, which rebuilds them by
    symmetry (:func:`windowed_centroids`).  Brightness is the sum within
    ``aperture_px`` of the centroid; peak the highest pixel; size the pixels above
    ``threshold_sigma`` noise sigmas; saturated whether a raw pixel reached
    ``saturation``.
    """
    n = px.shape[0]
    m = 2 * radius + 1
    height, width = image.shape
    has_map = known_bad.shape[0] == height
    out_x, out_y = np.empty(n), np.empty(n)
    brightness, peak = np.empty(n), np.empty(n)
    size = np.empty(n, dtype=np.int64)
    saturated = np.zeros(n, dtype=np.bool_)
    stamp = np.empty((m, m))
    repaired = np.empty((m, m))
    inside = np.empty((m, m), dtype=np.bool_)
    usable = np.empty((m, m), dtype=np.bool_)
    values = np.empty((m, m))
    wx, wy = np.empty(m), np.empty(m)
    around = np.empty(4)
    for k in range(n):
        level = 5.0 * noise[k]
        for j in range(m):
            yy = py[k] + j - radius
            for i in range(m):
                xx = px[k] + i - radius
                inside[j, i] = 0 <= yy < height and 0 <= xx < width
                if inside[j, i]:
                    raw = image[yy, xx]
                    if raw >= saturation:
                        saturated[k] = True
                    stamp[j, i] = raw - background[k]
                else:
                    stamp[j, i] = 0.0
        for j in range(m):
            for i in range(m):
                repaired[j, i] = stamp[j, i]
                usable[j, i] = inside[j, i]
                if not inside[j, i]:
                    continue
                count = 0
                if j > 0 and inside[j - 1, i]:
                    count = _insert(around, count, stamp[j - 1, i])
                if j + 1 < m and inside[j + 1, i]:
                    count = _insert(around, count, stamp[j + 1, i])
                if i > 0 and inside[j, i - 1]:
                    count = _insert(around, count, stamp[j, i - 1])
                if i + 1 < m and inside[j, i + 1]:
                    count = _insert(around, count, stamp[j, i + 1])
                if count == 0:
                    continue
                median = 0.5 * (around[(count - 1) // 2] + around[count // 2])
                excess = stamp[j, i] - median
                if (excess > allowed * max(stamp[j, i], 0.0) + level
                        or excess < -(0.5 * max(median, 0.0) + level)):
                    repaired[j, i] = median
                    usable[j, i] = False
                if has_map and known_bad[py[k] + j - radius, px[k] + i - radius]:
                    usable[j, i] = False
        dx, dy = _centroid_one(repaired, usable, window, iterations, tolerance, radius - 0.5,
                               values, wx, wy)
        out_x[k], out_y[k] = px[k] + dx, py[k] + dy
        total, highest, above = 0.0, -np.inf, 0
        for j in range(m):
            for i in range(m):
                if not inside[j, i]:
                    continue
                v = repaired[j, i]
                if (i - radius - dx) ** 2 + (j - radius - dy) ** 2 <= aperture_px * aperture_px:
                    total += v
                highest = max(highest, v)
                if v > threshold_sigma * noise[k]:
                    above += 1
        brightness[k], peak[k], size[k] = total, highest, above
    return out_x, out_y, brightness, peak, size, saturated


@numba.njit(cache=True, nogil=True)
def _insert(ordered, count, value):
    """Insert ``value`` into the sorted first ``count`` entries of ``ordered``."""
    at = count
    while at > 0 and ordered[at - 1] > value:
        ordered[at] = ordered[at - 1]
        at -= 1
    ordered[at] = value
    return count + 1


@numba.njit(cache=True, nogil=True)
def _mirror_fill(values, stamp, usable, x, y, radius):
    m = values.shape[0]
    for row in range(m):
        for col in range(m):
            if usable[row, col]:
                continue
            mc = 2.0 * (x + radius) - col
            mr = 2.0 * (y + radius) - row
            c0 = int(np.floor(mc))
            r0 = int(np.floor(mr))
            tc = mc - c0
            tr = mr - r0
            if c0 < 0 or r0 < 0 or c0 + 1 >= m or r0 + 1 >= m:
                continue
            if c0 >= 1 and r0 >= 1 and c0 + 2 < m and r0 + 2 < m:
                total = 0.0
                for j in range(4):
                    wr = _keys(tr - (j - 1))
                    rr = r0 - 1 + j
                    for i in range(4):
                        cc = c0 - 1 + i
                        source = stamp[rr, cc] if usable[rr, cc] else values[rr, cc]
                        total += source * wr * _keys(tc - (i - 1))
                values[row, col] = total
            else:
                total = 0.0
                weight = 0.0
                for j in range(2):
                    for i in range(2):
                        w = (tr if j else 1.0 - tr) * (tc if i else 1.0 - tc)
                        if usable[r0 + j, c0 + i]:
                            total += stamp[r0 + j, c0 + i] * w
                            weight += w
                if weight > 0.5:
                    values[row, col] = total / weight
