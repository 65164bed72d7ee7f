"""Compiled loop of identification (numba): the join of the paper's lists D1, D2 and D12.

``tests/test_solve_kernels.py`` checks it against the lists built literally, as the
paper describes them, in numpy.
"""

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def candidate_triangles(first1, second1, first2, second2, vectors, cos_low, cos_high,
                        head, chain, limit):
    """The paper's D3: catalog triangles (n0, n1, n2) whose three sides match.

    ``first1, second1`` are the catalog pairs whose separation matches d01
    (the list D1), ``first2, second2`` those matching d02 (D2); each pair counts in
    both orders.  D01 is their join on the first star n0: every (n0, n1) of D1
    with every (n0, n2) of D2.  A triple survives into D3 when (n1, n2) is in
    D12, the pairs matching d12, i.e. when the catalog separation of n1 and n2
    lies in the window (15): ``cos_low <= e_n1 · e_n2 <= cos_high`` (the pair
    catalog holds every pair closer than its maximum, so looking the
    separation up and computing it are the same test).

    ``head`` (int32, one per catalog star, all −1) and ``chain`` (int32, at least
    2·len(first1)) are scratch; ``head`` is left all −1 again.  At most ``limit``
    triangles are returned, as an ``(n, 3)`` int32 array.
    """
    size1 = first1.shape[0]
    for k in range(size1):  # D1 in both orders, chained by its first star
        a = first1[k]
        chain[2 * k] = head[a]
        head[a] = 2 * k
        b = second1[k]
        chain[2 * k + 1] = head[b]
        head[b] = 2 * k + 1
    out = np.empty((min(limit, 1024), 3), dtype=np.int32)
    count = 0
    for k in range(2 * first2.shape[0]):  # D2 in both orders
        if k % 2 == 0:
            n0, n2 = first2[k // 2], second2[k // 2]
        else:
            n0, n2 = second2[k // 2], first2[k // 2]
        entry = head[n0]
        while entry >= 0:
            pair = entry // 2
            n1 = second1[pair] if entry % 2 == 0 else first1[pair]
            entry = chain[entry]
            if n1 == n2:
                continue
            dot = (vectors[n1, 0] * vectors[n2, 0] + vectors[n1, 1] * vectors[n2, 1]
                   + vectors[n1, 2] * vectors[n2, 2])
            if cos_low <= dot <= cos_high:
                if count == out.shape[0]:
                    if count >= limit:
                        break
                    grown = np.empty((min(2 * count, limit), 3), dtype=np.int32)
                    grown[:count] = out
                    out = grown
                out[count, 0], out[count, 1], out[count, 2] = n0, n1, n2
                count += 1
        if count >= limit:
            break
    for k in range(size1):
        head[first1[k]] = -1
        head[second1[k]] = -1
    return out[:count]


@numba.njit(cache=True, nogil=True)
def neighbours_within(t_xy, g_xy, g_by_x, radius):
    """Every pair of a frame star t and a predicted star g closer than ``radius``.

    ``g_by_x`` is ``argsort(g_xy[:, 0])``: each t looks only at the g whose x lies
    within ``radius`` of its own (two binary searches), so the cost is
    O((n_t + n_g)·log n_g + pairs) rather than n_t·n_g.  The distance test is
    strict (``d < radius``), as the paper's ΔR window (20).

    Returns
    -------
    per_t, per_g : int64 arrays
        How many partners each t and each g has.
    nearest_g, nearest_t : int64 arrays
        The nearest partner's index, −1 where there is none.
    distance_t : float64 array
        The distance of each t to its nearest g (inf where none).
    brightest_g : int64 array
        The smallest g index among each t's partners (g sorted brightest first:
        the brightest), −1 where none.
    """
    n_t, n_g = t_xy.shape[0], g_xy.shape[0]
    per_t = np.zeros(n_t, dtype=np.int64)
    per_g = np.zeros(n_g, dtype=np.int64)
    nearest_g = np.full(n_t, -1, dtype=np.int64)
    nearest_t = np.full(n_g, -1, dtype=np.int64)
    distance_t = np.full(n_t, np.inf)
    distance_g = np.full(n_g, np.inf)
    brightest_g = np.full(n_t, -1, dtype=np.int64)
    sorted_x = np.empty(n_g)
    for j in range(n_g):
        sorted_x[j] = g_xy[g_by_x[j], 0]
    for i in range(n_t):
        tx, ty = t_xy[i, 0], t_xy[i, 1]
        start = np.searchsorted(sorted_x, tx - radius)
        for j in range(start, n_g):
            if sorted_x[j] > tx + radius:
                break
            g = g_by_x[j]
            dx, dy = g_xy[g, 0] - tx, g_xy[g, 1] - ty
            d = np.sqrt(dx * dx + dy * dy)
            if d < radius:
                per_t[i] += 1
                per_g[g] += 1
                if d < distance_t[i]:
                    distance_t[i] = d
                    nearest_g[i] = g
                if d < distance_g[g]:
                    distance_g[g] = d
                    nearest_t[g] = i
                if brightest_g[i] < 0 or g < brightest_g[i]:
                    brightest_g[i] = g
    return per_t, per_g, nearest_g, nearest_t, distance_t, brightest_g
