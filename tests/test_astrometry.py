"""Space-motion propagation against ERFA pmsafe (tests/data/bright_stars_j2016.csv)."""

import csv

import numpy as np
import pytest

from boresight.api import MAS, angle_between, unit_vectors
from boresight.astrometry import propagate_to_epoch
from boresight.catalog.hipparcos import HIPPARCOS_EPOCH_YR, read_hipparcos

from .conftest import REPO


def bright_stars() -> list[dict]:
    with open(REPO / "tests" / "data" / "bright_stars_j2016.csv") as stream:
        return list(csv.DictReader(line for line in stream if not line.startswith("#")))


@pytest.mark.parametrize("star", bright_stars(), ids=lambda s: s["name"])
def test_propagation_matches_erfa_pmsafe(star):
    hip = read_hipparcos([int(star["hip"])])
    ra, dec = propagate_to_epoch(hip.ra_rad, hip.dec_rad, hip.pm_ra_cosdec_mas_per_yr,
                                 hip.pm_dec_mas_per_yr, 2016.0 - HIPPARCOS_EPOCH_YR,
                                 hip.parallax_mas, float(star["radial_km_s"]))
    expected = unit_vectors(np.radians(float(star["ra_deg"])), np.radians(float(star["dec_deg"])))
    # ERFA also corrects for light time, which we leave out: < 0.1 mas here.
    # The reference is printed to 1e-9 degrees (3.6 microarcseconds).
    assert angle_between(unit_vectors(ra, dec)[0], expected) < 0.1 * MAS


def test_zero_interval_returns_the_catalogue_position():
    ra, dec = propagate_to_epoch(1.0, -0.5, 1000.0, -2000.0, 0.0, 100.0, 50.0)
    assert (float(ra), float(dec)) == pytest.approx((1.0, -0.5), abs=1e-15)
