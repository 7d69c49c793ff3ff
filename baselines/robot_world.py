r"""Robot-world hand-eye solvers of :math:`A_i X = Y B_i`: Shah (2013) and Li et al. (2010).

Both are the closed forms OpenCV's ``cv2.calibrateRobotWorldHandEye`` offers (``SHAH``,
``LI``); written here from the papers and checked against OpenCV in the tests
(``tests/unit/baselines/test_robot_world.py``). In OpenCV's names, :math:`A` is
``world2cam``, :math:`X` ``base2world``, :math:`Y` ``gripper2cam`` and :math:`B`
``base2gripper`` (``docs/chains.md`` maps every chain).

Shah. With the column-major :math:`\operatorname{vec}`, :math:`R_A R_X R_B^\top = R_Y` is
:math:`(R_B \otimes R_A)\operatorname{vec} R_X = \operatorname{vec} R_Y`; summed over the
measurements, :math:`\operatorname{vec} R_X` and :math:`\operatorname{vec} R_Y` are the leading
right and left singular vectors of :math:`K = \sum_i R_{B_i} \otimes R_{A_i}` (singular value n
without noise), each scaled to unit determinant and projected onto SO(3)
(:func:`baselines.hand_eye.robot_world_rotations`, the same leading pair). Then the
translations by one linear least squares, :math:`R_{A_i} t_X - t_Y = R_Y t_{B_i} - t_{A_i}`.

Li. Rotations and translations in one linear least squares of 24 unknowns (the paper's
eq. 19, row-major :math:`\operatorname{vec}`):

.. math::

    \begin{bmatrix} R_A \otimes I_3 & -I_3 \otimes R_B^\top & 0 & 0 \\
                    0 & I_3 \otimes t_B^\top & -R_A & I_3 \end{bmatrix}
    \begin{bmatrix} \operatorname{vec} R_X \\ \operatorname{vec} R_Y \\ t_X \\ t_Y \end{bmatrix}
    = \begin{bmatrix} 0 \\ t_A \end{bmatrix},

the rotation blocks then normalised as Shah's; the translations kept from the joint solve.
"""

from __future__ import annotations

import numpy as np

from relax.errors import DegenerateMotionError
from relax.se3 import make_transform
from relax.so3 import project_so3

from .hand_eye import robot_world_rotations

__all__ = ["shah", "li"]


def _check(A, B):
    for name, T in (("A", A), ("B", B)):
        if T.ndim != 3 or T.shape[1:] != (4, 4):
            raise ValueError(f"Expected `{name}` to have shape (n, 4, 4), got {T.shape}")
    if A.shape[0] != B.shape[0]:
        raise ValueError(
            f"Expected `A` and `B` to hold the same number of measurements, got {A.shape[0]} "
            f"and {B.shape[0]}"
        )
    if A.shape[0] < 3:
        raise DegenerateMotionError(
            f"Expected at least 3 measurements for robot-world hand-eye calibration, got "
            f"{A.shape[0]}"
        )


def _normalised(R):
    """A rotation block scaled to a positive determinant and projected onto SO(3)."""
    d = np.linalg.det(R)
    if abs(d) < 1e-12 * max(np.abs(R).max(), 1e-300) ** 3:
        raise DegenerateMotionError(
            "The rotation block of the linear solve is singular: vary the rotation axes of the "
            "poses"
        )
    return project_so3(np.sign(d) * R)


def _solve(L, r, what):
    x, _, rank, _ = np.linalg.lstsq(L, r, rcond=None)
    if rank < L.shape[1]:
        raise DegenerateMotionError(
            f"The poses leave the {what} undetermined (rank {rank} of {L.shape[1]}); vary the "
            f"rotation axes of the poses"
        )
    return x


def shah(A, B):
    """X and Y of :math:`A_i X = Y B_i` by Shah's Kronecker closed form (module docstring).

    Parameters
    ----------
    A, B : ndarray, shape (n, 4, 4)
        ``n >= 3`` with rotations about at least two distinct axes.

    Returns
    -------
    X, Y : ndarray, shape (4, 4)

    References
    ----------
    M. Shah, "Solving the robot-world/hand-eye calibration problem using the Kronecker
    product", J. Mechanisms Robotics 5(3), 031007, 2013. https://doi.org/10.1115/1.4024473
    """
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    _check(A, B)
    RX, RY = robot_world_rotations(A[:, :3, :3], B[:, :3, :3])
    n = A.shape[0]
    L = np.zeros((n, 3, 6))
    L[:, :, :3], L[:, :, 3:] = A[:, :3, :3], -np.eye(3)
    r = B[:, :3, 3] @ RY.T - A[:, :3, 3]
    t = _solve(L.reshape(-1, 6), r.reshape(-1), "translations")
    return make_transform(RX, t[:3]), make_transform(RY, t[3:])


def li(A, B):
    """X and Y of :math:`A_i X = Y B_i` by Li, Wang and Wu's joint Kronecker linear solve.

    Parameters
    ----------
    A, B : ndarray, shape (n, 4, 4)

    Returns
    -------
    X, Y : ndarray, shape (4, 4)

    References
    ----------
    A. Li, L. Wang, D. Wu, "Simultaneous robot-world and hand-eye calibration using
    dual-quaternions and Kronecker product", International Journal of Physical Sciences 5(10),
    pp. 1530-1536, 2010 (the Kronecker-product method, eq. 19; the journal gives no DOI).
    """
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    _check(A, B)
    n, I3 = A.shape[0], np.eye(3)
    RA, RB, tA, tB = A[:, :3, :3], B[:, :3, :3], A[:, :3, 3], B[:, :3, 3]
    L = np.zeros((n, 12, 24))
    # row-major vec: vec(RA RX) = (RA kron I) vec RX, vec(RY RB) = (I kron RB^T) vec RY
    L[:, :9, :9] = np.einsum("pij,kl->pikjl", RA, I3).reshape(n, 9, 9)
    L[:, :9, 9:18] = -np.einsum("ij,plk->pikjl", I3, RB).reshape(n, 9, 9)
    L[:, 9:, 9:18] = np.einsum("ij,pk->pijk", I3, tB).reshape(n, 3, 9)
    L[:, 9:, 18:21], L[:, 9:, 21:] = -RA, I3
    r = np.zeros((n, 12))
    r[:, 9:] = tA
    x = _solve(L.reshape(-1, 24), r.reshape(-1), "rotations and translations")
    RX, RY = _normalised(x[:9].reshape(3, 3)), _normalised(x[9:18].reshape(3, 3))
    return make_transform(RX, x[18:21]), make_transform(RY, x[21:])
