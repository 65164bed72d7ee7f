"""The Gaia star list as read from gaia-catalog: its layout, the truth about its
"pmra"/"pmdec" columns, and named stars at their J2016.0 positions."""

import numpy as np
import pytest

from boresight.api import ARCSEC, CatalogError, angle_between, read_gaia_binary, unit_vectors
from boresight.catalog.gaia import gaia_catalog_path
from boresight.catalog.hipparcos import read_hipparcos

from .test_astrometry import bright_stars


@pytest.fixture(scope="module")
def raw():
    return read_gaia_binary()


def test_layout_and_order(raw):
    assert len(raw) == 482_176  # the package's own count
    assert np.all(np.diff(raw.g_mag) >= 0), "rows must be sorted by G"
    assert raw.g_mag.max() < 10.0
    assert np.all((raw.ra_rad >= 0) & (raw.ra_rad < 2 * np.pi))
    assert np.all(np.abs(raw.dec_rad) <= np.pi / 2)
    assert len(np.unique(raw.source_id)) == len(raw)


def test_pmra_pmdec_columns_are_bp_rp_magnitudes_not_proper_motions(raw):
    gaia = ~raw.is_from_hipparcos
    bp, g, rp = raw.bp_mag[gaia], raw.g_mag[gaia], raw.rp_mag[gaia]
    known = np.isfinite(bp) & np.isfinite(rp)
    # Proper motions have both signs; these are never negative (0 = missing).
    assert np.all(bp[known] > 0) and np.all(rp[known] > 0)
    # Blue and red photometry straddle G for nearly every star ...
    straddle = np.mean((bp[known] > g[known]) & (g[known] > rp[known]))
    assert straddle > 0.9
    # ... and BP - RP is a stellar colour: median about 1.1 mag, the 1st to 99th
    # percentiles within [-0.5, 4.5] (hot blue stars to cool red giants).
    colour = bp[known] - rp[known]
    assert 0.8 < np.median(colour) < 1.5
    low, high = np.percentile(colour, [1, 99])
    assert -0.5 < low and high < 4.5
    assert np.all(np.isnan(raw.bp_mag[raw.is_from_hipparcos]))


def test_hipparcos_rows_are_the_brightest(raw):
    hip = raw.is_from_hipparcos
    assert 60 <= hip.sum() <= 80
    assert raw.g_mag[hip].max() < 3.0


def test_package_left_polaris_at_the_hipparcos_epoch(raw):
    """The flaw that boresight.catalog.hipparcos corrects: of the package's
    Hipparcos rows, only Polaris is not at its J2016.0 position."""
    catalog_rows = np.flatnonzero(raw.is_from_hipparcos)
    polaris = catalog_rows[raw.source_id[catalog_rows] == -11767][0]
    at_1991 = read_hipparcos([11767])
    offset = angle_between(unit_vectors(at_1991.ra_rad[0], at_1991.dec_rad[0]),
                           raw.vectors[polaris])
    assert offset < 0.001 * ARCSEC


@pytest.mark.parametrize("star", bright_stars(), ids=lambda s: s["name"])
def test_named_star_at_its_j2016_position(catalog, star, report):
    expected = unit_vectors(np.radians(float(star["ra_deg"])), np.radians(float(star["dec_deg"])))
    rows = catalog.cone(expected, 20 * ARCSEC)
    assert len(rows), f"no star within 20 arcsec of {star['name']}"
    found = rows[0]  # rows come sorted by G: the brightest
    offset = angle_between(catalog.stars.vectors[found], expected) / ARCSEC
    report(f"{star['name']:>15}: catalog position {offset:.3f}\" from Hipparcos 2 + ERFA at "
           f"J2016.0 (tolerance 1\")")
    assert offset < 1.0
    # The right star, not a neighbour (Sirius B is 11" from Sirius): alone within 3",
    # and with G - Hp in the range of stellar colours (about 0 for white stars, -0.6
    # for a K5 dwarf such as 61 Cyg A, -1.3 for an M4 dwarf such as Barnard's star).
    assert len(catalog.cone(expected, 3 * ARCSEC)) == 1
    assert -1.6 < float(catalog.stars.g_mag[found]) - float(star["hp_mag"]) < 0.3
    if catalog.stars.source_id[found] < 0:
        assert catalog.stars.source_id[found] == -int(star["hip"])


def test_recomputed_hipparcos_rows_agree_with_the_package_but_for_polaris(raw, catalog):
    rows = np.flatnonzero(raw.is_from_hipparcos)
    ours = np.flatnonzero(catalog.stars.is_from_hipparcos)
    np.testing.assert_array_equal(raw.source_id[rows], catalog.stars.source_id[ours])
    offset = angle_between(raw.vectors[rows], catalog.stars.vectors[ours]) / ARCSEC
    moved = raw.source_id[rows][offset > 0.05]
    assert moved.tolist() == [-11767]
    assert np.all(np.isfinite(catalog.stars.pm_dec_mas_per_yr[ours]))


@pytest.mark.parametrize("damage", ["magic", "truncate", "empty"])
def test_damaged_source_file_raises_catalog_error(tmp_path, damage):
    data = gaia_catalog_path().read_bytes()
    damaged = {"magic": b"XXXX" + data[4:], "truncate": data[:-7], "empty": b""}[damage]
    path = tmp_path / "gaia_merged.bin"
    path.write_bytes(damaged)
    with pytest.raises(CatalogError, match="gaia"):
        read_gaia_binary(path)
