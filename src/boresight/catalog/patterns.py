"""A triangle index of the bright list for one size of frame: beyond the paper, the
look-up of a triple's D3 in a few microseconds.

The paper's D3 (:func:`~boresight.solve.join.candidate_triangles`) is a join of
two windows of the pair catalog D7.5.  For a narrow field the frame's brightest
stars are faint (the openstartracker frames' lie among the catalog's 2,000th to
35,000th), the magnitude tiers cannot help, and each window holds thousands of
pairs: tens to hundreds of microseconds a triple.

Star trackers' own databases (tetra3's, for one) answer the same question by a
hash of star patterns.  Here the same is done with the paper's own test:

- the *pattern stars* are the bright-list stars that are among the brightest
  ``per_radius`` within ``radius`` of themselves (:func:`thin_by_brightness`, in
  magnitude order); with the radius half a frame's short side, a frame's brightest
  stars are nearly all pattern stars, and the sky is covered evenly, tens of them
  to a frame, where the bright list holds hundreds in the Milky Way;
- every triangle of pattern stars whose three sides are at most ``max_side`` is
  listed once, its vertices (p, q, r) in the order of its sides |pq| ≥ |pr| ≥ |qr|,
  with the sides, sorted by a key of the sides in bins of ``bin_rad``
  (:func:`build_pattern_index`);
- a frame triple is looked up (:func:`look_up`) in the bins its sides' windows
  (14)-(15) reach, for each order of its vertices its sides allow, and a triangle
  is a candidate when all three sides lie within the windows: D3 restricted to
  pattern stars and to sides up to ``max_side``.

The candidates go to the paper's verification as the join's do; a frame none of
whose triples is found here is searched by the paper's join
(:func:`~boresight.solve.triples.search_triples`).
"""

from dataclasses import dataclass
from functools import cached_property

import numba
import numpy as np

from boresight.catalog.buffers import grown
from boresight.catalog.memory import huge_page_copies
from boresight.catalog.pairs import PairCatalog
from boresight.errors import InputError


@dataclass(frozen=True, eq=False)
class PatternIndex:
    """Triangles of pattern stars sorted by the key of their sides.

    Attributes
    ----------
    keys : numpy.ndarray
        int64, ascending: ``(a·B + b)·B + c`` of the sides' bins (a ≥ b ≥ c the
        sides |pq|, |pr|, |qr| over ``bin_rad``, floored; B = ``bins``).
    stars : numpy.ndarray
        ``(n, 3)`` int32 bright-list rows (p, q, r).
    sides : numpy.ndarray
        ``(n, 3)`` float64 sides |pq|, |pr|, |qr|, radians.
    pattern : numpy.ndarray
        bool per bright-list row: whether it is a pattern star.
    radius_rad, per_radius, max_side_rad, bin_rad :
        How it was made (:func:`build_pattern_index`).
    """

    keys: np.ndarray
    stars: np.ndarray
    sides: np.ndarray
    pattern: np.ndarray
    radius_rad: float
    per_radius: int
    max_side_rad: float
    bin_rad: float

    @property
    def bins(self) -> int:
        """B, the bins a side's key counts in."""
        return int(self.max_side_rad / self.bin_rad) + 2

    def __len__(self) -> int:
        return len(self.keys)

    @cached_property
    def radix(self) -> tuple[np.ndarray, int]:
        """Where the keys of each high part ``key >> shift`` start (int32, one value
        more than the high parts of B³ keys), and the ``shift``: the fewest bits for
        which the table has no more values than the index has keys (at least 1024).
        :func:`look_up` searches a key among the few of its high part: two or three
        cache lines, where a binary search of all the keys read twenty, most of them
        cold for a frame fresh from a camera.  Made when first read (milliseconds)."""
        bins = self.bins
        shift = 0
        while ((bins**3 - 1) >> shift) + 2 > max(len(self.keys), RADIX_LEAST):
            shift += 1
        parts = ((bins**3 - 1) >> shift) + 1
        starts = np.searchsorted(self.keys >> shift, np.arange(parts + 1), side="left")
        # (Where huge pages are, as the index's other arrays: catalog/memory.py.)
        return huge_page_copies((starts.astype(np.int32),))[0], shift

    def arrays(self) -> tuple:
        """What :func:`look_up` takes after the sides and tolerance: the keys, their
        radix table and shift (:attr:`radix`), stars, sides, the bin and B."""
        starts, shift = self.radix
        return self.keys, starts, shift, self.stars, self.sides, self.bin_rad, self.bins


RADIX_LEAST = 1024
"""The fewest values :attr:`PatternIndex.radix` may have."""


def build_pattern_index(pairs: PairCatalog, stars: int, radius_rad: float, per_radius: int,
                        max_side_rad: float, bin_rad: float) -> PatternIndex:
    """The :class:`PatternIndex` of a bright list of ``stars`` rows (sorted by G) and
    its pair catalog (both radii at most the catalog's reach).

    Examples
    --------
    >>> from boresight.catalog.pairs import build_pairs
    >>> from boresight.geometry import unit_vectors
    >>> v = unit_vectors(np.radians([0.0, 1.0, 0.0, 5.0]), np.radians([0.0, 0.0, 1.0, 0.0]))
    >>> index = build_pattern_index(build_pairs(v, np.radians(10)), 4, np.radians(3), 3,
    ...                             np.radians(2), np.radians(0.01))
    >>> index.pattern.tolist(), index.stars.tolist()
    ([True, True, True, True], [[1, 2, 0]])
    """
    if not (0 < radius_rad and 0 < max_side_rad and 0 < bin_rad <= max_side_rad):
        raise InputError(f"pattern index: radius {radius_rad!r}, largest side {max_side_rad!r} "
                         f"and bin {bin_rad!r} (radians) must be positive, the bin at most "
                         "the largest side")
    if per_radius < 1:
        raise InputError(f"pattern index: per_radius={per_radius!r} must be at least 1")
    near = pairs.window(0.0, radius_rad)
    pattern = thin_by_brightness(pairs.first[near], pairs.second[near], stars, per_radius)
    sides = pairs.window(0.0, max_side_rad)
    bins = int(max_side_rad / bin_rad) + 2
    keys, triangles, lengths = pattern_triangles(
        pairs.first[sides], pairs.second[sides], pairs.separation_rad[sides], pattern, stars,
        bin_rad, bins)
    order = np.argsort(keys, kind="stable")
    return PatternIndex(keys[order], np.ascontiguousarray(triangles[order]),
                        np.ascontiguousarray(lengths[order]), pattern, float(radius_rad),
                        int(per_radius), float(max_side_rad), float(bin_rad))


@numba.njit(cache=True, nogil=True)
def thin_by_brightness(first, second, stars, per_radius):
    """Whether each of ``stars`` rows (brightest first) is a pattern star: taken in
    order, a star is one when fewer than ``per_radius`` pattern stars already chosen
    (all brighter) are among its pairs ``first``, ``second`` (those within the
    radius; ``first < second``)."""
    start = np.zeros(stars + 1, dtype=np.int64)
    for k in range(first.shape[0]):
        start[second[k] + 1] += 1  # the fainter star lists its brighter partner
    for n in range(stars):
        start[n + 1] += start[n]
    brighter = np.empty(first.shape[0], dtype=np.int64)
    fill = start[:-1].copy()
    for k in range(first.shape[0]):
        brighter[fill[second[k]]] = first[k]
        fill[second[k]] += 1
    pattern = np.zeros(stars, dtype=np.bool_)
    for n in range(stars):
        chosen = 0
        for j in range(start[n], start[n + 1]):
            chosen += pattern[brighter[j]]
        pattern[n] = chosen < per_radius
    return pattern


@numba.njit(cache=True, nogil=True)
def canonical(a, b, c, sab, sac, sbc):
    """Vertices (p, q, r) of the triangle a, b, c and its sides (|pq|, |pr|, |qr|) in
    the order |pq| ≥ |pr| ≥ |qr| (p the vertex of the two longest sides)."""
    # p: the vertex opposite the shortest side; q: the far end of the longest.
    if sbc <= sab and sbc <= sac:
        p, s1, s2, x, y, opposite = a, sab, sac, b, c, sbc
    elif sac <= sab:
        p, s1, s2, x, y, opposite = b, sab, sbc, a, c, sac
    else:
        p, s1, s2, x, y, opposite = c, sac, sbc, a, b, sab
    if s1 >= s2:
        return p, x, y, s1, s2, opposite
    return p, y, x, s2, s1, opposite


@numba.njit(cache=True, nogil=True)
def side_key(s1, s2, s3, bin_rad, bins):
    """The index key of sides (|pq|, |pr|, |qr|)."""
    return ((int(s1 / bin_rad) * bins) + int(s2 / bin_rad)) * bins + int(s3 / bin_rad)


@numba.njit(cache=True, nogil=True)
def pattern_triangles(first, second, separation, pattern, stars, bin_rad, bins):
    """Every triangle of pattern stars among the pairs given (those up to the largest
    side): keys, vertices (p, q, r) and sides (:func:`canonical`), unsorted."""
    start = np.zeros(stars + 1, dtype=np.int64)
    for k in range(first.shape[0]):
        if pattern[first[k]] and pattern[second[k]]:
            start[first[k] + 1] += 1
    for n in range(stars):
        start[n + 1] += start[n]
    partner = np.empty(start[stars], dtype=np.int64)
    length = np.empty(start[stars])
    fill = start[:-1].copy()
    for k in range(first.shape[0]):
        if pattern[first[k]] and pattern[second[k]]:
            j = fill[first[k]]
            partner[j], length[j] = second[k], separation[k]
            fill[first[k]] += 1
    for n in range(stars):  # each star's fainter partners, ascending
        lo, hi = start[n], start[n + 1]
        order = np.argsort(partner[lo:hi])
        partner[lo:hi] = partner[lo:hi][order]
        length[lo:hi] = length[lo:hi][order]
    size = 1024
    keys = np.empty(size, dtype=np.int64)
    triangles = np.empty((size, 3), dtype=np.int32)
    sides = np.empty((size, 3))
    count = 0
    for a in range(stars):
        for i in range(start[a], start[a + 1]):
            b = partner[i]
            # c > b partnered with both a and b: a merge of the two sorted lists
            j, m = i + 1, start[b]
            while j < start[a + 1] and m < start[b + 1]:
                if partner[j] < partner[m]:
                    j += 1
                elif partner[j] > partner[m]:
                    m += 1
                else:
                    if count == size:
                        size *= 2
                        keys = grown(keys, count, size)
                        triangles = grown(triangles, count, size)
                        sides = grown(sides, count, size)
                    p, q, r, s1, s2, s3 = canonical(a, b, partner[j], length[i], length[j],
                                                    length[m])
                    keys[count] = side_key(s1, s2, s3, bin_rad, bins)
                    triangles[count, 0], triangles[count, 1], triangles[count, 2] = p, q, r
                    sides[count, 0], sides[count, 1], sides[count, 2] = s1, s2, s3
                    count += 1
                    j += 1
                    m += 1
    return keys[:count], triangles[:count], sides[:count]


@numba.njit(cache=True, nogil=True)
def look_up(d01, d02, d12, tolerance, relative, keys, starts, shift, stars, sides, bin_rad,
            bins):
    """The triangles of the index whose sides lie within ``tolerance`` + ``relative``·s
    (inclusive) of a frame triple's sides s = d01, d02, d12 (of its stars i0, i1, i2;
    ``relative`` the focal length's relative uncertainty, 0 for the paper's windows), as
    D3 rows (n0, n1, n2) matched to (i0, i1, i2), int32: for each order (p, q, r) of
    the triple's vertices its sides allow (|pq| ≥ |pr| ≥ |qr|, each pair within the sum
    of their windows), the bins of the three windows, each a range of the sorted keys
    found by binary search among those of its high part (``starts``, ``shift``:
    :attr:`PatternIndex.radix`)."""
    out = np.empty((16, 3), dtype=np.int32)
    count = 0
    for order in range(6):
        # (p, q, r) as positions 0-2 of the triple
        if order == 0:
            p, q, r = 0, 1, 2
        elif order == 1:
            p, q, r = 0, 2, 1
        elif order == 2:
            p, q, r = 1, 0, 2
        elif order == 3:
            p, q, r = 1, 2, 0
        elif order == 4:
            p, q, r = 2, 0, 1
        else:
            p, q, r = 2, 1, 0
        s1 = _side(p, q, d01, d02, d12)
        s2 = _side(p, r, d01, d02, d12)
        s3 = _side(q, r, d01, d02, d12)
        t1, t2, t3 = (tolerance + relative * s1, tolerance + relative * s2,
                      tolerance + relative * s3)
        if s1 < s2 - t1 - t2 or s2 < s3 - t2 - t3 or s1 < s3 - t1 - t3:
            continue
        for b1 in range(int(max(s1 - t1, 0.0) / bin_rad), int((s1 + t1) / bin_rad) + 1):
            for b2 in range(int(max(s2 - t2, 0.0) / bin_rad), int((s2 + t2) / bin_rad) + 1):
                for b3 in range(int(max(s3 - t3, 0.0) / bin_rad),
                                int((s3 + t3) / bin_rad) + 1):
                    if b1 >= bins or b2 >= bins or b3 >= bins:
                        continue
                    key = (b1 * bins + b2) * bins + b3
                    first, last = starts[key >> shift], starts[(key >> shift) + 1]
                    part = keys[first:last]
                    lo = first + np.searchsorted(part, key, side="left")
                    hi = first + np.searchsorted(part, key, side="right")
                    for k in range(lo, hi):
                        if (abs(sides[k, 0] - s1) > t1 or abs(sides[k, 1] - s2) > t2
                                or abs(sides[k, 2] - s3) > t3):
                            continue
                        if count == out.shape[0]:
                            out = grown(out, count, 2 * count)
                        row = np.empty(3, dtype=np.int32)
                        row[p], row[q], row[r] = stars[k, 0], stars[k, 1], stars[k, 2]
                        out[count, 0], out[count, 1], out[count, 2] = row[0], row[1], row[2]
                        count += 1
    return out[:count]


@numba.njit(cache=True, nogil=True)
def _side(a, b, d01, d02, d12):
    """The side between positions a and b (0-2) of a triple."""
    if a + b == 1:
        return d01
    if a + b == 2:
        return d02
    return d12
