"""A triple's D3 candidates screened and verified in one compiled call (numba).

For each triple of frame stars the solve had made, in Python, a dozen numpy and
numba calls per candidate it verified: the screening, the order of the
candidates, the proper-rotation and (16)-(17) checks, the centre (19) and its
cone of the deep list G, the projection and matching (18)-(20), the counts, the
false-match probability and, when a candidate fell short, the refit on its
matches.  Each call costs microseconds from Python, tens of them when the code
is cold (a frame fresh from the camera), which made most of a solve's time.
:func:`examine_candidates` is the same computation as one call;
``tests/test_solve.py`` checks it against the steps made one by one.
"""

import numba
import numpy as np

from boresight.solve.fitting import gauss_newton
from boresight.solve.footprint import centre_cone, frame_view
from boresight.solve.kernels import (
    camera_vectors,
    is_proper_rotation,
    order_by_most,
    screen_candidates,
    take,
    take_rows,
    verify_view,
)
from boresight.solve.rounds import mutual_pairs

QUICK_MARGIN = 4
"""The quick test stops looking once a candidate has this many hits more than it needs
(:func:`quick_needed`): chance gives a wrong candidate so many far less than half the
time, and the right one would take every other star's look-up."""


@numba.njit(cache=True, nogil=True)
def quick_needed(quick_tails, candidates, others):
    """The quick-test hits a candidate needs: the fewest (at least 2) for which chance
    gives fewer than half a wrong candidate of ``candidates`` (``quick_tails[k]`` is
    P(X > k + 1) under the Poisson law of chance hits), at most ``others``."""
    for k in range(min(others, quick_tails.shape[0])):
        if quick_tails[k] * candidates <= 0.5:
            return min(max(2, k + 2), others)
    return min(max(2, others), others)


@numba.njit(cache=True, nogil=True)
def paper_criterion(counts):
    """The paper's rule on (T0, T1, T2, G0, G1, G2, GT): more than half of the shorter
    list identified (:attr:`~boresight.solve.verify.MatchCounts.paper_criterion`)."""
    n_t = counts[0] + counts[1] + counts[2]
    n_g = counts[3] + counts[4] + counts[5]
    if n_t == 0 or n_g == 0:
        return False
    if n_t <= n_g:
        return counts[1] + counts[2] > 0.5 * n_t
    return counts[4] + counts[5] > 0.5 * n_g


@numba.njit(cache=True, nogil=True)
def nothing_accepted(best_probability, best_R, best_parity, best_found):
    """:func:`examine_candidates`' outcome when no candidate is accepted (index −1): its
    empty arrays views of one (an allocation each costs more than the rest)."""
    none = np.zeros(0)
    rows = none.view(np.int64)
    return (-1, best_R, 1, 0.0, 1.0, (0, 0, 0, 0, 0, 0, 0), rows, none.reshape((0, 3)),
            best_probability, best_R, best_parity, best_found, none.reshape((0, 2)), rows,
            rows)


@numba.njit(cache=True, nogil=True)
def examine_candidates(d3, bright, xy, i0, i1, i2, quick_stars, focal_px, cx, cy,
                       measured_px_sum, parity_only, radius_px, quick_first, quick_tails,
                       grid_vectors, grid_start, grid_offset, grid_n_ra, grid_reach,
                       verify_stars, width, height, margin, row_limit, cone_vectors,
                       cone_rows_, cone_start, cone_offset, cone_n_ra, cone_band,
                       cone_centres, cone_sin_rho, cone_cos_rho, trials,
                       cuts, by_probability, threshold, best_probability, iterations, slack,
                       bins):
    """Screen a triple's D3 candidates and verify them in order until one is accepted
    (steps 3-4 of :mod:`boresight.solve.lost_in_space`).

    The quick test (:func:`~boresight.solve.kernels.screen_candidates`) looks at
    the brightest ``quick_stars`` frame stars, the triple (i0, i1, i2) first; the
    candidates with enough hits (:func:`quick_needed`) are verified, most hits
    first (ties in D3's order).  A candidate must be a proper rotation and pass
    (16)-(17); then the deep list around its centre, where the frame sees it
    (:func:`~boresight.solve.footprint.frame_view`, within ``slack`` pixels of
    the frame), is matched with the brightest ``verify_stars`` (the list T), and it
    is accepted when the false-match probability of the stars other than the
    triple is at most ``threshold`` (``by_probability``), or else by the paper's
    rule.  One that falls short with at least four mutual matches is refitted on
    them (Gauss–Newton on R, and Φ from six matches) and verified once more.
    ``bins`` are the list T binned for the matching
    (:func:`~boresight.solve.kernels.frame_bins` of the first ``verify_stars`` of ``xy``
    within ``radius_px``), made once a solve.

    Returns the index of the accepted candidate in ``d3`` (−1 when none), its R,
    parity, Φ, probability and counts and the deep list's rows and vectors (those
    within ``slack`` of the frame, in the grid's order); then the smallest
    probability seen, ``best_probability`` included, with its R and parity
    (``best_found`` says whether a candidate here set it); last the deep list's
    positions at the accepted R and Φ (where the finish starts) and the mutual pairs of
    its verification: the stars t of ``xy[:verify_stars]`` and their partners' indices
    into the deep list (empty when none was accepted).
    """
    n_stars = xy.shape[0]
    # The triple and the others among the first quick_stars: quick_stars + 1 of them
    # when a fainter star has joined the triple (i2 ≥ quick_stars).
    stars = np.empty(quick_stars + 3, dtype=np.int64)
    stars[0], stars[1], stars[2] = i0, i1, i2
    s = 3
    # A star within 2ΔR of one of the triangle's is left out of the quick test: it
    # would find that star's catalog partner for every candidate (a bright star
    # detected twice, a list given twice), a hit that confirms nothing.
    twin = 4.0 * radius_px * radius_px
    for k in range(quick_stars):
        if k != i0 and k != i1 and k != i2:
            near = False
            for i in range(3):
                ddx, ddy = xy[k, 0] - xy[stars[i], 0], xy[k, 1] - xy[stars[i], 1]
                near |= ddx * ddx + ddy * ddy < twin
            if not near:
                stars[s] = k
                s += 1
    stars = stars[:s]
    offsets = np.empty((2, s))  # one allocation (each costs more than its use)
    dx, dy = offsets[0], offsets[1]
    for k in range(s):
        dx[k], dy[k] = xy[stars[k], 0] - cx, xy[stars[k], 1] - cy
    # F0 · (F1 × F2) of the triangle's unit vectors (7)-(9) at parity +1: its handedness.
    f = np.empty((4, 3))  # the triangle's vectors, then a candidate's first star's and e0
    e0 = f[3]
    camera_vectors(dx, dy, focal_px, 1.0, 0, 3, f)
    handed_f = (f[0, 0] * (f[1, 1] * f[2, 2] - f[1, 2] * f[2, 1])
                - f[0, 1] * (f[1, 0] * f[2, 2] - f[1, 2] * f[2, 0])
                + f[0, 2] * (f[1, 0] * f[2, 1] - f[1, 1] * f[2, 0]))
    needed = quick_needed(quick_tails, d3.shape[0], s - 3)
    hits, parity, focal, R = screen_candidates(d3, bright, dx, dy, focal_px, measured_px_sum,
                                               handed_f, parity_only, radius_px, quick_first,
                                               grid_vectors, grid_start, grid_offset,
                                               grid_n_ra, grid_reach, needed + QUICK_MARGIN)
    order = order_by_most(hits)  # most hits first, ties in D3's order
    n_t = min(verify_stars, n_stars)
    t_xy = np.ascontiguousarray(xy[:n_t])
    others = np.empty(n_t, dtype=np.int64)
    n_others = 0
    for k in range(n_t):
        if k != i0 and k != i1 and k != i2:
            others[n_others] = k
            n_others += 1
    others = others[:n_others]
    best_R = np.eye(3)
    best_parity = 1
    best_found = False
    for j in range(order.shape[0]):
        c = order[j]
        if hits[c] < needed:
            break
        Rc = R[c].copy()
        p = parity[c]
        phi = focal[c]
        if not is_proper_rotation(Rc, 1e-9):  # det = +1 checked (the paper)
            continue
        # (16)-(17) both ways, on the first star's unit vector at this Φ and parity.
        camera_vectors(dx, dy, phi, float(p), 0, 1, f)
        f0 = f[0]
        for i in range(3):
            e0[i] = Rc[0, i] * f0[0] + Rc[1, i] * f0[1] + Rc[2, i] * f0[2]
        off = 0.0
        for i in range(3):
            off = max(off, abs(Rc[i, 0] * e0[0] + Rc[i, 1] * e0[1] + Rc[i, 2] * e0[2] - f0[i]))
        if off > 1e-12:
            continue
        # The paper's circle (19) is the first R's: a refit projects the same stars.
        cone_x, cone_y, cone_z, radius = centre_cone(Rc, float(p), phi, cx, cy, width, height,
                                                     margin)
        for attempt in range(2):
            deep, deep_e, projected, inside = frame_view(
                cone_x, cone_y, cone_z, radius, Rc, float(p), phi, cx, cy, width, height, slack,
                row_limit, cone_vectors, cone_rows_, cone_start, cone_offset, cone_n_ra,
                cone_band, cone_centres, cone_sin_rho, cone_cos_rho)
            found, counts, probability = verify_view(deep, projected, inside, t_xy, bins,
                                                     radius_px, width * height, others,
                                                     stars[:3], trials, cuts)
            if by_probability:
                accepted = probability <= threshold
            else:
                accepted = paper_criterion(counts)
            if probability < best_probability:
                best_probability, best_R, best_parity, best_found = probability, Rc.copy(), p, True
            t, g = mutual_pairs(found[2], found[3])
            if accepted:
                return (c, Rc, p, phi, probability, counts, deep, deep_e, best_probability,
                        best_R, best_parity, best_found, projected, t, take(inside, g))
            if attempt == 1 or t.shape[0] < 4:
                break
            e = take_rows(deep_e, take(inside, g))
            matched = take_rows(t_xy, t)
            fit = gauss_newton(Rc, phi, cx, cy, float(p), e, matched, np.ones(t.shape[0]),
                               t.shape[0] >= 6, False, iterations)
            Rc, phi = fit[0], fit[1]
    return nothing_accepted(best_probability, best_R, best_parity, best_found)
