r"""Predicted against achieved accuracy on held-out measurements (cross-validation).

Residuals are not accuracy: the fit residual is uncorrelated with the error at a target
(Fitzpatrick, SPIE Medical Imaging 2009; Shamir & Joskowicz, Medical Image Analysis 2011), so
the only check of a stated accuracy is a prediction made for data the calibration did not see.
The joint measurements are split (K folds, or K random splits with a training fraction; seeded),
and for each split X, Y, Z and their uncertainty are computed on the training part alone
(Laplace by default, or the emcee posterior); every held-out measurement's tracker reading
:math:`B_i` is then predicted as :math:`\hat B_i = (A_i\hat X)^{-1}\hat Y C_i \hat Z` with its
predictive distribution in B's tangent space (right perturbation, rotation first),

.. math::

    r_i = \log(B_i^{-1}\hat B_i)^\vee \sim \mathcal N\big(-J_i\mu,\;
    \Sigma_i + J_i\Sigma_\theta J_i^\top\big),

the estimate's uncertainty :math:`(\mu, \Sigma_\theta)` propagated through the residual's
Jacobian :math:`J_i` (n, 6, 18) plus the measurement noise :math:`\Sigma_i` (B's, and A's and
C's through adjoints where the model has them). With emcee the first term is the draws' own
spread of :math:`r_i(\theta_s) - r_i(\hat\theta)` (no linearisation). Rotation and translation
are judged separately: :math:`d^2 = r^\top S^{-1} r` over each 3x3 marginal block, which is
:math:`\chi^2_3` when the prediction is right, so the predictive 95 % region is
:math:`d^2 \le \chi^2_{3,0.95}`, the PIT value is :math:`F_{\chi^2_3}(d^2)` (uniform when
right), and the factor that makes the region hold on these data is
:math:`c = \sqrt{q_{0.95}(d^2)/\chi^2_{3,0.95}}` (every predictive covariance times
:math:`c^2`).

Any chain of :mod:`relax.chain` is validated the same way (``chain="A X B = Y"``, ...): its
measured stream S is held out and predicted, :math:`\hat S_i` the chain solved for it at the
training estimate, :math:`J_i` the kernel's Jacobian and :math:`\Sigma_i` the per-stream noise
model (:func:`relax.chain.problem.stream_covariances`, the measured stream's scales profiled by
the refiner, or the posterior draws' mean). A X B = Y C Z keeps its own route (the default
pipeline, A's and C's noise chosen by the refiner's score test): its results are unchanged.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import beta, chi2

from relax.calibrate import calibrate
from relax.data import CalibrationData
from relax.noise import NoiseModel
from relax.quality import estimate_findings, judge
from relax.residuals import tangent_residuals
from relax.units import DEG_PER_RAD, MM_PER_M

from .chain_bound import as_chain, recorded_chain_noise
from .coverage import laplace_moments

__all__ = [
    "RESIDUALS_NOTE",
    "Validation",
    "split_indices",
    "validate",
    "clopper_pearson",
]

PARTS = ("rotation", "translation")

#: Said wherever a validation is shown: why held-out data and not residuals.
RESIDUALS_NOTE = (
    "Residuals are not accuracy: the fit residual is uncorrelated with the error at a target "
    "(Fitzpatrick, SPIE 2009; Shamir & Joskowicz, MedIA 2011); only held-out data test a "
    "stated bound."
)


# -- the chain: what validation needs of A X B = Y C Z -------------------------------------------
def _fit(train, init):
    return calibrate(train, init=init)


def _laplace(train, estimate):
    """(mean (18,), cov (18, 18), noise model) on the training part."""
    return laplace_moments(train, estimate)


def _posterior_draws(train, estimate, rng, max_draws=2000):
    """emcee draws (S, 18) on the training part, their origin, and the mean noise model."""
    from .posterior import sample_posterior

    post = sample_posterior(train, estimate, rng=rng)
    S = len(post.samples)
    draws = post.samples[np.linspace(0, S - 1, min(S, max_draws)).astype(int)]
    if post.noise is not None:
        noise = post.noise
    else:  # the predictive noise is the draws' mean variance
        v = np.sqrt(np.mean(post.noise_samples**2, axis=0))
        extra = {} if len(v) == 2 else {"A": (v[2], 0.0), "C": (v[3], 0.0)}
        noise = NoiseModel(B=(v[0], v[1]), **extra)
    return draws, post.estimate, noise


def _predictive(test, estimate, noise, mean=None, cov=None, draws=None):
    """Observed residuals (m, 6), predictive mean (m, 6) and covariance (m, 6, 6).

    From the Laplace moments ``mean``, ``cov`` (linear) or from posterior ``draws`` (S, 18).
    """
    X, Y, Z = estimate.transforms
    r, J, P = tangent_residuals(test.A, test.B, test.C, X, Y, Z)
    S = noise.covariances(test.A, X, Z, P)
    if draws is None:
        return r, -J @ mean, S + J @ cov @ J.transpose(0, 2, 1)
    from .posterior import PosteriorModel

    shift = PosteriorModel(test, estimate, noise).residuals(draws) - r[None]  # (S, m, 6)
    c = shift - shift.mean(axis=0)
    return r, -shift.mean(axis=0), S + np.einsum("smi,smj->mij", c, c) / max(len(draws) - 1, 1)


# -- any other chain: relax.chain ---------------------------------------------------------------
def _chain_fit(chain):
    from relax.chain import calibrate_chain

    return lambda train, init: calibrate_chain(train, chain, init=init)


def _chain_laplace(train, estimate):
    """(mean (6k,), cov (6k, 6k), scales) on the training part: the refiner's covariance at its
    profiled scales (:func:`uncertainty.chain_bound.chain_laplace_covariance` gives the same)."""
    return np.zeros(len(estimate.covariance)), estimate.covariance, recorded_chain_noise(estimate)


def _chain_draws(chain):
    def draws(train, estimate, rng, max_draws=2000):
        from .posterior.chain import sample_chain_posterior

        post = sample_chain_posterior(train, chain, estimate, rng=rng)
        S = len(post.samples)
        picked = post.samples[np.linspace(0, S - 1, min(S, max_draws)).astype(int)]
        # the predictive noise is the draws' mean variance of the measured stream
        v = np.sqrt(np.mean(post.noise_samples**2, axis=0))
        return picked, post.estimate, {chain.measured: (float(v[0]), float(v[1]))}

    return draws


def _chain_predictive(chain):
    def predictive(test, estimate, noise, mean=None, cov=None, draws=None):
        from relax.chain import ChainKernel
        from relax.chain.problem import stream_covariances

        streams = test.require(chain)
        kernel = ChainKernel(chain, streams)
        Ts = estimate.transforms
        r, J, _ = kernel.evaluate(Ts)
        S = stream_covariances(kernel, Ts, streams, noise)
        if draws is None:
            return r, -J @ mean, S + J @ cov @ J.transpose(0, 2, 1)
        from .posterior.chain import ChainPosteriorModel

        shift = ChainPosteriorModel(chain, test, estimate).residuals(draws) - r[None]
        c = shift - shift.mean(axis=0)
        return r, -shift.mean(axis=0), S + np.einsum("smi,smj->mij", c, c) / max(len(draws) - 1, 1)

    return predictive


@dataclass(frozen=True)
class _Route:
    """What validation calls of a chain: fit, Laplace, posterior draws, predictive moments.

    ``fit(train, init) -> estimate``; ``laplace(train, estimate) -> (mean (p,), cov (p, p),
    noise)``; ``draws(train, estimate, rng) -> (delta (S, p), estimate, noise)``;
    ``predictive(test, estimate, noise, mean=, cov=, draws=) -> (r (m, 6), mean (m, 6),
    cov (m, 6, 6))``: the held-out stream's residual in its tangent space (rotation first) and
    its predictive moments.
    """

    name: str
    fit: Callable
    laplace: Callable
    draws: Callable
    predictive: Callable
    default: bool


def _route(chain, data):
    """The route of ``chain`` (an equation or a :class:`relax.chain.Chain`) on ``data``."""
    from relax.chain import ChainData, chain_data

    if chain is None or as_chain(chain).is_default:
        streams = data.streams if isinstance(data, ChainData) else data
        if isinstance(streams, dict) and {"A", "B", "C"} <= set(streams):
            # the dual-robot pipeline reads a CalibrationData (joint rows)
            data = CalibrationData(A=streams["A"], B=streams["B"], C=streams["C"])
        if not isinstance(data, CalibrationData):
            raise ValueError(
                f"Expected `data` to be a CalibrationData for 'A X B = Y C Z', got "
                f"{type(data).__name__}"
            )
        route = _Route("A X B = Y C Z", _fit, _laplace, _posterior_draws, _predictive, True)
        return route, data
    data = chain_data(data)
    chain = as_chain(chain, data.streams)
    data.require(chain)
    route = _Route(
        chain.equation,
        _chain_fit(chain),
        _chain_laplace,
        _chain_draws(chain),
        _chain_predictive(chain),
        False,
    )
    return route, data


# -- splits ----------------------------------------------------------------------------------------
def split_indices(n, splits=10, fraction=None, rng=None):
    """Training and held-out indices of ``splits`` splits of ``n`` measurements.

    Parameters
    ----------
    n : int
    splits : int
        K >= 2 folds (``fraction`` None: every measurement held out once), or K >= 1 random
        splits.
    fraction : float, optional
        Training fraction of each random split, in (0, 1).
    rng : numpy.random.Generator or int or None

    Returns
    -------
    list of (ndarray, ndarray)
        Sorted (train, test) index arrays.
    """
    splits = int(splits)
    rng = np.random.default_rng(rng)
    if fraction is None:
        if not 2 <= splits <= n:
            raise ValueError(f"Expected `splits` (folds) in [2, {n}], got {splits}")
        folds = np.array_split(rng.permutation(n), splits)
        return [
            (np.sort(np.concatenate(folds[:k] + folds[k + 1 :])), np.sort(f))
            for k, f in enumerate(folds)
        ]
    if not 0 < fraction < 1:
        raise ValueError(f"Expected `fraction` in (0, 1), got {fraction!r}")
    if splits < 1:
        raise ValueError(f"Expected `splits` >= 1, got {splits}")
    k = int(round(fraction * n))
    if not 0 < k < n:
        raise ValueError(f"Expected `fraction` to leave both parts non-empty of n = {n}, got {k}")
    out = []
    for _ in range(splits):
        perm = rng.permutation(n)
        out.append((np.sort(perm[:k]), np.sort(perm[k:])))
    return out


def clopper_pearson(successes, trials, confidence=0.95):
    """Exact (Clopper–Pearson) two-sided interval (low, high) of a binomial proportion."""
    a = (1 - confidence) / 2
    s, t = float(successes), float(trials)
    lo = 0.0 if s <= 0 else float(beta.ppf(a, s, t - s + 1))
    hi = 1.0 if s >= t else float(beta.ppf(1 - a, s + 1, t - s))
    return lo, hi


# -- the result ------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Validation:
    """Held-out predictions of every split, pooled (N held-out evaluations in all).

    Attributes
    ----------
    index : ndarray, shape (N,)
        The measurement held out (row of the data set).
    split : ndarray, shape (N,)
    residual : ndarray, shape (N, 6)
        Achieved: the held-out B's tangent residual at the split's estimate (rad, m).
    mean, cov : ndarray, shape (N, 6) and (N, 6, 6)
        Its predictive moments.
    d2 : ndarray, shape (N, 2)
        Squared Mahalanobis distance of rotation and translation in their 3x3 blocks.
    """

    index: np.ndarray
    split: np.ndarray
    residual: np.ndarray
    mean: np.ndarray
    cov: np.ndarray
    d2: np.ndarray
    n: int
    splits: int
    fraction: float | None
    posterior: str
    level: float
    cpu_time: float
    chain: str = "A X B = Y C Z"
    seed: object = None
    notes: tuple = ()
    per_split: tuple = field(default_factory=tuple)

    @property
    def trials(self) -> int:
        """Independent trials behind a coverage rate: evaluations, at most distinct measurements.

        Repeated random splits hold the same measurement out more than once; those repeats add
        no new measurement, so the binomial interval is computed on the distinct ones.
        """
        return int(min(len(self.index), len(np.unique(self.index))))

    def pit(self) -> np.ndarray:
        """PIT values (N, 2), :math:`F_{\\chi^2_3}(d^2)`: uniform when the prediction is right."""
        return chi2.cdf(self.d2, 3)

    def coverage(self, level=None) -> np.ndarray:
        """Fraction (2,) of held-out rotations and translations inside the ``level`` region."""
        level = self.level if level is None else level
        return np.mean(self.d2 <= chi2.ppf(level, 3), axis=0)

    def intervals(self, confidence=0.95) -> np.ndarray:
        """Clopper–Pearson intervals (2, 2) of :meth:`coverage` on :attr:`trials` trials."""
        t = self.trials
        return np.array([clopper_pearson(round(c * t), t, confidence) for c in self.coverage()])

    def widening(self, level=None) -> np.ndarray:
        """The factors (2,) by which the predictive region's size must grow to hold at ``level``."""
        level = self.level if level is None else level
        return np.sqrt(np.quantile(self.d2, level, axis=0) / chi2.ppf(level, 3))

    def widening_sd(self, rng=0, resamples=400) -> np.ndarray:
        """Bootstrap standard deviation (2,) of :meth:`widening`, resampling whole splits.

        Held-out measurements of one split share its estimate, so splits are the units.
        """
        rng = np.random.default_rng(rng)
        ids = np.unique(self.split)
        groups = [np.flatnonzero(self.split == s) for s in ids]
        q = chi2.ppf(self.level, 3)
        out = np.empty((resamples, 2))
        for b in range(resamples):  # loops over resamples, not measurements
            pick = np.concatenate([groups[k] for k in rng.integers(0, len(ids), len(ids))])
            out[b] = np.sqrt(np.quantile(self.d2[pick], self.level, axis=0) / q)
        return out.std(axis=0, ddof=1)

    def reliability(self, levels=None):
        """Nominal levels (L,) and the achieved coverage (L, 2) of their predictive regions."""
        levels = np.linspace(0.05, 0.99, 48) if levels is None else np.asarray(levels)
        got = np.mean(self.d2[None] <= chi2.ppf(levels, 3)[:, None, None], axis=1)
        return levels, got

    def pit_histogram(self, bins=10) -> np.ndarray:
        """Counts (bins, 2) of the PIT values in equal bins of [0, 1]."""
        u = self.pit()
        return np.stack([np.histogram(u[:, k], bins=bins, range=(0, 1))[0] for k in (0, 1)], -1)

    def achieved(self) -> dict:
        """Median and 95th percentile of the held-out rotation [deg] and translation [mm] errors."""
        e = self.errors()
        return {
            part: {"median": float(np.median(e[:, k])), "p95": float(np.quantile(e[:, k], 0.95))}
            for k, part in enumerate(PARTS)
        }

    def errors(self) -> np.ndarray:
        """Achieved error norms (N, 2): |omega| [deg] (geodesic angle of B^-1 B_hat), |v| [mm]."""
        r = self.residual
        return np.stack(
            [
                np.linalg.norm(r[:, :3], axis=1) * DEG_PER_RAD,
                np.linalg.norm(r[:, 3:], axis=1) * MM_PER_M,
            ],
            -1,
        )

    def predicted(self, rng=0, widen=None, draws_total=200_000) -> dict:
        """Median and 95th percentile of the error norms under the pooled predictive distribution.

        A Monte Carlo of the mixture of the N predictive Gaussians (seeded); ``widen`` (2,)
        scales the rotation and translation parts (the widened bound).
        """
        rng = np.random.default_rng(rng)
        m = max(20, int(draws_total) // len(self.index))
        L = np.linalg.cholesky(self.cov)
        z = rng.standard_normal((len(self.index), m, 6))
        e = self.mean[:, None, :] + np.einsum("nij,nmj->nmi", L, z)
        f = np.ones(2) if widen is None else np.asarray(widen, dtype=float)
        norms = np.stack(
            [
                np.linalg.norm(e[..., :3], axis=-1) * DEG_PER_RAD * f[0],
                np.linalg.norm(e[..., 3:], axis=-1) * MM_PER_M * f[1],
            ],
            -1,
        ).reshape(-1, 2)
        return {
            part: {
                "median": float(np.median(norms[:, k])),
                "p95": float(np.quantile(norms[:, k], 0.95)),
            }
            for k, part in enumerate(PARTS)
        }

    def verdicts(self) -> list:
        """Per part: ``"held"``, ``"failed"`` (interval below the level) or ``"conservative"``."""
        out = []
        for lo, hi in self.intervals():
            out.append(
                "failed" if hi < self.level else "conservative" if lo > self.level else "held"
            )
        return out

    def verdict(self) -> str:
        """One sentence per part: did the stated bound hold on held-out data, and the widening."""
        pct = round(100 * self.level)
        cov, ci, c = self.coverage(), self.intervals(), self.widening()
        lines = []
        for k, (part, v) in enumerate(zip(PARTS, self.verdicts())):
            lo, hi = 100 * ci[k]
            share = f"{100 * cov[k]:.1f} % of held-out poses (95 % CI {lo:.1f}–{hi:.1f} %)"
            if v == "failed":
                # "failed" said first: "held for 90 %" beside "held, 92 % inside" reads as held
                lines.append(
                    f"{part}: the stated {pct} % bound failed, {share} inside: widen by x{c[k]:.2f}"
                )
            elif v == "conservative":
                lines.append(
                    f"{part}: the stated {pct} % bound is conservative, {share} inside "
                    f"(x{c[k]:.2f} would hold)"
                )
            else:
                lines.append(f"{part}: the stated {pct} % bound held, {share} inside")
        return "; ".join(lines)

    def summary(self, rng=0) -> dict:
        """JSON-ready summary (degrees and millimetres)."""
        c = self.widening()
        levels, rel = self.reliability(np.array([0.5, 0.8, 0.9, 0.95, 0.99]))
        out = {
            "chain": self.chain,
            "n": self.n,
            "splits": self.splits,
            "scheme": "folds" if self.fraction is None else "random splits",
            "training_fraction": self.fraction,
            "posterior": self.posterior,
            "seed": self.seed,
            "level": self.level,
            "held_out_evaluations": int(len(self.index)),
            "trials": self.trials,
            "achieved": self.achieved(),
            "predicted": self.predicted(rng),
            "predicted_widened": self.predicted(rng, widen=np.maximum(c, 1.0)),
            "coverage": dict(zip(PARTS, self.coverage().tolist())),
            "coverage_interval_95": dict(zip(PARTS, self.intervals().tolist())),
            "interval_method": "Clopper-Pearson on the distinct held-out measurements",
            "coverage_per_split": {
                part: [
                    float(np.mean(self.d2[self.split == s, k] <= chi2.ppf(self.level, 3)))
                    for s in np.unique(self.split)
                ]
                for k, part in enumerate(PARTS)
            },
            "widening": dict(zip(PARTS, c.tolist())),
            "widening_sd": dict(zip(PARTS, self.widening_sd(rng).tolist())),
            "verdicts": dict(zip(PARTS, self.verdicts())),
            "verdict": self.verdict(),
            # the data verdict (relax.quality.judge) of each split's training fit
            "split_verdicts": [s.get("verdict") for s in self.per_split],
            "reliability": {
                "nominal": levels.tolist(),
                **{part: rel[:, k].tolist() for k, part in enumerate(PARTS)},
            },
            "pit_histogram": {
                part: self.pit_histogram()[:, k].tolist() for k, part in enumerate(PARTS)
            },
            "units": "deg, mm",
            "cpu_time_s": self.cpu_time,
            "notes": list(self.notes),
        }
        return out


def validate(
    data,
    splits=10,
    fraction=None,
    init="auto",
    posterior="laplace",
    level=0.95,
    rng=0,
    chain="A X B = Y C Z",
) -> Validation:
    """Cross-validate a calibration's stated uncertainty on held-out measurements.

    Parameters
    ----------
    data : CalibrationData, or ChainData (a dict of streams) for another chain
        Its joint measurements are split; held-still groups stay in every training part.
    splits : int
        K folds, or K random splits with ``fraction``.
    fraction : float, optional
        Training fraction of random splits; None: K folds.
    init : str
        Initializer of every split's calibration (:func:`relax.calibrate`).
    posterior : {"laplace", "emcee"}
        The estimate's uncertainty: the Laplace approximation, or the emcee posterior.
    level : float
        The stated credible level of the predictive region.
    rng : int or numpy.random.Generator
        Seeds the splits (and the sampler).
    chain : str or relax.chain.Chain
        ``"A X B = Y C Z"`` (the default pipeline), or any chain of :mod:`relax.chain`
        (``"A X B = Y"``, ``"A X = Y B"``, ``"A X = X B"``, ``"A X B Y = Z C W D"``...): its
        measured stream is held out and predicted.

    Returns
    -------
    Validation
    """
    if posterior not in ("laplace", "emcee"):
        raise ValueError(f"Expected `posterior` 'laplace' or 'emcee', got {posterior!r}")
    if not 0 < level < 1:
        raise ValueError(f"Expected `level` in (0, 1), got {level!r}")
    chain, data = _route(chain, data)
    seed = rng if isinstance(rng, int | None) else None
    rng = np.random.default_rng(rng)
    t0 = time.process_time()
    parts, notes, per_split = [], [], []
    for s, (tr, te) in enumerate(split_indices(data.n, splits, fraction, rng)):
        train, test = data.subset(tr), data.subset(te)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            est = chain.fit(train, init)
            if posterior == "laplace":
                mean, cov, noise = chain.laplace(train, est)
                r, m, S = chain.predictive(test, est, noise, mean=mean, cov=cov)
            else:
                draws, est, noise = chain.draws(train, est, rng)
                r, m, S = chain.predictive(test, est, noise, draws=draws)
        # A split's fit is not the caller's to tune: the finding alone (ConvergenceWarning).
        notes += [f"split {s}: {getattr(w.message, 'finding', w.message)}" for w in caught]
        e = r - m
        d2 = np.stack(
            [
                np.einsum("ni,ni->n", e[:, b], np.linalg.solve(S[:, b, b], e[:, b, None])[..., 0])
                for b in (slice(0, 3), slice(3, 6))
            ],
            -1,
        )
        parts.append((te, np.full(len(te), s), r, m, S, d2))
        # Each training part's fit judged as `calibrate` judges it (relax.quality.judge); the
        # findings are of A X B = Y C Z's fit (another chain's fit is not judged here).
        judged = judge(estimate_findings(train, est), est).verdict if chain.default else None
        per_split.append(
            {"train": int(len(tr)), "test": int(len(te)), "method": est.method, "verdict": judged}
        )
    index, split, r, m, S, d2 = (np.concatenate([p[k] for p in parts]) for k in range(6))
    return Validation(
        index=index,
        split=split,
        residual=r,
        mean=m,
        cov=S,
        d2=d2,
        n=data.n,
        splits=int(splits),
        fraction=fraction,
        posterior=posterior,
        level=float(level),
        cpu_time=time.process_time() - t0,
        chain=chain.name,
        seed=seed,
        notes=tuple(dict.fromkeys(notes)),
        per_split=tuple(per_split),
    )
