"""Robust statistics of telemetry series, shared by the rules (:mod:`.rules`) and the
screening: the MAD scale, whole-series medians from an evenly spaced sample, the
rounding floor of a scale, rolling medians, differences, the filling of non-finite
values, and the checks of a series' shape and of a rule's settings.

Every function takes arrays and returns new ones; NaN and ±inf are left out of every
statistic.  The conventions are those of :mod:`boresight.telemetry.rules`.
"""

from collections.abc import Callable

import numpy as np
from scipy.ndimage import median_filter

from boresight.errors import InputError

MAD_TO_SIGMA = 1.482602218505602
"""1 / Φ⁻¹(3/4): the median absolute deviation times this is σ for a Gaussian."""

_FLOOR_ABSOLUTE = 1e-12
_FLOOR_RELATIVE = 1e-9


def robust_sigma(values) -> float:
    """Return 1.4826 × the median absolute deviation of the finite values.

    A standard deviation that up to half of the values being outliers cannot
    move; NaN and ±inf are ignored.

    Parameters
    ----------
    values : array_like
        Any shape; flattened.

    Returns
    -------
    float
        σ in the unit of ``values``; 0.0 if fewer than 2 values are finite.

    Examples
    --------
    >>> robust_sigma([1.0, 2.0, 3.0, 4.0, 100.0, np.nan])
    1.482602218505602
    """
    return median_and_sigma(np.asarray(values, dtype=np.float64).ravel())[1]


SAMPLE = 1 << 16
"""Values a whole-series median is taken from, evenly spaced through longer series: the
MAD of 65,536 values is known to 0.4 % (a 5σ window's edge to 0.02σ); more change
nothing but the time."""


def median_and_sigma(x: np.ndarray) -> tuple[float, float]:
    """Return the median (0.0 if none) and robust σ of the finite values of 1-D x (of
    :data:`SAMPLE` of them, evenly spaced, in a longer series)."""
    if len(x) > SAMPLE:
        x = x[::len(x) // SAMPLE]
    x = x[np.isfinite(x)]
    if x.size == 0:
        return 0.0, 0.0
    with np.errstate(over="ignore", invalid="ignore"):  # ±1e308 values are data too
        median = np.median(x)
        if x.size < 2:
            return float(median), 0.0
        return float(median), float(MAD_TO_SIGMA * np.median(np.abs(x - median)))


def as_series(y, name: str = "y") -> np.ndarray:
    """Return y as a float64 (N, k) array (a view where possible) or raise InputError."""
    try:
        array = np.asarray(y, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be an array of numbers; {exc}") from exc
    if array.ndim == 1:
        return array[:, None]
    if array.ndim == 2:
        return array
    raise InputError(f"{name} must have shape (N,) or (N, k), one sample per row; got shape "
                     f"{array.shape}. Reshape it, e.g. y.reshape(len(y), -1).")


def positive(value, name: str) -> float:
    """``value`` as a finite float > 0, or an InputError naming ``name``."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = float("nan")
    if not (np.isfinite(number) and number > 0):
        raise InputError(f"{name} must be a finite number > 0; got {value!r}.")
    return number


def odd_window(window) -> int:
    """``window`` as an odd int ≥ 3 (a centred window of samples), or an InputError."""
    try:
        ok = not isinstance(window, bool) and int(window) == window and window >= 3
    except (TypeError, ValueError):
        ok = False
    if not ok or int(window) % 2 == 0:
        raise InputError(f"window must be an odd integer ≥ 3 (a centred window of samples); "
                         f"got {window!r}. Use e.g. 7.")
    return int(window)


def rounding_floor(reference: float) -> float:
    """The lowest scale about ``reference``: ``1e-12 + 1e-9·|reference|`` (the rules'
    rounding floor, :mod:`boresight.telemetry.rules`)."""
    return _FLOOR_ABSOLUTE + _FLOOR_RELATIVE * abs(reference)


def median_abs(x: np.ndarray) -> float:
    """The median |x| of the finite values of 1-D x (0.0 if none)."""
    finite = x[np.isfinite(x)]
    with np.errstate(over="ignore"):
        return float(np.median(np.abs(finite))) if finite.size else 0.0


def fill_nearest(x: np.ndarray) -> np.ndarray:
    """Return a copy of (N, k) x with each non-finite value replaced by its nearest finite one.

    Ties go to the earlier sample; a column without finite values becomes 0.
    O(N·k), no Python loop over samples.
    """
    valid = np.isfinite(x)
    if valid.all():
        return x.copy()
    n = len(x)
    index = np.arange(n)[:, None]
    previous = np.maximum.accumulate(np.where(valid, index, -1), axis=0)
    following = np.minimum.accumulate(np.where(valid, index, n)[::-1], axis=0)[::-1]
    use_previous = (previous >= 0) & ((following >= n) | (index - previous <= following - index))
    source = np.where(use_previous, previous, following)
    source = np.clip(source, 0, n - 1)
    filled = np.take_along_axis(x, source, axis=0)
    return np.where(np.isfinite(filled), filled, 0.0)


def per_column(function: Callable[[np.ndarray], float], x: np.ndarray) -> np.ndarray:
    """``function`` of each column of (N, k) x, as a float64 ``(k,)`` array."""
    return np.array([function(x[:, j]) for j in range(x.shape[1])], dtype=np.float64)


def rolling_median(x: np.ndarray, window: int, mode: str = "nearest") -> np.ndarray:
    """Return the centred rolling median of each column of (N, k) x, the ends repeating
    (``mode="mirror"``: mirrored, x[1], x[2], … before x[0], for a scale, so that an
    outlier at an end does not fill half its own window).

    Column by column: scipy's median_filter has a fast path for 1-D input only
    (a (N, 1) array with size (w, 1) is 5–15 times slower).
    """
    out = np.empty_like(x)
    mode = mode if len(x) > 1 else "nearest"
    for j in range(x.shape[1]):
        out[:, j] = median_filter(np.ascontiguousarray(x[:, j]), size=window, mode=mode)
    return out


def second_difference(x: np.ndarray) -> np.ndarray:
    """Return Δ²x centred on each sample of (N, k) x, the ends repeating their neighbours."""
    d2 = np.zeros_like(x)
    if len(x) >= 3:
        d2[1:-1] = x[2:] - 2.0 * x[1:-1] + x[:-2]
        d2[0], d2[-1] = d2[1], d2[-2]
    return d2


def smaller_step(x: np.ndarray) -> np.ndarray:
    """Return min(|x_i − x_{i−1}|, |x_{i+1} − x_i|): the local step one spike cannot fake."""
    step = np.zeros_like(x)
    if len(x) >= 2:
        d = np.abs(np.diff(x, axis=0))
        step[0], step[-1] = d[0], d[-1]
        step[1:-1] = np.minimum(d[1:], d[:-1])
    return step


def per_component(value, raw: np.ndarray, name: str) -> np.ndarray:
    """``value`` (a number, or one per column) broadcast to the k columns of (N, k) ``raw``;
    :class:`InputError` naming ``name`` otherwise."""
    try:
        return np.broadcast_to(np.asarray(value, dtype=np.float64), (raw.shape[1],))
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a number or one per component ({raw.shape[1]}); "
                         f"got {value!r}.") from exc


def lowest_scale(raw: np.ndarray, given) -> np.ndarray:
    """Return the per-column lower bound of a filter's scale: ``given`` or the rounding floor."""
    if given is not None:
        return np.full(raw.shape[1], float(given))
    return per_column(lambda column: rounding_floor(median_abs(column)), raw)
