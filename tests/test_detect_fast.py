"""The single-pass detection (boresight.frames.fast): its compiled kernels against
numpy and scipy, its accuracy on simulated frames (the real catalog through the
simulator), hot pixels, and the real frames."""

import numpy as np
import pytest
from scipy import ndimage

from boresight.api import detect_stars, detect_stars_fast, read_frame
from boresight.errors import InputError
from boresight.frames import regions
from boresight.frames.background import CROWDED_EXCESS, Mesh, pixel_axis, robust_statistics
from boresight.frames.detect import _neighbour_ratio
from boresight.frames.image import frame_from_array

from .test_detect_real import MATCH_PX as REAL_MATCH_PX
from .test_detect_real import MATCHED, nearest, references
from .test_detect_simulated import (
    MATCH_PX,
    POINTINGS,
    clean_truth,
    hot_pixels_reported,
    is_real_detection,
    match,
    rms,
    simulated,
)

# Measured on these frames (PSF sigma 0.7, 1, 1.25, 1.5 px): RMS at SNR >= 50 0.026-0.055
# px, completeness at SNR >= 10 98.0-100 %, false detections 0.1-0.6 %; tetra3rs's
# extract_centroids_fast on the same frames: 0.034-0.167 px, 70-95 % (README).
PSF_SIGMAS_PX = (0.7, 1.0, 1.25, 1.5)
BRIGHT_RMS_PX = 0.06
COMPLETENESS = 0.975


def _random_mask(rng, shape, density):
    return rng.random(shape) < density


@pytest.mark.parametrize("seed", range(6))
def test_label_pixels_matches_scipy(seed):
    rng = np.random.default_rng(seed)
    mask = _random_mask(rng, (40 + seed, 57), (0.05, 0.2, 0.45)[seed % 3])
    ys, xs = np.nonzero(mask)  # raster order
    labels, count = regions.label_pixels(xs.astype(np.int32), ys.astype(np.int32))
    expected, n_expected = ndimage.label(mask, structure=np.ones((3, 3)))
    assert count == n_expected
    # The same partition of the pixels (numbering may differ).
    pairs = set(zip(labels.tolist(), expected[ys, xs].tolist(), strict=True))
    assert len(pairs) == count


def test_region_moments_match_numpy():
    rng = np.random.default_rng(3)
    mask = _random_mask(rng, (30, 31), 0.3)
    ys, xs = np.nonzero(mask)
    values = rng.normal(10, 3, len(xs)).astype(np.float32)
    labels, count = regions.label_pixels(xs.astype(np.int32), ys.astype(np.int32))
    sums, brightest = regions.region_moments(xs.astype(np.int32), ys.astype(np.int32),
                                             values, labels, count)
    v = values.astype(np.float64)
    for column, weight in enumerate([np.ones_like(v), v, v * xs, v * ys, v * xs**2, v * ys**2]):
        np.testing.assert_allclose(sums[:, column], np.bincount(labels, weight, count),
                                   rtol=1e-12, atol=1e-9)
    for region in range(count):
        members = np.flatnonzero(labels == region)
        assert brightest[region] == members[np.argmax(values[members])]


def test_lit_pixels_match_numpy():
    rng = np.random.default_rng(5)
    image = rng.normal(100, 5, (50, 70)).astype(np.float32)
    level = rng.normal(100, 1, (4, 70)).astype(np.float32)
    noise = rng.uniform(4, 6, (4, 70)).astype(np.float32)
    threshold = level + 2.0 * noise
    lower = np.minimum(np.arange(50) // 15, 2).astype(np.int64)
    fraction = (np.arange(50) % 15 / 15.0 - 0.2).astype(np.float32)  # extrapolates too
    xs, ys, values, sigmas, count = regions.lit_pixels(image, level, noise, threshold, lower,
                                                       fraction, 0, 50, 10_000)

    def blend(mesh):
        t = fraction[:, None]
        return mesh[lower] * (np.float32(1) - t) + mesh[lower + 1] * t

    lit = image > blend(threshold)
    ey, ex = np.nonzero(lit)
    assert count == len(ex) > 0
    np.testing.assert_array_equal(xs[:count], ex)
    np.testing.assert_array_equal(ys[:count], ey)
    np.testing.assert_allclose(values[:count], (image - blend(level))[lit], atol=1e-4)
    np.testing.assert_allclose(sigmas[:count], blend(noise)[lit], rtol=1e-6)
    # Too little room: −1, never a partial list taken for the whole.
    assert regions.lit_pixels(image, level, noise, threshold, lower, fraction, 0, 50,
                              count - 1)[4] == -1
    # Rows split in strips give the same pixels.
    parts = [regions.lit_pixels(image, level, noise, threshold, lower, fraction, a, b, 10_000)
             for a, b in ((0, 17), (17, 50))]
    np.testing.assert_array_equal(np.concatenate([p[0][:p[4]] for p in parts]), ex)


def test_cell_background_matches_robust_statistics():
    rng = np.random.default_rng(8)
    samples = rng.normal(100, 5, (3, 4, 128)).astype(np.float32)
    samples[0, 0, :40] += 3000  # a star in a cell
    boxes = (9 * 100 + 15 * rng.normal(size=(3, 4, 32))).astype(np.float32)
    expected_level, expected_noise = robust_statistics(samples.copy())
    expected_box = robust_statistics(boxes.copy())[1]
    samples.sort(axis=-1)
    boxes.sort(axis=-1)
    level, noise, is_flat, tail, box_factor = regions.cell_background(samples, boxes, 2.0,
                                                                     CROWDED_EXCESS)
    np.testing.assert_array_equal(level, expected_level)
    np.testing.assert_allclose(noise, expected_noise, rtol=1e-6)
    assert not is_flat
    above = samples > (expected_level + 2 * expected_noise)[..., None]
    assert tail == pytest.approx(above.mean())
    assert box_factor == pytest.approx(max(np.median(expected_box / (3 * expected_noise)), 1),
                                       rel=1e-5)
    # A crowded sky (the sums' tail far above the pixels'): the clipped statistics.
    crowded = boxes + np.where(np.arange(32) >= 26, 200, 0).astype(np.float32)
    level, noise = regions.cell_background(samples, crowded, 2.0, CROWDED_EXCESS)[:2]
    clipped_level, clipped_noise = robust_statistics(samples.copy(), clipped=True)
    np.testing.assert_allclose(level, clipped_level, rtol=1e-6)
    np.testing.assert_allclose(noise, clipped_noise, rtol=1e-5)


def test_compiled_twins_match_their_numpy_originals():
    for sigma in (0.3, 0.4, 0.7, 1.2, 2.5, 6.0):
        assert regions._neighbour_ratio(sigma) == pytest.approx(_neighbour_ratio(sigma),
                                                                rel=1e-12)
    mesh = Mesh.for_frame((200, 333), 64, 16, 2)
    values = np.random.default_rng(9).normal(100, 3, mesh.shape).astype(np.float32)
    np.testing.assert_allclose(regions._along_x(values, *pixel_axis(333, mesh.x_centres)),
                               mesh.along_x(values, 333), rtol=1e-6)


def test_a_lone_star_is_found_where_it_is():
    y, x = np.mgrid[0:128, 0:160]
    star = 2000 * np.exp(-((x - 80.3) ** 2 + (y - 50.8) ** 2) / (2 * 1.2**2))
    noise = np.random.default_rng(1).normal(0, 5, x.shape)
    stars = detect_stars_fast(frame_from_array((100 + star + noise).astype(np.float32)))
    assert len(stars) == 1
    assert np.hypot(stars.x[0] - 80.3, stars.y[0] - 50.8) < 0.05
    assert abs(stars.background[0] - 100) < 2
    assert 1.0 < stars.psf_sigma_px < 1.4


@pytest.mark.parametrize("psf_sigma_px", PSF_SIGMAS_PX)
def test_accuracy_and_completeness_on_simulated_frames(catalog, psf_sigma_px, report):
    errors, snrs, detectable, found_all, false, true = [], [], [], [], 0, 0
    for k in range(len(POINTINGS)):
        sim = simulated(catalog, psf_sigma_px, k)
        stars = detect_stars_fast(sim.to_frame())
        truth = sim.truth
        good = clean_truth(truth, 3 * psf_sigma_px + 2)
        nearest_star, distance = match(stars, truth.stars.x[good], truth.stars.y[good])
        found = distance < MATCH_PX
        errors.append(distance[found])
        snrs.append(truth.stars.snr[good][found])
        detectable.append(truth.stars.snr[good])
        found_all.append(found)
        real = is_real_detection(stars, truth)
        false += int(np.sum(~real))
        true += int(np.sum(real))
    errors, snrs = np.concatenate(errors), np.concatenate(snrs)
    detectable, found_all = np.concatenate(detectable), np.concatenate(found_all)
    bright, ten = snrs >= 50, (snrs >= 8) & (snrs < 12.5)
    completeness = found_all[detectable >= 10].mean()
    report(f"fast detection, PSF sigma {psf_sigma_px} px: RMS {rms(errors[bright]):.4f} px at "
           f"SNR >= 50 ({bright.sum()} stars), {rms(errors[ten]):.3f} px at SNR 8-12.5; "
           f"{completeness:.2%} of SNR >= 10 detected; {false} false for {true} true")
    assert bright.sum() >= 30
    assert rms(errors[bright]) <= BRIGHT_RMS_PX
    assert completeness >= COMPLETENESS
    assert false <= 0.01 * true


@pytest.mark.parametrize("psf_sigma_px", (0.7, 1.5))
def test_position_sigma_is_near_the_errors(catalog, psf_sigma_px, report):
    """StarList.position_sigma_px weights the solve: the centre of light's errors over it
    (per axis) have an RMS of 1.15-1.5 from SNR 5 to 100 (the windowed centroid's:
    0.9-1.4), so it stays a fair weight."""
    normalised, snrs = [], []
    for k in range(len(POINTINGS)):
        sim = simulated(catalog, psf_sigma_px, k)
        stars, truth = detect_stars_fast(sim.to_frame()), sim.truth
        good = clean_truth(truth, 3 * psf_sigma_px + 2)
        nearest_star, distance = match(stars, truth.stars.x[good], truth.stars.y[good])
        i, found = nearest_star[distance < MATCH_PX], distance < MATCH_PX
        sigma = stars.position_sigma_px()[i]
        normalised.append(np.r_[(stars.x[i] - truth.stars.x[good][found]) / sigma,
                                (stars.y[i] - truth.stars.y[good][found]) / sigma])
        snrs.append(np.tile(truth.stars.snr[good][found], 2))
    z, snr = np.concatenate(normalised), np.concatenate(snrs)
    for low, high in ((5, 20), (20, 100)):
        band = (snr >= low) & (snr < high)
        spread = rms(z[band])
        report(f"fast detection, PSF sigma {psf_sigma_px} px, SNR {low}-{high}: errors / "
               f"position_sigma_px RMS {spread:.2f} per axis ({band.sum()} values)")
        assert 0.7 <= spread <= 1.7


def test_hot_pixels_are_never_reported_as_stars(catalog, report):
    reported, rejected, total = hot_pixels_reported(
        [simulated(catalog, 1.25, k, 1000.0) for k in range(len(POINTINGS))],
        detect_stars_fast)
    report(f"fast detection: {total} hot pixels injected (1000 per MP), {rejected} rejected as "
           f"defects, {reported} reported as stars")
    assert rejected > 0.5 * total
    assert reported == 0


def test_skewed_noise_is_handed_to_detect_stars():
    """Noise clipped at zero (8-bit frames of a dark sky) lights far more pixels than a
    per-pixel threshold assumes; the windowed detection takes such frames."""
    rng = np.random.default_rng(2)
    pixels = np.clip(rng.normal(0.5, 2.0, (200, 240)), 0, None) ** 1.5
    y, x = np.mgrid[0:200, 0:240]
    pixels += 200 * np.exp(-((x - 120.4) ** 2 + (y - 90.6) ** 2) / (2 * 1.3**2))
    frame = frame_from_array(pixels.astype(np.float32))
    fast, windowed = detect_stars_fast(frame), detect_stars(frame)
    for name, values in fast.columns().items():
        np.testing.assert_array_equal(values, windowed.columns()[name], err_msg=name)
    assert np.hypot(fast.x[0] - 120.4, fast.y[0] - 90.6) < 0.1


@pytest.mark.parametrize("blur_px", [0.0, 0.7, 1.0])
def test_noise_correlated_between_pixels_makes_no_stars(blur_px):
    """Resampled or debayered frames: the noise of neighbours correlates, and a 3×3 sum
    of it is up to three times noisier than independent pixels make it."""
    white = np.random.default_rng(4).normal(0, 1, (384, 512))
    noise = ndimage.gaussian_filter(white, blur_px) if blur_px else white
    frame = frame_from_array((100 + 5 * noise / noise.std()).astype(np.float32))
    assert len(detect_stars_fast(frame)) == 0


def test_quantised_quiet_sky_is_handed_to_detect_stars():
    """An 8-bit frame whose sky is one count most of the time: the cells' MAD is 0 (the
    clipped scatter of robust_statistics stands in, 0.28 counts), and one count above
    the sky is 3.6 of it, which 5 % of the pixels reach: the noise is not what a
    per-pixel threshold assumes."""
    rng = np.random.default_rng(7)
    y, x = np.mgrid[0:192, 0:256]
    light = 120 * np.exp(-((x - 100.3) ** 2 + (y - 80.7) ** 2) / (2 * 1.2**2))
    pixels = np.rint(10 + light + rng.normal(0, 0.3, x.shape)).clip(0, 255).astype(np.uint8)
    frame = frame_from_array(pixels, 8, 255.0)
    fast, windowed = detect_stars_fast(frame), detect_stars(frame)
    for name, values in fast.columns().items():
        np.testing.assert_array_equal(values, windowed.columns()[name], err_msg=name)
    assert np.hypot(fast.x[0] - 100.3, fast.y[0] - 80.7) < 0.1


def test_heavy_tailed_noise_is_handed_to_detect_stars():
    """Noise whose tails light many more pixels than Gaussian noise, though its 2-sigma
    tail looks ordinary, is handed over after the pass."""
    noise = np.random.default_rng(6).standard_t(2, (300, 400))
    frame = frame_from_array((100 + 3 * noise).astype(np.float32))
    fast, windowed = detect_stars_fast(frame), detect_stars(frame)
    for name, values in fast.columns().items():
        np.testing.assert_array_equal(values, windowed.columns()[name], err_msg=name)


@pytest.mark.parametrize("bad", [dict(threshold_sigma=0), dict(pixel_sigma=float("nan")),
                                 dict(cell_px=40)])
def test_bad_settings_are_refused(bad):
    frame = frame_from_array(np.random.default_rng(0).normal(0, 1, (64, 64)).astype(np.float32))
    with pytest.raises(InputError):
        detect_stars_fast(frame, **bad)


@pytest.mark.real_data
@pytest.mark.parametrize("name", [n for n in MATCHED if n.startswith("tetra3")])
def test_tetra3_frames(data_dir, name, report):
    """Every star astrometry.net identified is found, and the brightest stars sit where
    the windowed centroid puts them."""
    frame = read_frame(data_dir / "frames" / name)
    fast, windowed = detect_stars_fast(frame), detect_stars(frame)
    offset = nearest(fast, references(data_dir)[name])
    found = int(np.sum(offset < REAL_MATCH_PX))
    to_windowed = nearest(fast, np.column_stack([windowed.x[:20], windowed.y[:20]]))
    report(f"{name}, fast detection: {len(fast)} stars; reference {found}/{MATCHED[name]} "
           f"within {REAL_MATCH_PX} px, median {np.median(offset):.3f} px; the windowed "
           f"centroid's 20 brightest within {np.max(to_windowed):.3f} px")
    assert found >= MATCHED[name]
    assert np.median(offset) < 0.15
    assert np.max(to_windowed) < 0.3
