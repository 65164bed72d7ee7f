"""Compiled loops of the telemetry restoration (numba).

Only what runs per flagged sample and would otherwise build arrays of windows of
windows lives here; each kernel computes exactly what its docstring says, and
``tests/test_telemetry_kernels.py`` checks it against a plain numpy expression of the
same thing.  Compiled on first use and cached beside this file (numba ``cache=True``).
"""

import numba
import numpy as np

from boresight.telemetry.robust import MAD_TO_SIGMA


def _odd_even_merge_network(size: int) -> np.ndarray:
    """Batcher's odd–even merge sorting network for ``size`` (a power of two) values:
    ``(P, 2)`` index pairs (a < b), each putting the smaller value at a."""
    pairs = []

    def merge(low, high, step):
        double = 2 * step
        if double < high - low:
            merge(low, high, double)
            merge(low + step, high, double)
            pairs.extend((i, i + step) for i in range(low + step, high - step, double))
        else:
            pairs.append((low, low + step))

    def sort(low, high):
        if high > low:
            middle = low + (high - low) // 2
            sort(low, middle)
            sort(middle + 1, high)
            merge(low, high, 1)

    sort(0, size - 1)
    return np.array(pairs, dtype=np.int64)


_NETWORK = _odd_even_merge_network(32)
"""Sorts up to 32 values: with the pairs that touch a later index dropped, it sorts
the first ``width`` of them (the others would hold +inf and never move)."""


@numba.njit(cache=True, nogil=True)
def _lagrange(times, centre, offsets, fixed, out):
    """Lagrange weights at ``times[centre]`` on the knots ``times[centre + o]`` for the
    offsets o whose ``fixed`` weight is not 0 (the others 0), into ``out``; False
    (``out`` undefined) where two of those times are not strictly apart."""
    n = offsets.shape[0]
    at = times[centre]
    for i in range(n):
        if fixed[i] == 0.0:
            out[i] = 0.0
            continue
        ti = times[centre + offsets[i]]
        weight = 1.0
        for j in range(n):
            if j == i or fixed[j] == 0.0:
                continue
            tj = times[centre + offsets[j]]
            if not ti != tj:
                return False
            weight *= (at - tj) / (ti - tj)
        out[i] = weight
    return True


@numba.njit(cache=True, nogil=True)
def local_scatter(q, rows, around, offsets, linear, cubic, times):
    """Robust σ, per component, of the leave-one-out residuals of two predictors about
    each of ``rows`` (see :func:`boresight.telemetry.restore.quaternion_prediction`).

    For each row r and each offset a of ``around``, the sample m = q[r + a] is
    predicted from q[r + a + o] for o in ``offsets`` (each turned to m's hemisphere
    when their dot product is negative), with the weights ``linear`` and ``cubic``;
    row indices are clipped to the series.  With ``times`` (one per row of q; empty
    for evenly spaced samples) each predictor's weights are instead the Lagrange
    weights at m's time on the times of the samples it reads (those of non-zero
    weight), so that jittered sampling (PX4's 8 and 12 ms steps) does not pass for
    noise; where two of those times coincide (a window clipped at the series' end)
    the fixed weights stand.  Returns ``(2, len(rows), k)``: 1.4826 ×
    the median of the finite |residual| over the offsets, for each predictor (NaN
    where none is finite).  The medians come from a sorting network run on every
    component at once (up to 32 offsets; by rank beyond).
    """
    n, k = q.shape
    m_rows = rows.shape[0]
    width = around.shape[0]
    n_off = offsets.shape[0]
    out = np.empty((2, m_rows, k))
    values = np.empty((2, width, k))
    counts = np.zeros((2, k), dtype=np.int64)
    network = _NETWORK[_NETWORK[:, 1] < width] if width <= 32 else _NETWORK[:0]
    column = np.empty(width)
    # The samples a row's windows read, copied once into a small contiguous block.
    low = min(around.min() + offsets.min(), 0)
    high = max(around.max() + offsets.max(), 0)
    block = np.empty((high - low + 1, k))
    timed = times.shape[0] > 0
    tblock = np.empty(high - low + 1)
    weights_linear = np.empty(n_off)
    weights_cubic = np.empty(n_off)
    signs = np.empty(n_off)
    for r in range(m_rows):
        for b in range(high - low + 1):
            at = min(max(rows[r] + low + b, 0), n - 1)
            for c in range(k):
                block[b, c] = q[at, c]
            if timed:
                tblock[b] = times[at]
        counts[:, :] = 0
        for w in range(width):
            centre = around[w] - low
            # Each neighbour turned to the middle sample's hemisphere.
            for o in range(n_off):
                dot = 0.0
                for c in range(k):
                    dot += block[centre, c] * block[centre + offsets[o], c]
                signs[o] = -1.0 if dot < 0.0 else 1.0
            if not (timed and _lagrange(tblock, centre, offsets, linear, weights_linear)):
                weights_linear[:] = linear
            if not (timed and _lagrange(tblock, centre, offsets, cubic, weights_cubic)):
                weights_cubic[:] = cubic
            for c in range(k):
                fit_linear = 0.0
                fit_cubic = 0.0
                for o in range(n_off):
                    other = signs[o] * block[centre + offsets[o], c]
                    fit_linear += weights_linear[o] * other
                    fit_cubic += weights_cubic[o] * other
                # A non-finite residual is left out: +inf sorts after every other.
                a = abs(block[centre, c] - fit_linear)
                finite = np.isfinite(a)
                values[0, w, c] = a if finite else np.inf
                counts[0, c] += finite
                b = abs(block[centre, c] - fit_cubic)
                finite = np.isfinite(b)
                values[1, w, c] = b if finite else np.inf
                counts[1, c] += finite
        for which in range(2):
            if width <= 32:
                for p in range(network.shape[0]):
                    first, second = network[p, 0], network[p, 1]
                    for c in range(k):
                        x, y = values[which, first, c], values[which, second, c]
                        values[which, first, c] = min(x, y)
                        values[which, second, c] = max(x, y)
            for c in range(k):
                count = counts[which, c]
                if count == 0:
                    out[which, r, c] = np.nan
                elif width <= 32:
                    middle = 0.5 * (values[which, (count - 1) // 2, c]
                                    + values[which, count // 2, c])
                    out[which, r, c] = MAD_TO_SIGMA * middle
                else:
                    for w in range(width):
                        column[w] = values[which, w, c]
                    out[which, r, c] = MAD_TO_SIGMA * _median(column, width, count)
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def _median(values, width, count):
    """The median of the ``count`` finite ones among the first ``width`` entries of
    ``values`` (the others +inf), each placed by its rank, ties in order: no sort."""
    low, high = (count - 1) // 2, count // 2
    lower = upper = 0.0
    for i in range(width):
        value = values[i]
        rank = 0
        for j in range(width):
            other = values[j]
            rank += (other < value) | ((other == value) & (j < i))
        if rank == low:
            lower = value
        if rank == high:
            upper = value
    return 0.5 * (lower + upper)


@numba.njit(cache=True, nogil=True)
def square_sum(sources):
    """Σ_k sources[k]² of each sample of the tuple of equal-length 1-D arrays
    ``sources``, in one pass over them and without stacking them (the sum in the order
    of the tuple, as numpy's einsum over the stacked arguments makes it)."""
    k = len(sources)
    n = sources[0].shape[0]
    y = np.empty(n)
    for i in range(n):
        total = 0.0
        for j in range(k):
            value = sources[j][i]
            total += value * value
        y[i] = total
    return y


@numba.njit(cache=True, nogil=True)
def nearest_valid(invalid, rows):
    """The two nearest samples before and the two nearest at or after each of the sorted
    ``rows`` that ``invalid`` (bool ``(N,)``) does not mark: ``(M, 4)`` indices in
    time order and whether each exists.

    A missing one is filled as ``np.searchsorted`` over the valid indices, clipped to
    their range, would give it: the nearest one that exists on its side, else the
    nearest on the other side.  Every row must itself be invalid; each run of invalid
    samples between two rows is walked once, so the work is O(len(rows)) plus the
    invalid samples between rows, not O(N).  With no valid sample at all every
    ``present`` is False.
    """
    n = invalid.shape[0]
    m = rows.shape[0]
    picked = np.zeros((m, 4), dtype=np.int64)
    present = np.zeros((m, 4), dtype=np.bool_)
    before = np.full((m, 2), -1, dtype=np.int64)  # nearest first
    after = np.full((m, 2), -1, dtype=np.int64)
    for i in range(m):
        found = 0
        j = rows[i] - 1
        stop = rows[i - 1] if i > 0 else -1
        while found < 2 and j > stop:
            if not invalid[j]:
                before[i, found] = j
                found += 1
            j -= 1
        if found < 2 and i > 0:  # the rest are the previous row's own
            for f in range(2 - found):
                before[i, found + f] = before[i - 1, f]
    for i in range(m - 1, -1, -1):
        found = 0
        j = rows[i] + 1
        stop = rows[i + 1] if i < m - 1 else n
        while found < 2 and j < stop:
            if not invalid[j]:
                after[i, found] = j
                found += 1
            j += 1
        if found < 2 and i < m - 1:
            for f in range(2 - found):
                after[i, found + f] = after[i + 1, f]
    for i in range(m):
        b1, b2, a1, a2 = before[i, 0], before[i, 1], after[i, 0], after[i, 1]
        present[i, 0], present[i, 1] = b2 >= 0, b1 >= 0
        present[i, 2], present[i, 3] = a1 >= 0, a2 >= 0
        # Clipped as searchsorted's slots would be: towards the series' first and last
        # valid sample (none at all: 0, never read).
        first = b2 if b2 >= 0 else (b1 if b1 >= 0 else max(a1, 0))
        last = a2 if a2 >= 0 else (a1 if a1 >= 0 else max(b1, 0))
        picked[i, 0] = first
        picked[i, 1] = b1 if b1 >= 0 else first
        picked[i, 2] = a1 if a1 >= 0 else last
        picked[i, 3] = last
    return picked, present


@numba.njit(cache=True, nogil=True)
def outside_window(y, reference, delta):
    """``~(|y − reference| < delta)`` of each sample of 1-D ``y`` in one pass, without
    the residual array (NaN is outside)."""
    n = y.shape[0]
    flags = np.empty(n, dtype=np.bool_)
    for i in range(n):
        flags[i] = not (abs(y[i] - reference) < delta)
    return flags


@numba.njit(cache=True, nogil=True)
def nearest_usable(values, invalid_rows, rows):
    """For each of the sorted ``rows`` (each one in the sorted ``invalid_rows``), the
    nearest sample before it and after it that is neither in ``invalid_rows`` nor
    non-finite: ``(before, after)``, −1 and N where there is none.

    Each row's walk stops at the previous (next) row, whose answer it then takes, so
    the work is O(len(invalid_rows)) and no pass over ``values`` is made.
    """
    n = values.shape[0]
    m = rows.shape[0]
    before = np.empty(m, dtype=np.int64)
    after = np.empty(m, dtype=np.int64)
    p = 0
    for i in range(m):
        while invalid_rows[p] < rows[i]:
            p += 1
        j, q = rows[i] - 1, p - 1  # q: the last invalid row at or before j
        stop = rows[i - 1] if i > 0 else -1
        while j > stop:
            if q >= 0 and invalid_rows[q] == j:
                q -= 1
            elif np.isfinite(values[j]):
                break
            j -= 1
        before[i] = j if j > stop else (before[i - 1] if i > 0 else -1)
    p = invalid_rows.shape[0] - 1
    for i in range(m - 1, -1, -1):
        while invalid_rows[p] > rows[i]:
            p -= 1
        j, q = rows[i] + 1, p + 1
        stop = rows[i + 1] if i < m - 1 else n
        while j < stop:
            if q < invalid_rows.shape[0] and invalid_rows[q] == j:
                q += 1
            elif np.isfinite(values[j]):
                break
            j += 1
        after[i] = j if j < stop else (after[i + 1] if i < m - 1 else n)
    return before, after


@numba.njit(cache=True, nogil=True)
def strictly_increasing(values):
    """Whether every value is finite and larger than the one before, in one pass."""
    for i in range(values.shape[0]):
        if not np.isfinite(values[i]) or (i > 0 and not values[i] > values[i - 1]):
            return False
    return True


@numba.njit(cache=True, nogil=True)
def cofactor_matched(m, residual):
    """For each sample and each element h = 3·i + j of its matrix ``m`` ``(N, 9)``, the
    cofactor residuals ``residual`` ``(N, 9)`` (:func:`~boresight.telemetry.functions.
    dcm_cofactor`) projected on the pattern a fault on m_ij alone leaves in them:
    ``z_h = (s_h · r) / |s_h|``, with ``s_h = ∂r/∂m_ij``.

    A fault δ on m_ij moves r_ij by δ (its cofactor does not contain it) and each r_kl
    with k ≠ i, l ≠ j by −δ·∂C_kl/∂m_ij = ∓δ·m of the minor's other corner; nothing
    else.  So z_h is the matched filter for that fault: |s_h| = √(1 + Σ m²) ≥ √2 for
    a rotation, its signal δ·|s_h| against one residual's noise.
    """
    n = m.shape[0]
    z = np.empty((n, 9))
    for s in range(n):
        for i in range(3):
            for j in range(3):
                total = residual[s, 3 * i + j]
                norm = 1.0
                for k in range(3):
                    if k == i:
                        continue
                    k1, k2 = (k + 1) % 3, (k + 2) % 3
                    for c in range(3):
                        if c == j:
                            continue
                        c1, c2 = (c + 1) % 3, (c + 2) % 3
                        # C_kc = m[k1,c1]·m[k2,c2] − m[k1,c2]·m[k2,c1] (cyclic: sign built in)
                        other_row = k2 if i == k1 else k1
                        other_column = c2 if j == c1 else c1
                        sign = 1.0 if (i == k1) == (j == c1) else -1.0
                        slope = -sign * m[s, 3 * other_row + other_column]  # ∂r_kc/∂m_ij
                        total += slope * residual[s, 3 * k + c]
                        norm += slope * slope
                z[s, 3 * i + j] = total / np.sqrt(norm)
    return z


@numba.njit(cache=True, nogil=True, inline="always")
def _smooth_residual(y, excluded, i, reach, near, knots, times):
    """``(y_i − P(t_i)) / √(1 + Σw²)`` for sample i (see :func:`smooth_residuals`), or
    NaN when fewer than two knots are within ``reach``.  ``near`` (6,) and ``knots``
    (4,) are int64 scratch; ``times`` empty for the sample index."""
    n = y.shape[0]
    left = 0
    j = i - 1
    while j >= 0 and j >= i - reach and left < 3:
        if not excluded[j]:
            near[left] = j
            left += 1
        j -= 1
    right = 0
    j = i + 1
    while j < n and j <= i + reach and right < 3:
        if not excluded[j]:
            near[3 + right] = j
            right += 1
        j += 1
    count = 0
    if left > 0 and right > 0:  # up to two on either side: interpolation
        for k in range(min(left, 2)):
            knots[count] = near[k]
            count += 1
        for k in range(min(right, 2)):
            knots[count] = near[3 + k]
            count += 1
    elif left >= 2:  # none on one side (an end): the nearest three, extrapolated
        for k in range(left):
            knots[count] = near[k]
            count += 1
    elif right >= 2:
        for k in range(right):
            knots[count] = near[3 + k]
            count += 1
    if count < 2:
        return np.nan
    prediction = 0.0
    variance = 1.0
    timed = times.shape[0] > 0
    for a in range(count):
        da = times[knots[a]] - times[i] if timed else float(knots[a] - i)
        w = 1.0
        for b in range(count):
            if b != a:
                db = times[knots[b]] - times[i] if timed else float(knots[b] - i)
                w *= -db / (da - db)
        prediction += w * y[knots[a]]
        variance += w * w
    return (y[i] - prediction) / np.sqrt(variance)


@numba.njit(cache=True, nogil=True)
def smooth_residuals(y, excluded, reach, times):
    """Each sample's standardised residual from the polynomial through its neighbours.

    For sample i the knots are the nearest samples not ``excluded`` within
    ``reach`` on either side: two on each side (the cubic through four; fewer
    where a side has only one), or, at an end with none on one side, the nearest
    three on the other (a quadratic, extrapolated).  The residual y_i − P(i) is
    divided by √(1 + Σw²), w the Lagrange weights at i, so that it has the noise σ
    of one sample whatever the knots (√(1 + 34/36) = 1.39 for the centred cubic);
    NaN where fewer than two knots are in reach.  The polynomial is Lagrange's on
    the samples' ``times`` (strictly increasing float64), or on their index when
    ``times`` is empty.  ``y`` float64 (N,), whose non-finite samples must be
    ``excluded``; ``excluded`` bool (N,).
    """
    n = y.shape[0]
    out = np.empty(n)
    near = np.empty(6, dtype=np.int64)
    knots = np.empty(4, dtype=np.int64)
    for i in range(n):
        out[i] = _smooth_residual(y, excluded, i, reach, near, knots, times)
    return out


@numba.njit(cache=True, nogil=True)
def isolated_outliers(y, excluded, residual, threshold, reach, passes, times):
    """The samples the smooth filter rejects, given its threshold at each sample.

    The first pass takes ``residual``, those of :func:`smooth_residuals` with only
    the ``excluded`` samples left out (made by the caller, which also sets the
    threshold from them; not modified).  A spike of e
    leaves e/1.39 at its own sample but also −0.48·e at either neighbour and
    0.12·e two away, so of the samples beyond ``threshold`` only those that are
    the largest of the candidates within two samples (the earlier on a tie) are
    rejected.  Each further pass, up to ``passes``, leaves the rejected samples
    out of the knots and takes again the residuals of the candidates within
    ``reach`` of them: a neighbour that was only the spike's echo falls below the
    threshold, a second fault beside the first stays above it and is rejected in
    its turn.  Only first-pass candidates are ever rejected, so a genuine step,
    whose echo would follow the rejections outwards, costs at most the four
    samples about it.  Two faults side by side leave their largest echoes on
    their outer neighbours (−e/2 there against e/3 of their own, for two equal
    spikes), which are rejected first; so at the end each rejected sample is
    judged once more from knots without the other rejected ones, and kept valid
    if it is within its threshold there (sweeps repeated, up to ``passes``, while
    that changes anything).  ``times`` as for :func:`smooth_residuals`.
    """
    n = y.shape[0]
    left_out = excluded.copy()
    residual = residual.copy()
    candidate = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        candidate[i] = (not excluded[i]) and abs(residual[i]) > threshold[i]
    rejected = np.zeros(n, dtype=np.bool_)
    new = np.zeros(n, dtype=np.bool_)
    near = np.empty(6, dtype=np.int64)
    knots = np.empty(4, dtype=np.int64)
    for _ in range(passes):
        found = False
        for i in range(n):
            new[i] = False
            if not candidate[i]:
                continue
            size = abs(residual[i])
            largest = True
            for j in range(max(i - 2, 0), min(i + 3, n)):
                if j != i and candidate[j]:
                    other = abs(residual[j])
                    if other > size or (other == size and j < i):
                        largest = False
            new[i] = largest
            found = found or largest
        if not found:
            break
        for i in range(n):
            if new[i]:
                rejected[i] = True
                candidate[i] = False
                left_out[i] = True
        for i in range(n):
            if not candidate[i]:
                continue
            for j in range(max(i - reach, 0), min(i + reach + 1, n)):
                if new[j]:
                    residual[i] = _smooth_residual(y, left_out, i, reach, near, knots, times)
                    candidate[i] = abs(residual[i]) > threshold[i]
                    break
    for _ in range(passes):  # echoes of two faults side by side, rejected before them
        changed = False
        for i in range(n):
            if rejected[i]:
                left_out[i] = False
                if abs(_smooth_residual(y, left_out, i, reach, near, knots,
                                        times)) <= threshold[i]:
                    rejected[i] = False
                    changed = True
                else:
                    left_out[i] = True
        if not changed:
            break
    return rejected
