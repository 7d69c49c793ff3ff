r"""Hand-eye solvers for :math:`M Z = Z N` (the classic AX = XB), used for the Z0 step.

With the navigation robot held still, :math:`C_i Z B_i^{-1} = Y^{-1} A X` is the
same for every i, so each pair (i, j) of one still group gives
:math:`(C_j^{-1} C_i)\, Z = Z\, (B_j^{-1} B_i)` (paper section 2.2.1).

Five published solvers are available by name (:data:`HAND_EYE_SOLVERS`):
``"tsai"`` (Tsai–Lenz 1989), ``"park"`` (Park–Martin 1994), ``"horaud"``
(Horaud–Dornaika 1995), ``"andreff"`` (Andreff–Horaud–Espiau 1999) and
``"daniilidis"`` (Daniilidis 1999): OpenCV's five. Each follows its paper as
OpenCV's ``cv2.calibrateHandEye`` does, so the test suite checks them against it
on the same motions. One addition: the quaternion signs of every motion pair are
aligned first (:func:`_aligned_quaternions`). That changes nothing for motions
below 180 degrees, but near 180 degrees noise flips one sign of a pair, and such
a pair then contradicts all the others (a 0.6 degree error of Tsai's Z0 in one
Puma560 simulation, 0.05 degrees after the alignment).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from relax.dual_quaternion import dual_quaternion_from_matrix, matrix_from_dual_quaternion
from relax.errors import DegenerateMotionError
from relax.quaternion import (
    matrix_from_quaternion,
    quaternion_conjugate,
    quaternion_from_matrix,
    quaternion_left_matrix,
    quaternion_multiply,
    quaternion_of_nearest_rotation,
    quaternion_right_matrix,
)
from relax.se3 import inverse_transform, make_transform
from relax.so3 import hat, project_so3

__all__ = [
    "hand_eye_motions",
    "solve_hand_eye",
    "tsai_lenz",
    "park_martin",
    "horaud",
    "andreff",
    "daniilidis",
    "HAND_EYE_SOLVERS",
]


def hand_eye_motions(C, B, group=None, quaternions=False):
    """Relative motions ``M = C_j^-1 C_i`` and ``N = B_j^-1 B_i`` for each group's pairs ``j < i``.

    Parameters
    ----------
    C, B : ndarray, shape (m, 4, 4)
    group : ndarray of int, shape (m,), optional
    quaternions : bool
        Also return the rotation quaternions of M and N, as relative products
        :math:`q_{C_j}^* q_{C_i}` of the m poses' quaternions (cheaper than converting
        the p motions), with the sign ``w >= 0`` that :func:`quaternion_from_matrix` gives.

    Returns
    -------
    M, N : ndarray, shape (p, 4, 4)
    (qm, qn) : tuple of ndarray, shape (p, 4)
        Only with ``quaternions=True``; accepted by the solvers' ``quaternions`` argument.
    """
    m = C.shape[0]
    j, i = _pairs(m)
    if group is not None:
        group = np.asarray(group)
        keep = group[i] == group[j]
        i, j = i[keep], j[keep]
    p = i.shape[0]
    # C and B as one stack, so each step is one numpy call for both; the m poses are inverted
    # once, not the p ~ m^2 / 2 pairs (the same arithmetic per entry).
    CB = np.concatenate([C, B])
    jj, ii = np.concatenate([j, j + m]), np.concatenate([i, i + m])
    MN = inverse_transform(CB)[jj] @ CB[ii]
    if not quaternions:
        return MN[:p], MN[p:]
    q = quaternion_from_matrix(CB[:, :3, :3])
    qmn = quaternion_multiply(quaternion_conjugate(q)[jj], q[ii])
    qmn *= np.where(qmn[:, :1] < 0, -1.0, 1.0)
    return MN[:p], MN[p:], (qmn[:p], qmn[p:])


@lru_cache(maxsize=32)
def _pairs(m):
    """All index pairs ``j < i`` of ``m`` poses, ``(j, i)``, read-only.

    Cached: the same few m recur.
    """
    j, i = np.triu_indices(m, k=1)
    j.flags.writeable = i.flags.writeable = False
    return j, i


def _check_motions(M, N, min_pairs=2):
    for name, T in (("M", M), ("N", N)):
        if T.ndim != 3 or T.shape[1:] != (4, 4):
            raise ValueError(f"Expected `{name}` to have shape (p, 4, 4), got {T.shape}")
    if M.shape[0] != N.shape[0]:
        raise ValueError(
            f"Expected `M` and `N` to hold the same number of motions, "
            f"got {M.shape[0]} and {N.shape[0]}"
        )
    if M.shape[0] < min_pairs:
        raise DegenerateMotionError(
            f"Expected at least {min_pairs} relative motions for hand-eye calibration, "
            f"got {M.shape[0]}"
        )


#: The normal equations of a tall least-squares problem are used when the smallest eigenvalue of
#: ``L^T L`` exceeds this fraction of the largest (condition number of L at most 1e3): they then
#: agree with the SVD-based ``np.linalg.lstsq`` to ``cond(L)^2 * eps`` relative, at most 2e-10,
#: typically ~1e-15. Anything worse conditioned (including every rank-deficient case) goes to
#: ``lstsq`` itself, so rank decisions are lstsq's.
_NORMAL_EQUATIONS_MIN_EIGENVALUE_RATIO = 1e-6


def _least_squares(normal, moment, stack):
    """The least-squares solution of a tall system from its normal equations, and the system's rank.

    Solving the small normal equations costs a fraction of the SVD of the tall stack; they are
    used only when well conditioned (see ``_NORMAL_EQUATIONS_MIN_EIGENVALUE_RATIO``), else
    ``np.linalg.lstsq`` solves the stack itself.

    Parameters
    ----------
    normal : ndarray, shape (d, d)
        ``L^T L`` of the system ``L x = r``.
    moment : ndarray, shape (d,)
        ``L^T r``.
    stack : callable
        Returns ``(L, r)``, shapes (k, d) and (k,); called only on the lstsq path.

    Returns
    -------
    x : ndarray, shape (d,)
    rank : int
        ``d`` on the normal-equation path (full rank by the eigenvalue bound), else lstsq's rank.
    """
    lam, V = np.linalg.eigh(normal)
    if lam[0] > _NORMAL_EQUATIONS_MIN_EIGENVALUE_RATIO * lam[-1]:  # False for NaN: lstsq reports it
        return V @ ((moment @ V) / lam), normal.shape[0]
    x, _, rank, _ = np.linalg.lstsq(*stack(), rcond=None)
    return x, rank


def _translation(M, N, RZ):
    """Least squares ``(R_M - I) t_Z = R_Z t_N - t_M``."""
    lhs = (M[:, :3, :3] - np.eye(3)).reshape(-1, 3)
    rhs = (N[:, :3, 3] @ RZ.T - M[:, :3, 3]).reshape(-1)
    t, rank = _least_squares(lhs.T @ lhs, rhs @ lhs, lambda: (lhs, rhs))
    if rank < 3:
        raise DegenerateMotionError(
            "Expected rotations about at least two distinct axes to determine Z's translation"
        )
    return t


def robot_world_rotations(RA, RB):
    r"""Sign-free linear estimate of :math:`R_X, R_Y` from :math:`R_{A,i} R_X = R_Y R_{B,i}`.

    With column-major vec,
    :math:`(I \otimes R_A)\,\mathrm{vec} R_X = (R_B^\top \otimes I)\,\mathrm{vec} R_Y`.
    The unit-norm least-squares solution maximises :math:`x^\top S y` with
    :math:`S = \sum_i R_{B,i}^\top \otimes R_{A,i}^\top`, so it is the leading
    singular pair of the 9x9 S, each factor then projected onto SO(3). The
    hand-eye equation :math:`R_M R_Z = R_Z R_N` is the case X = Y.

    Parameters
    ----------
    RA, RB : ndarray, shape (n, 3, 3)

    Returns
    -------
    RX, RY : ndarray, shape (3, 3)
    """
    RX, RY = project_so3(_robot_world_linear(RA, RB))  # one batched SVD for both
    return RX, RY


def _robot_world_quaternions(RA, RB):
    """Quaternions (w >= 0) of :func:`robot_world_rotations`' R_X and R_Y, shape (2, 4).

    Computed without forming the matrices.
    """
    return quaternion_of_nearest_rotation(_robot_world_linear(RA, RB))


def _robot_world_linear(RA, RB):
    """The sign-fixed leading singular pair of :func:`robot_world_rotations`, (2, 3, 3).

    Taken before the projection onto SO(3).
    """
    n = RA.shape[0]
    # S[(a, i), (b, j)] = sum_n RB[n, b, a] RA[n, j, i], as one (9 x n) @ (n x 9) product.
    S = (
        (RB.reshape(n, 9).T @ RA.reshape(n, 9))
        .reshape(3, 3, 3, 3)
        .transpose(1, 3, 0, 2)
        .reshape(9, 9)
    )
    U, _, Vt = np.linalg.svd(S)
    RXY = np.stack([U[:, 0], Vt[0]]).reshape(2, 3, 3).transpose(0, 2, 1)  # undo column-major vec
    sign = np.sign(np.linalg.det(RXY[0])) or 1.0
    return sign * RXY


def _checked_quaternions(quaternions, p):
    qm, qn = quaternions
    if qm.shape != (p, 4) or qn.shape != (p, 4):
        raise ValueError(
            f"Expected `quaternions` of shape ({p}, 4) each, got {qm.shape} and {qn.shape}"
        )
    return qm, qn


def _aligned_quaternions(M, N, quaternions=None):
    r"""Rotation quaternions of M and N with the signs that make :math:`q_M q_Z = q_Z q_N` hold.

    Every solver below needs screw-congruent signs (equal scalar parts). The
    canonical :math:`w \ge 0` signs give them except near 180 degrees, where
    noise flips :math:`w` of one of the pair and the pair then contradicts the
    others. The signs are therefore fixed against a sign-free estimate of
    :math:`R_Z` (:func:`robot_world_rotations` with X = Y = Z).

    Parameters
    ----------
    M, N : ndarray, shape (p, 4, 4)
    quaternions : (qm, qn), optional
        The rotation quaternions of M and N with ``w >= 0`` (see :func:`hand_eye_motions`);
        converted from M and N when not given.

    Returns
    -------
    qm, qn : ndarray, shape (p, 4)
    """
    p = M.shape[0]
    RM, RN = M[:, :3, :3], N[:, :3, :3]
    qz = _robot_world_quaternions(RM, RN)[0]
    if quaternions is None:
        q = quaternion_from_matrix(np.concatenate([RM, RN]))  # one conversion for both
        qm, qn = q[:p], q[p:]
    else:
        qm, qn = _checked_quaternions(quaternions, p)
    # (q_M q_Z) . (q_Z q_N) = q_M^T W q_N with W = Q_R(q_Z)^T Q_L(q_Z): one 4x4 for all pairs.
    W = quaternion_right_matrix(qz).T @ quaternion_left_matrix(qz)
    agree = np.sum((qm @ W) * qn, axis=-1) >= 0
    return qm, np.where(agree[:, None], qn, -qn)


def tsai_lenz(M, N, _rotated=False, *, quaternions=None):
    r"""Tsai and Lenz's solution of :math:`M Z = Z N`.

    With :math:`a = \sin(\theta/2) n_M` and :math:`b` the same for N (the
    vector parts of sign-aligned quaternions, see :func:`_aligned_quaternions`),
    the Gibbs vector :math:`p = \tan(\phi/2) k` of :math:`R_Z` satisfies

    .. math::

        [a + b]_\times\, p = b - a ,

    linear in p when stacked over motions; then the translation by linear
    least squares, :math:`(R_M - I)\, t_Z = R_Z t_N - t_M`. The Gibbs vector is
    infinite when Z rotates by 180 degrees (a limitation of the method as
    published); then the same equations are solved for Z relative to a
    sign-free linear estimate of R_Z.

    Parameters
    ----------
    M, N : ndarray, shape (p, 4, 4)
        Relative motions (see :func:`hand_eye_motions`), ``p >= 2`` about at
        least two distinct axes.
    quaternions : (qm, qn), optional
        Rotation quaternions of M and N with ``w >= 0`` when the caller has them
        (``hand_eye_motions(..., quaternions=True)``); converted from M and N otherwise.

    Returns
    -------
    ndarray, shape (4, 4)

    References
    ----------
    R. Y. Tsai, R. K. Lenz, "A new technique for fully autonomous and efficient
    3D robotics hand/eye calibration", IEEE T-RA 5(3), 1989.
    https://doi.org/10.1109/70.34770
    """
    _check_motions(M, N)
    qm, qn = _aligned_quaternions(M, N, quaternions)
    a, b = qm[:, 1:], qn[:, 1:]
    # The normal equations of the stacked [a + b]x p = b - a in closed form, from the 6x6 Gram
    # matrix of [a, b]: sum [s]x^T [s]x = sum (|s|^2 I - s s^T) with s = a + b, and
    # sum [s]x^T (b - a) = sum (b - a) x s = 2 sum b x a.
    gram = np.concatenate([a, b], axis=1)
    gram = gram.T @ gram
    ab = gram[:3, 3:]  # sum a b^T
    ss = gram[:3, :3] + ab + ab.T + gram[3:, 3:]  # sum s s^T
    normal = np.trace(ss) * np.eye(3) - ss
    moment = 2.0 * np.array([ab[2, 1] - ab[1, 2], ab[0, 2] - ab[2, 0], ab[1, 0] - ab[0, 1]])
    p, rank = _least_squares(
        normal, moment, lambda: (hat(a + b).reshape(-1, 3), (b - a).reshape(-1))
    )
    if rank < 3:
        if np.linalg.svd(a, compute_uv=False)[1] < 1e-9 * max(np.abs(a).max(), 1e-300) or _rotated:
            raise DegenerateMotionError(
                "Expected rotations about at least two distinct axes for hand-eye calibration"
            )
        # The motions are spread, so Z is a half-turn: its Gibbs vector is infinite (every a + b
        # is parallel to Z's axis). Solve for Z' = Z T0^-1 instead, T0 the sign-free estimate of
        # R_Z, which is far from a half-turn: M Z' = Z' (T0 N T0^-1).
        T0 = make_transform(robot_world_rotations(M[:, :3, :3], N[:, :3, :3])[0], np.zeros(3))
        return tsai_lenz(M, T0 @ N @ inverse_transform(T0), _rotated=True) @ T0
    q = np.concatenate([[1.0], p]) / np.sqrt(1.0 + p @ p)
    RZ = matrix_from_quaternion(q)
    return make_transform(RZ, _translation(M, N, RZ))


def _rotation_vector(q):
    """Rotation vectors of quaternions (p, 4) of either sign.

    The angle lies in [0, 2 pi), about the vector part.
    """
    v = q[:, 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[:, :1])
    return np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0) * v


def park_martin(M, N, *, quaternions=None):
    r"""Park and Martin's solution of :math:`M Z = Z N` on the Lie algebra.

    With rotation vectors :math:`\alpha_k = \log R_{M_k}` and :math:`\beta_k = \log R_{N_k}`
    (taken from the sign-aligned quaternions, so an angle may exceed :math:`\pi`),
    :math:`R_M R_Z = R_Z R_N` gives :math:`\alpha_k = R_Z \beta_k`; the least-squares
    rotation is

    .. math::

        R_Z = (K^\top K)^{-1/2} K^\top, \qquad K = \sum_k \beta_k \alpha_k^\top,

    then the translation by linear least squares,
    :math:`(R_M - I)\, t_Z = R_Z t_N - t_M`.

    Parameters
    ----------
    M, N : ndarray, shape (p, 4, 4)
        Relative motions (see :func:`hand_eye_motions`), ``p >= 2`` about at
        least two distinct axes.
    quaternions : (qm, qn), optional
        Rotation quaternions of M and N with ``w >= 0`` when the caller has them
        (``hand_eye_motions(..., quaternions=True)``); converted from M and N otherwise.

    Returns
    -------
    ndarray, shape (4, 4)

    References
    ----------
    F. C. Park, B. J. Martin, "Robot sensor calibration: solving AX = XB on the
    Euclidean group", IEEE T-RA 10(5), 1994. https://doi.org/10.1109/70.326576
    """
    _check_motions(M, N)
    qm, qn = _aligned_quaternions(M, N, quaternions)
    alpha, beta = _rotation_vector(qm), _rotation_vector(qn)
    K = beta.T @ alpha
    w, V = np.linalg.eigh(K.T @ K)
    if w[0] <= 1e-12 * w[-1]:
        raise DegenerateMotionError(
            "Expected rotations about at least two distinct axes for hand-eye calibration"
        )
    RZ = (V / np.sqrt(w)) @ V.T @ K.T
    return make_transform(RZ, _translation(M, N, RZ))


def daniilidis(M, N, *, quaternions=None):
    r"""Daniilidis's simultaneous dual-quaternion solution of :math:`M Z = Z N`.

    For screw-congruent motions (equal scalar parts, with the signs aligned by
    :func:`_aligned_quaternions`), :math:`\hat m \hat z = \hat z \hat n`
    reduces to six linear equations in :math:`\hat z = (z, z')`,

    .. math::

        \begin{bmatrix} m - n & [m + n]_\times & 0 & 0 \\
                        m' - n' & [m' + n']_\times & m - n & [m + n]_\times \end{bmatrix}
        \begin{bmatrix} z \\ z' \end{bmatrix} = 0

    (vector parts only). The stacked :math:`6p \times 8` matrix has a
    two-dimensional null space :math:`\{\lambda_1 v_7 + \lambda_2 v_8\}`; the
    unit constraints :math:`|z| = 1`, :math:`z^\top z' = 0` fix
    :math:`\lambda_1, \lambda_2` (a quadratic; the root of the larger norm is kept).
    Rotation and translation come out together (no separate translation solve).

    Parameters
    ----------
    M, N : ndarray, shape (p, 4, 4)
    quaternions : (qm, qn), optional
        As for :func:`tsai_lenz`.

    Returns
    -------
    ndarray, shape (4, 4)

    References
    ----------
    K. Daniilidis, "Hand-eye calibration using dual quaternions", IJRR 18(3),
    1999. https://doi.org/10.1177/02783649922066213
    """
    _check_motions(M, N)
    m, n = dual_quaternion_from_matrix(M), dual_quaternion_from_matrix(N)
    # Both real parts take the aligned signs: the caller's quaternions may follow another sign
    # rule than the conversion at w = 0 (exact half-turns), and a pair of mixed signs contradicts
    # the rest.
    qm, qn = _aligned_quaternions(M, N, quaternions)
    m = np.where((np.sum(qm * m[:, :4], axis=-1) < 0)[:, None], -m, m)
    n = np.where((np.sum(qn * n[:, :4], axis=-1) < 0)[:, None], -n, n)
    a, b, ad, bd = m[:, 1:4], n[:, 1:4], m[:, 5:8], n[:, 5:8]
    p = M.shape[0]
    S = np.zeros((p, 6, 8))
    S[:, :3, 0], S[:, :3, 1:4] = a - b, hat(a + b)
    S[:, 3:, 0], S[:, 3:, 1:4] = ad - bd, hat(ad + bd)
    S[:, 3:, 4], S[:, 3:, 5:8] = a - b, hat(a + b)
    _, sv, Vt = np.linalg.svd(S.reshape(6 * p, 8), full_matrices=False)
    if sv[5] <= 1e-10 * sv[0]:
        raise DegenerateMotionError(
            f"Expected a two-dimensional null space of the stacked screw equations, "
            f"got singular values {sv[4:].tolist()}; "
            f"the motions need rotations about at least two distinct axes"
        )
    (u1, v1), (u2, v2) = Vt[6].reshape(2, 4), Vt[7].reshape(2, 4)
    # z'^T z = 0 in s = lambda1 / lambda2: a quadratic; |z| = 1 then fixes lambda2.
    roots = np.roots([u1 @ v1, u1 @ v2 + u2 @ v1, u2 @ v2]).real
    norms = roots**2 * (u1 @ u1) + 2 * roots * (u1 @ u2) + u2 @ u2
    k = int(np.argmax(norms))
    lam2 = 1.0 / np.sqrt(norms[k])
    z = roots[k] * lam2 * Vt[6] + lam2 * Vt[7]
    return matrix_from_dual_quaternion(z)


def horaud(M, N, *, quaternions=None):
    r"""Horaud and Dornaika's quaternion solution of :math:`M Z = Z N`.

    With sign-aligned quaternions (:func:`_aligned_quaternions`),
    :math:`q_M q_Z = q_Z q_N` is :math:`(Q_L(q_M) - Q_R(q_N))\, q_Z = 0`; the unit
    :math:`q_Z` minimising :math:`\sum_k |(Q_L(q_{M_k}) - Q_R(q_{N_k})) q_Z|^2` is the
    eigenvector of the least eigenvalue of the 4x4 sum of :math:`D_k^\top D_k` (the paper's
    closed form, section 4). Then the translation by linear least squares, as for
    :func:`tsai_lenz`.

    Parameters
    ----------
    M, N : ndarray, shape (p, 4, 4)
    quaternions : (qm, qn), optional
        As for :func:`tsai_lenz`.

    Returns
    -------
    ndarray, shape (4, 4)

    References
    ----------
    R. Horaud, F. Dornaika, "Hand-eye calibration", IJRR 14(3), 1995.
    https://doi.org/10.1177/027836499501400301
    """
    _check_motions(M, N)
    qm, qn = _aligned_quaternions(M, N, quaternions)
    D = quaternion_left_matrix(qm) - quaternion_right_matrix(qn)
    w, V = np.linalg.eigh(np.einsum("pki,pkj->ij", D, D))
    if w[1] <= 1e-12 * max(w[-1], 1e-300):
        raise DegenerateMotionError(
            "Expected rotations about at least two distinct axes for hand-eye calibration"
        )
    RZ = matrix_from_quaternion(V[:, 0])
    return make_transform(RZ, _translation(M, N, RZ))


def andreff(M, N, *, quaternions=None):
    r"""Andreff, Horaud and Espiau's linear solution of :math:`M Z = Z N`.

    Rotation and translation in one linear least squares: with the row-major
    :math:`\operatorname{vec}` (:math:`\operatorname{vec}(R_M R_Z R_N^\top) = (R_M \otimes
    R_N)\operatorname{vec} R_Z`),

    .. math::

        \begin{bmatrix} I_9 - R_M \otimes R_N & 0 \\
                        I_3 \otimes t_N^\top & I_3 - R_M \end{bmatrix}
        \begin{bmatrix} \operatorname{vec} R_Z \\ t_Z \end{bmatrix} =
        \begin{bmatrix} 0 \\ t_M \end{bmatrix}

    stacked over the motions (the translation rows fix the scale of the rotation's
    block); the rotation block is then scaled to unit determinant and projected onto SO(3),
    the translation kept from the joint solve (the paper's eq. 15).

    Parameters
    ----------
    M, N : ndarray, shape (p, 4, 4)
    quaternions : (qm, qn), optional
        Accepted for a common signature (shapes checked) and unused: the method reads the
        matrices, no quaternion signs.

    Returns
    -------
    ndarray, shape (4, 4)

    References
    ----------
    N. Andreff, R. Horaud, B. Espiau, "On-line hand-eye calibration", 3DIM 1999.
    https://doi.org/10.1109/IM.1999.805374
    """
    _check_motions(M, N)
    p = M.shape[0]
    if quaternions is not None:
        _checked_quaternions(quaternions, p)
    RM, RN, tM, tN = M[:, :3, :3], N[:, :3, :3], M[:, :3, 3], N[:, :3, 3]
    L = np.zeros((p, 12, 12))
    L[:, :9, :9] = np.eye(9) - np.einsum("pij,pkl->pikjl", RM, RN).reshape(p, 9, 9)
    L[:, 9:, :9] = np.einsum("ij,pk->pijk", np.eye(3), tN).reshape(p, 3, 9)
    L[:, 9:, 9:] = np.eye(3) - RM
    r = np.zeros((p, 12))
    r[:, 9:] = tM
    L, r = L.reshape(-1, 12), r.reshape(-1)
    x, rank = _least_squares(L.T @ L, r @ L, lambda: (L, r))
    if rank < 12:
        raise DegenerateMotionError(
            "Expected rotations about at least two distinct axes for hand-eye calibration"
        )
    R = x[:9].reshape(3, 3)
    RZ = project_so3(np.sign(np.linalg.det(R)) * R)
    return make_transform(RZ, x[9:])


#: Hand-eye solvers by name, each ``(M, N, *, quaternions=None) -> Z``: OpenCV's five.
HAND_EYE_SOLVERS = {
    "tsai": tsai_lenz,
    "park": park_martin,
    "horaud": horaud,
    "andreff": andreff,
    "daniilidis": daniilidis,
}


def solve_hand_eye(M, N, method="tsai", quaternions=None):
    """Solve ``M Z = Z N`` with the named method (see :data:`HAND_EYE_SOLVERS`).

    Parameters
    ----------
    M, N : ndarray, shape (p, 4, 4)
        Relative motions, for example from :func:`hand_eye_motions`.
    method : {"tsai", "park", "horaud", "andreff", "daniilidis"}
    quaternions : (qm, qn), optional
        Rotation quaternions of M and N with ``w >= 0``, when the caller has them
        (``hand_eye_motions(..., quaternions=True)``); converted from M and N otherwise.

    Returns
    -------
    ndarray, shape (4, 4)
        Z.
    """
    try:
        solver = HAND_EYE_SOLVERS[method]
    except KeyError:
        raise ValueError(
            f"Expected `hand_eye` to be one of {sorted(HAND_EYE_SOLVERS)}, got {method!r}"
        ) from None
    return solver(M, N) if quaternions is None else solver(M, N, quaternions=quaternions)
