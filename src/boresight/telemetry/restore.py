"""Which argument is corrupted, and its value restored, from the invariants themselves.

Beyond paper 001, which invalidates every argument of a flagged characteristic
function: where invariants overlap they point at the corrupted argument, so the
others are kept, and the properties that make the function constant give the
lost value back.

- A direction-cosine matrix has six unit rows and columns: one corrupted element
  m_ij spoils row i and column j only, so the flagged row and column meet at it.
  Its value comes back as its cofactor (a proper rotation is its own cofactor
  matrix, so m_ij = (−1)^(i+j)·det(minor_ij), which does not use m_ij).
- A unit quaternion has one norm, which says only *that* a sample is corrupt;
  continuity says *which* component: the one alone far from what its neighbours in
  time predict.  It comes back from the norm, with the sign of that prediction,
  and the two values are weighted by how well each is known; a sample no single
  component explains comes back whole from the prediction, normalised.
- Anything else is interpolated linearly in time between the nearest valid samples.

Every function here takes arrays and returns new ones; nothing is modified.  Sample
times may be None: the sample index is then the time.  The
quaternion functions also take a :class:`~boresight.telemetry.columns.ColumnStack`
(a screening's argument columns, not stacked) and read only the rows they need.
"""

import numpy as np
from scipy.special import chdtri, ndtr

from boresight.telemetry.columns import ColumnStack, rows_of


def dcm_attribution(m: np.ndarray, flagged: np.ndarray, tolerance: float) -> np.ndarray:
    """The single corrupted element of each flagged DCM sample, or −1.

    Parameters
    ----------
    m : numpy.ndarray
        ``(N, 3, 3)`` matrices.
    flagged : numpy.ndarray
        bool ``(N,)``, the samples a check rejected.
    tolerance : float
        How far a row's or a column's sum of squares may be from 1 and still count
        as valid.

    Returns
    -------
    numpy.ndarray
        int ``(N,)``: 3·i + j of the element that alone explains the sample (exactly
        one row and one column off, meeting at it), −1 where the sample is not
        flagged or no single element explains it.
    """
    culprit = np.full(len(m), -1, dtype=np.int16)
    index = np.flatnonzero(flagged)  # only the flagged samples are looked at
    m = np.asarray(m)[index]
    with np.errstate(invalid="ignore"):
        square = m * m
        rows = np.abs(np.sum(square, axis=2) - 1.0) > tolerance
        columns = np.abs(np.sum(square, axis=1) - 1.0) > tolerance
    single = (rows.sum(axis=1) == 1) & (columns.sum(axis=1) == 1)
    lost = ~np.isfinite(m.reshape(len(m), 9))
    single &= ~lost.any(axis=1)
    element = np.where(single, 3 * np.argmax(rows, axis=1) + np.argmax(columns, axis=1), -1)
    # One lost (non-finite) element alone: it is the culprit, and its cofactor gives it back.
    one_lost = lost.sum(axis=1) == 1
    culprit[index] = np.where(one_lost, np.argmax(lost, axis=1), element)
    return culprit


def cofactor_attribution(residual: np.ndarray, flagged: np.ndarray, tolerance: float,
                         m: np.ndarray | None = None) -> np.ndarray:
    """The single corrupted element of each flagged DCM sample from its cofactor
    residuals (:func:`~boresight.telemetry.functions.dcm_cofactor`), or −1.

    One element off by δ leaves δ in its own place and nothing in the rest of its
    row and column; so the element of the largest residual is the culprit when the
    other residuals of its row and column are within ``tolerance``.

    Returns
    -------
    numpy.ndarray
        int ``(N,)``: 3·i + j, −1 where not flagged or not a single element.
    """
    r = np.abs(np.asarray(residual, dtype=np.float64).reshape(len(residual), 3, 3))
    n = np.arange(len(r))
    finite = np.all(np.isfinite(r.reshape(len(r), 9)), axis=1)
    score = np.where(np.isfinite(r), r, -1.0)
    largest = score.reshape(len(r), 9).max(axis=1)
    element = np.argmax(score.reshape(len(r), 9), axis=1)
    if m is not None:
        # A spike δ on m_ij also leaves δ·m_pq at the element completing its minor, as
        # large when |m_pq| is near 1; but only m_ij's own row and column norms move.
        # Among the residuals near the largest, the one whose row and column norms are
        # off is the culprit; when no norm is off (a sign flip keeps them), the largest.
        with np.errstate(invalid="ignore"):
            deviation = (np.abs(np.sum(m * m, axis=2) - 1.0)[:, :, None]
                         + np.abs(np.sum(m * m, axis=1) - 1.0)[:, None, :])
        near = score >= 0.5 * largest[:, None, None]
        by_norm = np.where(near & np.isfinite(deviation), deviation, -1.0).reshape(len(r), 9)
        use_norm = by_norm.max(axis=1) > 3.0 * tolerance  # clearly off, not noise
        element = np.where(use_norm, np.argmax(by_norm, axis=1), element)
    i, j = np.divmod(element, 3)
    row, column = r[n, i, :].copy(), r[n, :, j].copy()
    row[n, j] = 0.0
    column[n, i] = 0.0
    alone = (row.max(axis=1) <= tolerance) & (column.max(axis=1) <= tolerance)
    element = np.where(flagged & finite & alone, element, -1)
    if m is not None:  # one lost (non-finite) element alone is the culprit
        lost = ~np.isfinite(np.asarray(m, dtype=np.float64).reshape(len(m), 9))
        element = np.where(flagged & (lost.sum(axis=1) == 1), np.argmax(lost, axis=1), element)
    return element


def dcm_cofactor(m: np.ndarray, element: np.ndarray) -> np.ndarray:
    """The value of element ``element`` (3·i + j) of each matrix from its cofactor.

    For a proper rotation R = cof(R): m_ij = (−1)^(i+j)·det of the 2×2 minor that
    leaves out row i and column j.  ``element`` < 0 gives NaN.

    Examples
    --------
    >>> R = np.array([[[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]])
    >>> float(dcm_cofactor(R, np.array([1]))[0])
    -1.0
    """
    out = np.full(len(m), np.nan)
    rows = np.flatnonzero(element >= 0)
    i, j = np.divmod(np.asarray(element)[rows], 3)
    # With the other rows and columns taken cyclically the sign (−1)^(i+j) is built in.
    i1, i2, j1, j2 = (i + 1) % 3, (i + 2) % 3, (j + 1) % 3, (j + 2) % 3
    out[rows] = m[rows, i1, j1] * m[rows, i2, j2] - m[rows, i1, j2] * m[rows, i2, j1]
    return out


def nearest_rotation(m: np.ndarray) -> np.ndarray:
    """The proper rotation nearest each matrix (Frobenius norm), by SVD, det = +1."""
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    u[..., :, 2] *= np.where(d == 0, 1.0, d)[..., None]
    return u @ vt


def quaternion_attribution(q: np.ndarray, time: np.ndarray | None, flagged: np.ndarray,
                           n_sigma: float = 5.0, noise: float | None = None,
                           covers_non_finite: bool = False) -> tuple[np.ndarray, np.ndarray,
                                                                     np.ndarray]:
    """The single corrupted component of each flagged quaternion sample, or −1, what
    continuity predicts for every component, and how well.

    The prediction (:func:`quaternion_prediction`) comes from the nearest valid
    (unflagged, finite) samples on either side.  Each component in turn is taken as
    the corrupted one and replaced by its value from the norm; the sample's misfit to
    its prediction is then Σ ((q_j − p_j)/s_j)² over the four components (s: the
    prediction's scatter).  The component whose replacement fits (the misfit within
    the χ² of four components at the probability of ``n_sigma``: 34.6 at 5σ), and
    better than any other's by at least 16 (a likelihood 3000 times higher) is the
    culprit; otherwise (−1) none is: a swap, two bad components, a zeroed record.
    A non-finite component, or the one component exactly 0 (a zero-filled dropout),
    can only be the culprit, and is whenever the other three keep the norm and do not
    miss the prediction as a second fault would (one of them carrying nine tenths of
    a miss beyond their χ²): the prediction then gives only its sign.
    ``noise`` is one component's noise σ (:func:`component_noise` when not given):
    the value from the norm carries the others' noise divided by |q_k|.
    ``covers_non_finite``: as for :func:`predict_flagged`.

    Returns
    -------
    component : numpy.ndarray
        int ``(N,)``.
    predicted, scatter : numpy.ndarray
        ``(M, 4)`` for the M flagged samples in order (``np.flatnonzero(flagged)``):
        the prediction, in the sample's own hemisphere (q and −q are one rotation),
        and the σ of sample − prediction about it.
    """
    q = _samples(q)
    component = np.full(len(q), -1, dtype=np.int16)
    rows, guess, spread = predict_flagged(q, time, flagged, covers_non_finite)
    if len(rows) == 0:
        return component, guess, spread
    sample = q[rows]
    # Each component in turn taken as the corrupted one and replaced from the norm: how
    # far the sample then is from its prediction (χ² over the four components).
    if noise is None:
        noise = component_noise(q, flagged)
    misfit = np.full((len(rows), 4), np.inf)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        units = ((sample - guess) / np.where(spread > 0, spread, np.nan)) ** 2
        for k in range(4):
            rest = [j for j in range(4) if j != k]
            others = np.sum(sample[:, rest] ** 2, axis=1)
            fixed = np.sqrt(np.clip(1.0 - others, 0, None)) * np.where(guess[:, k] < 0, -1, 1)
            # The value from the norm carries the others' noise over |q_k|.
            variance = spread[:, k] ** 2 + noise**2 * (1.0 - fixed**2) / fixed**2
            total = np.sum(units[:, rest], axis=1) + (fixed - guess[:, k]) ** 2 / variance
            misfit[:, k] = np.where(np.isfinite(total) & (others <= 1.0 + 5.0 * spread.max(
                axis=1)), total, np.inf)
        # A component exactly 0 in a flagged sample is a zero-filled dropout, as a NaN is
        # a lost value: no other can be the culprit (a measured value is never exactly 0).
        zero = (sample == 0.0) & np.isfinite(sample).all(axis=1)[:, None]
        alone = zero.sum(axis=1) == 1
        misfit[alone] = np.where(zero[alone], misfit[alone], np.inf)
        order = np.sort(misfit, axis=1)
        # The best replacement must fit (χ² of 4 components within the n_sigma
        # probability) and fit clearly better than any other, by a χ² of 16 (a likelihood
        # 3000 times higher; at 9, 0.5 % of PX4's attributed faults went to a good
        # component, which then keeps the bad one): a swap or two bad components fit none.
        limit = float(chdtri(4, 2.0 * ndtr(-n_sigma)))
        clear = (order[:, 0] <= limit) & (order[:, 1] - order[:, 0] >= _PREFERENCE)
        # A value lost alone (non-finite, or the zero of a dropout) is the culprit
        # whenever the other three keep the norm (their squares' sum within the
        # window of ‖q‖², 2·n_sigma·noise, of 1) and do not miss the prediction as a
        # second fault would: beyond their χ² with one of them carrying nine tenths
        # of it.  Its size comes from the norm and only its sign from the
        # prediction, which at a slow sampling misses all three beyond their χ²
        # (OPS-SAT at 10 s: a quarter of its lost components, restored from the norm
        # to a median 0.45 σ).
        lost = ~np.isfinite(sample)
        lost = np.where((lost.sum(axis=1) == 1)[:, None], lost, zero & alone[:, None])
        lone, k = _lost_alone_in(lost)
        others = np.sum(np.where(lost[lone], 0.0, sample[lone]) ** 2, axis=1)
        misses, missed = _misses_of_others(sample[lone], guess[lone], spread[lone], k)
        second_fault = ((missed > _missed_by(n_sigma))
                        & (np.max(misses, axis=1) > _SECOND_FAULT * missed))
        clear[lone] = (others <= 1.0 + 2.0 * n_sigma * noise) & ~second_fault
    component[rows] = np.where(clear, np.argmin(misfit, axis=1), -1)
    component[rows[lone]] = np.where(clear[lone], k, -1)
    return component, guess, spread


def predict_flagged(q: np.ndarray, time: np.ndarray | None, flagged: np.ndarray,
                    covers_non_finite: bool = False) -> tuple[np.ndarray, np.ndarray,
                                                              np.ndarray]:
    """:func:`quaternion_prediction` of every flagged sample from the valid ones, in the
    sample's own hemisphere: the flagged rows, and their ``(M, 4)`` prediction and
    scatter (NaN where no valid sample is left).  With ``covers_non_finite`` the
    caller vouches that every non-finite sample is flagged (a screening's flags are),
    which spares a pass over the series."""
    q = _samples(q)
    rows = np.flatnonzero(flagged)
    flagged = np.asarray(flagged, dtype=bool)
    if covers_non_finite:
        invalid = flagged
    else:  # one fast pass finds the non-finite samples: NaN and ±inf survive a sum
        with np.errstate(invalid="ignore", over="ignore"):
            invalid = flagged | ~np.isfinite(np.asarray(q) @ np.ones(q.shape[1]))
    guess, spread = quaternion_prediction(q, time, invalid, rows)
    if len(rows) == 0:
        return rows, guess, spread
    sample = q[rows]
    # The sign that fits the sample's three best components (one may be off).
    fits = [np.sort(np.nan_to_num(np.abs(sample - sign * guess), nan=np.inf), axis=1)[:, :3]
            .sum(axis=1) for sign in (1.0, -1.0)]
    return rows, np.where((fits[1] < fits[0])[:, None], -guess, guess), spread


_PREFERENCE = 16.0
"""χ² by which the culprit's replacement must fit better than any other component's."""

_SECOND_FAULT = 0.9
"""The share of a lost component's other three's misfit (beyond their χ²) that one of
them must carry to be taken for a second fault, the lost one then not blamed alone.
With a NaN beside a 3e-3 fault, this takes every such sample of PX4's attitude for a
double fault and 10 % of OPS-SAT's (10 s apart, where the prediction misses anyway);
it refuses 1.6 % (PX4) and 1.9 % (OPS-SAT) of single lost components."""



def _missed_by(n_sigma: float) -> float:
    """The χ² of three components at the probability of ``n_sigma`` (31.8 at 5σ): a
    prediction that misses a sample's other three by more is off there, not unlucky."""
    return float(chdtri(3, 2.0 * ndtr(-n_sigma)))


def _misses_of_others(sample, guess, spread, component):
    """Each component's squared miss of its prediction, in its scatter, with the one
    ``component`` of each row (the lost or blamed one) and any whose scatter is unknown
    counted 0, and their sum per row: how far the prediction misses the other three."""
    with np.errstate(divide="ignore", invalid="ignore"):
        misses = ((sample - guess) / spread) ** 2
    misses = np.where(np.isfinite(misses), misses, 0.0)
    misses[np.arange(len(misses)), component] = 0.0
    return misses, np.sum(misses, axis=1)


def _lost_alone_in(lost):
    """The rows of an ``(M, 4)`` mask of lost components with exactly one, and which."""
    lone = np.flatnonzero(lost.sum(axis=1) == 1)
    return lone, np.argmax(lost[lone], axis=1)

_SCALE_WINDOW = 16
"""Samples on either side whose leave-one-out residuals set a prediction's scatter."""
PREDICTION_REACH = _SCALE_WINDOW + 2
"""Rows on either side of a sample that its prediction's scatter reads (each residual of
the window is predicted from ±2 samples); the prediction itself reads the nearest two
valid samples on either side."""
_LINEAR = np.array([0.0, 0.5, 0.5, 0.0])  # weights of q(i−2), q(i−1), q(i+1), q(i+2)
_CUBIC = np.array([-1.0, 4.0, 4.0, -1.0]) / 6.0
_OFFSETS = np.array([-2, -1, 1, 2])


def quaternion_prediction(q: np.ndarray, time: np.ndarray | None, invalid: np.ndarray,
                          rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """What the valid samples (those ``invalid`` does not mark) about each of the sorted
    ``rows`` (each one invalid itself) predict for it, and the σ of the sample's
    departure from that prediction.

    About each row, the leave-one-out residuals of its ±16 neighbours under linear
    interpolation (from one sample on either side) and under cubic interpolation
    (two on either side), each in time when ``time`` is given, measure how well each
    predicts there: a cubic follows a fast manoeuvre that a chord cuts, a chord
    averages more noise.  The one with
    the smaller residuals (per row) then predicts the row from its nearest valid
    samples in time (Lagrange polynomial through them), and its residuals' robust σ,
    per component, is the scatter, grown by the gap when the nearest valid samples
    are farther than one step.  Neighbours are sign-aligned (q and −q are one
    rotation); at the ends, where one side has no valid sample, the nearest valid
    value stands (order 0).  Only the rows given are computed: O(len(rows)).

    Returns
    -------
    predicted, scatter : numpy.ndarray
        ``(len(rows), 4)``.
    """
    q = _samples(q)
    rows = np.asarray(rows, dtype=np.int64)
    from boresight.telemetry.kernels import local_scatter, nearest_valid  # numba, when needed

    # The nearest valid samples in time, two on either side (no pass over the series).
    picked, present = nearest_valid(np.asarray(invalid, dtype=bool), rows)
    if len(rows) == 0 or not (present[:, 1] | present[:, 2]).any():
        return np.full((len(rows), 4), np.nan), np.full((len(rows), 4), np.nan)
    # Only the rows read below, gathered once: each row's window (runs of consecutive
    # samples, clipped at the series' ends as the kernel clips them) and its nearest
    # valid samples; indices then count in the gathered rows.
    window = np.clip(rows[:, None] + np.arange(-PREDICTION_REACH, PREDICTION_REACH + 1),
                     0, len(q) - 1)
    # Sorted runs, so a stable sort (timsort, which merges runs) is nearly one pass.
    needed = np.sort(np.concatenate([window.ravel(), picked.ravel()]), kind="stable")
    needed = needed[np.r_[True, needed[1:] != needed[:-1]]]
    near = rows_of(q, needed)
    rows_near, picked_near = np.searchsorted(needed, rows), np.searchsorted(needed, picked)
    # Local residuals of both predictors about each row (its own ±2 left out: a fault
    # there enters their predictions).
    around = np.concatenate([np.arange(-_SCALE_WINDOW, -2), np.arange(3, _SCALE_WINDOW + 1)])
    times = np.zeros(0) if time is None else _at(time, needed)
    spreads = local_scatter(near, rows_near, around, _OFFSETS, _LINEAR, _CUBIC, times)
    linear_better = ~(np.nansum(spreads[1] ** 2, axis=1) < np.nansum(spreads[0] ** 2, axis=1))
    spread = np.where(linear_better[:, None], spreads[0], spreads[1])
    both_sides = present[:, 1] & present[:, 2]
    cubic = both_sides & ~linear_better
    use = present.copy()
    use[:, [0, 3]] &= cubic[:, None]
    ends = ~both_sides  # one side has no valid sample: the nearest valid value stands
    use[ends] = False
    use[ends, 1] = present[ends, 1]
    use[ends, 2] = ~present[ends, 1]
    nearest = np.where(present[:, 1], picked_near[:, 1], picked_near[:, 2])
    points = near[picked_near]
    with np.errstate(invalid="ignore"):
        reference = near[nearest]
        signs = np.where(np.einsum("rk,rok->ro", reference, points) < 0, -1.0, 1.0)
    points = points * signs[..., None]
    t = _at(time, rows)[:, None]
    knots = _at(time, picked)
    weights = np.where(use, 1.0, 0.0)
    for i in range(4):
        for j in range(4):
            if i == j:
                continue
            both = use[:, i] & use[:, j]
            with np.errstate(divide="ignore", invalid="ignore"):
                factor = (t[:, 0] - knots[:, j]) / (knots[:, i] - knots[:, j])
            weights[:, i] *= np.where(both, factor, 1.0)
    predicted = np.einsum("ro,rok->rk", weights, points)
    # A gap of g steps between the nearest valid samples: a polynomial's error grows
    # as g^(order + 1); noise does not shrink.
    gap = np.where(both_sides, (picked[:, 2] - picked[:, 1]) / 2.0, 1.0)
    growth = gap ** np.where(cubic, 4.0, 2.0)
    return predicted, spread * np.maximum(growth, 1.0)[:, None]


def component_noise(q: np.ndarray, flagged: np.ndarray) -> float:
    """σ of one quaternion component's noise, from the norm: robust σ of (‖q‖² − 1)/2
    over the valid (unflagged, finite) samples among the first 100,000, at most 65,536
    of them (at least 1e-12)."""
    head = rows_of(_samples(q), slice(0, 100_000))
    with np.errstate(invalid="ignore", over="ignore"):
        valid = ~np.asarray(flagged)[:100_000] & np.isfinite(head @ np.ones(head.shape[1]))
    sample = head[np.flatnonzero(valid)[:65_536]]
    if len(sample) < 2:
        return 1e-12
    y = np.einsum("ni,ni->n", sample, sample)
    return max(1.4826 * float(np.median(np.abs(y - np.median(y)))) / 2.0, 1e-12)


def quaternion_component(q: np.ndarray, component: np.ndarray, predicted: np.ndarray,
                         scatter=None, noise: float = 0.0) -> np.ndarray:
    """Component ``component`` of each quaternion from the norm, ‖q‖ = 1, with the sign
    of its predicted value, weighted with that prediction; NaN where ``component`` < 0.
    ``q``, ``component``, ``predicted`` and ``scatter`` are row-aligned (the samples to
    restore, as :func:`quaternion_attribution` gives them).

    From the norm, q_k = ±√(1 − Σ_{j≠k} q_j²) carries the others' noise divided by
    |q_k|: variance ``noise²·(1 − q_k²)/q_k²``, fine for a large component and
    useless for one near 0.  The prediction's variance is ``scatter² − noise²`` (the
    scatter includes the sample's own noise), at least ``noise²/2``, times the other
    three components' mean squared misfit to their prediction in their scatters
    where their χ² is beyond the 5σ probability (the prediction of a sample the
    attitude jumped at is trusted as much less).  The two are
    averaged with inverse-variance weights; without ``scatter`` the norm alone
    decides (the prediction only where the others exceed 1).
    """
    out = np.full(len(q), np.nan)
    rows = np.flatnonzero(component >= 0)
    k = component[rows]
    guess = predicted[rows, k]
    # The others' squares without the component itself (which may be NaN: a lost one).
    squares = rows_of(_samples(q), rows) ** 2
    others = np.sum(np.where(np.arange(4)[None, :] == k[:, None], 0.0, squares), axis=1)
    with np.errstate(invalid="ignore"):
        magnitude = np.sqrt(np.clip(1.0 - others, 0.0, None))
    from_norm = np.where(guess < 0, -1.0, 1.0) * magnitude
    if scatter is None:
        out[rows] = np.where(others <= 1.0, from_norm, guess)
        return out
    scatter = np.asarray(scatter, dtype=np.float64)[rows]
    spread = scatter[np.arange(len(rows)), k]
    floor = max(float(noise), 1e-15) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        norm_variance = floor * (1.0 - magnitude**2) / np.maximum(magnitude**2, 1e-300)
        norm_variance = np.where(others <= 1.0, norm_variance, np.inf)
        # Where the prediction misses the other three beyond chance (their χ² past
        # the 5σ probability: the attitude jumped between samples), it is trusted as
        # much less (its variance times their mean squared misfit in scatters).
        _, misfit = _misses_of_others(rows_of(_samples(q), rows), predicted[rows], scatter, k)
        trust = np.where(misfit > _missed_by(5.0), misfit / 3.0, 1.0)
        prediction_variance = np.maximum(spread**2 - floor, 0.5 * floor) * trust
        prediction_variance = np.where(np.isfinite(guess), prediction_variance, np.inf)
        weight = prediction_variance / (prediction_variance + norm_variance)
        weight = np.where(np.isinf(prediction_variance), 1.0, np.nan_to_num(weight, nan=0.0))
        value = weight * from_norm + (1.0 - weight) * np.nan_to_num(guess)
    out[rows] = np.where(np.isfinite(guess) | (others <= 1.0), value, np.nan)
    return out


def quaternion_sample(predicted: np.ndarray) -> np.ndarray:
    """A whole quaternion sample from its prediction, made a unit quaternion (NaN where
    nothing is predicted): the restoration where no single component is to blame."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return predicted / np.linalg.norm(predicted, axis=1, keepdims=True)


def interpolate_at(values: np.ndarray, time: np.ndarray | None, invalid_rows: np.ndarray,
                   rows: np.ndarray) -> np.ndarray:
    """Linear interpolation in time of ``values`` at ``rows`` (some of the sorted
    ``invalid_rows``) from the nearest samples on either side that are neither invalid
    nor non-finite, the nearest one beyond the ends; NaN with none at all.  O(invalid)
    work, plus the non-finite samples walked past: no pass over ``values``.

    Examples
    --------
    >>> interpolate_at(np.array([0.0, 9.0, 9.0, 3.0]), np.arange(4.0), np.array([1, 2]),
    ...                np.array([1, 2]))
    array([1., 2.])
    """
    values = np.asarray(values, dtype=np.float64)
    n = len(values)
    rows = np.asarray(rows, dtype=np.int64)
    if len(rows) == 0:
        return np.full(0, np.nan)
    from boresight.telemetry.kernels import nearest_usable  # numba, when needed

    before, after = nearest_usable(values, np.asarray(invalid_rows, dtype=np.int64), rows)
    has_before, has_after = before >= 0, after < n
    if not (has_before | has_after).any():  # nothing usable at all
        return np.full(len(rows), np.nan)
    before, after = np.clip(before, 0, n - 1), np.clip(after, 0, n - 1)
    low, high = values[before], values[after]
    with np.errstate(invalid="ignore", divide="ignore"):
        t, t_before = _at(time, rows), _at(time, before)
        fraction = (t - t_before) / (_at(time, after) - t_before)
        between = low + (high - low) * fraction
    return np.where(has_before & has_after, between, np.where(has_before, low, high))


def continuity_attribution(residual, flags, tolerance, q=None) -> np.ndarray:
    """The component of each flagged quaternion that its continuity blames, or −1.

    ``residual`` is :func:`~boresight.telemetry.functions.quaternion_continuity`
    ``(N, 4)`` and ``tolerance`` its window (per sample and component, per component,
    or one for all).
    A flagged sample is put on the component whose residual is the largest, at
    least twice the next and outside its window: one corrupted component leaves the
    others at their noise.  With the quaternions ``q`` the residual from
    the prediction's other sign, 2q − y, is tried too, and the one whose largest
    residual stands out more decides (on that sign the other three must be within
    the window): a flipped large component takes the sample into the other
    hemisphere, where the nearer sign is the wrong one.  A swap of two components
    moves two by the same amount and is left unattributed (every component
    invalidated).  A component lost (non-finite) alone is the culprit by itself when
    the other three are within the window on one of the two signs; a sample with
    more than one lost, or whose other components are off too, is left
    unattributed.
    """
    residual = np.asarray(residual, dtype=np.float64)
    culprit = np.full(len(residual), -1, dtype=np.int16)
    rows = np.flatnonzero(flags)
    if not len(rows):
        return culprit
    scale = np.broadcast_to(np.asarray(tolerance, dtype=np.float64), residual.shape)[rows]
    scale = np.where(scale > 0, scale, np.inf)
    tries = [residual[rows]]
    if q is not None:
        tries.append(2.0 * np.asarray(q, dtype=np.float64)[rows] - residual[rows])
    best = np.zeros(len(rows))  # how far the largest residual stands above the next
    picks = np.arange(len(rows))
    for other_sign, attempt in enumerate(tries):
        # The components share one noise: their sizes are compared as they are (a swap
        # moves two by exactly the same amount), each against its own window.
        size = np.abs(attempt)
        finite = np.all(np.isfinite(size), axis=1)
        size = np.where(finite[:, None], size, 0.0)
        order = np.sort(size, axis=1)
        largest = np.argmax(size, axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(order[:, -2] > 0, order[:, -1] / order[:, -2], np.inf)
            units = size / scale
        alone = (finite & (ratio >= 2.0) & (units[picks, largest] > 1.0) & (ratio > best))
        if other_sign:  # there the others must be back within the window, not just smaller
            others = units.copy()
            others[picks, largest] = 0.0
            alone &= others.max(axis=1) <= 1.0
        culprit[rows[alone]] = largest[alone]
        best = np.where(alone, ratio, best)
    if q is not None:
        _lost_alone(culprit, rows, np.asarray(q, dtype=np.float64)[rows], tries, scale)
    return culprit


def _lost_alone(culprit, rows, q, tries, scale) -> None:
    """Put on its lost component each flagged sample (``rows``, its quaternion ``q``)
    with exactly one component non-finite and the other three within the window
    (``scale``) on either sign of the prediction (``tries``): the residuals' other
    components are finite there, the lost one's is not."""
    single, component = _lost_alone_in(~np.isfinite(q))
    if not len(single):
        return
    within = np.zeros(len(single), dtype=bool)
    for attempt in tries:
        units = np.abs(attempt[single]) / scale[single]
        units[np.arange(len(single)), component] = 0.0
        with np.errstate(invalid="ignore"):
            within |= np.all(units <= 1.0, axis=1)  # a NaN among the others fails
    culprit[rows[single[within]]] = component[within]


def _samples(q):
    """``q`` as float64 samples: a :class:`ColumnStack` as it is (read by rows)."""
    return q if isinstance(q, ColumnStack) else np.asarray(q, dtype=np.float64)


def _at(time, index) -> np.ndarray:
    """The times of the samples ``index``: ``time[index]``, or the index itself as
    float64 when ``time`` is None (the sample number is the time)."""
    if time is None:
        return np.asarray(index, dtype=np.float64)
    return np.asarray(time, dtype=np.float64)[index]
