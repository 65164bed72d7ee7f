"""Cone search of a star list: every star within an angle of a direction.

The paper's deep list G (§4) is "all stars from the catalog G13 which lie on the
celestial sphere inside the circle with the center pointed by the unit vector
E_C and with the angular diameter W", optionally limited to ``m_G < G_max``.
A KD-tree of unit vectors answers it by chord length; because the list is
sorted by magnitude, the magnitude limit is a cut on the row number.
"""

import numpy as np
from scipy.spatial import cKDTree

from boresight.errors import InputError
from boresight.geometry import chord_from_angle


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
        self._magnitudes = magnitudes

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
        center = _unit(center)
        if not (np.isfinite(radius_rad) and 0.0 < radius_rad <= np.pi):
            raise InputError(f"cone radius {radius_rad!r} rad must lie in (0, π]")
        rows = self._tree.query_ball_point(center, float(chord_from_angle(radius_rad)))
        rows = np.asarray(rows, dtype=np.intp)
        if mag_limit is not None:
            rows = rows[rows < np.searchsorted(self._magnitudes, mag_limit, side="left")]
        rows.sort()
        return rows

    def nearest(self, directions, radius_rad: float, mag_limit: float | None = None):
        """Return, for each direction ``(N, 3)``, the nearest row within ``radius_rad``
        (among the stars brighter than ``mag_limit``), or −1 where there is none.

        With a magnitude limit the nearest star of any magnitude is looked up
        first; where it is too faint the search is repeated among the bright ones.
        """
        directions = np.atleast_2d(np.asarray(directions, dtype=np.float64))
        chord = float(chord_from_angle(radius_rad))
        distance, rows = self._tree.query(directions, distance_upper_bound=chord)
        rows = np.where(np.isfinite(distance), rows, -1).astype(np.intp)
        if mag_limit is not None:
            limit = np.searchsorted(self._magnitudes, mag_limit, side="left")
            for k in np.flatnonzero(rows >= limit):
                near = [r for r in self._tree.query_ball_point(directions[k], chord) if r < limit]
                rows[k] = min(near, key=lambda r: np.linalg.norm(
                    self._tree.data[r] - directions[k])) if near else -1
        return rows


def _unit(center) -> np.ndarray:
    center = np.asarray(center, dtype=np.float64)
    norm = np.linalg.norm(center) if center.shape == (3,) else np.nan
    if not (np.isfinite(norm) and norm > 0):
        raise InputError(f"cone centre {center.tolist()!r} must be a non-zero 3-vector")
    return center / norm
