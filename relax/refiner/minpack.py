"""The reference solver: MINPACK's Levenberg–Marquardt (:func:`scipy.optimize.least_squares`).

It works in a chart at the start with the chart Jacobian, at a fixed weighting per pass; where the
weighting moves with the iterate (estimated scales, A and C noise) it is re-weighted between
passes until the cost settles. The manifold solver (:mod:`relax.refiner.lm`) reaches the same
optimum (``tests/unit/relax/test_refine.py``).
"""

from __future__ import annotations

import numpy as np

from ..se3 import exp_se3, jac_right_inv_se3
from .lm import SolverResult

__all__ = ["minpack_lm"]

_TOL = 1e-12


def _lm_on_se3(residual, T0, free, max_nfev):
    """Minimise ``|residual(Ts)|^2`` over right perturbations of ``T0`` (3, 4, 4) with MINPACK.

    ``residual(Ts) -> (r (m,), J (m, 18))``; ``free`` masks the 18 coordinates.
    """
    cache = {}

    def evaluate(x):
        key = x.tobytes()
        if key not in cache:
            d = np.zeros(18)
            d[free] = x
            d = d.reshape(3, 6)
            Ts = T0 @ exp_se3(d)
            r, J = residual(Ts)
            # chart: d/dd of T0 exp(d) in the right perturbation
            Jr = np.linalg.inv(jac_right_inv_se3(d))
            J = np.einsum("mkj,kji->mki", J.reshape(len(r), 3, 6), Jr).reshape(len(r), 18)
            cache.clear()
            cache[key] = (r, J[:, free], Ts)
        return cache[key]

    from scipy.optimize import least_squares  # ~0.6 s to import: only where this solver runs

    x0 = np.zeros(int(free.sum()))
    sol = least_squares(
        lambda x: evaluate(x)[0],
        x0,
        jac=lambda x: evaluate(x)[1],
        method="lm",
        xtol=_TOL,
        ftol=_TOL,
        gtol=_TOL,
        max_nfev=max_nfev,
    )
    r0 = evaluate(x0)[0]
    Ts = evaluate(sol.x)[2]
    info = {
        "nfev": int(sol.nfev),
        "njev": int(sol.njev) if sol.njev is not None else None,
        "initial_cost": float(0.5 * r0 @ r0),
        "cost": float(sol.cost),
        "status": int(sol.status),
        "message": sol.message,
        "converged": bool(sol.status > 0),
        "solver": "scipy",
    }
    return SolverResult(Ts, info)


def minpack_lm(problem, T0, max_nfev, max_outer=20, rtol=1e-10):
    """MINPACK LM at fixed weighting, re-weighted between passes until the cost settles.

    Parameters
    ----------
    problem : relax.refiner.problem.Problem
    T0 : ndarray, shape (3, 4, 4)
    max_nfev : int
        Cap on residual evaluations per pass.
    max_outer : int
        Cap on passes.
    rtol : float
        The passes end when a pass lowers the cost by less than this fraction.

    Returns
    -------
    SolverResult
        ``info["nfev"]`` over all passes, ``info["outer_iterations"]`` the passes.
    """
    infos, Ts = [], T0

    def residual(T):
        return problem.weigh(problem.evaluate(T))

    for _ in range(max_outer):
        problem.reweight(Ts, problem.evaluate(Ts))
        result = _lm_on_se3(residual, Ts, problem.free, max_nfev)
        Ts, info = result.Ts, result.info
        infos.append(info)
        if problem.fixed_weighting:
            break
        if abs(info["initial_cost"] - info["cost"]) <= rtol * max(info["cost"], 1e-300):
            break
    problem.reweight(Ts, problem.evaluate(Ts))
    info = dict(infos[-1])
    info["nfev"] = sum(i["nfev"] for i in infos)
    info["initial_cost"] = infos[0]["initial_cost"]
    info["outer_iterations"] = len(infos)
    return SolverResult(Ts, info)
