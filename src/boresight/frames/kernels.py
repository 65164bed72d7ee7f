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
    radius = m // 2
    out_x = np.empty(n)
    out_y = np.empty(n)
    values = np.empty((m, m))
    inverse = 1.0 / (2.0 * sigma * sigma)
    wx = np.empty(m)
    wy = np.empty(m)
    for k in range(n):
        total = 0.0
        sx = 0.0
        sy = 0.0
        any_missing = False
        for j in range(m):
            for i in range(m):
                v = stamps[k, j, i] if usable[k, j, i] else 0.0
                values[j, i] = v
                if not usable[k, j, i]:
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
                _mirror_fill(values, stamps[k], usable[k], x, y, radius)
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
        lost = abs(x) > wander or abs(y) > wander or not np.isfinite(x + y)
        out_x[k] = x0 if lost else x
        out_y[k] = y0 if lost else y
    return out_x, out_y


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
