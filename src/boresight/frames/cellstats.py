"""Compiled robust statistics of a frame's mesh cells (numba): the median and MAD of
each cell's sorted samples, plain and clipped, how far their upper tail reaches, and
the 3×3 median filter across cells.

:mod:`boresight.frames.background` reads both detections' cell statistics through
these; ``tests/test_kernels.py`` and ``tests/test_background.py`` check them against
numpy.  Compiled on first use and cached, as :mod:`boresight.frames.kernels`.
"""

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def median3_meshes(meshes):
    """The 3×3 median of each ``(ny, nx)`` mesh of a stack ``(k, ny, nx)``, the meshes
    continued linearly beyond their edges (odd reflection: ``2·m[0] − m[1]``), in float64
    as :func:`boresight.frames.background.median3` describes."""
    k, ny, nx = meshes.shape
    out = np.empty((k, ny, nx), dtype=meshes.dtype)
    padded = np.empty((ny + 2, nx + 2))
    for m in range(k):
        for j in range(ny):
            for i in range(nx):
                padded[j + 1, i + 1] = meshes[m, j, i]
        for j in range(1, ny + 1):
            padded[j, 0] = 2.0 * padded[j, 1] - padded[j, 2]
            padded[j, nx + 1] = 2.0 * padded[j, nx] - padded[j, nx - 1]
        for i in range(nx + 2):
            padded[0, i] = 2.0 * padded[1, i] - padded[2, i]
            padded[ny + 1, i] = 2.0 * padded[ny, i] - padded[ny - 1, i]
        for j in range(ny):
            for i in range(nx):
                out[m, j, i] = _median9(padded[j, i], padded[j, i + 1], padded[j, i + 2],
                                        padded[j + 1, i], padded[j + 1, i + 1],
                                        padded[j + 1, i + 2], padded[j + 2, i],
                                        padded[j + 2, i + 1], padded[j + 2, i + 2])
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def _median9(p0, p1, p2, p3, p4, p5, p6, p7, p8):
    """The median of nine values by the 19 compare-exchanges of Paeth's network."""
    p1, p2 = min(p1, p2), max(p1, p2)
    p4, p5 = min(p4, p5), max(p4, p5)
    p7, p8 = min(p7, p8), max(p7, p8)
    p0, p1 = min(p0, p1), max(p0, p1)
    p3, p4 = min(p3, p4), max(p3, p4)
    p6, p7 = min(p6, p7), max(p6, p7)
    p1, p2 = min(p1, p2), max(p1, p2)
    p4, p5 = min(p4, p5), max(p4, p5)
    p7, p8 = min(p7, p8), max(p7, p8)
    p3 = max(p0, p3)
    p5 = min(p5, p8)
    p4, p7 = min(p4, p7), max(p4, p7)
    p6 = max(p3, p6)
    p4 = max(p1, p4)
    p2 = min(p2, p5)
    p4 = min(p4, p7)
    p4, p2 = min(p4, p2), max(p4, p2)
    p4 = max(p6, p4)
    return min(p4, p2)


@numba.njit(cache=True, nogil=True, inline="always")
def _kth_deviation(x, m, k):
    """The k-th smallest |x_i − m| (k ≥ 1) of a sorted row x: the k values nearest m are
    a contiguous run of it, found by bisection on where it starts; the k-th is the
    farther of its two ends."""
    low, high = 0, x.shape[0] - k
    while low < high:
        mid = (low + high) // 2
        if abs(x[mid] - m) > abs(x[mid + k] - m):
            low = mid + 1
        else:
            high = mid
    return max(abs(x[low] - m), abs(x[low + k - 1] - m))


@numba.njit(cache=True, nogil=True)
def sorted_median_and_mad(ordered):
    """Median and median absolute deviation of each row of a 2-D float32 array whose
    rows are sorted, in float32 as numpy takes them: the median of an even count is
    ``0.5·(a + b)`` of the two middle values, and the MAD the median of
    ``|x − median|`` likewise.

    The deviations of a sorted row fall and then rise along it, so the k smallest
    are a contiguous run, found by bisection (:func:`_kth_deviation`): the row is
    not sorted again, and a merge of the two runs of deviations, one step per
    value, was slower than numpy's second sort.
    """
    rows, n = ordered.shape
    median = np.empty(rows, dtype=np.float32)
    mad = np.empty(rows, dtype=np.float32)
    half = np.float32(0.5)
    middle = n // 2
    for r in range(rows):
        x = ordered[r]
        if n == 0:
            median[r], mad[r] = np.nan, np.nan
        elif n % 2:
            median[r] = x[middle]
            mad[r] = _kth_deviation(x, x[middle], middle + 1)
        else:
            m = half * (x[middle - 1] + x[middle])
            median[r] = m
            mad[r] = half * (_kth_deviation(x, m, middle) + _kth_deviation(x, m, middle + 1))
    return median, mad


@numba.njit(cache=True, nogil=True)
def sorted_clipped_median_and_mad(ordered, low, high, iterations, mad_ratio, median_offset):
    """:func:`sorted_median_and_mad` of each sorted row, then ``iterations`` times again of
    the values within [median − ``low``·s, median + ``high``·s] only (s = 1.4826·MAD of
    the round before): the samples clipped are a contiguous run of the sorted row, so
    nothing is sorted again.  A row whose MAD is 0, or that would keep fewer than two
    values, keeps its estimate from the round before.

    What the clipping does to Gaussian noise is then divided out: the MAD over
    ``mad_ratio``, the median less ``median_offset`` times the 1.4826·MAD so scaled
    (:data:`boresight.frames.background.CLIP_SIGMA_RATIO`, ``CLIP_MEDIAN_OFFSET``)."""
    median, mad = sorted_median_and_mad(ordered)
    half = np.float32(0.5)
    for r in range(ordered.shape[0]):
        x = ordered[r]
        m, d = median[r], mad[r]
        for _ in range(iterations):
            if not d > 0:
                break
            s = np.float32(1.482602218505602) * d
            first = np.searchsorted(x, m - np.float32(low) * s, side="left")
            stop = np.searchsorted(x, m + np.float32(high) * s, side="right")
            k = stop - first
            if k < 2:
                break
            kept = x[first:stop]
            middle = k // 2
            if k % 2:
                m = kept[middle]
                d = _kth_deviation(kept, m, middle + 1)
            else:
                m = half * (kept[middle - 1] + kept[middle])
                d = half * (_kth_deviation(kept, m, middle) + _kth_deviation(kept, m, middle + 1))
        d = d / np.float32(mad_ratio)
        median[r] = m - np.float32(median_offset) * (np.float32(1.482602218505602) * d)
        mad[r] = d
    return median, mad


@numba.njit(cache=True, nogil=True)
def upper_tail(ordered, level, sigma, k):
    """The share of the samples above ``level + k·sigma`` of their cell: ``ordered`` is
    ``(ny, nx, n)``, each cell's samples sorted; ``level`` and ``sigma`` ``(ny, nx)``."""
    ny, nx, n = ordered.shape
    above = 0
    for j in range(ny):
        for i in range(nx):
            above += n - np.searchsorted(ordered[j, i], level[j, i] + k * sigma[j, i],
                                         side="right")
    return above / max(ny * nx * n, 1)
