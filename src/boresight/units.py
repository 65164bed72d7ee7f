"""Angle units.  Inside Boresight every angle is in radians; multiply by these
constants at the boundary, so that code reads ``0.5 * ARCSEC``, never ``2.4e-6``.

>>> round(3600 * ARCSEC / DEG, 12)
1.0
"""

import math

DEG = math.pi / 180.0
"""One degree in radians."""

ARCMIN = DEG / 60.0
"""One arcminute in radians."""

ARCSEC = math.pi / 648000.0
"""One arcsecond in radians."""

MAS = ARCSEC / 1000.0
"""One milliarcsecond in radians."""
