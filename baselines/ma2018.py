r"""Ma et al.'s correspondence-free Prob1, Prob2 and Prob3, from held-still groups.

All three rest on the equation :math:`P_i U = W Q_i` of each held-still group, solved through the
streams' SE(3) means and covariances (:mod:`baselines.held_still`, which derives the four
candidates of U); Prob3 follows Prob1 with Ruan's refinement (:mod:`baselines.ruan`).

**Prob1** takes Z from the A-fixed group, X from the C-fixed group and Y from
either group's mean equation
(:math:`Y = A X M_B Z^{-1} M_C^{-1}` or :math:`Y = M_A X M_B Z^{-1} C^{-1}`);
**Prob2** takes Y from a third, B-fixed group's covariance instead. Among the
candidates, the triple that best satisfies the groups' mean equations
(rotation angle plus ``translation_weight`` times translation distance, summed
over the groups) is returned. Noise-free, the recovery is exact up to the
conditioning of the eigenvectors (distinct eigenvalues of each rotation
covariance are needed, and a full-rank one).

Prob1 and Prob2 take ``refine_iterative=True`` to follow with Ruan's refinement.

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

The correspondence-free idea for AX = XB they build on (Ackerman and Chirikjian 2013) is cited
in :mod:`baselines.held_still`.
"""

from __future__ import annotations

import time

import numpy as np

from relax.estimate import Estimate
from relax.registry import Initializer, Requirements
from relax.se3 import inverse_transform
from relax.se3_mean import se3_mean_covariance

from .held_still import SIGN_MATRICES, batch_candidates, group_statistics, mean_equation_cost

# _covariance_residual: re-exported where the kernel's tests have always imported it.
from .ruan import _covariance_residual, ruan_refinement  # noqa: F401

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


_REFERENCE = "Ma et al., Autonomous Robots 42, 2018, https://doi.org/10.1007/s10514-018-9744-8"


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
    cost = mean_equation_cost(sa + sc, X_[:, :, None], Ys, Z_[:, :, None], translation_weight)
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
    cost = mean_equation_cost(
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
