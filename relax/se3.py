r"""Rigid transforms SE(3) as 4x4 homogeneous matrices, vectorised.

Tangent vectors are ``xi = (omega, v)``, rotation first, and
:math:`\xi^\wedge = \begin{bmatrix}\omega^\wedge & v\\ 0 & 0\end{bmatrix}`.
The project's perturbation is the right one, :math:`T = \bar T \exp(\xi^\wedge)`
(see ``docs/conventions.md``).

References
----------
T. D. Barfoot, *State Estimation for Robotics*, Cambridge University Press,
2017, section 7.1. https://doi.org/10.1017/9781316671528
"""
from __future__ import annotations

import numpy as np

from .so3 import _cross, _hat_squared, _jac_inv_coefficient, exp_so3, hat, jac_right_inv_so3, jac_right_so3, log_so3

__all__ = [
    "make_transform",
    "inverse_transform",
    "exp_se3",
    "log_se3",
    "adjoint",
    "jac_right_inv_se3",
]


def make_transform(R, t):
    """Stack rotations (..., 3, 3) and translations (..., 3) into (..., 4, 4)."""
    R = np.asarray(R, dtype=float)
    t = np.asarray(t, dtype=float)
    shape = np.broadcast_shapes(R.shape[:-2], t.shape[:-1])
    T = np.zeros(shape + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def inverse_transform(T):
    """Inverse of rigid transforms, using ``R^T`` (no general 4x4 inverse)."""
    T = np.asarray(T, dtype=float)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    return make_transform(Rt, -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3]))


def _jac_left_so3(w):
    return jac_right_so3(-np.asarray(w, dtype=float))


def exp_se3(xi):
    """Exponential map, ``xi`` of shape (..., 6) to transforms (..., 4, 4)."""
    xi = np.asarray(xi, dtype=float)
    w, v = xi[..., :3], xi[..., 3:]
    t = np.einsum("...ij,...j->...i", _jac_left_so3(w), v)
    return make_transform(exp_so3(w), t)


def log_se3(T):
    """Logarithm, transforms (..., 4, 4) to ``xi = (omega, v)`` of shape (..., 6)."""
    T = np.asarray(T, dtype=float)
    w = log_so3(T[..., :3, :3])
    t = T[..., :3, 3]
    # v = J_l(w)^-1 t with J_l(w)^-1 = J_r(-w)^-1 = I - [w]/2 + c [w]^2, applied as cross products
    th2 = np.sum(w * w, axis=-1, keepdims=True)
    c = _jac_inv_coefficient(np.sqrt(th2))
    v = t - 0.5 * _cross(w, t) + c * (w * np.sum(w * t, axis=-1, keepdims=True) - th2 * t)
    return np.concatenate([w, v], axis=-1)


def adjoint(T):
    r"""Adjoint :math:`\mathrm{Ad}_T` with :math:`T\exp(\xi^\wedge)T^{-1} = \exp((\mathrm{Ad}_T\xi)^\wedge)`.

    In the ``(omega, v)`` order, ``Ad_T = [[R, 0], [hat(t) R, R]]``.

    Parameters
    ----------
    T : array_like, shape (..., 4, 4)

    Returns
    -------
    ndarray, shape (..., 6, 6)
    """
    T = np.asarray(T, dtype=float)
    R = T[..., :3, :3]
    Ad = np.zeros(T.shape[:-2] + (6, 6))
    Ad[..., :3, :3] = R
    Ad[..., 3:, 3:] = R
    Ad[..., 3:, :3] = hat(T[..., :3, 3]) @ R
    return Ad


def _q_matrix(w, v):
    r"""Barfoot's :math:`Q(\rho, \phi)` block of the SE(3) left Jacobian (``w`` = phi, ``v`` = rho).

    Barfoot's series of products of :math:`[\phi]` and :math:`[\rho]` reduces, with
    :math:`[a][b] = b a^\top - (a\cdot b) I` and :math:`p = \phi\cdot\rho`, to
    :math:`(\tfrac12 - c_2\theta^2)[\rho] + c_1(\rho\phi^\top + \phi\rho^\top - 2pI)
    + (2c_2 - c_1)\,p\,[\phi] - 2c_3\,p\,[\phi]^2`: outer products instead of 3x3 matrix products.
    """
    th2 = np.sum(w * w, axis=-1)[..., None, None]
    th = np.sqrt(th2)
    small = th < 1e-3
    t = np.where(small, 1.0, th)
    c1 = np.where(small, 1 / 6 - th**2 / 120, (t - np.sin(t)) / t**3)
    c2 = np.where(small, 1 / 24 - th**2 / 720, (t**2 + 2 * np.cos(t) - 2) / (2 * t**4))
    c3 = np.where(small, 1 / 120 - th**2 / 2520, (2 * t - 3 * np.sin(t) + t * np.cos(t)) / (2 * t**5))
    p = np.sum(w * v, axis=-1)[..., None, None]
    vw = v[..., :, None] * w[..., None, :]
    return ((0.5 - c2 * th2) * hat(v) + c1 * (vw + np.swapaxes(vw, -1, -2) - 2 * p * np.eye(3))
            + p * ((2 * c2 - c1) * hat(w) - 2 * c3 * _hat_squared(w, th2)))


def jac_right_inv_se3(xi):
    r"""Inverse right Jacobian of SE(3) in the ``(omega, v)`` order.

    :math:`\log(\exp(\xi^\wedge)\exp(\delta^\wedge)) \approx \xi + J_r^{-1}(\xi)\,\delta`.

    Parameters
    ----------
    xi : array_like, shape (..., 6)

    Returns
    -------
    ndarray, shape (..., 6, 6)
    """
    xi = np.asarray(xi, dtype=float)
    w, v = -xi[..., :3], -xi[..., 3:]  # J_r(xi) = J_l(-xi)
    Ji = jac_right_inv_so3(xi[..., :3])  # = J_l(-w_orig)^-1
    Q = _q_matrix(w, v)
    out = np.zeros(xi.shape[:-1] + (6, 6))
    out[..., :3, :3] = Ji
    out[..., 3:, 3:] = Ji
    out[..., 3:, :3] = -Ji @ Q @ Ji
    return out
