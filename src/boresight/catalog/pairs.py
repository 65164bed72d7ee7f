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
