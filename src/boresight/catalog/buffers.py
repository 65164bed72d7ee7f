"""Output buffers of compiled loops that do not know their length in advance (numba)."""

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def grown(array, count, size):
    """A new array of ``size`` rows (of ``array``'s dtype and row shape) holding the
    first ``count`` rows of ``array``: how a loop's output grows when it is full."""
    out = np.empty((size,) + array.shape[1:], dtype=array.dtype)
    out[:count] = array[:count]
    return out
