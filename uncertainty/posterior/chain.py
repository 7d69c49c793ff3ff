r"""The posterior of any chain's unknowns (:mod:`relax.chain`), sampled with emcee.

The model is the one of :mod:`uncertainty.posterior` written for every chain: parameters are
the right perturbations :math:`\delta = (\delta_{U_1}, \dots, \delta_{U_k})` of the chain's
unknowns around the ML estimate, :math:`U = \bar U\exp(\delta_U^\wedge)`, 6 per unknown; the
likelihood is Gaussian in the measured stream's tangent residuals

.. math::

    r_i(\delta) = \log\big(S_i^{-1}\hat S_i(\delta)\big)^\vee,\qquad
    r_i \sim \mathcal N(0, \Sigma_i),

the prior on the unknowns uniform in the Haar measure of :math:`SE(3)^k`. With the measured
stream's scales unknown (``noise=None``; the other streams exact) they get the prior
:math:`1/\sigma` and are integrated out in closed form, as for B in the dual-robot chain:
:math:`p(\delta\mid\mathcal D) \propto J(\delta)\,S_r^{-3n/2}S_t^{-3n/2}`, and drawn afterwards
from :math:`\sigma^2\mid\delta \sim S/\chi^2_{3n}`. With every stream's scales given
(``noise={stream: (rad, m)}``) :math:`\Sigma_i` is
:func:`relax.chain.problem.stream_covariances`, evaluated once at the estimate (first order,
as the dual-robot posterior's given noise).

The moves are those of :func:`uncertainty.posterior.sample_posterior` (the Laplace
independence proposal mixed with differential evolution): exact Metropolis–Hastings kernels,
so the Laplace Gaussian only makes the sampler fast.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import emcee
import numpy as np

from relax.chain import ChainEstimate, ChainKernel, calibrate_chain, chain_data, refine_chain
from relax.chain.problem import stream_covariances
from relax.se3 import exp_se3, inverse_transform, log_se3
from relax.units import DEG_PER_RAD, MM_PER_M

from ..chain_bound import as_chain, chain_laplace_covariance, chain_noise, parameter_names
from .model import _log_haar, _sums_of_squares
from .sampler import _in_one_blas_thread, _moves

__all__ = ["ChainPosteriorModel", "ChainPosterior", "sample_chain_posterior"]


def _walker_sums(r):
    """(S_r, S_t) per walker of residuals (K, n, 6) -> (K, 2): the posterior model's sums, whose
    residuals are entry first (6, n, K)."""
    return _sums_of_squares(r.transpose(2, 1, 0))


_MODES = ("laplace-de", "de", "stretch")


class ChainPosteriorModel:
    """The log-posterior of the right perturbations (K, 6k) of a chain's unknowns.

    Parameters
    ----------
    chain : str or Chain
    data : ChainData or mapping of str to ndarray, shape (n, 4, 4)
    estimate : ChainEstimate
        The origin of the tangent coordinates (the ML estimate).
    noise : mapping of str to (float, float), optional
        ``None``: the measured stream's scales unknown (integrated out), the other streams
        exact. Else every noisy stream's scales, the measured one's included (``"fixed"``).

    Attributes
    ----------
    ndim : int
        6 per unknown.
    mode : {"marginal", "fixed"}
    """

    def __init__(self, chain, data, estimate, noise=None):
        data = chain_data(data)
        chain = as_chain(chain, data.streams)
        streams = data.require(chain)
        if data.n < 2:
            raise ValueError(
                f"Expected at least 2 measurements of {chain.equation!r}, got {data.n}"
            )
        if not isinstance(estimate, ChainEstimate):
            raise ValueError(
                f"Expected `estimate` to be a ChainEstimate, got {type(estimate).__name__}"
            )
        self.chain, self.streams, self.estimate, self.n = chain, streams, estimate, data.n
        self.transforms = np.asarray(estimate.transforms, dtype=float)
        self.kernel = ChainKernel(chain, streams)
        self.ndim = chain.n_params
        self.names = parameter_names(chain)
        self.residuals_at_mode = self.kernel.evaluate(self.transforms, False)[0]
        self._dof = 3.0 * self.n
        if noise is None:
            self.mode, self.noise, self._L = "marginal", None, None
        else:
            self.mode, self.noise = "fixed", chain_noise(chain, noise)
            Sigma = stream_covariances(self.kernel, self.transforms, streams, self.noise)
            # L^T L = Sigma^-1: the whitening at the mode (the model's first-order covariances)
            self._L = np.linalg.cholesky(np.linalg.inv(Sigma)).swapaxes(-1, -2)

    def residuals(self, delta):
        """Tangent residuals (K, n, 6) at parameter rows ``delta`` (K, 6k)."""
        delta = np.asarray(delta, dtype=float)
        K = delta.shape[0]
        U = self.transforms[None] @ exp_se3(delta.reshape(K, -1, 6))  # (K, k, 4, 4)
        P = None
        for it in reversed(self.kernel.items):
            if it.known:
                F = it.M[None]  # (1, n, 4, 4)
            else:
                T = U[:, it.k]
                F = (inverse_transform(T) if it.inverted else T)[:, None]  # (K, 1, 4, 4)
            P = F if P is None else F @ P
        M = self.kernel.S_inv[None] @ P
        M = np.broadcast_to(M, (K, self.n, 4, 4))
        return log_se3(M)

    def log_prob(self, theta):
        """Log-posterior (up to a constant) of rows ``theta`` (K, ndim) -> (K,)."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        if theta.shape[1] != self.ndim:
            raise ValueError(f"Expected `theta` to have shape (K, {self.ndim}), got {theta.shape}")
        r = self.residuals(theta)
        lp = _log_haar(theta)
        if self.mode == "fixed":
            rw = np.einsum("nij,knj->kni", self._L, r)
            lp = lp - 0.5 * np.einsum("kni,kni->k", rw, rw)
        else:
            lp = lp - 0.5 * self._dof * np.sum(np.log(_walker_sums(r)), axis=1)
        return np.where(np.isfinite(lp), lp, -np.inf)

    __call__ = log_prob

    def plug_in_noise(self) -> dict:
        """The scales of the Laplace approximation: given, or the measured stream's at the mode
        (:math:`\\sigma^2 = S/3n`, the marginal's mode in the scales)."""
        if self.noise is not None:
            return self.noise
        S = _walker_sums(self.residuals_at_mode[None])[0]
        return {self.chain.measured: tuple(np.sqrt(S / self._dof))}

    def laplace(self):
        """Mean (ndim,) and covariance (ndim, ndim) of the Laplace approximation at the origin."""
        noise = self.plug_in_noise()
        cov = chain_laplace_covariance(self.chain, self.streams, self.estimate, noise)
        return np.zeros(self.ndim), cov

    def draw_noise(self, delta, rng):
        """Draws (K, 2) of the measured stream's (sigma_r, sigma_t) given ``delta`` (marginal)."""
        S = np.concatenate(
            [_walker_sums(self.residuals(delta[k : k + 256])) for k in range(0, len(delta), 256)]
        )
        return np.sqrt(S / rng.chisquare(self._dof, size=S.shape))


@dataclass(frozen=True, eq=False)
class ChainPosterior:
    """Posterior draws of a chain's unknowns.

    Attributes
    ----------
    chain : str
    estimate : ChainEstimate
        The origin of the tangent coordinates.
    samples : ndarray, shape (S, 6k)
        Draws of ``delta`` (burn-in discarded, thinned), order :attr:`names`.
    noise_samples : ndarray, shape (S, 2) or None
        The measured stream's (sigma_r [rad], sigma_t [m]) where they were unknown.
    mean, cov : ndarray, shape (6k,) and (6k, 6k)
    laplace : ndarray, shape (6k, 6k)
    tau : ndarray, shape (6k,)
        Integrated autocorrelation times (steps).
    """

    chain: str
    estimate: ChainEstimate
    samples: np.ndarray
    noise_samples: np.ndarray | None
    mean: np.ndarray
    cov: np.ndarray
    laplace: np.ndarray
    tau: np.ndarray
    acceptance: float
    ess: float
    steps: int
    walkers: int
    burn: int
    thin: int
    converged: bool
    wall_time: float
    mode: str
    names: tuple
    warnings: tuple = ()
    noise: dict | None = None

    @property
    def transforms(self) -> dict:
        """Draws of every unknown, ``{name: (S, 4, 4)}``."""
        E = exp_se3(self.samples.reshape(len(self.samples), -1, 6))
        return {u: T @ E[:, k] for k, (u, T) in enumerate(self.estimate.unknowns.items())}

    def intervals(self, level=0.95) -> list:
        """Equal-tailed credible intervals per coordinate (deg for rotation, mm for translation)."""
        lo, hi = np.quantile(self.samples, [(1 - level) / 2, (1 + level) / 2], axis=0)
        out = []
        for k, name in enumerate(self.names):
            f = DEG_PER_RAD if name.split(".")[1][0] == "w" else MM_PER_M
            out.append(
                {
                    "name": name,
                    "unit": "deg" if f == DEG_PER_RAD else "mm",
                    "mean": float(f * self.mean[k]),
                    "sd": float(f * np.sqrt(self.cov[k, k])),
                    "lower": float(f * lo[k]),
                    "upper": float(f * hi[k]),
                }
            )
        return out

    def summary(self) -> dict:
        """JSON-ready: the unknowns, the moments, the intervals and the sampler's diagnostics."""
        return {
            "chain": self.chain,
            **{u: np.asarray(T).tolist() for u, T in self.estimate.unknowns.items()},
            "parameter_names": list(self.names),
            "mean_delta": self.mean.tolist(),
            "cov_delta": self.cov.tolist(),
            "laplace_cov_delta": self.laplace.tolist(),
            "intervals_95": self.intervals(),
            "diagnostics": {
                "tau_steps": self.tau.tolist(),
                "acceptance_fraction": self.acceptance,
                "ess_min": self.ess,
                "steps": self.steps,
                "walkers": self.walkers,
                "burn": self.burn,
                "thin": self.thin,
                "draws": int(len(self.samples)),
                "converged": self.converged,
                "wall_time_s": self.wall_time,
                "noise_mode": self.mode,
                "warnings": list(self.warnings),
            },
        }


@_in_one_blas_thread
def sample_chain_posterior(
    data,
    chain,
    estimate=None,
    noise=None,
    *,
    walkers=None,
    moves="laplace-de",
    tau_multiple=50.0,
    max_steps=20000,
    check_every=100,
    rng=None,
    init="auto",
) -> ChainPosterior:
    """Sample the posterior of a chain's unknowns with emcee.

    Parameters
    ----------
    data : ChainData or mapping of str to ndarray, shape (n, 4, 4)
    chain : str or Chain
        ``"A X B = Y"``, ``"A X = Y B"``, ``"A X = X B"``, ``"A X B Y = Z C W D"``, ...
    estimate : ChainEstimate, optional
        A start; default ``calibrate_chain(data, chain, init)``. It is refined under this
        posterior's noise model, so that the origin of the coordinates is the ML estimate.
    noise : mapping of str to (float, float), optional
        See :class:`ChainPosteriorModel`.
    walkers : int, optional
        Even, at least (and by default) ``4 * ndim``.
    moves : {"laplace-de", "de", "stretch"}
    tau_multiple, max_steps, check_every
        As :func:`uncertainty.posterior.sample_posterior`: stop once the chain is longer than
        ``tau_multiple`` autocorrelation times and tau changed by < 10 % since the last check.
    rng : numpy.random.Generator or int or None
    init : str
        The initializer where ``estimate`` is None.

    Returns
    -------
    ChainPosterior
    """
    if moves not in _MODES:
        raise ValueError(f"Expected `moves` to be one of {_MODES}, got {moves!r}")
    for name, val in (
        ("tau_multiple", tau_multiple),
        ("max_steps", max_steps),
        ("check_every", check_every),
    ):
        if not np.isfinite(val) or val < 1:
            raise ValueError(f"Expected `{name}` >= 1, got {val!r}")
    rng = np.random.default_rng(rng)
    t0 = time.perf_counter()
    data = chain_data(data)
    chain = as_chain(chain, data.streams)
    if noise is not None:
        noise = chain_noise(chain, noise)
    if estimate is None:
        estimate = calibrate_chain(data, chain, init=init, noise=noise)
    estimate = refine_chain(data, chain, estimate, noise=noise)
    model = ChainPosteriorModel(chain, data, estimate, noise)
    ndim = model.ndim
    walkers = 4 * ndim if walkers is None else int(walkers)
    if walkers < 4 * ndim or walkers % 2:
        raise ValueError(
            f"Expected `walkers` to be even and >= {4 * ndim} (4 x dimension), got {walkers}"
        )
    mean0, cov0 = model.laplace()
    start = mean0 + rng.multivariate_normal(np.zeros(ndim), cov0, size=walkers)
    sampler = emcee.EnsembleSampler(
        walkers, ndim, model.log_prob, vectorize=True, moves=_moves(moves, mean0, cov0)
    )
    sampler.random_state = np.random.RandomState(rng.integers(2**31)).get_state()
    state, old_tau, tau, converged = start, np.inf, None, False
    while sampler.iteration < max_steps:
        state = sampler.run_mcmc(state, min(check_every, max_steps - sampler.iteration))
        it = sampler.iteration
        tau = np.nan_to_num(sampler.get_autocorr_time(tol=0), nan=float(it))
        if it > tau_multiple * np.max(tau) and np.all(np.abs(old_tau - tau) < 0.1 * tau):
            converged = True
            break
        old_tau = tau
    notes = ()
    if not converged:
        msg = (
            f"emcee stopped at the cap of {max_steps} steps, "
            f"{sampler.iteration / np.max(tau):.1f} autocorrelation times: the intervals are "
            f"less reliable"
        )
        warnings.warn(msg, RuntimeWarning, stacklevel=2)
        notes = (msg,)
    it = sampler.iteration
    burn = int(min(np.ceil(2 * np.max(tau)), it // 2))
    thin = max(1, int(0.5 * np.min(tau)))
    delta = sampler.get_chain(discard=burn, thin=thin, flat=True)
    return ChainPosterior(
        chain=chain.equation,
        estimate=estimate,
        samples=delta,
        noise_samples=model.draw_noise(delta, rng) if model.mode == "marginal" else None,
        mean=delta.mean(axis=0),
        cov=np.cov(delta, rowvar=False),
        laplace=cov0,
        tau=tau,
        acceptance=float(np.mean(sampler.acceptance_fraction)),
        ess=float(walkers * (it - burn) / np.max(tau)),
        steps=it,
        walkers=walkers,
        burn=burn,
        thin=thin,
        converged=converged,
        wall_time=time.perf_counter() - t0,
        mode=model.mode,
        names=model.names,
        warnings=notes,
        noise=noise,
    )
