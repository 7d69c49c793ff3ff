r"""Translations of X, Y, Z given their rotations: linear least squares (paper eqs. 22–24).

From the translation part of :math:`A X B = Y C Z`,

.. math::

    [R_A,\; -I,\; -R_Y R_C] \begin{bmatrix} t_X \\ t_Y \\ t_Z \end{bmatrix}
    = R_Y t_C - t_A - R_A R_X t_B .
"""

from __future__ import annotations

import numpy as np

from .errors import DegenerateMotionError
from .se3 import make_transform

__all__ = ["solve_translations", "solve_translations_and_scale"]


def _system(A, B, C, RX, RY):
    """The (3n, 9) matrix, the right-hand side without B's term, and B's term (3n,)."""
    n = A.shape[0]
    RA, tA = A[:, :3, :3], A[:, :3, 3]
    RC, tC = C[:, :3, :3], C[:, :3, 3]
    M = np.concatenate([RA, np.broadcast_to(-np.eye(3), (n, 3, 3)), -(RY @ RC)], axis=2).reshape(
        3 * n, 9
    )
    rhs = ((RY @ tC[..., None])[..., 0] - tA).reshape(-1)
    return M, rhs, (RA @ RX @ B[:, :3, 3, None])[..., 0].reshape(-1)


def _lstsq(M, rhs, rcond, what):
    t, _, rank, sv = np.linalg.lstsq(M, rhs, rcond=None)
    k = M.shape[1]
    if rank < k or sv[-1] < rcond * sv[0]:
        raise DegenerateMotionError(
            f"Expected the translation system to have rank {k}, got singular values down to "
            f"{sv[-1]:.3g} (of {sv[0]:.3g}); the robots' rotations do not determine {what}"
        )
    return t


def solve_translations(A, B, C, RX, RY, RZ, rcond=1e-10):
    """Least-squares ``t_X, t_Y, t_Z`` for fixed rotations; returns X, Y, Z (4, 4) each.

    Raises
    ------
    DegenerateMotionError
        When the 3n x 9 system has rank below 9 (for example when the
        navigation robot never rotates).
    """
    M, rhs, b = _system(A, B, C, RX, RY)
    t = _lstsq(M, rhs - b, rcond, "t_X, t_Y, t_Z")
    return make_transform(RX, t[:3]), make_transform(RY, t[3:6]), make_transform(RZ, t[6:])


def solve_translations_and_scale(A, B, C, RX, RY, RZ, rcond=1e-10):
    r"""Least-squares ``t_X, t_Y, t_Z`` and a factor ``s`` on B's translations.

    B's translations enter the translation equation linearly, so a wrong scale of them (a
    marker's size, millimetres) is one more unknown of the same linear system:
    :math:`[R_A,\; -I,\; -R_Y R_C,\; R_A R_X t_B] [t_X; t_Y; t_Z; s] = R_Y t_C - t_A`.
    Rotations do not depend on it, so any rotation estimate serves.

    Returns
    -------
    X, Y, Z : ndarray, shape (4, 4)
        For B's translations times ``s``.
    s : float

    Raises
    ------
    DegenerateMotionError
        When the 3n x 10 system has rank below 10.
    """
    M, rhs, b = _system(A, B, C, RX, RY)
    t = _lstsq(np.column_stack([M, b]), rhs, rcond, "t_X, t_Y, t_Z and B's scale")
    X, Y, Z = make_transform(RX, t[:3]), make_transform(RY, t[3:6]), make_transform(RZ, t[6:9])
    return X, Y, Z, float(t[9])
