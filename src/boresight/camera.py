"""The camera model: pixels ↔ directions in the camera frame.

Pixel convention (APE 14, and the paper's §3): ``(x, y)``, zero-based, (0, 0) is
the centre of the first pixel, x along columns, y along rows; arrays are indexed
``image[y, x]``.  The frame centre is ``X_c = (N_x − 1)/2``, ``Y_c = (N_y − 1)/2``
(formula (4)).  A FITS pixel coordinate is ``x + 1``.

Camera frame: z along the optical axis, x along +X, y along +Y.  A direction
``f`` falls at (formula (18), and (7)-(9) inverted)

    x_n = f_x / f_z,  y_n = f_y / f_z                  (pinhole)
    (x_d, y_d) = distort(x_n, y_n)                      (Brown–Conrady)
    X = parity · Φ · x_d + X_c,  Y = Φ · y_d + Y_c

with radial terms ``1 + k1 r² + k2 r⁴ + k3 r⁶`` and tangential terms p1, p2 on
the normalised coordinates (the OpenCV convention), ``Φ`` the focal length in
pixels, and ``parity`` −1 for a mirrored image (x flipped about the principal
point).  With no distortion and parity +1 this is exactly the paper's pinhole.
"""

import math
from dataclasses import dataclass

import numpy as np

from boresight.errors import InputError

_NUMBERS = (int, float, np.number)


@dataclass(frozen=True)
class CameraModel:
    """A pinhole camera with optional distortion.

    Parameters
    ----------
    focal_length_px : float
        The paper's Φ, in pixels.
    width, height : int
        Frame size N_x, N_y in pixels.
    principal_point_px : (float, float), optional
        Where the optical axis meets the frame; default the frame centre (4).
    radial : tuple of float
        k1, k2, k3 (any prefix), on the normalised radius r = tan θ.
    tangential : (float, float)
        p1, p2.
    parity : int
        +1, or −1 for a mirrored image.

    Examples
    --------
    >>> camera = CameraModel(5000.0, 1024, 768)
    >>> camera.principal_point_px
    (511.5, 383.5)
    >>> x, y = camera.project([[0.01, -0.02, 1.0]])
    >>> float(x[0]), float(y[0])
    (561.5, 283.5)
    >>> camera.unproject(x, y).round(12).tolist() == (
    ...     np.array([[0.01, -0.02, 1.0]]) / np.linalg.norm([0.01, -0.02, 1.0])).round(12).tolist()
    True
    """

    focal_length_px: float
    width: int
    height: int
    principal_point_px: tuple[float, float] | None = None
    radial: tuple[float, ...] = ()
    tangential: tuple[float, float] = (0.0, 0.0)
    parity: int = 1

    def __post_init__(self):
        if not (isinstance(self.focal_length_px, _NUMBERS)
                and math.isfinite(self.focal_length_px) and self.focal_length_px > 0):
            raise InputError(f"focal_length_px={self.focal_length_px!r} must be positive")
        for name in ("width", "height"):
            value = getattr(self, name)
            if (isinstance(value, bool) or not isinstance(value, _NUMBERS)
                    or not math.isfinite(value) or value != int(value)):
                raise InputError(f"{name}={value!r} must be a whole number of pixels")
            object.__setattr__(self, name, int(value))
        if self.width < 1 or self.height < 1:
            raise InputError(f"frame size {self.width}x{self.height} must be at least 1x1")
        if self.parity not in (1, -1):
            raise InputError(f"parity={self.parity!r} must be +1 or -1")
        if len(self.radial) > 3:
            raise InputError(f"radial={self.radial!r}: at most three terms k1, k2, k3")
        if self.principal_point_px is None:
            center = ((int(self.width) - 1) / 2.0, (int(self.height) - 1) / 2.0)
            object.__setattr__(self, "principal_point_px", center)
        object.__setattr__(self, "radial", tuple(map(float, self.radial)))
        object.__setattr__(self, "tangential", tuple(map(float, self.tangential)))

    def refitted(self, focal_length_px: float, principal_point_px: tuple[float, float],
                 parity: int) -> "CameraModel":
        """This camera with a fitted focal length, principal point and parity (of a
        solve, which made them finite and positive), made without checking them again
        (a solve's last microseconds went into the checks)."""
        fitted = object.__new__(CameraModel)
        fitted.__dict__.update(self.__dict__, focal_length_px=float(focal_length_px),
                               principal_point_px=(float(principal_point_px[0]),
                                                   float(principal_point_px[1])),
                               parity=int(parity))
        return fitted

    @property
    def is_distorted(self) -> bool:
        """Whether any distortion term is non-zero."""
        return any(self.radial) or any(self.tangential)

    def fov_rad(self) -> tuple[float, float, float]:
        """Return the angular frame size W_X, W_Y (12) and the diagonal W, radians.

        ``W = sqrt(W_X² + W_Y²)`` as in paper 000 §4 (the diameter of the circle
        the frame fits in), ignoring distortion.
        """
        wx = 2 * np.arctan(self.width / (2 * self.focal_length_px))
        wy = 2 * np.arctan(self.height / (2 * self.focal_length_px))
        return float(wx), float(wy), float(np.hypot(wx, wy))

    def project(self, f_camera) -> tuple[np.ndarray, np.ndarray]:
        """Return pixel (x, y) of camera-frame directions ``(N, 3)``; NaN behind the camera."""
        f = np.atleast_2d(np.asarray(f_camera, dtype=np.float64))
        with np.errstate(divide="ignore", invalid="ignore"):
            ahead = f[:, 2] > 0
            xn = np.where(ahead, f[:, 0] / f[:, 2], np.nan)
            yn = np.where(ahead, f[:, 1] / f[:, 2], np.nan)
        xd, yd = self.distort(xn, yn)
        cx, cy = self.principal_point_px
        return self.parity * self.focal_length_px * xd + cx, self.focal_length_px * yd + cy

    def unproject(self, x, y) -> np.ndarray:
        """Return unit vectors ``(N, 3)`` in the camera frame of pixels (x, y), (7)-(9)."""
        cx, cy = self.principal_point_px
        xd = self.parity * (np.asarray(x, dtype=np.float64) - cx) / self.focal_length_px
        yd = (np.asarray(y, dtype=np.float64) - cy) / self.focal_length_px
        xn, yn = self.undistort(xd, yd)
        f = np.stack([xn, yn, np.ones_like(xn)], axis=-1)
        return f / np.linalg.norm(f, axis=-1, keepdims=True)

    def distort(self, xn, yn) -> tuple[np.ndarray, np.ndarray]:
        """Apply the distortion to normalised coordinates (tan of the field angles)."""
        xn, yn = np.asarray(xn, dtype=np.float64), np.asarray(yn, dtype=np.float64)
        if not self.is_distorted:
            return xn, yn
        r2 = xn * xn + yn * yn
        radial = 1.0 + sum(k * r2 ** (n + 1) for n, k in enumerate(self.radial))
        p1, p2 = self.tangential
        xd = xn * radial + 2 * p1 * xn * yn + p2 * (r2 + 2 * xn * xn)
        yd = yn * radial + p1 * (r2 + 2 * yn * yn) + 2 * p2 * xn * yn
        return xd, yd

    def undistort(self, xd, yd, iterations: int = 50) -> tuple[np.ndarray, np.ndarray]:
        """Invert :meth:`distort` by Newton iteration on the 2-D map."""
        xd, yd = np.asarray(xd, dtype=np.float64), np.asarray(yd, dtype=np.float64)
        if not self.is_distorted:
            return xd, yd
        xn, yn = xd.copy(), yd.copy()
        step = 1e-7
        for _ in range(iterations):
            fx, fy = self.distort(xn, yn)
            ex, ey = fx - xd, fy - yd
            if np.nanmax(np.abs(ex) + np.abs(ey), initial=0.0) < 1e-15:
                break
            # Jacobian by central differences: the map is smooth and cheap.
            ax, ay = self.distort(xn + step, yn)
            bx, by = self.distort(xn - step, yn)
            cx_, cy_ = self.distort(xn, yn + step)
            dx, dy = self.distort(xn, yn - step)
            j11, j21 = (ax - bx) / (2 * step), (ay - by) / (2 * step)
            j12, j22 = (cx_ - dx) / (2 * step), (cy_ - dy) / (2 * step)
            det = j11 * j22 - j12 * j21
            xn = xn - (j22 * ex - j12 * ey) / det
            yn = yn - (-j21 * ex + j11 * ey) / det
        return xn, yn
