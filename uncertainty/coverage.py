r"""Calibration of the uncertainty: do the 95 % intervals contain the truth 95 % of the time?

Over many simulated data sets with known Gaussian noise (drawn by a function the caller
passes, for example :func:`studies.catalog.coverage.draw`: this package does not import the
studies), for each data set

- the estimate :math:`\hat X, \hat Y, \hat Z` (the ML refiner under the true noise model),
- the truth's tangent coordinates :math:`\delta^\star = \log(\hat T^{-1}T^\star)^\vee`
  (right perturbation, the order of ``PARAMETER_NAMES``),
- per coordinate, whether :math:`\delta^\star_k` lies in the 95 % interval, and
- the squared Mahalanobis distance
  :math:`d^2 = (\delta^\star-\mu)^\top\Sigma^{-1}(\delta^\star-\mu)`.

With a calibrated posterior each coverage rate is Binomial(N, 0.95) / N and
:math:`d^2 \sim \chi^2_{18}`, so :math:`E[d^2] = 18` with standard deviation 6 per set.
``method="laplace"`` uses the Laplace approximation (interval :math:`\mu_k \pm 1.96\sigma_k`;
:math:`\mu = 0` but with A's and C's noise unknown, where the scales are integrated out);
``method="emcee"`` the sampled posterior (equal-tailed quantiles, the sample mean and
covariance).

Any chain of :mod:`relax.chain` (``chain="A X B = Y"``, ``"A X = Y B"``, ``"A X = X B"``,
``"A X B Y = Z C W D"``, ...): ``draw(seed)`` then gives the chain's streams (a
:class:`relax.chain.ChainData` or a dict) and its true unknowns (k, 4, 4); the refiner is
:func:`relax.chain.refine_chain`, the posterior :mod:`uncertainty.posterior.chain` (the measured
stream's scales integrated out, or every stream's given), and :math:`d^2 \sim \chi^2_{6k}`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.stats import binom, norm

from relax.estimate import Estimate
from relax.information import recorded_noise
from relax.noise import NoiseModel
from relax.refiner import refine
from relax.se3 import inverse_transform, log_se3

from .chain_bound import as_chain, chain_laplace_covariance, chain_noise, parameter_names
from .laplace import PARAMETER_NAMES, laplace_covariance
from .posterior import PosteriorModel, sample_posterior

__all__ = [
    "CoverageResult",
    "truth_offsets",
    "coverage_trial",
    "coverage_check",
    "binomial_bounds",
    "laplace_moments",
    "posterior_coverage",
    "chain_trial",
]


def truth_offsets(estimate, truth):
    """Tangent coordinates (18,) of the truth around the estimate, ``log(T_hat^-1 T_true)``.

    One block of six per transform.
    """
    return np.concatenate(
        [
            log_se3(inverse_transform(np.asarray(E)) @ np.asarray(T))
            for E, T in zip(estimate.transforms, truth)
        ]
    )


def binomial_bounds(trials, p=0.95, prob=0.999):
    """Two-sided acceptance region (low, high) of a coverage rate.

    The quantiles of Binomial(trials, p), divided by ``trials``.
    """
    a = (1 - prob) / 2
    return binom.ppf(a, trials, p) / trials, binom.ppf(1 - a, trials, p) / trials


def coverage_trial(draw, seed, noise=None, method="laplace", level=0.95, chain=None, **sampler):
    """One simulated data set: (inside (p,) bool, d2 float), p = 18 for A X B = Y C Z.

    Parameters
    ----------
    draw : callable
        ``draw(seed) -> (CalibrationData, (X, Y, Z) truth)``.
    seed : int
    noise : NoiseModel or {"auto", "B", "ABC"}, optional
        The (true) noise model given to the posterior, or which scales are unknown (as
        :func:`uncertainty.posterior.sample_posterior` takes it); ``None``: ``"B"``.
    method : {"laplace", "emcee"}
        ``"laplace"`` with B's scales unknown plugs in the refiner's estimates; with A's and
        C's unknown too it integrates the scales out as the posterior's Laplace does.
    chain : str or relax.chain.Chain, optional
        Another chain than A X B = Y C Z (:func:`chain_trial`); ``noise`` is then None (the
        measured stream's scales unknown) or ``{stream: (rad, m)}``.
    """
    if chain is not None and not as_chain(chain).is_default:
        return chain_trial(draw, seed, chain, noise, method, level, **sampler)
    data, truth = draw(seed)
    noise = "B" if noise is None else noise
    # The refiner starts at the truth: it then finds the ML estimate without any initializer's
    # failure modes.
    est = refine(data, Estimate(*truth, method="truth"), noise=noise)
    d = truth_offsets(est, truth)
    if method == "laplace":
        mean, cov = _laplace(data, est, noise)
        z = norm.ppf(0.5 + level / 2)
        e = d - mean
        inside = np.abs(e) <= z * np.sqrt(np.diag(cov))
        d2 = float(e @ np.linalg.solve(cov, e))
    elif method == "emcee":
        post = sample_posterior(data, est, noise, rng=seed, **sampler)
        inside, d2 = posterior_coverage(post, truth, level)
    else:
        raise ValueError(f"Expected `method` 'laplace' or 'emcee', got {method!r}")
    return inside, d2


def chain_trial(draw, seed, chain, noise=None, method="laplace", level=0.95, **sampler):
    """One simulated data set of any chain: (inside (6k,) bool, d2 float).

    Parameters
    ----------
    draw : callable
        ``draw(seed) -> (ChainData or dict of streams, truth (k, 4, 4))``.
    seed : int
    chain : str or relax.chain.Chain
    noise : mapping of str to (float, float), optional
        Every noisy stream's scales (rad, m), given to the refiner and the posterior; None:
        the measured stream's scales unknown (profiled by the refiner, integrated out by the
        posterior; the other streams exact).
    method : {"laplace", "emcee"}
        ``"laplace"``: the inverse Fisher information at the estimate, at the given or the
        refiner's profiled scales.
    """
    from relax.chain import ChainEstimate, chain_data, refine_chain

    from .posterior.chain import sample_chain_posterior

    data, truth = draw(seed)
    data = chain_data(data)
    chain = as_chain(chain, data.streams)
    truth = np.asarray(truth, dtype=float)
    noise = None if noise in (None, "B") else chain_noise(chain, noise)
    start = ChainEstimate(chain.equation, dict(zip(chain.unknowns, truth, strict=True)), "truth")
    est = refine_chain(data, chain, start, noise=noise)
    if method == "laplace":
        cov = chain_laplace_covariance(chain, data, est, noise)
        d = truth_offsets(est, truth)
        inside = np.abs(d) <= norm.ppf(0.5 + level / 2) * np.sqrt(np.diag(cov))
        return inside, float(d @ np.linalg.solve(cov, d))
    if method == "emcee":
        post = sample_chain_posterior(data, chain, est, noise, rng=seed, **sampler)
        return posterior_coverage(post, truth, level)
    raise ValueError(f"Expected `method` 'laplace' or 'emcee', got {method!r}")


def posterior_coverage(post, truth, level=0.95):
    """Whether the truth lies in each of a sampled posterior's intervals: (inside (18,), d2).

    Parameters
    ----------
    post : uncertainty.posterior.Posterior or uncertainty.posterior.chain.ChainPosterior
    truth : tuple of ndarray
        The true ``(X, Y, Z)``, each (4, 4) (a chain's unknowns in its order).
    level : float
        Of the equal-tailed intervals.

    Returns
    -------
    inside : ndarray of bool, shape (18,)
    d2 : float
        The squared Mahalanobis distance of the truth from the sample mean (sample covariance).
    """
    lo, hi = np.quantile(post.samples, [(1 - level) / 2, (1 + level) / 2], axis=0)
    d = truth_offsets(post.estimate, truth)
    e = d - post.mean
    return (d >= lo) & (d <= hi), float(e @ np.linalg.solve(post.cov, e))


def _laplace(data, est, noise):
    """Laplace mean (18,) and covariance (18, 18) (:func:`laplace_moments`)."""
    mean, cov, _ = laplace_moments(data, est, noise)
    return mean, cov


def laplace_moments(data, est, noise=None):
    """Laplace mean (18,), covariance (18, 18) and noise model under the posterior's own model.

    With A's and C's noise unknown (the refiner chose ``"ABC"``), the posterior model's, its
    scales integrated out (:mod:`uncertainty.posterior.integrated`), and the noise model at the
    mode's variance components; otherwise the inverse Fisher information at the given or the
    refiner's scales, centred at the estimate.

    Parameters
    ----------
    data : CalibrationData
    est : Estimate
        The refined (maximum-likelihood) estimate.
    noise : NoiseModel or str or None
        A given model; anything else (``"auto"``, ``"B"``, ``"ABC"``, None) means the scales
        the refiner recorded.

    Returns
    -------
    mean : ndarray, shape (18,)
    cov : ndarray, shape (18, 18)
    noise : NoiseModel
    """
    record = est.diagnostics.get("noise") or {}
    if not isinstance(noise, NoiseModel) and record.get("estimated_components") == "ABC":
        model = PosteriorModel(data, est, "ABC")
        mean, cov = model.laplace()
        return mean[:18], cov[:18, :18], model.plug_in_noise()
    given = noise if isinstance(noise, NoiseModel) else None
    model_noise = given if given is not None else recorded_noise(data, est)
    return np.zeros(18), laplace_covariance(data, est, model_noise), model_noise


@dataclass(frozen=True)
class CoverageResult:
    """Coverage over ``sets`` data sets.

    Attributes
    ----------
    rates : ndarray, shape (18,)
        Fraction of sets whose interval contains the truth, per coordinate.
    d2 : ndarray, shape (sets,)
        Squared Mahalanobis distance of the truth, per set.
    """

    method: str
    sets: int
    level: float
    rates: np.ndarray
    d2: np.ndarray
    wall_time: float
    names: tuple = PARAMETER_NAMES
    chain: str = "A X B = Y C Z"

    @property
    def mean_d2(self) -> float:
        return float(np.mean(self.d2))

    @property
    def distance_ratio(self) -> float:
        """Mean squared Mahalanobis distance over its calibrated value, the number of
        coordinates (18 for A X B = Y C Z; 1 when calibrated)."""
        return self.mean_d2 / len(self.names)

    def part_rates(self) -> dict:
        """Mean coverage per unknown and part: ``{"X.rotation": rate, ..., "rotation": ...,
        "translation": ..., "overall": ...}``."""
        unknowns = tuple(dict.fromkeys(name.split(".")[0] for name in self.names))
        rates = np.asarray(self.rates).reshape(len(unknowns), 2, 3)
        out = {}
        for k, T in enumerate(unknowns):
            for j, part in enumerate(("rotation", "translation")):
                out[f"{T}.{part}"] = float(rates[k, j].mean())
        out["rotation"] = float(rates[:, 0].mean())
        out["translation"] = float(rates[:, 1].mean())
        out["overall"] = float(rates.mean())
        return out

    def table(self):
        """Rows (name, coverage rate)."""
        return list(zip(self.names, (float(r) for r in self.rates)))


def coverage_check(
    draw,
    sets=200,
    noise=None,
    method="laplace",
    level=0.95,
    seed=0,
    jobs=1,
    chain=None,
    **sampler,
) -> CoverageResult:
    """Coverage of the ``level`` intervals and the mean squared Mahalanobis distance.

    Computed over ``sets`` simulated data sets.

    Parameters
    ----------
    draw : callable
        ``draw(seed) -> (CalibrationData, truth)``; picklable when ``jobs > 1``.
    sets : int
    noise : NoiseModel or {"auto", "B", "ABC"}, optional
        The true noise model (given to the posterior), or which scales are unknown
        (:func:`coverage_trial`); ``None``: B's.
    method : {"laplace", "emcee"}
    level : float
    seed : int
        Seeds of the data sets come from ``numpy.random.SeedSequence(seed)``.
    jobs : int
        Worker processes (-1: one per core).
    chain : str or relax.chain.Chain, optional
        Another chain than A X B = Y C Z (:func:`chain_trial`): ``draw(seed)`` gives its
        streams and true unknowns, ``noise`` is None or ``{stream: (rad, m)}``.
    **sampler
        Passed to :func:`uncertainty.posterior.sample_posterior` (``method="emcee"``).
    """
    if int(sets) < 1:
        raise ValueError(f"Expected `sets` >= 1, got {sets!r}")
    names, equation = PARAMETER_NAMES, "A X B = Y C Z"
    if chain is not None and not as_chain(chain).is_default:
        chain = as_chain(chain)
        names, equation = parameter_names(chain), chain.equation
        if noise not in (None, "B"):
            chain_noise(chain, noise)  # checked before the work starts
    elif (
        noise is not None
        and not isinstance(noise, NoiseModel)
        and noise not in ("auto", "B", "ABC")
    ):
        raise ValueError(
            f"Expected `noise` to be a NoiseModel, 'auto', 'B', 'ABC' or None, got {noise!r}"
        )
    seeds = np.random.SeedSequence(seed).generate_state(int(sets)).tolist()
    t0 = time.perf_counter()
    from functools import partial

    if jobs == -1:
        import os

        jobs = os.cpu_count() or 1
    trial = partial(
        coverage_trial, draw, noise=noise, method=method, level=level, chain=chain, **sampler
    )
    if jobs > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(jobs) as ex:
            out = list(ex.map(trial, seeds, chunksize=max(1, len(seeds) // (4 * jobs))))
    else:
        out = [trial(s) for s in seeds]
    inside = np.array([o[0] for o in out])
    d2 = np.array([o[1] for o in out])
    return CoverageResult(
        method=method,
        sets=len(seeds),
        level=level,
        rates=inside.mean(axis=0),
        d2=d2,
        wall_time=time.perf_counter() - t0,
        names=names,
        chain=equation,
    )
