r"""The likelihood of the posterior with unknown robot noise: B's, A's and C's scales sampled.

Each residual's covariance is the ML refiner's (``relax.refine(noise="ABC")``),
:math:`\Sigma_i(s) = \sum_k s_k G_{k,i}` over the four identifiable variance components of
:data:`relax.variance.COMPONENTS` (B's rotation, the translation of A, B and C together, A's
rotation, C's rotation), with the factors :math:`G_{k,i}` evaluated once at the refined estimate,
as the fixed-noise posterior evaluates its whitening there. In the blocks
:math:`\Sigma_i = [[aI, Q_i^\top], [Q_i, R_i]]` (:class:`relax.variance.components._Factors`),

.. math::

    r_i^\top\Sigma_i^{-1}r_i = \frac{|\omega_i|^2}{a} + u_i^\top K_i^{-1}u_i,\quad
    u_i = v_i - Q_i\omega_i/a,\quad K_i = R_i - Q_iQ_i^\top/a,\quad
    \log\det\Sigma_i = 3\log a + \log\det K_i,

so one walker costs a 3x3 determinant and adjugate per measurement, vectorised over walkers.

Priors, in the sampled coordinates :math:`u_k = \log\sigma_k`: every scale gets the uniform prior on
:math:`\sigma` (Gelman 2006, https://doi.org/10.1214/06-BA117A), a density :math:`e^{u}` in
:math:`u`, proper at zero where the scale-invariant :math:`1/\sigma` is not. Zero is where any of
them can sit, or be pushed: the lever arms of A's and C's rotation noise (metres) can explain
the translation residuals alone, leaving the translation's own scale unbounded below; A's or
C's scale may be zero; and C's rotation noise, whose lever arm (the translation of
:math:`Z^{-1}`) is short, can stand in for B's, so the likelihood stays positive as B's rotation
scale goes to zero. With :math:`1/\sigma` on B's (flat in :math:`u`, as in the B-only posterior,
where the likelihood does vanish there) the posterior then had a plateau in :math:`u` down to
the lower bound, whose mass grew with the bound's distance and which the walkers crossed slowly
(``docs/uncertainty.md``). B's rotation scale is sampled in logs, the others as they are (their
posterior may reach zero, where a log would stretch it without end). All four are bounded to
:math:`[10^{-9}, 10^{3}]`.
"""

from __future__ import annotations

import numpy as np

from relax.variance import component_information
from relax.variance.components import _Factors

__all__ = ["ComponentLikelihood", "NOISE_NAMES"]

#: Names of the sampled scale coordinates, in order (rad, m): B's rotation scale in logs, the
#: others as they are (their posterior may reach zero, where a log would stretch it without end).
NOISE_NAMES = ("log_sigma_B_r", "sigma_t", "sigma_A_r", "sigma_C_r")

#: Smallest proposal scale of A's and C's rotation noise, as a fraction of B's: an estimate at
#: zero would give the Laplace proposal no width in log sigma.
_PROPOSAL_FLOOR = 0.1


#: The six entries (row, column) of a symmetric 3x3 matrix: 00, 01, 02, 11, 12, 22.
_UPPER = (np.array([0, 0, 0, 1, 1, 2]), np.array([0, 1, 2, 1, 2, 2]))


def _det_quad3(K, u):
    """Determinants and ``u^T adj(S) u`` (both of shape S) of symmetric 3x3 matrices given by
    their :data:`_UPPER` entries ``K`` (6, *S), entry first, with ``u`` (3, *S)."""
    a, b, c, d, e, f = K
    A, B, C = d * f - e * e, c * e - b * f, b * e - c * d
    D, E, F = a * f - c * c, b * c - a * e, a * d - b * b
    x, y, z = u
    quad = A * x * x + D * y * y + F * z * z + 2.0 * (B * x * y + C * x * z + E * y * z)
    return a * A + b * B + c * C, quad


class ComponentLikelihood:
    """Gaussian log-likelihood of tangent residuals for many rows of variance components.

    Parameters
    ----------
    factors : relax.variance.components._Factors
        The components' factors at the refined estimate.
    """

    def __init__(self, factors: _Factors):
        self.factors = factors
        n = factors.T2.shape[0]
        self.T2 = factors.T2  # (n, 3, 3)
        self.T3 = np.broadcast_to(factors.T3, (n, 3, 3))
        # the upper entries (n, 6) of the three matrices the Schur complement K is made of
        self.TT2, self.TT3, self.C23 = (
            np.ascontiguousarray(np.broadcast_to(M, (n, 3, 3))[:, _UPPER[0], _UPPER[1]])
            for M in (factors.TT2, factors.TT3, factors.C23)
        )
        self._eye = np.eye(3)[_UPPER]
        # entry first for walkers along the last axis: K's four terms as the columns of one
        # (6 n, 4) matrix (K of every walker is one product), T2 and T3 as (3, 3, n, 1)
        self._K_terms = np.stack(
            [self.TT2.T, self.TT3.T, self.C23.T, np.broadcast_to(self._eye[:, None], (6, n))], -1
        ).reshape(6 * n, 4)
        self._T2, self._T3 = (
            np.ascontiguousarray(M.transpose(1, 2, 0))[..., None] for M in (self.T2, self.T3)
        )

    @classmethod
    def at(cls, X, Z, B_pred):
        """At the estimate (X, Z) with the predicted B (n, 4, 4)."""
        return cls(_Factors.at(X, Z, B_pred))

    def log_likelihood(self, r, s):
        r""":math:`-\tfrac12\sum_i(\log\det\Sigma_i(s) + r_i^\top\Sigma_i(s)^{-1}r_i)`.

        Parameters
        ----------
        r : ndarray, shape (K, n, 6)
            Residuals, one row of measurements per walker.
        s : ndarray, shape (K, 4)
            Variances of :data:`relax.variance.COMPONENTS`, per walker.

        Returns
        -------
        ndarray, shape (K,)
        """
        return self.log_likelihood_entry_first(np.asarray(r).transpose(2, 1, 0), s)

    def log_likelihood_entry_first(self, r, s):
        """:meth:`log_likelihood` of residuals given entry first, ``r`` (6, n, K): the sampler's
        layout (:mod:`.kernel`), where every operation is one pass over contiguous (n, K)."""
        s = np.asarray(s, dtype=float)
        s0, s1, s2, s3 = s.T  # (K,) each, broadcast over the measurements
        a = s0 + s2 + s3
        n = r.shape[1]
        coef = np.stack([s2 - s2 * s2 / a, s3 - s3 * s3 / a, -(s2 * s3 / a), s1])  # (4, K)
        K = (self._K_terms @ coef).reshape(6, n, -1)
        w, v = r[:3], r[3:]
        T2, T3 = self._T2, self._T3
        Qw = (s2 / a) * (T2[:, 0] * w[0] + T2[:, 1] * w[1] + T2[:, 2] * w[2])
        Qw += (s3 / a) * (T3[:, 0] * w[0] + T3[:, 1] * w[1] + T3[:, 2] * w[2])
        det, quad = _det_quad3(K, v - Qw)
        total = np.sum(w * w, axis=(0, 1)) / a + np.sum(quad / det, axis=0)
        logdet = 3.0 * n * np.log(a) + np.sum(np.log(np.maximum(det, 1e-300)), axis=0)
        return np.where(np.all(det > 0, axis=0), -0.5 * (logdet + total), -np.inf)

    def covariances(self, s):
        """Residual covariances (n, 6, 6) at one row of variances ``s`` (4,)."""
        return self.factors.covariances(np.asarray(s, dtype=float))

    def log_sigma_laplace(self, s, weights=None):
        r"""Proposal mean (4,) and covariance (4, 4) of :math:`u = \log\sigma` at variances ``s``.

        The inverse Fisher information of the variances carried to :math:`u`
        (:math:`ds/du = 2s`); A's and C's scales are first raised to at least
        ``_PROPOSAL_FLOOR`` of B's rotation scale, so that an estimate at zero still gives the
        proposal a width, and no standard deviation of ``u`` exceeds one. Only the sampler's
        speed and the Laplace approximation depend on this, never what the sampler samples.
        """
        s = np.asarray(s, dtype=float).copy()
        s[2:] = np.maximum(s[2:], _PROPOSAL_FLOOR**2 * s[0])
        G = np.moveaxis(self.factors.g.reshape(-1, 6, 4, 3), 2, 0)
        F = component_information(s, G @ G.swapaxes(-1, -2), weights)
        J = np.diag(2.0 * s)
        cov = np.linalg.inv(J @ F @ J)
        # A scale the data leave near zero has a log without bound below: its Gaussian is no
        # approximation there, so its standard deviation in the log is capped at one (a factor
        # e either way), correlations kept.
        cap = np.minimum(1.0, 1.0 / np.sqrt(np.diag(cov)))
        return 0.5 * np.log(s), cov * np.outer(cap, cap)
