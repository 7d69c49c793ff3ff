"""The rotation group SO(3): hat/vee, exp/log, projection, Jacobians.

Vectorised over leading dimensions. Rotation vectors are in radians.
"""

from __future__ import annotations

import numpy as np

from .quaternion import matrix_from_quaternion, quaternion_from_matrix

__all__ = [
    "hat",
    "vee",
    "exp_so3",
    "log_so3",
    "project_so3",
    "rotation_angle",
    "jac_right_so3",
    "jac_right_inv_so3",
]

_SMALL = 1e-6
#: hat(w) = w @ _HAT reshaped: row j is the flattened generator of axis j.
_HAT = np.array(
    [[0.0, 0, 0, 0, 0, -1, 0, 1, 0], [0, 0, 1, 0, 0, 0, -1, 0, 0], [0, -1, 0, 1, 0, 0, 0, 0, 0]]
)


def hat(w):
    """Skew-symmetric matrix of ``w``: ``hat(w) @ u == cross(w, u)``.

    Parameters
    ----------
    w : array_like, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    w = np.asarray(w, dtype=float)
    # one product with the generators (entries are +-w_j or 0 exactly) instead of six assignments
    return (w @ _HAT).reshape(w.shape[:-1] + (3, 3))


def vee(W):
    """Inverse of :func:`hat` (uses the antisymmetric part)."""
    W = np.asarray(W, dtype=float)
    return 0.5 * np.stack(
        [W[..., 2, 1] - W[..., 1, 2], W[..., 0, 2] - W[..., 2, 0], W[..., 1, 0] - W[..., 0, 1]], -1
    )


def exp_so3(w):
    """Rotation matrix ``exp(hat(w))`` (Rodrigues), exact near zero.

    Parameters
    ----------
    w : array_like, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    w = np.asarray(w, dtype=float)
    th = np.linalg.norm(w, axis=-1)
    half = 0.5 * th
    # sin(th/2)/th with its Taylor series near zero; then via the quaternion,
    # which keeps the result orthonormal to rounding error at every angle.
    s = np.where(th < _SMALL, 0.5 - th**2 / 48.0, np.sin(half) / np.where(th < _SMALL, 1.0, th))
    q = np.concatenate([np.cos(half)[..., None], s[..., None] * w], axis=-1)
    return matrix_from_quaternion(q)


def log_so3(R):
    """Rotation vector of ``R``, angle in ``[0, pi]``, robust near 0 and pi.

    Goes through the largest-pivot quaternion, so it does not suffer the
    ``arccos((tr R - 1) / 2)`` loss of precision near 0 and pi.

    Parameters
    ----------
    R : array_like, shape (..., 3, 3)

    Returns
    -------
    ndarray, shape (..., 3)
    """
    R = np.asarray(R, dtype=float)
    # Row 0 of Shepperd's matrix, (1 + tr R, vee(R - R^T)) = 4 w q, is the quaternion up to a
    # positive factor. While 1 + tr R >= 1 (angles up to 120 degrees) w is at least 1/2 and this row
    # is as accurate as the largest pivot: the general construction is needed only beyond (the
    # refiner's residuals are small rotations, and this is its most frequent call).
    k0 = 1.0 + R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2]
    if (k0 >= 1.0).all():
        w = k0
        v = np.stack(
            [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]],
            -1,
        )
    else:
        q = quaternion_from_matrix(R)  # w >= 0
        w, v = q[..., 0], q[..., 1:]
    sv = np.sqrt(np.einsum("...i,...i->...", v, v))
    th = 2.0 * np.arctan2(sv, w)
    # theta / |v|; both branches are homogeneous of degree -1 in (w, v), so the row's factor cancels
    small = sv < 1e-12 * np.sqrt(w * w + sv * sv)
    scale = np.where(small, 2.0 / np.where(w == 0, 1.0, w), th / np.where(small, 1.0, sv))
    return scale[..., None] * v


def rotation_angle(R):
    """Geodesic angle of ``R`` in radians, shape (...)."""
    return np.linalg.norm(log_so3(R), axis=-1)


def project_so3(M):
    """Nearest rotation matrix in the Frobenius norm (SVD with handedness fix).

    Parameters
    ----------
    M : array_like, shape (..., 3, 3)

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    M = np.asarray(M, dtype=float)
    U, _, Vt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(U @ Vt))
    d = np.where(d == 0, 1.0, d)
    U = U.copy()
    U[..., :, 2] *= d[..., None]
    return U @ Vt


def _cross(a, b):
    """Cross products of (..., 3) arrays (``np.cross`` costs twice as much on small stacks)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(a.shape if a.shape == b.shape else np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def _hat_squared(w, th2):
    """``hat(w) @ hat(w) = w w^T - |w|^2 I`` from ``w`` (..., 3) and ``th2`` (..., 1, 1).

    Computed without a matrix product.
    """
    return w[..., :, None] * w[..., None, :] - th2 * np.eye(3)


#: Taylor coefficients in theta^2 of
#: :math:`c(\theta) = 1/\theta^2 - (1 + \cos\theta)/(2\theta\sin\theta)`.
_C_SERIES = np.array(
    [1 / 12, 1 / 720, 1 / 30240, 1 / 1209600, 1 / 47900160, 691 / 1307674368000, 1 / 74724249600]
)
#: Below this theta^2 the 7-term series (truncation below 1e-16 relative) replaces closed forms that
#: lose eps/theta^2 or more to cancellation.
_SERIES_TH2 = 0.25
_POWERS = np.arange(7)


def _power_series(th2, coefficients):
    """Power series in ``th2`` (...,), shape (..., k).

    The coefficients (k, 7) multiply theta^0, theta^2, ..., theta^12.
    """
    return (th2[..., None] ** _POWERS) @ coefficients.T


def _jac_inv_closed(th):
    r""":math:`c(\theta)` of :func:`jac_right_inv_so3` in closed form.

    Used for :math:`\theta^2 \ge` ``_SERIES_TH2``.
    """
    # (1 + cos) / sin = cot(theta / 2): no cancellation of two vanishing terms near pi
    return 1.0 / th**2 - 1.0 / (2 * th * np.tan(th / 2))


def _jac_inv_coefficient(th2):
    r"""The :math:`[w]^2` coefficient c of :math:`J_r^{-1}(w) = I + \tfrac12[w] + c[w]^2`.

    ``th2`` holds the squared angles.
    """
    c = _power_series(th2, _C_SERIES[None])[..., 0]
    big = th2 >= _SERIES_TH2
    if big.any():
        c = np.where(big, _jac_inv_closed(np.sqrt(np.where(big, th2, 1.0))), c)
    return c


def _jac_coefficients(th2):
    r"""The coefficients a, b of :math:`J_r(w) = I - a[w] + b[w]^2` for squared angles ``th2``.

    Here :math:`a = (1 - \cos\theta)/\theta^2` and :math:`b = (\theta - \sin\theta)/\theta^3`,
    evaluated as series near zero.
    """
    th = np.sqrt(th2)
    small = th < 1e-4
    ths = np.where(small, 1.0, th)
    a = np.where(small, 0.5 - th2 / 24.0, (1 - np.cos(ths)) / ths**2)
    b = np.where(small, 1.0 / 6.0 - th2 / 120.0, (ths - np.sin(ths)) / ths**3)
    return a, b


def jac_right_so3(w):
    r"""Right Jacobian: :math:`\exp(w + \delta) \approx \exp(w)\exp(J_r(w)\delta)`.

    Parameters
    ----------
    w : array_like, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    w = np.asarray(w, dtype=float)
    th2 = np.sum(w * w, axis=-1)[..., None, None]
    a, b = _jac_coefficients(th2)
    return np.eye(3) - a * hat(w) + b * _hat_squared(w, th2)


def jac_right_inv_so3(w):
    """Inverse of :func:`jac_right_so3`, shape (..., 3, 3)."""
    w = np.asarray(w, dtype=float)
    th2 = np.sum(w * w, axis=-1)
    c = _jac_inv_coefficient(th2)[..., None, None]
    return np.eye(3) + 0.5 * hat(w) + c * _hat_squared(w, th2[..., None, None])
