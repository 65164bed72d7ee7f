"""The paper's join of the lists D1, D2 and D12 into D3 (paper 000 §4, (14)-(15)),
compiled (numba): :func:`candidate_triangles`.

``tests/test_solve.py`` checks it against the lists built literally, as the paper
describes them, and their order.
"""

import numba
import numpy as np

from boresight.catalog.buffers import grown

IN_D1, FIRST_IN_D2, MAY_BE_N2, SECOND_IN_D2, MAY_BE_N1 = 1, 2, 4, 8, 16
"""The marks :func:`candidate_triangles` puts on a star (bits 0 to 4, which the
branch-free passes shift down to): it is in a pair of D1; it is the first star of a D2
pair that survives; it is in a pair of D12 with a star in D1 (so it may be n2); it is
the second star of a D2 pair that survives; it is in a pair of D12 with such a second
star (so it may be n1)."""


@numba.njit(cache=True, nogil=True)
def _marked(first1, second1, first12, second12, n_stars):
    """One byte a star: IN_D1 where it is in a pair of D1, and MAY_BE_N2 where it is in
    a pair of D12 whose other star is IN_D1 (n2 of a triangle is: its D12 pair is with
    n1, which is in D1)."""
    marks = np.zeros(n_stars, dtype=np.uint8)
    for k in range(first1.shape[0]):
        marks[first1[k]] |= IN_D1
        marks[second1[k]] |= IN_D1
    for k in range(first12.shape[0]):
        a, b = first12[k], second12[k]
        mark_a, mark_b = marks[a], marks[b]
        marks[a] = mark_a | ((mark_b & IN_D1) << 2)
        marks[b] = mark_b | ((mark_a & IN_D1) << 2)
    return marks


@numba.njit(cache=True, nogil=True)
def _surviving(first, second, marks, own, other):
    """The entries 2k + orientation of a list's pairs ((first, second) of row k for 0,
    the other way for 1) whose own star (the first of the entry) has the mark bit
    ``own`` and whose other star the bit ``other``: D2's with n0 IN_D1 and n2 MAY_BE_N2
    (bits 0 and 2), D1's with n0 FIRST_IN_D2 and n1 MAY_BE_N1 (bits 1 and 4).  In two
    runs, each ascending: the entries of orientation 0, then those of orientation 1.

    Branch-free: whether an entry survives is a coin toss that a branch would
    mispredict half the time (it had cost more than the rest of the join).  Each
    orientation has its own count, so that an entry's place waits on one addition, not
    two."""
    size = first.shape[0]
    entries = np.empty(2 * size, dtype=np.int32)
    s0, s1 = 0, size
    for k in range(size):
        # (ints: in numba's pure Python mode a uint8 would make the counts uint8 too)
        mark_a, mark_b = int(marks[first[k]]), int(marks[second[k]])
        entries[s0] = 2 * k
        s0 += (mark_a >> own) & (mark_b >> other) & 1
        entries[s1] = 2 * k + 1
        s1 += (mark_b >> own) & (mark_a >> other) & 1
    for j in range(size, s1):  # the second run after the first (forward: it only moves down)
        entries[s0 + j - size] = entries[j]
    return entries[:s0 + s1 - size]


@numba.njit(cache=True, nogil=True)
def _marked_n1(first12, second12, marks):
    """MAY_BE_N1 on the stars in a pair of D12 whose other star is SECOND_IN_D2."""
    for k in range(first12.shape[0]):
        a, b = first12[k], second12[k]
        mark_a, mark_b = marks[a], marks[b]
        marks[a] = mark_a | ((mark_b & SECOND_IN_D2) << 1)
        marks[b] = mark_b | ((mark_a & SECOND_IN_D2) << 1)


@numba.njit(cache=True, nogil=True)
def _hashed(entry, first2, second2, vectors, marks):
    """The surviving D2 entries (:func:`_surviving`) grouped in buckets by n0's low
    bits (CSR): at least twice as many buckets as entries, so a bucket holds less than
    one on average, and a table small enough to stay in the cache, where one slot a
    catalog star did not.  Marks their n0 FIRST_IN_D2 and their n2 SECOND_IN_D2.
    Returns the bucket mask, the starts, and n0, n2, the D2 entry and n2's vector."""
    m = entry.shape[0]
    buckets = 256
    while buckets < 2 * m and buckets < 65536:
        buckets *= 2
    hashing = buckets - 1
    n0 = np.empty(m, dtype=first2.dtype)
    n2 = np.empty(m, dtype=first2.dtype)
    start = np.zeros(buckets + 1, dtype=np.int32)
    for j in range(m):
        k, orientation = entry[j] >> 1, entry[j] & 1
        a, b = (first2[k], second2[k]) if orientation == 0 else (second2[k], first2[k])
        n0[j], n2[j] = a, b
        start[(a & hashing) + 1] += 1
        marks[a] |= FIRST_IN_D2
        marks[b] |= SECOND_IN_D2
    for b in range(buckets):
        start[b + 1] += start[b]
    fill = start[:-1].copy()
    own = np.empty(m, dtype=n0.dtype)
    other = np.empty(m, dtype=n0.dtype)
    entries = np.empty(m, dtype=np.int32)
    near = np.empty((m, 3))
    for j in range(m):
        i = fill[n0[j] & hashing]
        fill[n0[j] & hashing] += 1
        own[i], other[i], entries[i] = n0[j], n2[j], entry[j]
        c = n2[j]
        near[i, 0], near[i, 1], near[i, 2] = vectors[c, 0], vectors[c, 1], vectors[c, 2]
    return hashing, start, own, other, entries, near


@numba.njit(cache=True, nogil=True)
def candidate_triangles(first1, second1, first2, second2, first12, second12, vectors,
                        cos_low, cos_high, limit):
    """The paper's D3: catalog triangles (n0, n1, n2) whose three sides match.

    ``first1, second1`` are the catalog pairs whose separation matches d01
    (the list D1), ``first2, second2`` those matching d02 (D2); each pair counts in
    both orders.  D01 is their join on the first star n0: every (n0, n1) of D1
    with every (n0, n2) of D2.  A triple survives into D3 when (n1, n2) is in
    D12, the pairs matching d12, i.e. when the catalog separation of n1 and n2
    lies in the window (15): ``cos_low <= e_n1 · e_n2 <= cos_high`` (the pair
    catalog holds every pair closer than its maximum, so looking the
    separation up and computing it are the same test).

    ``first12, second12`` are the pairs of D12's window, or of any list holding them
    (a window widened by a hair, say).  Only entries that can be in a triangle are
    joined, by marks on the stars (one byte a star, which stays in the cache): n0 must
    be in D1; n2 in a D12 pair with a star of D1 (n1 is); the D2 entries (n0, n2) that
    pass are hashed by n0, and mark their n2; n1 must be in a D12 pair with such an n2,
    and n0 the first star of a D2 entry that passed.  On img1's first triple of the
    openstartracker frames (windows of 9,751 pairs, 19,502 entries each) 25 % of D2's
    entries pass and 11 % of D1's (42 % and 26 % with the stars' membership of D1 and
    D12 alone, until session 20).  The side n1–n2 is then tested by the dot product
    above.

    At most ``limit`` triangles are returned, as an ``(n, 3)`` int32 array, in order of
    n0, then of the D2 entry (2k + orientation), then of the D1 entry.
    """
    marks = _marked(first1, second1, first12, second12, vectors.shape[0])
    hashing, start, own, other, entries, near = _hashed(
        _surviving(first2, second2, marks, 0, 2), first2, second2, vectors, marks)
    _marked_n1(first12, second12, marks)
    out = np.empty((1024, 3), dtype=np.int32)
    key = np.empty(1024, dtype=np.int64)
    made_by = np.empty(1024, dtype=np.int32)
    count = 0
    for entry in _surviving(first1, second1, marks, 1, 4):
        k, orientation = entry >> 1, entry & 1
        n0 = first1[k] if orientation == 0 else second1[k]
        n1 = second1[k] if orientation == 0 else first1[k]
        x, y, z = vectors[n1, 0], vectors[n1, 1], vectors[n1, 2]
        bucket = n0 & hashing
        for i in range(start[bucket], start[bucket + 1]):
            if own[i] != n0:
                continue
            dot = near[i, 0] * x + near[i, 1] * y + near[i, 2] * z
            if dot < cos_low or dot > cos_high or n1 == other[i]:
                continue
            if count == out.shape[0]:
                out = grown(out, count, 2 * count)
                key = grown(key, count, 2 * count)
                made_by = grown(made_by, count, 2 * count)
            out[count, 0], out[count, 1], out[count, 2] = n0, n1, other[i]
            key[count] = (np.int64(n0) << 32) | entries[i]  # n0, then the D2 entry
            made_by[count] = entry
            count += 1
    # Ordered by n0, then by the D2 entry, then by the D1 entry: made in the order of
    # the D1 entries' two runs (_surviving), so a stable sort on the D1 entry, then one
    # on (n0, D2 entry) does it (n0 and an entry < 2^31).
    by_d1 = np.argsort(made_by[:count], kind="mergesort")
    order = by_d1[np.argsort(key[:count][by_d1], kind="mergesort")]
    return out[order[:limit]]
