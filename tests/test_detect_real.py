"""Detection on the real frames of ../shared/data/frames: the stars that
astrometry.net identified are found, and the list is compared with sep's."""

import csv
from functools import cache

import numpy as np
import pytest
import sep

from boresight.api import build_defect_map, detect_stars, read_frame

pytestmark = pytest.mark.real_data

MATCH_PX = 1.5
"""A detection within this many pixels of a reference star counts as finding it."""

# "stars matched" of ../shared/data/frames/MANIFEST.md
MATCHED = {"tetra3/2019-07-29T204726_Alt40_Azi-135_Try1.tiff": 22,
           "tetra3/2019-07-29T204726_Alt40_Azi-45_Try1.tiff": 11,
           "tetra3/2019-07-29T204726_Alt40_Azi135_Try1.tiff": 29,
           "tetra3/2019-07-29T204726_Alt40_Azi45_Try1.tiff": 31,
           "tetra3/2019-07-29T204726_Alt60_Azi-135_Try1.tiff": 13,
           "tetra3/2019-07-29T204726_Alt60_Azi-45_Try1.tiff": 25,
           "tetra3/2019-07-29T204726_Alt60_Azi135_Try1.tiff": 26,
           "tetra3/2019-07-29T204726_Alt60_Azi45_Try1.tiff": 28,
           "openstartracker/img0.png": 10, "openstartracker/img2.png": 18,
           "openstartracker/img3.png": 13, "openstartracker/img4.png": 18}


@cache
def references(data_dir) -> dict[str, np.ndarray]:
    with open(data_dir / "frames" / "reference" / "astrometry_net_matches.csv") as stream:
        rows = list(csv.DictReader(stream))
    frames = {row["frame"] for row in rows}
    return {name: np.array([[float(r["x"]), float(r["y"])] for r in rows if r["frame"] == name])
            for name in frames}


def nearest(stars, points):
    distance = np.hypot(stars.x[None, :] - points[:, 0:1], stars.y[None, :] - points[:, 1:2])
    return distance.min(axis=1)


def sep_sources(frame):
    data = np.ascontiguousarray(frame.pixels, dtype=np.float64)
    background = sep.Background(data)
    objects = sep.extract(data - background, 5.0, err=background.globalrms)
    return objects[np.argsort(-objects["flux"])]


@pytest.mark.parametrize("name", [n for n in MATCHED if n.startswith("tetra3")])
def test_tetra3_frames_detect_every_reference_star(data_dir, name, report):
    frame = read_frame(data_dir / "frames" / name)
    stars = detect_stars(frame)
    offset = nearest(stars, references(data_dir)[name])
    found = int(np.sum(offset < MATCH_PX))
    bright = sep_sources(frame)[:20]
    sep_points = np.column_stack([bright["x"], bright["y"]])
    sep_offset = nearest(stars, sep_points)
    report(f"{name}: {len(stars)} stars ({len(stars.defect_x)} hot pixels rejected); "
           f"reference {found}/{MATCHED[name]} within {MATCH_PX} px, median "
           f"{np.median(offset):.3f} px; sep's 20 brightest: {np.sum(sep_offset < MATCH_PX)} "
           f"in our list")
    assert found >= MATCHED[name]
    assert np.median(offset) < 0.15  # two centroiders, one star: a tenth of a pixel
    # sep's brightest sources that we do not list are hot pixels, which we reject.
    missing = sep_points[sep_offset >= MATCH_PX]
    hot = np.column_stack([stars.defect_x, stars.defect_y])
    for x, y in missing:
        assert len(hot) and np.hypot(hot[:, 0] - x, hot[:, 1] - y).min() < MATCH_PX


@pytest.fixture(scope="module")
def openstartracker_defects(data_dir):
    folder = data_dir / "frames" / "openstartracker"
    frames = [read_frame(path) for path in sorted(folder.glob("*.png"))]
    return build_defect_map(frames)


@pytest.mark.parametrize("name", [n for n in MATCHED if n.startswith("openstartracker")])
def test_openstartracker_frames_detect_the_reference_stars(data_dir, openstartracker_defects,
                                                           name, report):
    """These frames are at the noise floor: astrometry.net needed the median of ten frames
    subtracted.  With the defect map of the five frames and a 4-sigma threshold, the
    target is still every reference star; the faintest sit at 4.1-4.4 sigma of our
    3x3-smoothed frame, among hundreds of noise peaks as high.  They are found when the
    PSF's core (0.5-0.6 px here, with wide wings) is measured, not its windowed width:
    with 1.0-1.4 px, noise peaks 3 px away took their place."""
    frame = read_frame(data_dir / "frames" / name)
    stars = detect_stars(frame, defects=openstartracker_defects, threshold_sigma=4.0)
    offset = nearest(stars, references(data_dir)[name])
    found = int(np.sum(offset < MATCH_PX))
    rank = np.array([np.argmin(np.hypot(stars.x - x, stars.y - y))
                     for x, y in references(data_dir)[name]])
    report(f"{name}: {len(stars)} detections at 4 sigma; reference {found}/{MATCHED[name]} "
           f"within {MATCH_PX} px; brightness ranks of the found ones: "
           f"{sorted(rank[offset < MATCH_PX].tolist())}")
    assert found >= MATCHED[name]
