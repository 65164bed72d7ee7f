"""Compiled loops of identification (numba): the screening of the join's candidates
(the join itself is :mod:`boresight.solve.join`), the matching of two star lists, the
pinhole projection, and the false-match probability's tails and ranks.

``tests/test_solve.py`` checks each against the same computation made in numpy.
"""

import math

import numba
import numpy as np

from boresight.catalog.neargrid import near_cell, near_nearest
from boresight.solve.fitting import determinant

NO_KEYS = np.zeros(0, dtype=np.int64)
"""The ``keys`` of :func:`neighbours_within` for predicted stars already in order."""


@numba.njit(cache=True, nogil=True)
def marked_cells(t_xy, reach):
    """The grid :func:`neighbours_within` bins the frame stars in: square cells no
    smaller than ``reach`` (64 a frame star, at least 256 and at most about 16,000 of
    them) over the stars' extent with a margin of one cell, so every point within
    ``reach`` of a star lies on it.  Returns the grid's origin (x0, y0), 1 / the cell
    side, its columns and rows, each star's cell, and the marks of the cells within
    one of a star's (uint8).  ``t_xy`` must not be empty."""
    n_t = t_xy.shape[0]
    x0, y0 = t_xy[0, 0], t_xy[0, 1]
    x1, y1 = x0, y0
    for i in range(n_t):
        x0, x1 = min(x0, t_xy[i, 0]), max(x1, t_xy[i, 0])
        y0, y1 = min(y0, t_xy[i, 1]), max(y1, t_xy[i, 1])
    # (A hair above the reach: no rounding of the cell coordinates puts a pair closer
    # than it two cells apart.)
    cells_wanted = min(16384.0, max(256.0, 64.0 * n_t))
    size = max(reach * (1.0 + 1e-9),
               np.sqrt((x1 - x0 + 2 * reach) * (y1 - y0 + 2 * reach) / cells_wanted))
    inverse = 1.0 / size
    x0, y0 = x0 - size, y0 - size
    nx = int((x1 - x0) / size) + 2
    ny = int((y1 - y0) / size) + 2
    cell = np.empty(n_t, dtype=np.int64)
    marked = np.zeros(nx * ny, dtype=np.uint8)
    for t in range(n_t):
        cx, cy = int((t_xy[t, 0] - x0) * inverse), int((t_xy[t, 1] - y0) * inverse)
        cell[t] = cy * nx + cx
        for j in range(max(cy - 1, 0), min(cy + 2, ny)):
            for i in range(max(cx - 1, 0), min(cx + 2, nx)):
                marked[j * nx + i] = 1
    return x0, y0, inverse, nx, ny, cell, marked


@numba.njit(cache=True, nogil=True)
def neighbours_within(t_xy, g_xy, radius, keys):
    """Every pair of a frame star t and a predicted star g closer than ``radius``.

    The frame stars (tens) are binned, by a counting sort, in square cells no
    smaller than ``radius`` (64 a frame star, at least 256 and at most about 16,000
    of them) over their extent, and
    the cells within one of a frame star are marked.  Each predicted star
    (thousands) then reads one mark, and only those in a marked cell (a few
    percent) look at the frame stars of those of the 3×3 cells around that lie
    within ``radius`` (one cell, mostly, where the cells are larger).  The cost is
    O(n_t + n_g + pairs) with no comparison sort, and the one branch per
    predicted star is nearly always the same way.  Binning the predicted stars
    instead, and reading the 3×3 cells of each frame star, took as long for 30
    frame stars and 2,400 predicted ones (20 µs), and three times as long for
    1,600 and 1,000 (200 µs).  The distance test is strict (``d < radius``), as
    the paper's ΔR window (20).

    ``keys`` orders the predicted stars (their catalog rows: the lower, the
    brighter), or, empty, their own order does; of equally near partners the lowest
    is the nearest, and "brightest" is the lowest.

    Returns
    -------
    per_t, per_g : int64 arrays
        How many partners each t and each g has.
    nearest_g, nearest_t : int64 arrays
        The nearest partner's index (the lowest of equals), −1 where there is none.
    distance_t : float64 array
        The distance of each t to its nearest g (inf where none).
    brightest_g : int64 array
        The g of the lowest key among each t's partners (the brightest), −1 where
        none.
    """
    return neighbours_in(frame_bins(t_xy, radius), t_xy, g_xy, radius, keys)


@numba.njit(cache=True, nogil=True)
def frame_bins(t_xy, radius):
    """The frame stars binned for :func:`neighbours_in` within ``radius``: the grid of
    :func:`marked_cells` (origin, 1 / cell side, columns, rows, the marks) and the
    stars of each cell as a list, ascending (``head[c]`` its first star, −1 for none,
    ``following[t]`` the star after t, −1 after the last).  The same frame stars are
    matched with one predicted list after another (each candidate verified, each round
    of the finish): binned once, they serve all.  (A counting sort over the cells, 64
    a star, had cost twice as long: its running sum over them all.)"""
    n_t = t_xy.shape[0]
    if n_t == 0 or not radius > 0:
        return (0.0, 0.0, 1.0, 0, 0, np.zeros(0, dtype=np.int32), np.zeros(0, dtype=np.int32),
                np.zeros(0, dtype=np.uint8))
    x0, y0, inverse, nx, ny, cell, marked = marked_cells(t_xy, radius)
    head = np.full(nx * ny, -1, dtype=np.int32)  # (half the memory a cold solve writes)
    following = np.empty(n_t, dtype=np.int32)
    for t in range(n_t - 1, -1, -1):  # from the last, so that each list ascends
        following[t] = head[cell[t]]
        head[cell[t]] = t
    return x0, y0, inverse, nx, ny, head, following, marked


@numba.njit(cache=True, nogil=True)
def neighbours_in(bins, t_xy, g_xy, radius, keys):
    """:func:`neighbours_within` with the frame stars ``t_xy`` binned already
    (:func:`frame_bins` of them and ``radius``)."""
    n_t, n_g = t_xy.shape[0], g_xy.shape[0]
    # The five integer arrays views of one (an allocation costs more than filling it).
    block = np.empty(3 * n_t + 2 * n_g, dtype=np.int64)
    per_t, per_g = block[:n_t], block[n_t:n_t + n_g]
    nearest_g, nearest_t = block[n_t + n_g:2 * n_t + n_g], block[2 * n_t + n_g:2 * n_t + 2 * n_g]
    brightest_g = block[2 * n_t + 2 * n_g:]
    for k in range(block.shape[0]):
        block[k] = 0 if k < n_t + n_g else -1
    distance_t = np.full(n_t, np.inf)
    if n_t == 0 or n_g == 0 or not radius > 0:
        return per_t, per_g, nearest_g, nearest_t, distance_t, brightest_g
    keyed = keys.shape[0] > 0
    x0, y0, inverse, nx, ny, head, following, marked = bins
    reach = radius * inverse * (1.0 + 1e-9) + 1e-9  # the radius in cells (at most one)
    for g in range(n_g):
        gx, gy = g_xy[g, 0], g_xy[g, 1]
        u, v = (gx - x0) * inverse, (gy - y0) * inverse
        if not (u >= 0.0 and v >= 0.0 and u < nx and v < ny):  # off the grid, or NaN
            continue
        cx, cy = int(u), int(v)
        if marked[cy * nx + cx] == 0:
            continue
        best_d = np.inf
        # Only the cells within ``radius`` of g (one, mostly: they are larger), of the
        # nine around its own; a hair more for the rounding of the cells' bounds.
        for j in range(max(int(v - reach), 0), min(int(v + reach), ny - 1) + 1):
            for i in range(max(int(u - reach), 0), min(int(u + reach), nx - 1) + 1):
                t = head[j * nx + i]
                while t >= 0:
                    dx, dy = gx - t_xy[t, 0], gy - t_xy[t, 1]
                    d = np.sqrt(dx * dx + dy * dy)
                    if d < radius:
                        per_t[t] += 1
                        per_g[g] += 1
                        key = keys[g] if keyed else g
                        if d < distance_t[t] or (d == distance_t[t] and key < (
                                keys[nearest_g[t]] if keyed else nearest_g[t])):
                            distance_t[t] = d
                            nearest_g[t] = g
                        if d < best_d or (d == best_d and t < nearest_t[g]):
                            best_d = d
                            nearest_t[g] = t
                        if brightest_g[t] < 0 or key < (keys[brightest_g[t]] if keyed
                                                        else brightest_g[t]):
                            brightest_g[t] = g
                    t = following[t]
    return per_t, per_g, nearest_g, nearest_t, distance_t, brightest_g


@numba.njit(cache=True, nogil=True)
def _angle(a, b):
    """atan2(|a × b|, a · b) of two 3-vectors (see :func:`boresight.geometry.angle_between`)."""
    cx = a[1] * b[2] - a[2] * b[1]
    cy = a[2] * b[0] - a[0] * b[2]
    cz = a[0] * b[1] - a[1] * b[0]
    return np.arctan2(np.sqrt(cx * cx + cy * cy + cz * cz), a[0] * b[0] + a[1] * b[1] + a[2] * b[2])


ARC_TERMS = (1.0, 1.0 / 24, 3.0 / 640, 5.0 / 7168, 35.0 / 294_912, 63.0 / 2_883_584,
             231.0 / 54_525_952)
"""2·arcsin(c/2) = c·Σ a_k c^(2k), the series of the arc of chord c, to c^13: within
3e-16 relative below SHORT_CHORD (the first term left out, 8.5e-7·c^15, is 1.4e-16 of
the arc there; 2.8e-16 measured against 80-bit arcsin)."""

SHORT_CHORD = 0.2
"""Chords (unit-vector differences) below which :func:`_arc` sums ARC_TERMS (arcs
below 11.5°, every side the pair catalog holds by default) rather than call atan2."""


@numba.njit(cache=True, nogil=True, inline="always")
def _arc(a, b):
    """The angle between unit 3-vectors: from the chord |a − b| by ARC_TERMS where it is
    short, else :func:`_angle` (which costs an atan2, a third of a candidate's screening
    where three were made)."""
    d0, d1, d2 = a[0] - b[0], a[1] - b[1], a[2] - b[2]
    chord2 = d0 * d0 + d1 * d1 + d2 * d2
    if chord2 >= SHORT_CHORD * SHORT_CHORD:
        return _angle(a, b)
    t0, t1, t2, t3, t4, t5, t6 = ARC_TERMS
    u = chord2
    return np.sqrt(chord2) * (t0 + u * (t1 + u * (t2 + u * (t3 + u * (t4 + u * (t5 + u * t6))))))


@numba.njit(cache=True, nogil=True)
def _triad(v0, v1, out):
    """The paper's basis of two directions as the columns of ``out`` (see
    :func:`boresight.solve.attitude.triad_basis`), in scalars (no array is made); the
    same for directions of any length."""
    n0 = 1.0 / np.sqrt(v0[0] ** 2 + v0[1] ** 2 + v0[2] ** 2)
    a0, a1, a2 = v0[0] * n0, v0[1] * n0, v0[2] * n0
    c0 = a1 * v1[2] - a2 * v1[1]
    c1 = a2 * v1[0] - a0 * v1[2]
    c2 = a0 * v1[1] - a1 * v1[0]
    n2 = 1.0 / np.sqrt(c0 ** 2 + c1 ** 2 + c2 ** 2)
    c0, c1, c2 = c0 * n2, c1 * n2, c2 * n2
    out[0, 0], out[1, 0], out[2, 0] = a0, a1, a2
    out[0, 1], out[1, 1], out[2, 1] = c1 * a2 - c2 * a1, c2 * a0 - c0 * a2, c0 * a1 - c1 * a0
    out[0, 2], out[1, 2], out[2, 2] = c0, c1, c2


@numba.njit(cache=True, nogil=True, inline="always")
def camera_vectors(dx, dy, phi, parity, start, stop, out):
    """Rows ``start:stop`` of ``out``: the unit camera vectors (7)-(9) of the pixel
    offsets ``dx, dy`` from the principal point at focal length Φ and parity."""
    for s in range(start, stop):
        norm = np.sqrt(dx[s] * dx[s] + dy[s] * dy[s] + phi * phi)
        out[s, 0], out[s, 1], out[s, 2] = parity * dx[s] / norm, dy[s] / norm, phi / norm


@numba.njit(cache=True, nogil=True)
def screen_candidates(d3, bright, dx, dy, focal_px, measured_px_sum, handed_f, parity_only,
                      radius_px, first, vectors, cell_start, band_offset, n_ra, reach, enough):
    """Each D3 candidate's parity, focal length, two-star attitude and quick-test hits.

    For candidate (n0, n1, n2) with catalog vectors E0, E1, E2:

    - parity +1 when E0·(E1×E2) has the sign ``handed_f`` of F0·(F1×F2), else −1
      (a mirrored image turns the triangle over); a candidate of the other parity
      than ``parity_only`` (when non-zero) gets −1 hits and nothing else;
    - Φ = ``focal_px`` · (the frame triangle's three sides at ``focal_px``,
      ``measured_px_sum``, radians) / (the catalog triangle's);
    - the frame stars' camera vectors (7)-(9) at that Φ and parity, from ``dx, dy``
      (offsets from the principal point; the triangle's three stars first);
    - R from the pairs (E0, F0), (E1, F1) (the paper's R, ``f = R·e``);
    - the quick test: the other stars turned to the sky (``e = Rᵀ·f``) and looked
      up in the near grid (:class:`~boresight.catalog.neargrid.NearGrid`, its arrays
      ``vectors`` to ``reach``) within ΔR = ``radius_px``/Φ (at most its reach); when
      none of the first ``first`` hits, the rest are not looked up, nor any once
      ``enough`` have hit.

    The first ``first`` look-ups of every candidate are made together: their cells are
    found first, then read (the loads overlap, where one look-up after another waited
    for each); the rest, for the few candidates that hit, one by one.

    Returns hits (int64), parity (int64), Φ (float64) and R ``(n, 3, 3)``.
    """
    n, k = d3.shape[0], dx.shape[0]
    hits = np.zeros(n, dtype=np.int64)
    parity = np.ones(n, dtype=np.int64)
    focal = np.empty(n)
    R = np.empty((n, 3, 3))
    scratch = np.empty((6 + k, 3))  # one allocation: the two triads and the camera vectors
    be, bf, f = scratch[:3], scratch[3:6], scratch[6:]
    looked = max(min(first, k - 3), 0)  # the look-ups every candidate makes
    m = n * looked  # the first look-ups: their unit directions, cells and cell starts
    floats = np.empty(n + 3 * m)  # (two allocations, not five: each costs ~0.1 µs)
    cos_radius, sky = floats[:n], floats[n:].reshape((m, 3))
    ints = np.empty(3 * m, dtype=np.int64)
    cell, low, high = ints[:m], ints[m:2 * m], ints[2 * m:]
    for c in range(n):
        e0, e1, e2 = bright[d3[c, 0]], bright[d3[c, 1]], bright[d3[c, 2]]
        handed_e = (e0[0] * (e1[1] * e2[2] - e1[2] * e2[1])
                    + e0[1] * (e1[2] * e2[0] - e1[0] * e2[2])
                    + e0[2] * (e1[0] * e2[1] - e1[1] * e2[0]))
        p = 1 if np.sign(handed_e) == np.sign(handed_f) else -1
        parity[c] = p
        if parity_only != 0 and p != parity_only:
            hits[c] = -1
            for s in range(looked):
                cell[c * looked + s] = -1
            continue
        perimeter = _arc(e0, e1) + _arc(e0, e2) + _arc(e1, e2)
        phi = focal_px * measured_px_sum / perimeter
        focal[c] = phi
        _pointing(dx, dy, phi, p, 0, 3 + looked, f)  # the rest when needed
        _triad(e0, e1, be)
        _triad(f[0], f[1], bf)
        for i in range(3):
            for j in range(3):
                R[c, i, j] = bf[i, 0] * be[j, 0] + bf[i, 1] * be[j, 1] + bf[i, 2] * be[j, 2]
        radius = min(radius_px / phi, reach)
        r2 = radius * radius  # cos r to 1e-22 below 1e-3 rad (ΔR is some arcseconds)
        cos_radius[c] = 1.0 - r2 * (0.5 - r2 / 24) if radius < 1e-3 else np.cos(radius)
        for s in range(looked):
            ex, ey, ez = _to_sky(R[c], f[3 + s])
            norm = 1.0 / np.sqrt(ex * ex + ey * ey + ez * ez)
            ex, ey, ez = ex * norm, ey * norm, ez * norm
            j = c * looked + s
            sky[j, 0], sky[j, 1], sky[j, 2] = ex, ey, ez
            cell[j] = near_cell(ex, ey, ez, band_offset, n_ra)
    # The cells' starts, then their stars: loads that do not wait on one another.
    for j in range(m):
        if cell[j] >= 0:
            low[j], high[j] = cell_start[cell[j]], cell_start[cell[j] + 1]
        else:
            low[j] = high[j] = 0
    for c in range(n):
        bound = cos_radius[c]
        for j in range(c * looked, (c + 1) * looked):
            x, y, z = sky[j, 0], sky[j, 1], sky[j, 2]
            hit = 0
            for i in range(low[j], high[j]):
                hit |= np.int64(vectors[i, 0] * x + vectors[i, 1] * y + vectors[i, 2] * z
                                >= bound)
            hits[c] += hit
    if k <= 3 + looked:
        for c in range(n):
            hits[c] = min(hits[c], enough)
        return hits, parity, focal, R
    for c in range(n):  # the rest of the stars, for the candidates that hit
        count = hits[c]
        if count >= enough:
            hits[c] = enough
            continue
        if count <= 0:
            continue
        _pointing(dx, dy, focal[c], parity[c], 3 + looked, k, f)
        for s in range(3 + looked, k):
            if count >= enough:
                break
            ex, ey, ez = _to_sky(R[c], f[s])
            if near_nearest(ex, ey, ez, cos_radius[c], vectors, cell_start, band_offset,
                            n_ra) >= 0:
                count += 1
        hits[c] = count
    return hits, parity, focal, R


@numba.njit(cache=True, nogil=True, inline="always")
def _pointing(dx, dy, phi, parity, start, stop, out):
    """Rows ``start:stop`` of ``out``: the camera vectors (7)-(9) of the pixel offsets
    ``dx, dy`` at focal length Φ and parity, not normalised (:func:`camera_vectors`
    over its norm), which the triad and the look-ups need not be."""
    for s in range(start, stop):
        out[s, 0], out[s, 1], out[s, 2] = parity * dx[s], dy[s], phi


@numba.njit(cache=True, nogil=True, inline="always")
def _to_sky(R, f):
    """Rᵀ·f of a camera vector: its direction on the sky at attitude R."""
    return (R[0, 0] * f[0] + R[1, 0] * f[1] + R[2, 0] * f[2],
            R[0, 1] * f[0] + R[1, 1] * f[1] + R[2, 1] * f[2],
            R[0, 2] * f[0] + R[1, 2] * f[1] + R[2, 2] * f[2])


@numba.njit(cache=True, nogil=True)
def take(values, indices):
    """``values[indices]`` of a 1-D array and non-negative indices: one compiled
    gather that every such place of a solve shares, where numba's fancy indexing
    writes its code out again at each (more code run, and fetched cold)."""
    out = np.empty(indices.shape[0], dtype=values.dtype)
    for k in range(indices.shape[0]):
        out[k] = values[indices[k]]
    return out


@numba.njit(cache=True, nogil=True)
def take_rows(values, indices):
    """``values[indices]`` of a 2-D array's rows (:func:`take`)."""
    out = np.empty((indices.shape[0], values.shape[1]), dtype=values.dtype)
    for k in range(indices.shape[0]):
        for j in range(values.shape[1]):
            out[k, j] = values[indices[k], j]
    return out


@numba.njit(cache=True, nogil=True)
def true_indices(mask):
    """``np.flatnonzero(mask)`` of a 1-D boolean array, for :func:`take`."""
    out = np.empty(mask.shape[0], dtype=np.int64)
    count = 0
    for k in range(mask.shape[0]):
        if mask[k]:
            out[count] = k
            count += 1
    return out[:count]


@numba.njit(cache=True, nogil=True)
def pinhole(R, focal, cx, cy, parity, e, width, height):
    """Pixel positions (18) of sky directions ``e`` (N, 3): ``(N, 2)``, NaN behind the
    camera; and the indices of those that fall in a ``width`` × ``height`` frame
    (−0.5 ≤ x ≤ width − 0.5, the same in y), or of all in front when ``width`` ≤ 0.

    ``refine.project`` and the solve's predicted positions in one pass (numpy took a
    matrix product, a division, a comparison and a column stack, each a pass)."""
    n = e.shape[0]
    xy = np.empty((n, 2))
    inside = np.empty(n, dtype=np.int64)
    count = 0
    for k in range(n):
        x, y = pixel_of(R, focal, cx, cy, parity, e[k, 0], e[k, 1], e[k, 2])
        xy[k, 0] = x
        xy[k, 1] = y
        if width <= 0 or (-0.5 <= x <= width - 0.5 and -0.5 <= y <= height - 0.5):
            inside[count] = k
            count += 1
    return xy, inside[:count]


@numba.njit(cache=True, nogil=True, inline="always")
def pixel_of(R, focal, cx, cy, parity, ex, ey, ez):
    """The pixel position (18) of the sky direction (ex, ey, ez): f = R·e, x = parity·Φ·fx/fz
    + cx, y = Φ·fy/fz + cy; NaN, NaN behind the camera (fz ≤ 0).  The one formula of
    :func:`pinhole`, the finish's errors and the deep list's view."""
    fz = R[2, 0] * ex + R[2, 1] * ey + R[2, 2] * ez
    if not fz > 0.0:
        return np.nan, np.nan
    fx = R[0, 0] * ex + R[0, 1] * ey + R[0, 2] * ez
    fy = R[1, 0] * ex + R[1, 1] * ey + R[1, 2] * ez
    return parity * focal * fx / fz + cx, focal * fy / fz + cy


@numba.njit(cache=True, nogil=True)
def _log_binomial_term(j, n, p):
    """ln P(K = j) for K ~ binomial(n, p), 0 < p < 1."""
    return (math.lgamma(n + 1.0) - math.lgamma(j + 1.0) - math.lgamma(n - j + 1.0)
            + j * math.log(p) + (n - j) * math.log1p(-p))


@numba.njit(cache=True, nogil=True)
def log_binomial_tail(k, n, p):
    """ln P(K ≥ k) for K ~ binomial(n, p): −inf where it is 0 (k > n, or p = 0 < k).

    Above the mean, the sum of the terms from k up, each from the one before by
    their ratio, relative to the first (from log-gammas), until they no longer
    count; below it, 1 − the lower tail, summed the same way down from k − 1.
    Both sums run over terms that fall away from their first, so they are short
    and nothing overflows (scipy's ``bdtrc(k − 1, n, p)`` to 1e-11 relative, in
    ``tests/test_solve.py``).
    """
    if k <= 0:
        return 0.0
    if k > n or p <= 0.0:
        return -np.inf
    if p >= 1.0:
        return 0.0
    odds = p / (1.0 - p)
    if k >= n * p:  # the upper tail, down from its first term
        term, total = 1.0, 1.0
        for j in range(k, n):
            term *= (n - j) / (j + 1.0) * odds
            total += term
            if term < 1e-17 * total:
                break
        return _log_binomial_term(k, n, p) + math.log(total)
    term, total = 1.0, 1.0  # 1 − P(K ≤ k − 1), the lower tail down from k − 1
    for j in range(k - 1, 0, -1):
        term *= j / ((n - j + 1.0) * odds)
        total += term
        if term < 1e-17 * total:
            break
    return math.log1p(-min(math.exp(_log_binomial_term(k - 1, n, p)) * total, 1.0))


@numba.njit(cache=True, nogil=True)
def chance_of_ranks(brightest_g, n_g, radius_px, area_px2, trials, cuts):
    """:func:`boresight.solve.verify.chance_of_ranks`, compiled: the smallest binomial
    tail over the cuts of the brightest ``cuts[a]`` predicted and ``cuts[b]`` frame
    stars, times the tests made and the candidates tried, at most 1."""
    n_t = brightest_g.shape[0]
    if n_t == 0 or n_g == 0:
        return 1.0
    brightest_g = first_partners(brightest_g, n_g)
    # The cuts below n_g and then n_g itself; the same for n_t (no list is made).
    n_cuts = len(cuts)
    g_tests = t_tests = 1
    for c in range(n_cuts):
        if cuts[c] < n_g:
            g_tests += 1
        if cuts[c] < n_t:
            t_tests += 1
    best = 0.0  # ln 1
    for a in range(n_cuts + 1):
        m = cuts[a] if a < n_cuts else n_g
        if a < n_cuts and m >= n_g:
            continue
        p = min(1.0, m * np.pi * radius_px**2 / area_px2)
        matched, t = 0, 0
        for b in range(n_cuts + 1):
            n = cuts[b] if b < n_cuts else n_t
            if b < n_cuts and n >= n_t:
                continue
            while t < n:
                if 0 <= brightest_g[t] < m:
                    matched += 1
                t += 1
            if matched > 0:
                best = min(best, log_binomial_tail(matched, n, p))
    tests = g_tests * t_tests
    return min(1.0, math.exp(best) * tests * max(trials, 1))


@numba.njit(cache=True, nogil=True)
def first_partners(brightest_g, n_g):
    """``brightest_g`` with each partner counted once: a frame star whose brightest
    partner is an earlier star's gets −1.  Two detections of one star (a bright star
    split in two, a list given twice) match one catalog star, and that is one
    coincidence under chance, not two: counted twice, a star list of random dots given
    twice over had been accepted (p 6.8e-7 from four stars)."""
    seen = np.zeros(n_g, dtype=np.bool_)
    first = np.empty_like(brightest_g)
    for t in range(brightest_g.shape[0]):
        g = brightest_g[t]
        first[t] = -1
        if 0 <= g < n_g and not seen[g]:
            seen[g] = True
            first[t] = g
    return first


@numba.njit(cache=True, nogil=True)
def is_proper_rotation(R, tolerance):
    """Whether the 3×3 ``R`` is finite, orthonormal (|R·Rᵀ − I| ≤ tolerance) with
    det R = +1 within tolerance (:func:`boresight.solve.attitude.is_rotation`)."""
    for i in range(3):
        for j in range(3):
            if not np.isfinite(R[i, j]):
                return False
            dot = R[i, 0] * R[j, 0] + R[i, 1] * R[j, 1] + R[i, 2] * R[j, 2]
            if abs(dot - (1.0 if i == j else 0.0)) > tolerance:
                return False
    return abs(determinant(R) - 1.0) < tolerance


SMALL_SORT = 32
"""Up to this many values, :func:`sorted_copy` and :func:`order_by_most` sort by
insertion: the tens of values of a solve's ranks, medians and candidates, in less code
run (and less of it cold) than numpy's sorts, with the same outcome."""


@numba.njit(cache=True, nogil=True)
def _after(a, b):
    """Whether ``a`` sorts after ``b`` as numpy sorts (NaN after every number)."""
    return a > b or (a != a and b == b)


@numba.njit(cache=True, nogil=True)
def sorted_copy(values):
    """``np.sort(values)`` of a 1-D array: by insertion up to SMALL_SORT values."""
    if values.shape[0] > SMALL_SORT:
        return np.sort(values)
    out = values.copy()
    for i in range(1, out.shape[0]):
        v = out[i]
        j = i - 1
        while j >= 0 and _after(out[j], v):
            out[j + 1] = out[j]
            j -= 1
        out[j + 1] = v
    return out


@numba.njit(cache=True, nogil=True)
def order_by_most(counts):
    """``np.argsort(-counts, kind="mergesort")`` of integer counts: the indices, the
    largest count first and equal counts in their order; by insertion up to SMALL_SORT."""
    n = counts.shape[0]
    if n > SMALL_SORT:
        return np.argsort(-counts, kind="mergesort")
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        j = i - 1
        while j >= 0 and counts[order[j]] < counts[i]:
            order[j + 1] = order[j]
            j -= 1
        order[j + 1] = i
    return order


@numba.njit(cache=True, nogil=True)
def ranks_by_key(chosen, keys):
    """Each ``chosen`` index's rank by ``keys`` (how many keys are lower; −1 stays −1):
    the brightest partners' (:func:`neighbours_within`) ranks in the list sorted by
    catalog row, without sorting it.  Each is a count of the keys below its own, a
    branch-free pass the compiler vectorises: a call from Python took 0.87 µs for 166
    keys and 12 chosen, and 3.6 µs for 2,400 and 30, where binary searches of each key
    among the chosen ones, sorted, took 1.38 and 8.9 µs (their branches are coin
    tosses), and a cold solve was 1–6 % slower."""
    m, n = chosen.shape[0], keys.shape[0]
    ranks = np.empty(m, dtype=np.int64)
    for k in range(m):
        ranks[k] = -1
        if chosen[k] >= 0:
            key = keys[chosen[k]]
            lower = 0
            for i in range(n):
                lower += keys[i] < key
            ranks[k] = lower
    return ranks


@numba.njit(cache=True, nogil=True)
def verify_view(rows, g_xy, inside, t_xy, bins, radius, area_px2, others, triple, trials,
                cuts):
    """One verification of a candidate, on its
    :func:`~boresight.solve.footprint.frame_view` (its stars' catalog rows, positions
    and the indices of those inside the frame): the arrays of
    :func:`neighbours_within` of the frame's stars ``t_xy`` (``bins`` theirs,
    :func:`frame_bins`) with those inside (ordered by row),
    the paper's counts (20), and the false-match probability of the frame stars
    ``others`` (:func:`chance_of_ranks` over the area ``area_px2``), the same as with
    the list sorted by row.  A catalog star that is the brightest partner of one of the
    ``triple`` (the candidate's own stars, which match by construction) counts for none
    of the others: a second detection of a triangle's star confirms nothing."""
    keys = take(rows, inside)
    found = neighbours_in(bins, t_xy, take_rows(g_xy, inside), radius, keys)
    chosen = take(found[5], others)
    for i in range(triple.shape[0]):
        if triple[i] < t_xy.shape[0]:
            own = found[5][triple[i]]
            for k in range(chosen.shape[0]):
                if own >= 0 and chosen[k] == own:
                    chosen[k] = -1
    ranks = ranks_by_key(chosen, keys)
    probability = chance_of_ranks(ranks, inside.shape[0], radius, area_px2, trials, cuts)
    return found, paper_counts(found[0], found[1]), probability


@numba.njit(cache=True, nogil=True)
def paper_counts(per_t, per_g):
    """The paper's (T0, T1, T2, G0, G1, G2, GT) from each star's number of partners
    (:meth:`boresight.solve.verify.Neighbours.counts`)."""
    t0, t1, t2, total = _by_partners(per_t)
    g0, g1, g2, _ = _by_partners(per_g)
    return t0, t1, t2, g0, g1, g2, total


@numba.njit(cache=True, nogil=True, inline="always")
def _by_partners(per):
    """How many stars have no partner, one and more, and the partners in all (counted
    in scalars: no array is made)."""
    none = one = more = total = 0
    for k in range(per.shape[0]):
        partners = per[k]
        total += partners
        if partners == 0:
            none += 1
        elif partners == 1:
            one += 1
        else:
            more += 1
    return none, one, more, total
