"""A grid on the sky for many small nearest-star lookups in compiled loops.

The screening of identification candidates asks, for tens of thousands of
candidate attitudes, whether a catalog star lies within ΔR of a few predicted
directions.  A KD-tree answers one lookup in microseconds from Python; this grid
answers it in a fraction of that inside a numba loop.

The sphere is cut into declination bands of equal height h, and each band into
right-ascension cells no narrower than h at the band's edge farthest from the
equator, extended by one band; so a star within h of a direction is always in
the direction's cell or one of its eight neighbours.  Bands near a pole are a
single cell.  h is the larger of the lookup radius and the stars' average
spacing (a cell holds about :data:`STARS_PER_CELL` stars on average), so one
grid serves every radius up to h.  A look-up reads only the cells its cap reaches
(:func:`grid_nearest`): one, mostly, for the quick test's ΔR.
"""

import numba
import numpy as np

from boresight.catalog.buffers import grown
from boresight.catalog.memory import huge_page_copies
from boresight.errors import InputError

STARS_PER_CELL = 1.5
"""The cells are made no smaller than to hold about this many stars on average."""


def cell_size(count: int, radius_rad: float) -> float:
    """The band height h of a grid of ``count`` stars serving ``radius_rad``."""
    average = np.sqrt(4 * np.pi * STARS_PER_CELL / max(count, 1))
    return float(min(max(radius_rad, average), np.pi / 8))



def nearest_rows(many, grid, directions, radius_rad: float, largest: float, what: str):
    """``grid.nearest``'s work for a sky grid or a near grid: the radius checked against
    the ``largest`` the grid serves (its ``what``, named in the error), and the grid's
    rows of what the compiled ``many(directions, cos r, *grid.arrays())`` found (−1:
    none)."""
    if not 0 < radius_rad <= largest:
        raise InputError(f"lookup radius {radius_rad!r} rad must lie in (0, {largest!r}], "
                         f"the grid's {what}")
    directions = np.ascontiguousarray(directions, dtype=np.float64).reshape(-1, 3)
    out = many(directions, np.cos(radius_rad), *grid.arrays())
    return np.where(out >= 0, grid.rows[np.maximum(out, 0)], -1)

class SkyGrid:
    """Unit vectors binned by (declination band, right-ascension cell).

    Parameters
    ----------
    vectors : numpy.ndarray
        ``(N, 3)`` unit vectors; their row numbers are what lookups return.
    cell_rad : float
        The band height h: lookups may use any radius up to it
        (see :func:`cell_size`).

    Examples
    --------
    >>> from boresight.geometry import unit_vectors
    >>> v = unit_vectors(np.radians([0.5, 359.99, 180.0]), np.radians([0.0, 0.0, 89.999]))
    >>> grid = SkyGrid(v, np.radians(0.1))
    >>> grid.nearest(unit_vectors(np.radians([0.002, 200.0]), np.radians([0.0, 90.0])),
    ...              np.radians(0.05)).tolist()
    [1, 2]
    """

    def __init__(self, vectors: np.ndarray, cell_rad: float):
        vectors = np.ascontiguousarray(vectors, dtype=np.float64).reshape(-1, 3)
        if not (np.isfinite(cell_rad) and 0 < cell_rad <= np.pi / 8):
            raise InputError(f"sky grid cell {cell_rad!r} rad must lie in (0, π/8]")
        height, n_ra, band_offset = band_layout(cell_rad)
        self.radius_rad = height
        self.band_height = height
        self.n_ra = n_ra
        self.band_offset = band_offset
        cells = _cells(vectors, self.band_height, self.n_ra, self.band_offset)
        # np.argsort(cells, kind="stable") and the cells' starts in it, by a counting sort
        # (a solve's plan makes a grid for each camera: 16 ms for 130,000 stars, 4 now).
        rows, cell_start, binned = binned_by_cell(cells, int(self.band_offset[-1]), vectors,
                                                  np.arange(len(vectors)))
        # In memory backed by huge pages where the system has them (catalog/memory.py):
        # a cold look-up walks fewer page tables.
        self.rows, self.cell_start, self.vectors, self.band_offset, self.n_ra = (
            huge_page_copies((rows, cell_start, binned, self.band_offset, self.n_ra)))
        self._geometry = None

    def nearest(self, directions, radius_rad: float) -> np.ndarray:
        """The row of the nearest vector within ``radius_rad`` of each direction, or −1."""
        return nearest_rows(_nearest_many, self, directions, radius_rad, self.radius_rad,
                            "cell")

    def cone(self, direction, radius_rad: float, row_limit: int | None = None):
        """The rows within ``radius_rad`` of ``direction`` (a unit vector), ascending,
        only those below ``row_limit`` when given (:func:`cone_rows`), and their unit
        vectors (read from the grid's own copy, where a cell's stars lie together: a
        gather from the catalog's rows, which lie all over memory, took as long as
        the search)."""
        x, y, z = (float(v) for v in direction)
        limit = len(self.rows) if row_limit is None else int(row_limit)
        found = cone_rows(x, y, z, float(radius_rad), self.vectors, self.rows, self.cell_start,
                          self.band_offset, self.n_ra, self.band_height, limit)
        found = by_row(found, self.rows, limit)
        # np.take: a third of the time of fancy indexing for (N, 3) rows.
        return self.rows[found], np.take(self.vectors, found, axis=0)

    def cone_arrays(self) -> tuple:
        """The arrays :func:`cone_rows` takes after the direction and radius, the row
        limit left out: what a compiled loop needs to make :meth:`cone` itself."""
        return (self.vectors, self.rows, self.cell_start, self.band_offset, self.n_ra,
                self.band_height)

    def footprint_arrays(self) -> tuple:
        """:meth:`cone_arrays` and the cells' geometry (:func:`cell_geometry`): what
        :func:`~boresight.solve.footprint.frame_view` takes (made once per grid)."""
        if self._geometry is None:
            self._geometry = huge_page_copies(cell_geometry(self.n_ra, self.band_offset,
                                                            self.band_height))
        return self.cone_arrays() + self._geometry

    def arrays(self) -> tuple:
        """The arrays :func:`grid_nearest` takes after the direction and cos(radius)."""
        return (self.vectors, self.cell_start, self.band_offset, self.n_ra, self.band_height)


def band_layout(cell_rad: float) -> tuple:
    """The grid's bands for cells of about ``cell_rad``: the band height h (π over a
    whole number of bands), each band's right-ascension cells (int64; one near a pole)
    and where each band's cells start in the numbering (int64, a last entry the count)."""
    n_bands = max(int(np.pi / cell_rad), 1)
    height = np.pi / n_bands
    low = -np.pi / 2 + height * np.arange(n_bands)
    far = np.maximum(np.abs(low), np.abs(low + height)) + height
    cos_far = np.cos(np.minimum(far, np.pi / 2))
    ratio = np.sin(height / 2) / np.maximum(cos_far, 1e-300)
    width = 2 * np.arcsin(np.minimum(1.0, ratio))
    n_ra = np.where((far >= np.pi / 2) | (ratio >= 1), 1,
                    np.maximum(1, np.floor(2 * np.pi / (1.01 * width)))).astype(np.int64)
    return float(height), n_ra, np.concatenate([[0], np.cumsum(n_ra)]).astype(np.int64)


def cell_geometry(n_ra, band_offset, band_height) -> tuple:
    """Each cell's centre (the unit vector of its middle declination and right
    ascension, ``(cells, 3)``) and, per band, the sine and cosine of ρ = ½·w·cos δ_m
    + ½·h: every point of a cell of the band lies within ρ of its centre (along the
    centre's parallel, then the meridian; w the band's cell width in right ascension,
    h its height, δ_m its middle declination)."""
    band = np.repeat(np.arange(len(n_ra)), n_ra)
    within = np.arange(band_offset[-1]) - band_offset[band]
    dec = -np.pi / 2 + (band + 0.5) * band_height
    ra = (within + 0.5) * (2 * np.pi / n_ra[band])
    centres = np.column_stack([np.cos(dec) * np.cos(ra), np.cos(dec) * np.sin(ra), np.sin(dec)])
    middle = -np.pi / 2 + (np.arange(len(n_ra)) + 0.5) * band_height
    rho = 0.5 * (2 * np.pi / n_ra) * np.cos(middle) + 0.5 * band_height
    return np.ascontiguousarray(centres), np.sin(rho), np.cos(rho)


@numba.njit(cache=True, nogil=True)
def binned_by_cell(cells, n_cells, vectors, rows):
    """The stable order of ``cells`` (np.argsort(cells, kind="stable"), by a counting
    sort) as ``rows`` in that order, where each of the ``n_cells`` cells starts in it
    (``n_cells + 1`` entries, the last the count), and ``vectors[rows]`` in that order."""
    n = cells.shape[0]
    start = np.zeros(n_cells + 1, dtype=np.int64)
    for k in range(n):
        start[cells[k] + 1] += 1
    for c in range(n_cells):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    sorted_vectors = np.empty((n, 3))
    for k in range(n):
        j = fill[cells[k]]
        fill[cells[k]] = j + 1
        r = rows[k]
        order[j] = r
        sorted_vectors[j, 0], sorted_vectors[j, 1] = vectors[r, 0], vectors[r, 1]
        sorted_vectors[j, 2] = vectors[r, 2]
    return order, start, sorted_vectors


def _cells(vectors, height, n_ra, band_offset):
    dec = np.arcsin(np.clip(vectors[:, 2], -1.0, 1.0))
    ra = np.mod(np.arctan2(vectors[:, 1], vectors[:, 0]), 2 * np.pi)
    band = np.clip(((dec + np.pi / 2) / height).astype(np.int64), 0, len(n_ra) - 1)
    cell = np.minimum((ra / (2 * np.pi) * n_ra[band]).astype(np.int64), n_ra[band] - 1)
    return band_offset[band] + cell


ATAN_TERMS = (0.9999994368431482, -0.3333010667768898, 0.19948508985766117,
              -0.1391580226068891, 0.09656256470442633, -0.05606317672881539,
              0.021946611032405194, -0.004073309464413866)
"""atan t ≈ t·Σ a_k t^(2k) on [0, 1]: the least-squares fit of degree 15 at 40,000
Chebyshev nodes, within 4.1e-8 rad there (:func:`coarse_atan2`)."""

ATAN_ERROR = 2e-7
"""A bound on :func:`coarse_atan2`'s error, radians (five times its largest, measured
over 4 million points and checked by the tests)."""


@numba.njit(cache=True, nogil=True, inline="always")
def coarse_atan2(y, x):
    """atan2(y, x) within ATAN_ERROR radians, in (−π, π]: enough to find the cells of a
    direction, at a fraction of libm's cost (two of them a look-up, tens of
    nanoseconds each).  0 at the origin."""
    ax, ay = abs(x), abs(y)
    big, small = max(ax, ay), min(ax, ay)
    t = small / big if big > 0 else 0.0
    u = t * t
    a0, a1, a2, a3, a4, a5, a6, a7 = ATAN_TERMS
    angle = t * (a0 + u * (a1 + u * (a2 + u * (a3 + u * (a4 + u * (a5 + u * (a6 + u * a7)))))))
    if ay > ax:
        angle = np.pi / 2 - angle
    if x < 0:
        angle = np.pi - angle
    return -angle if y < 0 else angle


@numba.njit(cache=True, nogil=True, inline="always")
def cap_reach(x, y, z, sin_radius, cos_radius, n_bands, band_height):
    """What a cap of radius r (its sine and cosine) around the unit direction (x, y, z)
    reaches: its right ascension α, its half-width in α, whether that is every cell of a
    band (``wide``), and its first and last bands.

    The bands are those within tan r ≥ r (r ≤ h ≤ π/8) of its declination δ; the
    half-width 1.05·sin r / cos δ ≥ arcsin(sin r / cos δ), the cap's largest offset in α,
    below 0.5, and the whole band past that (and in every cap that holds a pole).  δ and
    α are :func:`coarse_atan2`'s, and both reaches are widened by its error and a hair:
    the cells reached hold the whole cap."""
    cos_dec = np.sqrt(x * x + y * y)
    dec = coarse_atan2(z, cos_dec)
    ra = coarse_atan2(y, x)
    if ra < 0:
        ra += 2 * np.pi
    reach = sin_radius / cos_radius + 1e-9 + ATAN_ERROR
    wide = sin_radius >= 0.5 * cos_dec
    half = 1.05 * sin_radius / cos_dec + 1e-9 + ATAN_ERROR if not wide else np.pi
    first_band = min(max(int((dec - reach + np.pi / 2) / band_height), 0), n_bands - 1)
    last_band = min(max(int((dec + reach + np.pi / 2) / band_height), 0), n_bands - 1)
    return ra, half, wide, first_band, last_band


@numba.njit(cache=True, nogil=True, inline="always")
def reached_cells(ra, half, wide, cells):
    """The first and last right-ascension cells (numbers that may run past the band's
    ``cells``: take them modulo) of a band of ``cells`` that :func:`cap_reach`'s α and
    half-width reach; the whole band when ``wide``, or when it has three cells or fewer."""
    first, last = 0, cells - 1
    if cells > 3 and not wide:
        scale = cells / (2 * np.pi)
        low, high = int(np.floor((ra - half) * scale)), int(np.floor((ra + half) * scale))
        if high - low + 1 < cells:
            first, last = low, high
    return first, last


@numba.njit(cache=True, nogil=True, inline="always")
def grid_nearest(x, y, z, cos_radius, vectors, cell_start, band_offset, n_ra, band_height):
    """Index (into the grid's sorted ``vectors``) of the vector nearest (x, y, z) with
    ``v·d >= cos_radius``, or −1.  (x, y, z) is normalised here.

    Only the cells the cap of radius r around the direction reaches are read
    (:func:`cap_reach`, :func:`reached_cells`).  A look-up far smaller than the cells
    (the quick test's ΔR, under a fortieth of them) reads one cell, not the nine around
    it: each a cache miss when cold."""
    norm = np.sqrt(x * x + y * y + z * z)
    x, y, z = x / norm, y / norm, z / norm
    sin_radius = np.sqrt(max(1.0 - cos_radius * cos_radius, 0.0))
    ra, half, wide, first_band, last_band = cap_reach(x, y, z, sin_radius, cos_radius,
                                                      n_ra.shape[0], band_height)
    best, best_dot = -1, cos_radius
    for b in range(first_band, last_band + 1):
        cells = n_ra[b]
        first, last = reached_cells(ra, half, wide, cells)
        for c in range(first, last + 1):
            cell = band_offset[b] + (c % cells)
            for k in range(cell_start[cell], cell_start[cell + 1]):
                dot = vectors[k, 0] * x + vectors[k, 1] * y + vectors[k, 2] * z
                if dot >= best_dot:
                    best, best_dot = k, dot
    return best


@numba.njit(cache=True, nogil=True)
def _nearest_many(directions, cos_radius, vectors, cell_start, band_offset, n_ra, band_height):
    out = np.empty(directions.shape[0], dtype=np.int64)
    for k in range(directions.shape[0]):
        out[k] = grid_nearest(directions[k, 0], directions[k, 1], directions[k, 2], cos_radius,
                              vectors, cell_start, band_offset, n_ra, band_height)
    return out


@numba.njit(cache=True, nogil=True)
def cone_bands(x, y, z, radius, n_bands, band_height):
    """The right ascension and declination of the unit direction (x, y, z), the reach
    of a cone of ``radius`` around it (a little beyond its edge), and the first and
    last bands it reaches."""
    ra = np.arctan2(y, x)
    if ra < 0:
        ra += 2 * np.pi
    dec = np.arcsin(min(1.0, max(-1.0, z)))
    reach = radius + 1e-9  # the cells looked at reach a little beyond the cone's edge
    first_band = min(max(int((dec - reach + np.pi / 2) / band_height), 0), n_bands - 1)
    last_band = min(max(int((dec + reach + np.pi / 2) / band_height), 0), n_bands - 1)
    return ra, dec, reach, first_band, last_band


@numba.njit(cache=True, nogil=True)
def band_cells(b, dec, ra, reach, sin_radius, cells, band_height):
    """The first and last right-ascension cells (as numbers that may run past the
    band's ``cells``: take them modulo) of band ``b`` a cone of half-width ``reach``
    (sin of its radius ``sin_radius``) around (``ra``, ``dec``) reaches: those within the
    cone's half-width in right ascension at the band's edge nearest a pole,
    arcsin(sin r / cos δ), or the whole band when the cone reaches that pole."""
    low = -np.pi / 2 + b * band_height
    high = low + band_height
    # The band's declination farthest from the equator within the cone's reach.
    farthest = max(abs(max(low, dec - reach)), abs(min(high, dec + reach)))
    cos_far = np.cos(farthest)
    if cells <= 3 or farthest >= np.pi / 2 or sin_radius >= cos_far:
        return 0, cells - 1
    half = np.arcsin(sin_radius / cos_far) + 1e-9
    width = 2 * np.pi / cells
    first = int(np.floor((ra - half) / width))
    last = int(np.floor((ra + half) / width))
    if last - first + 1 >= cells:
        return 0, cells - 1
    return first, last


@numba.njit(cache=True, nogil=True)
def cone_rows(x, y, z, radius, vectors, rows, cell_start, band_offset, n_ra, band_height,
              row_limit):
    """Indices into the grid's ``vectors`` of those within ``radius`` (inclusive, by
    the dot product against cos radius) of the unit direction (x, y, z), among those
    whose ``rows`` are below ``row_limit``, in the grid's order.

    The bands are those the cone's declinations reach; in each, the cells within the
    cone's half-width in right ascension at the band's edge nearest a pole,
    arcsin(sin r / cos δ), or the whole band when the cone reaches that pole.
    """
    cos_radius = np.cos(radius)
    sin_radius = np.sin(radius)
    ra, dec, reach, first_band, last_band = cone_bands(x, y, z, radius, n_ra.shape[0],
                                                       band_height)
    out = np.empty(1024, dtype=np.int64)
    count = 0
    for b in range(first_band, last_band + 1):
        cells = n_ra[b]
        first, last = band_cells(b, dec, ra, reach, sin_radius, cells, band_height)
        for c in range(first, last + 1):
            cell = band_offset[b] + (c % cells)
            start, stop = cell_start[cell], cell_start[cell + 1]
            if count + stop - start > out.shape[0]:
                out = grown(out, count, 2 * (count + stop - start))
            for k in range(start, stop):  # branch-free: every row written, kept or not
                out[count] = k
                dot = vectors[k, 0] * x + vectors[k, 1] * y + vectors[k, 2] * z
                count += (dot >= cos_radius) & (rows[k] < row_limit)
    return out[:count]


RADIX_BITS = 11
"""Bits of the row number sorted per pass of :func:`by_row` (two passes below 4 million
rows)."""


@numba.njit(cache=True, nogil=True)
def by_row(found, rows, row_limit):
    """``found`` (indices into the grid's arrays, as :func:`cone_rows` gives them)
    ordered by their ``rows`` (all below ``row_limit``), ascending.

    A least-significant-digit radix sort of RADIX_BITS a pass: the rows of a cone are
    thousands out of hundreds of thousands, in runs ascending within each cell, the
    case where numba's comparison sort (an argsort) took 90 µs for 4,300 rows and this
    takes 16.
    """
    n = found.shape[0]
    keys = np.empty(n, dtype=np.int64)
    for k in range(n):
        keys[k] = rows[found[k]]
    order = found.copy()
    spare_order = np.empty(n, dtype=np.int64)
    spare_keys = np.empty(n, dtype=np.int64)
    size = 1 << RADIX_BITS
    mask = size - 1
    count = np.empty(size + 1, dtype=np.int64)
    shift = 0
    while (max(row_limit - 1, 1) >> shift) > 0:
        count[:] = 0
        for k in range(n):
            count[((keys[k] >> shift) & mask) + 1] += 1
        for d in range(size):
            count[d + 1] += count[d]
        for k in range(n):  # stable: equal digits keep the order of the pass before
            d = (keys[k] >> shift) & mask
            j = count[d]
            count[d] = j + 1
            spare_order[j] = order[k]
            spare_keys[j] = keys[k]
        order, spare_order = spare_order, order
        keys, spare_keys = spare_keys, keys
        shift += RADIX_BITS
    return order
