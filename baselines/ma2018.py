r"""Correspondence-free calibration from held-still groups.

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

**Prob1** takes Z from the A-fixed group, X from the C-fixed group and Y from
either group's mean equation
(:math:`Y = A X M_B Z^{-1} M_C^{-1}` or :math:`Y = M_A X M_B Z^{-1} C^{-1}`);
**Prob2** takes Y from a third, B-fixed group's covariance instead. Among the
candidates, the triple that best satisfies the groups' mean equations
(rotation angle plus ``translation_weight`` times translation distance, summed
over the groups) is returned. Noise-free, the recovery is exact up to the
conditioning of the eigenvectors (distinct eigenvalues of each rotation
covariance are needed, and a full-rank one).

**Ruan's iterative refinement** (``refine_iterative=True``) linearises
:math:`X \leftarrow X\exp(\xi_X^\wedge)`, :math:`Y \leftarrow Y\exp(\xi_Y^\wedge)`,
:math:`Z \leftarrow Z\exp(\xi_Z^\wedge)` over all groups' mean equations (the 12
entries of the top of :math:`L - R`) and covariance equations (the 36 entries of
:math:`\mathrm{Ad}_{U^{-1}}\Sigma_P\mathrm{Ad}_{U^{-1}}^\top - \Sigma_Q`), and
takes Gauss–Newton steps :math:`\xi = \arg\min \|J\xi + r\|` until the step is
below ``tol``.

Differences from the source code (ruansp/axbycz_calibration), all documented
options: several still poses per kind are used together (their covariance
equations are summed, weighted by group size, and every group's mean equation
enters the candidate cost, not only the first group's); the held-still
transform of a group is the mean of its rows (they jitter on real data); the
translation is the least-squares solution of the off-diagonal block rather than
the entries of one product; the Y candidates of Prob1 include the SE(3) mean of
the groups' Y; the refinement's C-fixed mean equation is written
:math:`M_A X M_B = Y C Z` (the source rearranges it as
:math:`C Z M_B^{-1} = Y^{-1} M_A X`, which has the same solutions); and the
refinement halves a step that would increase its cost. The source passes the
arrays to ``axbyczProb1(A1, B1, C1, A2, B2, C2)`` with the A-fixed group first
and the C-fixed group second, which is this module's ``"A"`` and ``"C"``
groups with the same A, B, C; the NAO mapping is in :func:`relax.io.load_nao`.

References
----------
Q. Ma, Z. Goh, S. Ruan, G. S. Chirikjian, "Probabilistic approaches to the
AXB=YCZ calibration problem in multi-robot systems", Autonomous Robots 42,
2018, 1497–1520. https://doi.org/10.1007/s10514-018-9744-8

M. K. Ackerman, G. S. Chirikjian, "A probabilistic solution to the AX=XB
problem: sensor calibration without correspondence", Geometric Science of
Information, LNCS 8085, 2013. https://doi.org/10.1007/978-3-642-40020-9_77
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from relax.errors import DegenerateMotionError
from relax.estimate import Estimate
from relax.registry import Initializer, Requirements
from relax.residuals import frobenius_residuals
from relax.se3 import adjoint, exp_se3, inverse_transform, make_transform
from relax.se3_mean import inverse_covariance, se3_mean_covariance
from relax.so3 import hat, rotation_angle

__all__ = [
    "prob1_initializer",
    "prob2_initializer",
    "ruan_refinement",
    "batch_candidates",
    "group_statistics",
    "SIGN_MATRICES",
    "PROB1",
    "PROB2",
    "PROB3",
    "prob3_initializer",
]

#: The eight diagonal sign matrices diag(±1, ±1, ±1) of the eigenvector ambiguity.
SIGN_MATRICES = np.array(
    [np.diag([a, b, c]) for a in (1, -1) for b in (1, -1) for c in (1, -1)], dtype=float
)

_REFERENCE = "Ma et al., Autonomous Robots 42, 2018, https://doi.org/10.1007/s10514-018-9744-8"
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


def _mean_equation_cost(stats, X, Y, Z, translation_weight):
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


def _estimate(data, method, X, Y, Z, diag, t0, refine_iterative, refine_options, stats_all):
    est = Estimate(X, Y, Z, method, time.perf_counter() - t0, diag)
    if not refine_iterative:
        return est
    t1 = time.perf_counter()
    (X, Y, Z), info = ruan_refinement(stats_all, X, Y, Z, **(refine_options or {}))
    return Estimate(
        X,
        Y,
        Z,
        method + "+ruan",
        time.perf_counter() - t1,
        {**diag, "refinement": info},
        initial=est,
    )


def prob1_initializer(
    data,
    groups_A=None,
    groups_C=None,
    translation_weight=1.5,
    noise=None,
    refine_iterative=False,
    refine_options=None,
) -> Estimate:
    r"""Ma et al.'s Prob1: Z from the A-fixed group, X from the C-fixed group, Y from the means.

    Parameters
    ----------
    data : CalibrationData
        Needs the A-fixed (hand-eye, ``A_he, B_he, C_he``) and the C-fixed
        (``A_fc, B_fc, C_fc``) groups; the joint measurements are not used, and
        the pairing of the rows within each group does not matter.
    groups_A, groups_C : sequence of int, optional
        Still poses to use (default all; the source uses the first of each).
    translation_weight : float
        Weight [1/m] of the translation distance against the rotation angle
        [rad] in the candidate cost (the source's 1.5).
    noise : NoiseModel, optional
        Known noise, subtracted from the covariances (:func:`group_statistics`).
    refine_iterative : bool
        Follow with :func:`ruan_refinement` over all used groups.
    refine_options : dict, optional
        Passed to :func:`ruan_refinement` (``max_iter``, ``tol``, ``covariance_weight``).

    Returns
    -------
    Estimate
        ``method`` "prob1" (or "prob1+ruan", whose ``initial`` is Prob1's);
        diagnostics: candidate costs, eigenvalues, chosen signs.

    Raises
    ------
    ValueError
        Missing groups; DegenerateMotionError when a stream's rotations do not
        spread about three axes.
    """
    t0 = time.perf_counter()
    PROB1.check(data)
    sa = group_statistics(data, "A", groups_A, noise)
    sc = group_statistics(data, "C", groups_C, noise)
    Zc, zinfo = batch_candidates(sa, "C stream of the A-fixed group")
    Xc, xinfo = batch_candidates(sc, "A stream of the C-fixed group")
    # Y from each group's mean equation, for every (X, Z) pair: shape (4 X, 4 Z, k, 4, 4).
    X_, Z_ = Xc[:, None], Zc[None, :]
    Ys = []
    for s in sa:  # Y = A X M_B Z^-1 M_C^-1
        A, B, C = s.mean_eq
        Ys.append(A @ X_ @ B @ inverse_transform(Z_) @ inverse_transform(C))
    for s in sc:  # Y = M_A X M_B Z^-1 C^-1
        A, B, C = s.mean_eq
        Ys.append(A @ X_ @ B @ inverse_transform(Z_) @ inverse_transform(C))
    Ys = np.stack(Ys, axis=2)
    if Ys.shape[2] > 1:
        means = np.stack(
            [
                se3_mean_covariance(Ys[i, j], validate=False)[0]
                for i in range(Ys.shape[0])
                for j in range(Ys.shape[1])
            ]
        ).reshape(Ys.shape[:2] + (1, 4, 4))
        Ys = np.concatenate([Ys, means], axis=2)
    cost = _mean_equation_cost(sa + sc, X_[:, :, None], Ys, Z_[:, :, None], translation_weight)
    i, j, k = np.unravel_index(np.argmin(cost), cost.shape)
    diag = {
        "reference": _REFERENCE,
        "groups_A": [s.group for s in sa],
        "groups_C": [s.group for s in sc],
        "candidate_costs": np.sort(cost.ravel()).tolist(),
        "Z_candidates": zinfo,
        "X_candidates": xinfo,
        "chosen": {"X": int(i), "Z": int(j), "Y_from": int(k)},
    }
    return _estimate(
        data,
        "prob1",
        Xc[i],
        Ys[i, j, k],
        Zc[j],
        diag,
        t0,
        refine_iterative,
        refine_options,
        sa + sc,
    )


def prob2_initializer(
    data,
    groups_A=None,
    groups_C=None,
    groups_B=None,
    translation_weight=1.8,
    noise=None,
    refine_iterative=False,
    refine_options=None,
) -> Estimate:
    r"""Ma et al.'s Prob2: Z, X and Y each from the covariances of its own held-still group.

    As :func:`prob1_initializer`, with a third, B-fixed group (``A_fb, B_fb,
    C_fb``) giving Y through :math:`A_i^{-1} Y = (X B Z^{-1}) C_i^{-1}`; the
    4 x 4 x 4 candidate triples are ranked by the three groups' mean equations
    (the source's weight 1.8). The refinement, when asked for, also uses the
    B-fixed groups' equations.

    Returns
    -------
    Estimate
        ``method`` "prob2" (or "prob2+ruan").
    """
    t0 = time.perf_counter()
    PROB2.check(data)
    sa = group_statistics(data, "A", groups_A, noise)
    sc = group_statistics(data, "C", groups_C, noise)
    sb = group_statistics(data, "B", groups_B, noise)
    Zc, zinfo = batch_candidates(sa, "C stream of the A-fixed group")
    Xc, xinfo = batch_candidates(sc, "A stream of the C-fixed group")
    Yc, yinfo = batch_candidates(sb, "inverted A stream of the B-fixed group")
    cost = _mean_equation_cost(
        sa + sc + sb, Xc[:, None, None], Yc[None, :, None], Zc[None, None, :], translation_weight
    )
    i, j, k = np.unravel_index(np.argmin(cost), cost.shape)
    diag = {
        "reference": _REFERENCE,
        "groups_A": [s.group for s in sa],
        "groups_C": [s.group for s in sc],
        "groups_B": [s.group for s in sb],
        "candidate_costs": np.sort(cost.ravel()).tolist(),
        "Z_candidates": zinfo,
        "X_candidates": xinfo,
        "Y_candidates": yinfo,
        "chosen": {"X": int(i), "Y": int(j), "Z": int(k)},
    }
    return _estimate(
        data, "prob2", Xc[i], Yc[j], Zc[k], diag, t0, refine_iterative, refine_options, sa + sc + sb
    )


# --- Ruan's iterative refinement --------------------------------------------------------


#: Correspondence-free: the joint measurements are not used, only the held-still groups.
PROB1 = Initializer(
    "prob1",
    prob1_initializer,
    "Correspondence-free: SE(3) means and covariances of an A-fixed and a C-fixed group",
    "Q. Ma et al., Autonomous Robots 42, 2018. https://doi.org/10.1007/s10514-018-9744-8",
    Requirements(min_measurements=0, held_still=("A", "C")),
)


def prob3_initializer(data, groups_A=None, groups_C=None, noise=None, refine_options=None):
    r"""Ma et al.'s Prob3: Prob1's estimate refined over the groups' mean and covariance equations.

    The paper's Prob3 (``axbyczProb3.m`` in ruansp/axbycz_calibration) linearises
    :math:`X \leftarrow X\exp(\xi_X^\wedge)` (and Y, Z) in the A-fixed group's
    :math:`M_A X M_B = Y M_C Z`, :math:`\Sigma_B = R_Z^\top \Sigma_C R_Z`-type
    equations and the C-fixed group's, and iterates Gauss–Newton steps from
    Prob1's answer: :func:`prob1_initializer` with ``refine_iterative=True``
    (:func:`ruan_refinement`; its deviations from the source are in the module
    docstring). The source stops at a step below ``1e-5`` (500 iterations at
    most); here the default ``tol`` is ``1e-10``, so the answer is the
    equations' least-squares point to rounding error.

    Parameters
    ----------
    data : CalibrationData
        The A-fixed and C-fixed groups (as Prob1).
    groups_A, groups_C, noise
        As for :func:`prob1_initializer`.
    refine_options : dict, optional
        ``max_iter``, ``tol``, ``covariance_weight`` of :func:`ruan_refinement`.

    Returns
    -------
    Estimate
        ``method="prob3"``.
    """
    est = prob1_initializer(
        data,
        groups_A,
        groups_C,
        noise=noise,
        refine_iterative=True,
        refine_options=refine_options,
    )
    # One answer of one method: the time is Prob1's and the refinement's together.
    return est.with_(method="prob3", wall_time=est.wall_time + est.initial.wall_time, initial=None)


PROB3 = Initializer(
    "prob3",
    prob3_initializer,
    "Correspondence-free: prob1 refined by Gauss-Newton over the groups' mean and covariance "
    "equations",
    "Q. Ma et al., Autonomous Robots 42, 2018. https://doi.org/10.1007/s10514-018-9744-8",
    Requirements(min_measurements=0, held_still=("A", "C")),
)
PROB2 = Initializer(
    "prob2",
    prob2_initializer,
    "Correspondence-free: as prob1 with a third, B-fixed group",
    "Q. Ma et al., Autonomous Robots 42, 2018. https://doi.org/10.1007/s10514-018-9744-8",
    Requirements(min_measurements=0, held_still=("A", "C", "B")),
)


def _ad_generators():
    """ad(e_k) for the six tangent basis vectors, (omega, v) order: ad_xi = [[w^, 0], [v^, w^]]."""
    E = np.zeros((6, 6, 6))
    H = hat(np.eye(3))
    E[:3, :3, :3] = H
    E[:3, 3:, 3:] = H
    E[3:, 3:, :3] = H
    return E


_AD = _ad_generators()
_UNKNOWN = {"A": 2, "C": 0, "B": 1}  # which of (X, Y, Z) a group's covariance equation determines


def _covariance_residual(s, U):
    r"""Residual of the covariance equation, (36,), and its Jacobian, (36, 6).

    The residual holds the entries of
    :math:`\mathrm{Ad}_{U^{-1}}\Sigma_P\mathrm{Ad}_{U^{-1}}^\top - \Sigma_Q`.

    With :math:`U \leftarrow U\exp(\xi^\wedge)`, :math:`\mathrm{Ad}_{U^{-1}} \leftarrow
    (I - \mathrm{ad}_\xi)\mathrm{Ad}_{U^{-1}}`, so the derivative along
    :math:`e_k` is :math:`-(\mathrm{ad}_{e_k} S + S\,\mathrm{ad}_{e_k}^\top)`.
    """
    Ad = adjoint(inverse_transform(U))
    S = Ad @ s.SP @ Ad.T
    dS = -(_AD @ S + S @ np.swapaxes(_AD, 1, 2))  # (6, 6, 6)
    return (S - s.SQ).ravel(), dS.reshape(6, 36).T


def _stacked(stats, Ts, covariance_weight):
    X, Y, Z = Ts
    rs, Js = [], []
    for s in stats:
        A, B, C = s.mean_eq
        r, J = frobenius_residuals(A[None], B[None], C[None], X, Y, Z)
        rs.append(r[0])
        Js.append(J[0])
        rc, Jc = _covariance_residual(s, Ts[_UNKNOWN[s.kind]])
        J18 = np.zeros((36, 18))
        u = _UNKNOWN[s.kind]
        J18[:, 6 * u : 6 * u + 6] = Jc
        rs.append(covariance_weight * rc)
        Js.append(covariance_weight * J18)
    return np.concatenate(rs), np.concatenate(Js)


def ruan_refinement(stats, X, Y, Z, max_iter=100, tol=1e-10, covariance_weight=1.0):
    r"""Ruan's iterative refinement of (X, Y, Z) over the mean and covariance equations.

    Parameters
    ----------
    stats : list of GroupStats
        From :func:`group_statistics`, any mix of kinds (the source uses A- and
        C-fixed groups; B-fixed groups add their equations the same way).
    X, Y, Z : ndarray, shape (4, 4)
        Starting estimate (for example Prob1's).
    max_iter : int
    tol : float
        Stop when the Gauss–Newton step's norm falls below ``tol``.
    covariance_weight : float
        Factor on the covariance equations' residuals (1: as in the source).

    Returns
    -------
    (X, Y, Z) : tuple of ndarray (4, 4)
    info : dict
        ``iterations``, ``cost`` (half the squared residual norm, per
        iteration), ``step_norm``, ``converged``, ``rank`` of the stacked Jacobian.
    """
    Ts = [np.asarray(T, dtype=float) for T in (X, Y, Z)]
    r, J = _stacked(stats, Ts, covariance_weight)
    costs, steps = [0.5 * float(r @ r)], []
    converged = False
    rank = None
    for _ in range(max_iter):
        xi, _, rank, _ = np.linalg.lstsq(J, -r, rcond=None)
        step = 1.0
        while True:  # halve a step that would increase the cost (Gauss–Newton overshoot)
            trial = [T @ exp_se3(step * xi[6 * k : 6 * k + 6]) for k, T in enumerate(Ts)]
            r2, J2 = _stacked(stats, trial, covariance_weight)
            if 0.5 * r2 @ r2 <= costs[-1] or step < 1e-6:
                break
            step *= 0.5
        if 0.5 * r2 @ r2 > costs[-1]:
            break  # no decrease along the Gauss–Newton direction: at a minimum to rounding error
        Ts, r, J = trial, r2, J2
        costs.append(0.5 * float(r @ r))
        steps.append(float(step * np.linalg.norm(xi)))
        if steps[-1] < tol:
            converged = True
            break
    info = {
        "iterations": len(steps),
        "cost": costs,
        "step_norm": steps,
        "converged": converged,
        "rank": int(rank) if rank is not None else None,
    }
    return tuple(Ts), info
