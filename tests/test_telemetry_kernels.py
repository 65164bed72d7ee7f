"""The compiled loops of the telemetry restoration against plain numpy expressions."""

import numpy as np
import pytest

from boresight.telemetry import kernels, restore
from boresight.telemetry.kernels import local_scatter


def median_of_finite(x):
    """The median along axis 1 of the finite values of x (NaN where none)."""
    finite = np.isfinite(x)
    ordered = np.sort(np.where(finite, x, np.inf), axis=1)
    count = finite.sum(axis=1)
    low = np.take_along_axis(ordered, np.maximum((count - 1) // 2, 0)[:, None], axis=1)[:, 0]
    high = np.take_along_axis(ordered, np.maximum(count // 2, 0)[:, None], axis=1)[:, 0]
    with np.errstate(invalid="ignore"):
        return np.where(count > 0, 0.5 * (low + high), np.nan)


def lagrange_weights(at, knots, fixed):
    """Lagrange weights at ``at`` on the ``knots`` whose fixed weight is not 0 (the
    others 0); the fixed weights where two of those knots coincide."""
    used = np.flatnonzero(fixed != 0)
    if len(np.unique(knots[used])) < len(used):
        return fixed
    out = np.zeros(len(fixed))
    for i in used:
        others = [j for j in used if j != i]
        out[i] = np.prod([(at - knots[j]) / (knots[i] - knots[j]) for j in others])
    return out


def numpy_scatter(q, rows, around, offsets, weights_list, times=None):
    """Windows of windows cut from one gather of the rows about each row; with
    ``times``, each residual's weights are the Lagrange weights on its knots' times."""
    n = len(q)
    reach = int(np.max(np.abs(around)) + np.max(np.abs(offsets)))
    index = np.clip(rows[:, None] + np.arange(-reach, reach + 1)[None, :], 0, n - 1)
    block = q[index]
    middle = block[:, reach + around]
    others = block[:, reach + around[:, None] + offsets[None, :]]
    out = []
    with np.errstate(invalid="ignore"):
        signs = np.where(np.einsum("rwk,rwok->rwo", middle, others) < 0, -1.0, 1.0)
        others = others * signs[..., None]
        for w in weights_list:
            if times is None:
                weights = np.broadcast_to(w, others.shape[:3])
            else:
                t = times[index]
                weights = np.array([[lagrange_weights(t[r, reach + a], t[r, reach + a + offsets],
                                                      w) for a in around]
                                    for r in range(len(rows))])
            fit = np.einsum("rwo,rwok->rwk", weights, others)
            out.append(1.482602218505602 * median_of_finite(np.abs(middle - fit)))
    return np.stack(out)


@pytest.mark.parametrize("layout,reach,timed", [("C", 16, False), ("F", 16, False),
                                                ("C", 22, False), ("C", 16, True),
                                                ("F", 22, True)])
def test_local_scatter_is_the_robust_sigma_of_both_predictors_residuals(layout, reach, timed):
    """Random quaternions with sign flips (the other hemisphere), NaN and inf samples,
    rows at both ends of the series (clipped windows), in both memory layouts; 28
    residuals a window (the sorting network) and 40 (the medians by rank); evenly
    spaced, and at jittered times (PX4-like 8/12 ms steps) with Lagrange weights."""
    rng = np.random.default_rng(3)
    n = 400
    q = np.cumsum(rng.normal(0, 0.01, (n, 4)), axis=0) + [1, 0, 0, 0]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[rng.choice(n, 40, replace=False)] *= -1.0
    q[rng.choice(n, 10, replace=False), rng.integers(0, 4, 10)] = np.nan
    q[5, 2] = np.inf
    q[200:240, 1] = np.nan  # a window with no finite residual in one component
    q = np.asfortranarray(q) if layout == "F" else np.ascontiguousarray(q)
    rows = np.array([0, 1, 2, 17, 100, 220, 398, 399])
    around = np.concatenate([np.arange(-reach, -2), np.arange(3, reach + 1)])
    offsets = np.array([-2, -1, 1, 2])
    weights = (restore._LINEAR, restore._CUBIC)
    times = (np.cumsum(np.where(np.arange(n) % 2, 0.012, 0.008)
                       + rng.uniform(0, 0.002, n)) if timed else None)
    got = local_scatter(q, rows, around, offsets, *weights,
                        np.zeros(0) if times is None else times)
    expected = numpy_scatter(q, rows, around, offsets, weights, times)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-15)
    if reach == 16:  # row 220: component 1 has no finite residual in its window
        assert np.isnan(got[:, 5]).any()


@pytest.mark.parametrize("k", [2, 4, 9])
def test_square_sum_is_the_sum_of_the_squared_columns_in_order(k):
    """Bit for bit, with NaN, inf and huge values among them: the sum in the order of
    the columns, as numpy's einsum makes it over the transposed (k, N) stack that the
    screening used before (its earlier figures stay the same to the bit)."""
    from boresight.telemetry.kernels import square_sum

    rng = np.random.default_rng(k)
    sources = [rng.normal(0, 1, 1000) for _ in range(k)]
    sources[0][[3, 7]] = [np.nan, np.inf]
    sources[-1][11] = 1e200
    y = square_sum(tuple(sources))
    stacked = np.stack(sources).T
    with np.errstate(over="ignore", invalid="ignore"):
        in_order = sources[0] * sources[0]
        for column in sources[1:]:
            in_order = in_order + column * column
        np.testing.assert_array_equal(y, in_order)
        np.testing.assert_array_equal(y, np.einsum("ni,ni->n", stacked, stacked))


def searchsorted_neighbours(invalid, rows):
    """The two valid samples on either side of each row by a search of all valid ones."""
    valid_rows = np.flatnonzero(~invalid)
    slots = np.searchsorted(valid_rows, rows)[:, None] + np.array([-2, -1, 0, 1])[None, :]
    present = (slots >= 0) & (slots < len(valid_rows))
    return valid_rows[np.clip(slots, 0, len(valid_rows) - 1)], present


@pytest.mark.parametrize("case", ["sparse", "runs", "ends", "one valid", "non-flagged gaps"])
def test_nearest_valid_finds_what_a_search_of_every_valid_sample_finds(case):
    """Flagged rows alone and in runs, at both ends, with one valid sample in the
    series, and with invalid samples between the rows that are not rows themselves."""
    rng = np.random.default_rng(11)
    n = 500
    invalid = np.zeros(n, dtype=bool)
    if case == "sparse":
        invalid[rng.choice(n, 20, replace=False)] = True
    elif case == "runs":
        for start in (3, 100, 101, 250, 480):
            invalid[start:start + rng.integers(1, 9)] = True
    elif case == "ends":
        invalid[:4] = invalid[-3:] = True
        invalid[rng.choice(n, 10, replace=False)] = True
    elif case == "one valid":
        invalid[:] = True
        invalid[137] = False
    rows = np.flatnonzero(invalid)
    if case == "non-flagged gaps":
        invalid[rng.choice(n, 200, replace=False)] = True
        rows = np.sort(rng.choice(np.flatnonzero(invalid), 60, replace=False))
    from boresight.telemetry.kernels import nearest_valid

    picked, present = nearest_valid(invalid, rows)
    expected_picked, expected_present = searchsorted_neighbours(invalid, rows)
    np.testing.assert_array_equal(present, expected_present)
    np.testing.assert_array_equal(picked, expected_picked)


def test_nearest_valid_with_no_valid_sample_marks_none_present():
    from boresight.telemetry.kernels import nearest_valid

    _, present = nearest_valid(np.ones(10, dtype=bool), np.arange(10))
    assert not present.any()


def test_outside_window_is_the_open_window_of_numpy():
    """NaN and ±inf outside, the window's edges outside (it is open), values within in."""
    from boresight.telemetry.kernels import outside_window

    rng = np.random.default_rng(5)
    y = 1.0 + rng.normal(0, 1e-6, 1000)
    edge = 2.0**-18  # 1 ± edge and their distance to 1 are exact
    y[[3, 7, 11, 20, 21]] = [np.nan, np.inf, -np.inf, 1.0 + edge, 1.0 - edge]
    np.testing.assert_array_equal(outside_window(y, 1.0, edge), ~(np.abs(y - 1.0) < edge))
    assert outside_window(y, 1.0, edge)[[3, 7, 11, 20, 21]].all()
    assert outside_window(y, 1.0, edge).sum() == 5


def runs_neighbours(values, invalid_rows, rows):
    """The nearest usable samples by the runs of the union of invalid and non-finite."""
    bad = np.union1d(invalid_rows, np.flatnonzero(~np.isfinite(values)))
    starts_run = np.r_[True, np.diff(bad) != 1]
    run = np.cumsum(starts_run)[np.searchsorted(bad, rows)] - 1
    return bad[starts_run][run] - 1, bad[np.r_[starts_run[1:], True]][run] + 1


@pytest.mark.parametrize("seed", range(6))
def test_nearest_usable_skips_invalid_and_non_finite_samples(seed):
    """Runs of invalid rows, non-finite samples outside them (NaN, ±inf), both ends."""
    from boresight.telemetry.kernels import nearest_usable

    rng = np.random.default_rng(seed)
    n = 300
    values = rng.normal(size=n)
    values[rng.choice(n, 40, replace=False)] = rng.choice([np.nan, np.inf, -np.inf], 40)
    invalid = np.zeros(n, dtype=bool)
    for start in rng.integers(0, n, 15):
        invalid[start:start + rng.integers(1, 12)] = True
    invalid[[0, n - 1]] = seed % 2 == 0
    invalid_rows = np.flatnonzero(invalid)
    rows = np.sort(rng.choice(invalid_rows, min(25, len(invalid_rows)), replace=False))
    before, after = nearest_usable(values, invalid_rows, rows)
    expected_before, expected_after = runs_neighbours(values, invalid_rows, rows)
    np.testing.assert_array_equal(before, expected_before)
    np.testing.assert_array_equal(after, expected_after)


@pytest.mark.parametrize("values,expected", [
    ([0.0, 1.0, 2.5], True), ([], True), ([3.0], True), ([0.0, 1.0, 1.0], False),
    ([0.0, 2.0, 1.0], False), ([0.0, np.nan, 2.0], False), ([0.0, 1.0, np.inf], False),
    ([-np.inf, 0.0], False), ([np.nan], False)])
def test_strictly_increasing_is_finite_and_rising(values, expected):
    from boresight.telemetry.kernels import strictly_increasing

    values = np.asarray(values, dtype=np.float64)
    assert strictly_increasing(values) is expected
    if len(values) > 1:  # the numpy expression it replaces
        assert expected == bool(np.all(np.isfinite(values)) and np.all(np.diff(values) > 0))


def test_interpolation_without_times_uses_the_sample_index():
    values = np.array([0.0, 9.0, np.nan, 9.0, 4.0])
    rows = np.array([1, 3])
    np.testing.assert_array_equal(restore.interpolate_at(values, None, rows, rows),
                                  restore.interpolate_at(values, np.arange(5.0), rows, rows))
    np.testing.assert_allclose(restore.interpolate_at(values, None, rows, rows), [1.0, 3.0])


def test_cofactor_matched_projects_on_the_numerical_fault_patterns():
    """z_h against the residuals' numerical derivative by each element (the pattern one
    element's fault leaves), on rotations with noise, and its gain for a fault."""
    from scipy.spatial.transform import Rotation

    from boresight.telemetry.functions import dcm_cofactor
    from boresight.telemetry.kernels import cofactor_matched

    rng = np.random.default_rng(4)
    m = Rotation.random(50, random_state=5).as_matrix().reshape(50, 9)
    m += rng.normal(scale=1e-6, size=m.shape)
    r = dcm_cofactor(m.reshape(50, 3, 3))
    step = 1e-6
    slopes = np.empty((50, 9, 9))
    for h in range(9):
        moved = m.copy()
        moved[:, h] += step
        slopes[:, h] = (dcm_cofactor(moved.reshape(50, 3, 3)) - r) / step
    expected = np.einsum("nhk,nk->nh", slopes, r) / np.linalg.norm(slopes, axis=2)
    np.testing.assert_allclose(cofactor_matched(m, r), expected, rtol=1e-4, atol=1e-12)
    faulty = m.copy()
    faulty[:, 4] += 1e-3  # a fault on m22: its z is the fault times √(2 + m22²)
    z = cofactor_matched(faulty, dcm_cofactor(faulty.reshape(50, 3, 3)))
    np.testing.assert_allclose(z[:, 4], 1e-3 * np.sqrt(2 + m[:, 4] ** 2), rtol=1e-2)


def _smooth_reference(y, excluded, i, reach, times):
    """The residual of sample i from the polynomial through its knots, by numpy."""
    left = [j for j in range(i - 1, max(i - reach, 0) - 1, -1) if not excluded[j]][:3]
    right = [j for j in range(i + 1, min(i + reach, len(y) - 1) + 1) if not excluded[j]][:3]
    if left and right:
        knots = left[:2] + right[:2]
    else:
        knots = left if len(left) >= 2 else right if len(right) >= 2 else []
    if len(knots) < 2:
        return np.nan
    offsets = times[knots] - times[i]
    # Lagrange weights at 0: the row that reproduces polynomials of degree < len(knots).
    vandermonde = np.vander(offsets, len(knots), increasing=True).T
    weights = np.linalg.solve(vandermonde, np.eye(len(knots))[0])
    return (y[i] - weights @ y[knots]) / np.sqrt(1.0 + weights @ weights)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("timed", [False, True])
def test_smooth_residuals_are_the_lagrange_residuals_of_numpy(seed, timed):
    rng = np.random.default_rng(seed)
    y = rng.normal(size=300)
    excluded = rng.random(300) < (0.05, 0.3, 0.7)[seed]
    times = np.cumsum(rng.uniform(0.5, 2.0, 300)) if timed else np.arange(300.0)
    given = times if timed else np.zeros(0)
    got = kernels.smooth_residuals(y, excluded, 8, given)
    expected = [_smooth_reference(y, excluded, i, 8, times) for i in range(300)]
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-12)
    line = 0.3 - 2.0 * times  # exact for a line, whatever the knots
    residual = kernels.smooth_residuals(line, excluded, 8, given)
    assert np.isfinite(residual).sum() > 50
    np.testing.assert_allclose(residual[np.isfinite(residual)], 0.0, atol=1e-9)
    cubic = np.polynomial.Polynomial([0.3, -2.0, 0.5, 0.01])(times)
    residual = kernels.smooth_residuals(cubic, np.zeros(300, dtype=np.bool_), 8, given)
    np.testing.assert_allclose(residual[2:-2], 0.0, atol=1e-6)  # four knots: exact


def test_isolated_outliers_rejects_the_fault_not_its_echo():
    y = np.zeros(60)
    y[[20, 21]] = 1.0  # two faults side by side: their outer neighbours echo −1/2
    y[40] = -5.0
    none = np.zeros(60, dtype=np.bool_)
    first = kernels.smooth_residuals(y, none, 8, np.zeros(0))
    flags = kernels.isolated_outliers(y, none, first, np.full(60, 0.1), 8, 8, np.zeros(0))
    np.testing.assert_array_equal(np.flatnonzero(flags), [20, 21, 40])
