r"""Ruan's iterative refinement of Ma et al.'s correspondence-free estimate (Prob3).

The refinement linearises
:math:`X \leftarrow X\exp(\xi_X^\wedge)`, :math:`Y \leftarrow Y\exp(\xi_Y^\wedge)`,
:math:`Z \leftarrow Z\exp(\xi_Z^\wedge)` over all groups' mean equations (the 12
entries of the top of :math:`L - R`) and covariance equations (the 36 entries of
:math:`\mathrm{Ad}_{U^{-1}}\Sigma_P\mathrm{Ad}_{U^{-1}}^\top - \Sigma_Q`), and
takes Gauss–Newton steps :math:`\xi = \arg\min \|J\xi + r\|` until the step is
below ``tol``.

Each group's equations are those of :mod:`baselines.held_still` (its ``GroupStats``); the
deviations from the source code (ruansp/axbycz_calibration) are listed in :mod:`baselines.ma2018`.
"""

from __future__ import annotations

import numpy as np

from relax.residuals import frobenius_residuals
from relax.se3 import adjoint, exp_se3, inverse_transform
from relax.so3 import hat

__all__ = ["ruan_refinement"]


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
