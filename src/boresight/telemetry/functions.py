"""Characteristic functions of telemetered parameters (paper 001, Shmelev & Polozov).

The paper screens several telemetered parameters at once through one
*characteristic function* y(t) of them whose value is known (a constant) or at
least smooth; a sample where y(t) is rejected invalidates every argument at that
time.  This module computes those functions; :mod:`boresight.telemetry.rules`
holds the rule A(y) that rejects samples.

Every function is a pure, vectorised numpy kernel over N samples:

- arguments are ``float64`` arrays with one sample per row, shape ``(N, ...)``
  as each docstring states (a 2-D ``(N, k)`` table of components, ``(N, 3, 3)``
  for matrices); nothing is modified in place;
- a non-finite argument (NaN from a reader's gap, inf) gives NaN or inf in that
  sample's y only, never an exception and never a warning: a bad sample is data;
- a wrong shape or a non-numeric argument raises
  :class:`boresight.errors.InputError` naming the argument and the fix.

:func:`expected_value` gives the constant each constant-valued function equals on
valid data, and :data:`FUNCTIONS` maps the function names to the functions.

Transliteration policy: the paper's symbols (x_i, r^(j), λ_i, p_1, p_2, m_ij,
r_x…g_z, a_i) are kept inside the kernels whose docstrings cite the formula; the
paper's numbered formulas are (1) unit-vector sums, (2) the sum of all squared
direction cosines, (3) the meridian-plane test, (4) the apparent-acceleration
test.  The unnumbered ones (sums of squares, quaternion norm, sin/cos pair,
rows and columns of a direction-cosine matrix) are cited by their section.
"""

from collections.abc import Callable

import numpy as np

from boresight.errors import InputError

__all__ = [
    "FUNCTIONS",
    "SQUARE_SUMS",
    "SQUARE_TOTALS",
    "blind_records",
    "dcm_columns",
    "dcm_rows",
    "dcm_cofactor",
    "dcm_total",
    "expected_value",
    "gravity_meridian",
    "gravity_meridian_normalised",
    "quaternion_norm",
    "quaternion_continuity",
    "sin_cos",
    "sum_of_squares",
    "thrust_axis",
    "unit_vector_sum",
]

# Bad samples must come back as NaN/inf, silently: 0/0 for a zero vector, inf - inf
# and overflow of huge corrupted values are data, not errors.
_QUIET = {"divide": "ignore", "invalid": "ignore", "over": "ignore"}

SQUARE_TOTALS = frozenset({"sum_of_squares", "quaternion_norm", "sin_cos", "dcm_total"})
"""Functions whose value is the sum of the squares of all their arguments."""

SQUARE_SUMS = SQUARE_TOTALS | {"dcm_rows", "dcm_columns"}
"""Functions whose value is a sum of squares of the arguments (one, or one per row or
column): non-finite (NaN or +inf) wherever an argument is, so a window about their
constant rejects those samples."""


def _as_samples(value, name: str, trailing: tuple[int, ...], fix: str) -> np.ndarray:
    """Return ``value`` as a float64 array of shape ``(N, *trailing)`` or raise InputError.

    A ``trailing`` entry of -1 accepts any length of at least 1 on that axis.
    """
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be an array of numbers; {exc}. {fix}") from exc
    expected = "(N, " + ", ".join("k" if n == -1 else str(n) for n in trailing) + ")"
    shape_ok = array.ndim == len(trailing) + 1 and all(
        (n == -1 and got >= 1) or got == n for n, got in zip(trailing, array.shape[1:], strict=True)
    )
    if not shape_ok:
        raise InputError(
            f"{name} must have shape {expected}, one sample per row; got shape "
            f"{array.shape}. {fix}"
        )
    return array


def _same_length(**arrays: np.ndarray) -> None:
    lengths = {name: len(array) for name, array in arrays.items()}
    if len(set(lengths.values())) > 1:
        listed = ", ".join(f"{name} has {n}" for name, n in lengths.items())
        raise InputError(f"arguments must have the same number of samples N: {listed}; "
                         "trim or align them to common times first.")


def _norm(vectors: np.ndarray) -> np.ndarray:
    """Return the Euclidean norm along the last axis (NaN stays NaN)."""
    return np.sqrt(np.einsum("...i,...i->...", vectors, vectors))


def sum_of_squares(components) -> np.ndarray:
    """Return y = Σ x_i², the sum of the squared components of each sample.

    Paper 001, "Processing of the motion parameters": for parameters in one
    physical unit, y(t) = Σ_{i=1}^{n} x_i²(t); its square root is the magnitude
    the paper plots in Fig. 2.  Not constant in general (a radius vector's
    length changes along an orbit), so screen it with a filter of
    :mod:`~boresight.telemetry.rules`, not a window about a constant.

    Parameters
    ----------
    components : array_like, shape (N, k)
        The k components x_1…x_k of each of N samples, all in the same unit.

    Returns
    -------
    numpy.ndarray, shape (N,)
        Σ x_i² per sample, in the unit squared; NaN where a component is NaN.

    Examples
    --------
    >>> sum_of_squares([[1.0, 2.0, 2.0], [3.0, 4.0, 0.0]])
    array([ 9., 25.])
    """
    x = _as_samples(components, "components", (-1,),
                    "Stack the components as columns: np.column_stack([x1, x2, x3]).")
    with np.errstate(**_QUIET):
        return np.einsum("ni,ni->n", x, x)


def unit_vector_sum(vectors) -> np.ndarray:
    """Return formula (1): y = Σ_j (Σ_i r_i^(j)) / |r^(j)|, summed unit-vector projections.

    Paper 001, formula (1): each of the n vectors (e.g. the radius vector and the
    velocity in the measurement frame) is normalised, which makes parameters of
    different units comparable, and the 3n projections of the unit vectors are
    summed.  Not constant (it changes with the vectors' directions); screen it
    with a filter, not a window.  A zero vector has no direction: its sample
    gives NaN.

    Parameters
    ----------
    vectors : array_like, shape (N, n, 3)
        For each of N samples, n vectors r^(j) of 3 projections each, any unit
        (each vector is normalised by its own length).

    Returns
    -------
    numpy.ndarray, shape (N,)
        y per sample, dimensionless, in [-n√3, n√3].

    Examples
    --------
    >>> r = [[3.0, 4.0, 0.0]]                      # (3 + 4) / 5 = 1.4
    >>> v = [[-2.0, 0.0, 0.0]]                     # -2 / 2 = -1
    >>> unit_vector_sum(np.stack([r, v], axis=1)).round(12)
    array([0.4])
    """
    r = _as_samples(vectors, "vectors", (-1, 3),
                    "Stack the n vectors of shape (N, 3) with np.stack([r, v], axis=1).")
    with np.errstate(**_QUIET):
        return (r.sum(axis=2) / _norm(r)).sum(axis=1)


def quaternion_norm(q) -> np.ndarray:
    """Return y = Σ λ_i², the squared norm of each quaternion (= 1 for a valid one).

    Paper 001, "Processing of the elements of a transition matrix": for the
    Rodrigues–Hamilton parameters (a normalised quaternion) y(t) = Σ_{i=0}^{3}
    λ_i²(t) = 1.  (The paper's "λ_i, i = 1,3" means the four components
    λ_0…λ_3, as its sum says.)  The norm does not depend on the order of the
    components, so scalar-first and scalar-last quaternions, of either
    direction, give the same y.

    Parameters
    ----------
    q : array_like, shape (N, 4)
        One quaternion per row, in any component order.

    Returns
    -------
    numpy.ndarray, shape (N,)
        Σ q_i²; :func:`expected_value` ``("quaternion_norm")`` is 1.

    Examples
    --------
    >>> quaternion_norm([[0.5, 0.5, 0.5, 0.5], [1.0, 0.0, 0.0, 0.1]])
    array([1.  , 1.01])
    """
    q = _as_samples(q, "q", (4,),
                    "Stack the components as columns: np.column_stack([q0, q1, q2, q3]).")
    with np.errstate(**_QUIET):
        return np.einsum("ni,ni->n", q, q)


_EXTRAPOLATION_SCALE = np.sqrt(1.5 / 6.0)
"""The noise of the mean of two neighbours over that of a two-sample extrapolation."""


def quaternion_continuity(q) -> np.ndarray:
    """Return q_t − (q_{t−1} + q_{t+1})/2, each quaternion less the mean of its two
    neighbours (≈ 0 for a smooth attitude history): beyond the paper, the continuity.

    The paper's invariants cannot see what keeps the norm: a component whose sign
    flipped, two components swapped.  The attitude's continuity can.  The two
    neighbours are taken with the signs that bring them nearest each other and
    their mean with the sign nearest the sample (q and −q are one rotation, so a
    whole sign change is not a fault; the other sign, 2q − y, is what the screen's
    attribution also tries).  A corrupted sample leaves half its error in each
    neighbour's residual; the screen keeps the flag of the sample that explains
    its neighbours' (:mod:`boresight.telemetry.screen`).  Where a neighbour is
    missing (the first and last samples, a lost sample's neighbours) the sample is
    compared with the extrapolation from the two on its other side, scaled to the
    same noise (an extrapolation's is twice the mean's).  Samples are taken as
    evenly spaced; the residual's scale (the noise and the attitude's curvature
    between samples) is what the screen's window measures from the data, locally.

    Parameters
    ----------
    q : array_like, shape (N, 4)
        One quaternion per row, in any component order (the same in every row).

    Returns
    -------
    numpy.ndarray, shape (N, 4)
        The residuals per component (NaN for fewer than three samples);
        :func:`expected_value` is 0.

    Examples
    --------
    >>> t = np.linspace(0.0, 0.1, 7)
    >>> q = np.column_stack([np.cos(t), np.sin(t), 0 * t, 0 * t])
    >>> q[3, 1] *= -1.0  # a flipped component
    >>> np.abs(quaternion_continuity(q)).max(axis=1).round(3)
    array([0.  , 0.  , 0.05, 0.1 , 0.05, 0.  , 0.  ])
    """
    q = _as_samples(q, "q", (4,),
                    "Stack the components as columns: np.column_stack([q0, q1, q2, q3]).")
    n = len(q)
    out = np.full((n, 4), np.nan)
    if n < 3:
        return out

    def aligned(other, to):  # ``other`` with the sign that brings it nearest ``to``
        with np.errstate(**_QUIET):
            sign = np.where(np.einsum("ni,ni->n", other, to) < 0, -1.0, 1.0)
        return other * sign[:, None]

    with np.errstate(**_QUIET):
        middle = q[1:-1]
        # The two neighbours with each other, then their mean with the sample: a
        # corrupted sample cannot turn one neighbour and not the other.
        mean = 0.5 * (q[:-2] + aligned(q[2:], q[:-2]))
        out[1:-1] = middle - aligned(mean, middle)
        # Where a neighbour is missing (the ends, a lost sample), the extrapolation
        # from the two samples on the other side, scaled to the same noise.
        padded = np.full((n + 4, 4), np.nan)
        padded[2:-2] = q
        for near, far in ((1, 2), (-1, -2)):
            missing = np.flatnonzero(~np.all(np.isfinite(out), axis=1)
                                     & np.all(np.isfinite(q), axis=1))
            if not len(missing):
                break
            sample = q[missing]
            guess = (2.0 * aligned(padded[missing + 2 + near], sample)
                     - aligned(padded[missing + 2 + far], sample))
            out[missing] = (sample - guess) * _EXTRAPOLATION_SCALE
    return out


def sin_cos(p) -> np.ndarray:
    """Return y = p1² + p2² for sine-cosine pairs (= 1 for a valid pair).

    Paper 001, same section: for p_1 = sin α and p_2 = cos α the sum of their
    squares is 1.  The order of the pair does not matter.

    Parameters
    ----------
    p : array_like, shape (N, 2)
        One (sin α, cos α) pair per row, either order.

    Returns
    -------
    numpy.ndarray, shape (N,)
        p1² + p2²; :func:`expected_value` ``("sin_cos")`` is 1.

    Examples
    --------
    >>> sin_cos([[0.6, 0.8], [0.6, 0.9]]).round(12)
    array([1.  , 1.17])
    """
    p = _as_samples(p, "p", (2,),
                    "Stack the pair as columns: np.column_stack([sin_alpha, cos_alpha]).")
    with np.errstate(**_QUIET):
        return np.einsum("ni,ni->n", p, p)


def _dcm(m) -> np.ndarray:
    return _as_samples(m, "m", (3, 3),
                       "Give one 3×3 matrix per sample; nine columns m11…m33 in row-major "
                       "order reshape with m.reshape(-1, 3, 3).")


def dcm_rows(m) -> np.ndarray:
    """Return Σ_j m_ij² for each row i of each direction-cosine matrix (= 1 each).

    Paper 001, same section: the rows of the matrix of direction cosines between
    two orthogonal frames are unit vectors.  (The paper prints the row and the
    column sums with their summation indices muddled; a row is fixed i, summed
    over j.)

    Parameters
    ----------
    m : array_like, shape (N, 3, 3)
        One matrix per sample, ``m[n, i, j]`` = m_ij (row i, column j).

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        Column i is the sum of squares of row i; :func:`expected_value` is 1.

    Examples
    --------
    >>> m = np.eye(3)[None].copy()
    >>> m[0, 1, 2] = 0.1
    >>> dcm_rows(m).round(12)
    array([[1.  , 1.01, 1.  ]])
    """
    m = _dcm(m)
    with np.errstate(**_QUIET):
        return np.einsum("nij,nij->ni", m, m)


def dcm_columns(m) -> np.ndarray:
    """Return Σ_i m_ij² for each column j of each direction-cosine matrix (= 1 each).

    Paper 001, same section: the columns are unit vectors too (the matrix is
    orthogonal).  Together with :func:`dcm_rows` it tells which element of a
    flagged matrix is wrong: the one in the bad row and the bad column.

    Parameters
    ----------
    m : array_like, shape (N, 3, 3)
        One matrix per sample, ``m[n, i, j]`` = m_ij.

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        Column j is the sum of squares of matrix column j; expected value 1.

    Examples
    --------
    >>> m = np.eye(3)[None].copy()
    >>> m[0, 1, 2] = 0.1
    >>> dcm_columns(m).round(12)
    array([[1.  , 1.  , 1.01]])
    """
    m = _dcm(m)
    with np.errstate(**_QUIET):
        return np.einsum("nij,nij->nj", m, m)


def dcm_total(m) -> np.ndarray:
    """Return formula (2): y = Σ_i Σ_j m_ij², the sum of all squared elements (= 3).

    Paper 001, formula (2), with the rule (3 − Δ) < y < (3 + Δ).  Blind spots
    shared with the row and column sums: a sign flip of an element, or a swap of
    two elements of one row or column, leaves every sum of squares unchanged; a
    corruption m → m + e changes y by 2·m·e + e².

    Parameters
    ----------
    m : array_like, shape (N, 3, 3)
        One matrix per sample, ``m[n, i, j]`` = m_ij.

    Returns
    -------
    numpy.ndarray, shape (N,)
        y per sample; :func:`expected_value` ``("dcm_total")`` is 3.

    Examples
    --------
    >>> dcm_total(np.eye(3)[None])
    array([3.])
    """
    m = _dcm(m)
    with np.errstate(**_QUIET):
        return np.einsum("nij,nij->n", m, m)


def _to_geocentric(r: np.ndarray, g: np.ndarray, transform) -> tuple[np.ndarray, np.ndarray]:
    """Return r and g turned by ``transform`` (geocentric_from_measurement), if any."""
    if transform is None:
        return r, g
    try:
        t = np.asarray(transform, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"transform must be an array of numbers; {exc}") from exc
    if t.shape == (3, 3):
        if not np.all(np.isfinite(t)):
            raise InputError("transform (3, 3) must be finite; give a per-sample (N, 3, 3) "
                             "array if only some samples have no matrix.")
        pattern = "ij,nj->ni"
    elif t.shape == (len(r), 3, 3):
        pattern = "nij,nj->ni"
    else:
        raise InputError(
            f"transform must have shape (3, 3) or (N, 3, 3) with N = {len(r)} as r and g; "
            f"got shape {t.shape}. It takes measurement-frame vectors to the geocentric "
            "inertial frame: r_geocentric = transform @ r_measured."
        )
    with np.errstate(**_QUIET):
        return np.einsum(pattern, t, r), np.einsum(pattern, t, g)


def _meridian_arguments(r, g, transform) -> tuple[np.ndarray, np.ndarray]:
    r = _as_samples(r, "r", (3,), "Stack the projections: np.column_stack([rx, ry, rz]).")
    g = _as_samples(g, "g", (3,), "Stack the projections: np.column_stack([gx, gy, gz]).")
    _same_length(r=r, g=g)
    return _to_geocentric(r, g, transform)


def gravity_meridian(r, g, transform=None) -> np.ndarray:
    """Return formula (3): y = r_x·g_y − r_y·g_x, the z component of R × G (= 0).

    Paper 001, "Processing with the properties of the Earth's gravity field": the
    radius vector R and the gravitational acceleration G both lie in the local
    meridian plane, so E = R × G is perpendicular to the Earth's axis z and
    e_z = r_x g_y − r_y g_x = 0.  The projections are telemetered in a
    measurement frame; ``transform`` turns them to the geocentric inertial frame
    first (the paper's "six telemetered projections through a given matrix").

    Formula (3) holds exactly only for a field symmetric about the z axis (point
    mass plus J2, the ellipsoid the paper assumes); the tesseral harmonics and an
    approximate transform (e.g. a J2000 pole instead of the pole of date, about
    0.3° apart in the 2020s) leave a small residual, so the rule is a tolerance
    (MISSION, "Reading the papers").  Blind spots: r_z and g_z do not enter
    without a transform, and a corruption that scales r or g as a whole keeps
    them coplanar with z.  Formula (1) over the same r and g
    (:func:`unit_vector_sum`, two nearly opposite unit vectors: smooth, screen it
    with ``filter = "smooth"``) sees the z axis; screened beside (3) on a J2 orbit
    at 1 Hz it raised the corruptions above 5 σ rejected from 68 to 93 %
    (``bench/telemetry_faults.md``).  y is in the unit of r times the unit of g
    (m²/s² for SI); :func:`gravity_meridian_normalised` gives a unit-free version.

    Parameters
    ----------
    r : array_like, shape (N, 3)
        Radius-vector projections (measurement frame if ``transform`` is given,
        else the geocentric inertial frame with z along the Earth's axis).
    g : array_like, shape (N, 3)
        Gravitational-acceleration projections on the same axes.
    transform : array_like, shape (3, 3) or (N, 3, 3), optional
        ``geocentric_from_measurement``: r_geocentric = transform @ r.

    Returns
    -------
    numpy.ndarray, shape (N,)
        y per sample; :func:`expected_value` ``("gravity_meridian")`` is 0.

    Examples
    --------
    >>> r = [[7.0e6, 0.0, 1.0e6]]
    >>> g = [[-7.0, 0.0, -1.1]]                    # in the x-z meridian plane
    >>> gravity_meridian(r, g)
    array([0.])
    >>> gravity_meridian(r, [[-7.0, 0.5, -1.1]])   # g_y corrupted by 0.5 m/s²
    array([3500000.])
    """
    r, g = _meridian_arguments(r, g, transform)
    with np.errstate(**_QUIET):
        return r[:, 0] * g[:, 1] - r[:, 1] * g[:, 0]


def gravity_meridian_normalised(r, g, transform=None) -> np.ndarray:
    """Return formula (3) divided by |R|·|G|: a dimensionless sine (= 0).

    y / (|R||G|) = sin(angle between R and G) × cos(angle between R × G and the
    xy plane), within [-1, 1], so one tolerance serves every unit and altitude.
    As for :func:`gravity_meridian`, (3) holds exactly only for an axially
    symmetric (J2) field, so screen it with a tolerance, not an equality.  A
    zero R or G gives NaN.

    Parameters
    ----------
    r, g, transform
        As for :func:`gravity_meridian`; the norms are taken after the transform.

    Returns
    -------
    numpy.ndarray, shape (N,)
        Dimensionless y per sample; :func:`expected_value` gives 0.

    Examples
    --------
    >>> gravity_meridian_normalised([[1.0, 0.0, 0.0]], [[-1.0, 0.1, 0.0]]).round(6)
    array([0.099504])
    """
    r, g = _meridian_arguments(r, g, transform)
    with np.errstate(**_QUIET):
        return (r[:, 0] * g[:, 1] - r[:, 1] * g[:, 0]) / (_norm(r) * _norm(g))


def thrust_axis(a, m1) -> np.ndarray:
    """Return formula (4): y_i = a_i/|a| − m_1i/|m_1|, the unit thrust minus the body axis (= 0).

    Paper 001, "Processing of the apparent acceleration": while the engines
    burn, the apparent acceleration points along the longitudinal body axis,
    whose direction in the measurement frame is the first row m_11, m_12, m_13
    of the (already screened) direction-cosine matrix.  Each component y_i must
    stay within ±Δ_i, Δ_i covering the thrust misalignment and control
    deflections; screen the three components in turn, as the paper's Fig. 7
    does.  Coasting (a ≈ 0) has no direction: exact zeros give NaN, and the
    function is meaningless there; restrict it to powered flight.

    Parameters
    ----------
    a : array_like, shape (N, 3)
        Apparent-acceleration projections a_1, a_2, a_3, any unit.
    m1 : array_like, shape (N, 3)
        First DCM row m_11, m_12, m_13 on the same axes (normalised here too).

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        y_1, y_2, y_3 per sample, dimensionless; expected value 0.

    Examples
    --------
    >>> thrust_axis([[0.0, 0.0, -30.0]], [[0.0, 0.0, -1.0]]) + 0.0
    array([[0., 0., 0.]])
    """
    a = _as_samples(a, "a", (3,), "Stack the projections: np.column_stack([a1, a2, a3]).")
    m1 = _as_samples(m1, "m1", (3,), "Give the first DCM row: m[:, 0, :] of an (N, 3, 3) m.")
    _same_length(a=a, m1=m1)
    with np.errstate(**_QUIET):
        # Reading the papers: slips to implement by intent.  The normalisation
        # before (4) prints sqrt(Σ a_i); it means the Euclidean norm sqrt(Σ a_i²).
        unit_a = a / _norm(a)[:, None]
        unit_m1 = m1 / _norm(m1)[:, None]
        return unit_a - unit_m1


def dcm_cofactor(m) -> np.ndarray:
    """Return m_ij − C_ij for each element of each matrix (= 0 each): beyond the paper.

    A proper rotation matrix is its own cofactor matrix, C_ij = (−1)^(i+j)·det of
    the minor without row i and column j (Shmelev's restoration, the paper's
    reference [9]).  One element off by δ leaves δ in its own place, 0 in the rest
    of its row and column (their cofactors do not contain it) and at most |δ|
    times another element elsewhere, so the largest residual points at it, except
    where that other element is ±1 (a rotation about a frame axis, the identity
    below): then two residuals tie, and the row and column norms decide.  Unlike
    the sums of squares (2), it sees a sign flip (δ = −2·m_ij) and a swap of two
    elements, and a reflection (det = −1) turns every residual into −2·m_ij.

    Parameters
    ----------
    m : array_like, shape (N, 3, 3)
        One matrix per sample, ``m[n, i, j]`` = m_ij.

    Returns
    -------
    numpy.ndarray, shape (N, 9)
        The residuals in row-major order; :func:`expected_value` is 0.

    Examples
    --------
    >>> m = np.eye(3)[None].copy()
    >>> m[0, 0, 1] = 0.1
    >>> dcm_cofactor(m).round(12).reshape(3, 3)
    array([[0. , 0.1, 0. ],
           [0.1, 0. , 0. ],
           [0. , 0. , 0. ]])
    """
    m = _dcm(m)
    with np.errstate(**_QUIET):
        cofactor = np.cross(m[:, [1, 2, 0], :], m[:, [2, 0, 1], :])  # row i: r_(i+1) × r_(i+2)
        return (m - cofactor).reshape(len(m), 9)


FUNCTIONS: dict[str, Callable[..., np.ndarray]] = {
    "sum_of_squares": sum_of_squares,
    "unit_vector_sum": unit_vector_sum,
    "quaternion_norm": quaternion_norm,
    "quaternion_continuity": quaternion_continuity,
    "sin_cos": sin_cos,
    "dcm_rows": dcm_rows,
    "dcm_columns": dcm_columns,
    "dcm_total": dcm_total,
    "dcm_cofactor": dcm_cofactor,
    "gravity_meridian": gravity_meridian,
    "gravity_meridian_normalised": gravity_meridian_normalised,
    "thrust_axis": thrust_axis,
}
"""The characteristic functions by name."""

_EXPECTED: dict[str, float | None] = {
    "sum_of_squares": None,
    "unit_vector_sum": None,
    "quaternion_norm": 1.0,
    "quaternion_continuity": 0.0,
    "sin_cos": 1.0,
    "dcm_rows": 1.0,
    "dcm_columns": 1.0,
    "dcm_total": 3.0,
    "dcm_cofactor": 0.0,
    "gravity_meridian": 0.0,
    "gravity_meridian_normalised": 0.0,
    "thrust_axis": 0.0,
}


def expected_value(name: str) -> float | None:
    """Return the constant the named function equals on valid data, or None.

    None means the function is not constant in general (``sum_of_squares``,
    ``unit_vector_sum``): screen it with a filter, not a tolerance window.  For
    functions with several components per sample (``dcm_rows``,
    ``dcm_columns``, ``thrust_axis``) the constant applies to every component.

    Parameters
    ----------
    name : str
        A key of :data:`FUNCTIONS`.

    Returns
    -------
    float or None

    Raises
    ------
    InputError
        If ``name`` is not a known function.

    Examples
    --------
    >>> expected_value("dcm_total"), expected_value("unit_vector_sum")
    (3.0, None)
    """
    try:
        return _EXPECTED[name]
    except (KeyError, TypeError):
        raise InputError(f"name {name!r} is not a characteristic function; use one of "
                         f"{', '.join(sorted(_EXPECTED))}.") from None


def _zero_matrix(args: np.ndarray, scales: dict) -> np.ndarray:
    """m = cof(m) holds for the rotations and for m = 0 alone (m·mᵀ = det(m)·I): a
    zeroed record passes the nine cofactor residuals."""
    return np.einsum("ni,ni->n", args, args) < 1.5


def _zero_radius_or_gravity(args: np.ndarray, scales: dict) -> np.ndarray:
    """r_x·g_y − r_y·g_x = 0 holds wherever r or g is 0: a record whose |r|·|g| is a
    thousandth of the series' typical one (``scales["magnitude"]``, the median of at
    most 65,536 evenly spaced records, measured here when absent)."""
    size = np.sqrt(np.einsum("ni,ni->n", args[:, :3], args[:, :3])
                   * np.einsum("ni,ni->n", args[:, 3:], args[:, 3:]))
    if "magnitude" not in scales:
        sample = size[::max(1, len(size) // 65_536)]
        sample = sample[np.isfinite(sample)]
        scales["magnitude"] = float(np.median(sample)) if len(sample) else 0.0
    return size < 1e-3 * scales["magnitude"]


_BLIND = {"dcm_cofactor": _zero_matrix, "gravity_meridian": _zero_radius_or_gravity}


def blind_records(name: str, args: np.ndarray, scales: dict) -> np.ndarray | None:
    """The records on which function ``name`` equals its constant whatever its arguments
    are worth (a zeroed record), or None for a function without such a blind spot.

    ``args`` is the ``(N, k)`` argument array as :mod:`.screen` gathers it; a statistic
    of the whole series that the test needs is taken from ``scales`` or put there, so
    that pieces of one series are judged alike (:mod:`.stream`).  No argument is to
    blame on such a record: all are invalid.

    Examples
    --------
    >>> blind_records("dcm_cofactor", np.zeros((1, 9)), {}).tolist()
    [True]
    >>> blind_records("quaternion_norm", np.zeros((1, 4)), {}) is None
    True
    """
    test = _BLIND.get(name)
    if test is None:
        return None
    with np.errstate(**_QUIET):
        return test(np.asarray(args, dtype=np.float64), scales)
