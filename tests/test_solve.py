"""Lost-in-space identification (paper 000 §4): the lists, the rotation, simulated frames,
random dots and mirrored images.  The real frames are in ``test_solve_real.py``."""

from itertools import combinations

import numpy as np
import pytest

from boresight.api import CameraModel, angle_between, camera_from_pointing
from boresight.frames.detect import detect_stars
from boresight.frames.simulate import SimulationSettings, simulate_frame
from boresight.solve import fitting, join, kernels
from boresight.solve.attitude import is_rotation, rotation_from_two_pairs, wahba_rotation
from boresight.solve.lost_in_space import SolveSettings, _plan, solve_lost_in_space
from boresight.solve.refine import project, refine_camera
from boresight.solve.verify import Neighbours, match_counts


def _random_rotation(rng):
    return camera_from_pointing(rng.uniform(0, 2 * np.pi), np.arcsin(rng.uniform(-1, 1)),
                                rng.uniform(0, 2 * np.pi))


def test_rotation_from_two_pairs_maps_the_sky_to_the_camera():
    rng = np.random.default_rng(0)
    for _ in range(20):
        R = _random_rotation(rng)
        e = rng.normal(size=(2, 3))
        e /= np.linalg.norm(e, axis=1, keepdims=True)
        f = e @ R.T
        built = rotation_from_two_pairs(e[0], e[1], f[0], f[1])
        assert is_rotation(built)
        np.testing.assert_allclose(built, R, atol=1e-12)  # f = R·e (16)


def test_wahba_rotation_is_the_least_squares_rotation():
    rng = np.random.default_rng(1)
    R = _random_rotation(rng)
    e = rng.normal(size=(30, 3))
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    f = e @ R.T + rng.normal(0, 1e-5, e.shape)
    estimate = wahba_rotation(e, f)
    assert is_rotation(estimate)
    # 30 vectors with 1e-5 rad of noise: about 2e-6 rad of attitude error.
    assert np.degrees(np.arccos((np.trace(estimate.T @ R) - 1) / 2)) * 3600 < 2.0  # arcsec


def test_candidate_triangles_are_the_papers_d3(catalog):
    """The compiled join against the lists D1, D2, D01, D12, D3 built as the paper says."""
    bright = catalog.bright.vectors
    pairs = catalog.pairs
    # A real triangle: Sirius and the next two stars brighter than G 6.5 within 4.5° of it
    # (deep-list rows below info.bright_stars are the same stars in the bright list).
    a, b, c = catalog.cone(bright[0], np.radians(4.5), mag_limit=6.5)[:3]
    sides = [angle_between(bright[a], bright[b]), angle_between(bright[a], bright[c]),
             angle_between(bright[b], bright[c])]
    tolerance = np.radians(0.02)

    def listed(d):
        rows = pairs.window(d - tolerance, d + tolerance)
        both = np.concatenate([np.column_stack([pairs.first[rows], pairs.second[rows]]),
                               np.column_stack([pairs.second[rows], pairs.first[rows]])])
        return both

    d1, d2, d12 = listed(sides[0]), listed(sides[1]), listed(sides[2])
    by_first = {}
    for n0, n2 in d2:
        by_first.setdefault(n0, []).append(n2)
    d01 = [(n0, n1, n2) for n0, n1 in d1 for n2 in by_first.get(n0, ()) if n1 != n2]
    d12_set = {(int(n1), int(n2)) for n1, n2 in d12}
    d3 = {(int(n0), int(n1), int(n2)) for n0, n1, n2 in d01 if (n1, n2) in d12_set}
    w1 = pairs.window(sides[0] - tolerance, sides[0] + tolerance)
    w2 = pairs.window(sides[1] - tolerance, sides[1] + tolerance)
    w12 = pairs.window(sides[2] - tolerance - 1e-9, sides[2] + tolerance + 1e-9)
    cos_low, cos_high = np.cos(sides[2] + tolerance), np.cos(sides[2] - tolerance)
    got = join.candidate_triangles(
        pairs.first[w1], pairs.second[w1], pairs.first[w2], pairs.second[w2],
        pairs.first[w12], pairs.second[w12], bright, cos_low, cos_high, 10**7)
    assert (int(a), int(b), int(c)) in d3
    assert {tuple(int(v) for v in row) for row in got} == d3
    # D12's pairs only rule stars out: any list holding them gives the same D3, the
    # whole pair catalog too; one without them gives none of its triangles.
    wider = pairs.window(sides[2] - 10 * tolerance, sides[2] + 10 * tolerance)
    again = join.candidate_triangles(
        pairs.first[w1], pairs.second[w1], pairs.first[w2], pairs.second[w2],
        pairs.first[wider], pairs.second[wider], bright, cos_low, cos_high, 10**7)
    assert again.tolist() == got.tolist()
    other = pairs.window(sides[2] + 5 * tolerance, sides[2] + 7 * tolerance)
    none = join.candidate_triangles(
        pairs.first[w1], pairs.second[w1], pairs.first[w2], pairs.second[w2],
        pairs.first[other], pairs.second[other], bright, cos_low, cos_high, 10**7)
    assert len(none) < len(got)
    assert (int(a), int(b), int(c)) not in {tuple(int(v) for v in row) for row in none}

    # The order: by n0, then by the D2 pair (2k + orientation), then by the D1 pair;
    # and with the two lists the other way round.
    def entries(rows):
        f, s = pairs.first[rows].tolist(), pairs.second[rows].tolist()
        return ([(2 * k, f[k], s[k]) for k in range(len(f))]
                + [(2 * k + 1, s[k], f[k]) for k in range(len(f))])

    for one, two, third in [(w1, w2, sides[2]), (w2, w1, sides[2])]:
        by_n0 = {}
        for entry, n0, n2 in entries(two):
            by_n0.setdefault(n0, []).append((entry, n2))
        cos_low, cos_high = np.cos(third + tolerance), np.cos(third - tolerance)
        expected = sorted((n0, e2, e1, n1, n2) for e1, n0, n1 in entries(one)
                          for e2, n2 in by_n0.get(n0, ()) if n1 != n2
                          and cos_low <= bright[n1] @ bright[n2] <= cos_high)
        got = join.candidate_triangles(pairs.first[one], pairs.second[one],
                                          pairs.first[two], pairs.second[two],
                                          pairs.first[w12], pairs.second[w12], bright,
                                          cos_low, cos_high, 10**7)
        assert got.tolist() == [[n0, n1, n2] for n0, _, _, n1, n2 in expected]


def test_the_arc_of_a_chord_is_the_angle_between_to_the_last_bits():
    """The screening's side of a catalog triangle (``kernels._arc``: a series in the
    chord below SHORT_CHORD, atan2 above) against 2·arcsin(chord/2) in 80-bit floats of
    the same vectors, from a thousandth of an arcsecond to 180°."""
    from boresight.geometry import unit_vectors

    rng = np.random.default_rng(11)
    angles = np.concatenate([np.geomspace(5e-9, np.pi, 4000), [kernels.SHORT_CHORD]])
    n = len(angles)
    a = unit_vectors(rng.uniform(0, 2 * np.pi, n), np.arcsin(rng.uniform(-1, 1, n)))
    axis = np.cross(a, rng.normal(size=a.shape))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    b = a * np.cos(angles)[:, None] + np.cross(axis, a) * np.sin(angles)[:, None]
    got = np.array([kernels._arc(u, v) for u, v in zip(a, b, strict=True)])
    chord = np.sqrt(np.sum((a.astype(np.longdouble) - b) ** 2, axis=1))
    exact = 2 * np.arcsin(np.minimum(chord / 2, 1))
    short = chord < kernels.SHORT_CHORD
    assert short.sum() > 2000 and (~short).sum() > 500
    relative = np.abs(got - exact) / exact
    assert relative[short].max() < 1e-15  # the series: rounding and 1.4e-16 of truncation
    # atan2 above, as angle_between computes it (far from 0 and π, where both are exact)
    middle = ~short & (angles < 3.1)
    np.testing.assert_allclose(got[middle], angle_between(a[middle], b[middle]), rtol=1e-15)


def test_candidate_screening_is_the_numpy_computation(catalog):
    """The compiled screening (parity, Φ, R from two pairs, quick-test hits) against the
    same steps in numpy and the KD-tree, on the candidates of a real triangle."""
    rng = np.random.default_rng(3)
    camera = CameraModel(5117.0, 1024, 768)
    R_true = camera_from_pointing(np.radians(84.0), np.radians(-2.0), 0.7)
    rows = catalog.cone(R_true[2], np.radians(5.0), mag_limit=6.0)
    xy = project(R_true, camera.focal_length_px, camera.principal_point_px, 1,
                 catalog.stars.vectors[rows])
    inside = (np.abs(xy[:, 0] - 511.5) < 500) & (np.abs(xy[:, 1] - 383.5) < 370)
    xy = np.vstack([xy[inside][:12], rng.uniform(0, 1000, (5, 2))])  # 5 false stars
    f = camera.unproject(xy[:, 0], xy[:, 1])
    side = [angle_between(f[a], f[b]) for a, b in ((0, 1), (0, 2), (1, 2))]
    tolerance = 3.0 / camera.focal_length_px
    pairs = catalog.pairs
    w1 = pairs.window(side[0] - tolerance, side[0] + tolerance)
    w2 = pairs.window(side[1] - tolerance, side[1] + tolerance)
    bright = catalog.bright.vectors
    w12 = pairs.window(side[2] - tolerance - 1e-9, side[2] + tolerance + 1e-9)
    d3 = join.candidate_triangles(pairs.first[w1], pairs.second[w1], pairs.first[w2],
                                     pairs.second[w2], pairs.first[w12], pairs.second[w12],
                                     bright, np.cos(side[2] + tolerance),
                                     np.cos(side[2] - tolerance), 10**6)
    assert 50 < len(d3) < 10**6
    radius_px = 3.0
    grid = catalog.near_grid(1.5 * radius_px / camera.focal_length_px)
    handed_f = np.dot(f[0], np.cross(f[1], f[2]))
    screening = (d3, bright, xy[:, 0] - 511.5, xy[:, 1] - 383.5, camera.focal_length_px,
                 sum(side), handed_f, 0, radius_px, 3, *grid.arrays())
    hits, parity, focal, R = kernels.screen_candidates(*screening, 10**9)
    # Told to stop at 5 hits, it counts up to 5: the same look-ups, in order.
    capped = kernels.screen_candidates(*screening, 5)[0]
    assert np.array_equal(capped, np.minimum(hits, 5)) and hits.max() > 5
    e = bright[d3]
    expected_parity = np.where(np.sign(np.einsum("ij,ij->i", e[:, 0], np.cross(e[:, 1], e[:, 2])))
                               == np.sign(handed_f), 1, -1)
    assert np.array_equal(parity, expected_parity)
    sky = sum(angle_between(e[:, a], e[:, b]) for a, b in ((0, 1), (0, 2), (1, 2)))
    np.testing.assert_allclose(focal, camera.focal_length_px * sum(side) / sky, rtol=1e-12)
    every = []  # each candidate's hits of the KD-tree, star by star
    for k in range(len(d3)):
        g = np.column_stack([parity[k] * (xy[:, 0] - 511.5), xy[:, 1] - 383.5,
                             np.full(len(xy), focal[k])])
        g /= np.linalg.norm(g, axis=1, keepdims=True)
        np.testing.assert_allclose(R[k], rotation_from_two_pairs(e[k, 0], e[k, 1], g[0], g[1]),
                                   atol=1e-12)
        found = catalog.nearest(g[3:] @ R[k], radius_px / focal[k]) >= 0
        assert hits[k] == (found.sum() if found[:3].any() else 0)
        every.append(found)
    # The same look-ups with fewer frame stars, another number looked up first, a cap
    # and one parity only: what the KD-tree found, by the rules of the docstring.
    for stars, first, enough, parity_only in [(4, 3, 10**9, 0), (5, 3, 2, 0), (6, 0, 5, 0),
                                              (17, 1, 3, 1), (17, 5, 6, -1), (8, 2, 1, 1)]:
        got = kernels.screen_candidates(d3, bright, screening[2][:stars], screening[3][:stars],
                                        *screening[4:6], handed_f, parity_only, radius_px,
                                        first, *grid.arrays(), enough)
        for k, found in enumerate(every):
            hit = found[:stars - 3]
            expected = min(hit.sum(), enough) if hit[:first].any() else 0
            if parity_only and parity[k] != parity_only:
                expected = -1
            assert got[0][k] == expected
        assert np.array_equal(got[1], parity)
    right = np.flatnonzero(np.all(d3 == rows[inside][:3][None, :], axis=1))
    assert len(right) == 1 and parity[right[0]] == 1
    assert hits[right[0]] >= 9  # its 9 other real stars hit
    # R depends on (n0, n1) only: the most hits are the right pair's (n2 may be a neighbour).
    assert np.array_equal(d3[np.argmax(hits), :2], d3[right[0], :2])


SLACK = 16.0
"""The finish's slack on a 1024×768 frame with ΔR = 3 px (2·ΔR + 1 % of the width)."""


def _frame_stars(catalog, R, camera, count=25, false=5, seed=3):
    """The brightest ``count`` catalog stars in the frame, in order, and ``false``
    random dots after them: (x, y) rows."""
    rng = np.random.default_rng(seed)
    rows = catalog.cone(R[2], np.radians(8.0), mag_limit=7.0)
    xy = project(R, camera.focal_length_px, camera.principal_point_px, camera.parity,
                 catalog.stars.vectors[rows])
    inside = (np.abs(xy[:, 0] - 511.5) < 500) & (np.abs(xy[:, 1] - 383.5) < 370)
    return rows[inside][:count], np.vstack([xy[inside][:count],
                                            rng.uniform(0, 1000, (false, 2))])


@pytest.mark.parametrize("ra_deg, dec_deg, roll", [(84.0, -2.0, 0.7), (355.2, 58.2, 2.0),
                                                   (10.0, -89.9, 4.0), (200.0, 0.3, 1.1)])
def test_the_frames_view_is_the_cone_search_projected(catalog, ra_deg, dec_deg, roll):
    """:func:`footprint.frame_view`: the paper's G, the cone of diameter W × margin around
    the frame's centre (19) (the catalog's cone search), projected (18) and kept within
    the slack of the frame, the cells that cannot reach it skipped: the same stars and
    positions, and those inside the frame marked; in one pass over the grid."""
    from boresight.solve.footprint import centre_cone, frame_view

    grid = catalog.cone_grid()
    for focal, centre, parity, slack in ((5117.0, (511.5, 383.5), 1, 16.0),
                                         (3000.0, (530.0, 370.0), -1, 40.0),
                                         (800.0, (511.5, 383.5), 1, 5.0)):
        R = camera_from_pointing(np.radians(ra_deg), np.radians(dec_deg), roll)
        camera = CameraModel(focal, 1024, 768, centre, parity=parity)
        limit = catalog.count_brighter(9.0)
        cone = centre_cone(R, float(parity), focal, centre[0], centre[1], 1024.0, 768.0, 1.05)
        rows, vectors, xy, inside = frame_view(*cone, R, float(parity), focal, centre[0],
                                               centre[1], 1024.0, 768.0, slack, limit,
                                               *grid.footprint_arrays())
        middle = np.array([parity * (511.5 - centre[0]) / focal, (383.5 - centre[1]) / focal, 1])
        direction = R.T @ (middle / np.linalg.norm(middle))
        np.testing.assert_allclose(cone[:3], direction, atol=1e-15)
        expected, expected_vectors = catalog.cone_stars(direction, 0.5 * camera.fov_rad()[2]
                                                        * 1.05, mag_limit=9.0)
        positions = project(R, focal, centre, parity, expected_vectors)
        near = ((positions[:, 0] >= -slack) & (positions[:, 0] <= 1024 + slack)
                & (positions[:, 1] >= -slack) & (positions[:, 1] <= 768 + slack))
        order = np.argsort(rows)
        assert len(rows) > 100 and np.array_equal(rows[order], expected[near])
        assert np.array_equal(vectors[order], expected_vectors[near])
        np.testing.assert_allclose(xy[order], positions[near], atol=1e-9)
        in_frame = ((xy[:, 0] >= -0.5) & (xy[:, 0] <= 1023.5) & (xy[:, 1] >= -0.5)
                    & (xy[:, 1] <= 767.5))
        assert np.array_equal(inside, np.flatnonzero(in_frame))


def test_a_cell_that_cannot_reach_the_frame_holds_no_star_near_it(catalog):
    """The cells :func:`footprint.cell_reaches_frame` skips, at many attitudes and fields,
    hold no star that projects within the slack of the frame; and the bound is not
    loose: most of the cone's cells that hold no such star are skipped."""
    from boresight.solve.footprint import cell_reaches_frame

    grid = catalog.cone_grid()
    vectors, _, cell_start, band_offset, n_ra, _, centres, sin_rho, cos_rho = (
        grid.footprint_arrays())
    band = np.repeat(np.arange(len(n_ra)), n_ra)
    rng = np.random.default_rng(8)
    skipped = []
    for _ in range(40):
        R = _random_rotation(rng)
        focal = 512 / np.tan(np.radians(rng.uniform(3, 60)) / 2)
        slack = rng.uniform(0, 40)
        f = vectors @ R.T
        with np.errstate(divide="ignore", invalid="ignore"):
            u, v = focal * f[:, 0] / f[:, 2] + 511.5, focal * f[:, 1] / f[:, 2] + 383.5
        near = (f[:, 2] > 0) & (u >= -slack) & (u <= 1024 + slack) & (v >= -slack) & (
            v <= 768 + slack)
        cells = np.unique(np.searchsorted(cell_start, np.flatnonzero(near), side="right") - 1)
        for cell in cells:  # every cell holding such a star is read
            assert cell_reaches_frame(centres[cell], sin_rho[band[cell]], cos_rho[band[cell]],
                                      R, 1.0, focal, 511.5, 383.5, 1024.0, 768.0, slack)
        # The cells of the cone (19) holding none: most are skipped.
        radius = 1.05 * np.arctan(np.hypot(512, 384) / focal)
        in_cone = np.flatnonzero(centres @ R[2] >= np.cos(radius))
        others = np.setdiff1d(in_cone, cells)
        skipped.append(np.mean([not cell_reaches_frame(
            centres[c], sin_rho[band[c]], cos_rho[band[c]], R, 1.0, focal, 511.5, 383.5, 1024.0,
            768.0, slack) for c in others]))
    assert np.median(skipped) > 0.5


def test_the_examined_candidates_are_the_steps_one_by_one(catalog):
    """:func:`examine.examine_candidates` against its steps made one at a time: the
    screening, the order of the candidates (most quick-test hits first), the checks,
    the deep list and the verification (18)-(20) with its false-match probability;
    the first candidate whose probability is below the threshold is the one accepted,
    and every candidate verified before it was refused."""
    from boresight.solve.examine import QUICK_MARGIN, examine_candidates, quick_needed
    from boresight.solve.lost_in_space import BRIGHTEST_CUTS, ITERATIONS

    camera = CameraModel(5117.0, 1024, 768)
    R_true = camera_from_pointing(np.radians(84.0), np.radians(-2.0), 0.7)
    truth, xy = _frame_stars(catalog, R_true, camera)
    f = camera.unproject(xy[:, 0], xy[:, 1])
    side = [angle_between(f[a], f[b]) for a, b in ((0, 1), (0, 2), (1, 2))]
    tolerance = 3.0 / camera.focal_length_px
    pairs, bright = catalog.pairs, catalog.bright.vectors
    w1 = pairs.window(side[0] - tolerance, side[0] + tolerance)
    w2 = pairs.window(side[1] - tolerance, side[1] + tolerance)
    w12 = pairs.window(side[2] - tolerance - 1e-9, side[2] + tolerance + 1e-9)
    d3 = join.candidate_triangles(pairs.first[w1], pairs.second[w1], pairs.first[w2],
                                     pairs.second[w2], pairs.first[w12], pairs.second[w12],
                                     bright, np.cos(side[2] + tolerance),
                                     np.cos(side[2] - tolerance), 10**6)
    radius_px, quick_stars, threshold = 3.0, 20, 1e-6
    grid = catalog.near_grid(1.5 * radius_px / camera.focal_length_px, 7.0)
    tails = 10.0 ** -np.arange(1, quick_stars + 1)  # Poisson tails of chance hits, made up
    limit = catalog.count_brighter(10.0)
    (index, R, parity, focal, probability, counts, rows, vectors, best, best_R, best_parity,
     best_found, positions, matched_t, matched_g) = examine_candidates(
        d3, bright, xy, 0, 1, 2, quick_stars, camera.focal_length_px, 511.5, 383.5, sum(side),
        0, radius_px, 3, tails, *grid.arrays(), 100, 1024.0, 768.0, 1.05, limit,
        *catalog.cone_grid().footprint_arrays(), len(d3), BRIGHTEST_CUTS, True, threshold,
        np.inf, ITERATIONS, SLACK, kernels.frame_bins(xy, radius_px))
    # The steps, one by one.
    needed = quick_needed(tails, len(d3), quick_stars - 3)
    hits, parities, focals, Rs = kernels.screen_candidates(
        d3, bright, xy[:quick_stars, 0] - 511.5, xy[:quick_stars, 1] - 383.5,
        camera.focal_length_px, sum(side), np.dot(f[0], np.cross(f[1], f[2])), 0, radius_px, 3,
        *grid.arrays(), needed + QUICK_MARGIN)
    order = [k for k in np.lexsort((np.arange(len(d3)), -hits)) if hits[k] >= needed]
    assert order and index == order[0]  # the right one is first here, and is accepted
    assert np.array_equal(d3[index], truth[:3]) and parity == 1 and best_found
    np.testing.assert_array_equal(R, Rs[index])
    assert focal == focals[index]
    np.testing.assert_allclose(R, R_true, atol=1e-4)
    middle = R.T @ np.array([0.0, 0.0, 1.0])  # the frame's centre (19), at its own Φ
    expected_rows, expected_vectors = catalog.cone_stars(
        middle, 0.5 * CameraModel(focal, 1024, 768).fov_rad()[2] * 1.05, mag_limit=10.0)
    others = np.arange(3, len(xy))
    # The verification made literally: the whole circle projected, the stars in the
    # frame paired in the order of their rows, the brightest partners' ranks.
    expected_positions, inside = kernels.pinhole(R, focal, 511.5, 383.5, 1.0, expected_vectors,
                                                 1024.0, 768.0)
    pairs = kernels.neighbours_within(xy, np.ascontiguousarray(expected_positions[inside]),
                                      radius_px, kernels.NO_KEYS)
    expected_counts = kernels.paper_counts(pairs[0], pairs[1])
    expected_probability = kernels.chance_of_ranks(pairs[5][others], len(inside), radius_px,
                                                   1024.0 * 768.0, len(d3), BRIGHTEST_CUTS)
    # The deep list within the slack of the frame (in the grid's order) and its positions,
    # where the finish starts.
    near = ((expected_positions[:, 0] >= -SLACK) & (expected_positions[:, 0] <= 1024 + SLACK)
            & (expected_positions[:, 1] >= -SLACK) & (expected_positions[:, 1] <= 768 + SLACK))
    order = np.argsort(rows)
    assert np.array_equal(rows[order], expected_rows[near])
    assert np.array_equal(vectors[order], expected_vectors[near])
    np.testing.assert_array_equal(positions[order], expected_positions[near])
    assert counts == expected_counts and probability == expected_probability == best
    # The verification's mutual pairs, which the finish's first round takes: the same
    # stars, paired with the same catalog stars.
    neighbours = Neighbours(*pairs)
    t_expected, g_expected, _ = neighbours.mutual()
    assert len(t_expected) >= 10
    np.testing.assert_array_equal(matched_t, t_expected)
    np.testing.assert_array_equal(rows[matched_g], expected_rows[inside][g_expected])
    assert probability <= threshold and np.array_equal(best_R, R) and best_parity == 1
    predicted = project(R, focal, (511.5, 383.5), 1, expected_vectors)
    assert counts == tuple(match_counts(xy, predicted[
        (predicted[:, 0] >= -0.5) & (predicted[:, 0] <= 1023.5) & (predicted[:, 1] >= -0.5)
        & (predicted[:, 1] <= 767.5)], radius_px).as_dict().values())
    # A threshold nothing meets: every candidate with enough hits is verified (twice,
    # the second time refitted) and refused, and the best of them is reported.
    refused = examine_candidates(
        d3, bright, xy, 0, 1, 2, quick_stars, camera.focal_length_px, 511.5, 383.5, sum(side),
        0, radius_px, 3, tails, *grid.arrays(), 100, 1024.0, 768.0, 1.05, limit,
        *catalog.cone_grid().footprint_arrays(), len(d3), BRIGHTEST_CUTS, True, 1e-300,
        np.inf, ITERATIONS, SLACK, kernels.frame_bins(xy, radius_px))
    assert refused[0] == -1 and refused[11] and refused[8] <= probability
    assert angle_between(refused[9][2], R_true[2]) * 5117 < 0.5


def test_the_compiled_paper_rule_is_the_counts_rule(catalog):
    """The kernel's > 50 % rule is MatchCounts.paper_criterion; a solve accepting by it
    (``criterion="paper"``) finds the attitude of a simulated frame, with the triples
    tried cheapest first and in the paper's own order (and its catalog order)."""
    from boresight.solve.examine import paper_criterion
    from boresight.solve.verify import MatchCounts

    def papers_rule(t0, t1, t2, g0, g1, g2, gt):
        """The paper's words: of the shorter of T and G, more than half identified."""
        n_t, n_g = t0 + t1 + t2, g0 + g1 + g2
        if n_t == 0 or n_g == 0:
            return False
        return (t1 + t2 > n_t / 2) if n_t <= n_g else (g1 + g2 > n_g / 2)

    rng = np.random.default_rng(8)
    for counts in [tuple(int(v) for v in rng.integers(0, 6, 7)) for _ in range(500)] + [
            (0,) * 7, (1, 0, 0, 0, 0, 0, 0), (1, 1, 0, 1, 1, 0, 1)]:
        assert paper_criterion(counts) == papers_rule(*counts), counts
        assert MatchCounts(*counts).paper_criterion == papers_rule(*counts), counts
    camera = CameraModel(5117.0, 1024, 768)
    R = camera_from_pointing(np.radians(230.7), np.radians(11.0), np.radians(332.3))
    stars = detect_stars(simulate_frame(catalog, camera, R, seed=3).to_frame())
    for order in ("cheapest", "paper"):
        solution = solve_lost_in_space(stars.x, stars.y, 1024, 768, 5117.0, catalog,
                                       settings=SolveSettings(criterion="paper",
                                                              triangle_order=order,
                                                              magnitude_tiers=order != "paper"))
        assert solution.solved and solution.paper_criterion
        assert angle_between(solution.camera_from_icrs[2], R[2]) * 5117 < 0.2


def test_the_tiers_are_looked_in_smallest_first():
    """tiers_for: the first tier holds TIER_STARS·rank stars a frame's worth of sky on
    average, each next one TIER_STEP times more, up to the whole list (index 0)."""
    from boresight.solve.lost_in_space import TIER_STARS, TIER_STEP
    from boresight.solve.triples import tiers_for

    counts = [36733]
    while counts[-1] / TIER_STEP >= 3:
        counts.append(int(np.ceil(counts[-1] / TIER_STEP)))
    counts = np.array(counts, dtype=np.int64)
    for rank in (3, 5, 10, 40):
        for frames_on_sky in (1.0, 30.0, 418.0, 1484.0, 1e5):
            k = tiers_for(rank, TIER_STARS, frames_on_sky, counts, TIER_STEP, True)
            needed = TIER_STARS * rank * frames_on_sky
            assert counts[k] / TIER_STEP < needed or k == len(counts) - 1  # the smallest
            assert k == 0 or counts[k - 1] / TIER_STEP >= needed  # that holds enough
            assert tiers_for(rank, TIER_STARS, frames_on_sky, counts, TIER_STEP, False) == 0
    assert tiers_for(3, TIER_STARS, 418.0, counts, TIER_STEP, True) == 2  # 4,082 stars


def test_the_triples_are_ordered_cheapest_first():
    """ordered_triples: the paper's order (i2, then i1, then i0), or sorted by tier size
    squared times the perimeter counted as at least ``small_perimeter``: among the
    triangles of one tier the small ones keep the paper's order, the larger follow by
    perimeter, and a triple served by a smaller tier goes before them all."""
    from boresight.solve.triples import _unit_vectors, all_sides, ordered_triples, unknown_sides

    rng = np.random.default_rng(4)
    xy = rng.uniform(0, 1000, (10, 2))
    focal = 5000.0
    f = _unit_vectors(xy, focal, 500.0, 500.0)
    angle, px = unknown_sides(10)
    all_sides(f, xy, angle, px)
    counts = np.array([36733, 12245, 4082, 1361], dtype=np.int64)
    paper = ordered_triples(angle, 10, False, 3.0, 1.0, counts, 3.0, False, 0.0)
    assert [tuple(t) for t in paper[:4]] == [(0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)]
    assert len(paper) == 120 and len({tuple(t) for t in paper}) == 120
    small = 1500.0 / focal
    cheap = ordered_triples(angle, 10, True, 3.0, 1.0, counts, 3.0, False, small)
    assert sorted(map(tuple, cheap)) == sorted(map(tuple, paper))
    perimeter = [sum(np.arccos(np.clip(f[a] @ f[b], -1, 1)) for a, b in
                     ((t[0], t[1]), (t[0], t[2]), (t[1], t[2]))) for t in cheap]
    k = sum(p <= small for p in perimeter)
    assert 0 < k < 120 and all(p <= small for p in perimeter[:k])
    assert [tuple(t) for t in cheap[:k]] == [tuple(t) for t in paper
                                              if tuple(t) in set(map(tuple, cheap[:k]))]
    assert np.all(np.diff(perimeter[k:]) >= 0)
    # Tiers: with frames_on_sky 418 the triple of the brightest three is served by the
    # 4,082-star tier, the others by larger ones: it goes first whatever its size.
    tiered = ordered_triples(angle, 10, True, 3.0, 418.0, counts, 3.0, True, small)
    assert tuple(tiered[0]) == (0, 1, 2)


def test_a_solve_past_its_time_limit_reports_timeout(catalog):
    """A frame of random dots tries its 120 triangles in the paper's join, after the
    look-ups of those with sides up to the pattern index's largest; with no time for
    them it stops and says so, with what it tried."""
    rng = np.random.default_rng(12)
    x, y = rng.uniform(0, 1023, 40), rng.uniform(0, 767, 40)
    joined = solve_lost_in_space(x, y, 1024, 768, 5117.0, catalog,
                                 settings=SolveSettings(pattern_index=False))
    assert joined.status == "no_match" and joined.triangles == 120
    f = CameraModel(5117.0, 1024, 768).unproject(x[:10], y[:10])
    side = np.arccos(np.clip(f @ f.T, -1, 1))
    longest = _plan(catalog, (5117.0, 1024, 768, None), SolveSettings(), 40)[1].pattern_side
    px = np.hypot(x[:10, None] - x[:10], y[:10, None] - y[:10])
    small = sum(max(side[a, b], side[a, c], side[b, c]) <= longest
                and min(px[a, b], px[a, c], px[b, c]) >= 10.0  # min_side_px
                for a, b, c in combinations(range(10), 3))
    unlimited = solve_lost_in_space(x, y, 1024, 768, 5117.0, catalog)
    assert unlimited.status == "no_match" and unlimited.triangles == 120 + small > 120
    limited = solve_lost_in_space(x, y, 1024, 768, 5117.0, catalog,
                                  settings=SolveSettings(timeout_s=1e-9))
    assert limited.status == "timeout" and limited.triangles == 0


def test_match_counts_are_the_papers():
    t = np.array([[0.0, 0.0], [10.0, 0.0], [50.0, 50.0]])
    g = np.array([[0.5, 0.0], [10.0, 1.0], [10.0, -1.0], [90.0, 90.0]])
    counts = match_counts(t, g, 2.0)
    assert counts.as_dict() == {"T0": 1, "T1": 1, "T2": 1, "G0": 1, "G1": 3, "G2": 0, "GT": 3}
    assert counts.paper_criterion  # N(T) < N(G) and 2 of 3 matched


def _pointings(count, seed):
    """Random pointings over the whole sky, with both poles and RA 0/360 among them."""
    rng = np.random.default_rng(seed)
    ra = rng.uniform(0, 2 * np.pi, count)
    dec = np.arcsin(rng.uniform(-1, 1, count))
    ra[:6] = [0.0, 2 * np.pi - 1e-7, 1e-7, 0.0, np.pi, 2 * np.pi - 1e-3]
    dec[:6] = [np.pi / 2, -np.pi / 2, np.radians(89.9), np.radians(-89.95), 0.0, 0.1]
    return ra, dec, rng.uniform(0, 2 * np.pi, count), rng.uniform(5, 20, count)


@pytest.fixture(scope="module")
def simulated_solves(catalog):
    """200 simulated frames (5-20° fields, noise, 5 % false objects), detected and solved."""
    ra, dec, roll, fov = _pointings(200, seed=11)
    out = []
    for k in range(200):
        width, height = 1024, 768
        focal = 0.5 * width / np.tan(np.radians(fov[k]) / 2)
        camera = CameraModel(focal, width, height)
        R = camera_from_pointing(ra[k], dec[k], roll[k])
        simulated = simulate_frame(catalog, camera, R, SimulationSettings(false_objects=0.05),
                                   seed=k, sensor_seed=k)
        stars = detect_stars(simulated.to_frame())
        solution = solve_lost_in_space(stars.x, stars.y, width, height, focal, catalog,
                                       position_sigma_px=stars.position_sigma_px())
        out.append((camera, R, solution))
    return out


def test_simulated_frames_are_solved_accurately(simulated_solves, report):
    solved = [(c, R, s) for c, R, s in simulated_solves if s.solved]
    axis_px, roll_px, focal_ppm, wrong = [], [], [], 0
    for camera, R, s in solved:
        axis = angle_between(s.camera_from_icrs[2], R[2]) * camera.focal_length_px
        if axis > 10:
            wrong += 1
            continue
        # Roll: the error of the image x axis about the optical axis, at the frame's edge.
        x_err = angle_between(s.camera_from_icrs[0], R[0])
        roll_px.append(x_err * 0.5 * camera.width)
        axis_px.append(axis)
        focal_ppm.append(1e6 * abs(s.camera.focal_length_px / camera.focal_length_px - 1))
    rate = len(solved) / len(simulated_solves)
    report(f"simulated solves: {len(solved)}/{len(simulated_solves)} solved ({100 * rate:.1f} %; "
           f"target 99.5 %), {wrong} wrong; optical axis median {np.median(axis_px):.4f} px "
           f"(target 0.05), roll at the edge median {np.median(roll_px):.4f} px (target 0.1), "
           f"focal length median {np.median(focal_ppm):.0f} ppm, max {np.max(focal_ppm):.0f} ppm "
           f"(target 500); solve time median "
           f"{np.median([s.timing_ms['total_ms'] for _, _, s in solved]):.1f} ms")
    assert wrong == 0
    assert rate >= 0.995
    assert np.median(axis_px) <= 0.05
    assert np.median(roll_px) <= 0.1
    assert np.max(focal_ppm) <= 500


@pytest.mark.parametrize("fov_deg", [30.0, 40.0])
def test_wide_fields_are_solved(catalog, fov_deg, report):
    """At 30-40° the brightest ten stars are mostly more than the pair catalog's 10°
    apart, so few of their triples can be looked up (at 40°, none in some frames):
    fainter stars join the triples, and every frame is solved."""
    rng = np.random.default_rng(int(fov_deg))
    width, height = 1024, 768
    focal = 0.5 * width / np.tan(np.radians(fov_deg) / 2)
    camera = CameraModel(focal, width, height)
    axis_px = []
    for k in range(10):
        R = camera_from_pointing(rng.uniform(0, 2 * np.pi), np.arcsin(rng.uniform(-1, 1)),
                                 rng.uniform(0, 2 * np.pi))
        simulated = simulate_frame(catalog, camera, R, SimulationSettings(false_objects=0.05),
                                   seed=100 + k, sensor_seed=k)
        stars = detect_stars(simulated.to_frame())
        solution = solve_lost_in_space(stars.x, stars.y, width, height, focal, catalog,
                                       position_sigma_px=stars.position_sigma_px())
        assert solution.solved, (fov_deg, k, solution.status, solution.triangles)
        axis_px.append(angle_between(solution.camera_from_icrs[2], R[2]) * focal)
    report(f"{fov_deg:.0f}° fields: 10/10 solved, optical axis median {np.median(axis_px):.4f} px, "
           f"max {np.max(axis_px):.4f} px")
    assert np.max(axis_px) < 1.0 and np.median(axis_px) <= 0.05


RANDOM_FRAMES = 1000


def _random_dot_frames(seed: int, count: int):
    """Frames of 10-40 dots placed uniformly, fields 5-8° on 1024×768: (x, y, focal)."""
    rng = np.random.default_rng(seed)
    frames = []
    for _ in range(count):
        fov = rng.uniform(5, 8)
        focal = 512 / np.tan(np.radians(fov) / 2)
        n = int(rng.integers(10, 40))
        frames.append((rng.uniform(-0.5, 1023.5, n), rng.uniform(-0.5, 767.5, n), focal))
    return frames


def _solve_dots(chunk):
    """Solve a chunk of random-dot frames in a worker (the catalog comes with the fork)."""
    return [solve_lost_in_space(x, y, 1024, 768, focal, _FORKED_CATALOG).status
            for x, y, focal in chunk]


_FORKED_CATALOG = None


def test_random_dots_are_never_solved(catalog, report):
    """1,000 frames of random dots come back "no_match" (the issue's acceptance point),
    solved in two worker processes: each frame tries all 120 triples, 0.4-1 s."""
    import multiprocessing
    import os
    import time

    global _FORKED_CATALOG
    _FORKED_CATALOG = catalog
    frames = _random_dot_frames(5, RANDOM_FRAMES)
    workers = max(1, min(2, os.cpu_count() or 1))
    chunks = [frames[k::workers * 8] for k in range(workers * 8)]
    started = time.perf_counter()
    with multiprocessing.get_context("fork").Pool(workers) as pool:
        statuses = [s for chunk in pool.map(_solve_dots, chunks) for s in chunk]
    elapsed = time.perf_counter() - started
    solved = statuses.count("solved")
    report(f"random-dot frames: {solved} of {len(statuses)} reported solved (target 0); "
           f"statuses {sorted(set(statuses))}; {elapsed:.0f} s on {workers} processes")
    assert len(statuses) == RANDOM_FRAMES
    assert solved == 0


def test_another_focal_length_is_no_match(catalog):
    camera = CameraModel(5117.0, 1024, 768)
    R = camera_from_pointing(np.radians(230.7), np.radians(11.0), np.radians(332.3))
    stars = detect_stars(simulate_frame(catalog, camera, R, seed=3).to_frame())
    right = solve_lost_in_space(stars.x, stars.y, 1024, 768, 5117.0, catalog)
    wrong = solve_lost_in_space(stars.x, stars.y, 1024, 768, 5117.0 * 1.25, catalog)
    assert right.solved and angle_between(right.camera_from_icrs[2], R[2]) * 5117 < 0.2
    assert wrong.status == "no_match"


@pytest.mark.parametrize("seed", [3, 8])
def test_a_focal_length_off_beyond_the_windows_is_found_with_its_tolerance(catalog, seed,
                                                                          report):
    """The paper's windows (N_σ·Δx, 3 px) hold a side d only while the focal length given
    is within 3 px/d of the true one: given 2 % short, sides over 150 px miss them.  With
    ``focal_length_tolerance=0.025`` the windows are 3 px plus 2.5 % of each side: the
    frame is solved and the refinement brings the focal length back to the true one."""
    truth = 4000.0
    camera = CameraModel(truth, 1024, 768)
    rng = np.random.default_rng(seed)
    R = camera_from_pointing(rng.uniform(0, 2 * np.pi), np.arcsin(rng.uniform(-1, 1)),
                             rng.uniform(-np.pi, np.pi))
    stars = detect_stars(simulate_frame(catalog, camera, R, seed=seed).to_frame())
    given = truth * 0.98
    plain = solve_lost_in_space(stars.x, stars.y, 1024, 768, given, catalog)
    tolerant = solve_lost_in_space(stars.x, stars.y, 1024, 768, given, catalog,
                                   settings=SolveSettings(focal_length_tolerance=0.025))
    report(f"focal length given 2 % short (seed {seed}): {plain.status} with the paper's "
           f"windows ({plain.candidates} candidates), {tolerant.status} with a 2.5 % "
           f"tolerance ({tolerant.candidates} candidates), focal length "
           f"{tolerant.camera.focal_length_px:.2f} px (true {truth:.0f})")
    assert tolerant.solved
    assert angle_between(tolerant.camera_from_icrs[2], R[2]) * truth < 0.2
    assert abs(tolerant.camera.focal_length_px / truth - 1) < 5e-4
    assert tolerant.false_match_probability < 1e-6


def test_random_dots_are_not_solved_with_a_focal_length_tolerance(catalog):
    """Wider windows give more candidates to chance; the false-match probability counts
    every one tried, so frames of random dots still come back "no_match"."""
    settings = SolveSettings(focal_length_tolerance=0.01)
    for seed in range(20):
        rng = np.random.default_rng(1000 + seed)
        n = int(rng.integers(10, 40))
        focal = 512 / np.tan(np.radians(rng.uniform(2.5, 4.0)))
        solution = solve_lost_in_space(rng.uniform(0, 1024, n), rng.uniform(0, 768, n), 1024,
                                       768, focal, catalog, settings=settings)
        assert solution.status == "no_match", seed


def test_a_mirrored_image_is_identified_with_parity_minus_one(catalog):
    camera = CameraModel(4000.0, 1024, 768, parity=-1)
    R = camera_from_pointing(np.radians(83.0), np.radians(-5.0), np.radians(40.0))
    stars = detect_stars(simulate_frame(catalog, camera, R, seed=4).to_frame())
    solution = solve_lost_in_space(stars.x, stars.y, 1024, 768, 4000.0, catalog)
    assert solution.solved and solution.camera.parity == -1
    assert angle_between(solution.camera_from_icrs[2], R[2]) * 4000 < 0.2
    only_plus = solve_lost_in_space(stars.x, stars.y, 1024, 768, 4000.0, catalog,
                                    settings=SolveSettings(parity=1))
    assert only_plus.status == "no_match"


def test_without_refinement_the_verified_candidate_is_the_solution(catalog):
    """``refine=False``: no round of the finish runs; the attitude and focal length are
    the verified candidate's (two stars' R, Φ from the given value), still within a
    pixel of the truth, and the matches are those of its projection."""
    camera = CameraModel(4000.0, 1024, 768)
    R = camera_from_pointing(np.radians(120.0), np.radians(35.0), np.radians(-70.0))
    stars = detect_stars(simulate_frame(catalog, camera, R, seed=6).to_frame())
    plain = solve_lost_in_space(stars.x, stars.y, 1024, 768, 4000.0, catalog,
                                settings=SolveSettings(refine=False))
    refined = solve_lost_in_space(stars.x, stars.y, 1024, 768, 4000.0, catalog)
    assert plain.solved and refined.solved
    assert plain.camera.focal_length_px == 4000.0 and plain.sigma == {}
    assert angle_between(plain.camera_from_icrs[2], R[2]) * 4000 < 1.0
    assert angle_between(refined.camera_from_icrs[2], R[2]) * 4000 < 0.05
    assert len(plain.matches["star"]) >= 0.8 * len(refined.matches["star"])


def test_a_solution_made_without_its_init_has_every_field(catalog):
    """The solve makes its Solution and MatchCounts without their frozen ``__init__``
    (microseconds of a solve): every field is set, as the ``__init__`` would set it."""
    import dataclasses

    from boresight.solve.lost_in_space import Solution
    from boresight.solve.verify import MatchCounts

    camera = CameraModel(4000.0, 1024, 768)
    R = camera_from_pointing(np.radians(200.0), np.radians(-20.0), np.radians(10.0))
    stars = detect_stars(simulate_frame(catalog, camera, R, seed=7).to_frame())
    solution = solve_lost_in_space(stars.x, stars.y, 1024, 768, 4000.0, catalog)
    assert solution.solved
    names = {f.name for f in dataclasses.fields(Solution)}
    assert set(vars(solution)) & names == {"status"}  # the rest made when first read
    assert type(solution.triangles) is int and type(solution.candidates) is int
    assert type(solution.paper_criterion) is bool and solution.best_candidate == {}
    assert type(solution.rmse_px) is float and type(solution.false_match_probability) is float
    assert solution.delta_x_px == solution.rmse_px / np.sqrt(2.0)
    assert solution.camera_from_icrs.shape == (3, 3)
    made = solution.camera
    assert solution.camera is made and "camera" in vars(solution)  # made once, kept
    again = dataclasses.replace(solution)  # through __init__, every field given
    assert names <= set(vars(solution))
    for f in dataclasses.fields(Solution):
        assert getattr(again, f.name) is getattr(solution, f.name)
    counts = dataclasses.astuple(solution.stats)
    assert solution.stats == MatchCounts(*counts) and hash(solution.stats) == hash(
        MatchCounts(*counts))
    m = solution.matches
    assert len({len(v) for v in m.values()}) == 1 and len(m["x"]) >= 10
    np.testing.assert_allclose(m["residual_px"], np.hypot(m["x"] - m["predicted_x"],
                                                          m["y"] - m["predicted_y"]))
    np.testing.assert_array_equal(m["x"], stars.x[m["star"]])
    assert np.sqrt(np.mean(m["residual_px"] ** 2)) == pytest.approx(solution.rmse_px)
    assert set(solution.timing_ms) == {"triangles_ms", "verify_ms", "refine_ms", "total_ms"}
    assert 0 < sum(solution.timing_ms[k] for k in ("triangles_ms", "verify_ms", "refine_ms")
                   ) <= solution.timing_ms["total_ms"]
    with pytest.raises(AttributeError, match="no attribute 'focal'"):
        solution.focal  # noqa: B018 (only the lazy fields are made)


def test_strided_read_only_swapped_and_listed_stars_are_solved_by_the_same_compiled_code(
        catalog):
    """Columns of a table, read-only arrays, the other byte order and lists are solved
    as the star list itself, by the one compiled solve (its signature refuses them and
    they are made plain float64 vectors; another signature would cost seconds)."""
    from boresight.solve import frame

    camera = CameraModel(4000.0, 1024, 768)
    R = camera_from_pointing(np.radians(150.0), np.radians(40.0), np.radians(-30.0))
    stars = detect_stars(simulate_frame(catalog, camera, R, seed=8).to_frame())
    plain = solve_lost_in_space(stars.x, stars.y, 1024, 768, 4000.0, catalog)
    made = set(frame.solve_frame.signatures)
    table = np.c_[stars.x, stars.y]
    frozen_x, frozen_y = stars.x.copy(), stars.y.copy()
    frozen_x.flags.writeable = frozen_y.flags.writeable = False
    swapped = stars.x.astype(">f8"), stars.y.astype(">f8")  # the other byte order
    sigma = stars.position_sigma_px()
    weighted = solve_lost_in_space(stars.x, stars.y, 1024, 768, 4000.0, catalog,
                                   position_sigma_px=sigma)
    for x, y in ((table[:, 0], table[:, 1]), (frozen_x, frozen_y), swapped,
                 (stars.x.tolist(), list(stars.y))):
        again = solve_lost_in_space(x, y, 1024, 768, 4000.0, catalog)
        assert again.solved and np.array_equal(again.camera_from_icrs, plain.camera_from_icrs)
        assert np.array_equal(again.matches["star"], plain.matches["star"])
        again = solve_lost_in_space(x, y, 1024, 768, 4000.0, catalog,
                                    position_sigma_px=sigma[::-1][::-1].astype(">f8"))
        assert np.array_equal(again.camera_from_icrs, weighted.camera_from_icrs)
    assert frame.solve_frame.signatures == [frame.solve_frame.signatures[0]]
    assert set(frame.solve_frame.signatures) == made
    assert not frozen_x.flags.writeable  # the input is left as it was


def test_the_packed_constants_come_back_as_they_were_given(catalog):
    """The compiled solve reads the plan's arrays and numbers from two packed arrays
    (:func:`boresight.solve.frame.pack_constants`): it must get back the very arrays
    (same memory, dtype and shape) and the numbers with their kinds, in their order;
    constants of another layout are refused."""
    import dataclasses

    from boresight.solve import frame
    from boresight.solve import lost_in_space as lis

    solve_lost_in_space(np.arange(5.0) * 90, np.arange(5.0) * 70, 1024, 768, 4000.0, catalog)
    _, _, settings, _, camera, plan = lis._LAST
    fields = {f.name: getattr(plan, f.name) for f in dataclasses.fields(plan)}
    del fields["packed"]
    given = lis._constant_arguments(catalog, camera, settings, **fields)
    back = frame._unpacked(plan.packed.table, plan.packed.values, plan.packed.rows)

    def same(a, b):
        if isinstance(a, tuple):
            assert isinstance(b, tuple) and len(a) == len(b)
            for u, v in zip(a, b, strict=True):
                same(u, v)
        elif isinstance(a, np.ndarray):
            assert (b.dtype, b.shape) == (a.dtype, a.shape)
            assert b.ctypes.data == a.ctypes.data  # a view, not a copy
            np.testing.assert_array_equal(b, a)
        else:
            kind = bool if isinstance(a, (bool, np.bool_)) else int if isinstance(
                a, (int, np.integer)) else float
            assert type(b) is kind and b == a

    same(tuple(given), back)
    assert len(plan.packed.arrays) == 26 == plan.packed.table.size // 3
    assert plan.packed.rows.dtype == np.uint16 and plan.packed.solver is frame.solve_frame
    with pytest.raises(RuntimeError, match="layout"):
        frame.pack_constants(given[:-1])
    tiers = list(given[15])
    tiers[2] = tiers[2].astype(np.int32)  # one row array of another type than the rest
    with pytest.raises(RuntimeError, match="layout"):
        frame.pack_constants(given[:15] + (tuple(tiers),) + given[16:])


def test_a_bright_list_past_65536_stars_is_solved_with_int32_rows(catalog, monkeypatch,
                                                                   caplog):
    """The pair tiers' rows are uint16 for a bright list of up to 65,536 stars
    (:func:`boresight.catalog.pairs.row_type`) and int32 beyond, where the solve is the
    same function compiled for those (:func:`boresight.solve.frame.solver_for`). Made
    here with the threshold lowered below the G < 7.5 list, the int32 solve of a frame
    is the uint16 solve's, to the bit."""
    from boresight.catalog import pairs as pairs_module
    from boresight.catalog.starcatalog import StarCatalog
    from boresight.solve import frame
    from boresight.solve import lost_in_space as lis

    camera = CameraModel(4000.0, 1024, 768)
    R = camera_from_pointing(np.radians(250.0), np.radians(-35.0), np.radians(70.0))
    stars = detect_stars(simulate_frame(catalog, camera, R, seed=11).to_frame())
    narrow = solve_lost_in_space(stars.x[:30], stars.y[:30], 1024, 768, 4000.0, catalog)
    monkeypatch.setattr(pairs_module, "NARROW_ROWS", 1000)
    wide_catalog = StarCatalog(catalog.stars, catalog.pairs, catalog.info)
    first_use = np.dtype(np.int32) not in frame._SOLVERS
    with caplog.at_level("WARNING", logger="boresight.solve.frame"):
        wide = solve_lost_in_space(stars.x[:30], stars.y[:30], 1024, 768, 4000.0, wide_catalog)
    if first_use:  # said once a process, where the compile may take a minute
        assert "more than 65,536 stars" in caplog.text
    plan = lis._LAST[-1]
    assert wide_catalog.pair_tiers(lis.TIER_STEP).first.dtype == np.int32
    assert plan.packed.rows.dtype == np.int32 and plan.packed.solver is not frame.solve_frame
    assert narrow.solved and wide.solved
    assert np.array_equal(wide.camera_from_icrs, narrow.camera_from_icrs)
    assert np.array_equal(wide.matches["star"], narrow.matches["star"])
    assert np.array_equal(wide.matches["row"], narrow.matches["row"])
    assert (wide.triangles, wide.candidates) == (narrow.triangles, narrow.candidates)
    # Truth: the simulation's optical axis (the third row of R), within 0.05 px.
    assert angle_between(wide.camera_from_icrs[2], R[2]) * 4000.0 < 0.05


_PURE_PYTHON_SOLVE = """
import json, numpy as np
from boresight.api import load_catalog
from boresight.solve.lost_in_space import solve_lost_in_space
xy = np.array(json.loads(input()))
s = solve_lost_in_space(xy[0], xy[1], 1024, 768, 4000.0, load_catalog())
print(json.dumps([s.status, np.asarray(s.camera_from_icrs).tolist(), s.matches["star"].tolist(),
                  s.camera.focal_length_px]))
"""


def test_the_solve_runs_in_numbas_pure_python_mode(catalog):
    """With NUMBA_DISABLE_JIT=1 (numba's debugging mode) the solve runs as Python, the
    packed arrays viewed by numpy and the clock Python's, and finds what the compiled
    solve finds."""
    import json
    import os
    import subprocess
    import sys

    camera = CameraModel(4000.0, 1024, 768)
    R = camera_from_pointing(np.radians(150.0), np.radians(40.0), np.radians(-30.0))
    stars = detect_stars(simulate_frame(catalog, camera, R, seed=8).to_frame())
    x, y = stars.x[:20], stars.y[:20]
    compiled = solve_lost_in_space(x, y, 1024, 768, 4000.0, catalog)
    done = subprocess.run([sys.executable, "-c", _PURE_PYTHON_SOLVE],
                          input=json.dumps([x.tolist(), y.tolist()]), capture_output=True,
                          text=True, env={**os.environ, "NUMBA_DISABLE_JIT": "1"}, timeout=300,
                          check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    status, R_python, matched, focal = json.loads(done.stdout.splitlines()[-1])
    assert status == "solved" and compiled.solved
    assert matched == compiled.matches["star"].tolist()
    # The same arithmetic but for LLVM's (e.g. fused multiply-adds): 1e-9 rad is 4e-6 px.
    np.testing.assert_allclose(R_python, compiled.camera_from_icrs, atol=1e-9)
    assert focal == pytest.approx(compiled.camera.focal_length_px, abs=1e-6)


def test_bad_settings_and_input_are_refused(catalog):
    from boresight.errors import InputError

    with pytest.raises(InputError, match="criterion"):
        SolveSettings(criterion="votes")
    with pytest.raises(InputError, match="triangle_order"):
        SolveSettings(triangle_order="random")
    with pytest.raises(InputError, match="focal_length_tolerance"):
        SolveSettings(focal_length_tolerance=0.2)
    with pytest.raises(InputError, match="focal_length_tolerance"):
        SolveSettings(focal_length_tolerance=-0.01)
    with pytest.raises(InputError, match="finite"):
        solve_lost_in_space([1.0, np.nan, 3.0], [1.0, 2.0, 3.0], 100, 100, 500.0, catalog)
    with pytest.raises(InputError, match="finite"):  # too few, and not finite either
        solve_lost_in_space([1.0, np.inf], [1.0, 2.0], 100, 100, 500.0, catalog)
    assert solve_lost_in_space([1.0, 2.0], [1.0, 2.0], 100, 100, 500.0, catalog).status == (
        "too_few_stars")
    with pytest.raises(InputError, match="position_sigma_px has 2 values for 3 stars"):
        solve_lost_in_space([1.0, 2.0, 3.0], [1.0, 2.0, 3.0], 100, 100, 500.0, catalog,
                            position_sigma_px=[0.1, 0.1])
    with pytest.raises(InputError, match="positive"):
        solve_lost_in_space([1.0, 2.0, 3.0], [1.0, 2.0, 3.0], 100, 100, 500.0, catalog,
                            position_sigma_px=[0.1, 0.0, 0.1])
    # Settings of the wrong type or range, named (they had passed, or raised TypeError).
    for settings, word in ((dict(triangle_stars=3.5), "triangle_stars"),
                           (dict(verify_stars="10"), "verify_stars"),
                           (dict(max_candidates=0), "max_candidates"),
                           (dict(timeout_s=-1.0), "timeout_s"),
                           (dict(deep_mag_limit=float("nan")), "deep_mag_limit")):
        with pytest.raises(InputError, match=word):
            SolveSettings(**settings)
    x, y = np.array([10.0, 500.0, 900.0, 300.0]), np.array([20.0, 700.0, 100.0, 400.0])
    with pytest.raises(InputError, match="StarCatalog"):
        solve_lost_in_space(x, y, 1024, 768, 5000.0, None)
    with pytest.raises(InputError, match="width=1024.5 must be a whole number"):
        solve_lost_in_space(x, y, 1024.5, 768, 5000.0, catalog)
    with pytest.raises(InputError, match="field of 178° across the diagonal"):
        solve_lost_in_space(x, y, 1024, 768, 10.0, catalog)  # the focal length in mm?
    with pytest.raises(InputError, match=r"shape \(4, 2\)"):
        solve_lost_in_space(np.c_[x, x], np.c_[y, y], 1024, 768, 5000.0, catalog)


def test_the_weighted_refinement_gives_a_noisy_star_its_weight():
    """refine_camera with sigma_px: a star displaced by 3 px but given σ = 30 px moves the
    attitude by almost nothing; unweighted it moves it by a tenth of a pixel or more."""
    rng = np.random.default_rng(8)
    R = _random_rotation(rng)
    focal, centre = 5000.0, (511.5, 383.5)
    camera_f = np.column_stack([rng.uniform(-0.09, 0.09, (30, 2)), np.ones(30)])
    e = (camera_f / np.linalg.norm(camera_f, axis=1, keepdims=True)) @ R  # e = Rᵀ·f
    xy = project(R, focal, centre, 1, e)
    xy[0] += [3.0, 0.0]
    sigma = np.full(30, 0.1)
    sigma[0] = 30.0
    weighted = refine_camera(R, focal, centre, 1, e, xy, sigma_px=sigma)
    plain = refine_camera(R, focal, centre, 1, e, xy)

    def axis_px(fit):
        return angle_between(fit.camera_from_icrs[2], R[2]) * focal

    assert axis_px(weighted) < 0.002
    assert axis_px(plain) > 0.05
    assert abs(weighted.focal_length_px - focal) < 0.05


@pytest.mark.parametrize("fit_focal, fit_centre", [(True, False), (True, True), (False, False)])
def test_the_compiled_normal_equations_are_the_jacobians(fit_focal, fit_centre):
    """fitting.normal_equations against JᵀWJ, JᵀWr built from refine._linearise."""
    from boresight.solve import refine

    rng = np.random.default_rng(2)
    R = _random_rotation(rng)
    camera_f = np.column_stack([rng.uniform(-0.1, 0.1, (40, 2)), np.ones(40)])
    e = (camera_f / np.linalg.norm(camera_f, axis=1, keepdims=True)) @ R
    xy = project(R, 5000.0, (511.5, 383.5), -1, e) + rng.normal(scale=0.1, size=(40, 2))
    start = fitting.small_rotation(1e-4, -2e-4, 3e-4) @ R
    scale = rng.uniform(0.5, 2.0, 40)
    J, r = refine._linearise(start, 5010.0, np.array([510.0, 384.0]), -1, e, xy, fit_focal,
                             fit_centre)
    rows = np.repeat(scale, 2)[:, None]
    A, b, rr = fitting.normal_equations(start, 5010.0, 510.0, 384.0, -1.0, e, xy, scale,
                                        fit_focal, fit_centre)
    np.testing.assert_allclose(A, (J * rows).T @ (J * rows), rtol=1e-12, atol=1e-6)
    np.testing.assert_allclose(b, (J * rows).T @ (r * rows[:, 0]), rtol=1e-10, atol=1e-6)
    assert rr == pytest.approx(float((r * rows[:, 0]) @ (r * rows[:, 0])), rel=1e-12)


@pytest.mark.parametrize("fit_focal", [True, False])
def test_gauss_newton_in_scalars_takes_the_steps_of_the_normal_equations(fit_focal):
    """fitting.gauss_newton without the centre (its steps in scalars, the usual fit)
    against the loop written with numpy: normal_equations, numpy's solve, the small
    rotation.  Where JᵀJ is singular (three stars at one point: any turn about it fits)
    the steps still give a rotation that puts the star on its position."""
    rng = np.random.default_rng(11)
    R = _random_rotation(rng)
    camera_f = np.column_stack([rng.uniform(-0.1, 0.1, (30, 2)), np.ones(30)])
    e = (camera_f / np.linalg.norm(camera_f, axis=1, keepdims=True)) @ R
    xy = project(R, 5000.0, (511.5, 383.5), 1, e) + rng.normal(scale=0.1, size=(30, 2))
    scale = rng.uniform(0.5, 2.0, 30)
    start = fitting.small_rotation(2e-4, -1e-4, 3e-4) @ R
    R_ref, focal_ref = start.copy(), 5030.0
    for _ in range(10):
        A, b, _ = fitting.normal_equations(R_ref, focal_ref, 511.5, 383.5, 1.0, e, xy, scale,
                                           fit_focal, False)
        x = np.linalg.solve(A, b)
        R_ref = fitting.small_rotation(*x[:3]) @ R_ref
        focal_ref += x[3] if fit_focal else 0.0
        if max(abs(x[:3])) * focal_ref < 1e-7 and (abs(x[3]) if fit_focal else 0.0) < 1e-7:
            break
    A_ref, _, rr_ref = fitting.normal_equations(R_ref, focal_ref, 511.5, 383.5, 1.0, e, xy,
                                                scale, fit_focal, False)
    R_got, focal_got, cx, cy, A_got, rr_got = fitting.gauss_newton(
        start, 5030.0, 511.5, 383.5, 1.0, e, xy, scale, fit_focal, False, 10)
    assert (cx, cy) == (511.5, 383.5) and (focal_got == 5030.0) is not fit_focal
    np.testing.assert_allclose(R_got @ R_got.T, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(R_got, R_ref, atol=2e-13)  # 1e-9 px at 5000 px
    assert abs(focal_got - focal_ref) < 1e-9
    np.testing.assert_allclose(A_got, A_ref, rtol=1e-9, atol=1e-6)
    assert rr_got == pytest.approx(rr_ref, rel=1e-9)
    # Singular: the same star three times.
    R_one, focal_one, *_ = fitting.gauss_newton(start, 5030.0, 511.5, 383.5, 1.0, e[[0, 0, 0]],
                                                xy[[0, 0, 0]], scale[:3], fit_focal, False, 10)
    np.testing.assert_allclose(R_one @ R_one.T, np.eye(3), atol=1e-14)
    assert np.all(np.isfinite(R_one)) and np.isfinite(focal_one)
    assert np.abs(project(R_one, focal_one, (511.5, 383.5), 1, e[:1]) - xy[:1]).max() < 1e-6


def test_neighbours_are_every_pair_closer_than_the_radius():
    """The grid search of verify.neighbours against all pairs, on clustered and spread
    points, with points beyond the grid and a NaN (a star behind the camera), and on
    integer lattices where many distances tie (the lowest index must win)."""
    from boresight.solve.verify import neighbours

    rng = np.random.default_rng(8)
    for n_t, n_g, spread, radius, lattice in [
            (30, 3000, 1000.0, 3.0, False), (5, 50, 10.0, 2.0, False),
            (200, 400, 100.0, 7.5, False), (1, 10, 0.0, 1.0, False),
            (40, 2000, 60.0, 2.5, True), (1600, 300, 1000.0, 3.0, True)]:
        t = rng.uniform(0, spread, (n_t, 2))
        g = np.r_[rng.uniform(-50, spread + 50, (n_g, 2)),
                  t[: n_t // 2] + rng.normal(0, radius / 2, (n_t // 2, 2)), [[np.nan, 1.0]]]
        if lattice:
            t, g = np.round(t), np.round(g)
        d = np.hypot(t[:, None, 0] - g[None, :, 0], t[:, None, 1] - g[None, :, 1])
        close = d < radius
        found = neighbours(t, g, radius)
        np.testing.assert_array_equal(found.per_t, close.sum(axis=1))
        np.testing.assert_array_equal(found.per_g, close.sum(axis=0))
        d_t = np.where(close, d, np.inf)
        has = close.any(axis=1)
        np.testing.assert_array_equal(found.nearest_g, np.where(has, d_t.argmin(axis=1), -1))
        np.testing.assert_allclose(found.distance_t, d_t.min(axis=1), rtol=1e-12)
        np.testing.assert_array_equal(found.brightest_g, np.where(has, close.argmax(axis=1), -1))
        has_g = close.any(axis=0)
        np.testing.assert_array_equal(found.nearest_t, np.where(has_g, d_t.argmin(axis=0), -1))
        # The frame stars binned once serve one predicted list after another.
        bins = kernels.frame_bins(np.ascontiguousarray(t), radius)
        for other in (g, g[::-1].copy(), g[: n_g // 3].copy()):
            again = kernels.neighbours_in(bins, np.ascontiguousarray(t), other, radius,
                                          kernels.NO_KEYS)
            fresh = kernels.neighbours_within(np.ascontiguousarray(t), other, radius,
                                              kernels.NO_KEYS)
            for a, b in zip(again, fresh, strict=True):
                np.testing.assert_array_equal(a, b)


def test_the_stars_within_reach_are_every_one_near_a_frame_star():
    """rounds.within_reach: every predicted star within the reach of a frame star, and
    none beyond the 3×3 cells around it (a cell is at least the reach; at most
    16,384 of them over the frame stars' extent)."""
    from boresight.solve.rounds import within_reach

    rng = np.random.default_rng(21)
    for n_t, reach in ((30, 16.0), (1, 5.0), (400, 3.0)):
        t_xy = rng.uniform(0, 1000, (n_t, 2))
        g_xy = rng.uniform(-100, 1100, (5000, 2))
        got = within_reach(t_xy, g_xy, reach)
        d = np.hypot(*(g_xy[:, None, :] - t_xy[None, :, :]).transpose(2, 0, 1)).min(axis=1)
        assert np.all(np.diff(got) > 0)
        assert set(np.flatnonzero(d < reach)) <= set(got.tolist())
        cells = min(16384, max(256, 64 * n_t))
        cell = max(reach, np.sqrt((np.ptp(t_xy[:, 0]) + 2 * reach)
                                  * (np.ptp(t_xy[:, 1]) + 2 * reach) / cells))
        assert d[got].max(initial=0.0) < 2 * np.sqrt(2) * cell * (1 + 1e-9)
    assert len(within_reach(np.zeros((0, 2)), g_xy, 3.0)) == 0


def _python_rounds(R, focal, centre, parity, e_deep, xy, sigma, radius, size, rounds,
                   fit_focal, fit_centre, max_centre_sigma):
    """The finish's rounds as they were written in Python before they were compiled
    (rounds.finish_rounds): the reference it is held to."""
    from boresight.solve.refine import project_in_frame
    from boresight.solve.verify import neighbours

    previous, refined = None, None
    for round_ in range(rounds):
        xy_all, inside = project_in_frame(R, focal, centre, parity, e_deep, size)
        pairs = neighbours(xy, xy_all[inside], radius)
        t, g, _ = pairs.mutual()
        matched = (t.tobytes(), inside[g].tobytes())
        if len(t) < 4 or matched == previous:
            break
        previous = matched
        e, sigma_t = e_deep[inside[g]], sigma[t]
        if round_ == 0:
            camera = CameraModel(focal, *size, centre, parity=parity)
            R = wahba_rotation(e, camera.unproject(xy[t, 0], xy[t, 1]), 1.0 / sigma_t**2)
        keep = np.ones(len(t), dtype=bool)
        for _ in range(2):
            refined = refine_camera(R, focal, centre, parity, e[keep], xy[t[keep]],
                                    fit_focal_length=fit_focal and keep.sum() >= 6,
                                    fit_principal_point=fit_centre and keep.sum() >= 10,
                                    max_principal_point_sigma_px=max_centre_sigma,
                                    sigma_px=sigma_t[keep])
            predicted = project(refined.camera_from_icrs, refined.focal_length_px,
                                refined.principal_point_px, parity, e)
            error = np.linalg.norm(predicted - xy[t], axis=1) / sigma_t
            scale = 1.4826 * np.median(error[keep]) / np.sqrt(np.log(4.0))
            clipped = error * sigma_t <= np.maximum(3.0 * scale * sigma_t, 0.1 * radius)
            if np.array_equal(clipped, keep):
                break
            keep = clipped
        R, focal, centre = (refined.camera_from_icrs, refined.focal_length_px,
                            refined.principal_point_px)
    xy_all, inside = project_in_frame(R, focal, centre, parity, e_deep, size)
    return R, focal, centre, refined, inside, neighbours(xy, xy_all[inside], radius)


@pytest.mark.parametrize("fov_deg, parity, fit_centre, max_centre_sigma, slack, focal_error",
                         [(20.0, 1, True, 50.0, 1e9, 0.003), (20.0, -1, False, 1.0, 1e9, 0.003),
                          (6.0, 1, True, 1.0, 1e9, 0.003), (12.0, 1, False, 1.0, 1e9, 0.003),
                          (20.0, 1, True, 50.0, 28.0, 0.003), (12.0, -1, False, 1.0, 28.0, 0.003),
                          (12.0, 1, False, 1.0, 28.0, 0.02), (12.0, 1, False, 1.0, 6.0, 0.003)])
def test_the_compiled_rounds_are_the_python_rounds(fov_deg, parity, fit_centre,
                                                   max_centre_sigma, slack, focal_error):
    """rounds.finish_rounds against the Python rounds it replaced, on a frame of 60 stars
    (5 moved by 2-6 px, 20 false) and a deep list of 400 directions, from an attitude
    0.5 px and a focal length 0.3 % off: the same matches, camera and sigmas.  With a
    slack of 28 px the rounds project only the stars within it of a frame star (3 px
    of the corners' move here; 13 px from a focal length 2 % off, past the 9.5 px
    allowed, after which they project them all), with 6 px (less than ΔR) all of them:
    the same again."""
    from boresight.solve import rounds
    from boresight.solve.refine import fit_sigma
    from boresight.solve.rounds import finish_rounds

    rng = np.random.default_rng(int(fov_deg) + parity)
    size = (1024, 768)
    focal = 0.5 * size[0] / np.tan(np.radians(fov_deg) / 2)
    R = _random_rotation(rng)
    camera_f = np.column_stack([rng.uniform(-0.7, 0.7, (400, 2)) * size[0] / focal,
                                np.ones(400)])
    e_deep = (camera_f / np.linalg.norm(camera_f, axis=1, keepdims=True)) @ R
    xy_all, inside = kernels.pinhole(R, focal, 511.5, 383.5, float(parity), e_deep,
                                     *map(float, size))
    stars = xy_all[inside[:60]] + rng.normal(0, 0.1, (60, 2))
    stars[:5] += rng.uniform(2, 6, (5, 2)) * rng.choice([-1, 1], (5, 2))
    stars = np.r_[stars, rng.uniform([0, 0], size, (20, 2))]
    sigma = rng.uniform(0.05, 0.3, len(stars))
    start = fitting.small_rotation(0.5 / focal, -0.3 / focal, 1e-4) @ R
    start_focal = (1 + focal_error) * focal
    expected = _python_rounds(start, start_focal, (511.5, 383.5), parity, e_deep, stars,
                              sigma, 3.0 * 3, size, 4, True, fit_centre, max_centre_sigma)
    given = (kernels.pinhole(start, start_focal, 511.5, 383.5, float(parity), e_deep, 0.0,
                             0.0)[0] if slack == 28.0 else np.zeros((0, 2)))  # or made there
    got = finish_rounds(start, start_focal, 511.5, 383.5, float(parity), e_deep,
                        kernels.NO_KEYS, stars, sigma, 9.0, *map(float, size), 4, True,
                        fit_centre, max_centre_sigma, 10, slack, given,
                        kernels.frame_bins(stars, 9.0), rounds.no_first(), 0)
    # The same list in another order, with its rows as keys: the same rounds.
    shuffled = rng.permutation(len(e_deep))
    again = finish_rounds(start, start_focal, 511.5, 383.5, float(parity),
                          np.ascontiguousarray(e_deep[shuffled]), shuffled, stars, sigma, 9.0,
                          *map(float, size), 4, True, fit_centre, max_centre_sigma, 10, slack,
                          np.ascontiguousarray(given[shuffled]) if len(given) else given,
                          kernels.frame_bins(stars, 9.0), rounds.no_first(), 0)
    for a, b in zip(got[:10], again[:10], strict=True):
        np.testing.assert_array_equal(a, b)
    assert got[13] == again[13]
    # Every star projected in every round (no reach): the same rounds.
    whole = finish_rounds(start, start_focal, 511.5, 383.5, float(parity), e_deep,
                          kernels.NO_KEYS, stars, sigma, 9.0, *map(float, size), 4, True,
                          fit_centre, max_centre_sigma, 10, slack, given,
                          kernels.frame_bins(stars, 9.0), rounds.no_first(), 10**9)
    for a, b in zip(got, whole, strict=True):
        if isinstance(a, tuple):
            for u, v in zip(a, b, strict=True):
                np.testing.assert_array_equal(u, v)
        else:
            np.testing.assert_array_equal(a, b)
    t_again, g_again = rounds.mutual_pairs(again[12][2], again[12][3])
    t_got, g_got = rounds.mutual_pairs(got[12][2], got[12][3])
    np.testing.assert_array_equal(t_again, t_got)
    np.testing.assert_array_equal(shuffled[again[11][g_again]], got[11][g_got])
    R_got, focal_got, cx, cy, A, rr, fit_stars, with_focal, with_centre, refits = got[:10]
    R_ref, focal_ref, centre_ref, refined, inside_ref, pairs_ref = expected
    assert refits >= 1 and fit_stars == 55  # the five moved stars left out
    assert with_centre == (max_centre_sigma > 1.0)  # determined to 1-50 px: kept only then
    np.testing.assert_allclose(R_got, R_ref, atol=1e-13)
    assert focal_got == pytest.approx(focal_ref, abs=1e-8)
    np.testing.assert_allclose([cx, cy], centre_ref, atol=1e-8)
    assert with_centre == refined.principal_point_fitted
    np.testing.assert_array_equal(got[11], inside_ref)
    pairs = Neighbours(*got[12])
    assert got[13] == tuple(pairs.counts().as_dict().values())
    (t, g, d), (t_ref, g_ref, d_ref) = pairs.mutual(), pairs_ref.mutual()
    np.testing.assert_array_equal(t, t_ref)
    np.testing.assert_array_equal(g, g_ref)
    np.testing.assert_allclose(d, d_ref, atol=1e-9)
    sigma_got = fit_sigma(A, rr, fit_stars, with_focal, with_centre)
    for key, value in refined.sigma.items():
        if value is None:
            assert sigma_got[key] is None
        else:
            np.testing.assert_allclose(sigma_got[key], value, rtol=1e-8)
    # The rounds land on the true camera, within the fit's own errors: the shifted and
    # false stars are left out.
    axis_sigma_px = focal * float(np.hypot(*sigma_got["attitude_rad"][:2]))
    assert angle_between(R_got[2], R[2]) * focal < 4 * axis_sigma_px + 1e-3
    assert abs(focal_got - focal) < 4 * sigma_got["focal_length_px"]


def test_binomial_tails_are_scipys():
    """kernels.log_binomial_tail against scipy's bdtrc, from certain to 1e-300."""
    from scipy.special import bdtrc

    for n in (1, 2, 5, 30, 100, 2048):
        for p in (1e-9, 1e-4, 0.003, 0.1, 0.5, 0.97, 1.0):
            for k in sorted({1, 2, n // 3 + 1, n // 2 + 1, n}):
                expected = bdtrc(k - 1, n, p)
                got = np.exp(kernels.log_binomial_tail(k, n, p))
                if expected > 1e-300:
                    assert got == pytest.approx(expected, rel=1e-11), (k, n, p)
                else:
                    assert got < 1e-290
    assert kernels.log_binomial_tail(0, 10, 0.5) == 0.0
    assert kernels.log_binomial_tail(11, 10, 0.5) == -np.inf
    assert kernels.log_binomial_tail(1, 10, 0.0) == -np.inf


def test_false_match_probability_is_the_binomial_bound():
    """verify.chance_of_ranks (compiled) against the numpy and scipy expression of the
    same bound, on frames of 5-300 stars whose brightest partners are drawn at random."""
    from scipy.special import bdtrc

    from boresight.solve.verify import BRIGHTEST_CUTS, chance_of_ranks

    def reference(brightest_g, n_g, radius, area, trials):
        n_t = len(brightest_g)
        rank = np.where(brightest_g >= 0, brightest_g, n_g)
        _, first = np.unique(rank, return_index=True)  # a partner counts once, first
        rank[np.setdiff1d(np.arange(n_t), first)] = n_g
        g_cuts = np.array([m for m in BRIGHTEST_CUTS if m < n_g] + [n_g])
        t_cuts = np.array([n for n in BRIGHTEST_CUTS if n < n_t] + [n_t])
        matched = np.cumsum(rank[None, :] < g_cuts[:, None], axis=1)[:, t_cuts - 1]
        p = np.minimum(1.0, g_cuts * np.pi * radius**2 / area)[:, None]
        tails = bdtrc(np.maximum(matched - 1, 0), t_cuts[None, :], p)
        best = float(np.min(np.where(matched > 0, tails, 1.0)))
        return min(1.0, best * len(g_cuts) * len(t_cuts) * max(trials, 1))

    rng = np.random.default_rng(5)
    for n_t, n_g, share in [(5, 40, 0.0), (27, 3840, 0.9), (30, 700, 0.3), (300, 5000, 0.5),
                            (12, 12, 1.0), (60, 2500, 0.05)]:
        brightest = np.where(rng.random(n_t) < share, rng.integers(0, n_g, n_t), -1)
        brightest[: n_t // 3] = np.minimum(brightest[: n_t // 3], rng.integers(0, 20))
        for radius, trials in [(3.0, 1), (9.0, 40), (1.0, 0)]:
            expected = reference(brightest, n_g, radius, 1024 * 768.0, trials)
            got = chance_of_ranks(brightest, n_g, radius, 1024 * 768.0, trials)
            if expected > 1e-300:
                assert got == pytest.approx(expected, rel=1e-10)
            else:
                assert got < 1e-290


def test_the_compiled_rotation_check_is_the_papers():
    """kernels.is_proper_rotation against attitude.is_rotation: rotations, a mirror
    (det −1), a scaled matrix, a NaN, and rotations perturbed about the tolerance."""
    rng = np.random.default_rng(3)
    cases = [_random_rotation(rng) for _ in range(5)]
    cases += [np.diag([1.0, 1.0, -1.0]) @ cases[0], 1.001 * cases[1], np.full((3, 3), np.nan)]
    for scale in (1e-11, 5e-10, 2e-9, 1e-6):
        cases += [cases[2] + rng.normal(0, scale, (3, 3)) for _ in range(5)]
    for R in cases:
        R = np.ascontiguousarray(R)
        assert kernels.is_proper_rotation(R, 1e-9) == is_rotation(R, 1e-9)


def test_the_polar_rotation_is_the_svds():
    """:func:`fitting.polar_rotation`: U·Vᵀ of the SVD of B where det B > 0 (Wahba's
    rotation, as numpy's SVD gives it), to 1e-13; refused (the SVD taken instead) where
    det B ≤ 0 or B is nearly singular."""
    rng = np.random.default_rng(21)
    for scale in (1e-3, 1.0, 1e6):
        for _ in range(200):
            B = rng.normal(size=(3, 3)) * scale
            R, settled = fitting.polar_rotation(B)
            u, s, vt = np.linalg.svd(B)
            if np.linalg.det(B) > 1e-9 * (np.linalg.norm(B) / np.sqrt(3)) ** 3:
                assert settled
                np.testing.assert_allclose(R, u @ vt, atol=1e-13)
                assert is_rotation(R)
            else:
                assert not settled
    # Wahba's B of two directions has rank 2: left to the SVD.
    R_true = _random_rotation(rng)
    e = np.array([[0.0, 0.0, 1.0], [1e-2, 0.0, 1.0]])
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    assert not fitting.polar_rotation((e @ R_true.T).T @ e)[1]


def test_parameter_errors_by_cholesky_are_the_inverses():
    """:func:`fitting.parameter_errors` by Cholesky against numpy's inverse of JᵀJ, and
    inf where it is singular."""
    rng = np.random.default_rng(22)
    for k in (3, 4, 6):
        J = rng.normal(size=(40, k)) * np.logspace(0, 4, k)
        A = J.T @ J
        errors = fitting.parameter_errors(A, 7.5, 20)
        expected = np.sqrt(np.diag(np.linalg.inv(A)) * 7.5 / max(2 * 20 - k, 1))
        np.testing.assert_allclose(errors, expected, rtol=1e-9)
    singular = np.outer([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])
    assert np.all(np.isinf(fitting.parameter_errors(singular, 1.0, 10)))


def test_the_small_sorts_are_numpys():
    """kernels.sorted_copy and order_by_most, by insertion up to SMALL_SORT values,
    give numpy's sort (NaN last) and stable argsort of the negated counts, at every
    length around the cut and with many ties."""
    rng = np.random.default_rng(31)
    for n in list(range(0, 40)) + [100]:
        counts = rng.integers(-1, 4, n).astype(np.int64)
        np.testing.assert_array_equal(kernels.order_by_most(counts),
                                      np.argsort(-counts, kind="mergesort"))
        ties = rng.integers(0, 5, n).astype(np.float64)
        ties[rng.random(n) < 0.1] = np.nan
        np.testing.assert_array_equal(kernels.sorted_copy(ties), np.sort(ties))
        rows = rng.integers(0, 10, n).astype(np.int64)
        np.testing.assert_array_equal(kernels.sorted_copy(rows), np.sort(rows))
        assert n == 0 or not np.shares_memory(kernels.sorted_copy(rows), rows)


def test_ranks_by_key_are_the_ranks_in_the_sorted_list():
    """:func:`kernels.ranks_by_key`: how many keys are lower than each chosen one's, as
    its index in the list sorted by key would say; −1 stays −1."""
    rng = np.random.default_rng(23)
    keys = rng.permutation(5000)[:3000].astype(np.int64)
    chosen = np.r_[rng.choice(3000, 30), [-1, -1]]
    ranks = kernels.ranks_by_key(chosen, keys)
    expected = [np.sum(keys < keys[c]) if c >= 0 else -1 for c in chosen]
    assert ranks.tolist() == expected
    assert kernels.ranks_by_key(np.array([-1]), keys).tolist() == [-1]


_BOUNDS_CHECKED_SOLVE = """
import json, numpy as np
from boresight.api import load_catalog
from boresight.solve.lost_in_space import solve_lost_in_space
catalog = load_catalog()
out = []
for x, y, focal in json.loads(input()):
    s = solve_lost_in_space(np.array(x), np.array(y), 1024, 768, focal, catalog)
    out.append([s.status, s.triangles, s.candidates])
print(json.dumps(out))
"""


@pytest.mark.slow
def test_the_compiled_solve_stays_within_its_arrays(catalog, tmp_path):
    """With numba's bounds checks on (NUMBA_BOUNDSCHECK=1, compiled afresh: about 100 s)
    the solve indexes no array past its end, on a 60° field of random dots, where most
    sides pass the pair catalog's 10° and fainter stars join the triples (one had
    written a quick-test star past the end of its list), on six stars, fewer than the
    ten that form triangles (the search had read a seventh), and on a solved 11.5° frame;
    and it finds what the unchecked code finds."""
    import json
    import os
    import subprocess
    import sys

    rng = np.random.default_rng(0)
    wide = (rng.uniform(0, 1024, 40), rng.uniform(0, 768, 40), 887.0)
    camera = CameraModel(5100.0, 1024, 768)
    R = camera_from_pointing(np.radians(84.0), np.radians(-3.0), 0.0)
    stars = detect_stars(simulate_frame(catalog, camera, R, seed=1).to_frame())
    few = (rng.uniform(0, 1024, 6), rng.uniform(0, 768, 6), 5000.0)  # below triangle_stars
    lists = [wide, (stars.x[:40], stars.y[:40], 5100.0), few]
    expected = []
    for x, y, focal in lists:
        s = solve_lost_in_space(x, y, 1024, 768, focal, catalog)
        expected.append([s.status, s.triangles, s.candidates])
    assert [status for status, _, _ in expected] == ["no_match", "solved", "no_match"]
    assert expected[0][1] > 20  # the wide field's search reached fainter stars
    done = subprocess.run(
        [sys.executable, "-c", _BOUNDS_CHECKED_SOLVE],
        input=json.dumps([[x.tolist(), y.tolist(), f] for x, y, f in lists]),
        capture_output=True, text=True, timeout=900, check=False,
        env={**os.environ, "NUMBA_BOUNDSCHECK": "1", "NUMBA_CACHE_DIR": str(tmp_path)})
    assert done.returncode == 0, done.stderr[-2000:]
    assert json.loads(done.stdout.splitlines()[-1]) == expected


def test_a_star_list_given_twice_is_not_solved(catalog):
    """Each random dot twice, at the same place or 0.3 px apart (a list given twice, a
    star detected twice): one coincidence each under chance, not two.  Counted twice,
    71 of 80 such lists were accepted (false-match probabilities 1e-12 to 9.6e-7)."""
    for seed in range(12):
        rng = np.random.default_rng(2000 + seed)
        n = int(rng.integers(10, 30))
        x, y = rng.uniform(0, 1024, n), rng.uniform(0, 768, n)
        jitter = rng.normal(0, 0.3, (2, n))
        for xx, yy in ((np.repeat(x, 2), np.repeat(y, 2)),
                       (np.r_[x, x + jitter[0]], np.r_[y, y + jitter[1]])):
            solution = solve_lost_in_space(xx, yy, 1024, 768, 5000.0, catalog)
            assert solution.status == "no_match", seed
