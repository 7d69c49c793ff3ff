r"""The one residual and Jacobian kernel of every chain, vectorised over the measurements.

With :math:`\hat S = F_1 \cdots F_m` (:attr:`relax.chain.Chain.predicted`) and the suffix
products :math:`P_j = F_j \cdots F_m`, a right perturbation of an unknown U at position j,
:math:`U \mapsto U\exp(\delta^\wedge)`, moves :math:`\hat S` to
:math:`\hat S\exp\big((\mathrm{Ad}_{P_{j+1}^{-1}}\delta)^\wedge\big)`; at an inverted position
(:math:`F_j = U^{-1} \mapsto \exp(-\delta^\wedge)U^{-1}`) to
:math:`\hat S\exp\big(-(\mathrm{Ad}_{P_j^{-1}}\delta)^\wedge\big)`. With
:math:`r = \log(S^{-1}\hat S)^\vee`, :math:`\partial r/\partial\delta = \pm J_r^{-1}(r)
\mathrm{Ad}_{(\cdot)^{-1}}`, summed over an unknown's positions (``"A X = X B"``). At
:math:`j = 0` the inverted case is :math:`-J_l^{-1}(r)\mathrm{Ad}_{S^{-1}}`, as
:math:`J_r^{-1}(r)\mathrm{Ad}_{\exp(-r)} = J_l^{-1}(r)` and :math:`\hat S = S\exp(r)`: the
measurements' adjoints are formed once per data set. The same adjoints, at a stream's own
positions, give how its noise reaches the residual (:meth:`ChainKernel.stream_jacobians`).

Runs of consecutive known factors are multiplied once per data set, so a call costs one 4x4
product per unknown and per run, the SE(3) log, and the adjoints the unknowns need.
"""

from __future__ import annotations

import numpy as np

from ..se3 import _jac_right_inv, _log_se3, adjoint, inverse_transform

__all__ = ["ChainKernel"]


class _Run:
    """A run of consecutive known factors, multiplied once: ``M`` (n, 4, 4)."""

    known = True

    def __init__(self, M):
        self.M = M
        self._ad = None

    @property
    def ad_inv(self):
        """:math:`\\mathrm{Ad}_{M^{-1}}` (n, 6, 6), formed on first use."""
        if self._ad is None:
            self._ad = adjoint(inverse_transform(self.M))
        return self._ad


class _Slot:
    """An unknown at one position: its index among the chain's unknowns, inverted or not."""

    known = False

    def __init__(self, k, inverted):
        self.k, self.inverted = k, inverted


def _factor_values(factor, streams):
    T = streams[factor.name]
    return inverse_transform(T) if factor.inverted else np.asarray(T, dtype=float)


class ChainKernel:
    r"""Residuals :math:`r_i = \log(S_i^{-1}\hat S_i)^\vee` (n, 6) of a chain and their Jacobians.

    Parameters
    ----------
    chain : relax.chain.Chain
    streams : mapping of str to ndarray, shape (n, 4, 4)
        Every stream of the chain, validated by the caller.
    """

    def __init__(self, chain, streams):
        self.chain = chain
        self.n = len(streams[chain.measured])
        self.S_inv = inverse_transform(streams[chain.measured])
        self._ad_S = None
        items, run = [], None
        for f in chain.predicted:
            if f.known:
                T = _factor_values(f, streams)
                run = T if run is None else run @ T
                continue
            if run is not None:
                items.append(_Run(run))
                run = None
            items.append(_Slot(chain.unknowns.index(f.name), f.inverted))
        if run is not None:
            items.append(_Run(run))
        self.items = tuple(items)
        slots = [j for j, it in enumerate(items) if not it.known]
        # The suffix adjoints are needed down to the leftmost unknown that reads one (position 0
        # inverted reads the measurements' own).
        self._stop = min(
            (
                j if items[j].inverted else j + 1
                for j in slots
                if not (j == 0 and items[j].inverted)
            ),
            default=len(items),
        )
        self._counts = np.bincount([items[j].k for j in slots], minlength=len(chain.unknowns))
        self._left = bool(slots) and slots[0] == 0 and items[0].inverted

    @property
    def ad_S_inv(self):
        """:math:`\\mathrm{Ad}_{S^{-1}}` (n, 6, 6), formed on first use."""
        if self._ad_S is None:
            self._ad_S = adjoint(self.S_inv)
        return self._ad_S

    def predict(self, Ts):
        """:math:`\\hat S` (n, 4, 4) at the unknowns ``Ts`` (k, 4, 4)."""
        return self._suffixes(Ts)[0][0]

    def _suffixes(self, Ts):
        vals, P, out = [], None, [None] * len(self.items)
        for j in range(len(self.items) - 1, -1, -1):
            it = self.items[j]
            F = it.M if it.known else (inverse_transform(Ts[it.k]) if it.inverted else Ts[it.k])
            P = F if P is None else F @ P
            out[j] = P
            vals.append(F)
        return out, vals

    def evaluate(self, Ts, jacobian=True):
        """Residuals (n, 6), Jacobian (n, 6, 6k) in the unknowns' right perturbations (None
        unless ``jacobian``), and :math:`\\hat S` (n, 4, 4)."""
        suffix, _ = self._suffixes(Ts)
        P = suffix[0]
        r, th2, c = _log_se3(self.S_inv @ P)
        if not jacobian:
            return r, None, P
        JJ = _jac_right_inv(r, th2, c, left=self._left)
        Jr = JJ[:, 0] if self._left else JJ
        blocks = [None] * len(self.chain.unknowns)
        ad = None  # Ad of the inverse of the suffix after position j (None: the identity)
        for j in range(len(self.items) - 1, -1, -1):
            it = self.items[j]
            if not it.known and not it.inverted:
                self._add(blocks, it.k, Jr if ad is None else Jr @ ad)
            if j < self._stop:
                if not it.known and it.inverted and j == 0:
                    self._add(blocks, it.k, -(JJ[:, 1] @ self.ad_S_inv))
                continue
            step = (
                it.ad_inv
                if it.known
                else adjoint(Ts[it.k] if it.inverted else inverse_transform(Ts[it.k]))
            )
            ad = step if ad is None else ad @ step
            if not it.known and it.inverted:
                self._add(blocks, it.k, -(Jr @ ad))
        n = len(r)
        J = np.concatenate([np.broadcast_to(b, (n, 6, 6)) for b in blocks], axis=-1)
        return r, J, P

    def _add(self, blocks, k, value):
        blocks[k] = value if blocks[k] is None else blocks[k] + value

    def stream_jacobians(self, Ts, streams):
        r"""How each stream's right perturbation moves the residual, to first order at small
        residuals: ``{name: G}`` with G (n, 6, 6), :math:`r \approx r_0 + G\,\varepsilon`.

        The measured stream's is :math:`-I`; the others are :math:`\pm\mathrm{Ad}` of their
        suffix's inverse, as for the unknowns (no :math:`J_r^{-1}(r)` factor, as the noise
        model's covariances are first order).

        Parameters
        ----------
        Ts : ndarray, shape (k, 4, 4)
        streams : mapping of str to ndarray, shape (n, 4, 4)
        """
        factors = self.chain.predicted
        out = {self.chain.measured: -np.broadcast_to(np.eye(6), (self.n, 6, 6))}
        ad = np.broadcast_to(np.eye(6), (self.n, 6, 6))
        for f in reversed(factors):
            if f.known:
                T = np.asarray(streams[f.name], dtype=float)
            else:
                T = Ts[self.chain.unknowns.index(f.name)]
            if f.known and not f.inverted:
                G = ad
            ad = ad @ adjoint(T if f.inverted else inverse_transform(T))
            if f.known and f.inverted:
                G = -ad
            if f.known:
                out[f.name] = out[f.name] + G if f.name in out else G
        return out
