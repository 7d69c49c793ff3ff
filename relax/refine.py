r"""The shared Levenberg–Marquardt refiner over (X, Y, Z) in SE(3)^3.

Objectives
----------
``"ml"`` (default)
    Maximum likelihood under :class:`relax.noise.NoiseModel` (see
    ``docs/noise-model.md``): each residual
    :math:`r_i = \log(B_i^{-1}\hat B_i)^\vee` is whitened by its own
    covariance :math:`\Sigma_i`. Noise scales are given (a ``NoiseModel``) or
    estimated jointly with X, Y, Z (``noise="B"``, ``"ABC"`` or ``"auto"``, the
    default for ``noise=None``): B's per-axis rotation and translation scales
    are reset to their closed-form profiled values after every accepted step
    (:func:`estimate_noise_scales`), a majorize–minimize scheme for the profiled
    likelihood (below); ``"ABC"`` also estimates the rotation noise of A and C
    (the fixed point of :func:`relax.noise.fit_variance_components`, below);
    ``"auto"`` starts with B's and adds A's and C's when a score test at the
    fit finds them (:func:`relax.noise.component_score_test`, threshold
    :data:`ABC_SCORE_THRESHOLD`).
``"frobenius"``
    The unweighted residual :math:`A X B - Y C Z` (translations divided by
    ``length_scale``, metres), as most published refiners use.
``"two-stage"``
    The paper's section 2.3: rotations by LM on :math:`R_A R_X R_B - R_Y R_C R_Z`,
    then translations by the linear least squares of eqs. 22–24.

Solver
------
The parameters are right perturbations :math:`X \leftarrow X\exp(\delta_X^\wedge)`.
The default ``solver="manifold"`` re-bases the chart at every accepted
iterate, so the Jacobian is always the one of :func:`relax.residuals.tangent_residuals`
at :math:`\delta = 0` (no chart Jacobian), and takes Marquardt-damped
Gauss–Newton steps with Nielsen's damping update. It stops when the Newton
decrement :math:`g^\top H^{-1} g` (the squared length of the full Gauss–Newton
step in the metric of the information :math:`H = J^\top J`) falls below
``(1e-5)^2`` times the residual variance: for ``"ml"`` this is a step of less
than :math:`10^{-5}` standard deviations of the estimate. ``solver="scipy"``
keeps MINPACK's LM (:func:`scipy.optimize.least_squares`) with the chart
Jacobian and alternating outer passes for the scales, as the reference; the
two reach the same optimum (``tests/test_refine.py``) and the comparison of
their cost is in ``docs/noise-model.md``.

Profiled scales
---------------
With :math:`S_r(\theta) = \sum_i |r_{i,\omega}|^2` and :math:`S_t` likewise,
minimising the negative log-likelihood over :math:`\sigma_r, \sigma_t` leaves
:math:`F(\theta) = \tfrac{3n}{2}(\log S_r + \log S_t)`. Because
:math:`\log` is concave, :math:`F(\theta') - F(\theta) \le \tfrac{3n}{2}
\big(\tfrac{S_r(\theta') - S_r(\theta)}{S_r(\theta)} + \dots\big)`, so any
step that lowers the cost weighted by the current scales lowers :math:`F`.

A's and C's scales
------------------
With ``"ABC"`` the four variances of :data:`relax.noise.COMPONENTS` are
re-estimated after every accepted step by Newton steps of the restricted
likelihood (the equations :math:`Fs = q` of
:func:`relax.noise.fit_variance_components`; the Hessian includes how the
correction :math:`D_i = J_i H^{-1} J_i^\top` moves with the variances),
warm-started from the previous step's: the variances converge quadratically
while X, Y, Z converge at the rate the coupling :math:`K` leaves (a few per
cent per step at n = 120). Where a Newton step would move a variance by more
than 10%, Fisher scoring steps instead (robust from far), repeated at the same
X, Y, Z; smaller ones are followed by the weighting to first order,
:math:`W - W\,\Delta\Sigma\,W`, whose error vanishes at the fixed point.
``"auto"`` leaves the B-only fit for this one as soon as its remaining step
is below one standard error and the score test there exceeds twice its
threshold; below that, the test is taken at the B-only fit as before.

Far starts
----------
The tangent residuals' log map wraps at 180 degrees, so far from the optimum
the ``"ml"`` landscape has false minima; the chordal (Frobenius) landscape has
others. When the start's median residual rotation exceeds
:data:`FAR_START_DEG`, ``"ml"`` therefore also runs from the start's Frobenius
refinement and keeps the end with the smaller profiled negative
log-likelihood (``diagnostics["far_start"]``). On NAO halves the Kronecker
start is 50-175 degrees off; ML from it alone ended 89 degrees off the
common optimum on one of 12 splits, the two routes on none.

References
----------
K. Madsen, H. B. Nielsen, O. Tingleff, *Methods for non-linear least squares
problems*, 2nd ed., DTU, 2004, section 3.2 (damping update).
D. R. Hunter, K. Lange, "A tutorial on MM algorithms", The American
Statistician 58(1):30–37, 2004. https://doi.org/10.1198/0003130042836
"""
from __future__ import annotations

import functools
import time
import warnings

import numpy as np
from scipy.linalg.lapack import dposv, dpotrf, dpotri, dsyevd, dtrtri
from scipy.optimize import least_squares

from .data import CalibrationData
from .errors import ConvergenceWarning
from .estimate import Estimate
from .noise import (
    NoiseModel, _ComponentTerms, _empirical, _Factors, _floor, _model_variances, _score_statistic,
    _scoring_step, _trace_start,
)
from .residuals import _TangentData, _tangent_residuals, frobenius_residuals, tangent_residuals
from .se3 import exp_se3, jac_right_inv_se3
from .translation import solve_translations

__all__ = ["refine", "OBJECTIVES", "SOLVERS", "NOISE_ESTIMATES", "DEFAULT_NOISE", "ABC_SCORE_THRESHOLD", "FAR_START_DEG",
           "estimate_noise_scales"]

OBJECTIVES = ("ml", "frobenius", "two-stage")
#: What ``noise=`` may ask to be estimated: B's two scales; also A's and C's rotation scales; or
#: ``"auto"``: B's, then A's and C's too when a score test finds them (see ``docs/noise-model.md``).
NOISE_ESTIMATES = ("auto", "B", "ABC")
#: What ``noise=None`` estimates.
DEFAULT_NOISE = "auto"
#: The 0.95 quantile of chi-square with 2 degrees of freedom. Missing A and C noise costs far more
#: (30-50 times the bound on translations) than a false alarm (a slower fit at the same accuracy),
#: and the statistic is conservative at the fit: measured false alarms 0-1.3% on B-only data, and
#: detection of the Table 2 robot noise 97% at n = 20, 100% from n = 30 (docs/noise-model.md).
ABC_SCORE_THRESHOLD = 5.9915
SOLVERS = ("manifold", "scipy")
_TOL = 1e-12
_SCALE_FLOOR = 1e-12
#: Stop when the remaining Gauss–Newton step is below this many standard errors.
_STEP_SIGMAS = 1e-5
#: The B-only fit is tested for A and C noise once its remaining step is below this (squared, in
#: standard errors), and left for the fit with their scales where the test finds it clearly.
_EARLY_DECREMENT = 1.0
#: From a start whose tangent residuals' median rotation exceeds this (degrees), the ``"ml"`` refiner
#: also runs from the start's chordal (Frobenius) refinement and keeps the likelier end. Noisy data
#: from a closed form start at about 1 degree; 30 is far beyond any tracker's or robot's noise.
FAR_START_DEG = 30.0
#: 6 n - 18 residual degrees of freedom must at least match the 4 variances of ``"ABC"``.
_ABC_MIN_MEASUREMENTS = 4
#: Variance steps that change none of them by more than this fraction are linear enough for the weighting
#: to follow them to first order; larger ones are repeated at the same X, Y, Z, up to _VARIANCE_PASSES.
_LINEAR_STEP = 0.1
_VARIANCE_PASSES = 3


def estimate_noise_scales(r, n_params=18, weights=None, leverage=None):
    r"""Per-axis rotation and translation scales of B from residuals.

    .. math::

        \hat\sigma_r^2 = \frac{\sum_i w_i |r_{i,\omega}|^2}{3\sum_i w_i - h_r},\qquad
        \hat\sigma_t^2 = \frac{\sum_i w_i |r_{i,v}|^2}{3\sum_i w_i - h_t}

    with :math:`h_r + h_t = ` ``n_params`` the degrees of freedom the fit took
    from each part (the hat matrix's trace over the rotation and translation
    rows; an even split when not given). Unbiased to first order at the
    maximum-likelihood estimate; :math:`w_i` are frequency weights (0 drops a
    measurement).

    Parameters
    ----------
    r : ndarray, shape (n, 6)
        Tangent residuals :math:`(\omega, v)`.
    n_params : int
        Parameters fitted (18 for X, Y, Z).
    weights : ndarray, shape (n,), optional
    leverage : (float, float), optional
        :math:`(h_r, h_t)`.

    Returns
    -------
    (float, float)
        ``(sigma_r [rad], sigma_t [m])``.
    """
    r = np.asarray(r, dtype=float)
    if r.ndim != 2 or r.shape[1] != 6:
        raise ValueError(f"Expected `r` to have shape (n, 6), got {r.shape}")
    return _profiled_scales(_sums_of_squares(r, weights), n_params, leverage)


def _sums_of_squares(r, weights):
    """(weighted sum of |r_omega|^2, of |r_v|^2, 3 * sum of weights)."""
    w = np.ones(len(r)) if weights is None else np.asarray(weights, dtype=float)
    return float(w @ np.sum(r[:, :3] ** 2, axis=1)), float(w @ np.sum(r[:, 3:] ** 2, axis=1)), 3.0 * float(np.sum(w))


def _profiled_scales(sums, n_params=18, leverage=None):
    ss_r, ss_t, count = sums
    h_r, h_t = (n_params / 2.0, n_params / 2.0) if leverage is None else leverage
    return (max(np.sqrt(ss_r / max(count - h_r, 1.0)), _SCALE_FLOOR),
            max(np.sqrt(ss_t / max(count - h_t, 1.0)), _SCALE_FLOOR))


# -- problems: raw residuals, and how they are weighted ---------------------------------------------

class _Diagonal:
    """The weighting of B-only noise: W = diag(lam), the same for every measurement (times its weight)."""

    def __init__(self, lam, w, gram=None):
        self.lam = lam
        self.rows = lam[None, :] if w is None else lam * w[:, None]  # (1 or n, 6)
        self.gram = gram

    def normal(self, raw):
        r, J, _ = raw
        J2 = J.reshape(-1, 18)
        if self.gram is not None:  # estimated B: the Gram matrices of the leverage already hold it
            H = self.gram[0] * self.lam[0] + self.gram[1] * self.lam[3]
        else:
            H = J2.T @ (J * np.broadcast_to(self.rows, r.shape)[:, :, None]).reshape(-1, 18)
        Wr = (r * self.rows).ravel()
        return H, J2.T @ Wr, 0.5 * float(r.ravel() @ Wr)

    def cost(self, r):
        return 0.5 * float((r * r * self.rows).sum())


class _Dense:
    """A weighting W_i (n, 6, 6) per measurement (its weight included)."""

    def __init__(self, W):
        self.W = W

    def normal(self, raw):
        r, J, _ = raw
        J2 = J.reshape(-1, 18)
        Wr = (self.W @ r[:, :, None]).ravel()
        return J2.T @ (self.W @ J).reshape(-1, 18), J2.T @ Wr, 0.5 * float(r.ravel() @ Wr)

    def cost(self, r):
        return 0.5 * float(r.ravel() @ (self.W @ r[:, :, None]).ravel())


class _Linearized:
    r"""The weighting at variances :math:`s + \Delta s` to first order from the terms at s:
    :math:`W_i - \sum_k \Delta s_k W_i G_{k,i} W_i = W_i - \sum_k \Delta s_k U_{k,i} U_{k,i}^\top`, so that
    :math:`H - \sum_k \Delta s_k A_k`, :math:`g - c\,\Delta s` and the costs follow from what the variance
    step already formed. Its error is quadratic in the (small) step and vanishes at the fixed point."""

    def __init__(self, t, ds, A, c, Ur, raw):
        self.t, self.ds, self.raw = t, ds, raw
        self.d12 = np.repeat(ds, 3)
        self.H = t.H - np.tensordot(ds, A, axes=1)
        self.c, self.Ur = c, Ur

    def _quadratic(self, r, Ur):
        """Per measurement r^T W r - sum_k ds_k |U_k^T r|^2, weighted, summed."""
        t = self.t
        rWr = np.einsum("ni,ni->n", r, (t.W @ r[:, :, None])[..., 0]) - (Ur * Ur) @ self.d12
        return float(t.w @ rWr)

    def normal(self, raw):
        if raw is not self.raw:
            W = self.t.W - (self.t.U * self.d12) @ self.t.U.swapaxes(1, 2)
            return _Dense(W * self.t.w[:, None, None]).normal(raw)
        r, J, _ = raw
        Wr = (self.t.W @ r[:, :, None])[..., 0] * self.t.w[:, None]
        g = J.reshape(-1, 18).T @ Wr.ravel() - self.c @ self.ds
        return self.H, g, 0.5 * self._quadratic(r, self.Ur)

    def cost(self, r):
        return 0.5 * self._quadratic(r, (r[:, None, :] @ self.t.U)[:, 0])


class _Tangent:
    """The ``"ml"`` problem: tangent residuals whitened by the noise model (given or profiled).

    The solver reads the weighting through :meth:`normal_equations` and :meth:`cost`, built from
    :math:`W_i = \\Sigma_i^{-1}` directly; :meth:`weigh` gives the whitened residuals
    :math:`L_i r_i` themselves (MINPACK, tests).
    """

    def __init__(self, data, noise, sw, start=None, tdata=None):
        self.data, self.sw = data, sw
        self.mode = {"auto": "B"}.get(noise, noise) if isinstance(noise, str) else None
        self.auto = isinstance(noise, str) and noise == "auto"
        self.early_score = self.tested = None
        self.noise = start if self.mode else noise
        self.estimated = self.mode is not None
        self.w = None if sw is None else sw**2
        self.leverage = None
        self.components = None
        self.floor = None  # B's variances stay above a fixed fraction of their first estimate
        # what the residuals need of A, B, C (inverses, adjoints): once per data set
        self.tdata = tdata or _TangentData(data.A, data.B, data.C)

    def evaluate(self, Ts):
        return _tangent_residuals(self.tdata, *Ts)

    def reweight(self, Ts, raw):
        """Whitening at an accepted iterate: profiled scales, or the model's covariances at Ts."""
        self.last = (Ts, raw)
        self._L = self._normal = None
        r, J, P = raw
        if self.mode == "ABC":
            self.weighting = self._fit_components(Ts, r, J, P, raw)
            return
        gram = None
        if self.estimated:
            # The degrees of freedom each part gave to the fit (hat-matrix trace over its rows) depend
            # on the scales only through their ratio: two passes from the even split settle them.
            sums, gram = _sums_of_squares(r, self.w), self._gram(J)
            for _ in range(1 if self.leverage is not None else 2):
                self.leverage = self._leverage(gram, _profiled_scales(sums, leverage=self.leverage))
            self.noise = NoiseModel._trusted(B=_profiled_scales(sums, leverage=self.leverage))
        if self.noise.b_only:
            self.weighting = _Diagonal(np.repeat(1.0 / np.square(self.noise.B), 3), self.w, gram)
        else:
            W = _Factors.at(Ts[0], Ts[2], P).inverse(_model_variances(self.noise))
            self.weighting = _Dense(W if self.w is None else W * self.w[:, None, None])

    def normal_equations(self, raw):
        r"""Gauss–Newton information, gradient and cost at the current weighting:
        :math:`\sum_i J_i^\top W_i J_i`, :math:`\sum_i J_i^\top W_i r_i`, :math:`\tfrac12\sum_i r_i^\top W_i r_i`."""
        if self._normal is None or self._normal[0] is not raw:
            self._normal = (raw, self.weighting.normal(raw))
        return self._normal[1]

    def cost(self, raw):
        """Half the squared whitened residual at the current weighting."""
        return self.weighting.cost(raw[0])

    def weigh(self, raw, jacobian=True):
        """Whitened residuals (m,) and Jacobian (m, 18), :math:`L_i r_i` with :math:`L_i^\\top L_i = W_i`."""
        if self._L is None:
            if self.noise.b_only:
                L = np.repeat(1.0 / np.asarray(self.noise.B), 3)[None, :]  # diagonal: (1, 6)
                self._L = L if self.sw is None else L * self.sw[:, None]
            else:
                Ts, (_, _, P) = self.last
                L = self.noise.whitening(self.data.A, Ts[0], Ts[2], P)
                self._L = L if self.sw is None else L * self.sw[:, None, None]
        r, J, _ = raw
        if self._L.ndim == 2:
            rw = (r * self._L).ravel()
            return rw, (J * self._L[:, :, None]).reshape(-1, 18) if jacobian else None
        rw = np.einsum("nij,nj->ni", self._L, r).ravel()
        return rw, (self._L @ J).reshape(-1, 18) if jacobian else None

    def _fit_components(self, Ts, r, J, P, raw):
        """B rotation, (all) translation, A and C rotation variances at Ts (relax.noise); returns the weighting.

        Newton steps of the restricted likelihood in the variances, warm-started from the previous
        iterate's; while a step changes them by more than :data:`_LINEAR_STEP` (after the first step
        from B's scales), further steps at the same X, Y, Z (at most :data:`_VARIANCE_PASSES`).
        """
        tested = self.tested if self.tested is not None and self.tested[0] is raw else None
        f = self.factors = tested[1] if tested else _Factors.at(Ts[0], Ts[2], P)
        w = np.ones(len(r)) if self.w is None else self.w
        if self.noise is None:
            self.noise = NoiseModel(B=estimate_noise_scales(r, weights=self.w))
        passes = _VARIANCE_PASSES
        if self.components is None:
            # From B's scales: one Fisher scoring step from the residuals' traces (with the restricted-
            # likelihood correction of B's weighting), which is robust far from the fixed point.
            if tested:
                S_emp = tested[2]
            else:
                b = _ComponentTerms(_model_variances(self.noise), f, w)
                self._information(b, J)
                S_emp = _empirical(r, self._absorbed(J, b.Hinv))
            s = _trace_start(S_emp, w)
            t = _ComponentTerms(s, f, w)
            # Fixed for the whole fit: a floor relative to each step's own variances would let B's
            # shrink by 1e-6 per step, to zero over a few steps where the data cannot separate them.
            self.floor = _floor(s)
            self.components = _scoring_step(t.fisher(), t.score_terms(S_emp), self.floor)
            passes = 1
        t = _ComponentTerms(self.components, f, w)
        for _ in range(passes):
            ds, A, c, Ur = self._variance_step(t, r, J)
            if (np.abs(ds) <= _LINEAR_STEP * t.s).all():
                weighting = _Linearized(t, ds, A, c, Ur, raw)
                break
            t = _ComponentTerms(self.components, f, w)
            weighting = _Dense(t.W if self.w is None else t.W * self.w[:, None, None])
        s = np.sqrt(self.components)
        self.noise = NoiseModel._trusted(B=(s[0], s[1]), A=(s[2], 0.0) if s[2] > 0 else None,
                                         C=(s[3], 0.0) if s[3] > 0 else None)
        return weighting

    def _information(self, t, J):
        """H = sum_i w_i J_i^T W_i J_i at t's variances and its inverse (set on t)."""
        WJ = t.W @ J
        t.H = J.reshape(-1, 18).T @ (WJ if self.w is None else WJ * self.w[:, None, None]).reshape(-1, 18)
        t.Hinv = _newton(t.H, np.zeros(18))[1]

    @staticmethod
    def _absorbed(J, Hinv):
        """The restricted-likelihood correction D_i = J_i H^-1 J_i^T (n, 6, 6): the variance each residual
        gave to the fit."""
        return (J.reshape(-1, 18) @ Hinv).reshape(J.shape) @ J.swapaxes(1, 2)

    @property
    def D(self):
        """The correction D (n, 6, 6) of the last variance step."""
        t, J = self.terms, self.last[1][1]
        return self._absorbed(J, t.Hinv)

    def _variance_step(self, t, r, J):
        r"""One step of the variances from t's (sets :attr:`components`); returns the step, :math:`A_k =
        \sum_i w_i J_i^\top W G_k W J_i` (4, 18, 18), :math:`c` (18, 4) and :math:`U^\top r` (n, 12).

        Newton's step of the restricted likelihood (its Hessian includes how D moves with s:
        :math:`-\tfrac12\operatorname{tr}(A_k H^{-1} A_l H^{-1})`); where that would change a variance by more
        than :data:`_LINEAR_STEP`, leave the admissible set or is not defined, the Fisher scoring step of
        :func:`relax.noise.fit_variance_components` (A's and C's variances clipped at zero): Newton's step
        from far overshoots where B's and C's rotation variances are nearly confounded (short lever arms
        of Z) and can cycle with X, Y, Z; scoring does not.
        """
        s, n = t.s, len(r)
        if self.floor is None:  # components given from outside: the floor from them
            self.floor = _floor(s)
        self._information(t, J)
        self.terms = t
        U = t.U
        Ur = (r[:, None, :] @ U)[:, 0]
        D = self._absorbed(J, t.Hinv)
        D += r[:, :, None] * r[:, None, :]
        F, q, second = t.sums(U.swapaxes(1, 2) @ (D @ U))
        del D
        score, Hs = q - F @ s, second - F
        # X_k = U_k^T J (4, n, 3, 18) for A_k = sum_i w_i X_k^T X_k
        Xk = U.reshape(n, 6, 4, 3).transpose(2, 0, 3, 1) @ J
        Xk = Xk.reshape(4, -1, 18)
        Xwk = Xk if self.w is None else (Xk.reshape(4, n, -1) * self.w[:, None]).reshape(4, -1, 18)
        A = Xwk.swapaxes(1, 2) @ Xk
        # c_k = sum_i w_i J_i^T W G_k W r_i = sum_i w_i X_k^T (U_k^T r)
        c = (Xwk.swapaxes(1, 2) @ Ur.reshape(n, 4, 3).transpose(1, 0, 2).reshape(4, -1, 1))[..., 0].T
        del Xk, Xwk
        B = A @ t.Hinv
        traces = 0.5 * B.reshape(4, -1) @ B.swapaxes(1, 2).reshape(4, -1).T  # tr(A_k H^-1 A_l H^-1) / 2
        new = _solve_admissible(s, score, Hs - traces, self.floor)
        if new is None or (np.abs(new - s) > _LINEAR_STEP * s).any():
            new = _scoring_step(F, q, self.floor)
        self.components = new
        self._coupling = (c, Hs, F)
        return new - s, A, c, Ur

    @property
    def G(self):
        """The components (4, n, 6, 6) at the last reweighting (:func:`relax.noise.variance_components`)."""
        g = np.moveaxis(self.factors.g.reshape(-1, 6, 4, 3), 2, 0)
        return g @ g.swapaxes(-1, -2)

    def coupling(self, raw):
        r"""How the estimated A, C scales move the Gauss–Newton step: :math:`K = c H_s^{-1} c^\top` (18, 18).

        With the variances :math:`s` re-estimated at every step, the objective in X, Y, Z is in effect
        the profile :math:`f(\theta, s(\theta))`, whose Hessian is about :math:`H - K`, with
        :math:`c_k = \sum_i w_i J_i^\top W_i G_{k,i} W_i r_i` (the derivative of the gradient in
        :math:`s_k`) and :math:`H_s` the variances' observed information. It leaves out how the
        restricted-likelihood correction and the adjoints move with X, Y, Z (about 5% of
        :math:`ds/d\theta`), so the convergence stays linear, but faster than with H alone.
        ``None`` unless A's and C's scales are estimated.
        """
        if self.mode != "ABC":
            return None
        c, Hs, F = self._coupling
        free = np.r_[True, True, self.terms.s[2:] > 0]
        ix = np.ix_(free, free)
        Hs = Hs[ix]
        # s(theta) moves by Hs^-1 c^T per unit of theta, Hs the observed information of the variances
        # (the Fisher information where that is not positive definite).
        c = c[:, free]
        x = _solve_positive(Hs, c.T)
        if x is None:
            x = _solve_positive(F[ix], c.T)
        return c @ x

    def leaves_early(self, Ts, decrement):
        """For ``"auto"``: whether the B-only fit can stop at Ts for A's and C's scales to be estimated.

        Once the remaining step is below one standard error, the score test is taken once; where it
        exceeds twice :data:`ABC_SCORE_THRESHOLD` (the statistic changes by far less over the last
        standard error: measured below 30%), the test at the B-only fit would find the noise too, and
        its last iterations would be spent on a fit that is not the result.
        """
        if not self.auto or self.early_score is not None or decrement > _EARLY_DECREMENT:
            return False
        self.early_score = self.abc_score(Ts)
        return self.early_score > 2 * ABC_SCORE_THRESHOLD

    def abc_score(self, Ts):
        """Score statistic for A and C rotation noise at the B-only fit Ts
        (:func:`relax.noise.component_score_test`)."""
        if self.last[0] is Ts:
            raw = self.last[1]
            H = self.normal_equations(raw)[0]  # the information at B's scales, as the solver used it last
        else:
            raw = self.evaluate(Ts)
            H = _Diagonal(np.repeat(1.0 / np.square(self.noise.B), 3), self.w).normal(raw)[0]
        r, J, P = raw
        S_emp = _empirical(r, self._absorbed(J, _newton(H, np.zeros(18))[1]))
        w = np.ones(len(r)) if self.w is None else self.w
        factors = _Factors.at(Ts[0], Ts[2], P)
        # what the fit of A's and C's scales starts from at the same residuals
        self.tested = (raw, factors, S_emp)
        return _score_statistic(factors, S_emp, np.square(self.noise.B), w)

    def _gram(self, J):
        """Gram matrices (18, 18) of the rotation and of the translation rows of the (weighted) J."""
        Jw = J if self.sw is None else J * self.sw[:, None, None]
        Jr, Jt = Jw[:, :3].reshape(-1, 18), Jw[:, 3:].reshape(-1, 18)
        return Jr.T @ Jr, Jt.T @ Jt

    @staticmethod
    def _leverage(gram, scales):
        r"""Degrees of freedom taken from the rotation and translation rows: the hat matrix's trace
        over each, :math:`h_r = \operatorname{tr}(H^{-1} M_r)/\sigma_r^2` with :math:`M_r` the Gram matrix
        of the rotation rows of J and :math:`H = M_r/\sigma_r^2 + M_t/\sigma_t^2`."""
        Mr, Mt = gram
        vr, vt = np.square(scales)
        Hinv = _newton(Mr / vr + Mt / vt, np.zeros(18))[1]
        h_r = float(np.sum(Hinv * Mr)) / vr
        return h_r, 18.0 - h_r

    def diagnostics(self):
        n = self.noise
        return {"B": list(n.B), "A": None if n.A is None else list(n.A), "C": None if n.C is None else list(n.C),
                "estimated": self.estimated, "estimated_components": self.mode,
                "units": "rad, m (per-axis standard deviations)",
                "B_rotation_deg": float(np.degrees(n.B[0])), "B_translation_mm": float(1e3 * n.B[1])}


class _Frobenius:
    """The ``"frobenius"`` and ``"two-stage"`` problems (fixed weighting)."""

    def coupling(self, raw):
        return None

    def __init__(self, data, sw, length_scale=1.0, rotation_only=False):
        self.data, self.sw = data, sw
        self.kw = dict(length_scale=length_scale, rotation_only=rotation_only)
        self.leverage = None

    def evaluate(self, Ts):
        d = self.data
        return frobenius_residuals(d.A, d.B, d.C, *Ts, **self.kw)

    def reweight(self, Ts, raw):
        pass

    def leaves_early(self, Ts, decrement):
        return False

    def weigh(self, raw, jacobian=True):
        r, J = raw
        if self.sw is not None:
            r, J = r * self.sw[:, None], J * self.sw[:, None, None]
        return r.ravel(), J.reshape(-1, 18)

    def normal_equations(self, raw):
        r, J = self.weigh(raw)
        return J.T @ J, J.T @ r, 0.5 * float(r @ r)

    def cost(self, raw):
        r = self.weigh(raw, jacobian=False)[0]
        return 0.5 * float(r @ r)


# -- the hand-rolled manifold LM ---------------------------------------------------------------------

def _solve_admissible(s, score, information, floor):
    """s + information^-1 score where the information is positive definite and the result admissible (at
    or above ``floor``: B's variances positive, A's and C's non-negative); else None."""
    step = _solve_positive(information, score)
    if step is None:
        return None
    new = s + step
    return new if (new >= floor).all() and (new[:2] > 0).all() else None


def _solve_positive(A, b):
    """A^-1 b for symmetric positive-definite A (LAPACK's Cholesky solve), else None."""
    _, x, info = dposv(A, b, lower=1)
    return x if info == 0 else None


def _newton(H, g):
    """Gauss–Newton step and the inverse information (pseudo-inverse when rank-deficient)."""
    # LAPACK's Cholesky and inverse from it directly: numpy's wrappers cost more than the 18x18 work
    c, info = dpotrf(H, lower=1, clean=1)
    if info == 0:
        L, info = dpotri(c, lower=1)  # the lower triangle of H^-1 (the upper one is c's: zero)
    if info != 0:
        Hinv = np.linalg.pinv(H)
    else:
        Hinv = L + L.T
        Hinv.flat[::len(Hinv) + 1] *= 0.5
    return -Hinv @ g, Hinv


def _manifold_lm(problem, T0, free, max_nfev, unit_variance, raw0=None):
    """Marquardt-damped Gauss–Newton on right perturbations of ``T0`` (3, 4, 4).

    ``free`` masks the 18 coordinates; ``unit_variance``: the weighted residuals
    are already in standard deviations (``"ml"``), else the variance is
    estimated from the residuals for the stop test. ``raw0``: the residuals at
    ``T0`` where the caller has them (not counted as an evaluation).
    """
    Ts = T0.copy()
    nfev = 0 if raw0 is not None else 1
    raw = raw0 if raw0 is not None else problem.evaluate(Ts)
    problem.reweight(Ts, raw)
    ix = np.ix_(free, free)
    H, g, cost = problem.normal_equations(raw)
    H, g = H[ix], g[free]
    K = problem.coupling(raw)
    iterations, lam, nu = 0, 1e-6, 2.0
    initial_cost = cost
    dof = max(len(raw[0]) * raw[0].shape[1] - int(free.sum()), 1)
    status, message = 0, "maximum number of evaluations reached"
    while True:
        step, _ = _newton(H, g)
        decrement = float(-g @ step)
        variance = 1.0 if unit_variance else 2.0 * cost / dof
        if decrement <= _STEP_SIGMAS**2 * variance:
            status, message = 1, "Gauss-Newton step below 1e-5 standard errors"
            break
        if nfev >= max_nfev:
            break
        if problem.leaves_early(Ts, decrement):
            status, message = 5, "A and C noise found: their scales are estimated from here"
            break
        D = np.maximum(np.diag(H), 1e-12 * max(float(np.max(np.diag(H))), 1e-300))
        curvature = H
        if K is not None:
            # The profile step (H - K)^-1 g is used while the coupling is mild (K < H/2 in every
            # direction): then it lowers the cost at the current weights too, and it is at most twice
            # the Gauss-Newton step; otherwise (far from the optimum) the plain step.
            Kf = K[ix]
            ch, info = dpotrf(H, lower=1, clean=1)
            if info == 0:  # else H is not positive definite, its factor partial: the plain step
                Ci = dtrtri(ch, lower=1)[0]
                if dsyevd(Ci @ Kf @ Ci.T, compute_v=0)[0][-1] < 0.5:
                    curvature = H - Kf
        damped = curvature + lam * np.diag(D)
        step = _solve_positive(damped, -g)
        if step is None:
            step = np.linalg.solve(damped, -g)
        if np.max(np.abs(step)) <= 1e-15:
            status, message = 2, "step at rounding level"
            break
        predicted = float(-g @ step - 0.5 * step @ H @ step)
        d = np.zeros(18)
        d[free] = step
        trial = Ts @ exp_se3(d.reshape(3, 6))
        raw_t = problem.evaluate(trial)
        nfev += 1
        actual = cost - problem.cost(raw_t)
        rho = actual / predicted if predicted > 0 else -1.0
        # Below the rounding of the cost a comparison of costs says nothing; the step is still
        # the Gauss-Newton one from the gradient, so it is taken, and the iteration ends.
        at_rounding = predicted <= 1e3 * np.finfo(float).eps * max(cost, 1e-300)
        if rho > 0 or at_rounding:
            Ts, raw, iterations = trial, raw_t, iterations + 1
            problem.reweight(Ts, raw)  # new scales / covariances at the accepted point
            H, g, cost = problem.normal_equations(raw)
            H, g = H[ix], g[free]
            K = problem.coupling(raw)
            lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
            if at_rounding:
                status, message = 4, "predicted decrease below the rounding of the cost"
                decrement = float(-g @ _newton(H, g)[0])
                break
        else:
            lam *= nu
            nu *= 2.0
            if lam > 1e12:
                status, message = 3, "no decrease possible (damping exhausted)"
                break
    info = {"nfev": nfev, "njev": nfev, "iterations": iterations, "initial_cost": initial_cost, "cost": cost,
            "status": status, "message": message, "converged": status > 0, "decrement": decrement,
            "solver": "manifold"}
    return Ts, info


# -- scipy's MINPACK LM (reference) --------------------------------------------------------------------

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
            Jr = np.linalg.inv(jac_right_inv_se3(d))  # chart: d/dd of T0 exp(d) in the right perturbation
            J = np.einsum("mkj,kji->mki", J.reshape(len(r), 3, 6), Jr).reshape(len(r), 18)
            cache.clear()
            cache[key] = (r, J[:, free], Ts)
        return cache[key]

    x0 = np.zeros(int(free.sum()))
    sol = least_squares(
        lambda x: evaluate(x)[0], x0, jac=lambda x: evaluate(x)[1], method="lm",
        xtol=_TOL, ftol=_TOL, gtol=_TOL, max_nfev=max_nfev,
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
    return Ts, info


def _scipy(problem, T0, free, max_nfev, max_outer=20, rtol=1e-10):
    """MINPACK LM at fixed weighting, re-weighted between passes until the cost settles."""
    infos, Ts = [], T0
    for _ in range(max_outer):
        problem.reweight(Ts, problem.evaluate(Ts))

        def residual(T):
            return problem.weigh(problem.evaluate(T))

        Ts, info = _lm_on_se3(residual, Ts, free, max_nfev)
        infos.append(info)
        if not isinstance(problem, _Tangent) or (not problem.estimated and problem.noise.b_only):
            break
        if abs(info["initial_cost"] - info["cost"]) <= rtol * max(info["cost"], 1e-300):
            break
    problem.reweight(Ts, problem.evaluate(Ts))
    info = dict(infos[-1])
    info["nfev"] = sum(i["nfev"] for i in infos)
    info["initial_cost"] = infos[0]["initial_cost"]
    info["outer_iterations"] = len(infos)
    return Ts, info


def _measurement_weights(weights, n):
    if weights is None:
        return None
    w = np.asarray(weights, dtype=float)
    if w.shape != (n,) or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError(f"Expected `weights` to be {n} finite non-negative numbers, got shape {w.shape}")
    if np.count_nonzero(w) < 3:
        raise ValueError(f"Expected at least 3 positive `weights`, got {np.count_nonzero(w)}")
    return np.sqrt(w)


def refine(data: CalibrationData, estimate: Estimate, objective="ml", noise=None, length_scale=1.0,
           max_nfev=200, weights=None, solver="manifold") -> Estimate:
    """Refine any estimate of X, Y, Z with Levenberg–Marquardt.

    Parameters
    ----------
    data : CalibrationData
        Only the joint measurements (A, B, C) enter; the hand-eye group is for initializers.
    estimate : Estimate
        The starting point (from any initializer).
    objective : {"ml", "frobenius", "two-stage"}
        See the module docstring.
    noise : NoiseModel or {"auto", "B", "ABC"}, optional
        For ``"ml"``: the noise scales, or what to estimate from the data
        jointly with X, Y, Z: B's per-axis rotation and translation scales
        (``"B"``), also A's and C's rotation scales (``"ABC"``; translation
        noise of A and C is not separable from B's and is counted in B's), or
        ``"auto"`` (``None``): ``"B"``, then ``"ABC"`` when a score test finds
        A or C noise (``diagnostics["abc_score"]``).
    length_scale : float
        For ``"frobenius"``: metres per unit of rotation-matrix entry.
    max_nfev : int
        Cap on residual evaluations (per pass for ``solver="scipy"``).
    weights : array_like, shape (n,), optional
        Non-negative weight of each joint measurement's squared residual (for
        robust reweighting; 0 drops a measurement). With estimated scales they
        are frequency weights in :func:`estimate_noise_scales`.
    solver : {"manifold", "scipy"}
        The hand-rolled manifold LM (default) or MINPACK's (reference).

    Returns
    -------
    Estimate
        ``method`` is ``"<initial>+<objective>"``; diagnostics hold the
        evaluations, initial and final cost, the stop reason and, for ``"ml"``,
        the noise scales used (``diagnostics["noise"]``, estimated or given)
        and, from a far start (see the module docstring), ``far_start``: the
        start's median residual rotation, the two routes' scores and which end
        was kept.

    Raises
    ------
    ValueError
        Bad arguments, fewer than 3 measurements, or ``noise="ABC"`` with fewer
        than 4 (``"auto"`` then stays with B's scales).

    Warns
    -----
    ConvergenceWarning
        When the refiner stops at ``max_nfev`` before its stop rule is met.
    """
    if objective not in OBJECTIVES:
        raise ValueError(f"Expected `objective` to be one of {OBJECTIVES}, got {objective!r}")
    if solver not in SOLVERS:
        raise ValueError(f"Expected `solver` to be one of {SOLVERS}, got {solver!r}")
    if noise is None:
        noise = DEFAULT_NOISE
    if not isinstance(noise, NoiseModel) and not (isinstance(noise, str) and noise in NOISE_ESTIMATES):
        raise ValueError(f"Expected `noise` to be a NoiseModel, one of {NOISE_ESTIMATES} or None, got {noise!r}")
    if data.n < 3:
        raise ValueError(f"Expected at least 3 joint measurements to refine X, Y, Z, got {data.n}")
    max_nfev = int(max_nfev)
    if max_nfev < 1:
        raise ValueError(f"Expected `max_nfev` to be a positive integer, got {max_nfev}")
    t0 = time.perf_counter()
    T0 = np.stack(estimate.transforms)
    sw = _measurement_weights(weights, data.n)
    used = _used(sw, data.n)
    if noise == "ABC" and used < _ABC_MIN_MEASUREMENTS:
        raise ValueError(f"Expected at least {_ABC_MIN_MEASUREMENTS} joint measurements to estimate A's and C's "
                         f"noise with `noise='ABC'` (6 n - 18 residual degrees of freedom for 4 variances), "
                         f"got {used}")
    run = functools.partial(_refine_from, data, noise=noise, length_scale=length_scale, max_nfev=max_nfev,
                            sw=sw, solver=solver)
    Ts, diag, problem, far = run(T0, objective)
    if objective == "ml":
        if far > FAR_START_DEG:
            # The tangent residuals' log map wraps at 180 degrees, so far from the optimum their
            # landscape has false minima that the chordal (Frobenius) one lacks, and vice versa
            # (studies: basin). From such a start both routes are taken and the likelier end kept.
            chordal = run(T0, "frobenius")
            alt = run(chordal[0], "ml")[:3]
            if isinstance(noise, NoiseModel):  # one fixed weighting: the costs compare directly
                score = [diag["cost"], alt[1]["cost"]]
            else:  # scales estimated (B's, or also A's and C's): B's profiled likelihood compares them
                score = [_profiled_nll(data, T, sw) for T in (Ts, alt[0])]
            nfev = diag["nfev"] + chordal[1]["nfev"] + alt[1]["nfev"]
            kept = "chordal" if score[1] < score[0] else "start"
            if kept == "chordal":
                Ts, diag, problem = alt
            diag["nfev"] = nfev  # all three runs
            diag["far_start"] = {"median_residual_deg": far, "score": score, "kept": kept,
                                 "score_kind": "cost" if isinstance(noise, NoiseModel) else "profiled_nll"}
    if not diag["converged"]:
        warnings.warn(f"The refiner stopped before converging ({diag['message']}, {diag['nfev']} evaluations): "
                      f"the estimate may not be the optimum; raise `max_nfev` or check the data",
                      ConvergenceWarning, stacklevel=2)
    if objective == "ml":
        diag["noise"] = problem.diagnostics()
    elif objective == "frobenius":
        diag["length_scale"] = length_scale
    else:
        Ts = np.stack(solve_translations(data.A, data.B, data.C, *Ts[:, :3, :3]))
    diag["objective"] = objective
    return Estimate(*Ts, method=f"{estimate.method}+{objective}", wall_time=time.perf_counter() - t0,
                    diagnostics=diag, initial=estimate)


def _used(sw, n):
    """Measurements with a positive weight."""
    return n if sw is None else int(np.count_nonzero(sw))


def _median_residual_angle(r, sw=None):
    """Median rotation angle (degrees) of tangent residuals ``r`` (n, 6), over the weighted rows."""
    angles = np.linalg.norm(r[:, :3], axis=1)
    return float(np.degrees(np.median(angles if sw is None else angles[sw > 0])))


def _profiled_nll(data, Ts, sw=None):
    """B-only profiled negative log-likelihood :math:`\\tfrac{3n}{2}(\\log S_r + \\log S_t)` at ``Ts``."""
    r = tangent_residuals(data.A, data.B, data.C, *Ts, jacobian=False)[0]
    ss_r, ss_t, count = _sums_of_squares(r, None if sw is None else sw**2)
    return 0.5 * count * (np.log(max(ss_r, 1e-300)) + np.log(max(ss_t, 1e-300)))


def _refine_from(data, T0, objective, noise, length_scale, max_nfev, sw, solver):
    """One refinement from ``T0`` (3, 4, 4): ``(Ts, diagnostics, problem, start)``, ``start`` the median
    residual rotation (degrees) at ``T0`` for ``"ml"`` (else None)."""
    free = np.ones(18, bool)
    if objective == "ml":
        problem = _Tangent(data, noise, sw)
    elif objective == "frobenius":
        problem = _Frobenius(data, sw, length_scale=length_scale)
    else:
        problem = _Frobenius(data, sw, rotation_only=True)
        free = np.tile(np.r_[np.ones(3, bool), np.zeros(3, bool)], 3)
    solve = functools.partial(_manifold_lm, unit_variance=objective == "ml") if solver == "manifold" else _scipy
    start, kw0 = None, {}
    if objective == "ml":
        # The solver's first evaluation, read here too for how far the start is (no extra evaluation).
        raw0 = problem.evaluate(T0)
        start = _median_residual_angle(raw0[0], sw)
        if solver == "manifold":
            kw0 = {"raw0": raw0}
    # raw0 is the first of the max_nfev evaluations
    Ts, diag = solve(problem, T0, free, max_nfev - 1 if kw0 else max_nfev, **kw0)
    if kw0:
        diag["nfev"] += 1
    if objective == "ml" and noise == "auto":
        # B's scales first (cheap); A and C rotation scales only where the residuals ask for them.
        stat = problem.early_score if diag["status"] == 5 else problem.abc_score(Ts)
        diag["abc_score"] = stat
        if stat > ABC_SCORE_THRESHOLD and _used(sw, data.n) >= _ABC_MIN_MEASUREMENTS:
            first = diag
            kw = {"raw0": problem.last[1]} if solver == "manifold" and problem.last[0] is Ts else {}
            tested = problem.tested
            problem = _Tangent(data, "ABC", sw, start=problem.noise, tdata=problem.tdata)
            problem.tested = tested
            Ts, diag = solve(problem, Ts, free, max_nfev, **kw)
            diag["nfev"] += first["nfev"]
            diag["initial_cost"] = first["initial_cost"]
            diag["abc_score"] = stat
    return Ts, diag, problem, start
