"""Mesh statistics of the background against a per-cell numpy expression."""

import numpy as np
import pytest

from boresight.frames import background, kernels
from boresight.frames.background import (
    MAD_TO_SIGMA,
    CellStatistics,
    Mesh,
    cell_statistics,
    estimate_background,
    is_crowded,
    robust_statistics,
    sky_statistics,
)


def test_robust_statistics_are_the_median_and_mad_of_each_cell():
    rng = np.random.default_rng(3)
    samples = rng.normal(50, 4, (3, 4, 64)).astype(np.float32)
    samples[0, 0] = 0.0  # all but one zero: the MAD is 0, the RMS deviation stands in
    samples[0, 0, 5] = 9.0
    expected = samples.astype(np.float64)
    median, sigma = robust_statistics(samples.copy())
    for j in range(3):
        for i in range(4):
            block = expected[j, i]
            mad = np.median(np.abs(block - np.median(block)))
            assert median[j, i] == pytest.approx(np.median(block), rel=1e-6)
            if mad > 0:
                assert sigma[j, i] == pytest.approx(MAD_TO_SIGMA * mad, rel=1e-5)
    # One step of 9 is the quantisation step itself, never clipped.
    assert sigma[0, 0] == pytest.approx(9.0 / 8.0, rel=1e-5)


def test_quantised_sky_keeps_its_own_noise_beside_a_star():
    """Where the MAD is 0 (noiseless or coarsely quantised sky), a star among a cell's
    samples does not set the noise: the clipped RMS deviation is the sky's."""
    rng = np.random.default_rng(5)
    sky = rng.choice([-1.0, 0.0, 1.0], size=(2, 64), p=[0.1, 0.8, 0.1]) + 100.0
    sky[:, :5] = [3000.0, 1500.0, 800.0, 400.0, 200.0]  # a star's samples
    median, sigma = robust_statistics(sky.astype(np.float32))
    assert np.all(median == 100.0)
    quiet = sky[:, 5:] - 100.0
    assert sigma == pytest.approx(np.sqrt(np.mean(quiet**2, axis=1)), rel=0.1)
    assert np.all(sigma < 1.0)  # the plain std here: about 400


def clipped_reference(values):
    """The clipped statistics of robust_statistics(..., clipped=True), in plain numpy."""
    median = np.median(values)
    sigma = MAD_TO_SIGMA * np.median(np.abs(values - median))
    low, high = background.CLIP_LOW, background.CLIP_HIGH
    for _ in range(background.CLIP_ROUNDS):
        kept = values[(values >= median - low * sigma) & (values <= median + high * sigma)]
        median = np.median(kept)
        sigma = MAD_TO_SIGMA * np.median(np.abs(kept - median))
    sigma /= background.CLIP_SIGMA_RATIO
    return median - background.CLIP_MEDIAN_OFFSET * sigma, sigma


def test_clipped_statistics_read_as_the_plain_ones_on_gaussian_noise():
    samples = np.random.default_rng(11).normal(50, 4, (20_000, 64)).astype(np.float32)
    plain = robust_statistics(samples.copy())
    clipped = robust_statistics(samples.copy(), clipped=True)
    assert np.mean(clipped[1]) == pytest.approx(np.mean(plain[1]), rel=0.005)
    assert abs(np.mean(clipped[0]) - np.mean(plain[0])) < 0.005 * 4


def test_clipped_statistics_see_through_a_crowded_sky():
    """Star light raises half of a crowded cell's samples by a few sigmas (exponentially
    distributed, mean 2σ): the plain MAD reads 1.45 times the noise, the clipped 1.24."""
    rng = np.random.default_rng(12)
    samples = rng.normal(100, 5, (5_000, 64))
    lit = rng.random(samples.shape) < 0.5
    samples[lit] += rng.exponential(10.0, lit.sum())
    samples = samples.astype(np.float32)
    plain = robust_statistics(samples.copy())[1].mean()
    clipped = robust_statistics(samples.copy(), clipped=True)[1].mean()
    assert plain > 1.4 * 5 and clipped < 1.3 * 5


def test_sky_statistics_clip_a_crowded_sky_only():
    """Star light, spread at the PSF's scale, lifts the 3×3 sums' upper tail above the
    pixels'; noise skewed pixel by pixel lifts the pixels' (CROWDED_EXCESS)."""
    assert is_crowded([0.03, 0.07])
    assert not is_crowded([0.03, 0.035])
    assert not is_crowded([0.14, 0.055])  # the openstartracker frames' skewed noise
    rng = np.random.default_rng(5)
    y, x = np.mgrid[0:256, 0:256]
    sky = rng.normal(100, 5, x.shape)
    crowded = sky.copy()
    for cx, cy in rng.uniform(0, 256, (600, 2)):  # a star every 100 pixels
        crowded += 60 * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2 * 1.3**2))
    mesh = Mesh.for_frame(x.shape, 32)
    for image, clipped in ((sky, False), (crowded, True)):
        cells = cell_statistics(image.astype(np.float32), mesh)
        expected = (np.stack(robust_statistics(cells.samples.copy(), clipped=True)) if clipped
                    else cells.plain)
        np.testing.assert_array_equal(sky_statistics(cells), expected)
    # Two halves of the rows of cells (threads) join into the whole.
    whole = cell_statistics(crowded.astype(np.float32), mesh)
    halves = CellStatistics.joined([cell_statistics(crowded.astype(np.float32), mesh, rows)
                                    for rows in (slice(0, 3), slice(3, None))])
    np.testing.assert_array_equal(halves.plain, whole.plain)
    np.testing.assert_allclose(halves.tails, whole.tails)


@pytest.mark.parametrize("shape", [(96, 128), (99, 130), (10, 13)])
def test_cell_statistics_sample_every_fourth_pixel_and_its_3x3_sum(shape):
    rng = np.random.default_rng(4)
    pixels = rng.normal(100, 5, shape).astype(np.float32)
    mesh = Mesh.for_frame(shape, 32)
    cells = cell_statistics(pixels, mesh)
    stats = np.stack([cells.plain, np.stack(robust_statistics(cells.samples.copy(),
                                                              clipped=True))])
    smooth = kernels.box3_sum(pixels)
    assert stats.shape == (2, 2, 2, *mesh.shape)
    above = [[], []]
    for j, rows in enumerate(mesh.rows):
        for i, columns in enumerate(mesh.columns):
            for which, image in enumerate((pixels, smooth)):
                block = image[np.ix_(rows, columns)].astype(np.float64).ravel()
                median = np.median(block)
                sigma = MAD_TO_SIGMA * np.median(np.abs(block - median))
                assert stats[0, 0, which, j, i] == pytest.approx(median, rel=1e-6)
                clipped = clipped_reference(block)
                assert stats[1, 0, which, j, i] == pytest.approx(clipped[0], rel=1e-6)
                if sigma > 0:  # (a MAD of 0 takes the clipped scatter, tested above)
                    assert stats[0, 1, which, j, i] == pytest.approx(sigma, rel=1e-4)
                    assert stats[1, 1, which, j, i] == pytest.approx(clipped[1], rel=1e-4)
                above[which].append(block > stats[0, 0, which, j, i] + 2 * stats[0, 1, which, j, i])
    np.testing.assert_allclose(cells.tails, [np.mean(a) for a in above])
    assert np.all(np.diff(mesh.rows[:-1, :], axis=1) == 4)  # whole cells
    assert mesh.rows[-1, -1] == min(shape[0] - 1, 1 + 4 * ((shape[0] - 2) // 4))
    np.testing.assert_allclose(mesh.y_centres, mesh.rows.mean(axis=1))


@pytest.mark.parametrize("shape", [(300, 410), (256, 384)])
def test_a_gradient_is_followed_to_the_edges_and_corners(shape):
    """A steep gradient (6.4 ADU per cell) is neither flattened at the edges by the
    median filter nor shifted where the frame does not divide into whole cells.
    Before the mesh was continued linearly this was 3-6 ADU off at the edges."""
    rng = np.random.default_rng(0)
    y, x = np.mgrid[0:shape[0], 0:shape[1]]
    truth = 200 + 0.2 * x - 0.1 * y
    frame = (truth + rng.normal(0, 0.3, x.shape)).astype(np.float32)
    error = np.abs(estimate_background(frame).level - truth)
    # ADU: the cell medians scatter by 0.15 here (the gradient spans 6.4 ADU in a
    # cell), which extrapolation over the outer half cells can triple.
    assert error.max() < 1.0
    assert np.sqrt(np.mean(error**2)) < 0.2
