"""The deep list against real identifications: every star that astrometry.net
cross-identified (Tycho-2, J2000) in the real frames of ../shared/data/frames."""

import csv

import numpy as np
import pytest

from boresight.api import ARCSEC, DEG, angle_between, unit_vectors

pytestmark = pytest.mark.real_data


def test_astrometry_net_stars_are_in_the_deep_list(catalog, data_dir, report):
    path = data_dir / "frames" / "reference" / "astrometry_net_matches.csv"
    with open(path) as stream:
        rows = list(csv.DictReader(stream))
    nearest = []
    for row in rows:
        direction = unit_vectors(float(row["ra_deg"]) * DEG, float(row["dec_deg"]) * DEG)
        found = catalog.cone(direction, 30 * ARCSEC)
        separation = angle_between(catalog.stars.vectors[found], direction) / ARCSEC
        nearest.append(separation.min() if len(found) else np.inf)
    nearest = np.array(nearest)
    # Tycho-2 positions are at J2000, Gaia's at J2016: 16 years of proper motion
    # (typically tens of mas/yr) separate them, so 5" and not 1".
    within = np.mean(nearest < 5.0)
    report(f"astrometry.net stars in the deep list: {np.sum(nearest < 5):d} of {len(rows)} "
           f"within 5\" (median {np.median(nearest):.2f}\")")
    assert len(rows) == 244
    assert within >= 0.95
    assert np.median(nearest) < 1.5
