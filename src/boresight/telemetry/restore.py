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
  continuity says *which* component: the one furthest from what its neighbours in
  time predict.  It comes back from the norm, with the sign of that prediction.
- Anything else is interpolated linearly in time between the nearest valid samples.

Every function here takes arrays and returns new ones; nothing is modified.
"""

import numpy as np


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
    culprit = np.full(len(m), -1)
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
    for k in np.flatnonzero(element >= 0):
        i, j = divmod(int(element[k]), 3)
        minor = np.delete(np.delete(m[k], i, axis=0), j, axis=1)
        out[k] = (-1) ** (i + j) * (minor[0, 0] * minor[1, 1] - minor[0, 1] * minor[1, 0])
    return out


def nearest_rotation(m: np.ndarray) -> np.ndarray:
    """The proper rotation nearest each matrix (Frobenius norm), by SVD, det = +1."""
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    u[..., :, 2] *= np.where(d == 0, 1.0, d)[..., None]
    return u @ vt


def quaternion_attribution(q: np.ndarray, time: np.ndarray, flagged: np.ndarray,
                           n_sigma: float = 5.0, scatter=None) -> tuple[np.ndarray, np.ndarray]:
    """The single corrupted component of each flagged quaternion sample, or −1, and the
    value continuity predicts for every component.

    The prediction is the linear interpolation in time between the nearest valid
    (unflagged, finite) samples on either side.  A component is the culprit when it
    alone departs from its prediction by more than ``n_sigma`` robust sigmas of the
    components' own sample-to-sample scatter; a sample where none or several do is
    not attributed (−1).  ``scatter`` is that scale, :func:`step_scatter` of these
    samples when not given.

    Returns
    -------
    component : numpy.ndarray
        int ``(N,)``.
    predicted : numpy.ndarray
        ``(N, 4)``.
    """
    q = np.asarray(q, dtype=np.float64)
    valid = ~flagged & np.all(np.isfinite(q), axis=1)
    predicted = np.full(q.shape, np.nan)
    component = np.full(len(q), -1)
    rows = np.flatnonzero(flagged)
    valid_rows = np.flatnonzero(valid)
    if len(rows) == 0 or len(valid_rows) == 0:
        return component, predicted
    for k in range(4):  # predictions are needed at the flagged samples only
        predicted[rows, k] = np.interp(time[rows], time[valid_rows], q[valid_rows, k])
    if scatter is None:
        scatter = step_scatter(q, valid)
    with np.errstate(invalid="ignore"):  # a lost (non-finite) component is off too
        off = ~np.isfinite(q[rows]) | (np.abs(q[rows] - predicted[rows]) > n_sigma * scatter)
    single = (off.sum(axis=1) == 1) & np.all(np.isfinite(predicted[rows]), axis=1)
    component[rows] = np.where(single, np.argmax(off, axis=1), -1)
    return component, predicted


def step_scatter(q: np.ndarray, valid: np.ndarray) -> float:
    """1.4826 × the median |step| between consecutive valid quaternion samples, all
    components pooled (at least 1e-12): the scale of their sample-to-sample change.

    From (at most) the first 100,000 valid samples: the median of 400,000 steps is
    known to 0.3 %, more do not change it.
    """
    sample = np.asarray(q, dtype=np.float64)[np.flatnonzero(valid)[:100_001]]
    steps = np.abs(np.diff(sample, axis=0)).ravel() if len(sample) > 2 else np.zeros(1)
    return max(1.4826 * float(np.median(steps)), 1e-12)


def quaternion_component(q: np.ndarray, component: np.ndarray,
                         predicted: np.ndarray) -> np.ndarray:
    """Component ``component`` of each quaternion from the norm, ‖q‖ = 1, with the sign
    of its predicted value; NaN where ``component`` < 0 or the others exceed 1."""
    out = np.full(len(q), np.nan)
    rows = np.flatnonzero(component >= 0)
    k = component[rows]
    others = np.sum(q[rows] ** 2, axis=1) - q[rows, k] ** 2
    with np.errstate(invalid="ignore"):
        magnitude = np.sqrt(1.0 - others)
    sign = np.where(predicted[rows, k] < 0, -1.0, 1.0)
    out[rows] = np.where(others <= 1.0, sign * magnitude, np.nan)
    return out


def interpolate(values: np.ndarray, time: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Linear interpolation in time of ``values`` from the ``valid`` samples, at every
    sample (the valid ones keep their own value); NaN with no valid sample at all,
    and the nearest valid value beyond the ends.

    Examples
    --------
    >>> interpolate(np.array([0.0, 9.0, 2.0]), np.arange(3.0), np.array([True, False, True]))
    array([0., 1., 2.])
    """
    values = np.asarray(values, dtype=np.float64)
    valid = valid & np.isfinite(values)
    if not valid.any():
        return np.full(len(values), np.nan)
    out = values.copy()
    wanted = np.flatnonzero(~valid)  # only the invalid samples need interpolating
    out[wanted] = np.interp(time[wanted], time[valid], values[valid])
    return out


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
    invalidated), as is a sample with a non-finite component, where nothing can be
    compared.
    """
    residual = np.asarray(residual, dtype=np.float64)
    culprit = np.full(len(residual), -1)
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
    return culprit
