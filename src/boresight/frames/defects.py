"""Defective pixels and sensitivity non-uniformity, from a series of frames (paper 000, Fig. 1).

"Cold" and "hot" pixels and an uneven sensitivity distort the photocentres of
the stars that fall on them.  In a series of frames taken while the sky moves
(different pointings, or a drifting field), stars move and defects stay.  So:

1. each frame has its own smooth background (:mod:`boresight.frames.background`)
   subtracted, which takes out differences of sky level between frames;
2. a pixel is hot when its residual is above ``hot_sigma`` robust noise sigmas
   in all frames but one (in every frame when there are fewer than five), and
   cold when below ``−cold_sigma`` sigmas likewise: a star lands on a given pixel
   in few frames, and noise is that high in nearly every frame almost never (the
   test does not assume the noise is Gaussian: 8-bit frames clipped at zero are
   not);
4. the flat field (pixel response non-uniformity) is the per-pixel median of
   frame / background, where the background is bright enough for the ratio to
   mean something.  Large-scale vignetting cannot be told from the sky's own
   gradient in star frames, so this flat holds the small-scale part only.

:meth:`DefectMap.correct` divides by the flat and replaces every defective
pixel by the mean of its good neighbours; detection does this first when it is
given a map.
"""

from dataclasses import dataclass

import numpy as np

from boresight.errors import InputError
from boresight.fileio import atomic_path
from boresight.frames.background import MAD_TO_SIGMA, estimate_background

MIN_FRAMES = 3
"""Fewest frames from which a defect map is built (a median of two keeps stars)."""


@dataclass(frozen=True, eq=False)
class DefectMap:
    """Defective pixels of one sensor, and its small-scale flat field.

    Attributes
    ----------
    hot, cold : numpy.ndarray
        bool ``(height, width)`` masks.
    flat : numpy.ndarray or None
        float32 relative sensitivity (median 1), or None when the frames' sky was
        too faint to measure it.
    frames : int
        How many frames the map was built from.
    """

    hot: np.ndarray
    cold: np.ndarray
    flat: np.ndarray | None
    frames: int

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.hot.shape)

    @property
    def defective(self) -> np.ndarray:
        """bool mask of every defective pixel."""
        return self.hot | self.cold

    def correct(self, image: np.ndarray) -> np.ndarray:
        """Return a corrected copy of ``image``: flat divided out, defects repaired.

        The input is not modified.

        Raises
        ------
        InputError
            If the image's shape differs from the map's.
        """
        if image.shape != self.shape:
            raise InputError(f"the defect map is {self.shape[1]}x{self.shape[0]} pixels but the "
                             f"frame is {image.shape[1]}x{image.shape[0]}: build a map from "
                             "frames of this camera")
        out = np.array(image, dtype=np.float32, copy=True)
        if self.flat is not None:
            out /= self.flat
        return repair_pixels(out, self.defective)


def repair_pixels(image: np.ndarray, bad: np.ndarray) -> np.ndarray:
    """Replace the pixels where ``bad`` is True by the mean of their good neighbours, in place.

    Neighbours are taken in the 3×3 square, then 5×5, then 9×9 for clusters; a
    pixel with no good neighbour even there gets the image median.

    Examples
    --------
    >>> image = np.ones((5, 5), dtype=np.float32); image[2, 2] = 1000.0
    >>> bad = np.zeros((5, 5), dtype=bool); bad[2, 2] = True
    >>> float(repair_pixels(image, bad)[2, 2])
    1.0
    """
    rows, cols = np.nonzero(bad)
    if len(rows) == 0:
        return image
    height, width = image.shape
    remaining = np.ones(len(rows), dtype=bool)
    for radius in (1, 2, 4):
        offsets = np.arange(-radius, radius + 1)
        ny = np.clip(rows[remaining, None, None] + offsets[None, :, None], 0, height - 1)
        nx = np.clip(cols[remaining, None, None] + offsets[None, None, :], 0, width - 1)
        good = ~bad[ny, nx]
        count = good.sum(axis=(1, 2))
        total = np.where(good, image[ny, nx], 0).sum(axis=(1, 2))
        done = count > 0
        index = np.flatnonzero(remaining)
        image[rows[index[done]], cols[index[done]]] = total[done] / count[done]
        remaining[index[done]] = False
        if not remaining.any():
            return image
    image[rows[remaining], cols[remaining]] = np.median(image[~bad])
    return image


def build_defect_map(frames, *, hot_sigma: float = 5.0, cold_sigma: float = 5.0,
                     cell_px: int = 32, min_flat_snr: float = 20.0) -> DefectMap:
    """Build a defect map from a series of frames of one sensor in which the sky moves.

    Parameters
    ----------
    frames : sequence of numpy.ndarray or Frame
        At least :data:`MIN_FRAMES` frames of the same size.
    hot_sigma, cold_sigma : float
        Thresholds in robust sigmas of the median residual.
    cell_px : int
        Background mesh cell, pixels.
    min_flat_snr : float
        The flat is estimated only where the median background exceeds this many
        noise sigmas (a sky too faint says nothing about sensitivity).

    Returns
    -------
    DefectMap
    """
    images = [np.asarray(getattr(f, "pixels", f), dtype=np.float32) for f in frames]
    if len(images) < MIN_FRAMES:
        raise InputError(f"a defect map needs at least {MIN_FRAMES} frames in which the sky "
                         f"moves; got {len(images)}")
    shapes = {image.shape for image in images}
    if len(shapes) != 1:
        raise InputError(f"the frames differ in size ({sorted(shapes)}); give frames of one camera")
    residuals = np.empty((len(images), *images[0].shape), dtype=np.float32)
    ratios = np.empty_like(residuals)
    levels = []
    for k, image in enumerate(images):
        level = estimate_background(image, cell_px).level
        np.subtract(image, level, out=residuals[k])
        np.divide(image, np.where(level > 0, level, 1.0), out=ratios[k])
        levels.append(float(np.median(level)))
    single_noise = float(np.median([_robust_sigma(r) for r in residuals]))
    count = len(images)
    # One frame may disagree (a star on the pixel) from five frames on; with fewer,
    # two stars landing on one pixel in two of three frames is not rare enough.
    spare = 1 if count >= 5 else 0
    ordered = np.partition(residuals, (spare, count - 1 - spare), axis=0)
    hot = ordered[spare] > hot_sigma * single_noise
    cold = ordered[count - 1 - spare] < -cold_sigma * single_noise
    del ordered
    flat = None
    if single_noise > 0 and min(levels) > min_flat_snr * single_noise:
        flat = np.median(ratios, axis=0)
        flat[hot | cold] = 1.0
        flat = (flat / np.median(flat)).astype(np.float32)
    return DefectMap(hot=hot, cold=cold, flat=flat, frames=len(images))


def write_defect_map(path, defects: DefectMap) -> None:
    """Write a defect map to FITS (extensions HOT, COLD and FLAT), atomically."""
    from astropy.io import fits

    hdus = [fits.PrimaryHDU(), fits.ImageHDU(defects.hot.astype(np.uint8), name="HOT"),
            fits.ImageHDU(defects.cold.astype(np.uint8), name="COLD")]
    if defects.flat is not None:
        hdus.append(fits.ImageHDU(defects.flat, name="FLAT"))
    hdus[0].header["FRAMES"] = (defects.frames, "frames the map was built from")
    hdus[0].header["CREATOR"] = "boresight defects build"
    with atomic_path(path, suffix=".fits") as temporary:
        fits.HDUList(hdus).writeto(temporary, overwrite=True)


def read_defect_map(path) -> DefectMap:
    """Read a defect map written by :func:`write_defect_map`."""
    from astropy.io import fits

    try:
        with fits.open(path) as hdus:
            hot = hdus["HOT"].data.astype(bool)
            cold = hdus["COLD"].data.astype(bool)
            flat = hdus["FLAT"].data.astype(np.float32) if "FLAT" in hdus else None
            frames = int(hdus[0].header.get("FRAMES", 0))
    except (OSError, KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{path}: not a Boresight defect map ({exc}); make one with "
                         "'boresight defects build FRAMES... -o MAP.fits'") from exc
    return DefectMap(hot=hot, cold=cold, flat=flat, frames=frames)


def _robust_sigma(values: np.ndarray) -> float:
    sample = values[::3, ::3]
    sigma = MAD_TO_SIGMA * float(np.median(np.abs(sample - np.median(sample))))
    return sigma if sigma > 0 else float(np.std(sample)) or 1.0
