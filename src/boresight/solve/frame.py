"""A frame's whole solve as one compiled call (numba): the search over triples
(:func:`~boresight.solve.triples.search_triples`), then the finish's rounds on the
accepted candidate (:func:`~boresight.solve.rounds.finish_rounds`) and the list of
matches with their residuals.

From Python each of those had been a call with its own arguments checked and its
results boxed, and the glue between them (the candidate, the matches, the residuals)
a dozen numpy calls: a hundred microseconds a frame, and several times that when the
code is cold, as it is for a frame fresh from a camera.
"""

import numba
import numpy as np

from boresight.solve.clock import clock
from boresight.solve.examine import paper_criterion
from boresight.solve.fitting import parameter_errors
from boresight.solve.footprint import centre_cone, frame_view
from boresight.solve.rounds import finish_rounds, mutual_pairs
from boresight.solve.triples import FOUND, RAN_OUT, search_triples

GOOD, NOT_FINITE, BAD_SIGMA = 0, 1, 2
"""What :func:`stars_table` found of its input."""


@numba.njit(cache=True, nogil=True)
def stars_table(x, y, sigma):
    """The star positions as the (N, 2) table the solve reads, and each star's σ (ones
    where ``sigma`` is empty: equal weights), with NOT_FINITE when a position is NaN or
    infinite and BAD_SIGMA when a σ is not positive and finite (GOOD otherwise)."""
    n = x.shape[0]
    xy = np.empty((n, 2))
    weights = np.ones(n) if sigma.shape[0] == 0 else sigma
    code = GOOD
    for k in range(n):
        xy[k, 0], xy[k, 1] = x[k], y[k]
        if not (np.isfinite(x[k]) and np.isfinite(y[k])):
            code = NOT_FINITE
        elif code == GOOD and not (np.isfinite(weights[k]) and weights[k] > 0):
            code = BAD_SIGMA
    return code, xy, weights


@numba.njit(cache=True, nogil=True)
def solve_frame(x, y, sigma, deadline, *constants):
    """The stars checked and tabled (:func:`stars_table`; ``sigma`` empty for equal
    weights) and solved (:func:`solve_table`, the ``deadline`` and its ``constants``),
    in one call from Python: each call from Python costs microseconds, tens of them
    when the code is cold.  Returns :func:`stars_table`'s code and, where it is GOOD,
    :func:`solve_table`'s outcome (else an outcome of nothing solved: refuse the
    input)."""
    code, xy, weights = stars_table(x, y, sigma)
    if code != GOOD:
        return code, _nothing_solved()
    return code, solve_table(xy, weights, deadline, *constants)


@numba.njit(cache=True, nogil=True)
def _nothing_solved():
    """:func:`solve_table`'s outcome of no frame: no triple tried, no candidate, no
    finish."""
    search = (RAN_OUT, 0, 0, np.inf, np.eye(3), 1, 0.0, 0.0)
    finish = (np.eye(3), 0.0, 0.0, 0.0, False, False, 0, np.zeros(0), (0, 0, 0, 0, 0, 0, 0),
              np.zeros((2, 0), dtype=np.int64), np.zeros((5, 0)), np.nan, 0.0)
    return search, (1, 1.0, False), finish


@numba.njit(cache=True, nogil=True)
def solve_table(xy, sigma, deadline, focal_px, cx, cy, width, height, tolerance, largest,
                min_side_px, triangle_stars, budget, max_candidates, tier_stars, frames_on_sky,
                step, use_tiers, tiers, bright, quick_stars, parity_only, radius_px,
                quick_first, quick_tails, grid, verify_stars, margin, row_limit, cone, cuts,
                by_probability, threshold, iterations, cheapest_first, small_perimeter, rounds,
                refine_focal, fit_centre, max_centre_sigma, slack, patterns, pattern_side):
    """:func:`search_triples` (its arguments, ``sigma`` the stars' σ, ones for equal
    weights, and the ``deadline`` first, the rest what is the same frame after frame of
    a camera), then, when a candidate was accepted, ``rounds`` rounds of the finish
    from its R and Φ (the given Φ when ``refine_focal`` is false) with its parity.

    Returns the search's outcome (how it ended, triangles, candidates, the best
    verified probability with its R and parity, the seconds of the join and of the
    examination), the accepted candidate's (parity, probability, whether its counts
    meet the paper's rule) and then the finish's: R, Φ, centre, whether Φ and the
    centre were fitted and the refits made, the parameters' errors
    (:func:`parameter_errors`, empty when no refit), the final counts, the matched
    stars t (ascending) over their deep-list rows (2, n), their positions x and y
    over the predicted ones and the radial residuals (5, n), the residuals' RMS, and
    the seconds it took.
    """
    (end, triangles, candidates, i0, i1, i2, found, best, best_R, best_parity, joining,
     examining) = search_triples(
        xy, focal_px, cx, cy, width, height, tolerance, largest, min_side_px, triangle_stars,
        budget, max_candidates, tier_stars, frames_on_sky, step, use_tiers, tiers, bright,
        quick_stars, parity_only, radius_px, quick_first, quick_tails, grid, verify_stars,
        margin, row_limit, cone, cuts, by_probability, threshold, iterations, deadline,
        cheapest_first, small_perimeter, slack, patterns, pattern_side)
    search = (end, triangles, candidates, best, best_R, best_parity, joining, examining)
    _, R, parity, phi, probability, counts, deep, deep_e = found[:8]
    candidate = (parity, probability, paper_criterion(counts))
    began = clock()
    if end != FOUND:
        rounds = 0  # the finish below runs on nothing and is not reported
    # The finish starts from the candidate's Φ, where the verification projected the
    # deep list already, or from the given one: its view of the same circle (19).
    start_focal, projected = phi, found[12]
    if not refine_focal and end == FOUND:
        start_focal = focal_px
        deep, deep_e, projected, _ = frame_view(
            *centre_cone(R, float(parity), phi, cx, cy, width, height, margin), R, float(parity),
            focal_px, cx, cy, width, height, slack, row_limit, *cone)
    (R_fit, focal, cx_fit, cy_fit, A, rr, fit_stars, focal_fitted, centre_fitted, refits,
     g_xy, inside, pairs, final_counts) = finish_rounds(
        np.ascontiguousarray(R), start_focal, cx, cy, float(parity), deep_e, deep, xy, sigma,
        radius_px, width, height, rounds, refine_focal, fit_centre, max_centre_sigma,
        iterations, slack, projected)
    errors = parameter_errors(A, rr, fit_stars) if refits else np.zeros(0)
    t, g = mutual_pairs(pairs[2], pairs[3])
    n = t.shape[0]
    # Two arrays rather than seven: each array returned to Python is boxed anew.
    positions = np.empty((5, n))  # x, y, predicted x, predicted y, residual
    stars = np.empty((2, n), dtype=np.int64)  # t, deep-list row
    squares = 0.0
    for k in range(n):
        x, y = xy[t[k], 0], xy[t[k], 1]
        predicted_x, predicted_y = g_xy[g[k], 0], g_xy[g[k], 1]
        residual = np.hypot(x - predicted_x, y - predicted_y)
        positions[0, k], positions[1, k], positions[4, k] = x, y, residual
        positions[2, k], positions[3, k] = predicted_x, predicted_y
        squares += residual * residual
        stars[0, k], stars[1, k] = t[k], deep[inside[g[k]]]
    rmse = np.sqrt(squares / n) if n else np.nan
    finish = (R_fit, focal, cx_fit, cy_fit, focal_fitted, centre_fitted, refits, errors,
              final_counts, stars, positions, rmse, clock() - began)
    return search, candidate, finish
