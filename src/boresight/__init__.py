"""Boresight: star-field calibration of spacecraft optoelectronic instruments and
telemetry screening by characteristic functions.

The public names live in :mod:`boresight.api`; ``boresight`` itself holds only
the version.
"""

__version__ = "0.1.0"
