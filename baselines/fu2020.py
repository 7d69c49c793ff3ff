r"""Fu et al. 2020: dual quaternions, two steps through AX = XB.

Step 1 (X). With the operation robot held still (the C-held-still group,
:mod:`relax.data`), :math:`A_i X B_i = Y C Z` is the same for every pose i of
one still group, so each pair :math:`j < i` gives the hand-eye equation

.. math::

    (A_j^{-1} A_i)\, X = X\, (B_j B_i^{-1}),

solved in closed form by Daniilidis's dual-quaternion method
(:func:`baselines.hand_eye.daniilidis`), as the paper does.

Step 2 (Y, Z). With X fixed, :math:`M_i = A_i X B_i` and the chain reads
:math:`Y^{-1} M_i = C_i Z`; in unit dual quaternions
:math:`\hat w \hat m_i - \hat c_i \hat z = 0` with :math:`\hat w = \hat y^*`, i.e.

.. math::

    \begin{bmatrix} Q_R(\hat m_i) & -Q_L(\hat c_i) \end{bmatrix}
    \begin{bmatrix} \hat w \\ \hat z \end{bmatrix} = 0,
    \qquad Q_L(\hat p) = \begin{bmatrix} Q_L(p) & 0 \\ Q_L(p') & Q_L(p) \end{bmatrix}

(and :math:`Q_R` alike), eight equations per joint measurement in 16 unknowns. The
stacked :math:`8n \times 16` matrix has the two-dimensional null space
:math:`\{(\hat w, \hat z), \varepsilon (\hat w, \hat z)\}`; its last two right singular
vectors :math:`v_{15}, v_{16}` are combined, separately for the W and the Z block, into
the unit dual quaternion :math:`\alpha v_{15} + \beta v_{16}` (:math:`|q| = 1`,
:math:`q^\top q' = 0`: a quadratic in :math:`\alpha/\beta`, the root of the larger real
norm kept), as in the paper and in GC_DualRobot's ``AXB_YCZ_FUS``.

Deviation from the source, with the reason: the linear system needs one sign per
measurement for :math:`\hat m_i` against :math:`\hat c_i` (a transform's dual quaternion
is defined up to sign). The paper takes them as given and GC_DualRobot takes them from
the robots' joint trajectories, which a data set of poses does not carry; here they come
from the invariant :math:`m_i^\top m_j = s_i s_j\, c_i^\top c_j` (the rotation angle of
:math:`M_j^{-1} M_i = Z^{-1} C_j^{-1} C_i Z` is that of :math:`C_j^{-1} C_i`), chained
along the pairs of largest :math:`|c_i^\top c_j|` (a maximum spanning tree), which is exact
on noise-free data and robust to noise away from half-turns.

References
----------
Z. Fu, J. Pan, E. Spyrakos-Papastavridis, X. Chen, M. Li, "A dual quaternion-based
approach for coordinate calibration of dual robots in collaborative motion", IEEE RA-L
5(3):4086-4093, 2020. https://doi.org/10.1109/LRA.2020.2988407 ; reimplementation
read for comparison: https://github.com/Ssz990220/GC_DualRobot
(``project_utils/AXBYCZ_Fu_Utils.jl``).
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

from .hand_eye import daniilidis, hand_eye_motions

__all__ = ["fu_initializer", "x_from_fixed_c", "solve_yz_dual_quaternion", "INITIALIZER"]

MIN_MEASUREMENTS = 2


def x_from_fixed_c(data):
    """Step 1: X from the C-held-still group by Daniilidis's hand-eye solution.

    Parameters
    ----------
    data : CalibrationData
        With a C-held-still group (``A_fc``, ``B_fc``, ``C_fc``).

    Returns
    -------
    ndarray, shape (4, 4)
    """
    Ms, Ns = [], []
    for _, A, B, _ in data.held_still("C"):
        M, N = hand_eye_motions(A, inverse_transform(B))
        Ms.append(M)
        Ns.append(N)
    return daniilidis(np.concatenate(Ms), np.concatenate(Ns))


def _dq_matrix(dq, left):
    """The 8x8 matrices of left (``p q = L(p) q``) or right multiplication, shape (..., 8, 8)."""
    f = quaternion_left_matrix if left else quaternion_right_matrix
    r, d = f(dq[..., :4]), f(dq[..., 4:])
    out = np.zeros(dq.shape[:-1] + (8, 8))
    out[..., :4, :4] = out[..., 4:, 4:] = r
    out[..., 4:, :4] = d
    return out


def _signs(qm, qc):
    """Signs s_i making ``w m_i = s_i c_i z`` consistent: a maximum spanning tree on |c_i . c_j|."""
    n = len(qm)
    Gm, Gc = qm @ qm.T, qc @ qc.T
    s = np.zeros(n)
    s[0] = 1.0
    best = np.abs(Gc[0]).copy()  # weight of each unsigned node's best link into the tree
    parent = np.zeros(n, dtype=int)
    best[0] = -1.0
    for _ in range(n - 1):
        i = int(np.argmax(best))
        j = parent[i]
        s[i] = s[j] * (1.0 if Gm[i, j] * Gc[i, j] >= 0 else -1.0)
        best[i] = -1.0
        closer = (s == 0) & (np.abs(Gc[i]) > best)
        best[closer], parent[closer] = np.abs(Gc[i])[closer], i
    return s


def _unit_from_null_space(v1, v2):
    """``alpha v1 + beta v2`` with real part of norm 1 orthogonal to its dual part, shape (8,)."""
    (u1, d1), (u2, d2) = v1.reshape(2, 4), v2.reshape(2, 4)
    roots = np.roots([u1 @ d1, u1 @ d2 + u2 @ d1, u2 @ d2])
    roots = roots[np.abs(roots.imag) <= 1e-9 * (1 + np.abs(roots.real))].real
    if roots.size == 0:
        # Noise can make the discriminant slightly negative: its vertex is the least-squares root.
        roots = np.array([-(u1 @ d2 + u2 @ d1) / (2 * (u1 @ d1))])
    norms = roots**2 * (u1 @ u1) + 2 * roots * (u1 @ u2) + u2 @ u2
    k = int(np.argmax(norms))
    beta = 1.0 / np.sqrt(norms[k])
    return roots[k] * beta * v1 + beta * v2


def solve_yz_dual_quaternion(A, B, C, X):
    """Step 2: Y and Z from the null space of the stacked dual-quaternion equations.

    Parameters
    ----------
    A, B, C : ndarray, shape (n, 4, 4)
    X : ndarray, shape (4, 4)

    Returns
    -------
    Y, Z : ndarray, shape (4, 4)
    info : dict
        ``singular_values``: the three smallest of the stacked matrix (the last two vanish
        on noise-free data).
    """
    m = dual_quaternion_from_matrix(A @ X @ B)
    c = dual_quaternion_from_matrix(C)
    m = m * _signs(m[:, :4], c[:, :4])[:, None]
    D = np.concatenate([_dq_matrix(m, left=False), -_dq_matrix(c, left=True)], axis=2)
    _, sv, Vt = np.linalg.svd(D.reshape(-1, 16), full_matrices=False)
    if sv[13] <= 1e-10 * sv[0]:
        raise DegenerateMotionError(
            f"Expected a two-dimensional null space of the stacked equations of Y and Z, got "
            f"singular values {sv[12:].tolist()}; the measurements need rotations about at "
            f"least two distinct axes"
        )
    w = _unit_from_null_space(Vt[14, :8], Vt[15, :8])
    z = _unit_from_null_space(Vt[14, 8:], Vt[15, 8:])
    Y = inverse_transform(matrix_from_dual_quaternion(w))
    return Y, matrix_from_dual_quaternion(z), {"singular_values": sv[13:].tolist()}


def fu_initializer(data) -> Estimate:
    """Fu et al. 2020: X from the C-held-still group (AX = XB), then Y, Z with X fixed.

    Parameters
    ----------
    data : CalibrationData
        Joint measurements and a C-held-still group.

    Returns
    -------
    Estimate
        ``method="fu"``; diagnostics ``singular_values`` (see
        :func:`solve_yz_dual_quaternion`).

    Raises
    ------
    ValueError
        The data have no C-fixed group.
    """
    t0 = time.perf_counter()
    INITIALIZER.check(data)  # without a C-fixed group numpy would fail on an empty concatenate
    X = x_from_fixed_c(data)
    Y, Z, info = solve_yz_dual_quaternion(data.A, data.B, data.C, X)
    return Estimate(X, Y, Z, method="fu", wall_time=time.perf_counter() - t0, diagnostics=info)


#: The ``"fu"`` entry of the initializer registry (entry point ``axbycz.initializers``).
INITIALIZER = Initializer(
    "fu",
    fu_initializer,
    "X by Daniilidis's AX = XB on the C-held-still group, then Y, Z from the "
    "dual-quaternion null space",
    "Z. Fu et al., IEEE RA-L 5(3):4086-4093, 2020. https://doi.org/10.1109/LRA.2020.2988407",
    Requirements(min_measurements=MIN_MEASUREMENTS, held_still=("C",), motion_groups=("C",)),
)
