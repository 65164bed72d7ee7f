"""Least-squares refinement of attitude, focal length and principal point from matched stars.

The model is the paper's pinhole projection (16)-(18) with the camera's parity:
``X = parity·Φ·f_x/f_z + X_c``, ``Y = Φ·f_y/f_z + Y_c`` with ``f = R·e``.  The
parameters are a small rotation δ applied to R (``R ← exp([δ]×)·R``), Φ and
optionally (X_c, Y_c); Gauss–Newton on the pixel residuals with the analytic
Jacobian converges in a few steps from the two-star attitude.

The principal point and the attitude are nearly degenerate in a narrow field
(moving the optical axis by δ pixels looks like a rotation by δ/Φ, except for
terms of order (r/Φ)²), so the principal point is fitted only when asked, and
kept only when the fit determines it to better than ``max_principal_point_sigma_px``.
"""

from dataclasses import dataclass

import numpy as np

ITERATIONS = 10
"""Gauss–Newton steps at most (they stop sooner, once a step moves nothing by 1e-7 px)."""


@dataclass(frozen=True)
class Refinement:
    """The refined camera and its statistics.

    Attributes
    ----------
    camera_from_icrs : numpy.ndarray
        ``(3, 3)`` R.
    focal_length_px : float
    principal_point_px : (float, float)
    residual_px : numpy.ndarray
        ``(N, 2)`` measured minus predicted positions.
    sigma : dict
        One-sigma uncertainties from the covariance (``attitude_rad`` (3,),
        ``focal_length_px``, ``principal_point_px`` (2,) or None).
    principal_point_fitted : bool
    """

    camera_from_icrs: np.ndarray
    focal_length_px: float
    principal_point_px: tuple[float, float]
    residual_px: np.ndarray
    sigma: dict
    principal_point_fitted: bool


def project(R, focal_length_px, principal_point_px, parity, e):
    """Pixel positions ``(N, 2)`` of sky directions ``e`` (18); NaN behind the camera
    (:func:`~boresight.solve.kernels.pinhole`, compiled)."""
    return project_in_frame(R, focal_length_px, principal_point_px, parity, e)[0]


def project_in_frame(R, focal_length_px, principal_point_px, parity, e, size=(0, 0)):
    """:func:`project`, and the indices of the directions that fall in a frame of
    ``size`` (width, height) pixels (all in front of the camera when not given)."""
    from boresight.solve import kernels  # numba, imported when needed

    return kernels.pinhole(np.ascontiguousarray(R, dtype=np.float64), float(focal_length_px),
                           float(principal_point_px[0]), float(principal_point_px[1]),
                           float(parity), np.ascontiguousarray(e, dtype=np.float64).reshape(-1, 3),
                           float(size[0]), float(size[1]))


def refine_camera(R, focal_length_px: float, principal_point_px, parity: int, e, xy, *,
                  fit_focal_length: bool = True, fit_principal_point: bool = False,
                  max_principal_point_sigma_px: float = 1.0, iterations: int = ITERATIONS,
                  sigma_px=None) -> Refinement:
    """Refine R, Φ and (optionally) the principal point on matched stars (e, xy).

    ``sigma_px`` (one per star, per axis) weights each star by 1/σ²; all equal by
    default.  The uncertainties in ``sigma`` are scaled by the fit's own χ²/dof.
    """
    e, xy = np.asarray(e, float), np.asarray(xy, float)
    scale = (np.ones(len(e)) if sigma_px is None
             else 1.0 / np.asarray(sigma_px, float).reshape(len(e)))
    result = _gauss_newton(R, focal_length_px, principal_point_px, parity, e, xy,
                           fit_focal_length, fit_principal_point, iterations, scale)
    if fit_principal_point:
        sigma_pp = result.sigma["principal_point_px"]
        if sigma_pp is None or not np.all(sigma_pp <= max_principal_point_sigma_px):
            result = _gauss_newton(R, focal_length_px, principal_point_px, parity, e, xy,
                                   fit_focal_length, False, iterations, scale)
    return result


def _gauss_newton(R, focal, centre, parity, e, xy, fit_focal, fit_centre, iterations, scale):
    """Gauss–Newton on the normal equations, the loop compiled
    (:func:`~boresight.solve.fitting.gauss_newton` over
    :func:`~boresight.solve.fitting.normal_equations`; the design matrix is
    ``_linearise``'s, which the tests check it against)."""
    from boresight.solve import fitting  # numba, imported when needed

    R = np.ascontiguousarray(R, dtype=np.float64)
    centre = np.asarray(centre, float)
    e, xy = np.ascontiguousarray(e, dtype=np.float64), np.ascontiguousarray(xy, dtype=np.float64)
    scale = np.ascontiguousarray(scale, dtype=np.float64)
    R, focal, cx, cy, A, rr = fitting.gauss_newton(
        R, float(focal), float(centre[0]), float(centre[1]), float(parity), e, xy, scale,
        bool(fit_focal), bool(fit_centre), int(iterations))
    centre = np.array([cx, cy])
    residual = xy - project(R, focal, centre, parity, e)
    return Refinement(R, focal, (float(centre[0]), float(centre[1])), residual,
                      fit_sigma(A, rr, len(e), fit_focal, fit_centre), bool(fit_centre))


def fit_sigma(A, rr, stars: int, fit_focal: bool, fit_centre: bool) -> dict:
    """One-sigma errors of a fit's parameters from its JᵀJ and rᵀr, scaled by χ²/dof:
    ``attitude_rad`` (3,), ``focal_length_px`` and ``principal_point_px`` (2,), None
    for those not fitted; inf where JᵀJ is singular."""
    from boresight.solve import fitting  # numba, imported when needed

    errors = fitting.parameter_errors(np.ascontiguousarray(A, dtype=np.float64), float(rr),
                                      int(stars))
    return sigma_dict(errors, fit_focal, fit_centre)


def sigma_dict(errors, fit_focal: bool, fit_centre: bool) -> dict:
    """:func:`fit_sigma`'s dict of the errors of the fitted parameters, in their order
    (attitude (3), then Φ and the centre (2) where fitted)."""
    return {"attitude_rad": errors[:3],
            "focal_length_px": float(errors[3]) if fit_focal else None,
            "principal_point_px": errors[3 + bool(fit_focal):] if fit_centre else None}


def _linearise(R, focal, centre, parity, e, xy, fit_focal, fit_centre):
    """Jacobian of the predicted positions and the residual (measured − predicted)."""
    f = e @ R.T
    fx, fy, fz = f[:, 0], f[:, 1], f[:, 2]
    u, v = fx / fz, fy / fz
    zero = np.zeros_like(fx)
    # d f / d δ for f ← f + δ × f
    dfx = np.stack([zero, fz, -fy], axis=1)
    dfy = np.stack([-fz, zero, fx], axis=1)
    dfz = np.stack([fy, -fx, zero], axis=1)
    du = (dfx - u[:, None] * dfz) / fz[:, None]
    dv = (dfy - v[:, None] * dfz) / fz[:, None]
    columns_x = [parity * focal * du]
    columns_y = [focal * dv]
    if fit_focal:
        columns_x.append((parity * u)[:, None])
        columns_y.append(v[:, None])
    if fit_centre:
        columns_x.append(np.column_stack([np.ones_like(u), zero]))
        columns_y.append(np.column_stack([zero, np.ones_like(u)]))
    jx, jy = np.hstack(columns_x), np.hstack(columns_y)
    jacobian = np.empty((2 * len(e), jx.shape[1]))
    jacobian[0::2], jacobian[1::2] = jx, jy
    predicted_x = parity * focal * u + centre[0]
    predicted_y = focal * v + centre[1]
    residual = np.empty(2 * len(e))
    residual[0::2] = xy[:, 0] - predicted_x
    residual[1::2] = xy[:, 1] - predicted_y
    return jacobian, residual
