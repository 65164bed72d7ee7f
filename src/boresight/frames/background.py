"""Background and noise of a star frame, estimated robustly on a coarse mesh.

The frame is cut into square cells (``cell_px``, default 32).  In each cell the
background is a median that stars cannot pull: the median of 4×4-pixel block
means, after clipping those more than 3 robust sigmas above a first median
(block means keep the cost at a sixteenth of a per-pixel median, and a star
covers few blocks).  The cell values are median-filtered 3×3 across cells, as
SExtractor does, so that a bright star or a hot cluster in one cell does not
leave a bump, and interpolated bilinearly back to every pixel through two small
matrix products.

The noise is measured where it is used: on the residual (frame − background)
smoothed by the detection kernel, as 1.4826 × its median absolute deviation
over a regular subsample, and scaled cell by cell by the spread of the block
means, so that vignetting or a bright corner raises the threshold there.  The
scale comes from the data, not from a Gaussian assumption, which matters for
frames like the openstartracker ones whose noise is clipped at zero and skewed.
"""

from dataclasses import dataclass

import numpy as np

from boresight.errors import InputError

MAD_TO_SIGMA = 1.482602218505602
"""1 / Φ⁻¹(3/4): the median absolute deviation of a Gaussian, in sigmas."""

_BLOCK = 4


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

    def relative_noise(self) -> np.ndarray:
        """Return the noise at every pixel relative to the frame's median noise."""
        return _interpolate(self.cell_spread, self.level.shape, self.cell_px)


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
    if cell_px < 2 * _BLOCK or cell_px % _BLOCK:
        raise InputError(f"cell_px={cell_px!r} must be a multiple of {_BLOCK}, at least "
                         f"{2 * _BLOCK}")
    height, width = pixels.shape
    blocks = _block_means(pixels)
    per_cell = cell_px // _BLOCK
    ny, nx = -(-blocks.shape[0] // per_cell), -(-blocks.shape[1] // per_cell)
    padded = np.full((ny * per_cell, nx * per_cell), np.nan, dtype=np.float32)
    padded[: blocks.shape[0], : blocks.shape[1]] = blocks
    cells = padded.reshape(ny, per_cell, nx, per_cell).transpose(0, 2, 1, 3).reshape(ny, nx, -1)
    median = np.nanmedian(cells, axis=2, keepdims=True)
    spread = MAD_TO_SIGMA * np.nanmedian(np.abs(cells - median), axis=2, keepdims=True)
    clipped = np.where(cells > median + 3 * spread, np.nan, cells)
    level = np.nanmedian(clipped, axis=2)
    spread = spread[..., 0]
    level = _median3(level)
    spread = _median3(spread)
    typical = np.median(spread)
    relative = spread / typical if typical > 0 else np.ones_like(spread)
    return Background(_interpolate(level, (height, width), cell_px), level, relative, cell_px)


def robust_sigma(values: np.ndarray, step: int = 3) -> float:
    """Return 1.4826 × MAD of a regular subsample (every ``step``-th row and column)."""
    sample = values[::step, ::step]
    median = np.median(sample)
    return float(MAD_TO_SIGMA * np.median(np.abs(sample - median)))


def _block_means(pixels: np.ndarray) -> np.ndarray:
    height, width = pixels.shape
    h, w = height // _BLOCK * _BLOCK, width // _BLOCK * _BLOCK
    core = pixels[:h, :w].reshape(h // _BLOCK, _BLOCK, w // _BLOCK, _BLOCK).mean(axis=(1, 3))
    if h == height and w == width:
        return core.astype(np.float32)
    # Ragged right and bottom edges: their partial blocks get their own means.
    ny, nx = -(-height // _BLOCK), -(-width // _BLOCK)
    out = np.empty((ny, nx), dtype=np.float32)
    out[: core.shape[0], : core.shape[1]] = core
    for j in range(ny):
        for i in range(nx):
            if j >= core.shape[0] or i >= core.shape[1]:
                out[j, i] = pixels[j * _BLOCK:(j + 1) * _BLOCK, i * _BLOCK:(i + 1) * _BLOCK].mean()
    return out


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
    """The (n_pixels, n_cells) matrix of linear interpolation weights along one axis."""
    centres = (np.arange(n_cells) + 0.5) * cell_px - 0.5
    centres[-1] = min(centres[-1], (n_pixels - 1 + (n_cells - 1) * cell_px) / 2.0)
    position = np.clip(np.arange(n_pixels, dtype=np.float64), centres[0], centres[-1])
    weights = np.zeros((n_pixels, n_cells), dtype=np.float32)
    if n_cells == 1:
        weights[:, 0] = 1.0
        return weights
    upper = np.clip(np.searchsorted(centres, position, side="right"), 1, n_cells - 1)
    fraction = (position - centres[upper - 1]) / (centres[upper] - centres[upper - 1])
    weights[np.arange(n_pixels), upper - 1] = 1.0 - fraction
    weights[np.arange(n_pixels), upper] = fraction
    return weights
