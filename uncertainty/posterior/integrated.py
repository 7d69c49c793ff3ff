r"""The Laplace approximation with unknown robot noise: the scales integrated out.

With B's, A's and C's noise scales unknown (``"components"`` mode), the posterior of
:math:`\delta` (X, Y, Z) is a mixture over the scales' coordinates :math:`c`
(:data:`.components.NOISE_NAMES`),

.. math::

    p(\delta\mid\mathcal D) = \int p(\delta\mid c, \mathcal D)\, p(c\mid\mathcal D)\,dc,

and its covariance is, by the law of total variance,

.. math::

    \operatorname{Cov}\delta = E_c\big[\mathcal I(c)^{-1}\big]
        + \operatorname{Cov}_c\big[m(c)\big],

the conditional covariance averaged over the scales plus the spread of the conditional mode
:math:`m(c)`: on the measured data the weighted least-squares solution moves with the weights
(the observed information has :math:`\delta`-scale cross terms, the expected one has none).
Both are approximated as INLA does (Rue, Martino & Chopin 2009,
https://doi.org/10.1111/j.1467-9868.2008.00700.x):

- given :math:`c`, :math:`\delta` is Gaussian with the Fisher information
  :math:`\mathcal I(c) = \sum_i J_i^\top\Sigma_i(c)^{-1}J_i` and the mode one Gauss–Newton step
  from the joint estimate, :math:`m(c) = -\mathcal I(c)^{-1}\sum_i J_i^\top\Sigma_i(c)^{-1}r_i`;
- the scales' marginal is the Laplace approximation of :math:`\int p(\delta, c\mid\mathcal D)
  d\delta`, :math:`\tilde p(c\mid\mathcal D) \propto p(m(c), c\mid\mathcal D)\,
  |\mathcal I(c)|^{-1/2}` (Tierney & Kadane 1986, https://doi.org/10.2307/2287670) — the exact
  log-posterior of the sampler at :math:`(m(c), c)`;
- the integral over :math:`c` by self-normalised importance sampling with :data:`DRAWS` fixed
  draws (the result is deterministic) from a defensive mixture (:func:`_proposal`) built on the
  Gaussian of :math:`\log\sigma` of
  :meth:`.components.ComponentLikelihood.log_sigma_laplace`, widened by :data:`WIDEN`.

This replaces the average of :math:`\mathcal I(c)^{-1}` over the restricted likelihood's
Gaussian of :math:`\log\sigma` alone, which is narrower than the scales' posterior where that
is skewed, and which left out :math:`\operatorname{Cov}_c[m(c)]`: on 20 sets of A, B and C
noise of unknown level at n = 40, emcee's variances were 0.85-1.25 times that correction's per
coordinate and are 0.92-1.06 times this one's (``docs/uncertainty.md``).
"""

from __future__ import annotations

import numpy as np

from relax.residuals import tangent_residuals

__all__ = ["integrated_laplace", "DRAWS", "WIDEN"]

#: Importance draws of the scales' coordinates.
DRAWS = 256
#: Degrees of freedom of the Student-t half of the proposal.
PROPOSAL_DOF = 4
#: Factor on the standard deviations of the scales' Gaussian proposal (heavier than the
#: restricted likelihood's Gaussian, so the posterior's skewed upper tail is reached).
WIDEN = 1.5


def integrated_laplace(model, draws=DRAWS, widen=WIDEN, seed=0):
    r"""Mean (22,) and covariance (22, 22) of the posterior with the scales integrated out.

    Parameters
    ----------
    model : PosteriorModel
        In ``"components"`` mode (B's, A's and C's scales unknown).
    draws : int
        Importance draws of the scales.
    widen : float
        Factor on the proposal's standard deviations.
    seed : int
        Seed of the (fixed) draws.

    Returns
    -------
    mean : ndarray, shape (22,)
        :math:`E[\delta]` (18, near zero: the joint estimate is the origin) and :math:`E[c]`.
    cov : ndarray, shape (22, 22)
        The covariance of the mixture: :math:`\delta` block as in the module docstring, the
        scales' block and the cross block the weighted moments of :math:`c` and :math:`m(c)`.
    effective_draws : float
        Kish's effective number of importance draws, :math:`1/\sum_j w_j^2`.
    """
    mean_u, cov_u = model.component_likelihood.log_sigma_laplace(model.variances_at_mode)
    coords, log_q = _proposal(mean_u, widen * widen * cov_u, int(draws), seed)
    # B's rotation is sampled as log sigma, the others as sigma (> 0; outside, weight zero)
    s = np.concatenate([np.exp(coords[:, :1]), coords[:, 1:]], axis=1) ** 2
    m, cov_m, logdet = _conditionals(model, s)
    theta = np.concatenate([m, coords], axis=1)
    log_w = model.log_prob(theta) - 0.5 * logdet - log_q
    w = np.exp(log_w - np.max(log_w))
    w /= w.sum()
    draws_all = np.concatenate([m, coords], axis=1)
    mean = w @ draws_all
    e = draws_all - mean
    cov = np.einsum("k,ki,kj->ij", w, e, e)
    cov[:18, :18] += np.einsum("k,kij->ij", w, cov_m)
    return mean, 0.5 * (cov + cov.T), float(1.0 / np.sum(w * w))


def _proposal(mean_u, cov_u, draws, seed):
    r"""Draws (K, 4) of the scales' coordinates and their log-density (K,), up to a constant.

    A defensive mixture (Hesterberg 1995, https://doi.org/10.1080/00401706.1995.10484303), half
    of the draws from each part: the Gaussian of :math:`u = \log\sigma`, which fits the bulk,
    and a Student-t (:data:`PROPOSAL_DOF` degrees of freedom) in the sampled coordinates
    (:math:`\sigma` itself for all but B's rotation) with the same centre and delta-method
    scale. The second keeps the weights bounded where the posterior reaches towards
    :math:`\sigma = 0` (a uniform prior on :math:`\sigma`; A's or C's scale weakly determined),
    which the log-normal alone reaches with vanishing density (one draw then carried the
    whole weight).
    """
    rng = np.random.default_rng(seed)
    half = draws // 2
    L = np.linalg.cholesky(cov_u)
    u = mean_u + rng.standard_normal((half, 4)) @ L.T
    first = np.concatenate([u[:, :1], np.exp(u[:, 1:])], axis=1)
    jac = np.r_[1.0, np.exp(mean_u[1:])]  # dc/du at the centre
    centre = np.r_[mean_u[0], np.exp(mean_u[1:])]
    Lc = L * jac[:, None]
    t = rng.standard_normal((draws - half, 4)) / np.sqrt(
        rng.chisquare(PROPOSAL_DOF, (draws - half, 1)) / PROPOSAL_DOF
    )
    coords = np.concatenate([first, centre + t @ Lc.T])
    # the two densities in the sampled coordinates (log|det L| terms kept: they differ)
    pos = np.all(coords[:, 1:] > 0, axis=1)
    uc = np.concatenate([coords[:, :1], np.log(np.where(pos[:, None], coords[:, 1:], 1.0))], 1)
    zu = np.linalg.solve(L, (uc - mean_u).T).T
    log_ln = -0.5 * np.sum(zu * zu, 1) - np.sum(np.log(np.abs(np.diag(L)))) - np.sum(uc[:, 1:], 1)
    log_ln = np.where(pos, log_ln, -np.inf)
    zc = np.linalg.solve(Lc, (coords - centre).T).T
    from scipy.special import gammaln  # here: scipy.special costs ~0.1 s to import

    nu, k = PROPOSAL_DOF, 4
    log_t = -0.5 * (nu + k) * np.log1p(np.sum(zc * zc, 1) / nu) - np.sum(np.log(np.diag(Lc)))
    log_t += gammaln(0.5 * (nu + k)) - gammaln(0.5 * nu) - 0.5 * k * np.log(nu)
    log_ln -= 0.5 * k * np.log(2.0)  # the Gaussian's (2 pi)^(-k/2) against the t's pi^(-k/2)
    return coords, np.logaddexp(log_ln, log_t)


def _conditionals(model, s, chunk=32):
    r"""Conditional modes (K, 18), covariances (K, 18, 18) and :math:`\log|\mathcal I|` (K,)
    of :math:`\delta` at rows of variances ``s`` (K, 4) of :data:`relax.variance.COMPONENTS`.

    In chunks of ``chunk`` rows: one row holds n whitened 6x18 Jacobians."""
    d = model.data
    r, J, _ = tangent_residuals(d.A, d.B, d.C, *model.transforms)
    g = model.component_likelihood.factors.g  # (n, 6, 12): Sigma_i(s) = g diag(s repeated 3x) g^T
    out = [], [], []
    for k in range(0, len(s), chunk):
        scale = np.repeat(s[k : k + chunk], 3, axis=1)[:, None, None, :]
        L = np.linalg.cholesky((g[None] * scale) @ g.swapaxes(1, 2)[None])  # (K, n, 6, 6)
        WJ = np.linalg.solve(L, np.broadcast_to(J, L.shape[:2] + J.shape[1:]))  # L^-1 J_i
        Wr = np.linalg.solve(L, np.broadcast_to(r[..., None], L.shape[:2] + (6, 1)))[..., 0]
        info = np.einsum("knai,knaj->kij", WJ, WJ)
        cov = np.linalg.inv(info)
        out[0].append(-np.einsum("kij,kj->ki", cov, np.einsum("knai,kna->ki", WJ, Wr)))
        out[1].append(cov)
        out[2].append(np.linalg.slogdet(info)[1])
    return tuple(np.concatenate(o) for o in out)
