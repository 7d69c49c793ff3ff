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

__all__ = ["solve_translations"]


def solve_translations(A, B, C, RX, RY, RZ, rcond=1e-10):
    """Least-squares ``t_X, t_Y, t_Z`` for fixed rotations; returns X, Y, Z (4, 4) each.

    Raises
    ------
    DegenerateMotionError
        When the 3n x 9 system has rank below 9 (for example when the
        navigation robot never rotates).
    """
    n = A.shape[0]
    RA, tA = A[:, :3, :3], A[:, :3, 3]
    RC, tC = C[:, :3, :3], C[:, :3, 3]
    tB = B[:, :3, 3]
    M = np.concatenate([RA, np.broadcast_to(-np.eye(3), (n, 3, 3)), -(RY @ RC)], axis=2).reshape(
        3 * n, 9
    )
    rhs = ((RY @ tC[..., None])[..., 0] - tA - (RA @ RX @ tB[..., None])[..., 0]).reshape(-1)
    t, _, rank, sv = np.linalg.lstsq(M, rhs, rcond=None)
    if rank < 9 or sv[-1] < rcond * sv[0]:
        raise DegenerateMotionError(
            f"Expected the translation system to have rank 9, got singular values down to "
            f"{sv[-1]:.3g} (of {sv[0]:.3g}); the robots' rotations do not determine t_X, t_Y, t_Z"
        )
    return make_transform(RX, t[:3]), make_transform(RY, t[3:6]), make_transform(RZ, t[6:])
