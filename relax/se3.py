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

from .so3 import (
    _SERIES_TH2,
    _cross,
    _jac_coefficients,
    _jac_inv_coefficient,
    _power_series,
    exp_so3,
    hat,
    log_so3,
)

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
    return make_transform(np.swapaxes(T[..., :3, :3], -1, -2), _inverse_translation(T))


def _inverse_translation(T):
    """Translations (..., 3) of the inverses of transforms (..., 4, 4): ``-R^T t``."""
    return -np.einsum("...ji,...j->...i", T[..., :3, :3], T[..., :3, 3])


def exp_se3(xi):
    """Exponential map, ``xi`` of shape (..., 6) to transforms (..., 4, 4)."""
    xi = np.asarray(xi, dtype=float)
    w, v = xi[..., :3], xi[..., 3:]
    # t = J_l(w) v = v + a (w x v) + b w x (w x v), J_l(w) = J_r(-w) (relax.so3.jac_right_so3)
    a, b = _jac_coefficients(np.einsum("...i,...i->...", w, w)[..., None])
    wv = _cross(w, v)
    return make_transform(exp_so3(w), v + a * wv + b * _cross(w, wv))


def log_se3(T):
    """Logarithm, transforms (..., 4, 4) to ``xi = (omega, v)`` of shape (..., 6)."""
    return _log_se3(T)[0]


def _log_se3(T):
    """:func:`log_se3`, and the squared angles and coefficient ``c`` for :func:`_jac_right_inv`."""
    T = np.asarray(T, dtype=float)
    w = log_so3(T[..., :3, :3])
    t = T[..., :3, 3]
    # v = J_l(w)^-1 t with J_l(w)^-1 = J_r(-w)^-1 = I - [w]/2 + c [w]^2, applied as cross products
    th2 = np.einsum("...i,...i->...", w, w)
    c = _jac_inv_coefficient(th2)[..., None]
    v = (
        t
        - 0.5 * _cross(w, t)
        + c * (w * np.einsum("...i,...i->...", w, t)[..., None] - th2[..., None] * t)
    )
    return np.concatenate([w, v], axis=-1), th2, c[..., 0]


def adjoint(T):
    r"""Adjoint :math:`\mathrm{Ad}_T` of a transform T.

    It satisfies :math:`T\exp(\xi^\wedge)T^{-1} = \exp((\mathrm{Ad}_T\xi)^\wedge)`. In the
    ``(omega, v)`` order, ``Ad_T = [[R, 0], [hat(t) R, R]]``.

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


#: Taylor coefficients in theta^2 of the two further coefficients of :func:`jac_right_inv_se3`,
#: :math:`a_I = (\sin\theta - \theta)/(2\theta(1 - \cos\theta))` and
#: :math:`a_P = (\theta + \sin\theta)/(2\theta^3(1 - \cos\theta)) - 2/\theta^4`.
_SE3_SERIES = np.array(
    [
        [
            -1 / 6,
            -1 / 180,
            -1 / 5040,
            -1 / 151200,
            -1 / 4790016,
            -691 / 108972864000,
            -1 / 5337446400,
        ],
        [
            1 / 360,
            1 / 7560,
            1 / 201600,
            1 / 5987520,
            691 / 130767436800,
            1 / 6227020800,
            3617 / 762187345920000,
        ],
    ]
)


def jac_right_inv_se3(xi):
    r"""Inverse right Jacobian of SE(3) in the ``(omega, v)`` order.

    :math:`\log(\exp(\xi^\wedge)\exp(\delta^\wedge)) \approx \xi + J_r^{-1}(\xi)\,\delta`.

    With :math:`\xi = (\phi, \rho)`, :math:`\theta = |\phi|`, :math:`p = \phi\cdot\rho` and
    :math:`c` the coefficient of :func:`relax.so3.jac_right_inv_so3`,

    .. math::

        J_r^{-1}(\xi) = \begin{bmatrix} A & 0 \\ B & A \end{bmatrix},\quad
        A = (1 - c\theta^2) I + \tfrac12[\phi] + c\,\phi\phi^\top,\quad
        B = \tfrac12[\rho] + c(\rho\phi^\top + \phi\rho^\top) + p\,(a_I I + a_P\,\phi\phi^\top):

    Barfoot's :math:`-A Q(-\rho, -\phi) A` (section 7.1.5), reduced with
    :math:`[a][b] = b a^\top - (a\cdot b) I` (checked against the product form and finite
    differences in ``tests/unit/relax/test_geometry.py``); elementwise terms instead of 3x3
    products.

    Parameters
    ----------
    xi : array_like, shape (..., 6)

    Returns
    -------
    ndarray, shape (..., 6, 6)
    """
    xi = np.asarray(xi, dtype=float)
    th2 = np.einsum("...i,...i->...", xi[..., :3], xi[..., :3])
    return _jac_right_inv(xi, th2, _jac_inv_coefficient(th2))


def _se3_coefficients(th2):
    r""":math:`a_I, a_P` of :func:`jac_right_inv_se3` for squared angles ``th2`` (...,).

    The result has shape (..., 2).
    """
    a = _power_series(th2, _SE3_SERIES)
    big = th2 >= _SERIES_TH2
    if big.any():
        th = np.sqrt(np.where(big, th2, 1.0))
        sn, cs = np.sin(th), np.cos(th)
        closed = np.stack(
            [(sn - th) / (2 * th * (1 - cs)), (th + sn) / (2 * th**3 * (1 - cs)) - 2 / th**4], -1
        )
        a = np.where(big[..., None], closed, a)
    return a


def _jacobian_basis():
    """Constant (35, 72) map from the features of :func:`_jac_right_inv` to J_r^-1 and J_l^-1.

    J_r^-1 fills the first 36 columns, J_l^-1 the last 36. Features: 1 - c theta^2; phi (3);
    c phi phi^T (9); rho (3); c rho phi^T (9); p a_I; p a_P phi phi^T (9). J_l^-1(xi) = J_r^-1(-xi)
    transposes each 3x3 block: only the rows of phi and rho change sign.
    """
    K = np.zeros((35, 6, 6))
    A, B = (slice(0, 3), slice(0, 3)), (slice(3, 6), slice(0, 3))
    E = np.eye(9).reshape(9, 3, 3)
    half_hat = 0.5 * np.stack([hat(u) for u in np.eye(3)])
    for rows, cols in (A, (slice(3, 6), slice(3, 6))):
        K[0, rows, cols] = np.eye(3)
        K[1:4, rows, cols] = half_hat
        K[4:13, rows, cols] = E
    K[13:16, B[0], B[1]] = half_hat
    K[16:25, B[0], B[1]] = E + E.swapaxes(1, 2)  # rho phi^T c and its transpose
    K[25, B[0], B[1]] = np.eye(3)
    K[26:35, B[0], B[1]] = E
    L = K.copy()
    L[1:4] *= -1
    L[13:16] *= -1
    return np.concatenate([K.reshape(35, 36), L.reshape(35, 36)], axis=1)


_JACOBIAN_BASIS = _jacobian_basis()


def _jac_right_inv(xi, th2, c, left=False):
    """:func:`jac_right_inv_se3` from the squared angles and ``c`` (shared with :func:`_log_se3`).

    With ``left``, also :math:`J_l^{-1}(\\xi) = J_r^{-1}(-\\xi)`, shape (..., 2, 6, 6).

    The entries are linear in a few products of phi, rho and the coefficients: one matrix product
    with :data:`_JACOBIAN_BASIS` assembles them (each 3x3 block by hand costs several times more).
    """
    phi, rho = xi[..., :3], xi[..., 3:]
    a = _se3_coefficients(th2)
    p = np.einsum("...i,...i->...", phi, rho)
    cphi = c[..., None] * phi
    pp = phi[..., :, None] * phi[..., None, :]
    shape = xi.shape[:-1]
    F = np.concatenate(
        [
            (1 - c * th2)[..., None],
            phi,
            (cphi[..., :, None] * phi[..., None, :]).reshape(shape + (9,)),
            rho,
            (rho[..., :, None] * cphi[..., None, :]).reshape(shape + (9,)),
            (p * a[..., 0])[..., None],
            ((p * a[..., 1])[..., None, None] * pp).reshape(shape + (9,)),
        ],
        axis=-1,
    )
    if left:
        return (F @ _JACOBIAN_BASIS).reshape(shape + (2, 6, 6))
    return (F @ _JACOBIAN_BASIS[:, :36]).reshape(shape + (6, 6))
