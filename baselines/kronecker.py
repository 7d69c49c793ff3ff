r"""The Kronecker-product closed form for :math:`A X B = Y C Z` (Wang et al., 2021).

The rotation part :math:`R_A R_X R_B = R_Y R_C R_Z` is linear in
:math:`\mathrm{vec}(R_X)` and in the 81 products :math:`(R_Y)_{ac} (R_Z)_{db}`,
the entries of the Kronecker product :math:`R_Z^\top \otimes R_Y`:

.. math::

    (R_B^\top \otimes R_A)\, \mathrm{vec}(R_X)
    - (\mathrm{vec}(R_C)^\top \otimes I_9)\, \mathrm{vec}(R_Z^\top \otimes R_Y) = 0 .

Stacked over n measurements this is a :math:`9n \times 90` homogeneous system;
its null vector (one-dimensional for ``n >= 10`` measurements with varied
rotations: 89 independent rows are needed) holds :math:`\mathrm{vec}(R_X)` and
the Kronecker block up to one common scale.

Recovery of the three rotations. The 81 entries, arranged as the 9x9 matrix
:math:`W_{(a,c),(d,b)} = (R_Y)_{ac} (R_Z)_{db}` (Van Loan–Pitsianis rearrangement),
form the rank-one matrix :math:`\mathrm{vec}_r(R_Y)\, \mathrm{vec}_r(R_Z)^\top`; its
leading singular pair gives :math:`R_Y` and :math:`R_Z` (the nearest Kronecker
product in the least-squares sense). This rank-one factorisation is used rather
than Wang et al.'s permuted re-solves (three 90-unknown null-space problems for
:math:`(A, B, C)`, :math:`(A^\top, C, B)` and :math:`(C, B^\top, A)`) because it
needs one null-space computation instead of three, uses all 81 estimated entries,
and keeps the signs of :math:`R_Y` and :math:`R_Z` tied to one null vector.
The common scale and sign come from :math:`\det R_X = 1`, the relative sign of
:math:`R_Y, R_Z` from :math:`\det R_Y = 1`; each estimate is projected onto SO(3)
and the translations come from the linear least squares of
:func:`relax.translation.solve_translations`. No hand-eye group is needed.

References
----------
G. Wang, W. Li, C. Jiang, D. Zhu, H. Xie, X. Liu, H. Ding, "Simultaneous
calibration of multicoordinates for a dual-robot system by solving the
AXB = YCZ problem", IEEE T-RO 37(4):1172–1185, 2021.
https://doi.org/10.1109/TRO.2020.3043688

C. F. Van Loan, N. Pitsianis, "Approximation with Kronecker products", in
Linear Algebra for Large Scale and Real-Time Applications, Springer, 1993.
https://doi.org/10.1007/978-94-015-8196-7_17
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from relax.errors import DegeneracyWarning, DegenerateMotionError
from relax.estimate import Estimate
from relax.registry import Initializer, Requirements
from relax.so3 import project_so3
from relax.translation import solve_translations

__all__ = ["kronecker_initializer", "kronecker_rotations", "MIN_MEASUREMENTS", "INITIALIZER"]

#: 9 equations per measurement, 90 unknowns up to scale: 89 rows, so 10 measurements.
MIN_MEASUREMENTS = 10
#: Below this ratio of the two smallest singular values the null vector is not identified.
MIN_NULL_SPACE_GAP = 3.0
_I3 = np.eye(3)


def _system(RA, RB, RC):
    """The stacked (9n, 90) matrix acting on ``[vec(R_X); W.ravel()]`` (for reference and tests)."""
    n = RA.shape[0]
    # Row (a, b) of R_A R_X R_B, column-major: index 3 b + a; vec(R_X) index 3 d + c.
    left = np.einsum("nac,ndb->nbadc", RA, RB).reshape(n, 9, 9)
    # Row (a, b) of R_Y R_C R_Z = sum_cd C_cd W[(a, c), (d, b)], W index 27 a + 9 c + 3 d + b.
    right = np.einsum("ap,bq,ncd->nbapcdq", _I3, _I3, RC).reshape(n, 9, 81)
    return np.concatenate([left, -right], axis=2).reshape(9 * n, 90)


def _gram(RA, RB, RC):
    r""":math:`K^\top K` of :func:`_system` from its block structure, without forming K.

    The vec(R_X) block is :math:`\sum_i (R_B R_B^\top) \otimes (R_A^\top R_A) = n I_9`;
    the W block is :math:`I_3 \otimes S \otimes I_3` with :math:`S = \sum_i \mathrm{vec}_r(R_C)\,
    \mathrm{vec}_r(R_C)^\top`; the coupling block has entries
    :math:`-\sum_i (R_A)_{pk} (R_B)_{lq} (R_C)_{cd}`. Cost O(n) with small BLAS products.
    """
    n = RA.shape[0]
    Cv = RC.reshape(n, 9)
    AB = np.einsum("npk,nlq->nlkpq", RA, RB).reshape(n, 81)
    T = (AB.T @ Cv).reshape(3, 3, 3, 3, 3, 3).transpose(0, 1, 2, 4, 5, 3).reshape(9, 81)
    G = np.empty((90, 90))
    G[:9, :9] = n * np.eye(9)
    G[:9, 9:] = -T
    G[9:, :9] = -T.T
    G[9:, 9:] = np.kron(np.kron(_I3, Cv.T @ Cv), _I3)
    return G


def kronecker_rotations(RA, RB, RC):
    """R_X, R_Y, R_Z from the Kronecker null vector, with diagnostics.

    Parameters
    ----------
    RA, RB, RC : ndarray, shape (n, 3, 3)
        ``n >= MIN_MEASUREMENTS``.

    Returns
    -------
    RX, RY, RZ : ndarray, shape (3, 3)
    diagnostics : dict
        ``singular_values`` (the three smallest of the stacked system, relative
        to the largest), ``null_space_gap`` (second smallest over smallest),
        ``rank_one_ratio`` (second to first singular value of the rearranged
        Kronecker block: 0 on exact data).

    Warns
    -----
    DegeneracyWarning
        When ``null_space_gap < MIN_NULL_SPACE_GAP``: noise fills the near-null
        space (as on data whose rotations nearly share an axis), and the closed
        form is unreliable; a refiner may still recover.
    """
    n = RA.shape[0]
    if n < MIN_MEASUREMENTS:
        raise DegenerateMotionError(
            f"Expected at least {MIN_MEASUREMENTS} joint measurements for the Kronecker "
            f"closed form (9 equations each for 90 unknowns up to scale), got {n}"
        )
    # The Gram matrix keeps the cost at 90x90 for any n; its eigenvalues are the squared singular
    # values. Only the three smallest pairs and the largest value are needed: LAPACK's subset
    # solver (MRRR) takes half the time of the full decomposition.
    G = _gram(RA, RB, RC)
    from scipy.linalg import eigh  # here: the registry imports this module for every command

    lam, V = eigh(G, subset_by_index=[0, 2], driver="evr")
    top = eigh(G, eigvals_only=True, subset_by_index=[89, 89], driver="evr")[0]
    sv = np.sqrt(np.clip(lam, 0.0, None) / top)
    if sv[1] < 1e-7:
        raise DegenerateMotionError(
            f"Expected a one-dimensional null space of the Kronecker system, "
            f"got relative singular values {sv.tolist()}; "
            f"the measurements' rotations are too similar to determine R_X, R_Y, R_Z"
        )
    v = V[:, 0]
    RX = v[:9].reshape(3, 3).T  # undo the column-major vec
    scale = np.cbrt(np.linalg.det(RX))
    if abs(scale) < 1e-12:
        raise DegenerateMotionError(
            "Expected the null vector's R_X block to be invertible, got a singular one"
        )
    W = v[9:].reshape(9, 9) / scale
    U, s, Vt = np.linalg.svd(W)
    RY, RZ = U[:, 0].reshape(3, 3), s[0] * Vt[0].reshape(3, 3)
    if np.linalg.det(RY) < 0:
        RY, RZ = -RY, -RZ
    gap = float(sv[1] / sv[0]) if sv[0] > 0 else float("inf")
    if gap < MIN_NULL_SPACE_GAP:
        warnings.warn(
            f"The Kronecker system's null vector is poorly separated "
            f"(second smallest singular value only {gap:.3g} times the smallest, "
            f"expected >= {MIN_NULL_SPACE_GAP:g}): the measurements' rotations "
            f"barely determine R_X, R_Y, R_Z, and the closed form is unreliable",
            DegeneracyWarning,
            stacklevel=3,
        )
    diag = {
        "singular_values": sv.tolist(),
        "null_space_gap": gap,
        "rank_one_ratio": float(s[1] / s[0]),
    }
    return project_so3(RX / scale), project_so3(RY), project_so3(RZ), diag


def kronecker_initializer(data, **options) -> Estimate:
    """Wang et al.'s Kronecker closed form: rotations from one null vector, then translations.

    Parameters
    ----------
    data : CalibrationData
        At least :data:`MIN_MEASUREMENTS` joint measurements; the hand-eye group
        is not used.

    Returns
    -------
    Estimate
        ``method="kron"``; diagnostics as in :func:`kronecker_rotations`.

    Raises
    ------
    DegenerateMotionError
        Fewer than :data:`MIN_MEASUREMENTS` measurements, or rotations that do not
        determine the null vector or the translations.
    """
    if options:
        raise ValueError(f"Expected no options for init 'kron', got {sorted(options)}")
    t0 = time.perf_counter()
    A, B, C = data.A, data.B, data.C
    RX, RY, RZ, diag = kronecker_rotations(A[:, :3, :3], B[:, :3, :3], C[:, :3, :3])
    X, Y, Z = solve_translations(A, B, C, RX, RY, RZ)
    return Estimate(X, Y, Z, method="kron", wall_time=time.perf_counter() - t0, diagnostics=diag)


#: The ``"kron"`` entry of the initializer registry (entry point ``axbycz.initializers``).
INITIALIZER = Initializer(
    "kron",
    kronecker_initializer,
    "Kronecker-product closed form (one null vector, rank-one split) for the rotations, "
    "then linear least squares for the translations",
    "G. Wang et al., IEEE T-RO 37(4):1172-1185, 2021. https://doi.org/10.1109/TRO.2020.3043688",
    Requirements(min_measurements=MIN_MEASUREMENTS),
    auto_rank=30,  # init="auto": last, it needs the most measurements
)
