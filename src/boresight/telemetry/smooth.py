"""The smooth filter: each sample against the cubic through its neighbours (paper 001).

A rule A(y) of :mod:`boresight.telemetry.rules` (``filter = "smooth"``), in a module of
its own for its residuals and its rejections of echoes; the compiled loops are in
:mod:`boresight.telemetry.kernels`.  The conventions are those of the rules: y of
shape (N,) or (N, k), a boolean flag per sample, True where it is rejected.
"""

import numpy as np

from boresight.errors import InputError
from boresight.telemetry.robust import (
    MAD_TO_SIGMA,
    as_series,
    fill_nearest,
    lowest_scale,
    median_abs,
    odd_window,
    per_column,
    per_component,
    positive,
    rolling_median,
)

SMOOTH_WINDOW = 501
"""Default residuals of the rolling median that sets :func:`smooth_filter`'s σ."""
SMOOTH_REACH = 8
"""How far (samples) :func:`smooth_filter` looks on either side for its four knots."""
SMOOTH_PASSES = 8
"""Passes of :func:`smooth_filter` that each take the rejected samples out of the knots."""


def smooth_filter(y, n_sigma: float = 5.0, window: int = SMOOTH_WINDOW, *, times=None,
                  floor=None, sigma_floor=None) -> np.ndarray:
    """Flag samples far from the cubic through their neighbours, for smooth functions.

    The finite-difference filter of a higher order (paper 001 refs. [2–8]), for a
    function that is smooth over a few samples but changes by far more than its
    noise from one sample to the next: an orbit's formula (1) at 1 Hz moves about
    190 noise σ a sample, which :func:`~boresight.telemetry.rules.hampel` (whose
    threshold holds one local step) and
    :func:`~boresight.telemetry.rules.difference_filter` (whose σ is that of the
    steps) cannot see under.  Each sample is compared with the cubic through its
    two nearest neighbours on either side, y_i − (−y_{i−2} + 4y_{i−1} + 4y_{i+1} −
    y_{i+2})/6, whose error on a smooth function is of the fourth differences only;
    the residual is divided by √(1 + 34/36) to the noise of one sample
    (:func:`~boresight.telemetry.kernels.smooth_residuals`: other knots where
    samples are missing, a quadratic extrapolated at the ends; with ``times``, the
    Lagrange polynomial on the samples' own times, so that a dropped sample or
    jittered sampling is not taken for a fault).  The threshold is ``n_sigma`` ×
    σ_i, σ_i = 1.4826 × the rolling median of |residual| over ``window`` samples,
    floored at 3/4 of the whole series' (and at ``floor``, default the rounding
    floor ``1e-12 + 1e-9·median|y|``).

    A spike also throws its neighbours' cubics off (by 0.48 of its own residual
    at ±1, 0.12 at ±2), so only the largest residual among the candidates within
    two samples is rejected, and the neighbours are judged again without it
    (:func:`~boresight.telemetry.kernels.isolated_outliers`): a large spike
    costs no valid neighbour, and two faults side by side are both found.  A
    genuine step in y, which no smooth function has, costs the four samples about
    it.  On white noise, with the defaults, spikes of 10 noise σ of y are found
    94 % of the time and of 30 σ 99.7 %; the noise of y must be white (a Gaussian
    sum) for ``n_sigma`` to mean its usual rate.  Non-finite samples are flagged
    and are never knots.

    Parameters
    ----------
    y : array_like, shape (N,) or (N, k)
        The function.
    n_sigma : float
        Threshold in robust σ of the residuals.
    window : int
        Odd number of residuals of the rolling median that sets σ_i, ≥ 3.
    times : array_like, shape (N,), optional
        Strictly increasing sample times; the sample index (uniform sampling) when
        not given.
    floor : float, optional
        Lower bound of σ in the unit of y.
    sigma_floor : array_like, optional
        The whole-series floor of σ, one per component, as :func:`smooth_scales`
        measures it (to screen a series in pieces).

    Returns
    -------
    numpy.ndarray of bool, shape (N,)
        True where the sample is rejected.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> y = np.sin(np.arange(200.0) / 15.0) + rng.normal(0.0, 1e-4, 200)  # steps of 0.07
    >>> y[[50, 51, 120]] += [2e-3, -1.5e-3, 1e-3]
    >>> np.flatnonzero(smooth_filter(y))
    array([ 50,  51, 120])
    """
    from boresight.telemetry import kernels  # numba is imported only when needed

    n_sigma = positive(n_sigma, "n_sigma")
    window = odd_window(window)
    raw = as_series(y)
    if len(raw) == 0:
        return np.zeros(0, dtype=bool)
    times = _checked_times(times, len(raw))
    columns, bad, residual = _residuals(raw, times)
    lowest = (_floor(raw, residual, floor) if sigma_floor is None
              else per_component(sigma_floor, raw, "sigma_floor"))
    local = MAD_TO_SIGMA * rolling_median(fill_nearest(np.abs(residual)), window, mode="mirror")
    threshold = n_sigma * np.maximum(local, lowest)
    flags = bad.copy()
    for j in range(raw.shape[1]):
        flags[:, j] |= kernels.isolated_outliers(
            columns[j], np.ascontiguousarray(bad[:, j]), np.ascontiguousarray(residual[:, j]),
            np.ascontiguousarray(threshold[:, j]), SMOOTH_REACH, SMOOTH_PASSES, times)
    return flags.any(axis=1)


def smooth_scales(y, times=None, floor=None) -> dict:
    """:func:`smooth_filter`'s whole-series statistics: ``sigma_floor``, one per column
    (what :func:`~boresight.telemetry.rules.whole_series_scales` gives for it)."""
    raw = as_series(y)
    if len(raw) == 0:
        return {"sigma_floor": lowest_scale(raw, floor)}
    _, _, residual = _residuals(raw, _checked_times(times, len(raw)))
    return {"sigma_floor": _floor(raw, residual, floor)}


def _residuals(raw: np.ndarray, times: np.ndarray):
    """Each column as contiguous float64 (non-finite samples zeroed), the non-finite
    mask, and the first pass's standardised residuals ``(N, k)``: NaN at the
    non-finite samples, which are flagged anyway and must not enter the scales."""
    from boresight.telemetry import kernels

    bad = ~np.isfinite(raw)
    columns = [np.ascontiguousarray(np.where(bad[:, j], 0.0, raw[:, j]), dtype=np.float64)
               for j in range(raw.shape[1])]
    residual = np.column_stack([kernels.smooth_residuals(c, np.ascontiguousarray(bad[:, j]),
                                                         SMOOTH_REACH, times)
                                for j, c in enumerate(columns)])
    residual[bad] = np.nan
    return columns, bad, residual


def _checked_times(times, n: int) -> np.ndarray:
    """The sample times as float64 for the kernels (empty for the sample index)."""
    from boresight.telemetry import kernels

    if times is None:
        return np.zeros(0)
    times = np.ascontiguousarray(times, dtype=np.float64)
    if times.shape != (n,):
        raise InputError(f"times must have one value per sample ({n}); got shape "
                         f"{times.shape}")
    if not kernels.strictly_increasing(times):
        raise InputError("times must be finite and strictly increasing")
    return times


def _floor(raw: np.ndarray, residual: np.ndarray, floor) -> np.ndarray:
    """3/4 of the whole series' robust σ of the residuals, at least ``floor`` (or the
    rounding floor): the lower bound of σ, per column."""
    overall = MAD_TO_SIGMA * per_column(median_abs, residual)
    return np.maximum(0.75 * overall, lowest_scale(raw, floor))
