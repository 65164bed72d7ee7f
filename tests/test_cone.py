"""Cone search of the deep list against brute force, at the poles and across RA 0/360."""

import numpy as np
import pytest

from boresight.api import DEG, InputError, angle_between, unit_vectors

CENTRES_DEG = [(0.0, 90.0), (123.0, -90.0), (0.0, 0.0), (359.99, 12.0), (0.02, -45.0),
               (180.0, 89.5), (300.0, -89.9), (90.0, 0.0)]


def brute_force_cone(vectors, g_mag, center, radius, mag_limit):
    separation = angle_between(vectors, center)
    inside = separation <= radius
    if mag_limit is not None:
        inside &= g_mag < mag_limit
    # Stars within 1e-12 rad of the edge may fall either way in floating point.
    edge = np.abs(separation - radius) < 1e-12
    return np.flatnonzero(inside), np.flatnonzero(edge)


def random_cones(count):
    rng = np.random.default_rng(11)
    for k in range(count):
        if k < len(CENTRES_DEG):
            ra, dec = np.radians(CENTRES_DEG[k])
        else:
            ra, dec = rng.uniform(0, 2 * np.pi), np.arcsin(rng.uniform(-1, 1))
        # The grid serves cones to 30°, the KD-tree wider ones.
        radius = 10 ** rng.uniform(np.log10(0.05 * DEG), np.log10(45 * DEG))
        mag_limit = [None, 10.0, 7.5, 6.0, 9.3][k % 5]
        yield unit_vectors(ra, dec), radius, mag_limit


@pytest.mark.parametrize("k", range(4))
def test_cone_equals_brute_force(catalog, k):
    stars = catalog.stars
    for center, radius, mag_limit in list(random_cones(60))[k::4]:
        rows = catalog.cone(center, radius, mag_limit)
        expected, edge = brute_force_cone(stars.vectors, stars.g_mag, center, radius, mag_limit)
        np.testing.assert_array_equal(np.setdiff1d(rows, edge), np.setdiff1d(expected, edge))
        # The rows with their vectors, as the identification takes them (from the grid's
        # copy within 30°): the same rows, ascending, and exactly the catalog's vectors.
        with_vectors, vectors = catalog.cone_stars(center, radius, mag_limit)
        np.testing.assert_array_equal(with_vectors, rows)
        assert np.all(np.diff(rows) > 0)
        np.testing.assert_array_equal(vectors, stars.vectors[rows])
        assert np.all(np.diff(rows) > 0), "ascending rows, so by increasing G"


def test_cone_across_ra_zero_finds_stars_on_both_sides(catalog):
    rows = catalog.cone(unit_vectors(0.0, 0.0), 2 * DEG)
    ra = np.degrees(catalog.stars.ra_rad[rows])
    assert np.any(ra < 2) and np.any(ra > 358)


def test_cone_at_the_pole_covers_every_ra(catalog):
    rows = catalog.cone(unit_vectors(0.0, -np.pi / 2), 3 * DEG)
    ra = np.degrees(catalog.stars.ra_rad[rows])
    assert np.histogram(ra, bins=12, range=(0, 360))[0].min() > 0


def test_whole_sky_cone_returns_every_star(catalog):
    assert len(catalog.cone([0, 0, 1], np.pi)) == len(catalog.stars)


@pytest.mark.parametrize("center,radius", [([0, 0, 1], 0.0), ([0, 0, 1], -1.0),
                                           ([0, 0, 1], 4.0), ([0, 0, 0], 0.1),
                                           ([0, 0, 1], float("nan")), ([1, 2], 0.1)])
def test_bad_cone_arguments_raise(catalog, center, radius):
    with pytest.raises(InputError):
        catalog.cone(center, radius)
