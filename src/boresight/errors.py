"""Every exception and warning that Boresight raises.

Bad input raises a subclass of :class:`ValueError` whose message names the
argument, the value and the fix.  Expected outcomes (no star match, a rejected
telemetry sample) are data, never exceptions.
"""


class BoresightError(Exception):
    """Base class of every error raised by Boresight."""


class InputError(BoresightError, ValueError):
    """A value given by the user (an argument, a file) cannot be used."""


class CatalogError(BoresightError, ValueError):
    """The star catalog or its on-disk cache cannot be read or built."""


class BoresightWarning(UserWarning):
    """Base class of the warnings Boresight issues: it works, but look."""
