"""The rule A(y): which samples of a characteristic function to reject (paper 001).

Paper 001 asks for a rule A(y(t)) that decides whether the arguments of the
characteristic function y are valid at time t.  For a function equal to a
known constant it is a window, (E − Δ) < y < (E + Δ) (the paper's rule after
formula (2)); for one that is only smooth, one of the classical rejection
filters its references [2–8] describe (differences, robust statistics).  The
paper also requires the filter to be tunable for slowly varying, fast and
signal parameters, which :data:`PRESETS` and :func:`apply_preset` do.

Every rule returns a boolean array of flags, one per sample, True where the
sample is *rejected*; then every argument of the function at that time is
invalid.  Conventions shared by all rules:

- ``y`` has shape ``(N,)`` or ``(N, k)`` (k components per sample, e.g.
  :func:`~boresight.telemetry.functions.dcm_rows`); a sample is flagged when any
  of its components is;
- a NaN or infinite y is flagged and is left out of every statistic;
- inputs are never modified; memory is a few arrays of N, there is no Python
  loop over samples (only over the k components, for the robust statistics);
- a whole-series median or MAD of more than 65,536 values is taken from 65,536 of
  them, evenly spaced (known to 0.4 %: a 5σ window's edge moves by 0.02σ);
- a *rounding floor* keeps a noiseless series from flagging its last-bit jitter
  when more than half of its values are identical and the MAD is exactly 0:
  no scale falls below ``1e-12 + 1e-9·|reference|`` (the expected value, or the
  median |y| for the filters).  1e-9 relative is millions of float64 ulps yet a
  hundred times below a float32 ulp, so it never hides a measured spread.
  The 1e-12 absolute part suits dimensionless functions; for one in physical
  units near 0 (:func:`~boresight.telemetry.functions.gravity_meridian` in
  m²/s²) pass ``floor=`` (``min_sigma=`` for :func:`hampel`) or screen the
  normalised function.
"""

from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import NamedTuple

import numpy as np

from boresight.errors import InputError
from boresight.telemetry.robust import (
    MAD_TO_SIGMA,
    SAMPLE,
    as_series,
    fill_nearest,
    lowest_scale,
    median_and_sigma,
    odd_window,
    per_column,
    per_component,
    positive,
    robust_sigma,
    rolling_median,
    rounding_floor,
    second_difference,
    smaller_step,
)
from boresight.telemetry.smooth import smooth_filter, smooth_scales

__all__ = [
    "MAD_TO_SIGMA",
    "PRESETS",
    "RULES",
    "Preset",
    "apply_preset",
    "difference_filter",
    "hampel",
    "local_window",
    "robust_sigma",
    "smooth_filter",
    "tolerance_window",
    "whole_series_scales",
]

# Δ² of white noise of σ has σ·√6; 1.4826 × its median |Δ²| / √6 is σ.
_D2_TO_SIGMA = MAD_TO_SIGMA / np.sqrt(6.0)


HAMPEL_WINDOW = 7
"""Default samples of :func:`hampel`'s rolling median."""
DIFFERENCE_WINDOW = 101
"""Default differences of the rolling median that sets :func:`difference_filter`'s σ."""
LOCAL_WINDOW = 31
"""Default samples of the rolling median that sets :func:`local_window`'s scale."""

def tolerance_window(y, expected, tolerance=None, n_sigma: float = 5.0, floor=None,
                     shared: bool = False):
    """Flag the samples outside the window (E − Δ) < y < (E + Δ) about a known constant E.

    Paper 001, the rule after formula (2): the values are valid when
    (3 − Δ) < y < (3 + Δ), Δ "chosen by an expert according to the accuracy of
    the transmitted values".  The window is open, as printed: |y − E| ≥ Δ is
    rejected.  With ``tolerance=None`` Δ is measured from the data, per
    component::

        Δ = n_sigma · robust_sigma(y − E) + |median(y − E)|

    The second term widens the window by a measured bias (a quantised or
    float32-normalised quaternion whose norm sits a few ulps off 1), so a bias
    cannot reject valid samples; for an unbiased series it is ~0.  Δ never
    falls below ``floor`` (default ``1e-12 + 1e-9·|E|``, the module's rounding
    floor).

    Parameters
    ----------
    y : array_like, shape (N,) or (N, k)
        The characteristic function, e.g. ``dcm_total(m)`` or ``thrust_axis(a, m1)``.
    expected : float or array_like broadcastable to y
        E, e.g. :func:`~boresight.telemetry.functions.expected_value` of the function.
    tolerance : float or array_like of shape (k,), optional
        Δ (an expert's choice, in the unit of y), per component if an array.
        Used as given, without the floor.
    n_sigma : float
        Width of the measured window in robust σ when ``tolerance`` is None.
        5 keeps a Gaussian noise's false rejections near 6e-7 per component.
    floor : float, optional
        Lower bound of the measured Δ, in the unit of y.
    shared : bool
        With a measured Δ, one window for every component: the widest of the
        per-component ones (for components whose noise differs by component and
        changes with time, such as the nine cofactor residuals of a DCM).

    Returns
    -------
    flags : numpy.ndarray of bool, shape (N,)
        True where the sample is rejected (any component out, or non-finite).
    tolerance_used : float or numpy.ndarray of shape (k,)
        Δ, a float for 1-D ``y``, one per component for 2-D ``y``.

    Raises
    ------
    InputError
        For a wrong shape, ``expected=None`` (the function is not constant), a
        negative tolerance or a non-positive ``n_sigma``.

    Examples
    --------
    >>> flags, delta = tolerance_window([3.0, 3.05, 3.2, np.nan], 3.0, tolerance=0.1)
    >>> flags
    array([False, False,  True,  True])
    """
    if expected is None:
        raise InputError("expected is None: the function has no constant value; screen it "
                         "with hampel() or difference_filter() instead.")
    x = as_series(y)
    reference = _expected_like(expected, x, np.ndim(y))
    # One component about one constant, as a norm check has: the window in one compiled
    # pass, the statistics on their sample alone; no residual array.
    single = x.shape[1] == 1 and reference.size == 1 and len(x) > SAMPLE
    constant = float(reference.ravel()[0]) if single else None
    residual = None
    if not single:
        with np.errstate(invalid="ignore", over="ignore"):
            residual = x - reference
    if tolerance is None:
        n_sigma = positive(n_sigma, "n_sigma")
        if single:
            with np.errstate(invalid="ignore", over="ignore"):
                sample = x[::len(x) // SAMPLE, 0] - constant
            centre_and_spread = [median_and_sigma(sample)]
        else:
            centre_and_spread = [median_and_sigma(residual[:, j]) for j in range(x.shape[1])]
        bias, spread = np.abs(np.array(centre_and_spread).reshape(-1, 2)).T
        if floor is None:
            finite = reference[np.isfinite(reference)]
            floor = rounding_floor(float(np.abs(finite).max(initial=0.0)))
        delta = np.maximum(n_sigma * spread + bias, float(floor))
        if shared:
            delta = np.full_like(delta, delta.max())
    else:
        try:
            delta = np.broadcast_to(np.asarray(tolerance, dtype=np.float64), (x.shape[1],))
        except (TypeError, ValueError) as exc:
            raise InputError(f"tolerance must be a number or one per component ({x.shape[1]}); "
                             f"got {tolerance!r}.") from exc
        if not np.all(delta >= 0):
            raise InputError(f"tolerance must be ≥ 0 (scalar or one per component); got "
                             f"{tolerance!r}.")
    if single:
        from boresight.telemetry.kernels import outside_window  # numba, when needed

        flags = outside_window(x[:, 0], constant, float(delta[0]))
    else:
        flags = _outside(residual, delta)
    used = float(delta[0]) if np.ndim(y) == 1 else delta.copy()
    return flags, used


def _outside(residual: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """Whether each sample of (N, k) ``residual`` leaves ±``delta`` (NaN does)."""
    with np.errstate(invalid="ignore"):
        if residual.shape[1] == 1:  # one component: no (N, 1) temporaries, no reduction
            distance = np.abs(residual[:, 0], out=residual[:, 0])
            flags = ~(distance < delta[0])
        else:
            flags = ~(np.abs(residual) < delta).all(axis=1)
    return flags


def _expected_like(expected, x: np.ndarray, y_ndim: int) -> np.ndarray:
    """Return E as an array that broadcasts to (N, k) x without growing it, or raise."""
    try:
        e = np.asarray(expected, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"expected must be a number or an array of numbers; {exc}") from exc
    if y_ndim == 1 and e.ndim == 1 and len(e) == len(x):
        e = e[:, None]  # one value per sample of a 1-D y
    try:
        fits = e.ndim <= 2 and np.broadcast_shapes(e.shape, x.shape) == x.shape
    except ValueError:
        fits = False
    if not fits:
        shape = x.shape[:y_ndim]
        raise InputError(f"expected must broadcast to y's shape {shape} (a scalar, one value "
                         f"per component or per sample); got shape {np.shape(expected)}.")
    return e


def hampel(y, window: int = HAMPEL_WINDOW, n_sigma: float = 3.0, min_sigma=None, *,
           sigma_floor=None) -> np.ndarray:
    """Flag outliers from a rolling median (a Hampel identifier) for smooth functions.

    A sample is rejected when it is farther from the median of the ``window``
    samples centred on it than n_sigma local noise σ plus one local sample step::

        |y_i − med_i| > n_sigma · σ_i + s_i

    - med is ``scipy.ndimage.median_filter(size=window, mode="nearest")``;
    - σ_i is the white-noise level, 1.4826/√6 × the rolling median of |Δ²y| over
      max(8·window + 1, 31) samples (second differences remove a smooth
      trend; a spike spoils only three of them), floored at 3/4 of the same
      estimate over the whole series (a median of a few tens of correlated
      |Δ²| is sometimes half the truth) and at ``min_sigma`` (default: the
      rounding floor ``1e-12 + 1e-9·median|y|``);
    - s_i is the rolling median over ``window`` of min(|Δy| left, |Δy| right).

    Why not the textbook scale (the rolling median of |y − med|)?  On a ramp
    steeper than the noise, a window's median is its centre sample, so that
    scale reads 0 away from spikes and one sample step next to them: one
    outlier in a window shifts its neighbours' medians by exactly one step,
    which either rejects the neighbours or, with the step in the scale, raises
    the spike's own threshold to n_sigma × 1.48 steps (recall 94–97 % on a sine
    with 6σ steps, against 99.9 % with s_i added instead).

    Bursts of up to (window − 1)/2 consecutive bad samples are found; a spike
    smaller than the local step (a fast parameter) is invisible to a median, use
    :func:`difference_filter`.  Keep the window short compared with the time
    the signal takes to curve by σ (the median of a curved stretch is biased).
    Non-finite samples are flagged and replaced by their nearest finite
    neighbour before filtering, so they do not enter the medians as values.

    Parameters
    ----------
    y : array_like, shape (N,) or (N, k)
        The characteristic function (any unit), uniformly sampled.
    window : int
        Odd number of samples of the rolling median, ≥ 3.
    n_sigma : float
        Threshold in local noise σ.
    min_sigma : float, optional
        Lower bound of σ in the unit of y (one per component not supported).
    sigma_floor : array_like, optional
        The whole-series floor of σ, one per component, as
        :func:`whole_series_scales` measures it; given, the series' own is not
        measured (to screen a series in pieces with one scale, :mod:`.stream`).

    Returns
    -------
    numpy.ndarray of bool, shape (N,)
        True where the sample is rejected.

    Examples
    --------
    >>> y = np.sin(np.arange(40) / 6.0)
    >>> y[[10, 25]] += [0.5, -0.3]
    >>> np.flatnonzero(hampel(y, window=5, n_sigma=5.0))
    array([10, 25])
    """
    window = odd_window(window)
    n_sigma = positive(n_sigma, "n_sigma")
    raw = as_series(y)
    if len(raw) == 0:
        return np.zeros(0, dtype=bool)
    x = fill_nearest(raw)
    with np.errstate(invalid="ignore", over="ignore"):
        median = rolling_median(x, window)
        deviation = np.abs(x - median)
        d2 = np.abs(second_difference(x))
        local_sigma = rolling_median(d2, _noise_window(window)) * _D2_TO_SIGMA
        if sigma_floor is None:
            sigma_floor = _hampel_floor(raw, d2, min_sigma)
        sigma = np.maximum(local_sigma, per_component(sigma_floor, raw, "sigma_floor"))
        step = rolling_median(smaller_step(x), window)
        flags = deviation > n_sigma * sigma + step
    return (flags | ~np.isfinite(raw)).any(axis=1)


def _noise_window(window: int) -> int:
    """Samples of the rolling median of |Δ²y| that sets a Hampel filter's noise."""
    return max(8 * window + 1, 31)


def _hampel_floor(raw: np.ndarray, d2: np.ndarray, min_sigma) -> np.ndarray:
    """3/4 of the whole series' white-noise σ, at least ``min_sigma`` (or the rounding
    floor): :func:`hampel`'s lower bound of σ, per column."""
    with np.errstate(invalid="ignore", over="ignore"):
        global_sigma = np.median(d2, axis=0) * _D2_TO_SIGMA
    return np.maximum(0.75 * global_sigma, lowest_scale(raw, min_sigma))


def difference_filter(y, n_sigma: float = 5.0, floor=None, window: int = DIFFERENCE_WINDOW,
                      *, trend=None,
                      threshold=None) -> np.ndarray:
    """Flag single-sample spikes: a jump out and a jump back, both outliers, opposite signs.

    The difference algorithm for fast parameters (paper 001 refs. [2–8]).  With
    the first differences d_i = y_{i+1} − y_i taken about their median,
    u_i = d_i − median(d) (so that a steady trend is not a jump), and the
    threshold T_i = n_sigma · σ_i, sample i is rejected when |u_{i−1}| > T,
    |u_i| > T and u_{i−1}·u_i < 0: the spike must jump out and back by more
    than n_sigma typical differences, which for a fast parameter include its
    own sample-to-sample change.  A genuine step (one large difference) is
    kept.  σ_i is the local size of the differences, 1.4826 × the rolling median
    of |u| over ``window`` of them, floored at 3/4 of the whole series' robust
    σ of d: a fast parameter's differences swell and shrink (a rocket's
    accelerometer in its vibration bursts), and a single σ for the whole flight
    rejected 0.39 % of the real Hedy IMU's clean samples, the local one none.
    A spike raises the median of its window by two differences of ``window``; 101
    differences (1 s at 100 Hz) follow a burst and know σ_i to about 12 %, so that
    spikes of 8 σ of the differences are still found 97 % of the time (31: 89 %).
    (A rolling median of the differences themselves would follow a varying
    slope, but on a smooth stretch it equals the centre difference, leaving exact
    zeros; it is only the trend's scale that is taken locally.)

    At the two ends only one difference exists, and a large one rejects the end
    sample: a spike and a step cannot be told apart there.  Series shorter than
    3 samples flag only non-finite values.  T never falls below ``floor``
    (default: the rounding floor ``1e-12 + 1e-9·median|y|``).  Two adjacent bad
    samples are not a spike by this test; use :func:`hampel` for bursts.
    Non-finite samples are flagged and replaced by their nearest finite
    neighbour before differencing.

    Parameters
    ----------
    y : array_like, shape (N,) or (N, k)
        The function or parameter, uniformly sampled.
    n_sigma : float
        Threshold in robust σ of the first differences.
    floor : float, optional
        Lower bound of T in the unit of y.
    window : int
        Odd number of differences of the rolling median that sets σ_i, ≥ 3.
    trend, threshold : array_like, optional
        The whole series' median(d) and the lowest T (n_sigma × 3/4 of its robust
        σ of d, at least ``floor``), one per component, as
        :func:`whole_series_scales` measures them; given, the series' own are not
        measured (to screen a series in pieces with one scale, :mod:`.stream`).

    Returns
    -------
    numpy.ndarray of bool, shape (N,)
        True where the sample is rejected.

    Examples
    --------
    >>> y = np.array([0.0, 1.0, 2.1, 9.0, 3.9, 5.0, 6.1, 7.0, 20.0, 21.0, 22.1, 23.0])
    >>> np.flatnonzero(difference_filter(y))      # 9.0 is a spike, 7 → 20 a step
    array([3])
    """
    n_sigma = positive(n_sigma, "n_sigma")
    window = odd_window(window)
    raw = as_series(y)
    bad = ~np.isfinite(raw)
    if len(raw) < 3:
        return bad.any(axis=1)
    x = fill_nearest(raw)
    with np.errstate(invalid="ignore", over="ignore"):
        d = np.diff(x, axis=0)
        if trend is None or threshold is None:
            measured = _difference_scales(raw, d, n_sigma, floor)
            trend = measured["trend"] if trend is None else trend
            threshold = measured["threshold"] if threshold is None else threshold
        u = d - per_component(trend, raw, "trend")
        local = n_sigma * MAD_TO_SIGMA * rolling_median(np.abs(u), window, mode="mirror")
        big = np.abs(u) > np.maximum(local, per_component(threshold, raw, "threshold"))
        flags = np.zeros_like(bad)
        flags[1:-1] = big[:-1] & big[1:] & (u[:-1] * u[1:] < 0)
    flags[0], flags[-1] = big[0], big[-1]
    return (flags | bad).any(axis=1)


def _difference_scales(raw: np.ndarray, d: np.ndarray, n_sigma: float, floor) -> dict:
    """:func:`difference_filter`'s trend (median difference) and lowest threshold T (3/4
    of the whole series' n_sigma robust σ of the differences), per column."""
    with np.errstate(invalid="ignore", over="ignore"):
        trend = np.median(d, axis=0) if len(d) else np.zeros(raw.shape[1])
        threshold = np.maximum(0.75 * n_sigma * per_column(robust_sigma, d),
                               lowest_scale(raw, floor))
    return {"trend": trend, "threshold": threshold}


def local_window(y, n_sigma: float = 5.0, window: int = LOCAL_WINDOW, *, sigma_floor=None):
    """Flag the samples of a zero-mean residual beyond n_sigma of its local scale.

    For functions equal to 0 whose noise changes with time, such as a prediction
    residual that grows in fast manoeuvres: the scale at each sample is 1.4826 ×
    the rolling median of |y| over ``window`` samples (per column), floored at 3/4
    of the same over the whole series, and a sample is flagged where any column
    leaves ±n_sigma of it, or is not finite.  A median over 31 samples is raised by
    faults only where they fill half of it.  (Estimating it again without the
    flagged samples was tried: on the real PX4 attitude it lowered the scale in
    every manoeuvre and flagged 0.7 % of the clean samples instead of 0.26 %.)

    Parameters
    ----------
    y : array_like, shape (N,) or (N, k)
    n_sigma : float
        The window's half-width in local σ.
    window : int
        Odd number of samples of the rolling median, ≥ 3.
    sigma_floor : array_like, optional
        The whole-series floor of the scale, one per column, as
        :func:`whole_series_scales` measures it (to screen a series in pieces).

    Returns
    -------
    flags : numpy.ndarray of bool, shape (N,)
    tolerance : numpy.ndarray, shape (N, k)
        The half-width used at each sample.

    Examples
    --------
    >>> y = 1e-3 * np.sin(np.arange(60.0)) * (1.0 + np.arange(60.0) / 6.0)  # 10× louder
    >>> y[[10, 45]] += [0.05, 0.2]
    >>> np.flatnonzero(local_window(y)[0])
    array([10, 45])
    """
    window = odd_window(window)
    n_sigma = positive(n_sigma, "n_sigma")
    raw = as_series(y)
    if len(raw) == 0:
        return np.zeros(0, dtype=bool), np.zeros(raw.shape)
    size = np.abs(fill_nearest(raw))
    local = rolling_median(size, window) * MAD_TO_SIGMA
    if sigma_floor is None:
        sigma_floor = _local_floor(raw, size)
    tolerance = n_sigma * np.maximum(local, per_component(sigma_floor, raw, "sigma_floor"))
    with np.errstate(invalid="ignore"):
        flags = (np.abs(raw) > tolerance) | ~np.isfinite(raw)
    return flags.any(axis=1), tolerance


def _local_floor(raw: np.ndarray, size: np.ndarray) -> np.ndarray:
    """3/4 of the whole series' scale, at least the rounding floor: :func:`local_window`'s
    lower bound of the scale, per column."""
    overall = np.median(size, axis=0) * MAD_TO_SIGMA
    return np.maximum(0.75 * overall, lowest_scale(raw, None))


def whole_series_scales(method: str, y, **settings) -> dict:
    """The statistics of the whole series that rule ``method`` measures, as keywords.

    Every rule sets its scale from the whole of y (a median, a MAD) and then looks
    at each sample alone or in a short window.  ``RULES[method](y2, **settings,
    **whole_series_scales(method, y1, **settings))`` screens y2 with the scale of
    y1: how a series too long for memory is screened in pieces with one scale
    (:mod:`boresight.telemetry.stream`), and how two series are screened alike.

    Parameters
    ----------
    method : str
        A key of :data:`RULES`.
    y : array_like, shape (N,) or (N, k)
    **settings
        The rule's own settings (``n_sigma``, ``window``, ``floor``, …).

    Returns
    -------
    dict
        ``tolerance`` for :func:`tolerance_window` (needs ``expected``);
        ``sigma_floor`` for :func:`hampel`, :func:`local_window` and
        :func:`smooth_filter`; ``trend`` and
        ``threshold`` for :func:`difference_filter`.

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> first, second = rng.normal(0, 1, 1000), rng.normal(0, 1, 1000)
    >>> scales = whole_series_scales("difference_filter", first)
    >>> sorted(scales)
    ['threshold', 'trend']
    >>> bool(difference_filter(second, **scales).sum() <= 2)
    True
    """
    raw = as_series(y)
    if method == "tolerance_window":
        keep = {k: v for k, v in settings.items()
                if k in ("expected", "n_sigma", "floor", "shared")}
        _, used = tolerance_window(raw if np.ndim(y) != 1 else raw[:, 0], **keep)
        return {"tolerance": used}
    if method not in RULES:
        raise InputError(f"method {method!r} is not a rule; use one of {', '.join(RULES)}.")
    x = fill_nearest(raw)
    with np.errstate(invalid="ignore", over="ignore"):
        if method == "hampel":
            return {"sigma_floor": _hampel_floor(raw, np.abs(second_difference(x)),
                                                 settings.get("min_sigma"))}
        if method == "difference_filter":
            n_sigma = positive(settings.get("n_sigma", 5.0), "n_sigma")
            return _difference_scales(raw, np.diff(x, axis=0), n_sigma, settings.get("floor"))
        if method == "smooth_filter":
            return smooth_scales(raw, settings.get("times"), settings.get("floor"))
        return {"sigma_floor": _local_floor(raw, np.abs(x))}


RULES: dict[str, Callable[..., object]] = {
    "tolerance_window": tolerance_window,
    "hampel": hampel,
    "difference_filter": difference_filter,
    "local_window": local_window,
    "smooth_filter": smooth_filter,
}
"""The rules by name, as :attr:`Preset.method` names them."""


class Preset(NamedTuple):
    """A rule and its settings: ``RULES[p.method](y, **p.settings)``."""

    method: str
    settings: Mapping[str, float]


PRESETS: dict[str, Preset] = {
    # Slowly varying parameters (temperatures, pressures, a norm or an invariant that
    # drifts): the signal barely changes across the window, so a median is a good local
    # level; 11 samples ride out bursts of up to 5 bad samples, and 5 σ keeps the false
    # rejections of Gaussian noise well under 0.1 %.
    "slow": Preset("hampel", MappingProxyType({"window": 11, "n_sigma": 5.0})),
    # Fast parameters (angular rates, vibration, accelerations in flight): the signal
    # changes by more than the noise from one sample to the next, which hides small spikes
    # from any median; a spike must jump out and back by 5 typical differences.
    "fast": Preset("difference_filter", MappingProxyType({"n_sigma": 5.0})),
    # Signal (discrete, two-state or few-level) parameters: flat between transitions, so
    # the noise σ is ~0 and any excursion that does not last 3 samples is rejected; a
    # genuine level change is followed by the median and kept.
    "signal": Preset("hampel", MappingProxyType({"window": 5, "n_sigma": 5.0})),
}
"""Filter settings for the kinds of parameter the paper names: slow, fast, signal.
(A function equal to a constant takes :func:`tolerance_window` instead.)"""


def apply_preset(name: str, y) -> np.ndarray:
    """Flag the samples of y with the filter of the named preset.

    Parameters
    ----------
    name : str
        A key of :data:`PRESETS`: "slow", "fast" or "signal".
    y : array_like, shape (N,) or (N, k)
        The function or parameter, uniformly sampled.

    Returns
    -------
    numpy.ndarray of bool, shape (N,)
        True where the sample is rejected.

    Raises
    ------
    InputError
        If ``name`` is not a preset.

    Examples
    --------
    >>> relay = np.repeat([0.0, 27.0, 0.0], 20)
    >>> relay[30] = 0.0                            # a dropout in the "on" state
    >>> np.flatnonzero(apply_preset("signal", relay))
    array([30])
    """
    try:
        preset = PRESETS[name]
    except (KeyError, TypeError):
        raise InputError(f"name {name!r} is not a preset; use one of "
                         f"{', '.join(PRESETS)}.") from None
    return RULES[preset.method](y, **preset.settings)
