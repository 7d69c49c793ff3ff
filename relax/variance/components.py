r"""The variance components of the residual covariance and their public estimators.

With the unit-variance covariances :math:`G_{k,i}` of :data:`COMPONENTS`
(:func:`variance_components`), each residual's covariance is
:math:`\Sigma_i(s) = \sum_k s_k G_{k,i}`; :class:`_Factors` holds them factored
(:meth:`relax.noise.NoiseModel.covariances` is computed from it) and :class:`_ComponentTerms`
what the scoring shares at one ``s``.
"""

from __future__ import annotations

import numpy as np

from ..se3 import _inverse_translation
from ..so3 import hat

__all__ = [
    "COMPONENTS",
    "variance_components",
    "fit_variance_components",
    "component_score_test",
    "component_information",
    "component_hessian",
]

#: The variance components estimated from data: B rotation, B (all) translation, A rotation, C
#: rotation.
COMPONENTS = ("B_rotation", "B_translation", "A_rotation", "C_rotation")


def _model_variances(noise):
    r"""The :data:`COMPONENTS` variances (4,) of a :class:`NoiseModel`: translation noise of A and
    C adds to B's (:math:`\mathrm{Ad}\,E_v\mathrm{Ad}^\top = E_v`), their rotation noise is its
    own component."""

    def sq(pair):
        return (0.0, 0.0) if pair is None else (pair[0] ** 2, pair[1] ** 2)

    (br, bt), (ar, at), (cr, ct) = sq(noise.B), sq(noise.A), sq(noise.C)
    return np.array([br, bt + at + ct, ar, cr])


def variance_components(A, X, Z, B_pred) -> np.ndarray:
    r"""Per-measurement covariance of a unit variance of each of :data:`COMPONENTS`, (4, n, 6, 6).

    :math:`\Sigma_i = \sum_k s_k G_{k,i}` reproduces :meth:`NoiseModel.covariances` for
    ``B=(sqrt(s0), sqrt(s1)), A=(sqrt(s2), 0), C=(sqrt(s3), 0)``. With
    :math:`\mathrm{Ad}_T = [[R, 0], [[t]_\times R, R]]` the rotations cancel in
    :math:`\mathrm{Ad}_T E_\omega \mathrm{Ad}_T^\top = [[I, [t]_\times^\top], [[t]_\times,
    [t]_\times[t]_\times^\top]]`: the A and C components depend only on the translations of
    :math:`(X\hat B_i)^{-1}` and of :math:`Z^{-1}` (:class:`_Factors`).
    """
    g = np.moveaxis(_Factors.at(X, Z, B_pred).g.reshape(-1, 6, 4, 3), 2, 0)
    return g @ g.swapaxes(-1, -2)


_I3 = np.eye(3)


def _inverse_sym3(S):
    """Inverses of symmetric (..., 3, 3) by the adjugate (one pass of elementwise products)."""
    a, b, c = S[..., 0, 0], S[..., 0, 1], S[..., 0, 2]
    d, e, f = S[..., 1, 1], S[..., 1, 2], S[..., 2, 2]
    A, B, C = d * f - e * e, c * e - b * f, b * e - c * d
    D, E, F = a * f - c * c, b * c - a * e, a * d - b * b
    inv = np.stack([A, B, C, B, D, E, C, E, F], -1) / (a * A + b * B + c * C)[..., None]
    return inv.reshape(S.shape)


def _hat_gram(t):
    r""":math:`[t]_\times[t]_\times^\top = |t|^2 I - tt^\top` (n, 3, 3) from ``t`` (n, 3)
    elementwise (n products of 3x3 matrices cost several times more), each diagonal entry the
    sum of the other two squares, as the product sums them (equal to it within 1 ulp)."""
    out = t[:, :, None] * -t[:, None, :]
    sq = t * t
    i = np.arange(3)
    out[:, i, i] = sq[:, [1, 0, 0]] + sq[:, [2, 2, 1]]
    return out


class _Factors:
    r"""Factors :math:`g_k` with :math:`G_k = g_k g_k^\top` of the four components, side by side:
    ``g`` (n, 6, 12).

    :math:`g_0 = [I; 0]`, :math:`g_1 = [0; I]`, :math:`g_2 = [I; T_{2,i}]`,
    :math:`g_3 = [I; T_{3,i}]`, with :math:`T = [t]_\times` of the translations of
    :math:`(X\hat B_i)^{-1}` and of :math:`Z^{-1}` (:func:`variance_components`). So
    :math:`\Sigma_i(s) = [[aI, Q_i^\top], [Q_i, R_i]]` with :math:`a = s_0 + s_2 + s_3`,
    :math:`Q = s_2 T_2 + s_3 T_3`, :math:`R = s_1 I + s_2 T_2T_2^\top + s_3 T_3T_3^\top`: its
    inverse needs one 3x3 inverse (of the Schur complement) per measurement.
    """

    _TEMPLATE = np.zeros((6, 12))
    _TEMPLATE[:3, 0:3] = _TEMPLATE[3:, 3:6] = _TEMPLATE[:3, 6:9] = _TEMPLATE[:3, 9:12] = np.eye(3)

    def __init__(self, g, T2, T3, TT2=None):
        self.g, self.T2, self.T3 = g, T2, T3
        self.TT2 = T2 @ T2.swapaxes(-1, -2) if TT2 is None else TT2
        self.TT3 = T3 @ T3.swapaxes(-1, -2)
        if T3.ndim == 2:  # one Z for every row: one (3n, 3) by (3, 3) product, not n small ones
            T23 = (T2.reshape(-1, 3) @ T3.T).reshape(T2.shape)
        else:
            T23 = T2 @ T3.swapaxes(-1, -2)
        self.C23 = T23 + T23.swapaxes(-1, -2)

    @classmethod
    def from_translations(cls, t, z):
        """From the translations ``t`` (n, 3) of :math:`(X\\hat B_i)^{-1}` and ``z`` (3,) of
        :math:`Z^{-1}`."""
        T2, T3 = hat(t), hat(z)
        g = np.empty((t.shape[0], 6, 12))
        g[:] = cls._TEMPLATE
        g[:, 3:, 6:9] = T2
        g[:, 3:, 9:12] = T3
        return cls(g, T2, T3, _hat_gram(t))

    @classmethod
    def at(cls, X, Z, B_pred):
        r"""At the estimate: the translations of :math:`(X\hat B_i)^{-1} = \hat B_i^{-1}X^{-1}` and
        of
        :math:`Z^{-1}`."""
        return cls.from_translations(
            _inverse_translation(np.asarray(X, dtype=float) @ B_pred),
            _inverse_translation(np.asarray(Z, dtype=float)),
        )

    @classmethod
    def from_components(cls, G):
        """From components (4, n, 6, 6) of :func:`variance_components`: each :math:`G_k = g_k
        g_k^\\top` has
        the identity as its rotation (translation, for k = 1) block, so g_k is that block's columns
        of G_k."""
        G = np.asarray(G, dtype=float)
        if G.ndim != 4 or G.shape[0] != 4 or G.shape[2:] != (6, 6):
            raise ValueError(f"Expected `G` to have shape (4, n, 6, 6), got {G.shape}")
        g = np.concatenate([G[0][..., :3], G[1][..., 3:], G[2][..., :3], G[3][..., :3]], axis=-1)
        # The public functions take any G of this shape; the factorisation holds only for the
        # structure variance_components gives, so anything else is refused rather than misread.
        parts = g.reshape(g.shape[0], 6, 4, 3)
        if not np.allclose(np.einsum("nikc,njkc->knij", parts, parts), G, rtol=1e-10, atol=1e-12):
            raise ValueError(
                "Expected `G` from relax.variance.variance_components (G_k = g_k g_k^T with an "
                "identity block), got other matrices"
            )
        return cls(g, np.ascontiguousarray(g[:, 3:, 6:9]), np.ascontiguousarray(g[:, 3:, 9:12]))

    def covariances(self, s):
        r""":math:`\Sigma_i(s) = \sum_k s_k g_k g_k^\top`, (n, 6, 6)."""
        return (self.g * np.repeat(s, 3)) @ self.g.swapaxes(1, 2)

    def inverse(self, s):
        r""":math:`\Sigma_i(s)^{-1}` (n, 6, 6) by the Schur complement :math:`K = R - QQ^\top/a`,
        with
        :math:`QQ^\top` expanded in the products of :math:`T_2, T_3` formed once per estimate."""
        s0, s1, s2, s3 = (float(x) for x in s)
        a = s0 + s2 + s3
        K = (s2 - s2 * s2 / a) * self.TT2 + (s3 - s3 * s3 / a) * self.TT3 - (s2 * s3 / a) * self.C23
        K += s1 * _I3
        Ki = _inverse_sym3(K)
        Q = s2 * self.T2 + s3 * self.T3
        L = Ki @ (Q * (-1.0 / a))
        W = np.empty(self.g.shape[:-1] + (6,))
        W[:, 3:, 3:] = Ki
        W[:, 3:, :3] = L
        W[:, :3, 3:] = L.swapaxes(-1, -2)
        W[:, :3, :3] = (_I3 - Q.swapaxes(-1, -2) @ L) / a
        return W


def _block_sums(M):
    """Sums over the 3x3 blocks of (..., 12, 12): (..., 4, 4)."""
    return M.reshape(M.shape[:-2] + (4, 3, 4, 3)).sum(axis=(-3, -1))


class _ComponentTerms:
    r"""What the scoring, the information and the coupling share at one ``s``.

    With the factors :math:`g = [g_0 \dots g_3]` (:class:`_Factors`), :math:`W_i =
    \Sigma_i(s)^{-1}`,
    :math:`U_i = W_i g_i` (n, 6, 12) and :math:`M_i = g_i^\top W_i g_i` (n, 12, 12), every trace of
    the
    scoring is a sum over 3x3 blocks: :math:`\operatorname{tr}(W G_k W G_l) = |M_{kl}|_F^2` and,
    with
    :math:`N_i = U_i^\top S_i U_i`, :math:`\operatorname{tr}(W G_k W S) = \operatorname{tr} N_{kk}`
    and
    :math:`\operatorname{tr}(W G_k W G_l W S) = \langle M_{kl}, N_{kl}\rangle`.
    """

    def __init__(self, s, factors, w):
        self.s, self.factors, self.w = np.asarray(s, dtype=float), factors, w
        g = self.g = factors.g
        if self.s[2] == 0 and self.s[3] == 0:
            # B only: W = diag(d), the same for every measurement
            d = 1.0 / np.repeat(self.s[:2], 3)
            self.W = np.broadcast_to(np.diag(d), (g.shape[0], 6, 6))
            self.U = g * d[:, None]
        else:
            self.W = factors.inverse(self.s)
            self.U = self.W @ g
        self.M = g.swapaxes(1, 2) @ self.U
        # the information in X, Y, Z at these variances and its inverse, where a step forms them
        self.H = self.Hinv = None

    def fisher(self):
        r""":math:`F_{kl} = \tfrac12\sum_i w_i \operatorname{tr}(W_i G_{k,i} W_i G_{l,i})`, shape
        (4, 4)."""
        return 0.5 * _block_sums(np.einsum("n,nab,nab->ab", self.w, self.M, self.M))

    def sandwich(self, S_emp):
        """:math:`N_i = U_i^\\top S_i U_i` (n, 12, 12)."""
        return self.U.swapaxes(1, 2) @ (S_emp @ self.U)

    def sums(self, N):
        r"""From :math:`N_i`: the Fisher information F (4, 4), q (4,) and
        :math:`\sum_i w_i \operatorname{tr}(W G_k W G_l W S_i)` (4, 4), each one contraction over
        the
        measurements (no (n, 12, 12) temporaries)."""
        M, w = self.M, self.w
        F = 0.5 * _block_sums(np.einsum("n,nab,nab->ab", w, M, M))
        q = 0.5 * np.einsum("n,naa->a", w, N).reshape(4, 3).sum(axis=1)
        return F, q, _block_sums(np.einsum("n,nab,nab->ab", w, M, N))

    def score_terms(self, S_emp):
        r""":math:`q_k = \tfrac12\sum_i w_i \operatorname{tr}(W_i G_{k,i} W_i S_i)`, shape (4,)."""
        return 0.5 * np.einsum("n,naa->a", self.w, self.sandwich(S_emp)).reshape(4, 3).sum(axis=1)

    def hessian(self, S_emp):
        r"""Observed information :math:`-F_{kl} + \sum_i w_i \operatorname{tr}(W G_k W G_l W S_i)`,
        (4, 4)."""
        F, _, second = self.sums(self.sandwich(S_emp))
        return second - F


def _scoring_step(F, q, low):
    """Solve F s = q with s >= low: components that come out below their floor are fixed there and
    the others
    refitted."""
    free = np.ones(4, bool)
    while True:
        new = low.copy()
        new[free] = np.linalg.solve(
            F[np.ix_(free, free)], q[free] - F[np.ix_(free, ~free)] @ low[~free]
        )
        out = free & (new < low)
        if not out.any():
            return new
        free &= ~out


def _weights(weights, n):
    return np.ones(n) if weights is None else np.asarray(weights, dtype=float)


def component_information(s, G, weights=None) -> np.ndarray:
    """Fisher information (4, 4) of the variance components at ``s`` (see
    :func:`fit_variance_components`)."""
    return _ComponentTerms(s, _Factors.from_components(G), _weights(weights, G.shape[1])).fisher()


def component_hessian(s, G, r, absorbed=None, weights=None) -> np.ndarray:
    r"""Observed information (4, 4) of the variance components: the Hessian of
    :math:`\tfrac12\sum_i w_i(\log\det\Sigma_i + \operatorname{tr}(W_i S_i))` in s,
    :math:`-F_{kl} + \sum_i w_i \operatorname{tr}(W G_k W G_l W S_i)` with
    :math:`S_i = r_i r_i^\top + D_i`."""
    terms = _ComponentTerms(s, _Factors.from_components(G), _weights(weights, G.shape[1]))
    return terms.hessian(_empirical(r, absorbed))


def _empirical(r, absorbed):
    S = r[:, :, None] * r[:, None, :]
    return S if absorbed is None else S + absorbed


def component_score_test(r, G, b_variances, absorbed=None, weights=None) -> float:
    r"""Score statistic for A and C rotation noise at B-only variances (approximately
    :math:`\chi^2_2` without it).

    With :math:`U = q - F s_0` the score of the four components at
    :math:`s_0 = (b_r, b_t, 0, 0)` and the efficient score of the last two
    :math:`U_2 - F_{21}F_{11}^{-1}U_1`, the statistic is its quadratic form in the
    inverse of :math:`F_{22} - F_{21}F_{11}^{-1}F_{12}` (Rao's score test).
    """
    w = _weights(weights, r.shape[0])
    return _score_statistic(_Factors.from_components(G), _empirical(r, absorbed), b_variances, w)


def _score_statistic(factors, S_emp, b_variances, w):
    """:func:`component_score_test` from the factors of the components and r r^T + D."""
    s0 = np.array([b_variances[0], b_variances[1], 0.0, 0.0])
    terms = _ComponentTerms(s0, factors, w)
    F, q = terms.fisher(), terms.score_terms(S_emp)
    U = q - F @ s0
    F11, F12, F22 = F[:2, :2], F[:2, 2:], F[2:, 2:]
    K = np.linalg.solve(F11, F12)
    u = U[2:] - K.T @ U[:2]
    return float(u @ np.linalg.solve(F22 - F12.T @ K, u))


def fit_variance_components(
    r, G, absorbed=None, start=None, iterations=3, weights=None, floor_fraction=1e-6
):
    r"""Maximum-likelihood variances of :data:`COMPONENTS` from residuals, by Fisher scoring.

    With :math:`W_i = \Sigma_i(s)^{-1}`, each iteration solves :math:`F s = q`,

    .. math::

        F_{kl} = \tfrac12\sum_i \operatorname{tr}(W_i G_{k,i} W_i G_{l,i}),\qquad
        q_k = \tfrac12\sum_i \operatorname{tr}\big(W_i G_{k,i} W_i (r_i r_i^\top + D_i)\big),

    where :math:`D_i = J_i H^{-1} J_i^\top` (``absorbed``) adds back the variance
    the fit of X, Y, Z took from residual *i* (restricted-likelihood
    correction; the scalar analogue is the leverage in
    :func:`relax.refiner.estimate_noise_scales`). A and C components that come
    out negative are set to zero and the others refitted.

    Parameters
    ----------
    r : ndarray, shape (n, 6)
    G : ndarray, shape (4, n, 6, 6)
        From :func:`variance_components`.
    absorbed : ndarray, shape (n, 6, 6), optional
    start : ndarray, shape (4,), optional
        Warm start; default B-only variances from the residuals.
    iterations : int
    weights : ndarray, shape (n,), optional
        Frequency weights of the measurements.

    Returns
    -------
    ndarray, shape (4,)

    References
    ----------
    D. A. Harville, "Maximum likelihood approaches to variance component
    estimation and to related problems", JASA 72(358):320–338, 1977.
    https://doi.org/10.1080/01621459.1977.10480998
    """
    w = _weights(weights, r.shape[0])
    S_emp = _empirical(r, absorbed)
    if start is None:
        start = _trace_start(S_emp, w)
    start = np.asarray(start, dtype=float)
    low = _floor(start, floor_fraction)
    s = np.maximum(start, low)
    factors = _Factors.from_components(G)
    for _ in range(iterations):
        terms = _ComponentTerms(s, factors, w)
        s = _scoring_step(terms.fisher(), terms.score_terms(S_emp), low)
    return s


def _trace_start(S_emp, w):
    """B-only variances (rotation, translation, 0, 0) from the mean traces of the empirical
    covariances."""

    def tr(b):
        return float(w @ np.trace(b, axis1=1, axis2=2)) / (3 * w.sum())

    return np.array([tr(S_emp[:, :3, :3]), tr(S_emp[:, 3:, 3:]), 0.0, 0.0])


def _floor(start, floor_fraction=1e-6):
    """B's variances stay strictly positive (relative floor), A's and C's may reach zero."""
    return np.array([floor_fraction * start[0], floor_fraction * start[1], 0.0, 0.0])
