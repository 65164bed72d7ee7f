"""The sky grids of the candidate screening (the sky grid and the near grid, whose
cells list the stars near them) against the KD-tree, over the whole sky."""

import numpy as np
import pytest

from boresight.catalog.neargrid import NearGrid
from boresight.catalog.skygrid import SkyGrid, by_row, cell_size
from boresight.errors import InputError
from boresight.geometry import angle_between, unit_vectors


def _directions(catalog, rng, count, radius):
    """Directions near catalog stars (hits and near misses), at both poles, on RA 0/360
    and at random."""
    stars = catalog.stars.vectors[rng.integers(0, len(catalog.stars.vectors), count)]
    near = stars + rng.normal(scale=radius, size=stars.shape)
    ra = np.concatenate([rng.uniform(0, 2 * np.pi, count), rng.choice([0.0, 2 * np.pi - 1e-9],
                                                                      count)])
    dec = np.concatenate([np.arcsin(rng.uniform(-1, 1, count)), rng.uniform(-1.5707, 1.5707,
                                                                            count)])
    poles = unit_vectors(rng.uniform(0, 2 * np.pi, count),
                         rng.choice([-1, 1], count) * rng.uniform(np.pi / 2 - 0.01, np.pi / 2,
                                                                  count))
    d = np.vstack([near, unit_vectors(ra, dec), poles])
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _grid(catalog, kind, radius, mag_limit):
    """The catalog's sky grid for ``radius``, or its near grid of that reach."""
    return (catalog.grid(radius, mag_limit) if kind == "sky" else
            catalog.near_grid(radius, mag_limit))


@pytest.mark.parametrize("kind", ["sky", "near"])
@pytest.mark.parametrize("radius_arcsec, mag_limit", [(120.0, None), (40.0, 8.5), (1800.0, 6.0)])
def test_the_grid_finds_what_the_kd_tree_finds(catalog, kind, radius_arcsec, mag_limit):
    radius = np.radians(radius_arcsec / 3600)
    rng = np.random.default_rng(int(radius_arcsec))
    directions = _directions(catalog, rng, 20_000, radius)
    grid = _grid(catalog, kind, radius, mag_limit)
    got = grid.nearest(directions, radius)
    expected = catalog.nearest(directions, radius, mag_limit)
    assert np.sum(expected >= 0) > 1000  # the test looks at many hits, not only misses
    differ = np.flatnonzero(got != expected)
    # Only exact ties or stars on the boundary itself (within 1e-12 rad) may differ.
    v = catalog.stars.vectors
    for k in differ:
        assert got[k] >= 0 and expected[k] >= 0
        assert abs(angle_between(directions[k], v[got[k]])
                   - angle_between(directions[k], v[expected[k]])) < 1e-12


@pytest.mark.parametrize("kind", ["sky", "near"])
@pytest.mark.parametrize("radius_arcsec", [20.0, 300.0])
def test_a_small_look_up_finds_the_star_across_its_cells_edge(catalog, kind, radius_arcsec):
    """A look-up reads only the cells its cap reaches (the sky grid) or its own (the
    near grid): a star within the radius but in the next cell (the direction its mirror
    across the cell's edge in right ascension, in declination, or both) is found, at
    every declination, as the KD-tree finds it."""
    radius = np.radians(radius_arcsec / 3600)
    grid = _grid(catalog, kind, radius, 9.0)
    assert grid.band_height > 5 * radius  # the cells far larger than the look-up
    v = catalog.stars.vectors[:catalog.count_brighter(9.0)]
    dec = np.arcsin(v[:, 2])
    ra = np.mod(np.arctan2(v[:, 1], v[:, 0]), 2 * np.pi)
    band = np.clip(((dec + np.pi / 2) / grid.band_height).astype(int), 0, len(grid.n_ra) - 1)
    width = 2 * np.pi / grid.n_ra[band]
    cell = np.minimum((ra / width).astype(int), grid.n_ra[band] - 1)
    # The nearest edge of the star's cell in each coordinate, and its mirror across it.
    ra_edge = np.where(ra - cell * width < 0.5 * width, cell * width, (cell + 1) * width)
    low = -np.pi / 2 + band * grid.band_height
    dec_edge = np.where(dec - low < 0.5 * grid.band_height, low, low + grid.band_height)
    near_ra = np.abs(ra - ra_edge) * np.cos(dec) < 0.3 * radius
    near_dec = np.abs(dec - dec_edge) < 0.3 * radius
    near_ra &= grid.n_ra[band] > 3  # (bands of three cells or fewer are read whole)
    mirror_ra, mirror_dec = 2 * ra_edge - ra, 2 * dec_edge - dec
    shifted = np.vstack([unit_vectors(mirror_ra[near_ra], dec[near_ra]),
                         unit_vectors(ra[near_dec], mirror_dec[near_dec]),
                         unit_vectors(mirror_ra[near_ra & near_dec],
                                      mirror_dec[near_ra & near_dec])])
    expected = catalog.nearest(shifted, radius, 9.0)
    got = grid.nearest(shifted, radius)
    assert np.all(expected >= 0) and len(shifted) > 1000
    differ = np.flatnonzero(got != expected)
    vectors = catalog.stars.vectors
    for k in differ:  # only exact ties may differ
        assert got[k] >= 0
        assert abs(angle_between(shifted[k], vectors[got[k]])
                   - angle_between(shifted[k], vectors[expected[k]])) < 1e-12


def test_one_grid_serves_every_radius_up_to_its_cell(catalog):
    count = len(catalog.stars.vectors)
    assert cell_size(count, 1e-5) == cell_size(count, 1e-4)  # the stars' spacing decides
    small, large = catalog.grid(1e-5), catalog.grid(1e-4)
    assert small is large
    with pytest.raises(InputError, match="must lie in"):
        small.nearest([[1.0, 0.0, 0.0]], 2 * small.radius_rad)
    with pytest.raises(InputError, match="must lie in"):
        SkyGrid(np.eye(3), 1.0)


def test_a_near_grid_serves_radii_up_to_its_reach_and_lists_few_stars_twice(catalog):
    """The quick test's near grid of the openstartracker frames (ΔR = 3 px at 13,074 px,
    reach 1.5 ΔR; stars to G 8.8): a star is listed again in each other cell it lies
    within the reach of, 13 % more entries, not one cell's stars in nine; a look-up
    beyond the reach is refused."""
    reach = 1.5 * 3.0 / 13_074
    grid = catalog.near_grid(reach, 8.8)
    count = catalog.count_brighter(8.8)
    assert grid.band_height > 20 * reach  # cells far larger than the reach
    assert count < len(grid.rows) < 1.2 * count
    assert np.array_equal(np.unique(grid.rows), np.arange(count))  # every star, once at least
    assert catalog.near_grid(reach, 8.8) is grid  # kept once made
    with pytest.raises(InputError, match="the grid's reach"):
        grid.nearest([[1.0, 0.0, 0.0]], 1.01 * reach)
    with pytest.raises(InputError, match="must lie in"):
        NearGrid(np.eye(3), 0.01, 0.02)


@pytest.mark.parametrize("row_limit", [1, 2, 2047, 2048, 2049, 482_176, 5_000_000])
def test_the_radix_order_is_a_stable_argsort(row_limit):
    rng = np.random.default_rng(row_limit)
    rows = rng.integers(0, row_limit, 3000)  # repeated rows too: the order must be stable
    found = rng.permutation(3000)[:2500]
    expected = found[np.argsort(rows[found], kind="stable")]
    assert np.array_equal(by_row(found, rows, row_limit), expected)
    assert len(by_row(found[:0], rows, row_limit)) == 0


@pytest.mark.parametrize("count, cell_deg", [(130_000, 0.67), (2_000, 5.0), (7, 20.0)])
def test_the_grid_bins_the_stars_as_a_stable_sort_of_their_cells(catalog, count, cell_deg):
    """The counting sort that bins the stars gives what np.argsort(kind="stable") of
    their cells and np.searchsorted of the sorted cells gave: the same rows in the same
    order, the same cell starts and the vectors in that order."""
    from boresight.catalog.skygrid import _cells

    vectors = np.ascontiguousarray(catalog.stars.vectors[:count])
    grid = SkyGrid(vectors, np.radians(cell_deg))
    cells = _cells(vectors, grid.band_height, grid.n_ra, grid.band_offset)
    order = np.argsort(cells, kind="stable")
    assert np.array_equal(grid.rows, order)
    assert np.array_equal(grid.vectors, vectors[order])
    assert np.array_equal(grid.cell_start,
                          np.searchsorted(cells[order], np.arange(grid.band_offset[-1] + 1)))


def test_a_catalog_keeps_its_most_recently_used_grids(catalog, monkeypatch):
    """With room for two, a third grid drops the one used longest ago, not both (a
    stream of more cameras than are kept had every grid made again)."""
    from boresight.catalog import starcatalog

    monkeypatch.setattr(starcatalog, "GRIDS_KEPT", 2)
    monkeypatch.setattr(catalog, "_grids", {})
    radius = np.radians(0.01)
    first, second = catalog.grid(radius, 5.0), catalog.grid(radius, 5.5)
    assert catalog.grid(radius, 5.0) is first  # read: now the most recently used
    third = catalog.grid(radius, 6.0)
    assert catalog.grid(radius, 5.0) is first and catalog.grid(radius, 6.0) is third
    assert catalog.grid(radius, 5.5) is not second  # the one dropped, made again
    assert len(catalog._grids) == 2


def test_huge_page_copies_are_the_arrays_in_one_mapping():
    """catalog.memory.huge_page_copies: the same values, dtypes and shapes, C-contiguous,
    writeable and each on a cache line; where the system has huge pages, all in one
    anonymous mapping that starts on a 2 MiB boundary (the grids' arrays are made so)."""
    import mmap

    from boresight.catalog.memory import huge_page_copies

    rng = np.random.default_rng(3)
    arrays = (rng.normal(size=(50_000, 3)), np.arange(7), rng.integers(0, 9, 30_001))
    copies = huge_page_copies(arrays)
    for array, copy in zip(arrays, copies, strict=True):
        assert copy.dtype == array.dtype and copy.shape == array.shape
        np.testing.assert_array_equal(copy, array)
        assert copy.flags.c_contiguous and copy.flags.writeable
        assert copy.ctypes.data % 64 == 0 and not np.shares_memory(copy, array)
    if hasattr(mmap, "MADV_HUGEPAGE"):
        starts = [c.ctypes.data for c in copies]
        assert starts[0] % (2 << 20) == 0 and starts == sorted(starts)
        assert starts[-1] + copies[-1].nbytes - starts[0] < 2 * sum(a.nbytes for a in arrays)


def test_the_coarse_arc_tangent_is_within_its_bound():
    """:func:`~boresight.catalog.skygrid.coarse_atan2`, which places a look-up's
    direction in the grid, is libm's atan2 within ATAN_ERROR everywhere: every
    quadrant, the axes, both zeros and the diagonals."""
    from boresight.catalog.skygrid import ATAN_ERROR, coarse_atan2

    rng = np.random.default_rng(5)
    angles = np.concatenate([rng.uniform(-np.pi, np.pi, 200_000),
                             np.arange(-8, 9) * np.pi / 8])  # axes and diagonals
    scales = 10.0 ** rng.uniform(-12, 3, angles.size)
    x, y = scales * np.cos(angles), scales * np.sin(angles)
    x = np.concatenate([x, [0.0, -0.0, 1.0, -1.0, 0.0, 0.0]])
    y = np.concatenate([y, [1.0, 1.0, 0.0, 0.0, -1.0, 0.0]])
    coarse = np.array([coarse_atan2(b, a) for a, b in zip(x, y, strict=True)])
    exact = np.arctan2(y, x)
    # The same angle: the two may differ by 2π across the branch cut at ±π.
    error = np.abs(np.angle(np.exp(1j * (coarse - exact))))
    assert error.max() < ATAN_ERROR / 4  # measured 4.1e-8: the bound keeps a margin
    assert coarse_atan2(0.0, 0.0) == 0.0
