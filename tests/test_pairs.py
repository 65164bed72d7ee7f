"""The pair-distance catalog D7.5 (paper 000 §4): counts against the paper's,
and the range query of formulas (14)-(15) against brute force."""

import numpy as np
import pytest

from boresight.api import (
    ARCSEC,
    DEG,
    PAPER_D75_PAIRS,
    PAPER_G75_STARS,
    angle_between,
    build_pairs,
    unit_vectors,
)
from boresight.errors import InputError


def brute_force_pairs(vectors: np.ndarray, max_separation_rad: float):
    """Every pair (i < j) closer than the limit, by comparing each star with all others."""
    first, second, separation = [], [], []
    cos_limit = np.cos(max_separation_rad) - 1e-9  # a margin; the exact test is on the angle
    for start in range(0, len(vectors), 512):
        block = vectors[start:start + 512]
        i, j = np.nonzero(block @ vectors.T > cos_limit)
        i += start
        keep = j > i
        i, j = i[keep], j[keep]
        d = angle_between(vectors[i], vectors[j])
        close = d < max_separation_rad
        first.append(i[close])
        second.append(j[close])
        separation.append(d[close])
    return np.concatenate(first), np.concatenate(second), np.concatenate(separation)


@pytest.fixture(scope="module")
def brute(catalog):
    i, j, d = brute_force_pairs(catalog.bright.vectors, 10 * DEG)
    return i.astype(np.int64) * len(catalog.bright) + j, d


def test_counts_against_the_paper(catalog, report):
    stars, pairs = catalog.info.bright_stars, catalog.info.pairs
    star_diff = 100 * (stars - PAPER_G75_STARS) / PAPER_G75_STARS
    pair_diff = 100 * (pairs - PAPER_D75_PAIRS) / PAPER_D75_PAIRS
    report(f"G7.5: {stars:,} stars, paper {PAPER_G75_STARS:,} ({star_diff:+.2f} %)")
    report(f"D7.5: {pairs:,} pairs, paper {PAPER_D75_PAIRS:,} ({pair_diff:+.2f} %)")
    assert abs(star_diff) < 3.0
    assert abs(pair_diff) < 3.0


def test_structure(catalog):
    pairs, bright = catalog.pairs, catalog.bright
    assert np.all(np.diff(pairs.separation_rad) >= 0), "sorted by increasing d"
    assert pairs.separation_rad[-1] < 10 * DEG
    assert np.all(pairs.first < pairs.second)
    assert np.all(bright.g_mag[pairs.first] <= bright.g_mag[pairs.second]), "m1 <= m2"
    assert np.all(bright.g_mag < 7.5) and catalog.stars.g_mag[len(bright)] >= 7.5


def test_every_pair_equals_brute_force(catalog, brute):
    keys, distances = brute
    ours = catalog.pairs.first.astype(np.int64) * len(catalog.bright) + catalog.pairs.second
    order, brute_order = np.argsort(ours), np.argsort(keys)
    np.testing.assert_array_equal(ours[order], keys[brute_order])
    np.testing.assert_allclose(catalog.pairs.separation_rad[order], distances[brute_order],
                               rtol=0, atol=1e-12)


def test_range_query_equals_brute_force_scan(catalog, brute):
    keys, distances = brute
    rng = np.random.default_rng(20261212)
    n = len(catalog.bright)
    for _ in range(300):
        width = 10 ** rng.uniform(np.log10(1 * ARCSEC), np.log10(1 * DEG))
        low = rng.uniform(0, 10 * DEG - width)
        high = low + width
        window = catalog.pairs.between(low, high)
        ours = np.sort(window.first.astype(np.int64) * n + window.second)
        expected = np.sort(keys[(distances >= low) & (distances <= high)])
        np.testing.assert_array_equal(ours, expected)
        assert np.all((window.separation_rad >= low) & (window.separation_rad <= high))


def test_window_edges_are_inclusive(catalog):
    d = catalog.pairs.separation_rad
    k = len(d) // 2
    rows = catalog.pairs.window(d[k], d[k])
    assert rows.start <= k < rows.stop
    assert catalog.pairs.window(10 * DEG, 11 * DEG).stop - catalog.pairs.window(
        10 * DEG, 11 * DEG).start == 0


def test_build_with_other_limits_equals_brute_force():
    rng = np.random.default_rng(7)
    ra, dec = rng.uniform(0, 2 * np.pi, 3000), np.arcsin(rng.uniform(-1, 1, 3000))
    vectors = unit_vectors(ra, dec)
    pairs = build_pairs(vectors, 25 * DEG)
    i, j, d = brute_force_pairs(vectors, 25 * DEG)
    assert len(pairs) == len(i)
    assert set(zip(pairs.first.tolist(), pairs.second.tolist(), strict=True)) == set(
        zip(i.tolist(), j.tolist(), strict=True))


def test_the_magnitude_tiers_are_the_pairs_among_the_brightest(catalog):
    """Each tier of :func:`pair_tiers` is the pairs whose stars are both among its count
    of the brightest, sorted as the catalog is; the counts step down by the ceiling."""
    tiers = catalog.pair_tiers(3.0)
    counts = tiers.counts.tolist()
    assert counts[0] == catalog.info.bright_stars and counts[-1] >= 3 > counts[-1] / 3
    assert all(counts[k + 1] == int(np.ceil(counts[k] / 3.0)) for k in range(len(counts) - 1))
    assert tiers.whole is catalog.pairs
    # The rows in uint16 for a bright list of up to 65,536 stars (the G < 7.5 one).
    assert catalog.info.bright_stars <= 1 << 16
    assert tiers.whole_first.dtype == tiers.first.dtype == np.uint16
    assert np.array_equal(tiers.whole_first, catalog.pairs.first)
    assert np.array_equal(tiers.whole_second, catalog.pairs.second)
    for k, count in enumerate(counts[1:], start=1):
        rows = slice(tiers.start[k - 1], tiers.start[k])
        keep = catalog.pairs.second < count
        assert np.array_equal(tiers.separation_rad[rows], catalog.pairs.separation_rad[keep])
        assert np.array_equal(tiers.first[rows], catalog.pairs.first[keep])
        assert np.array_equal(tiers.second[rows], catalog.pairs.second[keep])
    assert catalog.pair_tiers(3.0) is tiers
    with pytest.raises(InputError, match="tier step"):
        catalog.pair_tiers(1.0)
