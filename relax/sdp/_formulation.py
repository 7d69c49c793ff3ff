"""The base of the cvxpy formulations (:mod:`relax.sdp.formulate`, :mod:`relax.sdp.se3_relax`)."""

from __future__ import annotations

import time

import numpy as np


class Formulation:
    """Common part: ``problem``, ``solve``, ``round``, ``certify``, ``update``.

    Attributes
    ----------
    problem : cvxpy.Problem
        DPP-compliant; its data are :attr:`parameters`.
    V : cvxpy.Expression
        The lifted (moment) matrix.
    n : int
        Measurements of the data set last set.
    """

    relaxation = ""

    def _build(self, objective, constraints):
        import cvxpy as cp

        self.problem = cp.Problem(cp.Minimize(objective), constraints)
        if not self.problem.is_dpp():  # pragma: no cover - a construction error
            raise RuntimeError(f"{self.relaxation} formulation is not DPP")

    def solve(self, solver="CLARABEL", **options):
        """Solve the problem; returns a dict with ``bound``, ``status``, ``time_s``.

        ``bound`` is the solver's optimal value (a lower bound of the relaxed cost only to the
        solver's tolerance); :meth:`certify` recomputes a bound that does not rest on it.
        """
        t0 = time.perf_counter()
        value = self.problem.solve(solver=solver, **options)
        self.solution = {
            "bound": float(value),
            "status": self.problem.status,
            "solver": solver,
            "time_s": time.perf_counter() - t0,
        }
        return self.solution

    def moment_matrix(self):
        """The solved lifted matrix, ndarray (d, d)."""
        return np.asarray(self.V.value, float)
