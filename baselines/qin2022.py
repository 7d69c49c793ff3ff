r"""The dual-quaternion closed form of Qin et al. (2022), section 2.2.

1. Z0 from the hand-eye group (navigation robot held still) by a hand-eye
   solver (Tsai–Lenz in the paper).
2. With :math:`M_i = C_i Z_0 B_i^{-1}`, :math:`\hat q_A \hat q_X = \hat q_Y \hat q_M`
   gives :math:`G_i \Gamma = 0` with :math:`\Gamma = [q_X; q'_X; q_Y; q'_Y]` and

   .. math::

       G_i = \begin{bmatrix} Q_L(q_A) & 0 & -Q_R(q_M) & 0 \\
                             Q_L(q'_A) & Q_L(q_A) & -Q_R(q'_M) & -Q_R(q_M) \end{bmatrix}.

   The stacked :math:`8n \times 16` matrix has a two-dimensional null space
   (the solution and :math:`[0; q_X; 0; q_Y]`); the combination is fixed by the
   unit dual quaternion constraints (eqs. 15–16).

Quaternion signs: :math:`\pm\hat q_M` describe the same transform, but the
stacked system is only consistent when every :math:`\hat q_M` has the sign that
satisfies :math:`q_A q_X = q_Y q_M`. The signs are fixed from a sign-free
linear estimate of :math:`R_X, R_Y` (:math:`R_A R_X = R_Y R_M` in vec form).

References
----------
Y. Qin, P. Geng, B. Lv, Y. Meng, Z. Song, J. Han, "Simultaneous calibration
of the hand-eye, flange-tool and robot-robot relationship in dual-robot
collaboration systems", Sensors 22(5):1861, 2022.
https://doi.org/10.3390/s22051861
"""

from __future__ import annotations

import time

import numpy as np

from relax.dual_quaternion import dual_quaternion_from_matrix, matrix_from_dual_quaternion
from relax.errors import DegenerateMotionError
from relax.estimate import Estimate
from relax.quaternion import quaternion_left_matrix, quaternion_right_matrix
from relax.registry import Initializer, Requirements
from relax.se3 import inverse_transform
from relax.validation import check_transform

from .hand_eye import _robot_world_quaternions, hand_eye_motions, solve_hand_eye

__all__ = [
    "dual_quaternion_initializer",
    "solve_xy_dual_quaternion",
    "z_from_hand_eye_group",
    "z0",
    "INITIALIZER",
    "MIN_MEASUREMENTS",
]

MIN_MEASUREMENTS = 3


def z_from_hand_eye_group(data, method="tsai"):
    """Z0 from the data set's hand-eye group with the named hand-eye solver."""
    M, N, q = hand_eye_motions(data.C_he, data.B_he, data.he_group, quaternions=True)
    return solve_hand_eye(M, N, method, quaternions=q)


def z0(data, Z=None, hand_eye="tsai", init="dq"):
    """Z0 for an initializer that needs it: the given ``Z`` (validated) or the hand-eye group's.

    Returns
    -------
    Z : ndarray, shape (4, 4)
    source : str
        ``"given"`` or the hand-eye solver's name.
    """
    if Z is not None:
        return check_transform(Z, "Z"), "given"
    if not data.has_hand_eye:
        raise ValueError(
            f"Expected a hand-eye group (`A_he`, `B_he`, `C_he`) for init {init!r}, or a given `Z`"
        )
    return z_from_hand_eye_group(data, hand_eye), hand_eye


def _combine(v1, v2):
    """The unit dual quaternions ``eta1 v1 + eta2 v2`` satisfying eqs. 15–16.

    The two equations hold in least squares over X and Y.
    """
    P = np.stack([v1, v2])  # (2, 16): blocks q_X, q'_X, q_Y, q'_Y
    real, dual = (
        P.reshape(2, 2, 2, 4)[:, :, 0].reshape(2, 8),
        P.reshape(2, 2, 2, 4)[:, :, 1].reshape(2, 8),
    )
    # Orthogonality of real and dual parts, X's plus Y's: eta^T Q eta = 0.
    Q = real @ dual.T
    Q = 0.5 * (Q + Q.T)
    lam, E = np.linalg.eigh(Q)
    ratio = np.sqrt(max(-lam[0], 0.0) / lam[1]) if lam[1] > 0 else 0.0
    g = (E[:, 0] + np.array([[1.0], [-1.0]]) * (ratio * E[:, 1])) @ P  # the two roots
    g_real = g.reshape(2, 2, 2, 4)[:, :, 0].reshape(2, 8)
    norm = np.sum(g_real * g_real, axis=1)
    k = int(np.argmax(norm))  # the other root is [0; q_X; 0; q_Y], of zero real part
    return g[k] / np.sqrt(0.5 * norm[k])


def _unit_dq(dq):
    """Nearest unit dual quaternions (..., 8): real part normalised, dual part orthogonal to it."""
    q, qd = dq[..., :4], dq[..., 4:]
    n = np.sqrt(np.sum(q * q, axis=-1, keepdims=True))
    q, qd = q / n, qd / n
    return np.concatenate([q, qd - np.sum(q * qd, axis=-1, keepdims=True) * q], axis=-1)


def _stacked_equations(qa, qm):
    r"""The rows :math:`G_i` of eq. 13 for dual quaternions ``qa`` of A, ``qm`` of M, each (..., 8).

    Returns
    -------
    ndarray, shape (..., 8, 16)
        ``G_i @ [q_X; q'_X; q_Y; q'_Y]`` is :math:`\hat q_A \hat q_X - \hat q_Y \hat q_M`
        (real then dual part).
    """
    La, Lad = quaternion_left_matrix(qa[..., :4]), quaternion_left_matrix(qa[..., 4:])
    Rm, Rmd = quaternion_right_matrix(qm[..., :4]), quaternion_right_matrix(qm[..., 4:])
    zero = np.zeros_like(La)
    return np.concatenate(
        [
            np.concatenate([La, zero, -Rm, zero], axis=-1),
            np.concatenate([Lad, La, -Rmd, -Rm], axis=-1),
        ],
        axis=-2,
    )


def _equation_basis():
    """``G`` of eq. 13 at each unit ``h``, shape (16, 8, 16).

    ``G`` is linear in ``h = [q_A; q'_A; q_M; q'_M]``, so these values determine it.
    """
    eye = np.eye(16)
    return _stacked_equations(eye[:, :8], eye[:, 8:])


#: ``G_i = sum_k h_ik PHI[k]`` for h_i = [q_A; q'_A; q_M; q'_M] of measurement i.
_PHI = _equation_basis()
#: ``vec(sum_i G_i^T G_i) = NORMAL_MAP @ vec(sum_i h_i h_i^T)``: the 16x16 normal matrix of the
#: stacked system from the 16x16 Gram matrix of the h_i, without forming the 8n x 16 stack.
_NORMAL_MAP = np.einsum("kru,lrv->uvkl", _PHI, _PHI).reshape(256, 256)
_PHI.flags.writeable = _NORMAL_MAP.flags.writeable = False


def solve_xy_dual_quaternion(A, B, C, Z):
    """X, Y given Z by the dual-quaternion null space (eqs. 10–16), with diagnostics.

    Parameters
    ----------
    A, B, C : ndarray, shape (n, 4, 4)
    Z : ndarray, shape (4, 4)

    Returns
    -------
    X, Y : ndarray, shape (4, 4)
    diagnostics : dict
        ``singular_values`` (the four smallest of the stacked system), ``sign_flips`` (quaternions
        of M negated to fit eq. 10), ``dq_residual_rms`` (of eq. 10 at the solution).
    """
    n = A.shape[0]
    if n < MIN_MEASUREMENTS:
        raise DegenerateMotionError(
            f"Expected at least {MIN_MEASUREMENTS} joint measurements for X0, Y0, got {n}"
        )
    Mt = C @ Z @ inverse_transform(B)
    dq = dual_quaternion_from_matrix(np.concatenate([A, Mt]))  # one conversion for both stacks
    qa, qm = dq[:n], dq[n:]
    qx, qy = _robot_world_quaternions(A[:, :3, :3], Mt[:, :3, :3])
    # The sign of q_M that fits q_A q_X = q_Y q_M: (q_A q_X) . (q_Y q_M) = q_A^T W q_M with
    # W = Q_R(q_X)^T Q_L(q_Y), one 4x4 for all measurements.
    W = quaternion_right_matrix(qx).T @ quaternion_left_matrix(qy)
    flip = np.sum((qa[:, :4] @ W) * qm[:, :4], axis=1) < 0
    qm = np.where(flip[:, None], -qm, qm)
    h = np.concatenate([qa, qm], axis=1)
    normal = (_NORMAL_MAP @ (h.T @ h).reshape(256)).reshape(16, 16)
    # The null space from the 16x16 normal matrix: the same subspace as the SVD of the
    # 8n x 16 stack (eq. 13) at a fraction of the cost; its accuracy is checked by the
    # noise-free recovery tests (errors ~1e-13).
    lam, V = np.linalg.eigh(normal)
    sv = np.sqrt(np.clip(lam[::-1], 0.0, None))
    if sv[13] < 1e-9 * sv[0]:
        raise DegenerateMotionError(
            f"Expected a two-dimensional null space of the stacked dual-quaternion system, "
            f"got singular values {sv[12:].round(12).tolist()}; "
            f"the motions do not determine X and Y"
        )
    g = _combine(V[:, 1], V[:, 0])
    dxy = _unit_dq(g.reshape(2, 8))
    X, Y = matrix_from_dual_quaternion(dxy)
    # G_i [dx; dy] = q_A dx - dy q_M, eq. 10's residual, for all i at once from the h_i.
    resid = h @ (_PHI @ dxy.reshape(16))
    diag = {
        "singular_values": sv[-4:].tolist(),
        "sign_flips": int(flip.sum()),
        "dq_residual_rms": float(np.sqrt(np.mean(resid**2))),
    }
    return X, Y, diag


def dual_quaternion_initializer(data, hand_eye="tsai", Z=None) -> Estimate:
    """Qin et al.'s closed form: Z0 by hand-eye calibration, then X0, Y0 from a null space.

    X0 and Y0 come from the null space of the stacked dual-quaternion system.

    Parameters
    ----------
    data : CalibrationData
        Needs the hand-eye group unless ``Z`` is given.
    hand_eye : str
        Hand-eye solver for Z0 (see :data:`baselines.hand_eye.HAND_EYE_SOLVERS`).
    Z : ndarray, shape (4, 4), optional
        Use this Z instead of solving for it.
    """
    t0 = time.perf_counter()
    Z, source = z0(data, Z, hand_eye, "dq")
    X, Y, diag = solve_xy_dual_quaternion(data.A, data.B, data.C, Z)
    diag["Z0"] = source
    return Estimate(X, Y, Z, method="dq", wall_time=time.perf_counter() - t0, diagnostics=diag)


#: The ``"dq"`` entry of the initializer registry (entry point ``axbycz.initializers``).
INITIALIZER = Initializer(
    "dq",
    dual_quaternion_initializer,
    "Z0 by hand-eye calibration, then X0, Y0 from the dual-quaternion null space",
    "Y. Qin et al., Sensors 22(5):1861, 2022. https://doi.org/10.3390/s22051861",
    Requirements(
        min_measurements=MIN_MEASUREMENTS, held_still=("A",), motion_groups=("A",), given_Z=True
    ),
    # init="auto": first wherever its hand-eye group exists (the paper's method, and the fastest).
    auto_rank=0,
)
