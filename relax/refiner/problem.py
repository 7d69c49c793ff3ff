r"""The interface between a least-squares problem over (X, Y, Z) and the solvers.

The solvers (:func:`relax.refiner.lm.manifold_lm`, :func:`relax.refiner.minpack.minpack_lm`)
are written against :class:`Problem` only, as emcee's samplers are against its ``Move``: a
problem says what its residuals are at an iterate, how they are weighted there, and how the
weighting moves between iterates. The parameters are right perturbations
:math:`X \leftarrow X\exp(\delta_X^\wedge)` (likewise Y, Z), 18 coordinates ordered
``(rotation, translation)`` of X, then of Y, then of Z.

A new problem implements :meth:`Problem.evaluate` and :meth:`Problem.weigh`; the normal
equations and the cost then follow from the weighted residuals. Problems whose weighting depends
on the iterate (estimated noise scales) also override :meth:`Problem.reweight`,
:attr:`Problem.fixed_weighting` and, where forming the normal equations directly is cheaper,
:meth:`Problem.normal_equations` and :meth:`Problem.cost`.
"""

from __future__ import annotations

import abc

import numpy as np

__all__ = ["Problem", "ALL_COORDINATES"]

#: All 18 coordinates of (X, Y, Z) free.
ALL_COORDINATES = np.ones(18, bool)
ALL_COORDINATES.flags.writeable = False


class Problem(abc.ABC):
    """A (weighted) least-squares problem over right perturbations of (X, Y, Z) in SE(3)^3.

    ``raw`` below is whatever :meth:`evaluate` returns: its first two entries are the residuals
    ``r`` (n, k) and their Jacobian ``J`` (n, k, 18) in the 18 coordinates, before weighting.
    """

    #: Whether the weighted residuals are in standard deviations (the solvers' stop test then
    #: takes the residual variance as one instead of estimating it).
    unit_variance = False

    @property
    def free(self):
        """The coordinates fitted, ndarray of bool, shape (18,) (default: all)."""
        return ALL_COORDINATES

    @property
    def fixed_weighting(self):
        """Whether the weighting is the same at every iterate (then one MINPACK pass suffices)."""
        return True

    @abc.abstractmethod
    def evaluate(self, Ts):
        """Raw residuals and their Jacobian at ``Ts``, ndarray (3, 4, 4) (one evaluation)."""

    @abc.abstractmethod
    def weigh(self, raw, jacobian=True):
        """Weighted residuals (m,) and Jacobian (m, 18) (None unless ``jacobian``) at the current
        weighting, for :meth:`evaluate`'s ``raw``."""

    def reweight(self, Ts, raw):  # noqa: B027 (optional: a fixed weighting needs nothing here)
        """Set the weighting at an accepted iterate ``Ts`` with residuals ``raw`` (default: the
        weighting is fixed)."""

    def normal_equations(self, raw):
        r"""Gauss–Newton information (18, 18), gradient (18,) and cost at the current weighting:
        :math:`J_w^\top J_w`, :math:`J_w^\top r_w`, :math:`\tfrac12 |r_w|^2`."""
        r, J = self.weigh(raw)
        return J.T @ J, J.T @ r, 0.5 * float(r @ r)

    def cost(self, raw):
        """Half the squared weighted residual at the current weighting."""
        r = self.weigh(raw, jacobian=False)[0]
        return 0.5 * float(r @ r)

    def coupling(self, raw):
        """How parameters estimated beside X, Y, Z (noise scales) curve the objective in X, Y, Z:
        the correction K (18, 18) of the profile Hessian ``H - K`` at the current weighting, or
        None (default) where there is none."""
        return None

    def leaves_early(self, Ts, decrement):
        """Whether the solver should stop at ``Ts`` before its stop rule, the remaining squared
        Gauss–Newton step being ``decrement`` (default: never)."""
        return False

    def complete(self, Ts):
        """The estimate (3, 4, 4) from the solver's end ``Ts`` (default: ``Ts`` itself)."""
        return Ts

    def diagnostics(self):
        """Entries for the result's diagnostics (default: none)."""
        return {}
