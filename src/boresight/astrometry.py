"""Star positions carried from one epoch to another by their space motion.

A star moves on a straight line in space at constant velocity.  Its direction
at time ``t`` after the catalogue epoch is proportional to

    u(t) = u0 (1 + μ_r t) + t (μ_α* p + μ_δ q)

where ``u0`` is the catalogue direction, ``p`` and ``q`` the unit vectors
towards increasing RA and Dec, ``μ_α* = μ_α cos δ`` and ``μ_δ`` the proper
motions, and ``μ_r = v_r ϖ / A`` the "radial proper motion" (``v_r`` radial
velocity, ``ϖ`` parallax, ``A`` = 1 au/yr in km/s).  With no radial velocity the
parallax cancels and this is exact.  It is the model of ERFA's ``starpm`` less
the light-time correction, which changes a position by about v/c of its motion
(sub-milliarcsecond for any star in our catalogue over a century);
``tests/test_astrometry.py`` compares it with ERFA ``pmsafe``.
"""

import numpy as np

from boresight.geometry import radec_from_vectors, unit_vectors
from boresight.units import MAS

AU_PER_YEAR_KM_S = 4.740470463533348
"""One astronomical unit per Julian year, in km/s."""


def propagate_to_epoch(ra_rad, dec_rad, pm_ra_cosdec_mas_per_yr, pm_dec_mas_per_yr,
                       interval_yr, parallax_mas=0.0, radial_km_s=0.0):
    """Return (RA, Dec) in radians ``interval_yr`` Julian years after the catalogue epoch.

    Parameters
    ----------
    ra_rad, dec_rad : array_like
        Catalogue position, radians.
    pm_ra_cosdec_mas_per_yr, pm_dec_mas_per_yr : array_like
        Proper motion ``μ_α* = μ_α cos δ`` and ``μ_δ``, mas per Julian year.
    interval_yr : array_like
        Target epoch minus catalogue epoch, Julian years (negative goes back).
    parallax_mas, radial_km_s : array_like, optional
        Needed only for the perspective acceleration of fast nearby stars.

    Examples
    --------
    Barnard's star from Hipparcos 2 (J1991.25) to Gaia DR3 (J2016.0):

    >>> ra, dec = propagate_to_epoch(4.7028598776, 0.0814769927,
    ...                              -798.58, 10328.12, 24.75, 548.31, -110.11)
    >>> round(float(np.degrees(ra)), 6), round(float(np.degrees(dec)), 6)
    (269.448505, 4.739402)
    """
    ra = np.asarray(ra_rad, dtype=np.float64)
    dec = np.asarray(dec_rad, dtype=np.float64)
    t = np.asarray(interval_yr, dtype=np.float64)
    east = np.stack([-np.sin(ra), np.cos(ra), np.zeros_like(ra)], axis=-1)
    north = np.stack([-np.sin(dec) * np.cos(ra), -np.sin(dec) * np.sin(ra), np.cos(dec)],
                     axis=-1)
    mu_east = np.asarray(pm_ra_cosdec_mas_per_yr, dtype=np.float64) * MAS
    mu_north = np.asarray(pm_dec_mas_per_yr, dtype=np.float64) * MAS
    mu_radial = (np.asarray(radial_km_s, dtype=np.float64) / AU_PER_YEAR_KM_S
                 * np.asarray(parallax_mas, dtype=np.float64) * MAS)
    direction = (unit_vectors(ra, dec) * (1.0 + mu_radial * t)[..., None]
                 + (t * mu_east)[..., None] * east + (t * mu_north)[..., None] * north)
    return radec_from_vectors(direction)
