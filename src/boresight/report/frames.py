"""Pictures of frames: the image with its detections circled."""

import os
from pathlib import Path

import numpy as np

from boresight.errors import InputError
from boresight.fileio import atomic_path, writable_path
from boresight.frames.background import estimate_background


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:
        raise InputError("pictures need matplotlib: pip install 'boresight[plot]'") from exc
    return plt


def plot_detections(frame, stars, path, title: str | None = None, max_labels: int = 30) -> None:
    """Draw ``frame`` with each detected star circled and rejected defects marked; save to ``path``.

    The smooth background is subtracted for display (vignetting and sky
    gradients would otherwise hide the stars) and the stretch runs from −2 to
    +30 noise sigmas, square-root, so faint stars show without saturating the
    bright ones.  Pixel (0, 0) is the centre of the top-left pixel, as
    everywhere in Boresight.
    """
    plt = _pyplot()
    pixels = np.asarray(frame.pixels, dtype=np.float32)
    residual = pixels - estimate_background(pixels).level
    noise = max(float(stars.noise), 1e-6)
    shown = np.sqrt(np.clip((residual + 2 * noise) / (32 * noise), 0, 1))
    height, width = pixels.shape
    figure, axes = plt.subplots(figsize=(10, 10 * height / width + 0.6), dpi=110)
    axes.imshow(shown, cmap="gray", origin="upper", interpolation="nearest",
                extent=(-0.5, width - 0.5, height - 0.5, -0.5))
    radius = 3.0 * max(stars.psf_sigma_px, 1.0) + 2
    for rank, (x, y) in enumerate(zip(stars.x, stars.y, strict=True)):
        axes.add_patch(plt.Circle((x, y), radius, fill=False, color="#39c0ff", lw=0.9))
        if rank < max_labels:
            axes.annotate(str(rank + 1), (x + radius, y - radius), color="#39c0ff", fontsize=7)
    axes.plot(stars.defect_x, stars.defect_y, "x", color="#ff5050", ms=5, mew=0.9,
              label=f"hot pixels rejected ({len(stars.defect_x)})")
    axes.set_xlim(-0.5, width - 0.5)
    axes.set_ylim(height - 0.5, -0.5)
    axes.set_xlabel("x (pixels)")
    axes.set_ylabel("y (pixels)")
    axes.set_title(title or f"{os.path.basename(frame.source)}: {len(stars)} stars "
                   f"(numbered by brightness), PSF σ {stars.psf_sigma_px:.2f} px")
    if len(stars.defect_x):
        axes.legend(loc="lower right", fontsize=8)
    save_figure(figure, path)
    plt.close(figure)


def figure_path(path) -> Path:
    """``path`` checked as a picture to write, before any work is done for it: its folder
    exists (:func:`~boresight.fileio.writable_path`) and matplotlib writes its type (by
    the extension; none is PNG)."""
    path = writable_path(path)
    kind = path.suffix.lower().lstrip(".")
    if kind:
        _pyplot()
        from matplotlib.backend_bases import FigureCanvasBase

        kinds = FigureCanvasBase.get_supported_filetypes()
        if kind not in kinds:
            raise InputError(f"{path}: cannot draw a picture as {path.suffix!r}; give a file "
                             f"ending in {', '.join('.' + k for k in sorted(kinds))}")
    return path


def save_figure(figure, path) -> None:
    """Save a matplotlib figure atomically (temporary file beside it, then rename)."""
    figure_path(path)
    with atomic_path(path, suffix=os.path.splitext(os.fspath(path))[1] or ".png") as temporary:
        figure.savefig(temporary, bbox_inches="tight")
