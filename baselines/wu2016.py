r"""Wu et al. (2016): quaternion closed form, iterative rotation refinement, translations.

1. **Closed form.** With unit quaternions, :math:`R_A R_X R_B = R_Y R_C R_Z` reads
   :math:`s_i\, q_A q_X q_B = q_Y q_C q_Z` with an unknown sign :math:`s_i = \pm 1`
   per measurement (each of :math:`q_A, q_B, q_C` is known only up to sign). Both
   sides are linear: the left in :math:`q_X`, the right in the 16 products
   :math:`(q_Y)_a (q_Z)_b`, so

   .. math::

       \begin{bmatrix} s_i\, Q_L(q_A) Q_R(q_B) & -W_C \end{bmatrix}
       \begin{bmatrix} q_X \\ \mathrm{vec}(q_Y q_Z^\top) \end{bmatrix} = 0 ,
       \qquad (W_C)_{k,(a,b)} = (e_a\, q_C\, e_b)_k .

   As in the authors' code, the first ``min(n, 10)`` measurements are used and all
   :math:`2^{m-1}` sign patterns (the first sign fixed) are tried; here they are
   enumerated at once, as one batch of 20x20 eigenproblems of the Gram matrix
   :math:`\begin{bmatrix} m I_4 & -\sum_i s_i P_i \\ \cdot & \sum_i W_{C,i}^\top W_{C,i}
   \end{bmatrix}`, :math:`P_i = (Q_L(q_A)Q_R(q_B))^\top W_{C,i}` (the top-left block is
   :math:`m I_4` because quaternion product matrices are orthogonal). Bounds from the
   4x4 Schur complement, computed for all patterns at once, rule out most patterns
   exactly (see :func:`_possible_best`), so only a few need the 20x20 eigenproblem;
   the selection is the one the full enumeration makes. The five patterns
   with the smallest eigenvalues are decoded, and the one with the smallest summed
   rotation error over those measurements is kept. The 16-vector is split into
   :math:`q_Y, q_Z` by its nearest rank-one factorisation (SVD of the 4x4 arrangement),
   which equals the authors' row/column-norm split on exact data and does not depend
   on the signs of near-zero entries.
2. **Iteration** (the paper's eq. 29). Gauss–Newton on
   :math:`\sum_i \|R_A R_X R_B - R_Y R_C R_Z\|_F^2` over all measurements, linearising
   each rotation about the current estimate and updating with the exponential map,
   until the step is below ``1e-10`` or after ``max_iterations`` (the authors' code:
   1e-10 and 100).
3. **Translations** by linear least squares (the paper's eq. 38,
   :func:`relax.translation.solve_translations`).

References
----------
L. Wu, J. Wang, L. Qi, K. Wu, H. Ren, M. Q.-H. Meng, "Simultaneous hand-eye,
tool-flange, and robot-robot calibration for comanipulation by solving the
AXB = YCZ problem", IEEE T-RO 32(2):413–428, 2016.
https://doi.org/10.1109/TRO.2016.2530079
"""

from __future__ import annotations

import time

import numpy as np

from relax.errors import DegenerateMotionError
from relax.estimate import Estimate
from relax.quaternion import (
    matrix_from_quaternion,
    quaternion_from_matrix,
    quaternion_left_matrix,
    quaternion_multiply,
    quaternion_right_matrix,
)
from relax.registry import Initializer, Requirements
from relax.residuals import frobenius_residuals
from relax.se3 import make_transform
from relax.so3 import exp_so3, rotation_angle
from relax.translation import solve_translations

__all__ = ["wu_initializer", "wu_closed_form", "wu_iterate", "MIN_MEASUREMENTS", "INITIALIZER"]

#: 4 equations per measurement for 20 unknowns up to scale: 19 rows, so 5 measurements.
MIN_MEASUREMENTS = 5
#: Measurements used by the sign enumeration (the authors' code: 10, so 512 patterns).
SIGN_MEASUREMENTS = 10
_CANDIDATES = 5
_ROTATION_COLUMNS = np.r_[0:3, 6:9, 12:15]


def _sign_patterns(m):
    """All sign vectors (2^(m-1), m) with the first sign +1."""
    bits = (np.arange(2 ** (m - 1))[:, None] >> np.arange(m - 1)) & 1
    return np.concatenate([np.ones((2 ** (m - 1), 1)), 1.0 - 2.0 * bits], axis=1)


def _right_operator(qC):
    """``W_C`` (m, 4, 16): ``q_Y q_C q_Z = W_C vec(q_Y q_Z^T)``, index ``4 a + b``."""
    E = np.eye(4)
    P = quaternion_multiply(
        quaternion_multiply(E[None, :, None, :], qC[:, None, None, :]), E[None, None, :, :]
    )
    return P.reshape(len(qC), 16, 4).transpose(0, 2, 1)


def _decode(v):
    """R_X, R_Y, R_Z from null vectors (k, 20)."""
    qX = v[:, :4]
    U, _, Vt = np.linalg.svd(v[:, 4:].reshape(-1, 4, 4))
    return (
        matrix_from_quaternion(qX),
        matrix_from_quaternion(U[:, :, 0]),
        matrix_from_quaternion(Vt[:, 0, :]),
    )


def _possible_best(Q, H, m, k):
    r"""Patterns whose smallest Gram eigenvalue may be among the k smallest (exact pruning).

    For :math:`G = \begin{bmatrix} m I & -Q \\ -Q^\top & H \end{bmatrix}` and
    :math:`B = H^{-1} Q^\top`, the residual is
    :math:`f(x, w) = x^\top S x + (w - Bx)^\top H (w - Bx)` with the 4x4 Schur
    complement :math:`S = m I - Q B`. With :math:`\mu = \lambda_{min}(S)`, its unit
    eigenvector :math:`x^*` and :math:`h = \lambda_{min}(H)`,

    .. math::

        \lambda_{min}\!\begin{bmatrix} \mu + h\beta^2 & -h\beta \\ -h\beta & h \end{bmatrix}
        \le \lambda_{min}(G) \le \frac{\mu}{1 + |B x^*|^2},
        \qquad \beta = \|B\|_2 .

    Every pattern whose lower bound exceeds the k-th smallest upper bound cannot
    be among the k best, so only the rest need a 20x20 eigenvalue problem; the
    selection is the same as with all patterns solved.

    Returns
    -------
    ndarray of int
        Indices of the patterns to solve exactly (all of them when H is singular).
    """
    d, U = np.linalg.eigh(H)
    if d[0] <= 1e-12 * d[-1]:
        return np.arange(len(Q))
    B = (U / d) @ U.T @ np.swapaxes(Q, 1, 2)  # (s, 16, 4)
    mu, X = np.linalg.eigh(m * np.eye(4) - Q @ B)
    mu, x = np.clip(mu[:, 0], 0.0, None), X[:, :, 0]
    upper = mu / (1.0 + np.sum((B @ x[:, :, None]) ** 2, axis=(1, 2)))
    h, beta2 = d[0], np.linalg.eigvalsh(np.swapaxes(B, 1, 2) @ B)[:, -1]
    half_trace = 0.5 * (mu + h * beta2 + h)
    lower = mu * h / (half_trace + np.sqrt(np.clip(half_trace**2 - mu * h, 0.0, None)))
    tau = np.partition(upper, k - 1)[k - 1]
    return np.flatnonzero(lower <= tau * (1.0 + 1e-9) + 1e-15)


def wu_closed_form(RA, RB, RC):
    """Wu et al.'s closed-form rotations with the sign enumeration, and diagnostics.

    Parameters
    ----------
    RA, RB, RC : ndarray, shape (n, 3, 3)
        ``n >= MIN_MEASUREMENTS``; the first ``min(n, SIGN_MEASUREMENTS)`` are used.

    Returns
    -------
    RX, RY, RZ : ndarray, shape (3, 3)
    diagnostics : dict
        ``sign_patterns`` tried, the kept pattern's ``eigenvalue`` and its
        ``sign_flips``, and ``closed_form_rotation_error_rad`` (mean geodesic error
        of :math:`R_A R_X R_B (R_Y R_C R_Z)^\\top` over the measurements used).
    """
    n = RA.shape[0]
    if n < MIN_MEASUREMENTS:
        raise DegenerateMotionError(
            f"Expected at least {MIN_MEASUREMENTS} joint measurements for Wu's closed form "
            f"(4 equations each for 20 unknowns up to scale), got {n}"
        )
    m = min(n, SIGN_MEASUREMENTS)
    RA, RB, RC = RA[:m], RB[:m], RC[:m]
    qA, qB, qC = quaternion_from_matrix(RA), quaternion_from_matrix(RB), quaternion_from_matrix(RC)
    WAB = quaternion_left_matrix(qA) @ quaternion_right_matrix(qB)
    WC = _right_operator(qC)
    P = np.swapaxes(WAB, 1, 2) @ WC  # (m, 4, 16)
    S = _sign_patterns(m)
    G = np.zeros((len(S), 20, 20))
    G[:, :4, :4] = m * np.eye(4)
    G[:, :4, 4:] = -np.einsum("sk,kij->sij", S, P)
    G[:, 4:, :4] = np.swapaxes(G[:, :4, 4:], 1, 2)
    G[:, 4:, 4:] = np.einsum("kia,kib->ab", WC, WC)
    # Exact smallest eigenvalues only where the cheap bounds cannot rule a pattern out.
    maybe = _possible_best(-G[:, :4, 4:], G[0, 4:, 4:], m, _CANDIDATES)
    best = maybe[np.argsort(np.linalg.eigvalsh(G[maybe])[:, 0])[:_CANDIDATES]]
    lam, V = np.linalg.eigh(G[best])
    if lam[0, 1] < 1e-10 * m:
        raise DegenerateMotionError(
            "Expected a one-dimensional null space of Wu's quaternion system, got a larger one; "
            "the measurements' rotations are too similar to determine R_X, R_Y, R_Z"
        )
    RX, RY, RZ = _decode(V[:, :, 0])
    # Summed rotation error of each candidate over the measurements used.
    E = (
        RA[None]
        @ RX[:, None]
        @ RB[None]
        @ np.swapaxes(RY[:, None] @ RC[None] @ RZ[:, None], -1, -2)
    )
    err = rotation_angle(E).sum(axis=1)
    k = int(np.argmin(err))
    diag = {
        "sign_patterns": len(S),
        "patterns_solved_exactly": len(maybe),
        "eigenvalue": float(lam[k, 0]),
        "sign_flips": int(np.sum(S[best[k]] < 0)),
        "closed_form_rotation_error_rad": float(err[k] / m),
    }
    return RX[k], RY[k], RZ[k], diag


def wu_iterate(RA, RB, RC, RX, RY, RZ, tol=1e-10, max_iterations=100):
    r"""Wu et al.'s iterative rotation refinement (eq. 29): Gauss–Newton on the rotation residual.

    Each step solves the linearised :math:`R_A R_X R_B - R_Y R_C R_Z = 0` (all
    measurements) for rotation increments in least squares and applies them with
    the exponential map; it stops when the increment's norm is below ``tol``.

    Returns
    -------
    RX, RY, RZ : ndarray, shape (3, 3)
    info : dict
        ``iterations``, ``step_norm`` (the last increment), ``converged``.
    """
    A, B, C = (make_transform(R, np.zeros(3)) for R in (RA, RB, RC))
    Ts = [make_transform(R, np.zeros(3)) for R in (RX, RY, RZ)]
    step = np.inf
    it = 0
    while it < max_iterations and step > tol:
        r, J = frobenius_residuals(A, B, C, *Ts, rotation_only=True)
        d = np.linalg.lstsq(J[:, :, _ROTATION_COLUMNS].reshape(-1, 9), -r.ravel(), rcond=None)[0]
        Ts = [
            make_transform(T[:3, :3] @ exp_so3(dk), np.zeros(3))
            for T, dk in zip(Ts, d.reshape(3, 3))
        ]
        step = float(np.linalg.norm(d))
        it += 1
    info = {"iterations": it, "step_norm": step, "converged": bool(step <= tol)}
    return Ts[0][:3, :3], Ts[1][:3, :3], Ts[2][:3, :3], info


def wu_initializer(data, max_iterations=100, tol=1e-10, **options) -> Estimate:
    """Wu et al.'s method as in the paper's comparison: closed form, iteration, translations.

    Parameters
    ----------
    data : CalibrationData
        At least :data:`MIN_MEASUREMENTS` joint measurements; the hand-eye group
        is not used.
    max_iterations : int
        Cap on the rotation iterations (the authors' code: 100).
    tol : float
        Stop when the rotation increment's norm falls below this (radians).

    Returns
    -------
    Estimate
        ``method="wu"``; diagnostics from :func:`wu_closed_form` and :func:`wu_iterate`.
    """
    if options:
        raise ValueError(
            f"Expected only `max_iterations` and `tol` as options for init 'wu', "
            f"got {sorted(options)}"
        )
    if int(max_iterations) != max_iterations or max_iterations < 0:
        raise ValueError(
            f"Expected `max_iterations` to be a non-negative integer, got {max_iterations!r}"
        )
    if not tol > 0:
        raise ValueError(f"Expected `tol` to be positive, got {tol!r}")
    t0 = time.perf_counter()
    A, B, C = data.A, data.B, data.C
    RA, RB, RC = A[:, :3, :3], B[:, :3, :3], C[:, :3, :3]
    R0 = wu_closed_form(RA, RB, RC)
    RX, RY, RZ, info = wu_iterate(RA, RB, RC, *R0[:3], tol=tol, max_iterations=int(max_iterations))
    X, Y, Z = solve_translations(A, B, C, RX, RY, RZ)
    return Estimate(
        X, Y, Z, method="wu", wall_time=time.perf_counter() - t0, diagnostics={**R0[3], **info}
    )


#: The ``"wu"`` entry of the initializer registry (entry point ``axbycz.initializers``).
INITIALIZER = Initializer(
    "wu",
    wu_initializer,
    "Quaternion closed form with sign enumeration, iterative rotation refinement, "
    "translation solve",
    "L. Wu et al., IEEE T-RO 32(2):413-428, 2016. https://doi.org/10.1109/TRO.2016.2530079",
    Requirements(min_measurements=MIN_MEASUREMENTS),
    auto_rank=20,  # init="auto": if the relaxation fails outright
)
