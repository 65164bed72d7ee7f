"""Unit vectors and angles on the celestial sphere.

Vectors have shape ``(N, 3)``, one row per direction, as
:class:`scipy.spatial.transform.Rotation` and :class:`scipy.spatial.cKDTree`
expect.  Angles are radians.
"""

import numpy as np

from boresight.errors import InputError


def unit_vectors(ra_rad, dec_rad) -> np.ndarray:
    """Return the unit vectors of equatorial directions (paper 000, formula (5)).

    ``e_x = cos δ cos α``, ``e_y = cos δ sin α``, ``e_z = sin δ``.

    Parameters
    ----------
    ra_rad, dec_rad : array_like
        Right ascension and declination in radians, broadcast together.

    Returns
    -------
    numpy.ndarray
        Shape ``(..., 3)``.

    Examples
    --------
    >>> unit_vectors(0.0, np.pi / 2).round(12) + 0.0
    array([0., 0., 1.])
    """
    ra, dec = np.broadcast_arrays(np.asarray(ra_rad, dtype=np.float64),
                                  np.asarray(dec_rad, dtype=np.float64))
    cos_dec = np.cos(dec)
    return np.stack([cos_dec * np.cos(ra), cos_dec * np.sin(ra), np.sin(dec)], axis=-1)


def radec_from_vectors(vectors) -> tuple[np.ndarray, np.ndarray]:
    """Return right ascension in [0, 2π) and declination of direction vectors.

    The inverse of :func:`unit_vectors` (paper 000, formula (19)); the vectors
    need not be normalised.

    Examples
    --------
    >>> ra, dec = radec_from_vectors([0.0, -1.0, 0.0])
    >>> float(np.degrees(ra)), float(np.degrees(dec))
    (270.0, 0.0)
    """
    v = np.asarray(vectors, dtype=np.float64)
    ra = np.mod(np.arctan2(v[..., 1], v[..., 0]), 2 * np.pi)
    # A tiny negative angle (RA 360° rounds to sin = -2e-16) mods to exactly 2π.
    ra = np.where(ra >= 2 * np.pi, 0.0, ra)
    dec = np.arctan2(v[..., 2], np.hypot(v[..., 0], v[..., 1]))
    return ra, dec


def angle_between(u, v) -> np.ndarray:
    """Return the angle in radians between direction vectors ``u`` and ``v``.

    Uses ``atan2(|u × v|, u · v)``, accurate at every angle, where the paper's
    ``arccos(u · v)`` (formulas (6), (10), (13)) loses half its digits near 0
    and π.

    Examples
    --------
    >>> float(angle_between([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]) / (np.pi / 2))
    1.0
    """
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    cross = np.cross(u, v)
    return np.arctan2(np.sqrt(np.einsum("...i,...i->...", cross, cross)),
                      np.einsum("...i,...i->...", u, v))


def chord_from_angle(angle_rad) -> np.ndarray:
    """Return the straight-line distance between unit vectors ``angle_rad`` apart.

    KD-trees of unit vectors search by chord; ``chord = 2 sin(θ/2)``.

    Examples
    --------
    >>> float(chord_from_angle(np.pi))
    2.0
    """
    return 2.0 * np.sin(0.5 * np.asarray(angle_rad, dtype=np.float64))


def camera_from_pointing(ra_rad: float, dec_rad: float, roll_rad: float) -> np.ndarray:
    """Return the rotation ``camera_from_icrs`` (the paper's R) of a pointing.

    The camera's z axis is the optical axis, at (``ra_rad``, ``dec_rad``); x runs
    along the image's +X (columns), y along +Y (rows, downwards on the screen).
    ``roll_rad`` is the position angle of celestial north in the image: the angle
    from image "up" (−Y) to north, counter-clockwise as the image is displayed
    (row 0 at the top).  At roll 0 north is up and east is to the left, the sky as
    seen looking out (parity +1).

    Returns
    -------
    numpy.ndarray
        ``(3, 3)`` proper rotation: rows are the camera axes in ICRS, and
        ``f_camera = R @ e_icrs`` (paper 000, formula (16)).

    Examples
    --------
    >>> R = camera_from_pointing(0.0, 0.0, 0.0)
    >>> (R @ [1.0, 0.0, 0.0]).round(12) + 0.0    # the pointing lands on the axis
    array([0., 0., 1.])
    >>> (R @ [0.0, 0.0, 1.0]).round(12) + 0.0    # north is up: -y
    array([ 0., -1.,  0.])
    """
    if not all(np.isfinite(np.asarray(v, dtype=float)).all()
               for v in (ra_rad, dec_rad, roll_rad)):
        raise InputError(f"pointing ({ra_rad!r}, {dec_rad!r}, {roll_rad!r}) rad: the right "
                         "ascension, declination and roll must be finite")
    axis = unit_vectors(ra_rad, dec_rad)
    east = np.array([-np.sin(ra_rad), np.cos(ra_rad), 0.0])
    north = np.cross(axis, east)
    sin_roll, cos_roll = np.sin(roll_rad), np.cos(roll_rad)
    x_axis = -sin_roll * north - cos_roll * east
    y_axis = -cos_roll * north + sin_roll * east
    return np.array([x_axis, y_axis, axis])


def pointing_from_camera(camera_from_icrs) -> tuple[float, float, float]:
    """Return (RA, Dec, roll) in radians of a rotation ``camera_from_icrs``.

    The inverse of :func:`camera_from_pointing`; RA in [0, 2π), roll in [0, 2π).
    At the celestial poles, where north is undefined, RA is taken from the
    rotation itself so that the round trip still holds.

    Examples
    --------
    >>> ra, dec, roll = pointing_from_camera(camera_from_pointing(1.0, -0.5, 2.0))
    >>> round(ra, 12), round(dec, 12), round(roll, 12)
    (1.0, -0.5, 2.0)
    """
    R = np.asarray(camera_from_icrs, dtype=np.float64)
    axis = R[2]
    ra, dec = radec_from_vectors(axis)
    if np.hypot(axis[0], axis[1]) < 1e-12:  # at a pole: use the image x axis for RA
        ra = np.mod(np.arctan2(R[0, 0], -R[0, 1]) if axis[2] > 0 else
                    np.arctan2(-R[0, 0], R[0, 1]), 2 * np.pi)
    east = np.array([-np.sin(ra), np.cos(ra), 0.0])
    north = np.cross(axis, east)
    north_camera = R @ north
    roll = np.mod(np.arctan2(-north_camera[0], -north_camera[1]), 2 * np.pi)
    return float(ra), float(dec), float(roll)
