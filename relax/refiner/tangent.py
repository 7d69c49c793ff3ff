r"""The ``"ml"`` problem: tangent residuals whitened by the noise model, given or estimated.

Each residual :math:`r_i = \log(B_i^{-1}\hat B_i)^\vee` is weighted by
:math:`W_i = \Sigma_i^{-1}` (:mod:`relax.refiner.weighting`). With estimated scales the
weighting is reset at every accepted iterate: B's scales to their profiled values
(:mod:`relax.refiner.scales`), or, with ``"ABC"``, the four variances of
:data:`relax.variance.COMPONENTS` by a step of :class:`relax.variance.steps.VarianceFit`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..contracts import NOISE_UNITS
from ..noise import NoiseModel
from ..residuals import _tangent_residuals, _TangentData
from ..units import m_to_mm, rad_to_deg
from ..variance.components import _Factors, _model_variances
from ..variance.steps import VarianceFit, absorbed, score_test_at
from .problem import Problem
from .scales import estimate_noise_scales, gram, leverage, profiled_scales, sums_of_squares
from .weighting import Dense, Diagonal, Linearized

__all__ = ["TangentProblem", "ABC_SCORE_THRESHOLD"]

#: The 0.95 quantile of chi-square with 2 degrees of freedom. Missing A and C noise costs far more
#: (30-50 times the bound on translations) than a false alarm (a slower fit at the same accuracy),
#: and the statistic is conservative at the fit: measured false alarms 0-1.3% on B-only data, and
#: detection of the Table 2 robot noise 97% at n = 20, 100% from n = 30 (docs/noise-model.md).
ABC_SCORE_THRESHOLD = 5.9915
#: The B-only fit is tested for A and C noise once its remaining step is below this (squared, in
#: standard errors), and left for the fit with their scales where the test finds it clearly.
_EARLY_DECREMENT = 1.0


class _Iterate(NamedTuple):
    """An accepted iterate and its raw residuals."""

    Ts: np.ndarray
    raw: tuple


class TangentProblem(Problem):
    """The ``"ml"`` problem: tangent residuals whitened by the noise model (given or profiled).

    The solver reads the weighting through :meth:`normal_equations` and :meth:`cost`, built from
    :math:`W_i = \\Sigma_i^{-1}` directly; :meth:`weigh` gives the whitened residuals
    :math:`L_i r_i` themselves (MINPACK, tests).

    Parameters
    ----------
    data : CalibrationData
    noise : NoiseModel or {"auto", "B", "ABC"}
        Given scales, or what to estimate (``"auto"`` starts as ``"B"``).
    sw : ndarray, shape (n,), optional
        Square-root weights of the measurements.
    start : NoiseModel, optional
        With ``"ABC"``: B's scales to start the variances from (default: from the residuals).
    tdata : relax.residuals._TangentData, optional
        What the residuals need of A, B, C, where formed already for this data.
    tested : relax.variance.steps.ScoreTest, optional
        A score test taken at the start (its terms are reused by the first variance step).
    """

    unit_variance = True

    def __init__(self, data, noise, sw, start=None, tdata=None, tested=None):
        self.data, self.sw = data, sw
        self.mode = {"auto": "B"}.get(noise, noise) if isinstance(noise, str) else None
        self.auto = isinstance(noise, str) and noise == "auto"
        self.noise = start if self.mode else noise
        self.estimated = self.mode is not None
        self.w = None if sw is None else sw**2
        self.leverage = None
        self.variances = VarianceFit(self.w)
        #: The weighting at the last accepted iterate (relax.refiner.weighting).
        self.weighting = None
        # what the residuals need of A, B, C (inverses, adjoints): once per data set
        self.tdata = tdata or _TangentData(data.A, data.B, data.C)
        self._tested = tested
        self._early_score = None
        self._last = None
        self._L = None
        self._normal = None

    # -- the Problem interface --------------------------------------------------------------------

    def evaluate(self, Ts):
        return _tangent_residuals(self.tdata, *Ts)

    @property
    def fixed_weighting(self):
        return not self.estimated and self.noise.b_only

    def reweight(self, Ts, raw):
        """Whitening at an accepted iterate: profiled scales, or the model's covariances at Ts."""
        self._last = _Iterate(Ts, raw)
        self._L = self._normal = None
        if self.mode == "ABC":
            self.weighting = self._fit_components(Ts, raw)
            return
        r, J, P = raw
        grams = None
        if self.estimated:
            grams = gram(J, self.sw)
            self.noise = NoiseModel._trusted(B=self._profiled_b(sums_of_squares(r, self.w), grams))
        if self.noise.b_only:
            self.weighting = self._diagonal(grams)
        else:
            W = _Factors.at(Ts[0], Ts[2], P).inverse(_model_variances(self.noise))
            self.weighting = Dense(W if self.w is None else W * self.w[:, None, None])

    def normal_equations(self, raw):
        r"""Gauss–Newton information, gradient and cost at the current weighting:
        :math:`\sum_i J_i^\top W_i J_i`, :math:`\sum_i J_i^\top W_i r_i`,
        :math:`\tfrac12\sum_i r_i^\top W_i r_i`."""
        if self._normal is None or self._normal[0] is not raw:
            self._normal = (raw, self.weighting.normal(raw))
        return self._normal[1]

    def cost(self, raw):
        """Half the squared whitened residual at the current weighting."""
        return self.weighting.cost(raw[0])

    def weigh(self, raw, jacobian=True):
        """Whitened residuals (m,) and Jacobian (m, 18), :math:`L_i r_i` with
        :math:`L_i^\\top L_i = W_i`."""
        if self._L is None:
            self._L = self._whitening()
        r, J, _ = raw
        if self._L.ndim == 2:
            rw = (r * self._L).ravel()
            return rw, (J * self._L[:, :, None]).reshape(-1, 18) if jacobian else None
        rw = np.einsum("nij,nj->ni", self._L, r).ravel()
        return rw, (self._L @ J).reshape(-1, 18) if jacobian else None

    def coupling(self, raw):
        r"""How the estimated A, C scales move the Gauss–Newton step: :math:`K = c H_s^{-1}
        c^\top` (18, 18).

        With the variances :math:`s` re-estimated at every step, the objective in X, Y, Z is in
        effect the profile :math:`f(\theta, s(\theta))`, whose Hessian is about :math:`H - K`,
        with :math:`c_k = \sum_i w_i J_i^\top W_i G_{k,i} W_i r_i` (the derivative of the
        gradient in :math:`s_k`) and :math:`H_s` the variances' observed information. It leaves
        out how the restricted-likelihood correction and the adjoints move with X, Y, Z (about
        5% of :math:`ds/d\theta`), so the convergence stays linear, but faster than with H alone.
        ``None`` unless A's and C's scales are estimated.
        """
        if self.mode != "ABC":
            return None
        return self.variances.coupling()

    def leaves_early(self, Ts, decrement):
        """For ``"auto"``: whether the B-only fit can stop at Ts for A's and C's scales to be
        estimated.

        Once the remaining step is below one standard error, the score test is taken once; where
        it exceeds twice :data:`ABC_SCORE_THRESHOLD` (the statistic changes by far less over the
        last standard error: measured below 30%), the test at the B-only fit would find the noise
        too, and its last iterations would be spent on a fit that is not the result.
        """
        if not self.auto or self._early_score is not None or decrement > _EARLY_DECREMENT:
            return False
        self._early_score = self.abc_score(Ts)
        return self._early_score > 2 * ABC_SCORE_THRESHOLD

    def diagnostics(self):
        """``{"noise": ...}``: the scales used (estimated or given), per-axis standard
        deviations."""
        n = self.noise
        return {
            "noise": {
                **n.to_dict(),
                "estimated": self.estimated,
                "estimated_components": self.mode,
                "units": NOISE_UNITS,
                "B_rotation_deg": float(rad_to_deg(n.B[0])),
                "B_translation_mm": float(m_to_mm(n.B[1])),
            }
        }

    # -- A's and C's noise: the score test and the escalation ("auto") -----------------------------

    def abc_score(self, Ts):
        """Score statistic for A and C rotation noise at the B-only fit Ts
        (:func:`relax.variance.component_score_test`)."""
        if self._last is not None and self._last.Ts is Ts:
            raw = self._last.raw
            H = self.normal_equations(raw)[
                0
            ]  # the information at B's scales, as the solver used it
        else:
            raw = self.evaluate(Ts)
            H = self._diagonal().normal(raw)[0]
        w = np.ones(len(raw[0])) if self.w is None else self.w
        # what the fit of A's and C's scales starts from at the same residuals
        self._tested = score_test_at(raw, Ts[0], Ts[2], H, self.noise.B, w)
        return self._tested.statistic

    def final_score(self, Ts, left_early):
        """The score statistic of the B-only fit ending at Ts: the one the solver left at
        (``left_early``, :meth:`leaves_early`), else the test at Ts."""
        return self._early_score if left_early else self.abc_score(Ts)

    def residuals_at(self, Ts):
        """The raw residuals at Ts where it is the last accepted iterate, else None."""
        return self._last.raw if self._last is not None and self._last.Ts is Ts else None

    def with_components(self):
        """The ``"ABC"`` problem on the same data, starting from this fit's B scales (and its score
        test's terms)."""
        return TangentProblem(
            self.data, "ABC", self.sw, start=self.noise, tdata=self.tdata, tested=self._tested
        )

    # -- the variances (``"ABC"``) ---------------------------------------------------------------

    @property
    def components(self):
        """The variances (4,) of :data:`relax.variance.COMPONENTS` after the last reweighting
        (``"ABC"``), None before; set it to warm-start them."""
        return self.variances.components

    @components.setter
    def components(self, value):
        self.variances.components = value

    @property
    def G(self):
        """The components (4, n, 6, 6) at the last reweighting
        (:func:`relax.variance.variance_components`)."""
        return self.variances.G

    @property
    def D(self):
        """The restricted-likelihood correction D (n, 6, 6) of the last variance step."""
        return absorbed(self._last.raw[1], self.variances.terms.Hinv)

    def _fit_components(self, Ts, raw):
        """B rotation, (all) translation, A and C rotation variances at Ts; returns the
        weighting."""
        tested = self._tested if self._tested is not None and self._tested.raw is raw else None
        r, J, P = raw
        factors = tested.factors if tested else _Factors.at(Ts[0], Ts[2], P)
        if self.noise is None:
            self.noise = NoiseModel(B=estimate_noise_scales(r, weights=self.w))
        S_emp = tested.S_emp if tested else None
        t, step = self.variances.update(factors, r, J, self.noise, S_emp)
        if step is not None:
            weighting = Linearized(t, step, raw)
        else:
            weighting = Dense(t.W if self.w is None else t.W * self.w[:, None, None])
        s = np.sqrt(self.variances.components)
        self.noise = NoiseModel._trusted(
            B=(s[0], s[1]), A=(s[2], 0.0) if s[2] > 0 else None, C=(s[3], 0.0) if s[3] > 0 else None
        )
        return weighting

    # -- B's scales ------------------------------------------------------------------------------

    def _profiled_b(self, sums, grams):
        """B's profiled scales; sets :attr:`leverage`.

        The degrees of freedom each part gave to the fit (hat-matrix trace over its rows) depend
        on the scales only through their ratio: two passes from the even split settle them.
        """
        for _ in range(1 if self.leverage is not None else 2):
            self.leverage = leverage(grams, profiled_scales(sums, leverage=self.leverage))
        return profiled_scales(sums, leverage=self.leverage)

    def _diagonal(self, grams=None):
        """The weighting of B's scales alone (``grams``: of :func:`~relax.refiner.scales.gram`)."""
        return Diagonal(np.repeat(1.0 / np.square(self.noise.B), 3), self.w, grams)

    def _whitening(self):
        """The factors L_i of the current weighting: (1 or n, 6) diagonal, or (n, 6, 6)."""
        if self.noise.b_only:
            L = np.repeat(1.0 / np.asarray(self.noise.B), 3)[None, :]  # diagonal: (1, 6)
            return L if self.sw is None else L * self.sw[:, None]
        Ts, (_, _, P) = self._last
        L = self.noise.whitening(self.data.A, Ts[0], Ts[2], P)
        return L if self.sw is None else L * self.sw[:, None, None]
