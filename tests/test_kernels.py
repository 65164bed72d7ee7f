"""The compiled kernels of detection against plain numpy expressions of the same thing."""

import numpy as np
import pytest
from scipy.special import ndtr

from boresight.frames import cellstats, kernels
from boresight.frames.background import median3
from boresight.frames.centroid import windowed_centroids
from boresight.frames.detect import MIN_WINDOW_PX


@pytest.fixture
def image():
    return np.random.default_rng(5).normal(100, 10, (37, 53)).astype(np.float32)


def test_box3_sum_is_the_3x3_sum_scaled_to_nine_pixels_at_the_edges(image):
    padded = np.pad(image.astype(np.float64), 1, constant_values=np.nan)
    windows = np.stack([padded[j:j + image.shape[0], i:i + image.shape[1]]
                        for j in range(3) for i in range(3)])
    expected = 9.0 * np.nanmean(windows, axis=0)
    np.testing.assert_allclose(kernels.box3_sum(image), expected, rtol=1e-6)


@pytest.mark.parametrize("shape", [(37, 53), (1, 9), (9, 1), (2, 2)])
def test_cell_samples_are_the_pixels_and_their_3x3_sums_cell_by_cell(shape):
    image = np.random.default_rng(1).normal(100, 10, shape).astype(np.float32)
    rows = np.array([[0, shape[0] - 1], [shape[0] // 2, 0]])
    columns = np.array([[shape[1] - 1, 0, shape[1] // 2]])
    out = kernels.cell_samples(image, rows, columns)
    smooth = kernels.box3_sum(image)
    assert out.shape == (2, 2, 1, 6)
    for j in range(2):
        np.testing.assert_array_equal(out[0, j, 0], image[np.ix_(rows[j], columns[0])].ravel())
        np.testing.assert_allclose(out[1, j, 0], smooth[np.ix_(rows[j], columns[0])].ravel(),
                                   rtol=1e-6)


def test_find_peaks_are_the_strict_local_maxima_of_the_3x3_sum_above_the_threshold(image):
    raw = np.round(image / 5) * 5  # plateaus: ties must give one peak each
    image = kernels.box3_sum(raw)
    threshold = np.linspace(900, 935, image.shape[1], dtype=np.float32)
    along_x = np.stack([threshold, threshold + 5]).astype(np.float32)
    rows = np.zeros(image.shape[0], dtype=np.int64)
    fraction = np.linspace(0, 1, image.shape[0]).astype(np.float32)
    peaks, strength = kernels.find_peaks(raw, along_x, rows, fraction, 0, raw.shape[0])
    strips = [kernels.find_peaks(raw, along_x, rows, fraction, start, start + 10)
              for start in range(-5, raw.shape[0], 10)]
    np.testing.assert_array_equal(np.concatenate([s[0] for s in strips]), peaks)
    level = threshold[None, :] * (1 - fraction[:, None]) + (threshold[None, :] + 5) * fraction[
        :, None]
    padded = np.pad(image, 1, constant_values=-np.inf)
    h, w = image.shape
    index = np.arange(h * w).reshape(h, w)
    padded_index = np.pad(index, 1, constant_values=-1)
    is_peak = image > level
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dy == dx == 0:
                continue
            other = padded[1 + dy:1 + dy + h, 1 + dx:1 + dx + w]
            earlier = padded_index[1 + dy:1 + dy + h, 1 + dx:1 + dx + w] < index
            earlier &= padded_index[1 + dy:1 + dy + h, 1 + dx:1 + dx + w] >= 0
            is_peak &= ~((other > image) | ((other == image) & earlier))
    assert is_peak.sum() > 5
    np.testing.assert_array_equal(peaks, np.flatnonzero(is_peak))
    np.testing.assert_array_equal(strength, image.ravel()[peaks])


def _star(x0, y0, sigma, radius):
    grid = np.arange(-radius, radius + 1)
    fx = ndtr((grid + 0.5 - x0) / sigma) - ndtr((grid - 0.5 - x0) / sigma)
    fy = ndtr((grid + 0.5 - y0) / sigma) - ndtr((grid - 0.5 - y0) / sigma)
    return (1e4 * np.outer(fy, fx)).astype(np.float32)


@pytest.mark.parametrize("sigma", [0.7, 1.0, 1.5])
def test_windowed_centroid_of_pixel_integrated_gaussians(sigma):
    """With the detection's window (the PSF sigma, at least MIN_WINDOW_PX) the
    pixel-phase bias of undersampled stars stays within a few thousandths of a pixel."""
    rng = np.random.default_rng(2)
    truth = rng.uniform(-0.5, 0.5, (200, 2))
    window = max(sigma, MIN_WINDOW_PX)
    radius = int(np.ceil(3 * window)) + 1
    stamps = np.array([_star(x, y, sigma, radius) for x, y in truth])
    dx, dy = windowed_centroids(stamps, np.ones(stamps.shape, bool), window)
    assert np.abs(dx - truth[:, 0]).max() < 3e-3
    assert np.abs(dy - truth[:, 1]).max() < 3e-3


def test_a_window_as_narrow_as_an_undersampled_psf_is_biased():
    """Why MIN_WINDOW_PX: sigma 0.7 px seen through a 0.7 px window."""
    truth = np.linspace(-0.5, 0.5, 41)
    stamps = np.array([_star(x, 0.0, 0.7, 4) for x in truth])
    dx, _ = windowed_centroids(stamps, np.ones(stamps.shape, bool), 0.7)
    assert np.abs(dx - truth).max() > 0.02


def test_missing_pixels_are_rebuilt_by_symmetry():
    rng = np.random.default_rng(3)
    truth = rng.uniform(-0.5, 0.5, (60, 2))
    stamps = np.array([_star(x, y, 1.25, 5) for x, y in truth])
    usable = np.ones(stamps.shape, bool)
    for k in range(len(stamps)):  # one defect in the core, or the frame edge 3 px away
        if k % 2:
            usable[k, 5 + rng.integers(-1, 2), 5 + rng.integers(-1, 2)] = False
        else:
            usable[k, :, :2] = False
    lost = np.where(usable, stamps, 0.0)
    dx, dy = windowed_centroids(lost, usable, 1.25)
    assert np.hypot(dx - truth[:, 0], dy - truth[:, 1]).max() < 0.015


def test_lone_peaks_against_the_median_of_four_neighbours(image):
    rng = np.random.default_rng(8)
    px, py = rng.integers(0, 53, 200), rng.integers(0, 37, 200)
    image = image.copy()
    image[py[:100], px[:100]] += rng.uniform(0, 400, 100).astype(np.float32)
    background, noise = np.full(200, 100.0), np.full(200, 10.0)
    padded = np.pad(image.astype(np.float64), 1, mode="edge")
    around = np.sort(np.stack([padded[py, px + 1], padded[py + 2, px + 1],
                               padded[py + 1, px], padded[py + 1, px + 2]]), axis=0)
    neighbours = 0.5 * (around[1] + around[2]) - background
    peak = image[py, px] - background
    for limit, star in ((0.1, 0.0), (0.05, 0.35)):
        expected = (neighbours < peak - 3 * noise) & (
            (neighbours < limit * peak)
            | ((star > 0) & (neighbours - star * peak < -3 * np.sqrt(0.36 + star**2) * noise)))
        got = kernels.lone_peaks(image, px, py, background, noise, limit, star)
        assert np.array_equal(got, expected)


@pytest.mark.parametrize("offset", [(-1, 0), (-1, 1), (1, 2)])
def test_a_weak_hot_pixel_on_the_slope_of_a_star_is_repaired(offset):
    """A hot pixel of 8 % of the star's peak beside its core (too weak for the median
    test) stands above the PSF-curvature prediction and leaves the centroid alone."""
    sigma, radius = 1.25, 6
    star = 10000.0 * _star(0.23, -0.31, sigma, radius) / _star(0, 0, sigma, radius).max()
    image = (star + 100.0).astype(np.float32)
    j, i = radius + offset[1], radius + offset[0]
    hot = image.copy()
    hot[j, i] += 0.08 * 10000.0
    results = []
    for frame in (image, hot):
        results.append(kernels.measure_stars(
            frame, np.array([radius]), np.array([radius]), np.array([100.0]),
            np.array([1.0]), np.zeros((0, 0), np.bool_), 4, sigma, 0.45,
            1.0 / (sigma**2 + 1 / 12), 0.05, 5.0, 1e9, 3 * sigma, 8, 3e-4))
    shift = np.hypot(results[1][0] - results[0][0], results[1][1] - results[0][1])
    assert abs(results[0][0][0] - radius - 0.23) < 2e-3
    assert shift[0] < 0.003


def test_has_stronger_neighbour_is_the_weaker_of_each_close_pair():
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(9)
    points = rng.uniform(0, 200, (3000, 2))
    points[:50] = np.round(points[:50])  # pairs at exactly the radius, and ties
    points[50:100] = points[:50] + [3.0, 0.0]
    for radius in (0.5, 3.0, 7.5):
        expected = np.zeros(len(points), bool)
        pairs = cKDTree(points).query_pairs(radius, output_type="ndarray")
        expected[pairs.max(axis=1)] = True
        got = kernels.has_stronger_neighbour(points[:, 0].copy(), points[:, 1].copy(), radius)
        assert np.array_equal(got, expected)


@pytest.mark.parametrize("shape", [(3, 24, 32), (5, 7), (2, 3, 3), (1, 9, 3)])
def test_median3_is_the_3x3_median_of_the_mesh_continued_linearly(shape):
    """Against numpy: odd reflection at the edges, then the middle of the nine sorted
    values; small integers so that ties occur."""
    mesh = np.random.default_rng(2).integers(0, 6, shape).astype(np.float32)
    pad = [(0, 0)] * (mesh.ndim - 2) + [(1, 1), (1, 1)]
    padded = np.pad(mesh.astype(np.float64), pad, mode="reflect", reflect_type="odd")
    ny, nx = shape[-2:]
    stack = np.stack([padded[..., j:j + ny, i:i + nx] for j in range(3) for i in range(3)],
                     axis=-1)
    expected = np.sort(stack, axis=-1)[..., 4].astype(np.float32)
    np.testing.assert_array_equal(median3(mesh), expected)


@pytest.mark.parametrize("n", [1, 2, 3, 8, 63, 64, 65])
def test_sorted_median_and_mad_are_numpys_median_of_the_row_and_of_its_deviations(n):
    """Against numpy in float32, to the bit: sorted rows of Gaussian values, of small
    integers (ties, a MAD of 0) and with one side far off (the run of the nearest
    values away from the middle)."""
    rng = np.random.default_rng(n)
    rows = np.concatenate([rng.normal(100.0, 3.0, (40, n)),
                           rng.integers(0, 4, (40, n)).astype(float),
                           np.where(rng.random((40, n)) < 0.4, 1e4, rng.normal(0, 1, (40, n)))])
    rows = np.sort(rows.astype(np.float32), axis=1)

    def median(values):  # numpy's way: the mean of the two middle values, in float32
        middle = values.shape[1] // 2
        ordered = np.sort(values, axis=1)
        if values.shape[1] % 2:
            return ordered[:, middle]
        return np.float32(0.5) * (ordered[:, middle - 1] + ordered[:, middle])

    expected_median = median(rows)
    expected_mad = median(np.abs(rows - expected_median[:, None]))
    got_median, got_mad = cellstats.sorted_median_and_mad(rows)
    np.testing.assert_array_equal(got_median, expected_median)
    np.testing.assert_array_equal(got_mad, expected_mad)
    np.testing.assert_allclose(got_median, np.median(rows, axis=1), rtol=1e-6)


@pytest.mark.parametrize("shape", [(24, 32), (1, 5), (4, 1)])
def test_mesh_at_is_the_bilinear_interpolation_of_numpy(shape):
    """Mesh.at (compiled) against numpy's searchsorted and weights, to the bit: inside
    the cells' centres, beyond them (extrapolation) and on meshes one cell wide."""
    from boresight.frames.background import Mesh, interpolation_axis

    rng = np.random.default_rng(7)
    mesh = Mesh.for_frame((shape[0] * 32, shape[1] * 32), 32)
    values = rng.normal(100.0, 5.0, (2, *mesh.shape)).astype(np.float32)
    x = rng.uniform(-3, shape[1] * 32 + 3, 500).round(1)
    y = rng.uniform(-3, shape[0] * 32 + 3, 500).round(1)
    x0, tx = interpolation_axis(x, mesh.x_centres)
    y0, ty = interpolation_axis(y, mesh.y_centres)
    x1 = np.minimum(x0 + 1, len(mesh.x_centres) - 1)
    y1 = np.minimum(y0 + 1, len(mesh.y_centres) - 1)
    top = values[:, y0, x0] * (1 - tx) + values[:, y0, x1] * tx
    bottom = values[:, y1, x0] * (1 - tx) + values[:, y1, x1] * tx
    expected = top * (1 - ty) + bottom * ty
    np.testing.assert_array_equal(mesh.at(values, x, y), expected)
    np.testing.assert_array_equal(mesh.at(values[1], x, y), expected[1])
