"""Compiled loops of detection (numba): the frame-wide passes and the per-star centroid.

As numpy expressions these cost a dozen passes over memory or a dozen small-array
operations per iteration where one loop will do.  Each kernel computes exactly
what its docstring says; ``tests/test_kernels.py`` checks each against a plain
numpy expression of the same thing.  Compiled on first use and cached (numba
``cache=True``: beside this file, or in the user's cache when that is read-only).
"""

import numba
import numpy as np


@numba.njit(cache=True, nogil=True, inline="always")
def _column_sums(image, y, out):
    """``out[x]`` = the sum of rows y − 1, y, y + 1 (those that exist) of column x;
    returns how many rows entered."""
    height, width = image.shape
    middle = image[y]
    if 0 < y < height - 1:
        above, below = image[y - 1], image[y + 1]
        for x in range(width):
            out[x] = above[x] + middle[x] + below[x]
        return 3
    for x in range(width):
        out[x] = middle[x]
    rows = 1
    if y > 0:
        above = image[y - 1]
        for x in range(width):
            out[x] += above[x]
        rows += 1
    if y < height - 1:
        below = image[y + 1]
        for x in range(width):
            out[x] += below[x]
        rows += 1
    return rows


@numba.njit(cache=True, nogil=True, inline="always")
def _box3_row(image, y, row, out):
    """Row ``y`` of the 3×3 sum into ``out``; at the edges, the sum of the neighbours
    that exist scaled to nine pixels.  ``row`` is scratch of width W."""
    width = image.shape[1]
    rows = _column_sums(image, y, row)
    edge = np.float32(9.0 / (rows * 2)) if width > 1 else np.float32(9.0 / rows)
    if width == 1:
        out[0] = row[0] * edge
        return
    out[0] = (row[0] + row[1]) * edge
    if rows == 3:
        for x in range(1, width - 1):
            out[x] = row[x] + row[x - 1] + row[x + 1]
    else:
        full = np.float32(9.0 / (rows * 3))
        for x in range(1, width - 1):
            out[x] = (row[x] + row[x - 1] + row[x + 1]) * full
    out[width - 1] = (row[width - 1] + row[width - 2]) * edge


@numba.njit(cache=True, nogil=True)
def box3_sum(image):
    """The 3×3 sum of every pixel, edges scaled to nine pixels (as :func:`find_peaks`
    sees the frame; for tests and plots, detection never builds it whole)."""
    height, width = image.shape
    out = np.empty((height, width), dtype=np.float32)
    row = np.empty(width, dtype=np.float32)
    for y in range(height):
        _box3_row(image, y, row, out[y])
    return out


@numba.njit(cache=True, nogil=True)
def cell_samples(image, rows, cols):
    """The pixels, and their 3×3 sums (edges scaled to nine pixels), that each mesh
    cell samples: ``out[0, j, i]`` holds ``image[rows[j, a], cols[i, b]]`` for all
    (a, b) of cell (j, i), raster order; ``out[1]`` the same of ``box3_sum(image)``.

    ``rows`` is ``(ny, p)`` and ``cols`` ``(nx, q)``: pixel indices per cell.  Each
    sampled row's three-row column sums are made once, in a loop the compiler
    vectorises, and the samples' 3×3 sums read from them.
    """
    height, width = image.shape
    ny, p = rows.shape
    nx, q = cols.shape
    out = np.empty((2, ny, nx, p * q), dtype=np.float32)
    columns = np.empty(width, dtype=np.float32)
    for j in range(ny):
        for a in range(p):
            y = rows[j, a]
            row = image[y]
            n_rows = _column_sums(image, y, columns)
            for i in range(nx):
                for b in range(q):
                    x = cols[i, b]
                    k = a * q + b
                    out[0, j, i, k] = row[x]
                    if 0 < x < width - 1:
                        total = columns[x - 1] + columns[x] + columns[x + 1]
                        out[1, j, i, k] = total * np.float32(9.0 / (n_rows * 3))
                    else:
                        x0, x1 = max(x - 1, 0), min(x + 1, width - 1)
                        total = np.float32(0.0)
                        for xx in range(x0, x1 + 1):
                            total += columns[xx]
                        out[1, j, i, k] = total * np.float32(9.0 / (n_rows * (x1 - x0 + 1)))
    return out


@numba.njit(cache=True, nogil=True)
def find_peaks(image, along_x, row_lower, row_fraction, first_row, stop_row):
    """Local maxima of the 3×3 sum of ``image`` above a threshold, in one pass over
    rows ``first_row`` to ``stop_row`` (exclusive; their neighbours outside are read).

    Returns their flat indices (raster order) and their 3×3 sums.  The sum is
    that of :func:`box3_sum`, kept three rows at a time.  The threshold at (y, x)
    blends two rows of ``along_x`` (a mesh already interpolated along x):
    ``along_x[j, x]·(1 − t) + along_x[j + 1, x]·t`` with ``j = row_lower[y]``,
    ``t = row_fraction[y]`` (t may fall outside [0, 1] at the edges:
    extrapolation).  A pixel is a local maximum when no 8-neighbour is larger,
    nor equal and earlier in raster order (so a plateau yields one peak).
    Each row is first compared with its threshold in one vectorised loop, so the
    branches of the peak test run only in rows where something rises above it,
    and there only in the 8-pixel words that hold a flag.
    """
    height, width = image.shape
    last = along_x.shape[0] - 1
    found = np.empty(1024, dtype=np.int64)
    strength = np.empty(1024, dtype=np.float32)
    ring = np.empty((3, width), dtype=np.float32)
    scratch = np.empty(width, dtype=np.float32)
    words = (width + 7) // 8
    flags = np.zeros(8 * words, dtype=np.uint8)  # whole 64-bit words, the tail kept 0
    flag_words = flags.view(np.uint64)
    count = 0
    first_row, stop_row = max(first_row, 0), min(stop_row, height)
    if first_row >= stop_row or width == 0:
        return found[:0], strength[:0]
    if first_row > 0:
        _box3_row(image, first_row - 1, scratch, ring[(first_row - 1) % 3])
    _box3_row(image, first_row, scratch, ring[first_row % 3])
    for y in range(first_row, stop_row):
        if y + 1 < height:
            _box3_row(image, y + 1, scratch, ring[(y + 1) % 3])
        here = ring[y % 3]
        lower = along_x[row_lower[y]]
        upper = along_x[min(row_lower[y] + 1, last)]
        t = np.float32(row_fraction[y])
        u = np.float32(1.0) - t
        for x in range(width):  # a loop the compiler vectorises (not with a count in it)
            flags[x] = here[x] > lower[x] * u + upper[x] * t
        above = np.uint64(0)
        for word in range(words):
            above |= flag_words[word]
        if above == 0:
            continue
        before = ring[(y + 2) % 3]  # row y - 1 (unused in the first row)
        after = ring[(y + 1) % 3]  # row y + 1 (unused in the last row)
        for word in range(words):
            if flag_words[word] == 0:  # eight pixels below the threshold at once
                continue
            for x in range(8 * word, min(8 * word + 8, width)):
                if not flags[x]:
                    continue
                value = here[x]
                first, final = max(x - 1, 0), min(x + 1, width - 1)
                # Earlier neighbours (the row above, the left one) lose ties; later ones
                # win them.
                is_peak = not ((x > 0 and here[x - 1] >= value)
                               or (x + 1 < width and here[x + 1] > value))
                if is_peak and y > 0:
                    for xx in range(first, final + 1):
                        if before[xx] >= value:
                            is_peak = False
                if is_peak and y + 1 < height:
                    for xx in range(first, final + 1):
                        if after[xx] > value:
                            is_peak = False
                if not is_peak:
                    continue
                if count == found.shape[0]:
                    grown = np.empty(2 * count, dtype=np.int64)
                    grown[:count] = found
                    found = grown
                    more = np.empty(2 * count, dtype=np.float32)
                    more[:count] = strength
                    strength = more
                found[count] = y * width + x
                strength[count] = value
                count += 1
    return found[:count], strength[:count]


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


@numba.njit(cache=True, nogil=True, inline="always")
def _gaussian_row(out, start, inverse):
    """``out[i] = exp(−(start + i)²·inverse)`` by the recurrence of successive ratios
    (three exponentials for the row instead of one per pixel)."""
    g = np.exp(-start * start * inverse)
    ratio = np.exp(-(2.0 * start + 1.0) * inverse)
    step = np.exp(-2.0 * inverse)
    for i in range(out.shape[0]):
        out[i] = g
        g *= ratio
        ratio *= step


@numba.njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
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
        _gaussian_row(wx, -radius - x, inverse)
        _gaussian_row(wy, -radius - y, inverse)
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
                  curvature, margin, threshold_sigma, saturation, aperture_px, iterations,
                  tolerance):
    """Photocentre and photometry of the stars whose brightest pixels are (px, py).

    For each star, on the ``(2r+1)²`` stamp around its brightest pixel, less its
    background: pixels that no PSF could make are repaired from the median of
    their four direct neighbours (hot: above it by more than ``allowed`` of their
    value plus 5 noise sigmas; cold: below it by more than half of it plus 5
    sigmas), or that stand above what the PSF's curvature predicts from their two
    neighbours along x or y (hot: above the higher of the two predictions
    ``sqrt(a·b)·exp(curvature/2)`` by ``margin`` of it plus 5 sigmas of the pixel
    and the prediction; for a Gaussian of sigma s sampled by pixels, curvature is
    1/(s² + 1/12) at any sub-pixel phase; a hot pixel on a star's slope passes the
    median test), and, with the pixels off the frame and those of ``known_bad`` (an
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
    gain = np.exp(0.5 * curvature)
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
                if has_map and known_bad[py[k] + j - radius, px[k] + i - radius]:
                    usable[j, i] = False
                value = stamp[j, i]
                count = 0
                if j > 0 and inside[j - 1, i]:
                    around[count] = stamp[j - 1, i]
                    count += 1
                if j + 1 < m and inside[j + 1, i]:
                    around[count] = stamp[j + 1, i]
                    count += 1
                if i > 0 and inside[j, i - 1]:
                    around[count] = stamp[j, i - 1]
                    count += 1
                if i + 1 < m and inside[j, i + 1]:
                    around[count] = stamp[j, i + 1]
                    count += 1
                if count == 0:
                    continue
                low, high, total = around[0], around[0], around[0]
                for c in range(1, count):
                    low, high = min(low, around[c]), max(high, around[c])
                    total += around[c]
                # The median lies between the extremes: no test can fire when the
                # pixel is within 5 sigmas of both and too faint for the curvature test.
                if value - low <= level and high - value <= level and value <= level:
                    continue
                # Of at most four values, the median from their sum and extremes.
                median = total / count if count < 3 else (total - low - high) / (count - 2)
                excess = value - median
                if (excess > allowed * max(value, 0.0) + level
                        or excess < -(0.5 * max(median, 0.0) + level)
                        or _above_curvature(stamp, inside, j, i, gain, margin, noise[k])):
                    repaired[j, i] = median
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


@numba.njit(cache=True, nogil=True, inline="always")
def _above_curvature(stamp, inside, j, i, gain, margin, noise):
    """Whether stamp[j, i] stands above the PSF-curvature prediction from its two
    neighbours along x or y (see :func:`measure_stars`); False where neither axis has
    two neighbours above 3 noise sigmas."""
    m = stamp.shape[0]
    floor = 3.0 * noise
    best, spread = -1.0, 0.0
    if 0 < j < m - 1 and inside[j - 1, i] and inside[j + 1, i]:
        a, b = stamp[j - 1, i], stamp[j + 1, i]
        if a > floor and b > floor:
            best = np.sqrt(a * b) * gain
            spread = 0.5 * gain * noise * np.sqrt(a / b + b / a)
    if 0 < i < m - 1 and inside[j, i - 1] and inside[j, i + 1]:
        a, b = stamp[j, i - 1], stamp[j, i + 1]
        if a > floor and b > floor:
            guess = np.sqrt(a * b) * gain
            if guess > best:
                best = guess
                spread = 0.5 * gain * noise * np.sqrt(a / b + b / a)
    if best < 0.0:
        return False
    return stamp[j, i] - best > margin * best + 5.0 * np.sqrt(noise * noise + spread * spread)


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


@numba.njit(cache=True, nogil=True)
def brightest_nearby(image, px, py):
    """Each (px, py) moved to the brightest pixel of its 3×3 neighbourhood (the first
    in raster order of equals; the pixel itself unless a neighbour is brighter)."""
    height, width = image.shape
    out_x, out_y = px.copy(), py.copy()
    for k in range(px.shape[0]):
        best = image[py[k], px[k]]
        for dy in range(-1, 2):
            y = py[k] + dy
            if y < 0 or y >= height:
                continue
            for dx in range(-1, 2):
                x = px[k] + dx
                if 0 <= x < width and image[y, x] > best:
                    best = image[y, x]
                    out_x[k], out_y[k] = x, y
    return out_x, out_y


@numba.njit(cache=True, nogil=True)
def lone_peaks(image, px, py, background, noise, limit_ratio, star_ratio):
    """Whether the median of each peak's four direct neighbours (edges replicated),
    less the background, is below the peak less three noise sigmas and either below
    ``limit_ratio`` of the peak or, where ``star_ratio`` is positive, more than three
    sigmas (of the neighbours' median, 0.6 noise sigmas, and of the peak) below
    ``star_ratio`` of it, what the sharpest PSF allowed puts there: a hot pixel's
    signature."""
    out = np.zeros(px.shape[0], dtype=np.bool_)
    for k in range(px.shape[0]):
        out[k] = is_lone_peak(image, px[k], py[k], background[k], noise[k], limit_ratio,
                              star_ratio)
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def is_lone_peak(image, x, y, background, noise, limit_ratio, star_ratio):
    """:func:`lone_peaks` of one peak at (x, y)."""
    height, width = image.shape
    spread = 3.0 * np.sqrt(0.36 + star_ratio * star_ratio)
    a, b = image[max(y - 1, 0), x], image[min(y + 1, height - 1), x]
    c, d = image[y, max(x - 1, 0)], image[y, min(x + 1, width - 1)]
    middle_two = a + b + c + d - min(min(a, b), min(c, d)) - max(max(a, b), max(c, d))
    neighbours = 0.5 * middle_two - background
    peak = image[y, x] - background
    unlike_a_star = neighbours < limit_ratio * peak or (
        star_ratio > 0.0 and neighbours - star_ratio * peak < -spread * noise)
    return unlike_a_star and neighbours < peak - 3.0 * noise


@numba.njit(cache=True, nogil=True)
def has_stronger_neighbour(x, y, radius):
    """Whether each point (sorted strongest first) has a stronger one, an earlier
    index, no farther than ``radius``: the weaker of each pair a KD-tree's
    ``query_pairs`` finds, on a grid of cells."""
    n = x.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    if n < 2:
        return out
    x0, y0 = x.min(), y.min()
    # Cells no smaller than the radius (3×3 of them cover it), about one point each.
    size = max(radius, np.sqrt((x.max() - x0 + 1.0) * (y.max() - y0 + 1.0) / n))
    nx = int((x.max() - x0) / size) + 1
    ny = int((y.max() - y0) / size) + 1
    cell = np.empty(n, dtype=np.int64)
    for k in range(n):
        cell[k] = int((y[k] - y0) / size) * nx + int((x[k] - x0) / size)
    order = np.argsort(cell, kind="mergesort")
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    for k in range(n):
        start[cell[k] + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    limit = radius * radius
    for k in range(n):
        cx = int((x[k] - x0) / size)
        cy = int((y[k] - y0) / size)
        for j in range(max(cy - 1, 0), min(cy + 2, ny)):
            for i in range(max(cx - 1, 0), min(cx + 2, nx)):
                c = j * nx + i
                for s in range(start[c], start[c + 1]):
                    other = order[s]
                    if other < k and (x[other] - x[k]) ** 2 + (y[other] - y[k]) ** 2 <= limit:
                        out[k] = True
                        break
                if out[k]:
                    break
            if out[k]:
                break
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def _axis_weight(centres, position):
    """The lower cell and the fraction towards the next, as
    :func:`boresight.frames.background.interpolation_axis` gives them."""
    n = centres.shape[0]
    if n == 1:
        return 0, 0.0
    lower = np.searchsorted(centres, position, side="right") - 1
    lower = min(max(lower, 0), n - 2)
    return lower, (position - centres[lower]) / (centres[lower + 1] - centres[lower])


@numba.njit(cache=True, nogil=True)
def bilinear_at(values, x_centres, y_centres, x, y):
    """Each of a stack ``(k, ny, nx)`` of float32 meshes at the pixels (x, y), float64
    ``(k, len(x))``: :meth:`boresight.frames.background.Mesh.at`, in the same
    arithmetic (float64 from the float32 cell values, the same order of operations)."""
    k = values.shape[0]
    ny, nx = y_centres.shape[0], x_centres.shape[0]
    out = np.empty((k, x.shape[0]))
    for p in range(x.shape[0]):
        x0, tx = _axis_weight(x_centres, float(x[p]))
        y0, ty = _axis_weight(y_centres, float(y[p]))
        x1, y1 = min(x0 + 1, nx - 1), min(y0 + 1, ny - 1)
        for m in range(k):
            top = values[m, y0, x0] * (1 - tx) + values[m, y0, x1] * tx
            bottom = values[m, y1, x0] * (1 - tx) + values[m, y1, x1] * tx
            out[m, p] = top * (1 - ty) + bottom * ty
    return out
