"""Unit vectors and angles: round trips at the poles and across RA 0/360, and
the accuracy of angle_between where arccos fails."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from boresight.api import ARCSEC, angle_between, chord_from_angle, radec_from_vectors, unit_vectors

ra_strategy = st.floats(0.0, 2 * np.pi, exclude_max=True)
dec_strategy = st.floats(-np.pi / 2, np.pi / 2)


@given(ra_strategy, dec_strategy)
def test_radec_round_trip(ra, dec):
    ra2, dec2 = radec_from_vectors(unit_vectors(ra, dec))
    # Compare directions, not components: at the poles RA is undefined.
    assert angle_between(unit_vectors(ra2, dec2), unit_vectors(ra, dec)) < 1e-6 * ARCSEC
    assert 0.0 <= ra2 < 2 * np.pi


def test_ra_wraps_into_0_2pi():
    ra, _ = radec_from_vectors(unit_vectors(np.radians([-0.001, 359.999, 360.0]), 0.0))
    np.testing.assert_allclose(np.degrees(ra), [359.999, 359.999, 0.0], atol=1e-9)


@given(st.floats(1e-12, np.pi - 1e-9))
def test_angle_between_equator_points_is_their_ra_difference(angle):
    # Two points on the equator, `angle` apart in RA, are exactly `angle` apart.
    u = unit_vectors(0.0, 0.0)
    v = unit_vectors(angle, 0.0)
    assert abs(angle_between(u, v) - angle) <= 1e-15 + 4e-16 * angle


def test_angle_between_keeps_digits_where_arccos_loses_them():
    angle = 1e-3 * ARCSEC
    u, v = unit_vectors(0.0, 0.3), unit_vectors(angle / np.cos(0.3), 0.3)
    assert abs(angle_between(u, v) - angle) < 1e-6 * angle
    naive = np.arccos(np.clip(u @ v, -1, 1))
    assert abs(naive - angle) > 0.01 * angle  # why atan2 is used


def test_chord_matches_distance_between_unit_vectors():
    angles = np.radians([0.0, 1.0, 10.0, 90.0, 180.0])
    chords = np.linalg.norm(unit_vectors(angles, 0.0) - unit_vectors(0.0, 0.0), axis=1)
    np.testing.assert_allclose(chord_from_angle(angles), chords, atol=1e-15)


def test_a_pointing_that_is_not_finite_is_refused():
    from boresight.api import InputError, camera_from_pointing

    for angles in ((np.nan, 0.0, 0.0), (0.0, np.inf, 0.0), (0.0, 0.0, np.nan)):
        with pytest.raises(InputError, match="must be finite"):
            camera_from_pointing(*angles)
