"""Pictures of solutions: the frame with its identified stars and their catalog positions."""

import os

import numpy as np

from boresight.report.frames import _pyplot, save_figure


def plot_solution(solution, catalog, path, *, frame=None, stars=None, width=None, height=None,
                  residual_scale: float | None = None, title: str | None = None) -> None:
    """Draw a solve: detections, identified stars and where the catalog puts them.

    Each identified star is circled (green) with a line from its measured
    position to its predicted one, lengthened ``residual_scale`` times (chosen so
    the largest residual spans about 40 pixels when not given); unidentified
    detections are small blue circles.  With ``frame`` the image is drawn
    beneath, background subtracted.
    """
    plt = _pyplot()
    if frame is not None:
        width, height = frame.width, frame.height
    figure, axes = plt.subplots(figsize=(10, 10 * height / width + 0.6), dpi=110)
    if frame is not None:
        from boresight.frames.background import estimate_background

        pixels = np.asarray(frame.pixels, dtype=np.float32)
        residual = pixels - estimate_background(pixels).level
        noise = max(float(np.median(np.abs(residual - np.median(residual)))) * 1.4826, 1e-6)
        shown = np.sqrt(np.clip((residual + 2 * noise) / (32 * noise), 0, 1))
        axes.imshow(shown, cmap="gray", origin="upper", interpolation="nearest",
                    extent=(-0.5, width - 0.5, height - 0.5, -0.5))
    else:
        axes.set_facecolor("#101418")
    if stars is not None:
        axes.plot(stars.x, stars.y, "o", mfc="none", mec="#39c0ff", ms=5, mew=0.6,
                  label=f"detections ({len(stars.x)})")
    if solution.solved:
        m = solution.matches
        dx, dy = m["predicted_x"] - m["x"], m["predicted_y"] - m["y"]
        largest = float(np.max(np.hypot(dx, dy), initial=0.0))
        scale = residual_scale or (40.0 / largest if largest > 0 else 1.0)
        axes.plot(m["x"], m["y"], "o", mfc="none", mec="#40ff80", ms=10, mew=1.0,
                  label=f"identified ({len(m['x'])})")
        axes.plot(np.stack([m["x"], m["x"] + scale * dx]), np.stack([m["y"], m["y"] + scale * dy]),
                  "-", color="#ffb040", lw=1.0)
        axes.plot([], [], "-", color="#ffb040", label=f"catalog − measured ×{scale:.0f}")
        ra, dec, roll = np.degrees(solution.pointing_rad())
        summary = (f"RA {ra:.4f}°  Dec {dec:+.4f}°  roll {roll:.3f}°  "
                   f"f {solution.camera.focal_length_px:.1f} px  RMS {solution.rmse_px:.2f} px")
    else:
        summary = f"not solved: {solution.status}"
    axes.set_xlim(-0.5, width - 0.5)
    axes.set_ylim(height - 0.5, -0.5)
    axes.set_xlabel("x (pixels)")
    axes.set_ylabel("y (pixels)")
    name = os.path.basename(frame.source) if frame is not None else "stars"
    axes.set_title(title or f"{name}: {summary}", fontsize=9)
    axes.legend(loc="lower right", fontsize=8)
    save_figure(figure, path)
    plt.close(figure)
