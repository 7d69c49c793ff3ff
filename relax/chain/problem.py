r"""The maximum-likelihood problem of any chain, for the shared solver (:mod:`relax.refiner.lm`).

Each residual :math:`r_i = \log(S_i^{-1}\hat S_i)^\vee` is whitened by its covariance

.. math::

    \Sigma_i = \Sigma_S + \sum_{T \ne S} G_{T,i}\,\Sigma_T\,G_{T,i}^\top,

with :math:`G_T` how stream T's right perturbation reaches the residual
(:meth:`relax.chain.ChainKernel.stream_jacobians`): the noise model of
:mod:`relax.noise`, written for every stream of every chain. The measured stream's per-axis
scales are given or, by default, profiled: reset to their closed-form values after every
accepted step (:mod:`relax.refiner.scales`, a majorize–minimize scheme), with the degrees of
freedom each part gave to the fit; the other streams' scales are given (or exact).
"""

from __future__ import annotations

import numpy as np

from ..refiner.problem import Problem
from ..refiner.scales import gram, leverage, profiled_scales, sums_of_squares
from ..refiner.weighting import Dense, Diagonal

__all__ = ["ChainProblem", "stream_covariances"]


def _diag(pair):
    return np.repeat(np.square(np.asarray(pair, dtype=float)), 3)


def stream_covariances(kernel, Ts, streams, scales):
    r"""Residual covariances (n, 6, 6) :math:`\Sigma_i` under per-stream scales.

    Parameters
    ----------
    kernel : relax.chain.ChainKernel
    Ts : ndarray, shape (k, 4, 4)
    streams : mapping of str to ndarray, shape (n, 4, 4)
    scales : mapping of str to (float, float)
        ``(rotation [rad], translation [m])`` per stream; the measured one is required, a
        stream left out is exact.
    """
    S = kernel.chain.measured
    Sigma = np.broadcast_to(np.diag(_diag(scales[S])), (kernel.n, 6, 6)).copy()
    others = {k: v for k, v in scales.items() if k != S and v is not None}
    if others:
        G = kernel.stream_jacobians(Ts, streams)
        for name, pair in others.items():
            Sigma += (G[name] * _diag(pair)[None, None, :]) @ G[name].swapaxes(-1, -2)
    return Sigma


class ChainProblem(Problem):
    """The ``"ml"`` problem of a chain: residuals at the measured stream, whitened.

    Parameters
    ----------
    kernel : relax.chain.ChainKernel
    streams : mapping of str to ndarray, shape (n, 4, 4)
    scales : mapping of str to (float, float), optional
        Given per-stream scales (rad, m); without the measured stream's, its scales are
        profiled (estimated with the unknowns).
    sw : ndarray, shape (n,), optional
        Square-root weights of the measurements (robust reweighting).
    """

    unit_variance = True

    def __init__(self, kernel, streams, scales=None, sw=None):
        self.kernel, self.streams, self.sw = kernel, streams, sw
        self.w = None if sw is None else sw**2
        scales = dict(scales or {})
        S = kernel.chain.measured
        self.estimated = scales.get(S) is None
        self.scales = scales
        self.leverage = None
        self.weighting = None
        self._free = np.ones(kernel.chain.n_params, bool)
        self._W = None

    @property
    def free(self):
        return self._free

    @property
    def fixed_weighting(self):
        return not self.estimated and not self._others()

    def _others(self):
        S = self.kernel.chain.measured
        return {k: v for k, v in self.scales.items() if k != S and v is not None}

    def evaluate(self, Ts):
        return self.kernel.evaluate(Ts)

    def reweight(self, Ts, raw):
        r, J, _ = raw
        self._W = None
        grams = None
        S = self.kernel.chain.measured
        if self.estimated:
            grams = gram(J, self.sw)
            sums = sums_of_squares(r, self.w)
            p = J.shape[-1]
            for _ in range(1 if self.leverage is not None else 2):
                self.leverage = leverage(grams, profiled_scales(sums, p, self.leverage))
            self.scales[S] = profiled_scales(sums, p, self.leverage)
        if not self._others():
            self.weighting = Diagonal(1.0 / _diag(self.scales[S]), self.w, grams)
            return
        W = np.linalg.inv(stream_covariances(self.kernel, Ts, self.streams, self.scales))
        self._W = W
        self.weighting = Dense(W if self.w is None else W * self.w[:, None, None])

    def normal_equations(self, raw):
        return self.weighting.normal(raw)

    def cost(self, raw):
        return self.weighting.cost(raw[0])

    def weigh(self, raw, jacobian=True):
        r, J, _ = raw
        if self._W is None:
            L = 1.0 / np.sqrt(_diag(self.scales[self.kernel.chain.measured]))[None, :]
            L = L if self.sw is None else L * self.sw[:, None]
            rw = (r * L).ravel()
            return rw, (J * L[:, :, None]).reshape(-1, J.shape[-1]) if jacobian else None
        L = np.linalg.cholesky(self._W).swapaxes(-1, -2)  # L^T L = W
        if self.sw is not None:
            L = L * self.sw[:, None, None]
        rw = np.einsum("nij,nj->ni", L, r).ravel()
        return rw, (L @ J).reshape(-1, J.shape[-1]) if jacobian else None

    def diagnostics(self):
        S = self.kernel.chain.measured
        return {
            "noise": {
                "scales": {
                    k: None if v is None else [float(x) for x in v] for k, v in self.scales.items()
                },
                "measured": S,
                "estimated": [S] if self.estimated else [],
                "units": "rad, m (per-axis standard deviations)",
            }
        }
