"""The finish's rounds of matching and refitting, compiled (numba).

Each round of :func:`~boresight.solve.lost_in_space._finish` projects the deep
list with the current camera, matches it with the frame's stars (mutual nearest
within ΔR), fits attitude and focal length (and principal point) on the matches,
drops those beyond 3 robust σ (4.4σ of Gaussian errors, see :func:`finish_rounds`)
and fits again.  As numpy and Python that was a hundred
calls of a few microseconds each, most of the solve's time; here it is one call.
It computes exactly what the Python rounds did: ``tests/test_solve.py`` runs both
on the same candidates and compares the matches and the camera.
"""

import numba
import numpy as np

from boresight.solve.fitting import gauss_newton, parameter_errors, polar_rotation
from boresight.solve.kernels import (
    marked_cells,
    neighbours_in,
    paper_counts,
    pinhole,
    pixel_of,
    sorted_copy,
    take,
    take_rows,
    true_indices,
)

REACH_FROM = 400
"""The solve's rounds project only the deep-list stars within reach of a frame star
(:func:`within_reach`) when the list holds at least this many (:func:`finish_rounds`'
``reach_from``): a shorter one is projected whole, in less time than finding those
stars (the openstartracker frames' 100–180 stars: 3–4 % of a cold solve)."""

RAYLEIGH_MEDIAN = float(np.sqrt(np.log(4.0)))
"""The median of a Rayleigh distribution of unit σ: a 2-D error's median over its σ."""


@numba.njit(cache=True, nogil=True)
def _median(values):
    ordered = sorted_copy(values)
    n = ordered.shape[0]
    return 0.5 * (ordered[(n - 1) // 2] + ordered[n // 2]) if n else np.nan


@numba.njit(cache=True, nogil=True)
def _same(a, b):
    """Whether two 1-D integer arrays hold the same values (np.all(a == b) of equal
    shapes), without the array a == b."""
    if a.shape[0] != b.shape[0]:
        return False
    for k in range(a.shape[0]):
        if a[k] != b[k]:
            return False
    return True


@numba.njit(cache=True, nogil=True)
def mutual_pairs(nearest_g, nearest_t):
    """Frame stars t and predicted stars g that are each other's nearest neighbour
    (:meth:`~boresight.solve.verify.Neighbours.mutual`): two index arrays."""
    t = np.empty(nearest_g.shape[0], dtype=np.int64)
    count = 0
    for k in range(nearest_g.shape[0]):
        g = nearest_g[k]
        if g >= 0 and nearest_t[g] == k:
            t[count] = k
            count += 1
    t = t[:count]
    return t, nearest_g[t]


@numba.njit(cache=True, nogil=True)
def _wahba(e, xy, weights, focal, cx, cy, parity):
    """Wahba's rotation (:func:`~boresight.solve.attitude.wahba_rotation`) of sky
    directions ``e`` onto the camera directions of pixels ``xy`` (7)-(9)."""
    B = np.zeros((3, 3))
    for n in range(e.shape[0]):
        fx = parity * (xy[n, 0] - cx) / focal
        fy = (xy[n, 1] - cy) / focal
        norm = np.sqrt(fx * fx + fy * fy + 1.0)
        f = (fx / norm, fy / norm, 1.0 / norm)
        for i in range(3):
            for j in range(3):
                B[i, j] += weights[n] * f[i] * e[n, j]
    R, settled = polar_rotation(B)  # U·Vᵀ without LAPACK where det B > 0
    if settled:
        return R
    u, _, vt = np.linalg.svd(B)
    if np.linalg.det(u @ vt) < 0:
        u[:, 2] = -u[:, 2]
    return u @ vt


@numba.njit(cache=True, nogil=True)
def _fit(R, focal, cx, cy, parity, e, xy, scale, fit_focal, fit_centre, max_centre_sigma,
         iterations):
    """refine.refine_camera: with the centre only where the fit determines it to better
    than ``max_centre_sigma`` in both axes, else again without it."""
    fit = gauss_newton(R, focal, cx, cy, parity, e, xy, scale, fit_focal, fit_centre,
                       iterations)
    if fit_centre:
        errors = parameter_errors(fit[4], fit[5], e.shape[0])
        c = 4 if fit_focal else 3
        if not (errors[c] <= max_centre_sigma and errors[c + 1] <= max_centre_sigma):
            return gauss_newton(R, focal, cx, cy, parity, e, xy, scale, fit_focal, False,
                                iterations), False
    return fit, fit_centre


@numba.njit(cache=True, nogil=True)
def within_reach(t_xy, g_xy, reach):
    """Indices (ascending) of the ``g_xy`` that may lie within ``reach`` of a ``t_xy``:
    every one that does, and some up to twice as far (those in the 3×3 cells, of side
    ``reach`` or more, around a t's cell: :func:`~boresight.solve.kernels.marked_cells`;
    no distance is computed)."""
    n_t, n_g = t_xy.shape[0], g_xy.shape[0]
    out = np.empty(n_g, dtype=np.int64)
    if n_t == 0 or n_g == 0:
        return out[:0]
    x0, y0, inverse, nx, ny, _, marked = marked_cells(t_xy, reach)
    count = 0
    for g in range(n_g):
        u, v = (g_xy[g, 0] - x0) * inverse, (g_xy[g, 1] - y0) * inverse
        if u >= 0.0 and v >= 0.0 and u < nx and v < ny and marked[int(v) * nx + int(u)]:
            out[count] = g
            count += 1
    return out[:count]


@numba.njit(cache=True, nogil=True)
def largest_shift(R0, focal0, cx0, cy0, R, focal, cx, cy, parity, width, height):
    """How far (pixels) the frame's corners and centre move from one camera to another:
    each point turned to the sky by the first and projected by the second."""
    shift = 0.0
    for u, v in ((-0.5, -0.5), (width - 0.5, -0.5), (-0.5, height - 0.5),
                 (width - 0.5, height - 0.5), ((width - 1) / 2, (height - 1) / 2)):
        fx, fy = parity * (u - cx0) / focal0, (v - cy0) / focal0
        ex = R0[0, 0] * fx + R0[1, 0] * fy + R0[2, 0]  # R0ᵀ·f (f unnormalised)
        ey = R0[0, 1] * fx + R0[1, 1] * fy + R0[2, 1]
        ez = R0[0, 2] * fx + R0[1, 2] * fy + R0[2, 2]
        gx = R[0, 0] * ex + R[0, 1] * ey + R[0, 2] * ez
        gy = R[1, 0] * ex + R[1, 1] * ey + R[1, 2] * ez
        gz = R[2, 0] * ex + R[2, 1] * ey + R[2, 2] * ez
        if not gz > 0.0:
            return np.inf
        shift = max(shift, np.hypot(parity * focal * gx / gz + cx - u,
                                    focal * gy / gz + cy - v))
    return shift


@numba.njit(cache=True, nogil=True)
def _matched(R, focal, cx, cy, parity, e, keys, xy, bins, radius, width, height):
    """The list ``e`` projected with the camera given and matched with the frame's stars
    ``xy`` (binned in ``bins``; :func:`~boresight.solve.kernels.neighbours_in`, each star
    of ``e`` keyed by ``keys``): the indices of those inside the frame, their positions
    and the neighbours."""
    projected, inside = pinhole(R, focal, cx, cy, parity, e, width, height)
    g_xy = take_rows(projected, inside)
    return inside, g_xy, neighbours_in(bins, xy, g_xy, radius, take(keys, inside))


def no_first() -> tuple:
    """:func:`finish_rounds`' ``first`` when no matching was made with its camera."""
    return False, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)


@numba.njit(cache=True, nogil=True)
def finish_rounds(R, focal, cx, cy, parity, e_deep, keys, xy, sigma, radius, width, height,
                  rounds, fit_focal, fit_centre, max_centre_sigma, iterations, slack,
                  projected, bins, first, reach_from):
    """Up to ``rounds`` rounds of matching and refitting (see the module docstring).

    ``e_deep`` are the deep list's unit vectors, ``keys`` their catalog rows (empty
    when ``e_deep`` is in their order: :func:`~boresight.solve.kernels.neighbours_within`),
    ``xy`` the frame's stars, ``sigma`` each star's σ (ones for equal weights).  Of
    the deep list only the stars that fall within ``slack`` pixels of the frame (a
    rectangle) with the camera given can match in any round (the verification's
    :func:`~boresight.solve.footprint.frame_view` holds only those): the rounds
    project those alone, and of
    those only the ones within ``slack`` of a frame star (:func:`within_reach`)
    while the fits have moved the frame (:func:`largest_shift`) by less than half
    of ``slack`` − ΔR, which none of them can have come within ΔR of; the whole list
    again once a fit moves it more.  The final projection is of them all.

    A round matches the stars with the deep list projected in the frame and stops
    the rounds when fewer than four match or the matches did not change; otherwise
    it fits (Wahba's attitude first in round 0), drops the matches beyond
    ``max(3·scale·σ, 0.1·ΔR)`` and fits again if any were.  ``scale`` is
    1.4826 × the median error (in units of each star's σ) / √ln 4, the Rayleigh
    median's σ times 1.4826, as the Python rounds had it: the cut is at 4.4σ of
    Gaussian errors, not 3σ.

    ``projected`` are the positions of ``e_deep`` with the camera given
    (:func:`~boresight.solve.kernels.pinhole`: the verification made them already), or
    an empty (0, 2) array to have them made here; ``bins`` are ``xy`` binned for every
    round's matching (:func:`~boresight.solve.kernels.frame_bins` within ``radius``).
    ``first`` is (given, t, rows): when given, the first round's matching already made
    with the camera given (the verification's, of every frame star with the deep list
    inside the frame, ``projected`` its positions), the mutual pairs' stars t and their
    indices into ``e_deep``, which the first round takes instead of matching again
    (:func:`no_first` where there is none).  The rounds look only at the stars within
    reach when at least ``reach_from`` of the list lie within ``slack`` of the frame.

    Returns R, Φ, the centre, JᵀJ and rᵀr of the last fit with its star count
    and whether it fitted Φ and the centre (``refits`` 0 when none was made),
    then the final projection: positions of the deep list in the frame, their
    indices into ``e_deep``, :func:`~boresight.solve.kernels.neighbours_within`
    of the frame's stars with them, and the paper's counts of those pairs.
    """
    if projected.shape[0] != e_deep.shape[0]:  # not given (the verification's, at this R)
        projected = pinhole(R, focal, cx, cy, parity, e_deep, 0.0, 0.0)[0]
    near = np.empty(projected.shape[0], dtype=np.int64)
    n_near = 0
    for k in range(projected.shape[0]):
        u, v = projected[k, 0], projected[k, 1]
        if -slack <= u <= width + slack and -slack <= v <= height + slack:
            near[n_near] = k
            n_near += 1
    near = near[:n_near]
    if n_near < projected.shape[0]:  # (the verification's view holds only those)
        e_deep = take_rows(e_deep, near)
        keys = take(keys, near) if keys.shape[0] else near
    elif keys.shape[0] == 0:
        keys = near
    # Only the stars within ``slack`` of a frame star can match in a round that moves the
    # frame by less than half of slack − ΔR: the rounds project those alone while
    # theirs do (each fit's move is checked), and the whole list once it does not.
    # (Not for a short list, whose projection costs less than finding those stars.)
    allowed_shift = 0.5 * (slack - radius)
    reach = allowed_shift > 0 and n_near >= reach_from
    if reach:
        close = within_reach(xy, take_rows(projected, near), slack)
        e_close, keys_close = take_rows(e_deep, close), take(keys, close)
    else:
        close, e_close, keys_close = (np.empty(0, dtype=np.int64), np.empty((0, 3)),
                                      np.empty(0, dtype=np.int64))
    R0, focal0, cx0, cy0 = R.copy(), focal, cx, cy
    R = R.copy()
    A = np.zeros((3, 3))
    rr = 0.0
    fit_stars = 0
    focal_fitted = centre_fitted = False
    refits = 0
    previous_t = np.zeros(0, dtype=np.int64)
    previous_rows = np.zeros(0, dtype=np.int64)
    final = False  # whether the last matching was the final projection's (below)
    for round_ in range(rounds):
        if round_ == 0 and first[0]:  # made with this camera (by the verification)
            t, rows = first[1], first[2]
        else:
            inside, g_xy, found = _matched(R, focal, cx, cy, parity,
                                           e_close if reach else e_deep,
                                           keys_close if reach else keys, xy, bins, radius,
                                           width, height)
            t, g = mutual_pairs(found[2], found[3])
            rows = take(close, take(inside, g)) if reach else take(inside, g)
            final = not reach  # the whole list with this camera
        if t.shape[0] < 4 or (round_ > 0 and _same(t, previous_t)
                              and _same(rows, previous_rows)):
            break  # the final projection below, of the whole list, with this camera
        final = False  # a fit follows: another camera
        previous_t, previous_rows = t, rows
        e = take_rows(e_deep, rows)
        matched_xy = take_rows(xy, t)
        sigma_t = take(sigma, t)
        if round_ == 0:
            R = _wahba(e, matched_xy, 1.0 / sigma_t**2, focal, cx, cy, parity)
        m = t.shape[0]
        keep = np.ones(m, dtype=np.bool_)
        error = np.empty(m)  # each match's error in its σ, and which are kept, a pass
        clipped = np.empty(m, dtype=np.bool_)
        scale_t = 1.0 / sigma_t
        passes = 0
        while True:  # fit; drop the matches beyond 3 sigma and fit again, if any
            kept = true_indices(keep)
            n_keep = kept.shape[0]
            with_focal = fit_focal and n_keep >= 6
            if n_keep == m:  # every match: the round's own arrays
                e_kept, xy_kept, scale_kept = e, matched_xy, scale_t
            else:
                e_kept, xy_kept = take_rows(e, kept), take_rows(matched_xy, kept)
                scale_kept = take(scale_t, kept)
            fit, with_centre = _fit(R, focal, cx, cy, parity, e_kept, xy_kept, scale_kept,
                                    with_focal, fit_centre and n_keep >= 10,
                                    max_centre_sigma, iterations)
            fit_stars = n_keep
            passes += 1
            # Each match's error at the fit (pinhole's prediction, no array made).
            for i in range(m):
                x, y = pixel_of(fit[0], fit[1], fit[2], fit[3], parity, e[i, 0], e[i, 1],
                                 e[i, 2])
                dx, dy = x - matched_xy[i, 0], y - matched_xy[i, 1]
                error[i] = np.sqrt(dx ** 2 + dy ** 2) / sigma_t[i]
            scale = 1.4826 * _median(error if n_keep == m else take(error, kept)) / RAYLEIGH_MEDIAN
            unchanged = True
            for i in range(m):
                clipped[i] = error[i] * sigma_t[i] <= np.maximum(3.0 * scale * sigma_t[i],
                                                                 0.1 * radius)
                unchanged = unchanged and clipped[i] == keep[i]
            if passes == 2 or unchanged:
                break
            keep[:] = clipped
        R, focal, cx, cy, A, rr = fit
        focal_fitted, centre_fitted = with_focal, with_centre
        refits += 1
        if reach and largest_shift(R0, focal0, cx0, cy0, R, focal, cx, cy, parity, width,
                                   height) > allowed_shift:
            reach = False
    if not final:  # else the round that ended the rounds made it: the same, once
        inside, g_xy, found = _matched(R, focal, cx, cy, parity, e_deep, keys, xy, bins,
                                       radius, width, height)
    return (R, focal, cx, cy, A, rr, fit_stars, focal_fitted, centre_fitted, refits, g_xy,
            take(near, inside), found, paper_counts(found[0], found[1]))
