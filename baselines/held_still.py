r"""Correspondence-free machinery: the equation of a held-still group and its candidates.

The shared part of Ma et al.'s Prob1, Prob2 and Prob3 (:mod:`baselines.ma2018`) and of Ruan's
refinement (:mod:`baselines.ruan`).
Ma et al.'s closed forms Prob1 and Prob2, and Ruan's iterative refinement.

Each held-still group turns :math:`A X B = Y C Z` into an equation of the form
:math:`P_i U = W Q_i` between two *streams* of measurements whose pairing need
not be known, since it is solved through the streams' SE(3) means
:math:`M` and covariances :math:`\Sigma` (:mod:`relax.se3_mean`):

.. math::

    M_P U = W M_Q, \qquad
    \Sigma_Q = \mathrm{Ad}_{U^{-1}} \Sigma_P \mathrm{Ad}_{U^{-1}}^\top .

======================  ===============================  =========  =======================
group                   equation                         unknown U  W
======================  ===============================  =========  =======================
A fixed (``"A"``)       :math:`C_i Z = W B_i`            Z          :math:`Y^{-1} A X`
C fixed (``"C"``)       :math:`A_i X = W B_i^{-1}`       X          :math:`Y C Z`
B fixed (``"B"``)       :math:`A_i^{-1} Y = W C_i^{-1}`  Y          :math:`X B Z^{-1}`
======================  ===============================  =========  =======================

With the right-perturbation covariance in the ``(omega, v)`` order and
:math:`U = (R, t)`, the rotation block gives
:math:`\Sigma_Q^{\omega\omega} = R^\top \Sigma_P^{\omega\omega} R`, so with the
eigen-decompositions :math:`\Sigma_P^{\omega\omega} = V_P \Lambda V_P^\top`,
:math:`\Sigma_Q^{\omega\omega} = V_Q \Lambda V_Q^\top`,

.. math::

    R = V_P\, Q\, V_Q^\top, \qquad Q \in \{\mathrm{diag}(\pm1, \pm1, \pm1)\},

eight sign candidates of which the four with :math:`\det R = +1` are kept; the
off-diagonal block gives the translation,
:math:`\Sigma_P^{\omega\omega}\, t^\wedge = R\,\Sigma_Q^{\omega v} R^\top - \Sigma_P^{\omega v}`
(solved for :math:`t` in least squares).

References
----------
Ma et al. 2018, as in :mod:`baselines.ma2018`; the correspondence-free idea for AX = XB:

M. K. Ackerman, G. S. Chirikjian, "A probabilistic solution to the AX=XB
problem: sensor calibration without correspondence", Geometric Science of
Information, LNCS 8085, 2013. https://doi.org/10.1007/978-3-642-40020-9_77
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from relax.errors import DegenerateMotionError
from relax.se3 import inverse_transform, make_transform
from relax.se3_mean import inverse_covariance, se3_mean_covariance
from relax.so3 import hat, rotation_angle

__all__ = [
    "GroupStats",
    "SIGN_MATRICES",
    "batch_candidates",
    "group_statistics",
    "mean_equation_cost",
]

#: The eight diagonal sign matrices diag(±1, ±1, ±1) of the eigenvector ambiguity.
SIGN_MATRICES = np.array(
    [np.diag([a, b, c]) for a in (1, -1) for b in (1, -1) for c in (1, -1)], dtype=float
)

#: Smallest accepted ratio of the smallest to the largest eigenvalue of a rotation covariance.
_RANK_TOL = 1e-10


@dataclass(frozen=True)
class GroupStats:
    """Means and covariances of one still pose: held-still mean ``H`` and the streams P, Q.

    The group's equation is ``P_i U = W Q_i`` (module docstring); ``mean_eq``
    holds the mean equation as ``(A, B, C)`` with ``A X B = Y C Z``.
    """

    kind: str
    group: int
    n: int
    H: np.ndarray
    MP: np.ndarray
    SP: np.ndarray
    MQ: np.ndarray
    SQ: np.ndarray
    mean_eq: tuple


def _noise_cov(pair):
    return np.zeros((6, 6)) if pair is None else np.diag(np.repeat(np.square(pair), 3))


def group_statistics(data, kind, groups=None, noise=None):
    r"""Means and covariances of the streams of each still pose of one kind.

    Parameters
    ----------
    data : CalibrationData
    kind : {"A", "B", "C"}
        Which measurement is held still.
    groups : sequence of int, optional
        Still-pose ids to use; default all.
    noise : NoiseModel, optional
        Known measurement noise, subtracted from the measured covariances (the
        source's ``opt`` switch): with :math:`T_i = \bar T_i \exp(n_i)` the
        covariance of a stream grows by that of :math:`n_i` to first order.

    Returns
    -------
    list of GroupStats
    """
    out = []
    for g, A, B, C in data.held_still(kind):
        if groups is not None and g not in groups:
            continue
        stats = {m: se3_mean_covariance(T, validate=False) for m, T in zip("ABC", (A, B, C))}
        if noise is not None:
            for m in "ABC":
                M, S = stats[m]
                stats[m] = (M, S - _noise_cov(getattr(noise, m)))
        (MA, SA), (MB, SB), (MC, SC) = stats["A"], stats["B"], stats["C"]
        if kind == "A":  # C_i Z = (Y^-1 A X) B_i
            gs = GroupStats(kind, g, len(A), MA, MC, SC, MB, SB, (MA, MB, MC))
        elif kind == "C":  # A_i X = (Y C Z) B_i^-1
            gs = GroupStats(
                kind,
                g,
                len(A),
                MC,
                MA,
                SA,
                inverse_transform(MB),
                inverse_covariance(MB, SB),
                (MA, MB, MC),
            )
        else:  # A_i^-1 Y = (X B Z^-1) C_i^-1
            gs = GroupStats(
                kind,
                g,
                len(A),
                MB,
                inverse_transform(MA),
                inverse_covariance(MA, SA),
                inverse_transform(MC),
                inverse_covariance(MC, SC),
                (MA, MB, MC),
            )
        out.append(gs)
    if groups is not None and len(out) != len(set(groups)):
        have = [g for g, *_ in data.held_still(kind)]
        raise ValueError(
            f"Expected `groups` of the {kind}-fixed group among {have}, got {list(groups)}"
        )
    return out


def _check_spread(S, what):
    lam = np.linalg.eigvalsh(S[:3, :3])
    if not lam[-1] > 0 or lam[0] < _RANK_TOL * lam[-1]:
        raise DegenerateMotionError(
            f"Expected the rotations of the {what} to spread about three axes "
            f"(a full-rank rotation covariance), got eigenvalues {lam.tolist()}; "
            f"the correspondence-free solution needs them"
        )
    return lam


def batch_candidates(stats, what="group"):
    r"""The four proper candidates U of :math:`P_i U = W Q_i` from the pooled covariances.

    Parameters
    ----------
    stats : list of GroupStats
        One or more still poses of the same kind; their covariance equations
        are summed, weighted by group size (each holds with the same U).
    what : str
        Used in error messages.

    Returns
    -------
    U : ndarray, shape (4, 4, 4)
        Candidates with :math:`\det R = +1` (four of the eight sign matrices).
    info : dict
        Eigenvalues of the pooled rotation covariances and the signs kept.
    """
    w = np.array([s.n for s in stats], dtype=float)
    SP = np.einsum("g,gij->ij", w, np.stack([s.SP for s in stats])) / w.sum()
    SQ = np.einsum("g,gij->ij", w, np.stack([s.SQ for s in stats])) / w.sum()
    lamP = _check_spread(SP, what)
    lamQ = np.linalg.eigvalsh(SQ[:3, :3])
    VP = np.linalg.eigh(SP[:3, :3])[1]
    VQ = np.linalg.eigh(SQ[:3, :3])[1]
    R = VP @ SIGN_MATRICES @ VQ.T  # (8, 3, 3)
    keep = np.linalg.det(R) > 0
    R = R[keep]
    # Sigma_P^ww t^ = R Sigma_Q^wv R^T - Sigma_P^wv, least squares in t (9 equations, 3 unknowns).
    K = R @ SQ[:3, 3:] @ np.swapaxes(R, 1, 2) - SP[:3, 3:]
    G = (SP[:3, :3] @ hat(np.eye(3))).reshape(3, 9).T  # column k: vec(Sigma_P^ww e_k^)
    t = np.linalg.lstsq(G, K.reshape(len(R), 9).T, rcond=None)[0].T
    info = {
        "eigenvalues_P": lamP.tolist(),
        "eigenvalues_Q": lamQ.tolist(),
        "signs": [np.diag(S).tolist() for S in SIGN_MATRICES[keep]],
    }
    return make_transform(R, t), info


def mean_equation_cost(stats, X, Y, Z, translation_weight):
    """Sum over groups of angle + weight * distance between ``A X B`` and ``Y C Z``.

    Broadcast over candidates.
    """
    cost = 0.0
    for s in stats:
        A, B, C = s.mean_eq
        L = A @ X @ B
        R = Y @ C @ Z
        D = inverse_transform(R) @ L
        cost = (
            cost
            + rotation_angle(D[..., :3, :3])
            + translation_weight * np.linalg.norm(L[..., :3, 3] - R[..., :3, 3], axis=-1)
        )
    return cost
