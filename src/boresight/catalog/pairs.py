"""The paper's pair-distance catalog D7.5 and its range query.

Paper 000, §4: "From the 1st catalog, the catalog of distances (D7.5) between
pairs of stars, in which both stars are brighter than 7.5m in the G-band and the
angular distance between the pairs d < 10° is constructed ... d, n1, n2, m1, m2
(m2 >= m1) ... sorted by increasing d."

Here ``first`` and ``second`` are zero-based rows of the bright list, which is
sorted by G, so ``first < second`` gives the paper's ``m1 <= m2``; the paper's
numbers are ``n1 = first + 1``, ``n2 = second + 1``.  Distances are radians.
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from boresight.errors import InputError
from boresight.geometry import angle_between, chord_from_angle


@dataclass(frozen=True, eq=False)
class PairCatalog:
    """Star pairs sorted by increasing angular separation.

    Attributes
    ----------
    separation_rad : numpy.ndarray
        float64, ascending: the paper's ``d``.
    first, second : numpy.ndarray
        int32 rows of the bright list, ``first < second``.
    """

    separation_rad: np.ndarray
    first: np.ndarray
    second: np.ndarray

    def __len__(self) -> int:
        return len(self.separation_rad)

    def window(self, low_rad: float, high_rad: float) -> slice:
        """Return the slice of pairs with ``low_rad <= d <= high_rad``.

        Two binary searches on the sorted distances: the selection of the
        paper's formulas (14) and (15), ``d_ij − N_σ·Δx < d < d_ij + N_σ·Δx``.
        """
        start = np.searchsorted(self.separation_rad, low_rad, side="left")
        stop = np.searchsorted(self.separation_rad, high_rad, side="right")
        return slice(int(start), int(stop))

    def between(self, low_rad: float, high_rad: float) -> "PairCatalog":
        """Return the pairs with ``low_rad <= d <= high_rad`` (views, no copy)."""
        rows = self.window(low_rad, high_rad)
        return PairCatalog(self.separation_rad[rows], self.first[rows], self.second[rows])

    def among_first(self, count: int) -> "PairCatalog":
        """Return the pairs of the first ``count`` rows only (a copy, still sorted).

        The rows are in order of magnitude and ``first < second``, so these are
        the pairs whose fainter star is among the ``count`` brightest.
        """
        keep = self.second < count
        return PairCatalog(self.separation_rad[keep], self.first[keep], self.second[keep])


@dataclass(frozen=True, eq=False)
class PairTiers:
    """The pairs among the brightest ``counts[k]`` stars, for a series of counts, laid
    out for compiled loops.

    ``counts`` descends from the whole bright list, each the ceiling of the one before
    over ``step``, down to the last that is still at least 3.  Tier 0 is the whole
    pair catalog (``whole``; its separations not copied, its rows in ``whole_first``
    and ``whole_second``); tier k ≥ 1 is rows ``start[k - 1]:start[k]`` of
    ``separation_rad``, ``first`` and ``second``, sorted by separation as the catalog
    is (:meth:`PairCatalog.among_first` of ``counts[k]``).

    The rows here are :func:`row_type`'s: uint16 for a bright list of up to 65,536
    stars (the G < 7.5 list has 36,733), which halves what the joins read.
    """

    counts: np.ndarray
    whole: PairCatalog
    whole_first: np.ndarray
    whole_second: np.ndarray
    start: np.ndarray
    separation_rad: np.ndarray
    first: np.ndarray
    second: np.ndarray

    def arrays(self) -> tuple:
        """What the compiled search takes: the counts, the whole catalog's three arrays,
        then the tiers' starts and arrays."""
        return (self.counts, self.whole.separation_rad, self.whole_first, self.whole_second,
                self.start, self.separation_rad, self.first, self.second)


NARROW_ROWS = 1 << 16
"""A bright list of up to this many stars has its pair tiers' rows in uint16."""


def row_type(stars: int) -> type:
    """The integer type of the pair tiers' rows for a bright list of ``stars``: uint16
    up to NARROW_ROWS, int32 beyond."""
    return np.uint16 if stars <= NARROW_ROWS else np.int32


def pair_tiers(pairs: PairCatalog, stars: int, step: float) -> PairTiers:
    """The :class:`PairTiers` of ``pairs`` (of a bright list of ``stars`` rows) in steps
    of ``step`` (> 1); each tier is cut from the one before, which holds it."""
    if not step > 1:
        raise InputError(f"tier step {step!r} must be above 1")
    counts = [int(stars)]
    while counts[-1] / step >= 3:
        counts.append(int(np.ceil(counts[-1] / step)))
    tiers, previous = [], pairs
    for count in counts[1:]:
        previous = previous.among_first(count)
        tiers.append(previous)
    start = np.cumsum([0] + [len(t) for t in tiers]).astype(np.int64)

    def joined(name, dtype):
        parts = [getattr(t, name) for t in tiers]
        return np.concatenate(parts).astype(dtype) if parts else np.zeros(0, dtype)

    rows = row_type(stars)
    return PairTiers(np.array(counts, dtype=np.int64), pairs, pairs.first.astype(rows),
                     pairs.second.astype(rows), start, joined("separation_rad", np.float64),
                     joined("first", rows), joined("second", rows))


def build_pairs(vectors: np.ndarray, max_separation_rad: float) -> PairCatalog:
    """Return every pair of ``vectors`` closer than ``max_separation_rad``.

    Parameters
    ----------
    vectors : numpy.ndarray
        ``(N, 3)`` unit vectors of the bright list, in list order.
    max_separation_rad : float
        The paper's 10° limit, in radians; must be in (0, π).

    Returns
    -------
    PairCatalog
        Sorted by increasing separation; exactly equal separations (double
        stars with identical positions) come in an arbitrary order.

    Examples
    --------
    >>> from boresight.geometry import unit_vectors
    >>> v = unit_vectors(np.radians([0.0, 1.0, 3.0]), 0.0)
    >>> pairs = build_pairs(v, np.radians(2.5))
    >>> np.degrees(pairs.separation_rad).round(6).tolist(), pairs.first.tolist()
    ([1.0, 2.0], [0, 1])
    """
    if not 0.0 < max_separation_rad < np.pi:
        raise InputError(
            f"max_separation_rad={max_separation_rad!r} must lie in (0, π); "
            "the paper uses 10° = 0.1745 rad"
        )
    if len(vectors) < 2:
        empty = np.empty(0)
        return PairCatalog(empty, empty.astype(np.int32), empty.astype(np.int32))
    tree = cKDTree(vectors)
    # The KD-tree's own radius test is on chord length and inclusive; the exact
    # strict test d < limit is made on the angle below.
    index = tree.query_pairs(float(chord_from_angle(max_separation_rad)) * (1 + 1e-12),
                             output_type="ndarray").astype(np.int32)
    index.sort(axis=1)
    # The angles in blocks, to keep the temporaries of the gathers small.
    separation = np.empty(len(index))
    for start in range(0, len(index), _BLOCK):
        rows = index[start:start + _BLOCK]
        separation[start:start + _BLOCK] = angle_between(vectors[rows[:, 0]], vectors[rows[:, 1]])
    keep = np.flatnonzero(separation < max_separation_rad)
    order = keep[np.argsort(separation[keep])]
    return PairCatalog(
        separation_rad=separation[order],
        first=index[order, 0],
        second=index[order, 1],
    )


_BLOCK = 1 << 19
