"""Defect maps from a series of simulated frames of one sensor: hot and cold pixels
against the simulator's truth, the flat field against the true PRNU, and the file."""

import numpy as np
import pytest

from boresight.api import (
    DEG,
    CameraModel,
    InputError,
    build_defect_map,
    camera_from_pointing,
    read_defect_map,
    repair_pixels,
    write_defect_map,
)
from boresight.frames.simulate import SimulationSettings, simulate_frame

CAMERA = CameraModel(2600.0, 512, 384)
POINTINGS = [(15, 20), (75, -40), (140, 5), (210, 60), (280, -10), (330, 35), (100, 70)]


@pytest.fixture(scope="module")
def series(catalog):
    # A bright sky (2000 e-) so that the sensitivity can be measured on it.
    settings = SimulationSettings(sky_e=2000.0, prnu=0.02, hot_pixels_per_mp=800.0,
                                  cold_pixels_per_mp=300.0)
    return [simulate_frame(catalog, CAMERA, camera_from_pointing(ra * DEG, dec * DEG, 0.0),
                           settings, seed=k, sensor_seed=21)
            for k, (ra, dec) in enumerate(POINTINGS)]


def test_hot_and_cold_pixels_match_the_truth(series, report):
    defects = build_defect_map([s.to_frame() for s in series])
    truth = series[0].truth.defects
    hot = np.zeros(defects.shape, bool)
    hot[truth.hot_y, truth.hot_x] = True
    cold = np.zeros(defects.shape, bool)
    # A cold pixel multiplies its value by 0-0.3: all are far below the sky.
    cold[truth.cold_y, truth.cold_x] = True
    # Hot pixels are drawn from 512 ADU up; the pixel-to-pixel noise on this sky (shot,
    # read and the 2 % PRNU) is ~240 ADU, so the weakest are below the 5-sigma
    # threshold.  Those above 7 sigma must all be found.
    settings = series[0].truth.settings
    noise_adu = np.sqrt(settings.sky_e + settings.read_noise_e**2
                        + (settings.prnu * settings.sky_e) ** 2) / settings.effective_gain_e_per_adu
    strong = truth.hot_adu > 7 * noise_adu
    found_strong = defects.hot[truth.hot_y[strong], truth.hot_x[strong]]
    report(f"defect map from {len(series)} frames: hot {np.sum(defects.hot & hot)}/{hot.sum()} "
           f"found ({found_strong.sum()}/{strong.sum()} of those above 7 sigma), "
           f"{np.sum(defects.hot & ~hot)} false; cold {np.sum(defects.cold & cold)}/"
           f"{cold.sum()} found, {np.sum(defects.cold & ~cold)} false")
    assert found_strong.all()
    assert np.sum(defects.cold & cold) == cold.sum()
    assert np.sum(defects.hot & ~hot) + np.sum(defects.cold & ~cold) <= 2


def test_flat_field_recovers_the_pixel_response(series, report):
    defects = build_defect_map([s.to_frame() for s in series])
    assert defects.flat is not None
    truth = series[0].truth.flat
    good = ~defects.defective
    true_prnu = truth[good] / np.median(truth[good])
    error = defects.flat[good] - true_prnu
    # Each frame's sky noise is sqrt(2000) = 2.2 % per pixel; the median of 7 frames
    # leaves about 1 %; the PRNU to be measured is 2 %.
    report(f"flat field from {len(series)} frames: RMS error {np.std(error):.4f} against a "
           f"PRNU of {np.std(true_prnu):.4f}; correlation "
           f"{np.corrcoef(defects.flat[good], true_prnu)[0, 1]:.3f}")
    assert np.std(error) < 0.6 * np.std(true_prnu)
    assert np.corrcoef(defects.flat[good], true_prnu)[0, 1] > 0.8


def test_no_flat_from_a_dark_sky(catalog):
    settings = SimulationSettings(sky_e=2.0, read_noise_e=5.0)
    frames = [simulate_frame(catalog, CAMERA, camera_from_pointing(ra * DEG, dec * DEG, 0.0),
                             settings, seed=k).to_frame() for k, (ra, dec) in
              enumerate(POINTINGS[:3])]
    assert build_defect_map(frames).flat is None


def test_defect_map_file_round_trip(series, tmp_path):
    defects = build_defect_map([s.to_frame() for s in series[:5]])
    path = tmp_path / "map.fits"
    write_defect_map(path, defects)
    again = read_defect_map(path)
    np.testing.assert_array_equal(again.hot, defects.hot)
    np.testing.assert_array_equal(again.cold, defects.cold)
    np.testing.assert_array_equal(again.flat, defects.flat)
    assert again.frames == 5


def test_correct_does_not_touch_its_input_and_checks_the_size(series):
    defects = build_defect_map([s.to_frame() for s in series[:5]])
    frame = series[0].to_frame()
    before = frame.pixels.copy()
    corrected = defects.correct(frame.pixels)
    np.testing.assert_array_equal(frame.pixels, before)
    assert not np.array_equal(corrected, before)
    with pytest.raises(InputError, match="defect map is 512x384"):
        defects.correct(np.zeros((10, 10), np.float32))


def test_repair_fills_clusters_from_their_good_neighbours():
    image = np.full((20, 20), 5.0, dtype=np.float32)
    bad = np.zeros((20, 20), bool)
    bad[8:12, 8:12] = True  # a 4x4 cluster: the 3x3 neighbourhood of its centre is all bad
    image[bad] = 1e4
    repaired = repair_pixels(image.copy(), bad)
    np.testing.assert_allclose(repaired, 5.0)
