"""Background and noise of a star frame, estimated robustly on a coarse mesh.

The frame is cut into square cells (``cell_px``, default 32).  In each cell the
background is the median, and the noise 1.4826 × the median absolute deviation,
of every fourth pixel of every fourth row (64 samples of a 32-pixel cell: stars
cover few of them, and the cost is a sixteenth of a per-pixel median).  Where the
frame does not divide into whole cells, the last cell of a row or column takes
the last ``cell_px`` pixels (overlapping its neighbour), so every cell has its
full count of samples.  The cell values are median-filtered 3×3 across cells, as
SExtractor does, so that a bright star or a hot cluster in one cell does not
leave a bump; beyond the outer cells the mesh is continued linearly for that
filter, so that a gradient is not flattened at the frame's edges.  The values are
then interpolated bilinearly between the cells' true centres (extrapolated over
the outer half cells).  The scale comes from the data, not from a Gaussian
assumption, which matters for frames like the openstartracker ones whose noise is
clipped at zero and skewed.

Detection (:mod:`boresight.frames.detect`) uses the same cell statistics on the
3×3-smoothed frame, whose noise is what its threshold is set against.
"""

import functools
from dataclasses import dataclass

import numpy as np

from boresight.errors import InputError

MAD_TO_SIGMA = 1.482602218505602
"""1 / Φ⁻¹(3/4): the median absolute deviation of a Gaussian, in sigmas."""

SAMPLE_STEP = 4
"""The statistics look at every fourth pixel of every fourth row, from pixel 1."""


@dataclass(frozen=True, eq=False)
class Mesh:
    """Cell centres of a frame's mesh along each axis, and bilinear interpolation on it.

    Attributes
    ----------
    x_centres, y_centres : numpy.ndarray
        Pixel coordinate of each column's and each row's cell centre (the mean
        position of the samples it holds).
    columns, rows : numpy.ndarray
        ``(cells, samples)`` pixel indices that each column and row of cells samples.
    cell_px : int
        Cell size in pixels.
    """

    x_centres: np.ndarray
    y_centres: np.ndarray
    columns: np.ndarray
    rows: np.ndarray
    cell_px: int

    @classmethod
    def for_frame(cls, shape: tuple[int, int], cell_px: int, row_step: int = SAMPLE_STEP,
                  column_step: int = SAMPLE_STEP) -> "Mesh":
        """The mesh of a frame of ``shape`` (cached: a session's frames share one),
        sampling every ``row_step``-th row and every ``column_step``-th pixel from 1."""
        check_cell(cell_px)
        if not (cell_px % row_step == 0 and cell_px % column_step == 0):
            raise InputError(f"cell_px={cell_px!r} must be a multiple of the sampling steps "
                             f"({row_step}, {column_step})")
        return _mesh_for(tuple(int(n) for n in shape), int(cell_px), int(row_step),
                         int(column_step))

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.y_centres), len(self.x_centres)

    def at(self, values: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bilinear value of a mesh of cell ``values`` at pixels (x, y), float64.

        ``values`` may be a stack ``(..., ny, nx)`` of meshes on the same cells: the
        result is then ``(..., len(x))``, each mesh at the same pixels.  Between the
        cells' centres it interpolates, beyond the outermost it extrapolates
        linearly (:func:`interpolation_axis`); compiled
        (:func:`~boresight.frames.kernels.bilinear_at`: numpy's dozen small
        operations took 0.1-0.2 ms for a frame's few hundred peaks).
        """
        from boresight.frames import kernels  # numba is imported only when needed

        values = np.asarray(values)
        stack = np.ascontiguousarray(values.reshape((-1, *values.shape[-2:])))
        x = np.ascontiguousarray(np.ravel(x), dtype=np.float64)
        y = np.ascontiguousarray(np.ravel(y), dtype=np.float64)
        out = kernels.bilinear_at(stack, self.x_centres, self.y_centres, x, y)
        return out.reshape((*values.shape[:-2], len(x)))

    def along_x(self, values: np.ndarray, width: int) -> np.ndarray:
        """Each mesh row interpolated to every column: float32 ``(rows, width)``."""
        return (values.astype(np.float32) @ _weights(width, self.x_centres).T)

    def interpolate(self, values: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        """Bilinear interpolation of cell ``values`` to every pixel: float32 ``shape``."""
        rows = _weights(shape[0], self.y_centres)
        cols = _weights(shape[1], self.x_centres)
        return (rows @ values.astype(np.float32) @ cols.T).astype(np.float32)


@dataclass(frozen=True, eq=False)
class Background:
    """The background level and noise map of a frame.

    Attributes
    ----------
    level : numpy.ndarray
        float32 ``(height, width)``: background at every pixel.
    cell_level, cell_spread : numpy.ndarray
        The coarse mesh: background and relative noise of each cell.
    mesh : Mesh
        Where the cells are.
    """

    level: np.ndarray
    cell_level: np.ndarray
    cell_spread: np.ndarray
    mesh: Mesh


def estimate_background(pixels: np.ndarray, cell_px: int = 32) -> Background:
    """Return the robust background of ``pixels`` on a mesh of ``cell_px`` cells.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> y, x = np.mgrid[0:128, 0:150]
    >>> frame = (100 + 0.1 * x + rng.normal(0, 2, x.shape)).astype(np.float32)
    >>> bg = estimate_background(frame)
    >>> float(np.abs(bg.level - (100 + 0.1 * x)).max()) < 1.0
    True
    """
    pixels = np.asarray(pixels, dtype=np.float32)
    mesh = Mesh.for_frame(pixels.shape, cell_px)
    level, spread = median3(sky_statistics(cell_statistics(pixels, mesh))[:, 0])
    typical = float(np.median(spread))
    relative = spread / typical if typical > 0 else np.ones_like(spread)
    return Background(mesh.interpolate(level, pixels.shape), level, relative, mesh)


def check_cell(cell_px: int) -> None:
    """Raise :class:`InputError` unless ``cell_px`` is a multiple of 4, at least 16."""
    if cell_px < 16 or cell_px % SAMPLE_STEP:
        raise InputError(f"cell_px={cell_px!r} must be a multiple of 4, at least 16 pixels")


def cell_statistics(pixels: np.ndarray, mesh: Mesh,
                    cell_rows: slice = slice(None)) -> "CellStatistics":
    """Median and 1.4826·MAD of the samples of each cell, of the frame and of its 3×3 sum
    (edges scaled to nine pixels), how far each's upper tail reaches, and the samples
    (:class:`CellStatistics`; :func:`sky_statistics` then takes the clipped ones where
    the sky is crowded).  Where the MAD is 0 (quantised frames) the standard deviation
    stands in; never below 1e-6.  ``cell_rows`` selects rows of cells (for work split
    between threads).
    """
    from boresight.frames import cellstats, kernels  # numba is imported only when needed

    pixels = np.ascontiguousarray(pixels, dtype=np.float32)
    samples = kernels.cell_samples(pixels, mesh.rows[cell_rows], mesh.columns)
    plain = robust_statistics(samples)  # sorts the samples
    tails = np.array([cellstats.upper_tail(samples[k], plain[0][k], plain[1][k], 2.0)
                      for k in range(2)])
    return CellStatistics(np.stack(plain), tails, samples)


@dataclass(frozen=True, eq=False)
class CellStatistics:
    """What :func:`cell_statistics` gives: the plain statistics, float32 ``(2, 2, ny, nx)``
    (``[0]`` median, ``[1]`` sigma; ``[:, 0]`` of the frame, ``[:, 1]`` of its 3×3
    sum), the share of each's samples above their cell's median + 2 sigmas ``(2,)``,
    and the samples themselves, sorted ``(2, ny, nx, n)``, from which the clipped
    statistics are made when the sky is crowded (:func:`sky_statistics`)."""

    plain: np.ndarray
    tails: np.ndarray
    samples: np.ndarray

    @classmethod
    def joined(cls, parts: list["CellStatistics"]) -> "CellStatistics":
        """Parts of the mesh's rows of cells (threads' work), joined in order."""
        if len(parts) == 1:
            return parts[0]
        cells = np.array([p.plain.shape[2] for p in parts], dtype=float)[:, None]
        tails = sum(p.tails * n for p, n in zip(parts, cells, strict=True)) / max(cells.sum(), 1)
        return cls(np.concatenate([p.plain for p in parts], axis=2), tails,
                   np.concatenate([p.samples for p in parts], axis=1))


CROWDED_EXCESS = 0.01
"""The sky is crowded, and its cells' clipped statistics taken, when the share of its
3×3 sums 2σ above their cells' median exceeds the pixels' own share by more than this.
Both are 2.3 % for Gaussian noise, whether or not it is correlated between pixels;
the tetra3 frames differ by −0.5 to +0.4 points; simulated fields of 11°-40° by +0.7
to +7 (star light is spread at the PSF's scale, which a 3×3 sum gathers); the
openstartracker frames by −8.5 (their 8-bit noise is skewed pixel by pixel, which a
3×3 sum averages away, and which clipping would take for star light: twice the
detections there)."""


def is_crowded(tails) -> bool:
    """Whether a sky whose pixels' and 3×3 sums' shares above their cells' median + 2σ
    are ``tails`` is crowded (CROWDED_EXCESS)."""
    return bool(tails[1] - tails[0] > CROWDED_EXCESS)


def sky_statistics(cells: "CellStatistics") -> np.ndarray:
    """The clipped statistics of :func:`cell_statistics`' samples where the sky is
    crowded, else its plain ones: float32 ``(2, 2, ny, nx)`` as ``cells.plain``."""
    if not is_crowded(cells.tails):
        return cells.plain
    return np.stack(sorted_statistics(cells.samples, clipped=True))


CLIP_LOW, CLIP_HIGH, CLIP_ROUNDS = 3.0, 2.0, 2
"""The clipped statistics keep the samples within [median − 3σ, median + 2σ], twice."""

CLIP_SIGMA_RATIO = 0.9605
"""The clipped 1.4826·MAD over the plain one, and ..."""

CLIP_MEDIAN_OFFSET = -0.0344
"""... the clipped median less the plain one in plain σ, for Gaussian noise: measured on
200,000 cells of 64 samples (0.964 and −0.0336 with 128; the asymptotic values are 0.967
and −0.0325), and divided out, so that both read the same on clean sky
(``tests/test_background.py``)."""

CLIPPING = (CLIP_LOW, CLIP_HIGH, CLIP_ROUNDS, CLIP_SIGMA_RATIO, CLIP_MEDIAN_OFFSET)
"""The clipped statistics' settings, in the order
:func:`~boresight.frames.cellstats.sorted_clipped_median_and_mad` takes them."""


def robust_statistics(samples: np.ndarray, clipped: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Median and 1.4826·MAD along the last axis (the std where the MAD is 0, never
    below 1e-6).  ``samples`` is reordered and overwritten.

    numpy's sort, run across all cells at once, is several times faster here than
    a compiled loop per cell; the medians and MADs are then read off the sorted
    rows (:func:`~boresight.frames.cellstats.sorted_median_and_mad`, bisection
    instead of a second sort of the deviations: 0.50 → 0.29 ms for the 1,536 cells
    of a 1024×768 frame).

    With ``clipped`` the two are made again, twice, of the samples within 3σ below
    and 2σ above the median (:func:`~boresight.frames.cellstats.sorted_clipped_median_and_mad`),
    and scaled to read as the plain ones on Gaussian noise (CLIP_SIGMA_RATIO,
    CLIP_MEDIAN_OFFSET).  A star's wings raise many of a crowded cell's samples by a
    sigma or two, which the MAD takes for noise: on simulated 40° fields (3,500 stars
    a frame) the plain noise read 1.2–1.7 times the true one, and 9 % of the isolated
    SNR ≥ 10 stars were lost.  Noise skewed pixel by pixel looks the same to one
    cell; :func:`sky_statistics` tells the two apart.
    """
    samples.sort(axis=-1)
    return sorted_statistics(samples, clipped)


def sorted_statistics(samples: np.ndarray, clipped: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """:func:`robust_statistics` of samples already sorted along the last axis."""
    from boresight.frames import cellstats  # numba is imported only when needed

    shape = samples.shape[:-1]
    rows = samples.reshape(-1, samples.shape[-1])
    if clipped:
        median, mad = cellstats.sorted_clipped_median_and_mad(rows, *CLIPPING)
    else:
        median, mad = cellstats.sorted_median_and_mad(rows)
    median, sigma = median.reshape(shape), MAD_TO_SIGMA * mad.reshape(shape)
    flat = sigma <= 0
    if flat.any():  # quantised frames (8-bit, few counts): a clipped std stands in
        deviations = samples[flat] - median[flat][..., None]
        offset = deviations.mean(axis=-1, dtype=np.float64)  # mean − median
        sigma[flat] = _clipped_deviation(np.abs(deviations), offset)
    return median.astype(np.float32), np.maximum(sigma, 1e-6).astype(np.float32)


def _clipped_deviation(deviations: np.ndarray, mean_offset: np.ndarray) -> np.ndarray:
    """The scatter of samples whose MAD is zero: their RMS deviation from the median,
    iteratively clipped at 3 sigmas (never within one quantisation step, the smallest
    non-zero deviation), so that a star or hot pixel among the samples of a cell of
    quantised or noiseless sky does not set its noise (a plain std put 120 ADU there
    instead of 0.3 on noiseless simulated sky)."""
    deviations = deviations.astype(np.float64)
    second = np.mean(np.square(deviations), axis=-1)
    sigma = np.sqrt(np.maximum(second - mean_offset**2, 0.0))
    step = np.where(deviations > 0, deviations, np.inf).min(axis=-1)
    for _ in range(5):
        keep = deviations <= np.maximum(3.0 * sigma, step)[:, None]
        sigma = np.sqrt(np.sum(np.square(deviations) * keep, axis=-1)
                        / np.maximum(keep.sum(axis=-1), 1))
    return sigma


@functools.lru_cache(maxsize=8)
def _mesh_for(shape: tuple[int, int], cell_px: int, row_step: int, column_step: int) -> Mesh:
    rows = _cell_pixels(shape[0], cell_px, row_step)
    columns = _cell_pixels(shape[1], cell_px, column_step)
    arrays = [columns.mean(axis=1), rows.mean(axis=1), columns, rows]
    for array in arrays:
        array.flags.writeable = False
    return Mesh(*arrays, cell_px)


def _cell_pixels(n_pixels: int, cell_px: int, step: int = SAMPLE_STEP) -> np.ndarray:
    """``(cells, cell_px / step)`` pixel indices that each cell samples along one axis:
    every ``step``-th pixel from 1, in whole cells, then the last ``cell_px`` pixels
    for a partial last cell (samples repeated when the frame is smaller than a cell)."""
    if n_pixels < 1:
        raise InputError("the frame has no pixels along one axis")
    per = cell_px // step
    n_samples = max(1, len(range(1, n_pixels, step)))
    cells = -(-n_samples // per)
    index = np.arange(cells)[:, None] * per + np.arange(per)[None, :]
    if cells * per > n_samples:
        index[-1] = np.arange(n_samples - per, n_samples)
    index = np.clip(index, 0, n_samples - 1)
    return np.minimum(1 + step * index, n_pixels - 1).astype(np.int64)


def median3(mesh: np.ndarray) -> np.ndarray:
    """3×3 median filter of a small mesh, or of each of a stack of meshes ``(..., ny, nx)``
    (compiled: scipy's, and numpy's sort of the nine shifted copies, take 0.2-0.4 ms
    on a 32×24 mesh where this takes 0.01 ms).

    Beyond the edges the mesh is continued linearly (odd reflection), so a
    gradient keeps its slope up to the outer cells instead of being flattened.
    """
    from boresight.frames import cellstats  # numba is imported only when needed

    if min(mesh.shape[-2:]) < 3:
        return mesh
    flat = np.ascontiguousarray(mesh).reshape((-1, *mesh.shape[-2:]))
    return cellstats.median3_meshes(flat).reshape(mesh.shape)


@functools.lru_cache(maxsize=16)
def _cached_weights(n_pixels: int, centres: bytes) -> np.ndarray:
    weights = _interpolation_weights(n_pixels, np.frombuffer(centres))
    weights.flags.writeable = False
    return weights


@functools.lru_cache(maxsize=16)
def _cached_axis(n_pixels: int, centres: bytes) -> tuple[np.ndarray, np.ndarray]:
    lower, fraction = interpolation_axis(np.arange(n_pixels), np.frombuffer(centres))
    return lower.astype(np.int64), fraction.astype(np.float32)


def pixel_axis(n_pixels: int, centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`interpolation_axis` of every pixel 0 … n_pixels − 1, as int64 cells and
    float32 fractions (cached: a session's frames share their size; not to be
    modified)."""
    return _cached_axis(n_pixels, np.asarray(centres, dtype=np.float64).tobytes())


def _weights(n_pixels: int, centres: np.ndarray) -> np.ndarray:
    """The (n_pixels, n_cells) matrix of linear interpolation weights (cached)."""
    return _cached_weights(n_pixels, np.asarray(centres, dtype=np.float64).tobytes())


def _interpolation_weights(n_pixels: int, centres: np.ndarray) -> np.ndarray:
    """The (n_pixels, n_cells) matrix of linear interpolation weights along one axis.

    Pixels beyond the outermost centres are extrapolated linearly from the two
    outermost cells (half a cell at most), so a gradient is followed to the edges.
    """
    weights = np.zeros((n_pixels, len(centres)), dtype=np.float32)
    lower, fraction = interpolation_axis(np.arange(n_pixels), centres)
    weights[np.arange(n_pixels), lower] = 1.0 - fraction
    if len(centres) > 1:
        weights[np.arange(n_pixels), lower + 1] = fraction
    return weights


def interpolation_axis(pixel, centres: np.ndarray):
    """Lower cell index and fraction towards the next, for pixels along one axis.

    The fraction runs outside [0, 1] for pixels beyond the outermost cell centres
    (linear extrapolation); with one cell it is 0.
    """
    position = np.asarray(pixel, dtype=np.float64)
    if len(centres) == 1:
        return np.zeros(position.shape, dtype=np.intp), np.zeros(position.shape)
    lower = np.clip(np.searchsorted(centres, position, side="right") - 1, 0, len(centres) - 2)
    return lower, (position - centres[lower]) / (centres[lower + 1] - centres[lower])
