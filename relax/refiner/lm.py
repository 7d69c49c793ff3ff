r"""The hand-rolled Levenberg–Marquardt solver on right perturbations of (X, Y, Z).

It re-bases the chart at every accepted iterate, so the Jacobian is always the one at
:math:`\delta = 0` (no chart Jacobian), and takes Marquardt-damped Gauss–Newton steps with
Nielsen's damping update. It stops when the Newton decrement :math:`g^\top H^{-1} g` (the squared
length of the full Gauss–Newton step in the metric of the information :math:`H = J^\top J`)
falls below ``(1e-5)^2`` times the residual variance: for ``"ml"`` this is a step of less than
:math:`10^{-5}` standard deviations of the estimate.

References
----------
K. Madsen, H. B. Nielsen, O. Tingleff, *Methods for non-linear least squares problems*, 2nd ed.,
DTU, 2004, section 3.2 (damping update).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from .._lapack import newton_step, solve_positive
from ..se3 import exp_se3

__all__ = ["StopReason", "SolverResult", "manifold_lm"]

#: Stop when the remaining Gauss–Newton step is below this many standard errors.
_STEP_SIGMAS = 1e-5
#: Relative distance below which a damped step counts as the rejected one it follows.
_SAME_STEP = 0.1


class StopReason(enum.IntEnum):
    """Why :func:`manifold_lm` stopped: ``diagnostics["status"]`` (its value) and
    ``diagnostics["message"]`` (:attr:`message`); all but the first are convergence."""

    MAX_EVALUATIONS = 0
    SMALL_STEP = 1
    ROUNDING_STEP = 2
    DAMPING_EXHAUSTED = 3
    ROUNDING_DECREASE = 4
    LEFT_EARLY = 5

    @property
    def message(self):
        """The diagnostics' message for this reason."""
        return _MESSAGES[self]


_MESSAGES = {
    StopReason.MAX_EVALUATIONS: "maximum number of evaluations reached",
    StopReason.SMALL_STEP: "Gauss-Newton step below 1e-5 standard errors",
    StopReason.ROUNDING_STEP: "step at rounding level",
    StopReason.DAMPING_EXHAUSTED: "no decrease possible (damping exhausted)",
    StopReason.ROUNDING_DECREASE: "predicted decrease below the rounding of the cost",
    StopReason.LEFT_EARLY: "A and C noise found: their scales are estimated from here",
}


@dataclass
class SolverResult:
    """A solver's end.

    Attributes
    ----------
    Ts : ndarray, shape (3, 4, 4)
        X, Y, Z.
    info : dict
        ``nfev``, ``njev``, ``initial_cost``, ``cost``, ``status``, ``message``, ``converged``,
        ``solver`` and the solver's own entries (the result's diagnostics start from it).
    """

    Ts: np.ndarray
    info: dict


class _Normal:
    """The normal equations over the free coordinates, and the coupling, at one iterate."""

    def __init__(self, problem, raw, ix, free):
        H, g, self.cost = problem.normal_equations(raw)
        self.H, self.g = H[ix], g[free]
        self.K = problem.coupling(raw)


def manifold_lm(problem, T0, max_nfev, raw0=None):
    """Marquardt-damped Gauss–Newton on right perturbations of ``T0`` (3, 4, 4).

    Parameters
    ----------
    problem : relax.refiner.problem.Problem
        Its :attr:`~Problem.free` coordinates are fitted; with :attr:`~Problem.unit_variance` the
        weighted residuals are in standard deviations, else the variance is estimated from the
        residuals for the stop test.
    T0 : ndarray, shape (3, 4, 4)
    max_nfev : int
        Cap on residual evaluations.
    raw0 : tuple, optional
        The residuals at ``T0`` where the caller has them (not counted as an evaluation).

    Returns
    -------
    SolverResult
    """
    free = problem.free
    Ts = T0.copy()
    nfev = 0 if raw0 is not None else 1
    raw = raw0 if raw0 is not None else problem.evaluate(Ts)
    problem.reweight(Ts, raw)
    ix = np.ix_(free, free)
    eq = _Normal(problem, raw, ix, free)
    iterations, lam, nu = 0, 1e-6, 2.0
    initial_cost = eq.cost
    dof = max(len(raw[0]) * raw[0].shape[1] - int(free.sum()), 1)
    status = StopReason.MAX_EVALUATIONS
    rejected = None  # the last trial step, where it raised the cost
    while True:
        H, g, cost = eq.H, eq.g, eq.cost
        step, _ = newton_step(H, g)
        decrement = float(-g @ step)
        variance = 1.0 if problem.unit_variance else 2.0 * cost / dof
        if decrement <= _STEP_SIGMAS**2 * variance:
            status = StopReason.SMALL_STEP
            break
        if nfev >= max_nfev:
            break
        if problem.leaves_early(Ts, decrement):
            status = StopReason.LEFT_EARLY
            break
        step = _damped_step(H, g, eq.K, ix, lam)
        # A step within 10% of one that just raised the cost is taken as rejected too, without
        # its evaluation (Nielsen's damping grows from 1e-6 by 2, 4, 8, ...: its first increases
        # barely change the step; a NAO half started 5 degrees off tried the same step 3 times).
        while rejected is not None and np.linalg.norm(
            step - rejected
        ) < _SAME_STEP * np.linalg.norm(rejected):
            lam *= nu
            nu *= 2.0
            if lam > 1e12:
                break
            step = _damped_step(H, g, eq.K, ix, lam)
        if lam > 1e12:
            status = StopReason.DAMPING_EXHAUSTED
            break
        if np.max(np.abs(step)) <= 1e-15:
            status = StopReason.ROUNDING_STEP
            break
        predicted = float(-g @ step - 0.5 * step @ H @ step)
        d = np.zeros(len(free))
        d[free] = step
        trial = Ts @ exp_se3(d.reshape(-1, 6))
        raw_t = problem.evaluate(trial)
        nfev += 1
        actual = cost - problem.cost(raw_t)
        rho = actual / predicted if predicted > 0 else -1.0
        # Below the rounding of the cost a comparison of costs says nothing; the step is still
        # the Gauss-Newton one from the gradient, so it is taken, and the iteration ends.
        at_rounding = predicted <= 1e3 * np.finfo(float).eps * max(cost, 1e-300)
        rejected = step if actual < 0 and not at_rounding else None
        if rho > 0 or at_rounding:
            Ts, raw, iterations = trial, raw_t, iterations + 1
            problem.reweight(Ts, raw)  # new scales / covariances at the accepted point
            eq = _Normal(problem, raw, ix, free)
            lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
            if at_rounding:
                status = StopReason.ROUNDING_DECREASE
                decrement = float(-eq.g @ newton_step(eq.H, eq.g)[0])
                cost = eq.cost
                break
        else:
            lam *= nu
            nu *= 2.0
            if lam > 1e12:
                status = StopReason.DAMPING_EXHAUSTED
                break
    info = {
        "nfev": nfev,
        "njev": nfev,
        "iterations": iterations,
        "initial_cost": initial_cost,
        "cost": cost,
        "status": int(status),
        "message": status.message,
        "converged": status > 0,
        "decrement": decrement,
        "solver": "manifold",
    }
    return SolverResult(Ts, info)


def _damped_step(H, g, K, ix, lam):
    """The Marquardt-damped step at damping ``lam``, on the profile curvature where it applies."""
    D = np.maximum(np.diag(H), 1e-12 * max(float(np.max(np.diag(H))), 1e-300))
    damped = _curvature(H, K, ix) + lam * np.diag(D)
    step = solve_positive(damped, -g)
    if step is None:
        step = np.linalg.solve(damped, -g)
    return step


def _curvature(H, K, ix):
    """H, or the profile curvature H - K where the coupling K is mild.

    The profile step (H - K)^-1 g is used while the coupling is mild (K < H/2 in every direction):
    then it lowers the cost at the current weights too, and it is at most twice the Gauss-Newton
    step; otherwise (far from the optimum) the plain step.
    """
    if K is None:
        return H
    from scipy.linalg.lapack import dpotrf, dsyevd, dtrtri  # here: see relax._lapack

    Kf = K[ix]
    ch, info = dpotrf(H, lower=1, clean=1)
    if info != 0:  # H is not positive definite, its factor partial: the plain step
        return H
    Ci = dtrtri(ch, lower=1)[0]
    if dsyevd(Ci @ Kf @ Ci.T, compute_v=0)[0][-1] < 0.5:
        return H - Kf
    return H
