"""The frame simulator: the ground truth of the detection and identification tests.

Real catalog, no mocks, fixed seeds; tolerances in pixels (or radians where a
direction is compared).
"""

import argparse
import json
import math
from dataclasses import fields, replace

import numpy as np
import pytest

from boresight.camera import CameraModel
from boresight.cli import simulate as simulate_cli
from boresight.errors import InputError
from boresight.frames.image import read_frame
from boresight.frames.simulate import (
    SimulationSettings,
    read_truth,
    render_stars,
    simulate_frame,
)
from boresight.geometry import angle_between, camera_from_pointing, unit_vectors
from boresight.units import DEG

PIXEL = 1.0
CAMERA = CameraModel(5100.0, 1024, 768)  # the CLI's default: 11.5° x 8.6°
ORION = camera_from_pointing(84.0 * DEG, -3.0 * DEG, 0.0)
NOISELESS = SimulationSettings(has_shot_noise=False, read_noise_e=0.0, prnu=0.0, sky_e=0.0)


def isolated_stars(stars, min_distance_px: float, margin_px: float, camera=CAMERA):
    """Return the rows of unsaturated in-frame stars with no other star within the distance."""
    distance = np.hypot(stars.x[:, None] - stars.x[None, :], stars.y[:, None] - stars.y[None, :])
    np.fill_diagonal(distance, np.inf)
    away = ((stars.x > margin_px) & (stars.x < camera.width - 1 - margin_px)
            & (stars.y > margin_px) & (stars.y < camera.height - 1 - margin_px))
    return np.flatnonzero(away & ~stars.is_saturated & (distance.min(axis=1) > min_distance_px))


def test_rendered_star_holds_its_flux_and_its_photocentre_is_exact():
    rng = np.random.default_rng(5)
    for x0, y0 in rng.uniform(20.0, 40.0, (20, 2)):
        image = render_stars(64, 64, [x0], [y0], [1e5], 1.2)
        rows, cols = np.mgrid[0:64, 0:64]
        assert image.sum() == pytest.approx(1e5, rel=1e-7)  # stamp of ±(ceil(5σ)+1) px
        assert abs((image * cols).sum() / image.sum() - x0) < 1e-6 * PIXEL
        assert abs((image * rows).sum() / image.sum() - y0) < 1e-6 * PIXEL


def test_noiseless_frame_star_sums_to_its_flux_with_its_centroid_at_the_truth(catalog):
    frame = simulate_frame(catalog, CAMERA, ORION, NOISELESS)
    stars = frame.truth.stars
    rows = isolated_stars(stars, min_distance_px=20, margin_px=10)
    rows = rows[(stars.g_mag[rows] > 4) & (stars.g_mag[rows] < 6)]  # 25,000 to 63,000 e-
    assert len(rows) >= 3
    settings = frame.truth.settings
    electrons = (frame.pixels - settings.effective_bias_adu) * settings.effective_gain_e_per_adu
    for row in rows:
        ix, iy = round(stars.x[row]), round(stars.y[row])
        stamp = electrons[iy - 8:iy + 9, ix - 8:ix + 9]
        dy, dx = np.mgrid[-8:9, -8:9]
        # Each pixel is rounded to 1 ADU, and wing pixels under half an ADU round to nothing.
        rounding_e = 0.5 * settings.effective_gain_e_per_adu * stamp.size
        assert stamp.sum() == pytest.approx(stars.flux_e[row], abs=rounding_e)
        assert abs(ix + (stamp * dx).sum() / stamp.sum() - stars.x[row]) < 0.001 * PIXEL
        assert abs(iy + (stamp * dy).sum() / stamp.sum() - stars.y[row]) < 0.001 * PIXEL


def test_truth_positions_follow_the_papers_formula_18(catalog):
    camera = CameraModel(4800.0, 1000, 800, principal_point_px=(507.25, 391.75))
    R = camera_from_pointing(210.0 * DEG, 35.0 * DEG, 40.0 * DEG)
    stars = simulate_frame(catalog, camera, R).truth.stars
    assert len(stars.x) > 100
    for row in np.linspace(0, len(stars.x) - 1, 7).astype(int):
        ra, dec = catalog.stars.ra_rad[stars.catalog_row[row]], \
            catalog.stars.dec_rad[stars.catalog_row[row]]
        e = [math.cos(dec) * math.cos(ra), math.cos(dec) * math.sin(ra), math.sin(dec)]
        f = [sum(R[i][k] * e[k] for k in range(3)) for i in range(3)]
        assert abs(stars.x[row] - (4800.0 * f[0] / f[2] + 507.25)) < 1e-9 * PIXEL
        assert abs(stars.y[row] - (4800.0 * f[1] / f[2] + 391.75)) < 1e-9 * PIXEL
        assert stars.source_id[row] == catalog.stars.source_id[stars.catalog_row[row]]


def test_distorted_truth_unprojects_to_the_star_direction(catalog):
    camera = CameraModel(5100.0, 1024, 768, radial=(-0.6, 2.0), tangential=(3e-4, -2e-4))
    R = camera_from_pointing(300.0 * DEG, -60.0 * DEG, 200.0 * DEG)
    stars = simulate_frame(catalog, camera, R).truth.stars
    f = catalog.stars.vectors[stars.catalog_row] @ R.T
    pinhole_x = 5100.0 * f[:, 0] / f[:, 2] + 511.5
    assert np.abs(stars.x - pinhole_x).max() > 3 * PIXEL  # the distortion is not negligible
    assert angle_between(camera.unproject(stars.x, stars.y), f).max() < 1e-6


@pytest.mark.parametrize(("ra_deg", "dec_deg", "roll_deg"), [
    (0.0, 90.0, 0.0), (137.0, 90.0, 75.0), (0.0, -90.0, 10.0), (250.0, -90.0, 300.0),
    (0.0, 15.0, 0.0), (360.0, 15.0, 0.0), (359.99, -41.0, 120.0), (0.01, 62.0, 33.0),
])
def test_star_nearest_the_axis_is_the_catalogs_nearest(catalog, ra_deg, dec_deg, roll_deg):
    R = camera_from_pointing(ra_deg * DEG, dec_deg * DEG, roll_deg * DEG)
    stars = simulate_frame(catalog, CAMERA, R).truth.stars
    cx, cy = CAMERA.principal_point_px
    nearest_in_frame = np.argmin(np.hypot(stars.x - cx, stars.y - cy))  # r = Φ tan θ
    axis = unit_vectors(ra_deg * DEG, dec_deg * DEG)
    nearest_in_sky = np.argmin(angle_between(catalog.stars.vectors, axis))
    assert stars.catalog_row[nearest_in_frame] == nearest_in_sky


def test_ra_zero_and_360_give_the_same_frame(catalog):
    first = simulate_frame(catalog, CAMERA, camera_from_pointing(0.0, 15.0 * DEG, 0.0))
    second = simulate_frame(catalog, CAMERA, camera_from_pointing(2 * np.pi, 15.0 * DEG, 0.0))
    assert np.array_equal(first.truth.stars.source_id, second.truth.stars.source_id)
    assert np.abs(first.truth.stars.x - second.truth.stars.x).max() < 1e-6 * PIXEL
    assert np.abs(first.pixels.astype(int) - second.pixels).max() <= 1


def test_same_seeds_give_identical_frames_and_other_seeds_other_noise(catalog):
    settings = SimulationSettings(hot_pixels_per_mp=20, cold_pixels_per_mp=5, false_objects=0.05)
    first = simulate_frame(catalog, CAMERA, ORION, settings, seed=3, sensor_seed=8)
    again = simulate_frame(catalog, CAMERA, ORION, settings, seed=3, sensor_seed=8)
    other = simulate_frame(catalog, CAMERA, ORION, settings, seed=4, sensor_seed=8)
    assert np.array_equal(first.pixels, again.pixels)
    assert np.array_equal(first.truth.false_objects.x, again.truth.false_objects.x)
    assert not np.array_equal(first.pixels, other.pixels)
    assert np.array_equal(first.truth.stars.x, other.truth.stars.x)


def test_defects_and_flat_belong_to_the_sensor_not_the_pointing(catalog):
    settings = SimulationSettings(hot_pixels_per_mp=30, cold_pixels_per_mp=10, vignetting=0.2)
    here = simulate_frame(catalog, CAMERA, ORION, settings, seed=1, sensor_seed=42)
    elsewhere = simulate_frame(catalog, CAMERA, camera_from_pointing(1.0, 0.7, 2.0), settings,
                               seed=2, sensor_seed=42)
    other_sensor = simulate_frame(catalog, CAMERA, ORION, settings, seed=1, sensor_seed=43)
    for field in fields(here.truth.defects):
        assert np.array_equal(getattr(here.truth.defects, field.name),
                              getattr(elsewhere.truth.defects, field.name))
    assert np.array_equal(here.truth.flat, elsewhere.truth.flat)
    assert not np.array_equal(here.truth.defects.hot_x, other_sensor.truth.defects.hot_x)
    assert not np.array_equal(here.truth.flat, other_sensor.truth.flat)


def test_defects_change_only_their_own_pixels(catalog):
    settings = SimulationSettings(hot_pixels_per_mp=50, cold_pixels_per_mp=20)
    clean = simulate_frame(catalog, CAMERA, ORION, replace(settings, hot_pixels_per_mp=0,
                                                           cold_pixels_per_mp=0))
    frame = simulate_frame(catalog, CAMERA, ORION, settings)
    defects = frame.truth.defects
    megapixels = CAMERA.width * CAMERA.height / 1e6
    assert len(defects.hot_x) == round(50 * megapixels) == 39
    assert len(defects.cold_x) == round(20 * megapixels) == 16
    changed = frame.pixels != clean.pixels
    assert not (changed & ~defects.mask(CAMERA.height, CAMERA.width)).any()
    before = clean.pixels.astype(float)
    hot = np.minimum(before[defects.hot_y, defects.hot_x] + defects.hot_adu, 65535)
    assert np.abs(frame.pixels[defects.hot_y, defects.hot_x] - hot).max() <= 1
    cold = before[defects.cold_y, defects.cold_x] * defects.cold_factor
    assert np.abs(frame.pixels[defects.cold_y, defects.cold_x] - cold).max() <= 1
    low, high = settings.effective_hot_pixel_range_adu
    assert defects.hot_adu.min() >= low and defects.hot_adu.max() <= high


def test_false_objects_are_a_fraction_of_the_stars_with_star_fluxes(catalog):
    frame = simulate_frame(catalog, CAMERA, ORION, SimulationSettings(false_objects=0.05))
    stars, extras = frame.truth.stars, frame.truth.false_objects
    assert len(extras.x) == round(0.05 * stars.is_inside.sum())
    assert np.all((extras.x >= 0) & (extras.x <= 1023) & (extras.y >= 0) & (extras.y <= 767))
    assert set(extras.flux_e) <= set(stars.flux_e[stars.is_inside])


def test_default_photometry_saturates_bright_and_detects_faint_stars(catalog):
    R = camera_from_pointing(101.287 * DEG, -16.716 * DEG, 0.0)  # Sirius
    frame = simulate_frame(catalog, CAMERA, R)
    stars = frame.truth.stars
    sirius = np.flatnonzero(stars.source_id == -32349)[0]
    assert stars.is_saturated[sirius]
    assert frame.pixels[round(stars.y[sirius]), round(stars.x[sirius])] == 65535
    assert frame.pixels.dtype == np.uint16 and frame.to_frame().saturation_level == 65535
    faint = (stars.g_mag > 8.9) & (stars.g_mag < 9.1) & stars.is_inside
    assert 8 < np.median(stars.snr[faint]) < 12
    eight_bit = simulate_frame(catalog, CAMERA, R, SimulationSettings(bit_depth=8))
    assert eight_bit.pixels.dtype == np.uint8 and eight_bit.pixels.max() == 255
    assert eight_bit.truth.stars.is_saturated[sirius]


def test_mirrored_camera_flips_x_about_the_principal_point(catalog):
    mirrored_camera = replace(CAMERA, parity=-1)
    upright = simulate_frame(catalog, CAMERA, ORION, NOISELESS).truth.stars
    mirrored = simulate_frame(catalog, mirrored_camera, ORION, NOISELESS)
    stars = mirrored.truth.stars
    assert np.array_equal(stars.source_id, upright.source_id)
    cx = CAMERA.principal_point_px[0]
    assert np.abs(stars.x - (2 * cx - upright.x)).max() < 1e-9 * PIXEL
    assert np.abs(stars.y - upright.y).max() < 1e-9 * PIXEL
    upright_image = render_stars(1024, 768, upright.x, upright.y, upright.flux_e, 1.2)
    mirrored_image = render_stars(1024, 768, stars.x, stars.y, stars.flux_e, 1.2)
    assert np.abs(mirrored_image - upright_image[:, ::-1]).max() < 1e-6


@pytest.mark.parametrize("name", ["frame.fits", "frame.png", "frame.tiff", "eight.png"])
def test_written_frame_and_truth_read_back_identical(catalog, tmp_path, name):
    settings = SimulationSettings(hot_pixels_per_mp=10, cold_pixels_per_mp=5, false_objects=0.05,
                                  sky_gradient_e_per_px=(0.05, -0.02), sky_structure_e=10.0,
                                  vignetting=0.1, bit_depth=8 if name == "eight.png" else 16)
    camera = CameraModel(2500.0, 500, 380, radial=(-0.2,), parity=-1)
    R = camera_from_pointing(12.0 * DEG, 89.5 * DEG, 33.0 * DEG)
    frame = simulate_frame(catalog, camera, R, settings, seed=11, sensor_seed=12)
    image_path, truth_path = frame.write(tmp_path / name)
    assert truth_path == tmp_path / (name.split(".")[0] + ".truth.json")
    assert np.array_equal(read_frame(image_path).pixels, frame.pixels.astype(np.float32))
    assert read_frame(image_path).bit_depth == settings.bit_depth
    truth = read_truth(truth_path)
    for table in ("stars", "false_objects", "defects"):
        for field in fields(getattr(truth, table)):
            written = getattr(getattr(frame.truth, table), field.name)
            read = getattr(getattr(truth, table), field.name)
            assert read.dtype.kind == written.dtype.kind and np.array_equal(read, written)
    assert np.array_equal(truth.flat, frame.truth.flat)
    assert np.array_equal(truth.sky_e, frame.truth.sky_e)
    assert np.array_equal(truth.camera_from_icrs, R)
    assert truth.camera == camera and truth.settings == settings
    assert (truth.seed, truth.sensor_seed) == (11, 12)
    data = json.loads(truth_path.read_text())
    assert data["camera_from_icrs"] == R.tolist()
    assert data["pointing_deg"]["dec_deg"] == pytest.approx(89.5, abs=1e-9)
    assert data["pointing_deg"]["roll_deg"] == pytest.approx(33.0, abs=1e-9)


def test_bad_settings_and_rotations_raise_input_errors(catalog):
    with pytest.raises(InputError, match="psf_sigma_px"):
        SimulationSettings(psf_sigma_px=0.0)
    with pytest.raises(InputError, match="bit_depth"):
        SimulationSettings(bit_depth=12)
    with pytest.raises(InputError, match="read_noise_e"):
        SimulationSettings(read_noise_e=float("nan"))
    with pytest.raises(InputError, match="proper rotation"):
        simulate_frame(catalog, CAMERA, ORION * [[-1.0], [1.0], [1.0]])


def simulate_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="boresight")
    simulate_cli.register(parser.add_subparsers(dest="command"))
    return parser


def test_cli_writes_the_frame_and_prints_json(tmp_path, capsys):
    parser = simulate_parser()
    args = parser.parse_args(["simulate", "-o", str(tmp_path / "f.fits"), "--json"])
    assert args.run(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["stars_in_frame"] > 1000 and summary["brightest_g_mag"] < 2.5
    assert summary["image"] == str(tmp_path / "f.fits")
    assert read_frame(tmp_path / "f.fits").width == 1024
    assert len(read_truth(tmp_path / "f.truth.json").stars.x) == summary["stars_rendered"]


@pytest.mark.parametrize(("flags", "named"), [
    (["--focal-length-px", "-5"], "--focal-length-px"),
    (["--dec-deg", "95"], "--dec-deg"),
    (["-o", "frame.jpg"], "-o frame.jpg"),
    (["--psf-sigma-px", "-1"], "--psf-sigma-px"),
    (["--radial", "1", "2", "3", "4"], "--radial"),
])
def test_cli_bad_values_name_the_flag(tmp_path, flags, named):
    argv = ["simulate", "-o", str(tmp_path / "f.fits"), *flags]
    args = simulate_parser().parse_args(argv)
    with pytest.raises(InputError, match=named):
        args.run(args)
    assert not (tmp_path / "f.fits").exists()
