"""Background and noise of a star frame, estimated robustly on a coarse mesh.

The frame is cut into square cells (``cell_px``, default 32).  In each cell the
background is the median, and the noise 1.4826 × the median absolute deviation,
of every fourth pixel of every fourth row (64 samples of a 32-pixel cell: stars
cover few of them, and the cost is a sixteenth of a per-pixel median).  The cell
values are median-filtered 3×3 across cells, as SExtractor does, so that a bright
star or a hot cluster in one cell does not leave a bump, and interpolated
bilinearly back to every pixel.  The scale comes from the data, not from a
Gaussian assumption, which matters for frames like the openstartracker ones whose
noise is clipped at zero and skewed.

Detection (:mod:`boresight.frames.detect`) uses the same cell statistics on the
3×3-smoothed frame, whose noise is what its threshold is set against.
"""

from dataclasses import dataclass

import numpy as np

from boresight.errors import InputError

MAD_TO_SIGMA = 1.482602218505602
"""1 / Φ⁻¹(3/4): the median absolute deviation of a Gaussian, in sigmas."""



@dataclass(frozen=True, eq=False)
class Background:
    """The background level and noise map of a frame.

    Attributes
    ----------
    level : numpy.ndarray
        float32 ``(height, width)``: background at every pixel.
    cell_level, cell_spread : numpy.ndarray
        The coarse mesh: background and relative noise of each cell.
    cell_px : int
        Cell size in pixels.
    """

    level: np.ndarray
    cell_level: np.ndarray
    cell_spread: np.ndarray
    cell_px: int



def estimate_background(pixels: np.ndarray, cell_px: int = 32) -> Background:
    """Return the robust background of ``pixels`` on a mesh of ``cell_px`` cells.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> y, x = np.mgrid[0:128, 0:160]
    >>> frame = (100 + 0.1 * x + rng.normal(0, 2, x.shape)).astype(np.float32)
    >>> bg = estimate_background(frame)
    >>> float(np.abs(bg.level - (100 + 0.1 * x)).max()) < 1.5
    True
    """
    check_cell(cell_px)
    level, spread = cell_statistics(np.asarray(pixels, dtype=np.float32), cell_px)
    level, spread = _median3(level), _median3(spread)
    typical = float(np.median(spread))
    relative = spread / typical if typical > 0 else np.ones_like(spread)
    return Background(_interpolate(level, pixels.shape, cell_px), level, relative, cell_px)


def check_cell(cell_px: int) -> None:
    """Raise :class:`InputError` unless ``cell_px`` is a multiple of 4, at least 16."""
    if cell_px < 16 or cell_px % 4:
        raise InputError(f"cell_px={cell_px!r} must be a multiple of 4, at least 16 pixels")


def cell_statistics(values: np.ndarray, cell_px: int, out: np.ndarray | None = None):
    """Median and 1.4826·MAD of every fourth pixel of each cell (edge cells padded).

    ``out``, if given, is a float32 scratch array of shape ``(ny, nx, (cell_px/4)²)``
    reused between calls (see :func:`cell_shape`).
    """
    sample = values[1::4, 1::4]
    per = cell_px // 4
    ny, nx = -(-sample.shape[0] // per), -(-sample.shape[1] // per)
    pad = ((0, ny * per - sample.shape[0]), (0, nx * per - sample.shape[1]))
    if pad[0][1] or pad[1][1]:
        sample = np.pad(sample, pad, mode="reflect" if min(sample.shape) > per else "edge")
    cells = np.empty((ny, nx, per * per), dtype=np.float32) if out is None else out
    cells.reshape(ny, nx, per, per)[...] = sample.reshape(ny, per, nx, per).transpose(0, 2, 1, 3)
    spread = cells.std(axis=2)
    middle = cells.shape[2] // 2
    cells.partition(middle, axis=2)
    median = cells[..., middle].copy()
    np.abs(cells - median[..., None], out=cells)
    cells.partition(middle, axis=2)
    mad = cells[..., middle]
    # Quantised frames (8-bit, few counts) can have MAD 0: fall back to the std.
    sigma = np.where(mad > 0, MAD_TO_SIGMA * mad, spread)
    return median.astype(np.float32), np.maximum(sigma, 1e-6).astype(np.float32)


def cell_shape(shape: tuple[int, int], cell_px: int) -> tuple[int, int, int]:
    """The shape of the scratch array :func:`cell_statistics` uses for a frame."""
    per = cell_px // 4
    rows, cols = -(-shape[0] // 4), -(-shape[1] // 4)
    return -(-rows // per), -(-cols // per), per * per


def _median3(mesh: np.ndarray) -> np.ndarray:
    """3×3 median filter of a small mesh, edges replicated (scipy's is slow on tiny arrays)."""
    if min(mesh.shape) < 3:
        return mesh
    padded = np.pad(mesh, 1, mode="edge")
    ny, nx = mesh.shape
    stack = np.stack([padded[j:j + ny, i:i + nx] for j in range(3) for i in range(3)])
    return np.median(stack, axis=0).astype(mesh.dtype)


def _interpolate(mesh: np.ndarray, shape: tuple[int, int], cell_px: int) -> np.ndarray:
    """Bilinear interpolation of cell values (at cell centres) to every pixel."""
    rows = _weights(shape[0], mesh.shape[0], cell_px)
    cols = _weights(shape[1], mesh.shape[1], cell_px)
    return (rows @ mesh.astype(np.float32) @ cols.T).astype(np.float32)


def _weights(n_pixels: int, n_cells: int, cell_px: int) -> np.ndarray:
    """The (n_pixels, n_cells) matrix of linear interpolation weights along one axis.

    Cell values sit at cell centres; pixels beyond the outermost centres are
    extrapolated linearly from the two outermost cells (half a cell at most), so
    a gradient across the frame is followed to its edges.
    """
    weights = np.zeros((n_pixels, n_cells), dtype=np.float32)
    if n_cells == 1:
        weights[:, 0] = 1.0
        return weights
    lower, fraction = interpolation_axis(np.arange(n_pixels), n_cells, cell_px)
    weights[np.arange(n_pixels), lower] = 1.0 - fraction
    weights[np.arange(n_pixels), lower + 1] = fraction
    return weights


def interpolation_axis(pixel, n_cells: int, cell_px: int):
    """Lower cell index and fraction towards the next, for pixels along one axis.

    The fraction runs outside [0, 1] for pixels beyond the outermost cell centres
    (linear extrapolation); with one cell it is 0.
    """
    position = (np.asarray(pixel, dtype=np.float64) + 0.5) / cell_px - 0.5
    if n_cells == 1:
        return np.zeros(position.shape, dtype=np.intp), np.zeros(position.shape)
    lower = np.clip(np.floor(position).astype(np.intp), 0, n_cells - 2)
    return lower, position - lower
