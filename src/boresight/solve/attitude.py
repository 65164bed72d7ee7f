"""Rotations between the sky and the camera: from two vector pairs (the paper) and from
many (Wahba's problem).

Both return the paper's R, ``camera_from_icrs``: ``f = R·e`` (16), ``e = Rᵀ·f`` (17).
"""

import numpy as np


def triad_basis(v0: np.ndarray, v1: np.ndarray) -> np.ndarray:
    """The paper's orthonormal basis of two directions, as the columns of a matrix.

    ``B0 = v0``, ``B2`` the unit vector along ``v0 × v1``, ``B1 = B2 × B0``: a right
    triplet, so ``det = +1``.  Works on stacks ``(..., 3)``.
    """
    b0 = v0 / np.linalg.norm(v0, axis=-1, keepdims=True)
    b2 = np.cross(b0, v1)
    b2 = b2 / np.linalg.norm(b2, axis=-1, keepdims=True)
    b1 = np.cross(b2, b0)
    return np.stack([b0, b1, b2], axis=-1)


def rotation_from_two_pairs(e0, e1, f0, f1) -> np.ndarray:
    """R with ``R·e0 = f0`` exactly and ``R·e1`` in the plane of ``f0, f1`` (paper §4).

    The paper writes ``R = BE·BFᵀ`` for "the matrix translating the basis BE into
    BF"; with (16), ``f = R·e``, that matrix is ``BF·BEᵀ`` (a vector with
    coordinates c in the basis is ``e = BE·c`` in the sky and ``f = BF·c`` in the
    camera), which is what is computed here.  Stacks ``(..., 3)`` give ``(..., 3, 3)``.

    Examples
    --------
    >>> from boresight.geometry import camera_from_pointing
    >>> R = camera_from_pointing(1.0, 0.3, 0.5)
    >>> e = np.array([[0.5, 0.5, 0.7071], [0.52, 0.48, 0.7071]])
    >>> f = e @ R.T
    >>> bool(np.allclose(rotation_from_two_pairs(e[0], e[1], f[0], f[1]), R))
    True
    """
    be, bf = triad_basis(np.asarray(e0, float), np.asarray(e1, float)), triad_basis(
        np.asarray(f0, float), np.asarray(f1, float))
    return bf @ np.swapaxes(be, -1, -2)


def wahba_rotation(e: np.ndarray, f: np.ndarray, weights=None) -> np.ndarray:
    """The rotation R minimising Σ wᵢ |fᵢ − R·eᵢ|² (Wahba's problem, by SVD).

    Markley's SVD solution with the determinant guarded, so the result is a proper
    rotation (det = +1) even for nearly coplanar vectors.
    """
    e, f = np.asarray(e, float), np.asarray(f, float)
    w = np.ones(len(e)) if weights is None else np.asarray(weights, float)
    b = (f * w[:, None]).T @ e  # B = Σ w f eᵀ
    u, _, vt = np.linalg.svd(b)
    if np.linalg.det(u @ vt) < 0:  # det(U)·det(Vᵀ) = −1: flip the least axis
        u[:, 2] = -u[:, 2]
    return u @ vt


def is_rotation(R: np.ndarray, tolerance: float = 1e-9) -> bool:
    """Whether ``R`` is orthonormal with determinant +1 (the paper's checks)."""
    R = np.asarray(R, float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        return False
    return bool(np.abs(R @ R.T - _IDENTITY).max() <= tolerance
                and abs(np.linalg.det(R) - 1.0) < tolerance)


_IDENTITY = np.eye(3)
