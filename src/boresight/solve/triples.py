"""The loop over triples of frame stars, compiled (numba): steps 1-4 of
:mod:`boresight.solve.lost_in_space` in one call.

For each triple i0 < i1 < i2 of the brightest stars, in the paper's order, the sides
(13) are computed from the unit vectors (7)-(9); a triple with a side beyond the pair
catalog's reach, or shorter than ``min_side_px``, is skipped.  Each usable triple is
looked for in the magnitude tiers of the pair catalog (:func:`tiers_for`), smallest
first: the windows (14) on the tier's pairs by two binary searches, the join into D3
(:func:`~boresight.solve.join.candidate_triangles`; the triangles a smaller tier
had are dropped), and the screening and verification of the rest
(:func:`~boresight.solve.examine.examine_candidates`).  As Python this loop had cost
a dozen calls a triple, tens of microseconds each when the code is cold.

Beyond the paper, before that loop, the brightest stars' triples with sides small
enough are looked up in the pattern index of frames of this size
(:mod:`boresight.catalog.patterns`: the paper's D3 of the catalog's locally
brightest stars, in microseconds) and their candidates examined the same way
(:func:`_in_patterns`); the join runs only where none of them is accepted.
"""

import numba
import numpy as np

from boresight.catalog.patterns import look_up
from boresight.solve.clock import clock
from boresight.solve.examine import examine_candidates, nothing_accepted
from boresight.solve.join import candidate_triangles
from boresight.solve.kernels import camera_vectors

FOUND, RAN_OUT, TIMED_OUT = 0, 1, 2
"""How :func:`search_triples` ended: a candidate accepted, the triples or the budget
run out, or past the deadline."""

HAIR = 1e-9
"""Radians the window of d12 is widened by where it only rules stars out of the join
(:func:`~boresight.solve.join.candidate_triangles` tests the side itself by the dot
product, whose rounding differs from the pair catalog's separations by far less)."""


@numba.njit(cache=True, nogil=True)
def tiers_for(rank, tier_stars, frames_on_sky, counts, step, use_tiers):
    """The largest tier index (into ``counts``, descending from the whole bright list) a
    triple whose faintest star is the frame's ``rank``-th brightest is looked for in
    first: the smallest tier holding ``tier_stars``·rank catalog stars a frame of this
    size (``frames_on_sky`` of them cover the sky) on the sky's average; 0 (the whole
    list only) without tiers.  The triple is then looked for in that tier and every
    larger one in turn."""
    if not use_tiers:
        return 0
    needed = tier_stars * rank * frames_on_sky
    k = 0
    while k + 1 < counts.shape[0] and counts[k] / step >= needed:
        k += 1
    return k


@numba.njit(cache=True, nogil=True)
def _unit_vectors(xy, focal, cx, cy):
    """The unit vectors F (7)-(9) of the frame's stars at parity +1."""
    f = np.empty((xy.shape[0], 3))
    camera_vectors(xy[:, 0] - cx, xy[:, 1] - cy, focal, 1.0, 0, xy.shape[0], f)
    return f


@numba.njit(cache=True, nogil=True)
def _side(f, xy, a, b):
    """The angle (13) between stars a and b, and their distance in pixels."""
    dot = f[a, 0] * f[b, 0] + f[a, 1] * f[b, 1] + f[a, 2] * f[b, 2]
    return np.arccos(min(1.0, max(-1.0, dot))), np.hypot(xy[a, 0] - xy[b, 0],
                                                         xy[a, 1] - xy[b, 1])


@numba.njit(cache=True, nogil=True)
def unknown_sides(stars):
    """The tables of the sides of the first ``stars`` stars, (stars, stars) angles and
    distances in pixels, none made yet (NaN; 0 on the diagonal): :func:`known_side`
    makes each when first read, for a solve whose first triples are accepted reads
    three of the 435 of 30 stars, and an arc cosine costs tens of nanoseconds."""
    angle = np.full((stars, stars), np.nan)
    px = np.full((stars, stars), np.nan)
    for a in range(stars):
        angle[a, a] = px[a, a] = 0.0
    return angle, px


@numba.njit(cache=True, nogil=True)
def known_side(f, xy, angle, px, a, b):
    """:func:`_side` of stars a and b from the tables (:func:`unknown_sides`), made and
    kept there when not yet."""
    if np.isnan(angle[a, b]):
        angle[a, b], px[a, b] = _side(f, xy, a, b)
        angle[b, a], px[b, a] = angle[a, b], px[a, b]
    return angle[a, b], px[a, b]


@numba.njit(cache=True, nogil=True)
def all_sides(f, xy, angle, px):
    """Every side of the tables (:func:`unknown_sides`) made."""
    stars = angle.shape[0]
    for a in range(stars):
        for b in range(a + 1, stars):
            known_side(f, xy, angle, px, a, b)


@numba.njit(cache=True, nogil=True)
def _newer(d3, examined):
    """The triangles of ``d3`` with a star outside the brightest ``examined`` (those a
    smaller tier did not hold)."""
    keep = np.empty(d3.shape[0], dtype=np.bool_)
    for k in range(d3.shape[0]):
        keep[k] = max(d3[k, 0], d3[k, 1], d3[k, 2]) >= examined
    return d3[keep]


@numba.njit(cache=True, nogil=True)
def ordered_triples(angle, stars, cheap_first, tier_stars, frames_on_sky, counts, step,
                    use_tiers, small_perimeter):
    """The triples i0 < i1 < i2 of the first ``stars`` stars (``angle`` their sides,
    :func:`all_sides`) in the order they are tried:
    the paper's (i2, then i1, then i0 ascending), or, with ``cheap_first``, the same
    triples stably sorted by what their first look-up costs: the square of the pairs
    of its first tier (:func:`tiers_for`) times their perimeter (radians), or times
    ``small_perimeter`` for a smaller one.  The smaller triangles of a tier thus keep
    the paper's order among themselves: the brightest first, and none preferred for
    being tiny (its two-star R would be poor far from it)."""
    n = stars * (stars - 1) * (stars - 2) // 6
    out = np.empty((n, 3), dtype=np.int64)
    cost = np.empty(n)
    k = 0
    for i2 in range(2, stars):
        size = counts[tiers_for(i2 + 1, tier_stars, frames_on_sky, counts, step, use_tiers)]
        for i1 in range(1, i2):
            for i0 in range(i1):
                out[k, 0], out[k, 1], out[k, 2] = i0, i1, i2
                perimeter = angle[i0, i1] + angle[i0, i2] + angle[i1, i2]
                cost[k] = float(size) ** 2 * max(perimeter, small_perimeter)
                k += 1
    if cheap_first:
        out = out[np.argsort(cost, kind="mergesort")]
    return out


@numba.njit(cache=True, nogil=True)
def _examined(d3, i0, i1, i2, measured_sum, bright, xy, quick_stars, focal_px, cx, cy,
              parity_only, radius_px, quick_first, quick_tails, grid, verify_stars, width,
              height, margin, row_limit, cone, cuts, by_probability, threshold, iterations,
              slack, candidates, best, best_R, best_parity, bins):
    """A triple's candidates ``d3`` examined (:func:`examine_candidates`, the candidates
    so far and these its trials; ``bins`` the brightest ``verify_stars`` binned): the
    candidates, the outcome, and the best verified probability with its R and parity."""
    candidates += d3.shape[0]
    found = examine_candidates(
        d3, bright, xy, i0, i1, i2, quick_stars, focal_px, cx, cy, measured_sum, parity_only,
        radius_px, quick_first, quick_tails, *grid, verify_stars, width, height, margin,
        row_limit, *cone, candidates, cuts, by_probability, threshold, best, iterations, slack,
        bins)
    if found[11]:  # a candidate here was the best verified so far
        best, best_R, best_parity = found[8], found[9], found[10]
    return candidates, found, best, best_R, best_parity


@numba.njit(cache=True, nogil=True)
def _in_patterns(f, angle, px, brightest, pattern_side, min_side_px, tolerance, relative,
                 patterns, bright, xy, quick_stars, focal_px, cx, cy, parity_only,
                 radius_px, quick_first, quick_tails, grid, verify_stars, width, height, margin,
                 row_limit, cone, cuts, by_probability, threshold, iterations, slack,
                 deadline, candidates, best, best_R, best_parity, found, bins):
    """The triples of the ``brightest`` stars (``f`` their unit vectors, ``angle`` and
    ``px`` the tables of their sides, :func:`unknown_sides`) in the paper's order, each
    with no side beyond ``pattern_side`` nor below ``min_side_px`` looked up in the
    pattern index (:func:`~boresight.catalog.patterns.look_up`) and its candidates
    examined, until one is accepted: how it ended (FOUND, RAN_OUT, TIMED_OUT), the
    look-ups made, the candidates, the triple, the outcome, the best verified
    probability with its R and parity, and the seconds of the look-ups and of the
    examinations."""
    looked = 0
    joining = examining = 0.0
    for i2 in range(2, brightest):
        for i1 in range(1, i2):
            for i0 in range(i1):
                # (A side made already is read here: a call passes four arrays, each
                # an atomic reference count in and out.)
                d01, p01 = angle[i0, i1], px[i0, i1]
                if np.isnan(d01):
                    d01, p01 = known_side(f, xy, angle, px, i0, i1)
                if d01 > pattern_side or p01 < min_side_px:
                    continue
                d02, p02 = angle[i0, i2], px[i0, i2]
                if np.isnan(d02):
                    d02, p02 = known_side(f, xy, angle, px, i0, i2)
                if d02 > pattern_side or p02 < min_side_px:
                    continue
                d12, p12 = angle[i1, i2], px[i1, i2]
                if np.isnan(d12):
                    d12, p12 = known_side(f, xy, angle, px, i1, i2)
                if d12 > pattern_side or p12 < min_side_px:
                    continue
                began = clock()
                if began > deadline:
                    return (TIMED_OUT, looked, candidates, i0, i1, i2, found, best, best_R,
                            best_parity, joining, examining)
                looked += 1
                d3 = look_up(d01, d02, d12, tolerance, relative, *patterns)
                joined = clock()
                joining += joined - began
                if d3.shape[0] == 0:
                    continue
                candidates, found, best, best_R, best_parity = _examined(
                    d3, i0, i1, i2, d01 + d02 + d12, bright, xy, quick_stars, focal_px, cx, cy,
                    parity_only, radius_px, quick_first, quick_tails, grid, verify_stars, width,
                    height, margin, row_limit, cone, cuts, by_probability, threshold,
                    iterations, slack, candidates, best, best_R, best_parity, bins)
                examining += clock() - joined
                if found[0] >= 0:
                    return (FOUND, looked, candidates, i0, i1, i2, found, best, best_R,
                            best_parity, joining, examining)
    return (RAN_OUT, looked, candidates, 0, 1, 2, found, best, best_R, best_parity, joining,
            examining)


@numba.njit(cache=True, nogil=True)
def _look_up(i0, i1, i2, d01, d02, d12, tolerance, relative, max_candidates, tier_stars,
             frames_on_sky, step, use_tiers, tiers, bright, xy, quick_stars, focal_px, cx,
             cy, parity_only,
             radius_px, quick_first, quick_tails, grid, verify_stars, width, height, margin,
             row_limit, cone, cuts, by_probability, threshold, iterations, slack, candidates,
             best, best_R, best_parity, found, bins):
    """One triple looked for in its tiers, smallest first, its candidates examined
    (steps 2-4): whether one was accepted, the candidates examined so far, the last
    examination's outcome, the best verified probability with its R and parity, and
    the seconds of the joins and of the examinations."""
    (counts, whole_sep, whole_first, whole_second, start, tier_sep, tier_first,
     tier_second) = tiers
    # Each side's window: N_σ·Δx/Φ, and the focal length's relative uncertainty of it.
    t01, t02, t12 = (tolerance + relative * d01, tolerance + relative * d02,
                     tolerance + relative * d12)
    cos_low = np.cos(min(d12 + t12, np.pi))
    cos_high = np.cos(max(d12 - t12, 0.0))
    examined = 0
    joining = examining = 0.0
    began = clock()
    for tier in range(tiers_for(i2 + 1, tier_stars, frames_on_sky, counts, step, use_tiers),
                      -1, -1):
        if tier == 0:
            sep, first, second = whole_sep, whole_first, whole_second
        else:
            a, b = start[tier - 1], start[tier]
            sep, first, second = tier_sep[a:b], tier_first[a:b], tier_second[a:b]
        lo1 = np.searchsorted(sep, d01 - t01, side="left")
        hi1 = np.searchsorted(sep, d01 + t01, side="right")
        lo2 = np.searchsorted(sep, d02 - t02, side="left")
        hi2 = np.searchsorted(sep, d02 + t02, side="right")
        lo3 = np.searchsorted(sep, d12 - t12 - HAIR, side="left")
        hi3 = np.searchsorted(sep, d12 + t12 + HAIR, side="right")
        d3 = candidate_triangles(first[lo1:hi1], second[lo1:hi1], first[lo2:hi2],
                                 second[lo2:hi2], first[lo3:hi3], second[lo3:hi3],
                                 bright[:counts[tier]], cos_low, cos_high, max_candidates)
        if examined:
            d3 = _newer(d3, examined)
        joined = clock()
        joining += joined - began
        if d3.shape[0]:
            candidates, found, best, best_R, best_parity = _examined(
                d3, i0, i1, i2, d01 + d02 + d12, bright, xy, quick_stars, focal_px, cx, cy,
                parity_only, radius_px, quick_first, quick_tails, grid, verify_stars, width,
                height, margin, row_limit, cone, cuts, by_probability, threshold, iterations,
                slack, candidates, best, best_R, best_parity, bins)
        began = clock()
        examining += began - joined
        if d3.shape[0] and found[0] >= 0:
            return True, candidates, found, best, best_R, best_parity, joining, examining
        examined = counts[tier]
    return False, candidates, found, best, best_R, best_parity, joining, examining


@numba.njit(cache=True, nogil=True)
def search_triples(xy, focal_px, cx, cy, width, height, tolerance, relative, largest,
                   min_side_px, triangle_stars, budget, max_candidates, tier_stars,
                   frames_on_sky, step, use_tiers, tiers, bright, quick_stars, parity_only,
                   radius_px, quick_first,
                   quick_tails, grid, verify_stars, margin, row_limit, cone, cuts,
                   by_probability, threshold, iterations, deadline, cheapest_first,
                   small_perimeter, slack, patterns, pattern_side, bins):
    """Try triples until a candidate is accepted, the stars or the ``budget`` of
    triangles run out, or :func:`clock` passes ``deadline`` (see the module docstring
    and :func:`boresight.solve.lost_in_space._solve` for the arguments).

    With ``pattern_side`` > 0 the triples of the brightest ``triangle_stars`` with no
    side beyond it are looked up first in the pattern index (``patterns``,
    :meth:`~boresight.catalog.patterns.PatternIndex.arrays`; :func:`_in_patterns`).
    Then the joins: the triples of the brightest ``triangle_stars`` come first, in
    :func:`ordered_triples`' order; then, while the budget lasts (where some of those
    could not be looked up), those with a fainter third star, in the paper's order.
    The triangles reported count the look-ups and the joins; the budget, the joins.

    ``tolerance`` is the windows' half-width N_σ·Δx/Φ (radians) and ``relative`` the
    focal length's relative uncertainty, which widens the window of a side d by
    ``relative``·d (0: the paper's windows).

    ``tiers`` is :meth:`~boresight.catalog.pairs.PairTiers.arrays`, ``grid`` the quick
    test's :meth:`~boresight.catalog.neargrid.NearGrid.arrays` and ``cone`` the deep
    list's :meth:`~boresight.catalog.skygrid.SkyGrid.footprint_arrays`; the deep list of
    a candidate is kept within ``slack`` pixels of its frame (what the finish uses);
    ``bins`` are the brightest ``verify_stars`` binned for their matching
    (:func:`~boresight.solve.kernels.frame_bins` within ``radius_px``), made once.

    Returns how it ended (FOUND, RAN_OUT, TIMED_OUT), the triangles tried and the
    candidates examined, the accepted triple and :func:`examine_candidates`' outcome
    for it (when FOUND), the smallest false-match probability verified with its R and
    parity (inf when none was), and the seconds spent making D3 and examining it.
    """
    f = _unit_vectors(xy, focal_px, cx, cy)
    count = xy.shape[0]
    triangles = candidates = 0
    best, best_R, best_parity = np.inf, np.eye(3), 1
    found = nothing_accepted(best, best_R, best_parity, False)  # no candidate yet
    joining = examining = 0.0
    brightest = min(count, triangle_stars)
    angle, px = unknown_sides(brightest)
    if pattern_side > 0:  # the pattern index first (beyond the paper)
        (end, triangles, candidates, i0, i1, i2, found, best, best_R, best_parity, joining,
         examining) = _in_patterns(
            f, angle, px, brightest, pattern_side, min_side_px, tolerance, relative, patterns,
            bright, xy,
            quick_stars, focal_px, cx, cy, parity_only, radius_px, quick_first, quick_tails,
            grid, verify_stars, width, height, margin, row_limit, cone, cuts, by_probability,
            threshold, iterations, slack, deadline, candidates, best, best_R, best_parity,
            found, bins)
        if end != RAN_OUT:
            return (end, triangles, candidates, i0, i1, i2, found, best, best_R, best_parity,
                    joining, examining)
    looked = triangles
    triangles = 0
    all_sides(f, xy, angle, px)
    first = ordered_triples(angle, brightest, cheapest_first, tier_stars, frames_on_sky,
                            tiers[0], step, use_tiers, small_perimeter)
    k = 0
    fainter = (brightest, 1, -1)  # (i2, i1, i0) before the first triple past those
    while True:
        if k < first.shape[0]:
            i0, i1, i2 = first[k, 0], first[k, 1], first[k, 2]
            k += 1
        else:  # the next triple in the paper's order, its third star past the brightest
            i2, i1, i0 = fainter
            i0 += 1
            if i0 >= i1:
                i1, i0 = i1 + 1, 0
                if i1 >= i2:
                    i2, i1 = i2 + 1, 1
                    if triangles >= budget:
                        break
            if i2 >= count:  # (with no more stars than triangle_stars, at once)
                break
            fainter = (i2, i1, i0)
        if i2 < brightest:  # one of the first triples: its sides are made
            d01, p01 = angle[i0, i1], px[i0, i1]
            d02, p02 = angle[i0, i2], px[i0, i2]
            d12, p12 = angle[i1, i2], px[i1, i2]
        else:
            d01, p01 = _side(f, xy, i0, i1)
            d02, p02 = _side(f, xy, i0, i2)
            d12, p12 = _side(f, xy, i1, i2)
        if (d01 >= largest or d02 >= largest or d12 >= largest or p01 < min_side_px
                or p02 < min_side_px or p12 < min_side_px):
            continue
        if triangles >= budget:
            break
        if clock() > deadline:
            return (TIMED_OUT, looked + triangles, candidates, i0, i1, i2, found, best, best_R,
                    best_parity, joining, examining)
        triangles += 1
        accepted, candidates, found, best, best_R, best_parity, joined, examined = _look_up(
            i0, i1, i2, d01, d02, d12, tolerance, relative, max_candidates, tier_stars,
            frames_on_sky, step, use_tiers, tiers, bright, xy, quick_stars, focal_px, cx, cy,
            parity_only,
            radius_px, quick_first, quick_tails, grid, verify_stars, width, height, margin,
            row_limit, cone, cuts, by_probability, threshold, iterations, slack, candidates,
            best, best_R, best_parity, found, bins)
        joining += joined
        examining += examined
        if accepted:
            return (FOUND, looked + triangles, candidates, i0, i1, i2, found, best, best_R,
                    best_parity, joining, examining)
    return (RAN_OUT, looked + triangles, candidates, 0, 1, 2, found, best, best_R, best_parity,
            joining, examining)
