"""emcee's ensemble sampler over :class:`PosteriorModel`: the moves, the run, resumable storage.

The walkers start from the Laplace approximation and the run stops once the chain is many
autocorrelation times long (see :func:`sample_posterior`); an optional HDF5 backend saves the
chain as it runs and resumes a chain of the same data and estimate.
"""

from __future__ import annotations

import contextlib
import functools
import time
import warnings

import numpy as np

from relax.calibrate import calibrate
from relax.data import CalibrationData
from relax.estimate import Estimate
from relax.noise import NoiseModel
from relax.refiner import NOISE_ESTIMATES, refine
from relax.refiner.tangent import ABC_SCORE_THRESHOLD

from .model import PosteriorModel
from .result import Posterior

__all__ = ["autocorr_time", "MOVES", "laplace_independence_move", "sample_posterior"]

#: Named move mixtures accepted by :func:`sample_posterior`.
MOVES = ("laplace-de", "de", "stretch")


def laplace_independence_move(mean, cov, inflation=1.1):
    r"""An emcee move proposing from :math:`\mathcal N(\mu, c^2\Sigma)` independently of the walker.

    Independence Metropolis–Hastings (Tierney 1994, https://doi.org/10.1214/aos/1176325750):
    the acceptance ratio :math:`p(y)g(x)/(p(x)g(y))` keeps the posterior exact whatever
    the proposal; an inflated Gaussian has heavier tails than a near-Gaussian posterior,
    which keeps the kernel uniformly ergodic.

    Parameters
    ----------
    mean : ndarray, shape (d,)
    cov : ndarray, shape (d, d)
    inflation : float
        The scale factor ``c`` on the standard deviations.
    """
    import emcee  # imported where used: ~0.3 s, more than the CLI start-up

    mean = np.asarray(mean, dtype=float)
    L = np.linalg.cholesky(np.asarray(cov, dtype=float)) * inflation
    Li = np.linalg.inv(L)

    def logg(x):
        z = (x - mean) @ Li.T
        return -0.5 * np.sum(z * z, axis=-1)

    def proposal(coords, random):
        y = mean + random.randn(*coords.shape) @ L.T
        return y, logg(coords) - logg(y)

    return emcee.moves.MHMove(proposal, ndim=mean.size)


def _moves(name, mean, cov):
    import emcee  # imported where used: ~0.3 s, more than the CLI start-up

    if name == "laplace-de":
        # measured at n = 120 (docs/uncertainty.md): tau ~ 2.5 steps against ~8 at weight 0.5 or
        # inflation 1.2, and ~65 for DE alone; DE keeps the chain moving where Laplace is poor.
        return [
            (laplace_independence_move(mean, cov), 0.8),
            (emcee.moves.DEMove(), 0.16),
            (emcee.moves.DESnookerMove(), 0.04),
        ]
    if name == "de":
        return [(emcee.moves.DEMove(), 0.8), (emcee.moves.DESnookerMove(), 0.2)]
    if name == "stretch":
        return emcee.moves.StretchMove()
    raise ValueError(f"Expected `moves` to be one of {MOVES}, got {name!r}")


def _one_blas_thread():
    """Limit BLAS to one thread while sampling, when threadpoolctl is installed.

    The log-probability multiplies many small matrices; OpenBLAS threads on them cost
    more than they give (measured 30x slower GEMM at 72 walkers on 2 busy cores).
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # optional: set OPENBLAS_NUM_THREADS=1 instead
        return contextlib.nullcontext()
    return threadpool_limits(1, user_api="blas")


def _in_one_blas_thread(fn):
    """Run ``fn`` with BLAS limited to one thread (:func:`_one_blas_thread`)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with _one_blas_thread():
            return fn(*args, **kwargs)

    return wrapper


def _backend(path, model, walkers, resume):
    import emcee  # imported where used: ~0.3 s, more than the CLI start-up

    try:
        import h5py  # emcee's HDFBackend needs it too
    except ImportError as exc:
        raise ImportError(
            "An HDF5 backend needs the optional package h5py (pip install 'axbycz[hdf5]')"
        ) from exc

    backend = emcee.backends.HDFBackend(str(path), name="axbycz_posterior")
    fp = model.fingerprint()
    existing = 0
    try:
        existing = backend.iteration
    except (OSError, KeyError, AttributeError):
        existing = 0
    if existing and resume:
        with h5py.File(str(path), "r") as f:
            old = f["axbycz_posterior"].attrs.get("axbycz_fingerprint", "")
        if old != fp:
            raise ValueError(
                f"Expected the HDF5 chain in {str(path)!r} to belong to this data set and "
                "estimate; it does not (different data, estimate or noise model)"
            )
        return backend, existing
    if existing and not resume:
        raise ValueError(
            f"Refusing to overwrite the chain in {str(path)!r} (pass resume=True to continue it)"
        )
    backend.reset(walkers, model.ndim)
    with h5py.File(str(path), "a") as f:
        f["axbycz_posterior"].attrs["axbycz_fingerprint"] = fp
    return backend, 0


@_in_one_blas_thread
def sample_posterior(
    data: CalibrationData,
    estimate: Estimate | None = None,
    noise: NoiseModel | str | None = None,
    *,
    sample_noise: bool = False,
    walkers: int | None = None,
    moves: str = "laplace-de",
    tau_multiple: float = 50.0,
    max_steps: int = 20000,
    check_every: int = 100,
    min_ess: float = 0.0,
    rng=None,
    progress: bool = False,
    backend=None,
    resume: bool = False,
    init: str = "auto",
) -> Posterior:
    r"""Sample the posterior over X, Y, Z (and B's noise scales) with emcee.

    Parameters
    ----------
    data : CalibrationData
    estimate : Estimate, optional
        A starting estimate; default ``calibrate(data, init)``. It is refined under this
        posterior's own noise model (``noise``, or B's scales estimated), so that the origin
        of the tangent coordinates is the posterior's mode.
    noise : NoiseModel or {"auto", "B", "ABC"}, optional
        Known noise (A and C terms allowed), or which scales are unknown, chosen as the ML
        refiner chooses them (``relax.refine``): ``"B"`` B's (integrated out, or sampled with
        ``sample_noise``; A and C exact), ``"ABC"`` also A's and C's rotation scales (the four
        identifiable variance components sampled), ``"auto"`` (``None``, the default) ``"B"``
        unless the refiner's score test finds A or C noise. The choice is in
        ``Posterior.noise_selection``.
    sample_noise : bool
        See :class:`PosteriorModel`.
    walkers : int, optional
        Even, at least (and by default) ``4 * ndim``.
    moves : {"laplace-de", "de", "stretch"}
        The emcee moves (see the module docstring).
    tau_multiple : float
        Stop once the chain is longer than this many autocorrelation times (and the
        estimate of tau changed by less than 10 % since the last check).
    max_steps : int
        The cap; reaching it without convergence gives a warning.
    check_every : int
        Steps between convergence checks.
    min_ess : float
        Also require at least this many effective samples.
    rng : numpy.random.Generator or int or None
    progress : bool
        emcee's progress bar (uses tqdm when installed).
    backend : str or path, optional
        An HDF5 file (needs h5py): the chain is saved as it runs, and ``resume=True``
        continues a saved chain of the same data and estimate.
    init : str
        Initializer used when ``estimate`` is None (default ``"auto"``, see
        :func:`relax.calibrate`; the choice is kept in ``estimate.diagnostics["init_choice"]``).

    Returns
    -------
    Posterior
    """
    import emcee  # imported where used: ~0.3 s, more than the CLI start-up

    if moves not in MOVES:
        raise ValueError(f"Expected `moves` to be one of {MOVES}, got {moves!r}")
    if not isinstance(data, CalibrationData):
        raise ValueError(f"Expected `data` to be a CalibrationData, got {type(data).__name__}")
    for name, val, low in (
        ("tau_multiple", tau_multiple, 1),
        ("max_steps", max_steps, 1),
        ("check_every", check_every, 1),
    ):
        if not np.isfinite(val) or val < low:
            raise ValueError(f"Expected `{name}` >= {low}, got {val!r}")
    rng = np.random.default_rng(rng)
    t0 = time.perf_counter()
    noise = "auto" if noise is None else noise
    if not isinstance(noise, NoiseModel) and noise not in NOISE_ESTIMATES:
        raise ValueError(
            f"Expected `noise` to be a NoiseModel or one of {NOISE_ESTIMATES}, got {noise!r}"
        )
    if estimate is None:
        estimate = calibrate(data, init=init, noise=noise)  # re-refined below under this model
    elif not isinstance(estimate, Estimate):
        raise ValueError(
            f"Expected `estimate` to be an Estimate or None, got {type(estimate).__name__}"
        )
    # The tangent origin must be this model's mode (the estimate may be of another model).
    choice, method = estimate.diagnostics.get("init_choice"), estimate.method
    estimate = refine(data, estimate, noise=noise)
    if method.endswith("+ml"):  # an ML estimate moved to this model's mode is still "dq+ml"
        estimate = estimate.with_(method=method)
    if choice is not None:  # which initializer started it stays readable
        estimate = estimate.with_(diagnostics={**estimate.diagnostics, "init_choice": choice})
    selection = _noise_selection(noise, estimate)
    if sample_noise and selection["model"] == "ABC":
        raise ValueError(
            "Expected `sample_noise=False` with A's and C's noise unknown (their scales are "
            "always sampled)"
        )
    model_noise = noise if isinstance(noise, NoiseModel) else selection["model"]
    model = PosteriorModel(data, estimate, model_noise, sample_noise=sample_noise)
    ndim = model.ndim
    walkers = 4 * ndim if walkers is None else int(walkers)
    if walkers < 4 * ndim or walkers % 2:
        raise ValueError(
            f"Expected `walkers` to be even and >= {4 * ndim} (4 x dimension), got {walkers}"
        )
    mean0, cov0 = laplace = model.laplace()
    start = _in_support(
        model, mean0 + rng.multivariate_normal(np.zeros(ndim), cov0, size=walkers), mean0, cov0, rng
    )
    if model.mode == "components" and moves == "laplace-de":
        mean0, cov0, start = _warm_up(model, walkers, mean0, cov0, start, rng)
    sampler_backend, done = (
        (None, 0) if backend is None else _backend(backend, model, walkers, resume)
    )
    sampler = emcee.EnsembleSampler(
        walkers,
        ndim,
        model.log_prob,
        vectorize=True,
        moves=_moves(moves, mean0, cov0),
        backend=sampler_backend,
    )
    sampler.random_state = np.random.RandomState(rng.integers(2**31)).get_state()
    state = None if done else start
    if done and sampler_backend.shape != (walkers, ndim):
        raise ValueError(
            f"Expected the saved chain to have {sampler_backend.shape[0]} walkers, "
            f"got walkers={walkers}"
        )
    old_tau, tau, converged = np.inf, None, False
    while sampler.iteration < max_steps:
        steps = min(check_every, max_steps - sampler.iteration)
        state = sampler.run_mcmc(state, steps, progress=progress)
        it = sampler.iteration
        # a walker that has not moved since the start makes emcee's estimate 0/0 (NaN): the
        # autocorrelation time is then at least the chain's length, and it has not converged
        tau = np.nan_to_num(autocorr_time(sampler.get_chain()), nan=float(it))
        ess = walkers * (it - 2 * np.max(tau)) / np.max(tau)
        if (
            it > tau_multiple * np.max(tau)
            and np.all(np.abs(old_tau - tau) < 0.1 * tau)
            and ess >= min_ess
        ):
            converged = True
            break
        old_tau = tau
    notes = []
    if not converged:
        length = sampler.iteration / np.max(tau)
        why = (
            f"{length:.1f} autocorrelation times (< {tau_multiple:g})"
            if length <= tau_multiple
            else f"{length:.1f} autocorrelation times but tau not yet stable"
            + (f" or ESS < {min_ess:g}" if min_ess > 0 else "")
        )
        msg = (
            f"emcee stopped at the cap of {max_steps} steps, {why}: the intervals are less reliable"
        )
        warnings.warn(msg, RuntimeWarning, stacklevel=3)
        notes.append(msg)
    it = sampler.iteration
    burn = int(min(np.ceil(2 * np.max(tau)), it // 2))
    thin = max(1, int(0.5 * np.min(tau)))
    chain = sampler.get_chain(discard=burn, thin=thin, flat=True)
    logp = sampler.get_log_prob(discard=burn, thin=thin, flat=True)
    delta = chain[:, :18]
    if model.mode == "marginal":
        noise_samples = model.draw_noise(delta, rng)
    elif model.mode == "sampled":
        noise_samples = np.exp(chain[:, 18:20])
    elif model.mode == "components":
        noise_samples = model.scales(chain[:, 18:22])
    else:
        noise_samples = None
    ess = float(walkers * (it - burn) / np.max(tau))
    return Posterior(
        estimate=estimate,
        samples=delta,
        noise_samples=noise_samples,
        mean=delta.mean(axis=0),
        cov=np.cov(delta, rowvar=False),
        laplace=laplace[1][:18, :18],
        tau=tau,
        acceptance=float(np.mean(sampler.acceptance_fraction)),
        ess=ess,
        steps=it,
        walkers=walkers,
        burn=burn,
        thin=thin,
        converged=converged,
        wall_time=time.perf_counter() - t0,
        mode=model.mode,
        moves=moves,
        names=model.names,
        warnings=tuple(notes),
        log_prob=logp,
        noise=noise if isinstance(noise, NoiseModel) else None,
        noise_selection=selection,
    )


def autocorr_time(chain, c=5):
    """emcee's integrated autocorrelation time (``integrated_time(chain, c, tol=0)``), (ndim,),
    of a chain (steps, walkers, ndim), with one FFT over every walker and parameter.

    emcee transforms each walker's series of each parameter on its own (22 x 88 small complex
    FFTs per check at n = 120, a tenth of the sampler's time); here one real FFT of them all. The
    times agree with emcee's to rounding (tests/unit/uncertainty/test_posterior.py). A walker that
    has not moved gives NaN, as emcee's does.
    """
    n_t, n_w, n_d = chain.shape
    x = np.ascontiguousarray(np.moveaxis(chain, 0, -1))  # (walkers, ndim, steps)
    m = 1 << max(0, int(n_t - 1).bit_length())  # emcee's next power of two
    f = np.fft.rfft(x - np.mean(x, axis=-1, keepdims=True), n=2 * m, axis=-1)
    acf = np.fft.irfft(f.real**2 + f.imag**2, n=2 * m, axis=-1)[..., :n_t]
    with np.errstate(invalid="ignore", divide="ignore"):
        acf /= acf[..., :1]
    mean = np.zeros((n_d, n_t))
    for k in range(n_w):  # summed walker by walker, as emcee does
        mean += acf[k]
    mean /= n_w
    taus = 2.0 * np.cumsum(mean, axis=-1) - 1.0
    # emcee's window: the first lag m with m >= c tau(m), else the last
    inside = np.arange(n_t) < c * taus
    window = np.where(np.any(inside, axis=-1), np.argmin(inside, axis=-1), n_t - 1)
    return taus[np.arange(n_d), window]


def _in_support(model, start, mean, cov, rng, rounds=10):
    """The walkers' start with every point of zero posterior density redrawn.

    A Gaussian start can put a scale of A's or C's noise below zero, where the density is zero
    (log -inf); a walker there makes emcee's acceptance ratio -inf - (-inf). Such points are
    drawn again (``rounds`` times at most), then put at the mode. A start inside the support
    draws nothing more.
    """
    for _ in range(rounds):
        bad = ~np.isfinite(model.log_prob(start))
        if not bad.any():
            return start
        start[bad] = mean + rng.multivariate_normal(np.zeros(len(mean)), cov, size=int(bad.sum()))
    start[~np.isfinite(model.log_prob(start))] = mean
    return start


#: Steps of the warm-up chain that adapts the independence proposal with unknown robot noise.
WARM_UP_STEPS = 100
#: Steps of differential evolution alone before that warm-up (discarded too).
DE_BURN_STEPS = 400


def _warm_up(model, walkers, mean, cov, start, rng):
    r"""A discarded warm-up chain whose moments replace the Laplace proposal (robot noise unknown).

    With A's and C's scales unknown the posterior of X, Y, Z is a scale mixture: its variance
    is the conditional one averaged over the scales, measured up to 1.4 times the Laplace
    approximation's at n = 40, and the scales are correlated with the translations. An
    independence proposal from the Laplace Gaussian then accepts seldom; one from the mean and
    covariance of :data:`WARM_UP_STEPS` steps of the same sampler fits. The warm-up is thrown
    away and the proposal then stays fixed, so the main chain is an exact (non-adaptive)
    Metropolis–Hastings chain.

    Before it, :data:`DE_BURN_STEPS` steps of differential evolution alone (discarded) carry the
    walkers from the Laplace start to the posterior: where a scale's posterior reaches zero
    the start can be far from it, and a proposal fitted there holds the walkers near it (B-only
    data with ``"ABC"`` chosen, n = 120, seed 32: C's rotation scale at a median of 1.26e-3
    rad early in the chain against 4e-4 in the posterior; acceptance 0.09, tau > 200 without
    this step; docs/uncertainty.md).

    Returns
    -------
    mean : ndarray, shape (ndim,)
    cov : ndarray, shape (ndim, ndim)
    start : ndarray, shape (walkers, ndim)
        The walkers at the end of the warm-up.
    """
    import emcee  # imported where used: ~0.3 s, more than the CLI start-up

    burn = emcee.EnsembleSampler(
        walkers, model.ndim, model.log_prob, vectorize=True, moves=_moves("de", mean, cov)
    )
    burn.random_state = np.random.RandomState(rng.integers(2**31)).get_state()
    start = burn.run_mcmc(start, DE_BURN_STEPS).coords
    chain = burn.get_chain(discard=DE_BURN_STEPS // 2, flat=True)
    mean, cov = chain.mean(axis=0), np.cov(chain, rowvar=False)
    warm = emcee.EnsembleSampler(
        walkers, model.ndim, model.log_prob, vectorize=True, moves=_moves("laplace-de", mean, cov)
    )
    warm.random_state = np.random.RandomState(rng.integers(2**31)).get_state()
    state = warm.run_mcmc(start, WARM_UP_STEPS)
    chain = warm.get_chain(discard=WARM_UP_STEPS // 2, flat=True)
    emp = np.cov(chain, rowvar=False)
    return chain.mean(axis=0), emp + 1e-12 * np.diag(np.diag(emp)), state.coords


def _noise_selection(noise, estimate):
    """Which noise model the posterior uses, and why: the ``noise_selection`` record.

    ``model`` is ``"given"``, ``"B"`` or ``"ABC"``; ``requested`` what the caller asked for;
    ``abc_score`` the refiner's score statistic for A and C noise (``"auto"``), with its
    ``threshold``; ``refiner_noise`` the refiner's scales (rad, m).
    """
    record = estimate.diagnostics.get("noise") or {}
    if isinstance(noise, NoiseModel):
        model, requested = "given", "given"
    else:
        requested = noise
        model = "ABC" if record.get("estimated_components") == "ABC" else "B"
    out = {
        "requested": requested,
        "model": model,
        "abc_score": estimate.diagnostics.get("abc_score"),
        "threshold": ABC_SCORE_THRESHOLD if requested == "auto" else None,
        "refiner_noise": {k: record.get(k) for k in ("A", "B", "C")} if record else None,
    }
    return out
