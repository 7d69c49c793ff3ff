r"""Robust estimation for any chain: Huber and Cauchy reweighting, and consensus before them.

The method of :mod:`relax.robust`, on a chain's residuals at its measured stream S: each
measurement's whitened norm :math:`e_i = \lVert \Sigma_i^{-1/2} r_i\rVert` (:math:`\Sigma_i` of
:func:`relax.chain.problem.stream_covariances`: S's scales, given or estimated robustly from the
median residual norms, and the other streams' given scales propagated) gets the weight of the
loss (:func:`relax.robust.loss_weights`); :func:`relax.chain.refine_chain` minimises
:math:`\sum_i w_i e_i^2` with those weights (its ``sw``), repeated to a fixed point
(iteratively reweighted least squares). Once the weights settle, the measurements beyond the
0.999 quantile of :math:`\chi^2_6` are flagged and the rest refitted by plain ML (S's scales
profiled from them). The consensus stage fits the chain's initializer to random small subsets,
scores each hypothesis by the median whitened norm of every measurement (least median of
squares), stops once a subset free of outliers has been drawn with the requested confidence,
and refits the best hypothesis's inliers. References: :mod:`relax.robust`.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import DegenerateMotionError
from ..registry import get_initializer
from ..robust import (
    INLIER_CHI2,
    LOSSES,
    ROBUST,
    TUNING,
    _ransac,
    _subset_size,
    loss_weights,
    robust_scales,
)
from .kernel import ChainKernel
from .linear import minimum_measurements
from .problem import stream_covariances
from .refine import refine_chain

__all__ = ["chain_whitened_norms", "irls_chain", "consensus_chain", "robust_chain"]


def _given(noise):
    return {k: tuple(v) for k, v in dict(noise or {}).items() if v is not None}


def _residuals(kernel, Ts):
    return kernel.evaluate(Ts, jacobian=False)[0]


def chain_whitened_norms(kernel, Ts, streams, scales, r=None):
    """``e_i`` (n,): each residual whitened by its covariance under ``scales`` (per stream, rad
    and m; the measured stream's required)."""
    r = _residuals(kernel, Ts) if r is None else r
    Sigma = stream_covariances(kernel, Ts, streams, scales)
    return np.sqrt(np.einsum("ni,ni->n", r, np.linalg.solve(Sigma, r[..., None])[..., 0]))


def _working(noise, chain, r):
    """The given scales, with S's from the median residual norms where not given."""
    scales = _given(noise)
    scales.setdefault(chain.measured, robust_scales(r))
    return scales


def _fitted_scales(est, noise, chain):
    """The given scales, with S's as the refiner estimated them."""
    scales = _given(noise)
    if chain.measured not in scales:
        scales[chain.measured] = tuple(est.diagnostics["noise"]["scales"][chain.measured])
    return scales


def _inlier_refit(data, chain, kernel, streams, est, inliers, noise, max_nfev, passes=3):
    """ML fit of the inliers alone (weights 0/1), S's scales profiled from them; re-flag,
    repeat."""
    for _ in range(passes):
        out = refine_chain(
            data, chain, est, noise=_given(noise), max_nfev=max_nfev, sw=inliers * 1.0
        )
        scales = _fitted_scales(out, noise, chain)
        flags = chain_whitened_norms(kernel, out.transforms, streams, scales) ** 2 <= INLIER_CHI2
        if np.array_equal(flags, inliers) or flags.sum() < 3:
            break
        est, inliers = out, flags
    return out, flags, scales


def _scales_info(scales, noise, chain):
    return {
        "scales": {k: [float(x) for x in v] for k, v in scales.items()},
        "estimated": [] if chain.measured in _given(noise) else [chain.measured],
        "units": "rad, m (per-axis standard deviations)",
    }


def irls_chain(
    data,
    chain,
    estimate,
    loss="huber",
    noise=None,
    c=None,
    max_iter=30,
    wtol=1e-3,
    max_nfev=200,
    final_refit=True,
):
    r"""Minimise :math:`\sum_i \rho(e_i)` over a chain's unknowns by reweighting its ML refiner.

    Parameters
    ----------
    data : relax.chain.ChainData
    chain : relax.chain.Chain
    estimate : relax.chain.ChainEstimate
        The start (for gross outliers, :func:`consensus_chain` first).
    loss : {"huber", "cauchy"}
    noise : mapping of str to (float, float), optional
        Given per-stream scales (rad, m); the measured stream's, where not given, re-estimated
        from the median residual norms at every iteration.
    c : float, optional
        Tuning constant on the whitened norm (default :data:`relax.robust.TUNING`).
    max_iter : int
    wtol : float
        Stop when no weight changes by more than this.
    max_nfev : int
    final_refit : bool
        Finish with the ML fit of the flagged inliers alone (see :func:`relax.robust.irls`).

    Returns
    -------
    relax.chain.ChainEstimate
        ``diagnostics["robust"]``: the loss, weights (n,), inlier flags (n,), the scales, the
        iterations; ``diagnostics["inliers"]`` the flags.
    """
    if loss not in LOSSES:
        raise ValueError(f"Expected `loss` to be one of {LOSSES}, got {loss!r}")
    t0 = time.perf_counter()
    streams = data.require(chain)
    kernel = ChainKernel(chain, streams)
    out, w = estimate, None
    for it in range(1, max_iter + 1):  # noqa: B007 (reported as the iteration count)
        r = _residuals(kernel, out.transforms)
        scales = _working(noise, chain, r)
        w_new = loss_weights(
            chain_whitened_norms(kernel, out.transforms, streams, scales, r), loss, c
        )
        if w is not None and np.max(np.abs(w_new - w)) < wtol:
            break
        w = w_new
        out = refine_chain(data, chain, out, noise=scales, max_nfev=max_nfev, sw=np.sqrt(w))
    scales = _working(noise, chain, _residuals(kernel, out.transforms))
    e = chain_whitened_norms(kernel, out.transforms, streams, scales)
    w, inliers = loss_weights(e, loss, c), e**2 <= INLIER_CHI2
    if final_refit and inliers.sum() >= 3:
        out, inliers, scales = _inlier_refit(
            data, chain, kernel, streams, out, inliers, noise, max_nfev
        )
    info = {
        "loss": loss,
        "tuning": TUNING[loss] if c is None else float(c),
        "weights": w,
        "inliers": inliers,
        "n_inliers": int(inliers.sum()),
        "noise": _scales_info(scales, noise, chain),
        "iterations": it,
        "final_refit": bool(final_refit),
        "wall_time_s": time.perf_counter() - t0,
    }
    return out.with_(
        method=f"{estimate.method}+ml[{loss}]",
        wall_time=time.perf_counter() - t0,
        diagnostics={
            **out.diagnostics,
            "robust": {**estimate.diagnostics.get("robust", {}), **info},
            "inliers": inliers,
        },
        initial=estimate,
    )


def consensus_chain(
    data,
    chain,
    init="linear",
    init_options=None,
    subset_size=None,
    max_trials=300,
    min_trials=20,
    confidence=0.999,
    noise=None,
    rng=0,
    max_nfev=200,
):
    r"""RANSAC over small subsets with a chain's initializer, least-median scoring, then an
    inlier refit (:func:`relax.robust.consensus`, for any chain).

    Parameters
    ----------
    data : relax.chain.ChainData
    chain : relax.chain.Chain
    init : str
        An initializer that serves the chain, run on each subset.
    init_options : dict, optional
    subset_size : int, optional
        Default one more than the fewest measurements the initializer and the chain's rotation
        lift (:func:`relax.chain.linear.minimum_measurements`) need, at most ``n - 1``.
    max_trials, min_trials, confidence
        As in :func:`relax.robust.consensus`.
    noise : mapping of str to (float, float), optional
    rng : numpy.random.Generator or int or None

    Returns
    -------
    relax.chain.ChainEstimate
        The ML refit of the best hypothesis's inliers; ``diagnostics["robust"]["consensus"]``:
        trials, subset size, the best median score, the inlier flags.
    """
    t0 = time.perf_counter()
    rng = np.random.default_rng(rng)
    spec = get_initializer(init)
    if not spec.requirements.serves(chain):
        raise ValueError(
            f"Expected `init` to be an initializer of {chain.equation!r}, got {init!r}"
        )
    opts = dict(init_options or {})
    streams = data.require(chain)
    kernel = ChainKernel(chain, streams)
    n = data.n
    need = max(spec.requirements.min_measurements, minimum_measurements(chain))
    s = _subset_size(subset_size, need, n)
    best, best_score, best_r, trials, failures = _ransac(
        n,
        s,
        lambda idx: spec(data.subset(idx), chain=chain, **opts),
        lambda est: _residuals(kernel, est.transforms),
        _given(noise).get(chain.measured),
        rng,
        max_trials,
        min_trials,
        confidence,
    )
    if best is None:
        raise DegenerateMotionError(
            f"Expected some subset of {s} measurements to be solvable by {init!r} for "
            f"{chain.equation!r}, but all {trials} failed"
        )
    scales = _working(noise, chain, best_r)
    e = chain_whitened_norms(kernel, best.transforms, streams, scales, best_r)
    inliers = e**2 <= INLIER_CHI2
    if inliers.sum() < max(s, 3):
        # Too few within the cut (a poor best subset): keep the better half rather than give up.
        inliers = np.isin(np.arange(n), np.argsort(e)[: max(s, n // 2)])
    t_consensus = time.perf_counter() - t0
    out, inliers, scales = _inlier_refit(
        data, chain, kernel, streams, best, inliers, noise, max_nfev
    )
    info = {
        "trials": trials,
        "failed_subsets": failures,
        "subset_size": s,
        "init": init,
        "best_median_score": best_score,
        "inliers": inliers,
        "wall_time_s": t_consensus,
    }
    return out.with_(
        method=f"consensus({init})",
        wall_time=time.perf_counter() - t0,
        diagnostics={
            **out.diagnostics,
            "robust": {
                "consensus": info,
                "inliers": inliers,
                "n_inliers": int(inliers.sum()),
                "noise": _scales_info(scales, noise, chain),
            },
            "inliers": inliers,
        },
        initial=best,
    )


def robust_chain(
    data, chain, estimate, robust, init="linear", init_options=None, noise=None, rng=0, max_nfev=200
):
    """Apply ``robust`` (one of :data:`relax.robust.ROBUST`) after ``estimate`` (the
    initializer's, on all data): as :func:`relax.robust.robust_refine`, for any chain."""
    if robust not in ROBUST:
        raise ValueError(f"Expected `robust` to be None or one of {ROBUST}, got {robust!r}")
    stages = robust.split("+")
    start = estimate
    if stages[0] == "consensus":
        start = consensus_chain(
            data,
            chain,
            init=init,
            init_options=init_options,
            noise=noise,
            rng=rng,
            max_nfev=max_nfev,
        )
        stages = stages[1:]
    if not stages:
        return start
    return irls_chain(data, chain, start, loss=stages[0], noise=noise, max_nfev=max_nfev)
