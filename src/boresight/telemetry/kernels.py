"""Compiled loops of the telemetry restoration (numba).

Only what runs per flagged sample and would otherwise build arrays of windows of
windows lives here; each kernel computes exactly what its docstring says, and
``tests/test_telemetry_kernels.py`` checks it against a plain numpy expression of the
same thing.  Compiled on first use and cached beside this file (numba ``cache=True``).
"""

import numba
import numpy as np

from boresight.telemetry.rules import MAD_TO_SIGMA


@numba.njit(cache=True, nogil=True)
def local_scatter(q, rows, around, offsets, linear, cubic):
    """Robust σ, per component, of the leave-one-out residuals of two predictors about
    each of ``rows`` (see :func:`boresight.telemetry.restore.quaternion_prediction`).

    For each row r and each offset a of ``around``, the sample m = q[r + a] is
    predicted from q[r + a + o] for o in ``offsets`` (each turned to m's hemisphere
    when their dot product is negative), with the weights ``linear`` and ``cubic``;
    row indices are clipped to the series.  Returns ``(2, len(rows), k)``: 1.4826 ×
    the median of the finite |residual| over the offsets, for each predictor (NaN
    where none is finite).
    """
    n, k = q.shape
    m_rows = rows.shape[0]
    width = around.shape[0]
    n_off = offsets.shape[0]
    out = np.empty((2, m_rows, k))
    values = np.empty((2, k, width))
    counts = np.zeros((2, k), dtype=np.int64)
    middle = np.empty(k)
    other = np.empty(k)
    fit_linear = np.empty(k)
    fit_cubic = np.empty(k)
    for r in range(m_rows):
        counts[:, :] = 0
        for w in range(width):
            centre = min(max(rows[r] + around[w], 0), n - 1)
            for c in range(k):
                middle[c] = q[centre, c]
            fit_linear[:] = 0.0
            fit_cubic[:] = 0.0
            for o in range(n_off):
                at = min(max(rows[r] + around[w] + offsets[o], 0), n - 1)
                dot = 0.0
                for c in range(k):
                    other[c] = q[at, c]
                    dot += middle[c] * other[c]
                sign = -1.0 if dot < 0.0 else 1.0
                for c in range(k):
                    fit_linear[c] += linear[o] * (sign * other[c])
                    fit_cubic[c] += cubic[o] * (sign * other[c])
            for c in range(k):
                a = abs(middle[c] - fit_linear[c])
                if np.isfinite(a):
                    values[0, c, counts[0, c]] = a
                    counts[0, c] += 1
                b = abs(middle[c] - fit_cubic[c])
                if np.isfinite(b):
                    values[1, c, counts[1, c]] = b
                    counts[1, c] += 1
        for which in range(2):
            for c in range(k):
                count = counts[which, c]
                if count == 0:
                    out[which, r, c] = np.nan
                    continue
                ordered = values[which, c]
                _insertion_sort(ordered, count)
                middle_value = 0.5 * (ordered[(count - 1) // 2] + ordered[count // 2])
                out[which, r, c] = MAD_TO_SIGMA * middle_value
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def _insertion_sort(values, count):
    """Sort the first ``count`` entries of ``values`` in place (a few tens: no
    allocation, as np.sort would make for each)."""
    for a in range(1, count):
        value = values[a]
        at = a
        while at > 0 and values[at - 1] > value:
            values[at] = values[at - 1]
            at -= 1
        values[at] = value


@numba.njit(cache=True, nogil=True)
def gather_square_sum(sources, out):
    """Copy the 1-D arrays of the tuple ``sources`` into the rows of ``out`` ``(k, N)``
    and return Σ_k out[k]² of each sample, in one pass over the samples (the sum in
    the order of the rows, as numpy's einsum over the same arguments makes it)."""
    k = len(sources)
    n = out.shape[1]
    y = np.empty(n)
    for i in range(n):
        total = 0.0
        for j in range(k):
            value = sources[j][i]
            out[j, i] = value
            total += value * value
        y[i] = total
    return y
