"""Screening telemetry by characteristic functions: the algorithm of paper 001, Fig. 8.

For each check in turn (the order of the checks file): the characteristic
function y(t) of its argument columns is computed (:mod:`.functions`); the rule
A(y) flags the times where y is not valid (:mod:`.rules`: a tolerance window for
a function with a known constant value, a rejection filter otherwise); and the
arguments at the flagged times are invalidated.  A check reads the values left
by the checks before it, so a later function can use parameters already screened,
as the paper's (4) uses a screened direction-cosine matrix; (4) itself is
screened axis by axis, each axis on what the previous ones left (the paper's
sequential filtering, Fig. 7).

Beyond the paper (:mod:`.restore`): for a direction-cosine matrix and a
quaternion the invariants say which argument is corrupted, so only that one is
invalidated and the others are kept; and with ``restore`` the invalidated
values are restored (cofactor, norm, or interpolation), each one recorded.
The input arrays are never modified; a rejected sample is flagged, never
dropped.
"""

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from boresight.errors import InputError
from boresight.telemetry import functions, rules
from boresight.telemetry.checks import COUNTS, Check, compile_expression
from boresight.telemetry.columns import ColumnStack, RowMasks, ScreenedColumns
from boresight.telemetry.restore import (
    cofactor_attribution,
    component_noise,
    continuity_attribution,
    dcm_attribution,
    dcm_cofactor,
    interpolate_at,
    predict_flagged,
    quaternion_attribution,
    quaternion_component,
    quaternion_sample,
)
from boresight.telemetry.robust import median_and_sigma

DCM_FUNCTIONS = ("dcm_rows", "dcm_columns", "dcm_total", "dcm_cofactor")


@dataclass
class CheckResult:
    """What one check found.

    Attributes
    ----------
    check : Check
    y : numpy.ndarray
        The characteristic function, ``(N,)`` or ``(N, k)``.
    flags : numpy.ndarray
        bool ``(N,)``: the times the rule rejected.
    tolerance : float or list of float or None
        Δ of the window as used (given or estimated), per axis for (4).
    expected : float or None
        The constant of the window (the check's, or the function's own), None for a
        filter.
    invalidated : RowMasks
        Column name → bool ``(N,)``: the samples this check invalidated (a mapping
        that makes each mask when it is read; ``invalidated.rows(name)`` gives the
        row indices).
    attributed : dict
        Column name → how many flagged samples were put on that argument alone.
    before, after : Mapping
        Column name → the argument's values as the check saw them, and as it left
        them (NaN where invalidated, restored values filled; a
        :class:`~boresight.telemetry.columns.ScreenedColumns`, each column made when
        first read).
    culprit : numpy.ndarray or None
        int16 ``(N,)``: the argument each flagged sample was put on alone, −1 for all.
    scales : dict
        The whole-series statistics the rule and the attribution used (Δ, a filter's
        noise floor, the components' scatter): given back to
        :func:`screen_columns` as ``scales``, they screen another piece of the same
        series alike (:mod:`boresight.telemetry.stream`).
    """

    check: Check
    y: np.ndarray
    flags: np.ndarray
    tolerance: float | list | None
    expected: float | None = None
    invalidated: RowMasks = field(default_factory=lambda: RowMasks(0))
    attributed: dict = field(default_factory=dict)
    before: dict = field(default_factory=dict)
    after: Mapping = field(default_factory=dict)
    culprit: np.ndarray | None = None
    scales: dict = field(default_factory=dict)


@dataclass
class ScreenResult:
    """The outcome of :func:`screen_columns`.

    Attributes
    ----------
    results : list of CheckResult
    rejected : numpy.ndarray
        bool ``(N,)``: any check flagged the sample.
    clean : ScreenedColumns
        A dict of every input column: invalidated values NaN, restored values
        filled (a new float64 array, made when the column is first read); a column no
        check changed is a read-only view of the input (copy it before changing it, as
        a :class:`~boresight.telemetry.readers.Table`'s).
    restored : list of tuple
        (row, column, old value, new value, method) for every restored value.
    """

    results: list
    rejected: np.ndarray
    clean: ScreenedColumns
    restored: list

    def summary(self) -> dict:
        """Per check: samples, flagged, the rule (``filter``: "window" for the tolerance
        window), the tolerance used, attributions, invalidations."""
        checks = {}
        for r in self.results:
            tolerance = r.tolerance
            if tolerance is not None:
                tolerance = np.asarray(tolerance, dtype=np.float64).ravel().tolist()
                tolerance = tolerance[0] if len(tolerance) == 1 and not isinstance(
                    r.tolerance, list) else tolerance
            checks[r.check.name] = {
                "function": r.check.function, "arguments": list(r.check.arguments),
                "samples": int(len(r.flags)), "flagged": int(r.flags.sum()),
                "filter": r.check.filter or "window", "tolerance": tolerance,
                "attributed": {k: int(v) for k, v in r.attributed.items() if v},
                "invalidated": {k: r.invalidated.count(k) for k in r.invalidated},
            }
        methods = {}
        for *_, method in self.restored:
            methods[method] = methods.get(method, 0) + 1
        return {"samples": int(len(self.rejected)), "rejected": int(self.rejected.sum()),
                "checks": checks, "restored": methods}


def screen_columns(columns: dict, checks: list[Check], time=None, scales=None) -> ScreenResult:
    """Run ``checks`` in order on named columns.

    Parameters
    ----------
    columns : dict
        Column name → 1-D array, all of one length.  Not modified.
    checks : list of Check
        From :func:`~boresight.telemetry.checks.read_checks` or made directly.
    time : array_like, optional
        Sample times (for interpolation and continuity); the sample index when not
        given or not strictly increasing.
    scales : list of dict, optional
        One per check, the :attr:`CheckResult.scales` of an earlier screening:
        the rules then use those whole-series statistics instead of measuring
        this series' own (a check whose ``tolerance`` is given keeps it).

    Returns
    -------
    ScreenResult
    """
    if not checks:
        raise InputError("no checks given: a checks file needs at least one [[check]]")
    lengths = {len(np.asarray(v)) for v in columns.values()}
    if len(lengths) > 1:
        raise InputError(f"columns have different lengths {sorted(lengths)}")
    n = lengths.pop() if lengths else 0
    # A column a check changes is made anew when it is read; the input is never
    # written to.
    clean = ScreenedColumns(columns)
    time = _time_axis(time, n)
    restored, results = [], []
    rejected = np.zeros(n, dtype=bool)
    if scales is not None and len(scales) != len(checks):
        raise InputError(f"scales has {len(scales)} entries for {len(checks)} checks; give "
                         "the scales of a screening with the same checks")
    for k, check in enumerate(checks):
        result = _run_check(check, clean, time, restored, n,
                            None if scales is None else scales[k])
        rejected |= result.flags
        results.append(result)
    return ScreenResult(results, rejected, clean, restored)


def _run_check(check: Check, clean: ScreenedColumns, time, restored: list, n: int,
               given: dict | None) -> CheckResult:
    scales = {} if given is None else dict(given)
    sources = [_numeric(clean, name, check) for name in check.arguments]
    if (check.function in functions.SQUARE_TOTALS and check.filter in (None, "window")
            and len(sources) == COUNTS.get(check.function, len(sources))
            and all(s.dtype == np.float64 for s in sources)):
        # The sum of the squares of every argument in one pass over the columns; they
        # are never stacked: what follows reads only the flagged rows and their
        # neighbours (a stacked copy cost three times the sum).
        from boresight.telemetry.kernels import square_sum  # numba, when needed

        args = ColumnStack(sources)
        y = square_sum(tuple(np.ascontiguousarray(s) for s in sources))
    else:
        # (N, k) in column order: each column copied whole (a strided fill of a
        # row-major array cost three times as much), and the functions run faster on
        # it too.
        columns = np.empty((len(sources), n))
        for k, values in enumerate(sources):
            columns[k] = values
        args = columns.T
        y = _function_value(check, args)
    expected = check.expected
    if expected is None and check.function != "expression":
        expected = functions.expected_value(check.function)
    local = None
    if check.function == "quaternion_continuity":
        # The residual's scale follows the motion: a window per sample (the median of
        # each component's is the tolerance reported).
        if check.tolerance is not None:
            local = np.full(y.shape, float(check.tolerance))
        else:
            if "sigma_floor" not in scales:  # measured once, kept for the other pieces
                scales.update(rules.whole_series_scales("local_window", y))
            local = rules.local_window(y, check.n_sigma, sigma_floor=scales["sigma_floor"])[1]
    if local is not None and check.filter in (None, "window", "local"):
        with np.errstate(invalid="ignore"):
            flags = ~(np.abs(y) <= local).all(axis=1)
        tolerance = np.median(local, axis=0).tolist() if len(y) else None
    else:
        flags, tolerance = _rule(check, y, expected, scales, time)
    # What cannot be checked is not valid (one fast pass: NaN and ±inf survive a sum).
    # A sum of squares is itself non-finite where an argument is, and a window rejects
    # it: no pass needed.
    if not (check.function in functions.SQUARE_SUMS and expected is not None
            and check.filter in (None, "window") and local is None):
        with np.errstate(invalid="ignore", over="ignore"):
            flags |= ~np.isfinite(args @ np.ones(args.shape[1]))
    matched = None
    if (check.function == "dcm_cofactor" and check.tolerance is None
            and check.filter in (None, "window")):
        matched_flags, matched = _matched_cofactor_flags(args, y, check.n_sigma, scales)
        matched_only = matched_flags & ~flags
        flags |= matched_flags
    blind = functions.blind_records(check.function, args, scales)
    if blind is not None:  # the invariant holds whatever these are worth: all invalid
        flags |= blind
    result = CheckResult(check, y, flags, tolerance, expected, scales=scales,
                         before={name: args[:, k] for k, name in enumerate(check.arguments)})
    culprit = None
    if check.function == "dcm_cofactor":
        culprit = cofactor_attribution(y, flags, float(np.max(tolerance)), args.reshape(n, 3, 3))
        if matched is not None:
            # A fault only the matched test sees is small: its element is trusted only
            # where the largest projection (in its own σ) points at the same one.
            faint = np.flatnonzero(matched_only & (culprit >= 0))
            agree = np.argmax(np.abs(matched[faint]), axis=1) == culprit[faint]
            culprit[faint[~agree]] = -1
    elif check.function in DCM_FUNCTIONS:
        row_tolerance = float(np.max(tolerance)) if tolerance is not None else 1e-6
        culprit = np.full(n, -1, dtype=np.int16)  # judged on the flagged rows alone
        at = np.flatnonzero(flags)
        culprit[at] = dcm_attribution(args[at].reshape(-1, 3, 3), np.ones(len(at), bool),
                                      row_tolerance)
    elif check.function == "quaternion_norm":
        _measure_noise(scales, args, flags)
        culprit, predicted, scatter = quaternion_attribution(  # on the flagged rows
            args, time, flags, check.n_sigma, scales["noise"], covers_non_finite=True)
    elif check.function == "quaternion_continuity":
        flags &= ~_explained_by_a_neighbour(y, flags, local)
        result.flags = flags
        culprit = continuity_attribution(y, flags, local, args)
        if check.restore:
            _, predicted, scatter = predict_flagged(args, time, flags, covers_non_finite=True)
    if culprit is None:
        culprit = np.full(n, -1, dtype=np.int16)
    if blind is not None:
        culprit[blind] = -1
    result.culprit = culprit
    flagged = np.flatnonzero(flags)  # the bookkeeping below on the flagged rows alone
    blamed = culprit[flagged]
    result.invalidated = RowMasks(n)
    for k, name in enumerate(check.arguments):
        result.invalidated.set(name, flagged[(blamed < 0) | (blamed == k)])
        result.attributed[name] = int(np.sum(blamed == k))
    if check.restore:
        _restore(check, args, time, flags, culprit, result, clean, restored, scales,
                 (predicted, scatter) if check.function.startswith("quaternion") else None)
    else:
        for name in check.arguments:
            clean.change(name, result.invalidated.rows(name), np.nan)
    result.after = clean.snapshot(check.arguments)
    return result


def _restore(check, args, time, flags, culprit, result, clean, restored, scales,
             prediction) -> None:
    """Restore the invalidated arguments of the flagged rows: by the function's own
    property (a DCM element's cofactor; a quaternion component from the norm and its
    prediction, a whole quaternion from its prediction), else by interpolation; each
    value recorded.  Work on the flagged rows only, beyond one pass per column."""
    rows = np.flatnonzero(flags)
    blamed = culprit[rows]
    own = np.full((len(rows), args.shape[1]), np.nan)  # the function's own values
    how = np.full(own.shape, "interpolation", dtype=object)
    alone = np.flatnonzero(blamed >= 0)
    if check.function in DCM_FUNCTIONS:
        own[alone, blamed[alone]] = dcm_cofactor(args[rows[alone]].reshape(-1, 3, 3),
                                                 blamed[alone])
        how[alone, blamed[alone]] = "dcm_cofactor"
    elif prediction is not None:
        predicted, scatter = prediction
        _measure_noise(scales, args, flags)
        component = quaternion_component(args[rows], blamed, predicted, scatter,
                                         scales["noise"])
        own[alone, blamed[alone]] = component[alone]
        how[alone, blamed[alone]] = "quaternion_norm"
        whole = blamed < 0  # no single component to blame: the prediction, normalised
        own[whole] = quaternion_sample(predicted[whole])
        how[whole] = "continuity"
    for k, name in enumerate(check.arguments):
        bad = result.invalidated.rows(name)
        if not len(bad):
            continue
        at = np.searchsorted(rows, bad)
        new, method = own[at, k], how[at, k]
        lacking = ~np.isfinite(new)
        method = np.where(lacking, "interpolation", method)
        new[lacking] = interpolate_at(args[:, k], time, bad, bad[lacking])
        old = clean.at(name, bad)
        clean.change(name, bad, np.where(np.isfinite(new), new, np.nan))  # not restored: empty
        for row, was, value, by in zip(bad.tolist(), old.tolist(), new.tolist(),
                                       method.tolist(), strict=True):
            if np.isfinite(value):
                restored.append((row, name, was, value, by))


def _measure_noise(scales: dict, q: np.ndarray, flags: np.ndarray) -> None:
    """Put one quaternion component's noise in ``scales`` unless it is there."""
    if "noise" not in scales:
        scales["noise"] = component_noise(q, flags)


MATCHED_FLOOR = 0.5
"""The matched cofactor test's scale of each element never falls below this share of the
median scale of the nine (an element near 0 in float32 has a far finer resolution, which
its motion away from 0 then exceeds)."""


def _matched_cofactor_flags(m: np.ndarray, residual: np.ndarray, n_sigma: float,
                            scales: dict) -> tuple[np.ndarray, np.ndarray]:
    """The samples where a single-element fault of some element stands out of the
    noise (beyond the paper), and the projections in their σ: the cofactor
    residuals projected on each element's fault pattern
    (:func:`~boresight.telemetry.kernels.cofactor_matched`) beyond ``n_sigma`` of
    that projection's robust σ (measured once, kept in ``scales``).
    The projection holds a fault √2–√3 times above the noise of one residual, and
    each element is judged against its own scale instead of the widest of nine."""
    from boresight.telemetry.kernels import cofactor_matched  # numba, when needed

    z = cofactor_matched(np.asarray(m, dtype=np.float64), np.ascontiguousarray(residual))
    if "matched_sigma" not in scales:
        sigma = np.array([median_and_sigma(z[:, h])[1] for h in range(9)])
        scales["matched_sigma"] = np.maximum(sigma, MATCHED_FLOOR * np.median(sigma)).tolist()
    z /= np.asarray(scales["matched_sigma"])
    with np.errstate(invalid="ignore"):
        return ~(np.abs(z) <= n_sigma).all(axis=1), z


def _explained_by_a_neighbour(y: np.ndarray, flags: np.ndarray, tolerance) -> np.ndarray:
    """Flagged samples of a continuity residual that their flagged, louder neighbours
    explain: a corrupted sample leaves ∓ half its residual in each neighbour's, so a
    valid sample's residual with half of its louder flagged neighbours' added (with
    the sign that fits; both where it sits between two faults) is back within twice
    the window."""
    scale = np.broadcast_to(np.asarray(tolerance, dtype=np.float64), y.shape)
    with np.errstate(invalid="ignore", divide="ignore"):
        units = y / scale
        size = np.where(flags, np.nanmax(np.abs(units), axis=1, initial=0.0), 0.0)
    before, after = np.zeros_like(units), np.zeros_like(units)
    louder_before = np.zeros(len(y), dtype=bool)
    louder_after = np.zeros(len(y), dtype=bool)
    louder_before[1:] = size[:-1] > size[1:]
    louder_after[:-1] = size[1:] > size[:-1]
    before[1:] = np.where(louder_before[1:, None], 0.5 * y[:-1], 0.0)
    after[:-1] = np.where(louder_after[:-1, None], 0.5 * y[1:], 0.0)
    # Either sign: a sample corrupted past a right angle from its neighbours is
    # compared with their other hemisphere (q and −q are one rotation).
    with np.errstate(invalid="ignore", divide="ignore"):
        left = np.min([np.max(np.abs(y + a * before + b * after) / scale, axis=1)
                       for a in (-1.0, 1.0) for b in (-1.0, 1.0)], axis=0)
    return flags & (louder_before | louder_after) & (left <= 2.0)


def _function_value(check: Check, args: np.ndarray) -> np.ndarray:
    n, name = len(args), check.function
    if name == "expression":
        evaluate = compile_expression(check.expression, check.arguments)
        with np.errstate(all="ignore"):
            value = evaluate({a: args[:, k] for k, a in enumerate(check.arguments)})
        return np.broadcast_to(np.asarray(value, dtype=np.float64), (n,)).copy()
    if name in DCM_FUNCTIONS:
        return functions.FUNCTIONS[name](args.reshape(n, 3, 3))
    if name == "unit_vector_sum":
        return functions.unit_vector_sum(args.reshape(n, -1, 3))
    if name == "gravity_meridian":
        return functions.gravity_meridian(args[:, :3], args[:, 3:], transform=check.transform)
    if name == "thrust_axis":
        return functions.thrust_axis(args[:, :3], args[:, 3:])
    return functions.FUNCTIONS[name](args)


def _rule(check: Check, y: np.ndarray, expected, scales: dict, time=None):
    """The rule A(y) about ``expected``: flags and the tolerance used.  The whole-series
    statistics come from ``scales`` when it has them; those measured are put in it."""
    if check.filter == "local":
        return _local_rule(check, y, expected, scales)
    if check.function == "thrust_axis" and check.filter in (None, "window"):
        # (4) axis by axis, each on what is left
        flags = np.zeros(len(y), dtype=bool)
        given = scales.get("tolerance")
        used = []
        for axis in range(y.shape[1]):
            remaining = np.where(flags, np.nan, y[:, axis])
            tolerance = check.tolerance if given is None else given[axis]
            axis_flags, tolerance = rules.tolerance_window(remaining, expected, tolerance,
                                                           check.n_sigma)
            flags |= axis_flags
            used.append(tolerance)
        scales["tolerance"] = used
        return flags, used
    if expected is not None and check.filter in (None, "window"):
        # The nine cofactor residuals' noise differs by element and changes with the
        # attitude: one window, the widest of the nine measured ones, serves them all.
        tolerance = check.tolerance if check.tolerance is not None else scales.get("tolerance")
        flags, used = rules.tolerance_window(y, expected, tolerance, check.n_sigma,
                                             shared=check.function == "dcm_cofactor")
        scales["tolerance"] = used
        return flags, used
    if check.filter in (None, "window"):
        raise InputError(f"check {check.name!r}: {check.function} has no known constant "
                         "value; give expected = <value> for a tolerance window, or a filter "
                         "(hampel, difference, smooth, slow, fast, signal)")
    method, settings = filter_settings(check)
    series = y
    if method == "smooth_filter":
        # Each component against its cubic, on the samples' times when there are any.
        settings["times"] = time
    elif y.ndim > 1:  # the other filters see the magnitude of a multi-component function
        series = np.sqrt(np.sum(y * y, axis=1))
    if not scales:
        scales.update(rules.whole_series_scales(method, series, **settings))
    return rules.RULES[method](series, **settings, **scales), None


def _local_rule(check: Check, y: np.ndarray, expected, scales: dict):
    """The window about ``expected`` whose half-width follows the noise: ``n_sigma``
    local robust σ of y − E (:func:`~boresight.telemetry.rules.local_window`; the
    floor of the scale from the whole series, kept in ``scales`` for the other
    pieces).  (4) is screened axis by axis, each axis on what the previous left, as
    the paper's sequential filtering.  The tolerance reported is the median
    half-width, per component."""
    if expected is None:
        raise InputError(f"check {check.name!r}: filter 'local' is a window about a known "
                         f"constant; {check.function} has none: give expected = <value>")
    if check.tolerance is not None:
        raise InputError(f"check {check.name!r}: filter 'local' measures its window from "
                         "the data; drop tolerance, or drop filter for a fixed window")
    residual = np.asarray(y, dtype=np.float64) - np.asarray(expected, dtype=np.float64)
    window = rules.LOCAL_WINDOW if check.window is None else check.window
    if "sigma_floor" not in scales:  # measured once, kept for the other pieces
        scales.update(rules.whole_series_scales("local_window", residual, window=window))
    floor = np.atleast_1d(np.asarray(scales["sigma_floor"], dtype=np.float64))
    if check.function != "thrust_axis" or residual.ndim == 1:
        flags, local = rules.local_window(residual, check.n_sigma, window,
                                          sigma_floor=scales["sigma_floor"])
        return flags, np.median(local, axis=0).tolist() if len(residual) else None
    flags = np.zeros(len(residual), dtype=bool)
    used = []
    for axis in range(residual.shape[1]):
        remaining = np.where(flags, np.nan, residual[:, axis])
        axis_flags, local = rules.local_window(remaining, check.n_sigma, window,
                                               sigma_floor=floor[axis:axis + 1])
        flags |= axis_flags
        used.append(float(np.median(local)) if len(local) else None)
    return flags, used


def filter_settings(check: Check) -> tuple[str, dict]:
    """The rule (a key of :data:`~boresight.telemetry.rules.RULES`) and its settings that
    screen a check with a filter."""
    name = check.filter
    if name in rules.PRESETS:
        preset = rules.PRESETS[name]
        return preset.method, dict(preset.settings)
    settings = {} if check.window is None else {"window": check.window}
    if name == "hampel":
        return "hampel", {"n_sigma": check.n_sigma, **settings}
    if name == "smooth":
        return "smooth_filter", {"n_sigma": check.n_sigma, **settings}
    return "difference_filter", {"n_sigma": check.n_sigma}


def _numeric(clean: ScreenedColumns, name: str, check: Check) -> np.ndarray:
    if name not in clean:
        raise InputError(f"check {check.name!r}: no column {name!r}; the columns are "
                         f"{sorted(clean)}")
    values = np.asarray(clean[name])
    if values.dtype.kind in "biuf":  # converted as it is copied into the arguments
        return values
    try:
        return np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"check {check.name!r}: column {name!r} is not numeric") from None


def _time_axis(time, n: int) -> np.ndarray | None:
    """The sample times as float64, or None for the sample index (when not given, or
    not strictly increasing and finite): the restoration reads the index itself,
    with no array of N times made."""
    if time is None:
        return None
    time = np.asarray(time, dtype=np.float64)
    if time.shape != (n,):
        raise InputError(f"time has shape {time.shape} for {n} samples; give one time a "
                         "sample (or none: the sample index)")
    from boresight.telemetry.kernels import strictly_increasing  # numba, when needed

    if not strictly_increasing(time):
        return None
    return time
