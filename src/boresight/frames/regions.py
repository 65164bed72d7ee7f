"""Compiled loops of the single-pass detection (numba): the pixels above a threshold,
their connected regions, and each region's moments.

:func:`boresight.frames.fast.detect_stars_fast` calls them in turn:
:func:`lit_pixels` reads every pixel once, :func:`label_pixels` and
:func:`region_moments` then work on the few pixels it found.
``tests/test_detect_fast.py`` checks each against scipy's labelling and a numpy
expression of the same sums.
"""

import math

import numba
import numpy as np

from boresight.frames.background import CLIPPING, MAD_TO_SIGMA
from boresight.frames.cellstats import (
    median3_meshes,
    sorted_clipped_median_and_mad,
    sorted_median_and_mad,
    upper_tail,
)
from boresight.frames.kernels import _column_sums, is_lone_peak, lone_peaks


@numba.njit(cache=True, nogil=True)
def mesh_samples(image, rows, columns):
    """The pixels each mesh cell samples, and the 3×3 sums at some of them.

    ``samples[j, i]`` holds ``image[rows[j, a], columns[i, b]]`` for all (a, b) of
    cell (j, i), raster order: ``(ny, nx, p·q)`` float32 for ``rows`` ``(ny, p)`` and
    ``columns`` ``(nx, q)``.  ``boxes[j, i]`` holds the 3×3 sums (edges scaled to
    nine pixels) at the cell's first sampled row, ``(ny, nx, q)``: what the noise
    of a 3×3 sum is, whether or not the noise is correlated between neighbours.
    """
    width = image.shape[1]
    ny, p = rows.shape
    nx, q = columns.shape
    samples = np.empty((ny, nx, p * q), dtype=np.float32)
    boxes = np.empty((ny, nx, q), dtype=np.float32)
    sums = np.empty(width, dtype=np.float32)
    for j in range(ny):
        for a in range(p):
            row = image[rows[j, a]]
            for i in range(nx):
                for b in range(q):
                    samples[j, i, a * q + b] = row[columns[i, b]]
        n_rows = _column_sums(image, rows[j, 0], sums)  # the three rows' sums, vectorised
        for i in range(nx):
            for b in range(q):
                x = columns[i, b]
                first, final = max(x - 1, 0), min(x + 1, width - 1)
                total = np.float32(0.0)
                for xx in range(first, final + 1):
                    total += sums[xx]
                boxes[j, i, b] = total * np.float32(9.0 / (n_rows * (final - first + 1)))
    return samples, boxes


@numba.njit(cache=True, nogil=True)
def lit_pixels(image, level_x, noise_x, threshold_x, row_lower, row_fraction, first_row,
               stop_row, capacity):
    """The pixels of rows ``first_row`` to ``stop_row`` (exclusive) of ``image`` above a
    threshold, in raster order: their column, row, background-subtracted value and
    noise.

    ``level_x``, ``noise_x`` and ``threshold_x`` are meshes of the background, its
    noise and the threshold already interpolated along x; the value at (y, x)
    blends row ``row_lower[y]`` with weight ``1 − t`` and the next with weight
    ``t = row_fraction[y]`` (t may fall outside [0, 1] at the edges:
    extrapolation).  Each row is compared with its threshold in one loop the
    compiler vectorises; the background and noise are made only where a pixel is
    above it.  At most ``capacity`` pixels are kept; the count returned is −1 when
    there were more (the arrays are never grown inside the loop: that kept the
    compiler from vectorising the threshold and made the pass four times slower).
    """
    height, width = image.shape
    last = level_x.shape[0] - 1
    words = (width + 7) // 8
    flags = np.zeros(8 * words, dtype=np.uint8)  # whole 64-bit words, the tail kept 0
    flag_words = flags.view(np.uint64)
    xs = np.empty(capacity, dtype=np.int32)
    ys = np.empty(capacity, dtype=np.int32)
    values = np.empty(capacity, dtype=np.float32)
    sigmas = np.empty(capacity, dtype=np.float32)
    count = 0
    for y in range(max(first_row, 0), min(stop_row, height)):
        lower = row_lower[y]
        upper = min(lower + 1, last)
        row = image[y]
        t0, t1 = threshold_x[lower], threshold_x[upper]
        t = np.float32(row_fraction[y])
        u = np.float32(1.0) - t
        for x in range(width):
            flags[x] = row[x] > t0[x] * u + t1[x] * t
        for word in range(words):
            if flag_words[word] == 0:  # eight pixels below the threshold at once
                continue
            for x in range(8 * word, min(8 * word + 8, width)):
                if flags[x]:
                    if count == capacity:
                        return xs, ys, values, sigmas, -1
                    xs[count], ys[count] = x, y
                    values[count] = row[x] - (level_x[lower, x] * u + level_x[upper, x] * t)
                    sigmas[count] = noise_x[lower, x] * u + noise_x[upper, x] * t
                    count += 1
    return xs, ys, values, sigmas, count


@numba.njit(cache=True, nogil=True, inline="always")
def _root(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]  # path halving
        i = parent[i]
    return i


@numba.njit(cache=True, nogil=True)
def label_pixels(xs, ys):
    """The 8-connected regions of pixels listed in raster order (as
    :func:`lit_pixels` gives them): a region number per pixel, 0 … m − 1 in the order
    of each region's first pixel, and m.

    Consecutive pixels of a row form runs; each run is joined (union-find) to the
    runs of the row above that touch it, diagonals included.
    """
    n = xs.shape[0]
    run_of = np.empty(n, dtype=np.int32)
    start = np.empty(n, dtype=np.int32)
    stop = np.empty(n, dtype=np.int32)
    run_row = np.empty(n, dtype=np.int32)
    parent = np.empty(n, dtype=np.int32)
    runs = 0
    above_first = above_stop = this_first = 0  # runs of the row above, of this row
    i = 0
    while i < n:
        y = ys[i]
        if runs == 0 or run_row[runs - 1] != y:  # a new row
            if runs > 0 and run_row[runs - 1] == y - 1:
                above_first, above_stop = this_first, runs
            else:
                above_first = above_stop = runs
            this_first = runs
        j = i + 1
        while j < n and ys[j] == y and xs[j] == xs[j - 1] + 1:
            j += 1
        first, final = xs[i], xs[j - 1]
        r = runs
        start[r], stop[r], run_row[r], parent[r] = first, final + 1, y, r
        runs += 1
        for q in range(above_first, above_stop):
            if stop[q] < first:  # ends left of this run's diagonal: so for the next runs
                above_first = q + 1
                continue
            if start[q] > final + 1:
                break
            a, b = _root(parent, q), _root(parent, r)
            if a < b:
                parent[b] = a
            elif b < a:
                parent[a] = b
        for k in range(i, j):
            run_of[k] = r
        i = j
    number = np.full(runs, -1, dtype=np.int32)
    m = 0
    for r in range(runs):
        root = _root(parent, r)
        if number[root] < 0:
            number[root] = m
            m += 1
        number[r] = number[root]
    labels = np.empty(n, dtype=np.int32)
    for k in range(n):
        labels[k] = number[run_of[k]]
    return labels, m


@numba.njit(cache=True, nogil=True)
def region_moments(xs, ys, values, labels, m):
    """Per region: ``sums[:, 0]`` pixel count, ``[:, 1]`` Σv, ``[:, 2]`` Σv·x,
    ``[:, 3]`` Σv·y, ``[:, 4]`` Σv·x², ``[:, 5]`` Σv·y² (float64), and the index
    (into the pixel list) of its highest pixel, the first of equals."""
    sums = np.zeros((m, 6))
    brightest = np.full(m, -1, dtype=np.int64)
    for k in range(xs.shape[0]):
        region, v = labels[k], np.float64(values[k])
        x, y = np.float64(xs[k]), np.float64(ys[k])
        sums[region, 0] += 1.0
        sums[region, 1] += v
        sums[region, 2] += v * x
        sums[region, 3] += v * y
        sums[region, 4] += v * x * x
        sums[region, 5] += v * y * y
        if brightest[region] < 0 or values[k] > values[brightest[region]]:
            brightest[region] = k
    return sums, brightest


@numba.njit(cache=True, nogil=True)
def stars_and_hot_pixels(image, xs, ys, values, sigmas, box_factor, threshold_sigma,
                         limit_ratio):
    """The regions of the lit pixels (:func:`label_pixels`, :func:`region_moments`)
    sorted into stars and hot pixels.

    A region counts when the 3×3 sum around its highest pixel, less the
    background there, reaches ``threshold_sigma`` times its noise, σ·√9·``box_factor``
    (σ the noise at that pixel; fewer pixels at the frame's edges; the factor 1
    for noise independent between pixels, more where it is correlated): the test of
    :func:`~boresight.frames.kernels.find_peaks`, a matched filter that a lone
    bright pixel passes only when it is far brighter than the threshold, and a faint
    wide star passes where the few pixels it lit would not.  Of those, one whose
    highest pixel is a lone peak (:func:`~boresight.frames.kernels.lone_peaks` with
    ``limit_ratio``) is a hot pixel.  Returns the stars' moments ``sums`` (as
    :func:`region_moments`), the index of each one's highest pixel, the column and
    row of each hot pixel, and how many lit pixels belong to no region that counts
    (what the noise lit).
    """
    height, width = image.shape
    labels, m = label_pixels(xs, ys)
    sums, brightest = region_moments(xs, ys, values, labels, m)
    significant = np.empty(m, dtype=np.int64)
    count = 0
    unclaimed = 0
    for r in range(m):
        k = brightest[r]
        x, y = xs[k], ys[k]
        background = image[y, x] - values[k]
        box, pixels = 0.0, 0
        for yy in range(max(y - 1, 0), min(y + 2, height)):
            for xx in range(max(x - 1, 0), min(x + 2, width)):
                box += image[yy, xx] - background
                pixels += 1
        if box >= threshold_sigma * box_factor * sigmas[k] * np.sqrt(pixels):
            significant[count] = r
            count += 1
        else:
            unclaimed += int(sums[r, 0])
    significant = significant[:count]
    peak = brightest[significant]
    px, py = xs[peak].astype(np.int64), ys[peak].astype(np.int64)
    background = np.empty(count)
    for k in range(count):
        background[k] = image[py[k], px[k]] - values[peak[k]]
    hot = lone_peaks(image, px, py, background, sigmas[peak].astype(np.float64),
                     limit_ratio, 0.0)
    stars = significant[~hot]
    return sums[stars], brightest[stars], px[hot], py[hot], unclaimed


@numba.njit(cache=True, nogil=True)
def cell_background(samples, boxes, tail_k, crowded_excess):
    """The background of each mesh cell from its samples and 3×3 sums, each sorted along
    the last axis (:func:`mesh_samples`, then sorted in place).

    Returns the median and 1.4826·MAD of each cell's samples ``(ny, nx)`` (the clipped
    ones, as :func:`~boresight.frames.background.robust_statistics` makes them with
    ``clipped``, where the sky is crowded as
    :func:`~boresight.frames.background.sky_statistics` tells it: the 3×3 sums' share
    ``tail_k`` plain sigmas above their cells' median exceeds the pixels' by more than
    ``crowded_excess``), whether some MAD is 0 (quantised or noiseless frames, which
    need :func:`~boresight.frames.background.robust_statistics`), the pixels' share
    above their cell's plain median + ``tail_k`` plain sigmas, and the median over cells
    of the noise of the 3×3 sums over three times the pixels' (1 for noise
    independent between pixels), never below 1.
    """
    ny, nx, n = samples.shape
    rows, box_rows = samples.reshape(ny * nx, n), boxes.reshape(ny * nx, boxes.shape[2])
    median, mad = sorted_median_and_mad(rows)
    box_median, box_mad = sorted_median_and_mad(box_rows)
    to_sigma = np.float32(MAD_TO_SIGMA)
    tail = upper_tail(samples, median.reshape(ny, nx), (to_sigma * mad).reshape(ny, nx), tail_k)
    box_tail = upper_tail(boxes, box_median.reshape(ny, nx),
                          (to_sigma * box_mad).reshape(ny, nx), tail_k)
    is_flat = (mad <= 0).any()
    if box_tail - tail > crowded_excess:
        median, mad = sorted_clipped_median_and_mad(rows, *CLIPPING)
        box_mad = sorted_clipped_median_and_mad(box_rows, *CLIPPING)[1]
    ratio = box_mad / np.maximum(3.0 * mad, 1e-30)
    return (median.reshape(ny, nx), (to_sigma * mad).reshape(ny, nx), is_flat, tail,
            max(np.median(ratio), 1.0))


@numba.njit(cache=True, nogil=True, inline="always")
def _neighbour_ratio(psf_sigma_px):
    """Light in an edge neighbour relative to the peak pixel, for a centred Gaussian PSF
    (:func:`boresight.frames.detect._neighbour_ratio`)."""
    scale = 1.0 / (psf_sigma_px * math.sqrt(2.0))
    centre = math.erf(0.5 * scale)
    return 0.5 * (math.erf(1.5 * scale) - centre) / centre


@numba.njit(cache=True, nogil=True)
def _along_x(mesh, lower, fraction):
    """Each row of ``mesh`` ``(ny, nx)`` interpolated linearly to every column, with
    each column's lower cell and fraction towards the next: float32 ``(ny, width)``."""
    ny, nx = mesh.shape
    out = np.empty((ny, lower.shape[0]), dtype=np.float32)
    for j in range(ny):
        for x in range(lower.shape[0]):
            if nx == 1:
                out[j, x] = mesh[j, 0]
            else:
                t = fraction[x]
                out[j, x] = mesh[j, lower[x]] * (np.float32(1.0) - t) + mesh[j, lower[x] + 1] * t
    return out


@numba.njit(cache=True, nogil=True)
def find_stars(image, level, noise, column_lower, column_fraction, row_lower, row_fraction,
               pixel_sigma, threshold_sigma, box_factor, first_room, capacity, noise_limit,
               hot_ratio, saturation, gain, max_stars, sharpest_psf, pixel_variance,
               moment_stars, psf_default):
    """The single pass of :func:`boresight.frames.fast.detect_stars_fast`, from the
    cells' background and noise to the stars, in one compiled call (each call from
    Python into numba or numpy costs tens of µs when its code and data are not in
    the cache, as for a frame fresh from the camera).

    The cell values are median-filtered 3×3 (:func:`median3_meshes`) and
    interpolated; :func:`lit_pixels` (first with room for ``first_room`` pixels,
    then ``capacity``), :func:`stars_and_hot_pixels`, then the second hot-pixel test
    with the PSF sigma of the brightest regions' second moments.  ``status`` is 0,
    or 1 when more than ``capacity`` pixels are lit or more than ``noise_limit`` of
    them belong to no star: the noise is not what a per-pixel threshold assumes.
    Returns status, the stars' x, y, light, pixel count, peak, background, snr and
    saturation, brightest first (at most ``max_stars`` unless negative), the hot
    pixels' columns and rows, the PSF sigma and the median noise.
    """
    height, width = image.shape
    smooth = median3_meshes(np.stack((level, noise)))
    typical = np.median(smooth[1])
    level_x = _along_x(smooth[0], column_lower, column_fraction)
    noise_x = _along_x(smooth[1], column_lower, column_fraction)
    threshold_x = level_x + np.float32(pixel_sigma) * noise_x
    count = -1
    for room in (min(first_room, capacity), capacity):
        xs, ys, values, sigmas, count = lit_pixels(image, level_x, noise_x, threshold_x,
                                                   row_lower, row_fraction, 0, height, room)
        if count >= 0:
            break
    empty = np.zeros(0)
    if count < 0:
        return (1, empty, empty, empty, empty, empty, empty, empty, np.zeros(0, np.bool_),
                empty, empty, psf_default, typical)
    xs, ys, values, sigmas = xs[:count], ys[:count], values[:count], sigmas[:count]
    sums, peak_at, hot_x, hot_y, unclaimed = stars_and_hot_pixels(
        image, xs, ys, values, sigmas, box_factor, threshold_sigma, hot_ratio)
    if unclaimed > noise_limit:
        return (1, empty, empty, empty, empty, empty, empty, empty, np.zeros(0, np.bool_),
                empty, empty, psf_default, typical)
    order = np.argsort(-sums[:, 1], kind="mergesort")
    m = order.shape[0]
    x, y, light, n = np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    peak, background, sigma_at = np.empty(m), np.empty(m), np.empty(m)
    px = np.empty(m, dtype=np.int64)
    py = np.empty(m, dtype=np.int64)
    saturated = np.empty(m, dtype=np.bool_)
    variances = np.empty(min(m, moment_stars))
    usable = 0
    for k in range(m):
        r, at = order[k], peak_at[order[k]]
        light[k], n[k] = sums[r, 1], sums[r, 0]
        x[k], y[k] = sums[r, 2] / light[k], sums[r, 3] / light[k]
        px[k], py[k] = xs[at], ys[at]
        raw = image[py[k], px[k]]
        peak[k], background[k] = values[at], raw - values[at]
        sigma_at[k] = sigmas[at]
        saturated[k] = raw >= saturation
        if usable < variances.shape[0] and n[k] >= 9 and not saturated[k]:
            variances[usable] = 0.5 * (sums[r, 4] / light[k] - x[k] ** 2
                                       + sums[r, 5] / light[k] - y[k] ** 2) - pixel_variance
            usable += 1
    psf = psf_default
    if usable >= 3:
        psf = min(max(math.sqrt(max(np.median(variances[:usable]), 0.0)), sharpest_psf), 10.0)
    # Hot pixels again, with the PSF measured; a one-pixel region is a faint star whose
    # neighbours all fell below the threshold, and holds what that PSF puts there.
    sharpest = min(_neighbour_ratio(max(0.5 * psf, sharpest_psf)), 0.5)
    measured = _neighbour_ratio(psf)
    hot = np.zeros(m, dtype=np.bool_)
    for k in range(m):
        ratio = measured if n[k] == 1 else sharpest
        hot[k] = is_lone_peak(image, px[k], py[k], background[k], sigma_at[k], ratio / 3.0,
                              ratio)
    keep = np.flatnonzero(~hot)
    if max_stars >= 0:
        keep = keep[:max_stars]
    variance = sigma_at[keep] ** 2 * n[keep]
    if gain > 0:
        variance = variance + np.maximum(light[keep], 0.0) / gain
    snr = light[keep] / np.sqrt(np.maximum(variance, 1e-12))
    defect_x = np.concatenate((hot_x.astype(np.float64), px[hot].astype(np.float64)))
    defect_y = np.concatenate((hot_y.astype(np.float64), py[hot].astype(np.float64)))
    return (0, x[keep], y[keep], light[keep], n[keep], peak[keep], background[keep], snr,
            saturated[keep], defect_x, defect_y, psf, typical)
