r"""The refiner's variance steps between its iterates of X, Y, Z (``relax.refine(noise="ABC")``):
:class:`VarianceFit`, the score test at a B-only fit, the floors and the coupling of the
variances with X, Y, Z."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._lapack import newton_step, solve_positive
from .components import (
    _ComponentTerms,
    _empirical,
    _Factors,
    _floor,
    _model_variances,
    _score_statistic,
    _scoring_step,
    _trace_start,
)

__all__ = ["VarianceFit", "VarianceStep", "ScoreTest", "absorbed", "score_test_at"]

#: Variance steps that change none of them by more than this fraction are linear enough for the
#: weighting to follow them to first order; larger ones are repeated at the same X, Y, Z, up to
#: _VARIANCE_PASSES.
_LINEAR_STEP = 0.1
_VARIANCE_PASSES = 3


class VarianceStep(NamedTuple):
    r"""One variance step at an iterate of X, Y, Z, and what the weighting follows it with."""

    #: ndarray, shape (4,): the change of the variances.
    ds: np.ndarray
    #: ndarray, shape (4, 18, 18): :math:`A_k = \sum_i w_i J_i^\top W G_k W J_i`.
    A: np.ndarray
    #: ndarray, shape (18, 4): :math:`c_k = \sum_i w_i J_i^\top W G_k W r_i`.
    c: np.ndarray
    #: ndarray, shape (n, 12): :math:`U^\top r`.
    Ur: np.ndarray


class _Coupling(NamedTuple):
    """What the coupling of the variances with X, Y, Z is formed from, at the last step."""

    c: np.ndarray  # (18, 4), as in VarianceStep
    Hs: np.ndarray  # (4, 4) observed information of the variances
    F: np.ndarray  # (4, 4) their Fisher information


class ScoreTest(NamedTuple):
    """The score test for A and C noise at a B-only fit, and what a fit of their variances from the
    same residuals starts from."""

    #: The residuals ``(r (n, 6), J (n, 6, 18), B_pred (n, 4, 4))`` the test was taken at.
    raw: tuple
    #: The components' factors at that estimate.
    factors: _Factors
    #: ndarray, shape (n, 6, 6): :math:`r_i r_i^\top + D_i`.
    S_emp: np.ndarray
    #: The statistic (:func:`component_score_test`).
    statistic: float


def absorbed(J, Hinv):
    """The restricted-likelihood correction :math:`D_i = J_i H^{-1} J_i^\\top`: the variance each
    residual gave to the fit.

    Parameters
    ----------
    J : ndarray, shape (n, 6, 18)
    Hinv : ndarray, shape (18, 18)

    Returns
    -------
    ndarray, shape (n, 6, 6)
    """
    return (J.reshape(-1, 18) @ Hinv).reshape(J.shape) @ J.swapaxes(1, 2)


def score_test_at(raw, X, Z, H, b_scales, w):
    """:func:`component_score_test` at a B-only fit from its residuals and information.

    Parameters
    ----------
    raw : (ndarray (n, 6), ndarray (n, 6, 18), ndarray (n, 4, 4))
        Tangent residuals, their Jacobian and the predicted B.
    X, Z : ndarray, shape (4, 4)
    H : ndarray, shape (18, 18)
        The information at B's scales.
    b_scales : (float, float)
        B's standard deviations.
    w : ndarray, shape (n,)
        Frequency weights.

    Returns
    -------
    ScoreTest
    """
    r, J, P = raw
    S_emp = _empirical(r, absorbed(J, newton_step(H, np.zeros(18))[1]))
    factors = _Factors.at(X, Z, P)
    statistic = _score_statistic(factors, S_emp, np.square(b_scales), w)
    return ScoreTest(raw, factors, S_emp, statistic)


def _solve_admissible(s, score, information, floor):
    """s + information^-1 score where the information is positive definite and the result is
    admissible (at or above ``floor``: B's variances positive, A's and C's non-negative); else
    None."""
    step = solve_positive(information, score)
    if step is None:
        return None
    new = s + step
    return new if (new >= floor).all() and (new[:2] > 0).all() else None


class VarianceFit:
    r"""The four variances of :data:`COMPONENTS`, re-estimated at every iterate of X, Y, Z.

    Newton steps of the restricted likelihood in the variances, warm-started from the previous
    iterate's (the equations :math:`Fs = q` of :func:`fit_variance_components`; the Hessian
    includes how the correction :math:`D_i = J_i H^{-1} J_i^\top` moves with the variances); where
    a step would change them by more than :data:`_LINEAR_STEP` (after the first step from B's
    scales), further steps at the same X, Y, Z (at most :data:`_VARIANCE_PASSES`).

    Parameters
    ----------
    w : ndarray, shape (n,), optional
        Frequency weights of the measurements (``None``: all one).
    """

    def __init__(self, w=None):
        self.w = w
        #: ndarray, shape (4,): the variances after the last step (None before the first).
        self.components = None
        #: ndarray, shape (4,): their floor, fixed for the whole fit.
        self.floor = None
        #: The components' factors at the last iterate.
        self.factors = None
        #: The :class:`_ComponentTerms` of the last step, with its information H and inverse Hinv.
        self.terms = None
        self._coupling = None

    def update(self, factors, r, J, b_noise, S_emp=None):
        """The variances at a new iterate (sets :attr:`components`).

        Parameters
        ----------
        factors : _Factors
            At the iterate.
        r : ndarray, shape (n, 6)
        J : ndarray, shape (n, 6, 18)
        b_noise : NoiseModel
            B's scales, the start of the first step.
        S_emp : ndarray, shape (n, 6, 6), optional
            :math:`r_i r_i^\\top + D_i` at B's scales where a score test already formed it.

        Returns
        -------
        terms : _ComponentTerms
            At the variances the weighting is built from.
        step : VarianceStep or None
            The last step where it was small enough for the weighting to follow it to first
            order from ``terms``; else None (``terms`` at the new variances).
        """
        self.factors = factors
        w = np.ones(len(r)) if self.w is None else self.w
        passes = _VARIANCE_PASSES
        if self.components is None:
            self._start(factors, r, J, b_noise, S_emp, w)
            passes = 1
        t = _ComponentTerms(self.components, factors, w)
        for _ in range(passes):
            step = self._step(t, r, J)
            if (np.abs(step.ds) <= _LINEAR_STEP * t.s).all():
                return t, step
            t = _ComponentTerms(self.components, factors, w)
        return t, None

    def _start(self, factors, r, J, b_noise, S_emp, w):
        """From B's scales: one Fisher scoring step from the residuals' traces (with the restricted-
        likelihood correction of B's weighting), which is robust far from the fixed point."""
        if S_emp is None:
            b = _ComponentTerms(_model_variances(b_noise), factors, w)
            self._information(b, J)
            S_emp = _empirical(r, absorbed(J, b.Hinv))
        s = _trace_start(S_emp, w)
        t = _ComponentTerms(s, factors, w)
        # Fixed for the whole fit: a floor relative to each step's own variances would let B's
        # shrink by 1e-6 per step, to zero over a few steps where the data cannot separate them.
        self.floor = _floor(s)
        self.components = _scoring_step(t.fisher(), t.score_terms(S_emp), self.floor)

    def _information(self, t, J):
        """H = sum_i w_i J_i^T W_i J_i at t's variances and its inverse (set on t)."""
        WJ = t.W @ J
        Jw = WJ if self.w is None else WJ * self.w[:, None, None]
        t.H = J.reshape(-1, 18).T @ Jw.reshape(-1, 18)
        t.Hinv = newton_step(t.H, np.zeros(18))[1]

    def _step(self, t, r, J):
        r"""One step of the variances from t's (sets :attr:`components`).

        Newton's step of the restricted likelihood (its Hessian includes how D moves with s:
        :math:`-\tfrac12\operatorname{tr}(A_k H^{-1} A_l H^{-1})`); where that would change a
        variance by more than :data:`_LINEAR_STEP`, leave the admissible set or is not defined,
        the Fisher scoring step of :func:`fit_variance_components` (A's and C's variances clipped
        at zero): Newton's step from far overshoots where B's and C's rotation variances are
        nearly confounded (short lever arms of Z) and can cycle with X, Y, Z; scoring does not.
        """
        s = t.s
        if self.floor is None:  # components given from outside: the floor from them
            self.floor = _floor(s)
        self._information(t, J)
        self.terms = t
        Ur = (r[:, None, :] @ t.U)[:, 0]
        X = t.U.swapaxes(1, 2) @ J  # U^T J (n, 12, 18): both the sums and the gradient terms
        F, q, second = self._sums(t, Ur, X)
        score, Hs = q - F @ s, second - F
        A, c = self._gradient_terms(X, Ur)
        B = A @ t.Hinv
        traces = (
            0.5 * B.reshape(4, -1) @ B.swapaxes(1, 2).reshape(4, -1).T
        )  # tr(A_k H^-1 A_l H^-1)/2
        new = _solve_admissible(s, score, Hs - traces, self.floor)
        if new is None or (np.abs(new - s) > _LINEAR_STEP * s).any():
            new = _scoring_step(F, q, self.floor)
        self.components = new
        self._coupling = _Coupling(c, Hs, F)
        return VarianceStep(new - s, A, c, Ur)

    @staticmethod
    def _sums(t, Ur, X):
        """F, q and the second-order sums of :meth:`_ComponentTerms.sums` at r r^T + D.

        :math:`U^\top(rr^\top + JH^{-1}J^\top)U = (U^\top r)(U^\top r)^\top + XH^{-1}X^\top`
        with :math:`X = U^\top J` (n, 12, 18), formed once for these and the gradient terms.
        """
        n = len(X)
        N = (X.reshape(-1, 18) @ t.Hinv).reshape(n, 12, 18) @ X.swapaxes(1, 2)
        N += Ur[:, :, None] * Ur[:, None, :]
        return t.sums(N)

    def _gradient_terms(self, X, Ur):
        r""":math:`A_k = \sum_i w_i X_k^\top X_k` (4, 18, 18) and :math:`c_k = \sum_i w_i X_k^\top
        (U_k^\top r)` (18, 4), with :math:`X_k = U_k^\top J` (``X`` (n, 12, 18): the four side
        by side)."""
        n = len(X)
        Xk = X.reshape(n, 4, 3, 18).transpose(1, 0, 2, 3).reshape(4, -1, 18)
        Xwk = Xk if self.w is None else (Xk.reshape(4, n, -1) * self.w[:, None]).reshape(4, -1, 18)
        A = Xwk.swapaxes(1, 2) @ Xk
        c = (Xwk.swapaxes(1, 2) @ Ur.reshape(n, 4, 3).transpose(1, 0, 2).reshape(4, -1, 1))[
            ..., 0
        ].T
        return A, c

    def coupling(self):
        r"""How the estimated variances move the Gauss–Newton step: :math:`K = c H_s^{-1} c^\top`.

        :math:`c_k` is the derivative of the gradient in :math:`s_k` and :math:`H_s` the
        variances' observed information (the Fisher information where that is not positive
        definite), over the variances that are not zero.

        Returns
        -------
        ndarray, shape (18, 18)
        """
        c, Hs, F = self._coupling
        free = np.r_[True, True, self.terms.s[2:] > 0]
        ix = np.ix_(free, free)
        Hs = Hs[ix]
        # s(theta) moves by Hs^-1 c^T per unit of theta, Hs the observed information of the
        # variances (the Fisher information where that is not positive definite).
        c = c[:, free]
        x = solve_positive(Hs, c.T)
        if x is None:
            x = solve_positive(F[ix], c.T)
        return c @ x

    @property
    def G(self):
        """The components (4, n, 6, 6) at the last iterate (:func:`variance_components`)."""
        g = np.moveaxis(self.factors.g.reshape(-1, 6, 4, 3), 2, 0)
        return g @ g.swapaxes(-1, -2)
