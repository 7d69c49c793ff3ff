"""Unit quaternions, scalar first ``(w, x, y, z)``, Hamilton product.

Every function is vectorised over leading dimensions. Converters to and from
the scalar-last order used by ROS and :mod:`scipy.spatial.transform` are the
only place where the other order appears; see ``docs/conventions.md``.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "quaternion_multiply",
    "quaternion_conjugate",
    "quaternion_left_matrix",
    "quaternion_right_matrix",
    "quaternion_from_matrix",
    "quaternion_of_nearest_rotation",
    "matrix_from_quaternion",
    "quaternion_from_scalar_last",
    "quaternion_to_scalar_last",
]


def _hamilton_tensor():
    """E, shape (4, 4, 4), with ``(p q)_k = sum_ij p_i q_j E[i, j, k]`` (Hamilton, scalar first)."""
    E = np.zeros((4, 4, 4))
    # e_i e_j = sign * e_k for the units e_0 = 1, e_1 = i, e_2 = j, e_3 = k.
    for i, j, sign, k in (
        (0, 0, 1, 0),
        (1, 1, -1, 0),
        (2, 2, -1, 0),
        (3, 3, -1, 0),
        (0, 1, 1, 1),
        (1, 0, 1, 1),
        (2, 3, 1, 1),
        (3, 2, -1, 1),
        (0, 2, 1, 2),
        (2, 0, 1, 2),
        (3, 1, 1, 2),
        (1, 3, -1, 2),
        (0, 3, 1, 3),
        (3, 0, 1, 3),
        (1, 2, 1, 3),
        (2, 1, -1, 3),
    ):
        E[i, j, k] = sign
    return E


#: The Hamilton product's structure constants E[i, j, k] (see :func:`_hamilton_tensor`).
_HAMILTON = _hamilton_tensor()
_PRODUCT = _HAMILTON.reshape(16, 4)  # rows (i, j) of the products p_i q_j
_OUTER_I, _OUTER_J = (
    np.repeat(np.arange(4), 4),
    np.tile(np.arange(4), 4),
)  # p_i q_j at row-major (i, j)
#: Q_L(p)[k, j] = sum_i p_i E[i, j, k] and Q_R(q)[k, i] = sum_j q_j E[i, j, k], as (4, 16) maps
#: of p, q.
_LEFT = _HAMILTON.transpose(0, 2, 1).reshape(4, 16)
_RIGHT = _HAMILTON.transpose(1, 2, 0).reshape(4, 16)
for _a in (_HAMILTON, _PRODUCT, _LEFT, _RIGHT):
    _a.flags.writeable = False


def quaternion_multiply(p, q):
    """Hamilton product ``p q``.

    Parameters
    ----------
    p, q : array_like, shape (..., 4)

    Returns
    -------
    ndarray, shape (..., 4)
    """
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    # The 16 products p_i q_j, then their signed sums as one matrix product with the structure
    # constants: a few numpy calls whatever the stack size (the sums with +-1 and 0 weights are the
    # same sums as written out term by term). Gathering the factors costs less than broadcasting
    # (..., 4, 1) against (..., 1, 4), whose inner loops are four long.
    return (p[..., _OUTER_I] * q[..., _OUTER_J]) @ _PRODUCT


def quaternion_conjugate(q):
    """Conjugate ``(w, -x, -y, -z)``; the inverse of a unit quaternion."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quaternion_left_matrix(p):
    r"""Matrix :math:`Q_L(p)` with :math:`p q = Q_L(p) q` (paper eq. 4).

    Parameters
    ----------
    p : array_like, shape (..., 4)

    Returns
    -------
    ndarray, shape (..., 4, 4)
    """
    return _product_matrix(p, left=True)


def quaternion_right_matrix(q):
    r"""Matrix :math:`Q_R(q)` with :math:`p q = Q_R(q) p` (paper eq. 4).

    Parameters
    ----------
    q : array_like, shape (..., 4)

    Returns
    -------
    ndarray, shape (..., 4, 4)
    """
    return _product_matrix(q, left=False)


def _product_matrix(p, left):
    p = np.asarray(p, dtype=float)
    # Each entry is one signed component, so one matrix product with the structure constants
    # builds the whole stack exactly.
    return (p @ (_LEFT if left else _RIGHT)).reshape(p.shape[:-1] + (4, 4))


def quaternion_from_matrix(R):
    """Unit quaternion of a rotation matrix, robust at every angle.

    Uses the largest-pivot (Shepperd) construction: of the four expressions
    proportional to ``q`` the one with the largest diagonal term is normalised,
    so no division by a small number happens near 180 degrees, where the
    textbook ``w = sqrt(tr R + 1) / 2`` formula (paper eq. 5) breaks down.

    Parameters
    ----------
    R : array_like, shape (..., 3, 3)

    Returns
    -------
    ndarray, shape (..., 4)
        Sign with ``w >= 0``; at ``w = 0`` the largest component is positive.

    References
    ----------
    S. W. Shepperd, "Quaternion from rotation matrix", J. Guidance and Control
    1(3), 1978. https://doi.org/10.2514/3.55767b
    """
    R = np.asarray(R, dtype=float)
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"Expected `R` to have shape (..., 3, 3), got {R.shape}")
    # Row k of the symmetric K is 4 q_k q: proportional to q for every k. K is affine in R, so the
    # whole stack is one matrix product (each entry the same two- or three-term sum as written out,
    # with zero weights for the other entries of R).
    Kf = R.reshape(-1, 9) @ _SHEPPERD + _SHEPPERD_ONE
    k = np.argmax(Kf[:, ::5], axis=1)  # the diagonal of K
    # plain fancy indexing of the pivot row: take_along_axis costs more for small stacks
    q = Kf.reshape(-1, 4, 4)[np.arange(Kf.shape[0]), k]
    # The pivot component is positive; flipping on w < 0 gives w >= 0 (at w = 0, an exact
    # 180-degree rotation, the positive pivot decides).
    q *= np.where(q[:, :1] < 0, -1.0, 1.0) / np.sqrt(np.einsum("ij,ij->i", q, q))[:, None]
    return q.reshape(R.shape[:-2] + (4,))


def quaternion_of_nearest_rotation(M):
    r"""Unit quaternion of the rotation nearest to a 3x3 matrix in the Frobenius norm.

    The nearest rotation maximises :math:`\mathrm{tr}(R^\top M) = q^\top K(M)\, q`
    over unit q, with :math:`K(M)` Shepperd's matrix less the identity (Bar-Itzhack's
    matrix), so q is its leading eigenvector: the same rotation as the SVD projection
    :func:`relax.so3.project_so3` (with its handedness fix) wherever that is unique,
    without converting the projected matrix afterwards.

    Parameters
    ----------
    M : array_like, shape (..., 3, 3)

    Returns
    -------
    ndarray, shape (..., 4)
        Sign with ``w >= 0``.

    References
    ----------
    I. Y. Bar-Itzhack, "New method for extracting the quaternion from a rotation
    matrix", J. Guidance, Control, and Dynamics 23(6), 2000. https://doi.org/10.2514/2.4654
    """
    M = np.asarray(M, dtype=float)
    if M.shape[-2:] != (3, 3):
        raise ValueError(f"Expected `M` to have shape (..., 3, 3), got {M.shape}")
    K = (M.reshape(-1, 9) @ _SHEPPERD).reshape(-1, 4, 4)
    q = np.linalg.eigh(K)[1][:, :, -1]
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return q.reshape(M.shape[:-2] + (4,))


def _shepperd_map():
    """(9, 16) map from row-major vec(R) to row-major vec(K - I) of Shepperd's K."""
    # Each entry of K - I as signed entries (sign, a, b) of R; K is symmetric.
    terms = {
        (0, 0): ((1, 0, 0), (1, 1, 1), (1, 2, 2)),
        (1, 1): ((1, 0, 0), (-1, 1, 1), (-1, 2, 2)),
        (2, 2): ((-1, 0, 0), (1, 1, 1), (-1, 2, 2)),
        (3, 3): ((-1, 0, 0), (-1, 1, 1), (1, 2, 2)),
        (0, 1): ((1, 2, 1), (-1, 1, 2)),
        (0, 2): ((1, 0, 2), (-1, 2, 0)),
        (0, 3): ((1, 1, 0), (-1, 0, 1)),
        (1, 2): ((1, 0, 1), (1, 1, 0)),
        (1, 3): ((1, 0, 2), (1, 2, 0)),
        (2, 3): ((1, 1, 2), (1, 2, 1)),
    }
    K = np.zeros((3, 3, 4, 4))
    for (i, j), entry in terms.items():
        for sign, a, b in entry:
            K[a, b, i, j] = K[a, b, j, i] = sign
    return K.reshape(9, 16)


_SHEPPERD = _shepperd_map()
_SHEPPERD_ONE = np.eye(4).reshape(16)
_SHEPPERD.flags.writeable = _SHEPPERD_ONE.flags.writeable = False


def matrix_from_quaternion(q):
    """Rotation matrix of a quaternion (normalised first).

    Parameters
    ----------
    q : array_like, shape (..., 4)

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    q = np.asarray(q, dtype=float)
    q = q / np.sqrt(np.einsum("...i,...i->...", q, q))[..., None]
    # R is I plus twice a quadratic form in q: the 16 products q_i q_j and one matrix product
    # (each entry the same two-term sum as 1 - 2 (y y + z z) or 2 (x y - w z) written out).
    R = (q[..., _OUTER_I] * q[..., _OUTER_J]) @ _ROTATION_MAP
    R *= 2.0
    R += _ROTATION_ONE
    return R.reshape(q.shape[:-1] + (3, 3))


def _rotation_map():
    """(16, 9) map from the products q_i q_j (row-major (i, j)) to (R - I) / 2, row-major."""
    # Each entry of (R - I) / 2 as signed products (sign, i, j) of q = (w, x, y, z).
    terms = {
        (0, 0): ((-1, 2, 2), (-1, 3, 3)),
        (0, 1): ((1, 1, 2), (-1, 0, 3)),
        (0, 2): ((1, 1, 3), (1, 0, 2)),
        (1, 0): ((1, 1, 2), (1, 0, 3)),
        (1, 1): ((-1, 1, 1), (-1, 3, 3)),
        (1, 2): ((1, 2, 3), (-1, 0, 1)),
        (2, 0): ((1, 1, 3), (-1, 0, 2)),
        (2, 1): ((1, 2, 3), (1, 0, 1)),
        (2, 2): ((-1, 1, 1), (-1, 2, 2)),
    }
    M = np.zeros((4, 4, 3, 3))
    for (a, b), entry in terms.items():
        for sign, i, j in entry:
            M[i, j, a, b] = sign
    return M.reshape(16, 9)


_ROTATION_MAP = _rotation_map()
_ROTATION_ONE = np.eye(3).reshape(9)
_ROTATION_MAP.flags.writeable = _ROTATION_ONE.flags.writeable = False


def quaternion_from_scalar_last(q_xyzw):
    """Convert ``(x, y, z, w)`` (ROS, scipy) to this project's ``(w, x, y, z)``."""
    q = np.asarray(q_xyzw, dtype=float)
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def quaternion_to_scalar_last(q_wxyz):
    """Convert this project's ``(w, x, y, z)`` to ``(x, y, z, w)`` (ROS, scipy)."""
    q = np.asarray(q_wxyz, dtype=float)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)
