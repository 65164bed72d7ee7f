"""Compiled least squares of the solve (numba): the pinhole fit's normal equations and
Gauss–Newton steps on attitude, focal length and principal point, their Cholesky
solve and the parameters' errors, and the rotations the fits need (a small rotation,
the nearest orthonormal matrix, the polar factor for Wahba's problem), each written
out for the 3×3 and k ≤ 6 cases, where LAPACK's set-up costs more than the
arithmetic.

``tests/test_solve.py`` checks each against numpy (``refine._linearise``, the SVD,
the inverse).
"""

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def normal_equations(R, focal, cx, cy, parity, e, xy, scale, fit_focal, fit_centre):
    """JᵀJ, Jᵀr and rᵀr of the weighted pinhole fit (:mod:`boresight.solve.refine`).

    The same linearisation as ``refine._linearise`` (a small rotation δ applied to R,
    then Φ, then the principal point), accumulated star by star so that no
    ``(2N, k)`` Jacobian is built; ``scale`` is each star's 1/σ.
    """
    k = 3 + (1 if fit_focal else 0) + (2 if fit_centre else 0)
    A = np.empty((k, k))
    b = np.empty(k)
    rr = _accumulate(R, focal, cx, cy, parity, e, xy, scale, fit_focal, fit_centre, A, b,
                     np.empty(k), np.empty(k))
    return A, b, rr


@numba.njit(cache=True, nogil=True, inline="always")
def _accumulate(R, focal, cx, cy, parity, e, xy, scale, fit_focal, fit_centre, A, b, jx, jy):
    """:func:`normal_equations` into ``A`` (k×k) and ``b`` (k), with ``jx`` and ``jy``
    (k) for one star's Jacobian rows: no array made (Gauss–Newton's steps reuse
    them).  Returns rᵀr."""
    k = A.shape[0]
    A[:, :] = 0.0
    b[:] = 0.0
    rr = 0.0
    r = _nine(R)
    for n in range(e.shape[0]):
        u, v, jx[0], jx[1], jx[2], jy[0], jy[1], jy[2] = _star_terms(
            r, e[n, 0], e[n, 1], e[n, 2], focal, parity)
        c = 3
        if fit_focal:
            jx[c], jy[c] = parity * u, v
            c += 1
        if fit_centre:
            jx[c], jy[c] = 1.0, 0.0
            jx[c + 1], jy[c + 1] = 0.0, 1.0
        rx = xy[n, 0] - (parity * focal * u + cx)
        ry = xy[n, 1] - (focal * v + cy)
        w = scale[n] * scale[n]
        for i in range(k):
            b[i] += w * (jx[i] * rx + jy[i] * ry)
            for j in range(i, k):  # the upper half; JᵀJ is symmetric
                A[i, j] += w * (jx[i] * jx[j] + jy[i] * jy[j])
        rr += w * (rx * rx + ry * ry)
    for i in range(k):  # the lower half the same sums, as the products commute exactly
        for j in range(i):
            A[i, j] = A[j, i]
    return rr


@numba.njit(cache=True, nogil=True, inline="always")
def _nine(R):
    """The 3×3 R's values, row by row, as a tuple (scalars: no array passed on)."""
    return (R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2], R[2, 0], R[2, 1], R[2, 2])


@numba.njit(cache=True, nogil=True, inline="always")
def _star_terms(r, ex, ey, ez, focal, parity):
    """A star's pinhole position over Φ (u = fx/fz, v = fy/fz, f = R·e, R's values ``r``
    row by row) and its Jacobian in the attitude, the x row's three terms then the y
    row's: d f / d δ for f ← f + δ × f is dfx = (0, fz, −fy), dfy = (−fz, 0, fx),
    dfz = (fy, −fx, 0)."""
    fx = r[0] * ex + r[1] * ey + r[2] * ez
    fy = r[3] * ex + r[4] * ey + r[5] * ez
    fz = r[6] * ex + r[7] * ey + r[8] * ez
    u, v = fx / fz, fy / fz
    return (u, v, parity * focal * (0.0 - u * fy) / fz, parity * focal * (fz + u * fx) / fz,
            parity * focal * (-fy) / fz, focal * (-fz - v * fy) / fz, focal * (v * fx) / fz,
            focal * fx / fz)


@numba.njit(cache=True, nogil=True, inline="always")
def _small_into(sums, fit_focal, A, b):
    """:func:`_small_sums`' JᵀJ (both halves) into the k×k ``A`` and, unless ``b`` is
    empty, Jᵀr into ``b``."""
    a00, a01, a02, a03, a11, a12, a13, a22, a23, a33, b0, b1, b2, b3, _ = sums
    A[0, 0], A[0, 1], A[0, 2] = a00, a01, a02
    A[1, 0], A[1, 1], A[1, 2] = a01, a11, a12
    A[2, 0], A[2, 1], A[2, 2] = a02, a12, a22
    if fit_focal:
        A[0, 3], A[1, 3], A[2, 3], A[3, 3] = a03, a13, a23, a33
        A[3, 0], A[3, 1], A[3, 2] = a03, a13, a23
    if b.shape[0]:
        b[0], b[1], b[2] = b0, b1, b2
        if fit_focal:
            b[3] = b3


@numba.njit(cache=True, nogil=True, inline="always")
def _small_sums(R, focal, cx, cy, parity, e, xy, scale, fit_focal):
    """JᵀJ's upper half (a00 … a33, row by row), Jᵀr (b0 … b3) and rᵀr of a fit without
    the centre (k = 3, or 4 with Φ; the fourth row and column 0 without it), each sum in
    a scalar of its own: the terms as :func:`_accumulate` makes them, added in its order
    (the same values to the bit), and no loop over k × k entries of arrays for every
    star."""
    a00 = a01 = a02 = a03 = a11 = a12 = a13 = a22 = a23 = a33 = 0.0
    b0 = b1 = b2 = b3 = 0.0
    rr = 0.0
    r = _nine(R)
    for n in range(e.shape[0]):
        u, v, x0, x1, x2, y0, y1, y2 = _star_terms(r, e[n, 0], e[n, 1], e[n, 2], focal, parity)
        rx = xy[n, 0] - (parity * focal * u + cx)
        ry = xy[n, 1] - (focal * v + cy)
        w = scale[n] * scale[n]
        b0 += w * (x0 * rx + y0 * ry)
        a00 += w * (x0 * x0 + y0 * y0)
        a01 += w * (x0 * x1 + y0 * y1)
        a02 += w * (x0 * x2 + y0 * y2)
        b1 += w * (x1 * rx + y1 * ry)
        a11 += w * (x1 * x1 + y1 * y1)
        a12 += w * (x1 * x2 + y1 * y2)
        b2 += w * (x2 * rx + y2 * ry)
        a22 += w * (x2 * x2 + y2 * y2)
        if fit_focal:
            x3, y3 = parity * u, v
            a03 += w * (x0 * x3 + y0 * y3)
            a13 += w * (x1 * x3 + y1 * y3)
            a23 += w * (x2 * x3 + y2 * y3)
            b3 += w * (x3 * rx + y3 * ry)
            a33 += w * (x3 * x3 + y3 * y3)
        rr += w * (rx * rx + ry * ry)
    return a00, a01, a02, a03, a11, a12, a13, a22, a23, a33, b0, b1, b2, b3, rr


@numba.njit(cache=True, nogil=True, inline="always")
def _small_step(sums, fit_focal):
    """:func:`_solve_into` of :func:`_small_sums`' k = 3 or 4 (with Φ) in scalars, the
    same operations in the same order (each sum below is its loop's, left to right):
    whether JᵀJ is numerically positive definite, and the step x0 … x3 (x3 0 without Φ;
    unfinished where it is not)."""
    a00, a01, a02, a03, a11, a12, a13, a22, a23, a33, b0, b1, b2, b3, _ = sums
    failed = (False, 0.0, 0.0, 0.0, 0.0)
    if not a00 > 1e-300 * max(abs(a00), 1.0):
        return failed
    l00 = np.sqrt(a00)
    l10, l20, l30 = a01 / l00, a02 / l00, (a03 / l00 if fit_focal else 0.0)
    d = a11 - l10 * l10
    if not d > 1e-300 * max(abs(a11), 1.0):
        return failed
    l11 = np.sqrt(d)
    l21, l31 = (a12 - l20 * l10) / l11, ((a13 - l30 * l10) / l11 if fit_focal else 0.0)
    d = a22 - l20 * l20 - l21 * l21
    if not d > 1e-300 * max(abs(a22), 1.0):
        return failed
    l22 = np.sqrt(d)
    y0 = b0 / l00
    y1 = (b1 - l10 * y0) / l11
    y2 = (b2 - l20 * y0 - l21 * y1) / l22
    if not fit_focal:
        x2 = y2 / l22
        x1 = (y1 - l21 * x2) / l11
        return True, (y0 - l10 * x1 - l20 * x2) / l00, x1, x2, 0.0
    l32 = (a23 - l30 * l20 - l31 * l21) / l22
    d = a33 - l30 * l30 - l31 * l31 - l32 * l32
    if not d > 1e-300 * max(abs(a33), 1.0):
        return failed
    l33 = np.sqrt(d)
    x3 = (b3 - l30 * y0 - l31 * y1 - l32 * y2) / l33 / l33
    x2 = (y2 - l32 * x3) / l22
    x1 = (y1 - l21 * x2 - l31 * x3) / l11
    return True, (y0 - l10 * x1 - l20 * x2 - l30 * x3) / l00, x1, x2, x3


@numba.njit(cache=True, nogil=True)
def small_rotation(dx, dy, dz):
    """exp([δ]×): the rotation by |δ| about δ (Rodrigues), written out (numba's 3×3
    matrix products call BLAS, which costs more than the arithmetic)."""
    out = np.empty((3, 3))
    (out[0, 0], out[0, 1], out[0, 2], out[1, 0], out[1, 1], out[1, 2], out[2, 0], out[2, 1],
     out[2, 2]) = _rotation_terms(dx, dy, dz)
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def _rotation_terms(dx, dy, dz):
    """:func:`small_rotation`'s nine values, row by row: I + sin·K + (1 − cos)·K², K = [k]×
    of the unit axis k, K² = k kᵀ − I (I where |δ| < 1e-15)."""
    t00, t11, t22 = 1.0, 1.0, 1.0
    t01 = t02 = t10 = t12 = t20 = t21 = 0.0
    angle = np.sqrt(dx * dx + dy * dy + dz * dz)
    if not angle < 1e-15:
        kx, ky, kz = dx / angle, dy / angle, dz / angle
        s, c = np.sin(angle), 1.0 - np.cos(angle)
        t00 += c * (kx * kx - 1.0)
        t11 += c * (ky * ky - 1.0)
        t22 += c * (kz * kz - 1.0)
        t01 = -s * kz + c * kx * ky
        t10 = s * kz + c * kx * ky
        t02 = s * ky + c * kx * kz
        t20 = -s * ky + c * kx * kz
        t12 = -s * kx + c * ky * kz
        t21 = s * kx + c * ky * kz
    return t00, t01, t02, t10, t11, t12, t20, t21, t22


@numba.njit(cache=True, nogil=True, inline="always")
def _turn_into(dx, dy, dz, R):
    """R ← exp([δ]×)·R in place (:func:`small_rotation` times R, in scalars)."""
    t00, t01, t02, t10, t11, t12, t20, t21, t22 = _rotation_terms(dx, dy, dz)
    for j in range(3):
        r0, r1, r2 = R[0, j], R[1, j], R[2, j]
        R[0, j] = t00 * r0 + t01 * r1 + t02 * r2
        R[1, j] = t10 * r0 + t11 * r1 + t12 * r2
        R[2, j] = t20 * r0 + t21 * r1 + t22 * r2


@numba.njit(cache=True, nogil=True)
def cholesky(A):
    """L (lower triangular) with A = L·Lᵀ of the symmetric k×k ``A`` of a fit (k ≤ 6:
    written out, a tenth of the time of numba's LAPACK call for such a matrix), and
    whether A is numerically positive definite (False: singular, L unfinished)."""
    L = np.zeros(A.shape)
    return L, _cholesky_into(A, L)


@numba.njit(cache=True, nogil=True, inline="always")
def _cholesky_into(A, L):
    """:func:`cholesky` into the k×k ``L``, zero above its diagonal (only the lower
    triangle is written); returns whether A is positive definite."""
    k = A.shape[0]
    for j in range(k):
        d = A[j, j]
        for m in range(j):
            d -= L[j, m] * L[j, m]
        if not d > 1e-300 * max(abs(A[j, j]), 1.0):
            return False
        L[j, j] = np.sqrt(d)
        for i in range(j + 1, k):
            v = A[i, j]
            for m in range(j):
                v -= L[i, m] * L[j, m]
            L[i, j] = v / L[j, j]
    return True


@numba.njit(cache=True, nogil=True)
def solve_normal(A, b):
    """x with A·x = b for the symmetric JᵀJ of a fit, by Cholesky (:func:`cholesky`);
    where A is not numerically positive definite (singular), the least-squares
    minimum-norm step."""
    k = b.shape[0]
    x = np.empty(k)
    if not _solve_into(A, b, np.zeros((k, k)), np.empty(k), x):
        return np.linalg.lstsq(A, b)[0]
    return x


@numba.njit(cache=True, nogil=True, inline="always")
def _solve_into(A, b, L, y, x):
    """:func:`solve_normal` by Cholesky into ``x``, with ``L`` (k×k, zero above its
    diagonal) and ``y`` (k) for the factor and the forward pass; False (``x``
    unfinished) where A is not numerically positive definite."""
    k = b.shape[0]
    if not _cholesky_into(A, L):
        return False
    for i in range(k):
        v = b[i]
        for m in range(i):
            v -= L[i, m] * y[m]
        y[i] = v / L[i, i]
    for i in range(k - 1, -1, -1):
        v = y[i]
        for m in range(i + 1, k):
            v -= L[m, i] * x[m]
        x[i] = v / L[i, i]
    return True


@numba.njit(cache=True, nogil=True)
def gauss_newton(R, focal, cx, cy, parity, e, xy, scale, fit_focal, fit_centre, iterations):
    """Gauss–Newton steps on :func:`normal_equations` until a step moves the attitude by
    less than 1e-7 px and Φ and the centre by less than 1e-7 px, at most ``iterations``
    (the loop of ``refine._gauss_newton``, compiled).  Returns R (made orthonormal to
    the last bit, :func:`_orthonormal`), Φ, the centre, and JᵀJ and rᵀr at the
    solution.  Where
    JᵀJ is singular the step is the least-squares (minimum-norm) one
    (:func:`solve_normal`)."""
    if not fit_centre:
        return _gauss_newton_small(R, focal, cx, cy, parity, e, xy, scale, fit_focal,
                                   iterations)
    R = R.copy()
    # The steps' arrays, made once (a numba array costs an allocation; 44 a call before).
    k = 3 + (1 if fit_focal else 0) + (2 if fit_centre else 0)
    A, b, jx, jy = np.empty((k, k)), np.empty(k), np.empty(k), np.empty(k)
    L, y, x = np.zeros((k, k)), np.empty(k), np.empty(k)
    for _ in range(iterations):
        _accumulate(R, focal, cx, cy, parity, e, xy, scale, fit_focal, fit_centre, A, b, jx,
                    jy)
        if not _solve_into(A, b, L, y, x):
            x[:] = np.linalg.lstsq(A, b)[0]  # (into x: the step stays one array)
        _turn_into(x[0], x[1], x[2], R)
        k = 3
        if fit_focal:
            focal += x[k]
            k += 1
        if fit_centre:
            cx += x[k]
            cy += x[k + 1]
        big = 0.0
        for i in range(3, x.shape[0]):
            big = max(big, abs(x[i]))
        if max(abs(x[0]), abs(x[1]), abs(x[2])) * focal < 1e-7 and big < 1e-7:
            break
    rr = _accumulate(R, focal, cx, cy, parity, e, xy, scale, fit_focal, fit_centre, A, b, jx,
                     jy)
    return _orthonormal(R), focal, cx, cy, A, rr


@numba.njit(cache=True, nogil=True)
def _gauss_newton_small(R, focal, cx, cy, parity, e, xy, scale, fit_focal, iterations):
    """:func:`gauss_newton` of a fit without the centre (k = 3, or 4 with Φ), its steps
    in scalars (:func:`_small_sums`, :func:`_small_step`; numba counts the references
    of every array a step passes on, an atomic operation each): the same steps and
    values to the bit."""
    R = R.copy()
    k = 4 if fit_focal else 3
    steps = 0
    settled = False
    while True:  # JᵀJ at each R, the last one's kept (as gauss_newton's final sums)
        sums = _small_sums(R, focal, cx, cy, parity, e, xy, scale, fit_focal)
        if settled or steps == iterations:
            break
        good, x0, x1, x2, x3 = _small_step(sums, fit_focal)
        if not good:  # singular: the least-squares (minimum-norm) step
            A, b = np.empty((k, k)), np.empty(k)
            _small_into(sums, fit_focal, A, b)
            x = np.linalg.lstsq(A, b)[0]
            x0, x1, x2 = x[0], x[1], x[2]
            x3 = x[3] if fit_focal else 0.0
        _turn_into(x0, x1, x2, R)
        big = 0.0
        if fit_focal:
            focal += x3
            big = max(big, abs(x3))
        steps += 1
        settled = max(abs(x0), abs(x1), abs(x2)) * focal < 1e-7 and big < 1e-7
    A = np.empty((k, k))
    _small_into(sums, fit_focal, A, A[0, :0])  # (no Jᵀr wanted: an empty view)
    rr = sums[14]
    return _orthonormal(R), focal, cx, cy, A, rr


@numba.njit(cache=True, nogil=True)
def _orthonormal(R):
    """The orthonormal matrix nearest a product of rotations, R·(3I − RᵀR)/2 twice:
    the polar iteration, quadratic from the rounding of the products (1e-15) to the
    last bit, as the SVD's U·Vᵀ would be, at a tenth of its cost."""
    # In scalars (one array made, where three were), each product's terms left to right.
    o00, o01, o02 = R[0, 0], R[0, 1], R[0, 2]
    o10, o11, o12 = R[1, 0], R[1, 1], R[1, 2]
    o20, o21, o22 = R[2, 0], R[2, 1], R[2, 2]
    for _ in range(2):
        # 3I − OᵀO
        g00 = 3.0 - (o00 * o00 + o10 * o10 + o20 * o20)
        g01 = 0.0 - (o00 * o01 + o10 * o11 + o20 * o21)
        g02 = 0.0 - (o00 * o02 + o10 * o12 + o20 * o22)
        g10 = 0.0 - (o01 * o00 + o11 * o10 + o21 * o20)
        g11 = 3.0 - (o01 * o01 + o11 * o11 + o21 * o21)
        g12 = 0.0 - (o01 * o02 + o11 * o12 + o21 * o22)
        g20 = 0.0 - (o02 * o00 + o12 * o10 + o22 * o20)
        g21 = 0.0 - (o02 * o01 + o12 * o11 + o22 * o21)
        g22 = 3.0 - (o02 * o02 + o12 * o12 + o22 * o22)
        # O ← ½·O·(3I − OᵀO)
        o00, o01, o02 = (0.5 * (o00 * g00 + o01 * g10 + o02 * g20),
                         0.5 * (o00 * g01 + o01 * g11 + o02 * g21),
                         0.5 * (o00 * g02 + o01 * g12 + o02 * g22))
        o10, o11, o12 = (0.5 * (o10 * g00 + o11 * g10 + o12 * g20),
                         0.5 * (o10 * g01 + o11 * g11 + o12 * g21),
                         0.5 * (o10 * g02 + o11 * g12 + o12 * g22))
        o20, o21, o22 = (0.5 * (o20 * g00 + o21 * g10 + o22 * g20),
                         0.5 * (o20 * g01 + o21 * g11 + o22 * g21),
                         0.5 * (o20 * g02 + o21 * g12 + o22 * g22))
    out = np.empty((3, 3))
    out[0, 0], out[0, 1], out[0, 2] = o00, o01, o02
    out[1, 0], out[1, 1], out[1, 2] = o10, o11, o12
    out[2, 0], out[2, 1], out[2, 2] = o20, o21, o22
    return out


@numba.njit(cache=True, nogil=True)
def polar_rotation(B):
    """The orthogonal polar factor of the 3×3 ``B`` (U·Vᵀ of its SVD U·Σ·Vᵀ, the rotation
    nearest it) where det B > 0, by the scaled Newton iteration X ← (ζX + X⁻ᵀ/ζ)/2,
    ζ = (‖X⁻¹‖/‖X‖)^½, which converges quadratically in a few steps (written out: the
    3×3 SVD is a LAPACK call, a fifth of a small solve's time); and whether it did
    (False where det B ≤ 0, B is nearly singular or the steps did not settle: take
    the SVD then)."""
    X = B.copy()
    norm = np.sqrt(_squares(X))
    det = determinant(X)
    if not (norm > 0 and det > 1e-9 * (norm / np.sqrt(3.0)) ** 3):
        return X, False
    C = np.empty((3, 3))
    for _ in range(30):
        det = determinant(X)
        # X⁻ᵀ = cof(X) / det (the cofactor matrix)
        for i in range(3):
            for j in range(3):
                a, b = (i + 1) % 3, (i + 2) % 3
                c, d = (j + 1) % 3, (j + 2) % 3
                C[i, j] = (X[a, c] * X[b, d] - X[a, d] * X[b, c]) / det
        zeta = np.sqrt(np.sqrt(_squares(C)) / np.sqrt(_squares(X)))
        step = 0.0
        for i in range(3):
            for j in range(3):
                value = 0.5 * (zeta * X[i, j] + C[i, j] / zeta)
                step = max(step, abs(value - X[i, j]))
                X[i, j] = value
        if step < 1e-14:
            return _orthonormal(X), True
    return X, False


@numba.njit(cache=True, nogil=True, inline="always")
def _squares(X):
    """np.sum(X * X) of a 3×3 ``X``, in the same order (rows, then columns), without
    the array X * X."""
    total = 0.0
    for i in range(3):
        for j in range(3):
            total += X[i, j] * X[i, j]
    return total


@numba.njit(cache=True, nogil=True, inline="always")
def determinant(X):
    """det X of a 3×3 X, written out."""
    return (X[0, 0] * (X[1, 1] * X[2, 2] - X[1, 2] * X[2, 1])
            - X[0, 1] * (X[1, 0] * X[2, 2] - X[1, 2] * X[2, 0])
            + X[0, 2] * (X[1, 0] * X[2, 1] - X[1, 1] * X[2, 0]))


@numba.njit(cache=True, nogil=True)
def parameter_errors(A, rr, stars):
    """One-sigma errors of a fit's parameters: the square roots of the diagonal of
    (JᵀJ)⁻¹·rᵀr/dof, dof = 2·stars − parameters (at least 1), by :func:`cholesky`
    (LAPACK's inverse where JᵀJ is not numerically positive definite); inf where JᵀJ
    is singular."""
    k = A.shape[0]
    dof = max(2 * stars - k, 1)
    errors = np.full(k, np.inf)
    L, definite = cholesky(A)
    if definite:  # diag A⁻¹ = Σ_j (L⁻¹)_ji², L⁻¹ by forward substitution
        inverse_L = np.zeros((k, k))
        for c in range(k):
            for i in range(c, k):
                v = 1.0 if i == c else 0.0
                for m in range(c, i):
                    v -= L[i, m] * inverse_L[m, c]
                inverse_L[i, c] = v / L[i, i]
        for i in range(k):
            diagonal = 0.0
            for j in range(i, k):
                diagonal += inverse_L[j, i] * inverse_L[j, i]
            errors[i] = np.sqrt(max(diagonal * (rr / dof), 0.0))
        return errors
    try:
        inverse = np.linalg.inv(A)
    except Exception:  # singular: numpy's LinAlgError
        return errors
    for i in range(k):
        errors[i] = np.sqrt(max(inverse[i, i] * (rr / dof), 0.0))
    return errors
