r"""Unit dual quaternions :math:`\hat q = q + \varepsilon q'` (paper Table 1).

Stored as arrays of shape (..., 8): the real part ``q`` (scalar first) then
the dual part ``q'``, with :math:`q' = \tfrac12 t q` for a transform with
rotation ``q`` and translation ``t`` (as a pure quaternion).

References
----------
K. Daniilidis, "Hand-eye calibration using dual quaternions", IJRR 18(3),
1999. https://doi.org/10.1177/02783649922066213
"""

from __future__ import annotations

import numpy as np

from .quaternion import (
    matrix_from_quaternion,
    quaternion_conjugate,
    quaternion_from_matrix,
    quaternion_multiply,
)
from .se3 import make_transform

__all__ = [
    "dual_quaternion_from_matrix",
    "matrix_from_dual_quaternion",
    "dual_quaternion_multiply",
    "dual_quaternion_conjugate",
    "dual_quaternion_norm",
    "dual_quaternion_add",
    "dual_quaternion_scale",
]


def _pure(t):
    t = np.asarray(t, dtype=float)
    return np.concatenate([np.zeros(t.shape[:-1] + (1,)), t], axis=-1)


def dual_quaternion_from_matrix(T):
    """Unit dual quaternion of transforms (..., 4, 4), shape (..., 8).

    The rotation part comes from the largest-pivot conversion, so it is exact
    near 180 degrees; its sign is canonical (``w >= 0``).
    """
    T = np.asarray(T, dtype=float)
    q = quaternion_from_matrix(T[..., :3, :3])
    qd = 0.5 * quaternion_multiply(_pure(T[..., :3, 3]), q)
    return np.concatenate([q, qd], axis=-1)


def matrix_from_dual_quaternion(dq):
    """Transforms (..., 4, 4) of unit dual quaternions (..., 8); ``t = 2 q' q*``."""
    dq = np.asarray(dq, dtype=float)
    q, qd = dq[..., :4], dq[..., 4:]
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    q, qd = q / n, qd / n
    t = 2.0 * quaternion_multiply(qd, quaternion_conjugate(q))[..., 1:]
    return make_transform(matrix_from_quaternion(q), t)


def dual_quaternion_multiply(p, q):
    r""":math:`\hat p \hat q = p q + \varepsilon (p q' + p' q)`."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    real = quaternion_multiply(p[..., :4], q[..., :4])
    dual = quaternion_multiply(p[..., :4], q[..., 4:]) + quaternion_multiply(p[..., 4:], q[..., :4])
    return np.concatenate([real, dual], axis=-1)


def dual_quaternion_conjugate(dq):
    r""":math:`\hat q^* = q^* + \varepsilon q'^*`; the inverse of a unit dual quaternion."""
    dq = np.asarray(dq, dtype=float)
    return np.concatenate(
        [quaternion_conjugate(dq[..., :4]), quaternion_conjugate(dq[..., 4:])], -1
    )


def dual_quaternion_norm(dq):
    r"""Dual number :math:`\|\hat q\| = \|q\| + \varepsilon\, q^\top q' / \|q\|`, shape (..., 2)."""
    dq = np.asarray(dq, dtype=float)
    n = np.linalg.norm(dq[..., :4], axis=-1)
    return np.stack([n, np.sum(dq[..., :4] * dq[..., 4:], axis=-1) / n], axis=-1)


def dual_quaternion_add(p, q):
    r""":math:`\hat p + \hat q = (p + q) + \varepsilon (p' + q')`."""
    return np.asarray(p, dtype=float) + np.asarray(q, dtype=float)


def dual_quaternion_scale(s, dq):
    r"""Scalar multiple :math:`s \hat q = s q + \varepsilon s q'`."""
    return np.asarray(s, dtype=float)[..., None] * np.asarray(dq, dtype=float)
