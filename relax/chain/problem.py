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

Variance components (``estimate``: other streams whose rotation noise is estimated too). With
:math:`E_\omega = \mathrm{diag}(I_3, 0)`, :math:`E_v = \mathrm{diag}(0, I_3)` the residual
covariance is :math:`\Sigma_i(s) = \Sigma_{0,i} + \sum_k s_k C_{k,i}` with the components

- :math:`C_0 = E_\omega`: the measured stream's rotation;
- :math:`C_1 = E_v`: the translation of every stream together; as every stream's map is
  :math:`\pm\mathrm{Ad}` and :math:`\mathrm{Ad}\,E_v\mathrm{Ad}^\top = E_v`, translation
  noise of the streams is not separately identifiable (:mod:`relax.noise`), so its sum is
  reported as the measured stream's translation and the others' as 0;
- :math:`C_k = G_{T,i} E_\omega G_{T,i}^\top` for each stream T of ``estimate``: its rotation,
  which reaches the residual through the lever arms;

and :math:`\Sigma_0` the given streams' part. After every accepted step the components take
the Förstner (Helmert-type) variance-component update, iterated to its fixed point at the step,

.. math::

    s_k \leftarrow s_k\,\frac{\sum_i w_i\, r_i^\top W_i C_{k,i} W_i r_i}
    {\sum_i w_i \operatorname{tr}(W_i C_{k,i}) -
     \operatorname{tr}\big(H^{-1}\sum_i w_i J_i^\top W_i C_{k,i} W_i J_i\big)},
    \qquad W_i = \Sigma_i(s)^{-1},\ H = \sum_i w_i J_i^\top W_i J_i

(the expected value of the numerator at the truth, to first order, with the degrees of freedom
the fit took: the denominator). With no ``estimate`` and no given other stream its fixed point
is the profiled scales above (:func:`relax.refiner.scales.profiled_scales` with the hat
matrix's leverage), which the tests check.

References
----------
W. Förstner, "Ein Verfahren zur Schätzung von Varianz- und Kovarianzkomponenten",
Allgemeine Vermessungs-Nachrichten 86, 1979; K.-R. Koch, *Parameter Estimation and Hypothesis
Testing in Linear Models*, Springer, 1999, section 3.6. https://doi.org/10.1007/978-3-662-03976-2
"""

from __future__ import annotations

import numpy as np

from ..refiner.problem import Problem
from ..refiner.scales import gram, leverage, profiled_scales, sums_of_squares
from ..refiner.weighting import Dense, Diagonal

__all__ = ["ChainProblem", "stream_covariances", "variance_components"]

#: Most fixed-point iterations of the variance-component update per accepted step, and the
#: relative change that ends them.
_VCE_ITERATIONS = 50
_VCE_TOL = 1e-8
_VARIANCE_FLOOR = 1e-30
_E_ROT = np.diag([1.0, 1, 1, 0, 0, 0])
_E_TRA = np.diag([0.0, 0, 0, 1, 1, 1])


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


def variance_components(kernel, Ts, streams, estimate):
    r"""The unit-variance components :math:`C_{k,i}` (k, n, 6, 6) of the module docstring.

    Parameters
    ----------
    kernel : relax.chain.ChainKernel
    Ts : ndarray, shape (k, 4, 4)
    streams : mapping of str to ndarray, shape (n, 4, 4)
    estimate : tuple of str
        Streams other than the measured one whose rotation noise is a component.

    Returns
    -------
    ndarray, shape (2 + len(estimate), n, 6, 6)
        The measured stream's rotation, the common translation, then each of ``estimate``.
    """
    n = kernel.n
    out = [np.broadcast_to(_E_ROT, (n, 6, 6)), np.broadcast_to(_E_TRA, (n, 6, 6))]
    if estimate:
        G = kernel.stream_jacobians(Ts, streams)
        out += [(G[name][:, :, :3] @ G[name][:, :, :3].swapaxes(-1, -2)) for name in estimate]
    return np.stack(out)


def _component_update(s, C, Sigma0, r, J, w):
    """One Förstner update of the components ``s`` (k,) (module docstring)."""
    W = np.linalg.inv(Sigma0 + np.tensordot(s, C, axes=1))
    ww = np.ones(len(r)) if w is None else w
    WJ = W @ J
    WJw = WJ * ww[:, None, None]
    p = J.shape[-1]
    Hinv = np.linalg.inv(J.reshape(-1, p).T @ WJw.reshape(-1, p))
    # the denominators as traces against w_i (W_i - W_i J_i H^-1 J_i^T W_i)
    P = W * ww[:, None, None] - (WJw @ Hinv) @ WJ.swapaxes(-1, -2)
    Wr = (W @ r[:, :, None])[..., 0]
    num = np.einsum("n,na,knab,nb->k", ww, Wr, C, Wr, optimize=True)
    den = np.einsum("nab,knba->k", P, C, optimize=True)
    return np.maximum(s * num / np.maximum(den, 1e-300), _VARIANCE_FLOOR)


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
    estimate : iterable of str, optional
        Streams other than the measured one whose rotation noise is estimated as a variance
        component, with the measured stream's rotation and the common translation (module
        docstring); their given scales, and the measured stream's, are then starting values.
    """

    unit_variance = True

    def __init__(self, kernel, streams, scales=None, sw=None, estimate=()):
        self.kernel, self.streams, self.sw = kernel, streams, sw
        self.w = None if sw is None else sw**2
        scales = dict(scales or {})
        S = kernel.chain.measured
        self.components = tuple(estimate)
        bad = [name for name in self.components if name == S or name not in streams]
        if bad:
            raise ValueError(
                f"Expected `estimate` to name streams of the chain other than the measured "
                f"{S!r} ({', '.join(n for n in kernel.chain.streams if n != S)}), got "
                f"{', '.join(map(repr, bad))}"
            )
        self._s = None
        self.estimated = scales.get(S) is None or bool(self.components)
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

    def _update_components(self, Ts, raw):
        r, J, _ = raw
        S = self.kernel.chain.measured
        if self._s is None:
            if self.scales.get(S) is None:  # start from the B-only profiled scales
                sums = sums_of_squares(r, self.w)
                self.scales[S] = profiled_scales(sums, J.shape[-1])
            start = [self.scales[S][0] ** 2, self.scales[S][1] ** 2]
            guess = (0.1 * self.scales[S][0], 0.0)  # a tenth of the measured stream's
            start += [(self.scales.get(k) or guess)[0] ** 2 for k in self.components]
            self._s = np.maximum(np.array(start), _VARIANCE_FLOOR)
        C = variance_components(self.kernel, Ts, self.streams, self.components)
        fixed = {k: v for k, v in self._others().items() if k not in self.components}
        Sigma0 = (
            stream_covariances(self.kernel, Ts, self.streams, {S: (0.0, 0.0), **fixed})
            if fixed
            else np.zeros((self.kernel.n, 6, 6))
        )
        for _ in range(_VCE_ITERATIONS):
            new = _component_update(self._s, C, Sigma0, r, J, self.w)
            done = np.max(np.abs(new - self._s) / self._s) < _VCE_TOL
            self._s = new
            if done:
                break
        root = np.sqrt(self._s)
        self.scales[S] = (float(root[0]), float(root[1]))
        for name, v in zip(self.components, root[2:], strict=True):
            self.scales[name] = (float(v), 0.0)

    def reweight(self, Ts, raw):
        r, J, _ = raw
        self._W = None
        grams = None
        S = self.kernel.chain.measured
        if self.components:
            self._update_components(Ts, raw)
        elif self.estimated:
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
                "estimated": ([S] if self.estimated else []) + list(self.components),
                "components": None
                if self._s is None
                else dict(
                    zip(
                        [f"{S}_rotation", "translation"]
                        + [f"{k}_rotation" for k in self.components],
                        self._s.tolist(),
                        strict=True,
                    )
                ),
                "units": "rad, m (per-axis standard deviations)",
            }
        }
