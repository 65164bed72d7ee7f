"""A sky grid whose cells list every star near them: a look-up reads one cell.

The quick test of identification (:func:`~boresight.solve.kernels.screen_candidates`)
asks, for tens of thousands of candidate attitudes, whether a catalog star lies
within ΔR of a few predicted directions.  On a :class:`~boresight.catalog.skygrid.SkyGrid`
a look-up finds the cells its cap reaches, one to four, and reads each: a chain of
dependent loads and branches the processor cannot run ahead of, about 80 ns a look-up
however the cells lie in memory.  Here each cell lists, beside its own stars, every
star within ``reach`` of any of its points (a star near an edge is listed in each cell
it is near: 13 % more entries for the openstartracker frames' grid), so a look-up
within ``reach`` reads only the cell its direction is in (:func:`near_cell`); a loop
can then find all its look-ups' cells first and read them after, where the loads
overlap (:func:`~boresight.solve.kernels.screen_candidates`: about 22 ns a look-up).

The bands and cells are the sky grid's (:func:`~boresight.catalog.skygrid.band_layout`).
"""

import numba
import numpy as np

from boresight.catalog.buffers import grown
from boresight.catalog.memory import huge_page_copies
from boresight.catalog.skygrid import (
    band_layout,
    binned_by_cell,
    cap_reach,
    coarse_atan2,
    nearest_rows,
    reached_cells,
)
from boresight.errors import InputError

MARGIN = 1e-6
"""Radians a star is listed beyond ``reach``: more than the distance (under 3e-7)
between a direction and the point whose cell :func:`near_cell` finds from
:func:`~boresight.catalog.skygrid.coarse_atan2`'s angles (each within ATAN_ERROR, 2e-7)."""


class NearGrid:
    """Unit vectors binned by (declination band, right-ascension cell), each cell
    listing every vector within ``reach_rad`` of it.

    Parameters
    ----------
    vectors : numpy.ndarray
        ``(N, 3)`` unit vectors; their row numbers are what look-ups return.
    cell_rad : float
        About the cells' size (:func:`~boresight.catalog.skygrid.band_layout`).
    reach_rad : float
        The largest look-up radius served; at most ``cell_rad``.

    Examples
    --------
    >>> from boresight.geometry import unit_vectors
    >>> v = unit_vectors(np.radians([0.5, 359.99, 180.0]), np.radians([0.0, 0.0, 89.999]))
    >>> grid = NearGrid(v, np.radians(0.1), np.radians(0.05))
    >>> grid.nearest(unit_vectors(np.radians([0.002, 200.0]), np.radians([0.0, 90.0])),
    ...              np.radians(0.05)).tolist()
    [1, 2]
    """

    def __init__(self, vectors: np.ndarray, cell_rad: float, reach_rad: float):
        vectors = np.ascontiguousarray(vectors, dtype=np.float64).reshape(-1, 3)
        if not (np.isfinite(cell_rad) and 0 < cell_rad <= np.pi / 8):
            raise InputError(f"sky grid cell {cell_rad!r} rad must lie in (0, π/8]")
        if not (np.isfinite(reach_rad) and 0 < reach_rad <= cell_rad):
            raise InputError(f"near grid reach {reach_rad!r} rad must lie in (0, "
                             f"{cell_rad!r}], the grid's cell")
        height, n_ra, band_offset = band_layout(cell_rad)
        self.reach_rad = float(reach_rad)
        self.band_height = height
        star, cell = _listed(vectors, self.reach_rad + MARGIN, n_ra, band_offset, height)
        rows, cell_start, binned = binned_by_cell(cell, int(band_offset[-1]), vectors, star)
        self.rows, self.cell_start, self.vectors, self.band_offset, self.n_ra = (
            huge_page_copies((rows, cell_start, binned, band_offset, n_ra)))

    def nearest(self, directions, radius_rad: float) -> np.ndarray:
        """The row of the nearest vector within ``radius_rad`` of each direction, or −1."""
        return nearest_rows(_nearest_many, self, directions, radius_rad, self.reach_rad,
                            "reach")

    def arrays(self) -> tuple:
        """The arrays and the reach that compiled look-ups take (:func:`near_cell` the
        band offsets and cells, then the cell starts and vectors)."""
        return (self.vectors, self.cell_start, self.band_offset, self.n_ra, self.reach_rad)


@numba.njit(cache=True, nogil=True)
def _listed(vectors, rho, n_ra, band_offset, height):
    """Every (vector, cell) with a point of the cell within ``rho`` of the vector (and
    some a little farther): two index arrays, by vector.  The cells are those a
    look-up of radius ρ around the vector reads
    (:func:`~boresight.catalog.skygrid.cap_reach`,
    :func:`~boresight.catalog.skygrid.reached_cells`): no libm call, so a new camera's
    grid takes milliseconds (four a star had taken 18 ms for the 145,000 stars of the
    openstartracker frames' quick test)."""
    n, n_bands = vectors.shape[0], n_ra.shape[0]
    sin_rho, cos_rho = np.sin(rho), np.cos(rho)
    star = np.empty(2 * n, dtype=np.int64)
    cell = np.empty(2 * n, dtype=np.int64)
    m = 0
    for k in range(n):
        ra, half, wide, first_band, last_band = cap_reach(
            vectors[k, 0], vectors[k, 1], vectors[k, 2], sin_rho, cos_rho, n_bands, height)
        for b in range(first_band, last_band + 1):
            cells = n_ra[b]
            first, last = reached_cells(ra, half, wide, cells)
            if m + last - first + 1 > star.shape[0]:
                star = grown(star, m, 2 * (m + last - first + 1))
                cell = grown(cell, m, 2 * (m + last - first + 1))
            base = band_offset[b]
            for c in range(first, last + 1):
                star[m] = k
                cell[m] = base + (c + cells if c < 0 else c - cells if c >= cells else c)
                m += 1
    return star[:m], cell[:m]


@numba.njit(cache=True, nogil=True, inline="always")
def near_cell(x, y, z, band_offset, n_ra):
    """The cell of the unit direction (x, y, z): with :func:`coarse_atan2`'s angles,
    which give a point within 3e-7 rad of it (MARGIN covers that)."""
    n_bands = n_ra.shape[0]
    dec = coarse_atan2(z, np.sqrt(x * x + y * y))
    ra = coarse_atan2(y, x)
    if ra < 0:
        ra += 2 * np.pi
    # (the bands' height is π / their count: band_layout)
    b = min(max(int((dec + np.pi / 2) * (n_bands / np.pi)), 0), n_bands - 1)
    cells = n_ra[b]
    return band_offset[b] + min(int(ra * (cells / (2 * np.pi))), cells - 1)


@numba.njit(cache=True, nogil=True, inline="always")
def nearest_in_cell(x, y, z, cos_radius, cell, vectors, cell_start):
    """Index (into the grid's ``vectors``) of the nearest to the unit direction
    (x, y, z) among ``cell``'s with ``v·d >= cos_radius``, or −1."""
    best, best_dot = -1, cos_radius
    for k in range(cell_start[cell], cell_start[cell + 1]):
        dot = vectors[k, 0] * x + vectors[k, 1] * y + vectors[k, 2] * z
        if dot >= best_dot:
            best, best_dot = k, dot
    return best


@numba.njit(cache=True, nogil=True, inline="always")
def near_nearest(x, y, z, cos_radius, vectors, cell_start, band_offset, n_ra):
    """Index (into the grid's ``vectors``) of the vector nearest (x, y, z) within the
    grid's reach or less (cos_radius), or −1.  (x, y, z) is normalised here."""
    norm = np.sqrt(x * x + y * y + z * z)
    x, y, z = x / norm, y / norm, z / norm
    return nearest_in_cell(x, y, z, cos_radius, near_cell(x, y, z, band_offset, n_ra),
                           vectors, cell_start)


@numba.njit(cache=True, nogil=True)
def _nearest_many(directions, cos_radius, vectors, cell_start, band_offset, n_ra, reach):
    out = np.empty(directions.shape[0], dtype=np.int64)
    for k in range(directions.shape[0]):
        out[k] = near_nearest(directions[k, 0], directions[k, 1], directions[k, 2],
                              cos_radius, vectors, cell_start, band_offset, n_ra)
    return out
