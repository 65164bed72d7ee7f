"""Cone search of a star list: every star within an angle of a direction.

The paper's deep list G (§4) is "all stars from the catalog G13 which lie on the
celestial sphere inside the circle with the center pointed by the unit vector
E_C and with the angular diameter W", optionally limited to ``m_G < G_max``.
Cones up to :data:`GRID_MAX_RADIUS_RAD` are answered by a compiled scan of a
:class:`~boresight.catalog.skygrid.SkyGrid` of 1° cells (the identification asks
one for every candidate it verifies: 0.05 ms where the KD-tree's list of rows took
0.3 ms); wider ones by a KD-tree of the unit vectors, by chord length.  Because the
list is sorted by magnitude, the magnitude limit is a cut on the row number.
"""

import numpy as np
from scipy.spatial import cKDTree

from boresight.errors import InputError
from boresight.geometry import chord_from_angle

GRID_CELL_RAD = np.radians(1.0)
"""Band height of the grid that serves cone searches."""

GRID_MAX_RADIUS_RAD = np.radians(30.0)
"""The widest cone the grid serves; wider ones scan most of the sky, where the
KD-tree is as fast."""


class ConeIndex:
    """A KD-tree over unit vectors sorted by magnitude, for cone searches.

    Parameters
    ----------
    vectors : numpy.ndarray
        ``(N, 3)`` unit vectors, rows in order of increasing magnitude.
    magnitudes : numpy.ndarray
        ``(N,)`` magnitudes of the same rows, non-decreasing.

    Examples
    --------
    >>> from boresight.geometry import unit_vectors
    >>> v = unit_vectors(np.radians([10.0, 11.0, 30.0]), 0.0)
    >>> index = ConeIndex(v, np.array([1.0, 2.0, 3.0]))
    >>> index.query(v[0], np.radians(2.0)).tolist()
    [0, 1]
    >>> index.query(v[0], np.radians(2.0), mag_limit=1.5).tolist()
    [0]
    """

    def __init__(self, vectors: np.ndarray, magnitudes: np.ndarray):
        if np.any(np.diff(magnitudes) < 0):
            raise InputError("ConeIndex needs its rows sorted by increasing magnitude")
        self._tree = cKDTree(vectors)
        self._magnitudes = np.asarray(magnitudes, dtype=np.float64)
        self._trees = {}
        self._sky_grid = None

    def query(self, center, radius_rad: float, mag_limit: float | None = None) -> np.ndarray:
        """Return the rows within ``radius_rad`` of ``center``, ascending.

        Parameters
        ----------
        center : array_like
            A direction ``(3,)``; it is normalised here.
        radius_rad : float
            Angular radius in radians, in (0, π]; the boundary is inclusive.
        mag_limit : float, optional
            Keep only stars with magnitude strictly below it.
        """
        return self.query_stars(center, radius_rad, mag_limit)[0]

    def query_stars(self, center, radius_rad: float, mag_limit: float | None = None):
        """:meth:`query`'s rows and their unit vectors ``(N, 3)``."""
        center = _unit(center)
        if not (np.isfinite(radius_rad) and 0.0 < radius_rad <= np.pi):
            raise InputError(f"cone radius {radius_rad!r} rad must lie in (0, π]")
        limit = len(self._magnitudes) if mag_limit is None else self.count_brighter(mag_limit)
        if radius_rad <= GRID_MAX_RADIUS_RAD:
            rows, vectors = self.grid().cone(center, radius_rad, limit)
            return rows.astype(np.intp, copy=False), vectors
        rows = self._tree.query_ball_point(center, float(chord_from_angle(radius_rad)))
        rows = np.asarray(rows, dtype=np.intp)
        rows = rows[rows < limit]
        rows.sort()
        return rows, self._tree.data[rows]

    def grid(self):
        """The :class:`~boresight.catalog.skygrid.SkyGrid` of 1° cells that serves the cone
        searches up to :data:`GRID_MAX_RADIUS_RAD` (made on first use and kept); compiled
        loops search it themselves through
        :meth:`~boresight.catalog.skygrid.SkyGrid.cone_arrays`."""
        if self._sky_grid is None:
            from boresight.catalog.skygrid import SkyGrid  # numba, imported when needed

            self._sky_grid = SkyGrid(self._tree.data, GRID_CELL_RAD)
        return self._sky_grid

    def nearest(self, directions, radius_rad: float, mag_limit: float | None = None):
        """Return, for each direction ``(N, 3)``, the nearest row within ``radius_rad``
        (among the stars brighter than ``mag_limit``), or −1 where there is none.

        A magnitude limit is served by a KD-tree of the stars brighter than it
        (the first rows), built on first use and kept.
        """
        directions = np.atleast_2d(np.asarray(directions, dtype=np.float64))
        tree = self._tree if mag_limit is None else self._brighter_tree(mag_limit)
        if tree is None:
            return np.full(len(directions), -1, dtype=np.intp)
        chord = float(chord_from_angle(radius_rad))
        distance, rows = tree.query(directions, distance_upper_bound=chord)
        return np.where(np.isfinite(distance), rows, -1).astype(np.intp)

    def count_brighter(self, mag_limit: float) -> int:
        """How many rows are brighter than ``mag_limit`` (they are the first ones)."""
        limit = float(mag_limit)
        if limit != limit:  # NaN sorts after every magnitude: it would keep them all
            raise InputError("mag_limit nan must be a G magnitude (or None for no limit)")
        return int(np.searchsorted(self._magnitudes, limit, side="left"))

    def _brighter_tree(self, mag_limit: float):
        count = self.count_brighter(mag_limit)
        if count == len(self._magnitudes):
            return self._tree
        if count not in self._trees:
            if len(self._trees) > 16:
                self._trees.clear()
            self._trees[count] = cKDTree(self._tree.data[:count]) if count else None
        return self._trees[count]


def _unit(center) -> np.ndarray:
    center = np.asarray(center, dtype=np.float64)
    norm = np.linalg.norm(center) if center.shape == (3,) else np.nan
    if not (np.isfinite(norm) and norm > 0):
        raise InputError(f"cone centre {center.tolist()!r} must be a non-zero 3-vector")
    return center / norm
