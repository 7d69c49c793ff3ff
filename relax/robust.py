r"""Robust estimation: Huber and Cauchy losses by reweighting, and a consensus stage before them.

*Robust losses.* Each measurement row's whitened residual norm
:math:`e_i = \lVert \Sigma^{-1/2} r_i \rVert` (six components; :math:`e_i^2 \sim
\chi^2_6` for an inlier) gets the weight of an M-estimator,

.. math::

    w_{\mathrm{Huber}}(e) = \min(1, c/e), \qquad
    w_{\mathrm{Cauchy}}(e) = \frac{1}{1 + (e/c)^2},

and the shared refiner (:func:`relax.refiner.refine`, objective ``"ml"``)
minimises :math:`\sum_i w_i e_i^2`; iterating to a fixed point of the weights
(iteratively reweighted least squares) minimises :math:`\sum_i \rho(e_i)`.
When no noise model is given, the scales are estimated robustly each
iteration from the median residual norms (50% breakdown). The rows are those of
:meth:`relax.data.CalibrationData.measurements`: the joint rows and the paired
held-still rows are weighted, flagged and left out alike. Once the weights
settle, the measurements whose squared whitened residual exceeds the 0.999
quantile of :math:`\chi^2_6` are flagged as outliers and the rest are refitted
by plain ML, the refiner estimating the noise (A's and C's components too)
from them: the one-step "reweighted least squares" of Rousseeuw and Leroy,
which restores the efficiency that a bounded-influence loss gives away.

*Consensus.* Before the losses, :func:`consensus` fits an initializer to small
random subsets (RANSAC; Fischler and Bolles 1981), scores every hypothesis by
the median whitened residual of all measurements (least median of squares;
Rousseeuw 1984), stops adaptively once a subset free of outliers has been
drawn with the requested confidence, and refits the best hypothesis's inliers.
A gross outlier then cannot drag the starting point far enough for the
reweighting to follow it.

References
----------
P. J. Huber, "Robust estimation of a location parameter", Ann. Math. Stat.
35(1), 1964. https://doi.org/10.1214/aoms/1177703732

M. A. Fischler, R. C. Bolles, "Random sample consensus", Commun. ACM 24(6),
1981. https://doi.org/10.1145/358669.358692

P. J. Rousseeuw, "Least median of squares regression", J. Am. Stat. Assoc.
79(388), 1984. https://doi.org/10.1080/01621459.1984.10477105

P. J. Rousseeuw, A. M. Leroy, *Robust Regression and Outlier Detection*,
Wiley, 1987. https://doi.org/10.1002/0471725382

P. H. S. Torr, A. Zisserman, "MLESAC: a new robust estimator with application
to estimating image geometry", CVIU 78(1), 2000 (MSAC).
https://doi.org/10.1006/cviu.1999.0832
"""

from __future__ import annotations

import math
import time

import numpy as np

from .contracts import noise_model
from .estimate import Estimate
from .noise import NoiseModel
from .refiner import refine
from .registry import get_initializer
from .residuals import tangent_residuals

__all__ = [
    "LOSSES",
    "ROBUST",
    "loss_weights",
    "robust_scales",
    "whitened_norms",
    "model_whitened_norms",
    "irls",
    "consensus",
    "robust_refine",
    "INLIER_CHI2",
    "TUNING",
    "ROWS_ORDER",
]

LOSSES = ("huber", "cauchy")
#: Values of ``calibrate(robust=...)``.
ROBUST = ("huber", "cauchy", "consensus", "consensus+huber", "consensus+cauchy")


# The chi-square quantiles below are written out (to the last digit of scipy.stats.chi2.ppf, checked
# in tests/unit/relax/test_robust.py): scipy.stats costs ~0.8 s to import, more than all the
# rest of `axbycz calibrate`'s start-up.
#: Tuning constants on the whitened norm: Huber at the 95% point of chi_6 (sqrt(chi2_6.ppf(0.95))),
#: Cauchy at its 99% point.
TUNING = {"huber": 3.54846265920102, "cauchy": 4.100230948345584}
#: A measurement is an inlier when its squared whitened residual is below this chi^2_6 quantile
#: (chi2_6.ppf(0.999)).
INLIER_CHI2 = 22.457744484825323
#: Median norm of three independent unit normals, sqrt(chi2_3.ppf(0.5)): converts median norms to
#: sigmas.
_MEDIAN_NORM3 = 1.5381722544550522
_FLOOR = 1e-12
#: The rows that the weights and inlier flags of a robust fit index, in order.
ROWS_ORDER = (
    "the rows of CalibrationData.measurements(): the joint rows, then the paired held-still "
    "rows (A-, C-, then B-fixed groups, each in stored order)"
)


def loss_weights(e, loss, c=None):
    """IRLS weights ``psi(e)/e`` of the Huber or Cauchy loss at whitened norms ``e`` (n,)."""
    if loss not in LOSSES:
        raise ValueError(f"Expected `loss` to be one of {LOSSES}, got {loss!r}")
    c = TUNING[loss] if c is None else float(c)
    e = np.asarray(e, dtype=float)
    if loss == "huber":
        return np.minimum(1.0, c / np.maximum(e, _FLOOR))
    return 1.0 / (1.0 + (e / c) ** 2)


def robust_scales(r, subset=None):
    """Per-axis (rotation rad, translation m) scales from the median residual norms of ``r``.

    ``r`` holds the residuals, shape (n, 6).
    """
    r = np.asarray(r)[subset] if subset is not None else np.asarray(r)
    rot = np.median(np.linalg.norm(r[:, :3], axis=1)) / _MEDIAN_NORM3
    tr = np.median(np.linalg.norm(r[:, 3:], axis=1)) / _MEDIAN_NORM3
    return max(float(rot), _FLOOR), max(float(tr), _FLOOR)


def whitened_norms(r, scales):
    """``e_i = |r_i / sigma|`` with ``scales = (sigma_rot, sigma_trans)``, shape (n,)."""
    w = np.repeat(1.0 / np.asarray(scales, dtype=float), 3)
    return np.linalg.norm(np.asarray(r) * w, axis=1)


def _residuals(data, Ts):
    """Tangent residuals of every row of ``data.measurements()``, shape (N, 6)."""
    return tangent_residuals(*data.measurements(), *Ts, jacobian=False)[0]


def model_whitened_norms(data, Ts, model):
    """``e_i = |L_i r_i|``, each residual whitened by its covariance under ``model``, shape (N,).

    One per row of ``data.measurements()`` (the joint rows, then the paired held-still rows).
    """
    A, B, C = data.measurements()
    r, _, P = tangent_residuals(A, B, C, *Ts, jacobian=False)
    L = model.whitening(A, Ts[0], Ts[2], P)
    return np.linalg.norm(np.einsum("nij,nj->ni", L, r), axis=1)


def _rows(data):
    """What the flags and weights (N,) index: counts and order of ``data.measurements()``."""
    return {
        "joint": data.n,
        "held_still": data.n_measurements - data.n,
        "order": ROWS_ORDER,
    }


def _model_of(est, noise):
    """The given noise model, else the one the refiner estimated for ``est``."""
    if noise is not None:
        return noise
    return noise_model(est)


def _working_model(data, Ts, noise):
    """Noise of the reweighting steps: the given model, else B scales from median residual norms."""
    return noise if noise is not None else NoiseModel(B=robust_scales(_residuals(data, Ts)))


def _inlier_refit(data, est, inliers, noise, max_nfev, passes=3):
    """ML fit of the inliers alone (weights 0/1); re-flag the inliers, repeat.

    The refiner estimates the noise from the inliers.
    """
    for _ in range(passes):
        out = refine(
            data, est, objective="ml", noise=noise, weights=inliers.astype(float), max_nfev=max_nfev
        )
        model = _model_of(out, noise)
        flags = model_whitened_norms(data, out.transforms, model) ** 2 <= INLIER_CHI2
        if np.array_equal(flags, inliers) or flags.sum() < 3:
            break
        est, inliers = out, flags
    return out, flags, model


def _scales_info(model, estimated):
    return {
        "rotation_rad": model.B[0],
        "translation_m": model.B[1],
        "A": model.A,
        "C": model.C,
        "estimated": estimated,
    }


def irls(
    data,
    estimate,
    loss="huber",
    noise=None,
    c=None,
    max_iter=30,
    wtol=1e-3,
    max_nfev=200,
    final_refit=True,
):
    r"""Minimise :math:`\sum_i \rho(e_i)` by reweighting the shared ML refiner.

    Parameters
    ----------
    data : CalibrationData
    estimate : Estimate
        Starting point (for gross outliers, use :func:`consensus` first).
    loss : {"huber", "cauchy"}
    noise : NoiseModel, optional
        Fixed noise model; default: B's scales re-estimated robustly (median
        residual norms) at every iteration.
    c : float, optional
        Tuning constant on the whitened norm (default :data:`TUNING`).
    max_iter : int
    wtol : float
        Stop when no weight changes by more than this.
    final_refit : bool
        Finish with an ML fit of the flagged inliers alone (weights 0/1, the
        refiner estimating the noise, A's and C's included, from them).
        Huber's influence is bounded but does not vanish, so a few gross
        outliers still bias its minimum; rejecting them once identified
        restores the efficiency of the ML estimate on the inliers (the
        "reweighted least squares" step of Rousseeuw and Leroy, 1987).

    Returns
    -------
    Estimate
        ``diagnostics["robust"]`` holds the loss, weights (N,), the inlier
        flags (N,), the noise scales, the iteration count and ``rows`` (what
        the N entries are: :data:`ROWS_ORDER`, the joint and held-still
        counts); ``diagnostics["inliers"]`` repeats the flags. A row is an
        inlier when its squared whitened residual is below :data:`INLIER_CHI2`.
        N is ``data.n_measurements``: every row of ``data.measurements()``,
        joint and paired held-still alike, is weighted and flagged.
    """
    if loss not in LOSSES:
        raise ValueError(f"Expected `loss` to be one of {LOSSES}, got {loss!r}")
    t0 = time.perf_counter()
    out, w = estimate, None
    # The count survives the loop: it is reported as the iteration count.
    for it in range(1, max_iter + 1):  # noqa: B007
        model = _working_model(data, out.transforms, noise)
        w_new = loss_weights(model_whitened_norms(data, out.transforms, model), loss, c)
        if w is not None and np.max(np.abs(w_new - w)) < wtol:
            break
        w = w_new
        out = refine(data, out, objective="ml", noise=model, weights=w, max_nfev=max_nfev)
    model = _working_model(data, out.transforms, noise)
    e = model_whitened_norms(data, out.transforms, model)
    w, inliers = loss_weights(e, loss, c), e**2 <= INLIER_CHI2
    if final_refit and inliers.sum() >= 3:
        out, inliers, model = _inlier_refit(data, out, inliers, noise, max_nfev)
    info = {
        "loss": loss,
        "tuning": TUNING[loss] if c is None else float(c),
        "weights": w,
        "inliers": inliers,
        "n_inliers": int(inliers.sum()),
        "scales": _scales_info(model, noise is None),
        "iterations": it,
        "final_refit": bool(final_refit),
        "rows": _rows(data),
        "wall_time_s": time.perf_counter() - t0,
    }
    diag = {
        **out.diagnostics,
        "robust": {**estimate.diagnostics.get("robust", {}), **info},
        "inliers": inliers,
    }
    return Estimate(
        *out.transforms,
        method=f"{estimate.method}+ml[{loss}]",
        wall_time=time.perf_counter() - t0,
        diagnostics=diag,
        initial=estimate,
    )


def consensus(
    data,
    init="dq",
    init_options=None,
    subset_size=None,
    max_trials=300,
    min_trials=20,
    confidence=0.999,
    noise=None,
    rng=0,
    max_nfev=200,
):
    r"""RANSAC over small subsets with an initializer, least-median scoring, then an inlier refit.

    Parameters
    ----------
    data : CalibrationData
    init : str
        A correspondence-based registered initializer, run on each subset
        (the held-still groups, if any, are kept whole; an initializer that
        declares ``given_Z`` gets its Z0 computed once), or its declared
        stand-in (:attr:`relax.registry.Initializer.consensus`, for ``"sdp"``
        the closed form :func:`relax.sdp.rounding.lift_estimate`) when it has one.
    init_options : dict, optional
    subset_size : int, optional
        Measurements per subset; default one more than the initializer's
        declared ``min_measurements``, adapted to small data sets: at most
        ``n - 1``, never below ``min_measurements``, and all ``n`` (a single
        hypothesis, the stage then only flags and refits) when ``n - 1`` is
        below the minimum. A value given here is used as given.
    max_trials, min_trials : int
        Also capped at the number of distinct subsets, ``comb(n, subset_size)``.
    confidence : float
        Stop once a subset of inliers has been drawn with this probability,
        :math:`N = \log(1-p)/\log(1-\varepsilon^s)` for the inlier fraction
        :math:`\varepsilon` of the best hypothesis so far.
    noise : NoiseModel, optional
        Fixed noise model; default B scales from the median residuals of the
        best hypothesis for its inlier cut, then the refiner's own estimate
        (A's and C's components included) from the inliers.
    rng : numpy.random.Generator or int or None

    Returns
    -------
    Estimate
        The ML refit of the best hypothesis's inliers (weights 0/1);
        ``diagnostics["robust"]["consensus"]`` holds trials, subset size, the
        best median score, the inlier flags and the stage's wall time. The
        subsets are drawn from the joint rows (the held-still groups stay
        whole, as the initializers take them); every hypothesis is scored and
        the inliers flagged over all N rows of ``data.measurements()``
        (:data:`ROWS_ORDER`).
    """
    t0 = time.perf_counter()
    rng = np.random.default_rng(rng)
    fn = get_initializer(init)
    # Hypotheses from the initializer's declared stand-in where it has one (the SDP's rounding
    # without its certificate): a subset's fit is scored, never returned.
    hyp = fn.consensus or fn
    opts = dict(init_options or {})
    if fn.requirements.given_Z and "Z" not in opts:
        opts["Z"] = fn(
            data, **opts
        ).Z  # Z0 comes from the held-still groups alone: the same in every subset
    n = data.n
    s = _subset_size(
        subset_size,
        max(fn.requirements.min_measurements, hyp.requirements.min_measurements),
        n,
    )
    search = _ransac(
        n,
        s,
        lambda idx: hyp(data.subset(idx), **opts),
        lambda est: _residuals(data, est.transforms),
        None if noise is None else tuple(noise.B),
        rng,
        max_trials,
        min_trials,
        confidence,
    )
    best, best_score, best_r, trials, failures = search
    if best is None:
        raise ValueError(
            f"Expected some subset of {s} measurements to be solvable by {init!r}, "
            f"but all {trials} failed"
        )
    model = noise if noise is not None else NoiseModel(B=robust_scales(best_r))
    e = model_whitened_norms(data, best.transforms, model)
    inliers = e**2 <= INLIER_CHI2
    if inliers.sum() < max(s, 3):
        # Too few within the cut (a poor best subset): keep the better half rather than give up.
        inliers = np.isin(np.arange(e.size), np.argsort(e)[: max(s, e.size // 2)])
    t_consensus = time.perf_counter() - t0
    out, inliers, model = _inlier_refit(data, best, inliers, noise, max_nfev)
    info = {
        "trials": trials,
        "failed_subsets": failures,
        "subset_size": s,
        "init": init,
        "hypotheses": hyp.name,
        "best_median_score": best_score,
        "inliers": inliers,
        "wall_time_s": t_consensus,
    }
    diag = {
        **out.diagnostics,
        "robust": {
            "consensus": info,
            "inliers": inliers,
            "n_inliers": int(inliers.sum()),
            "scales": _scales_info(model, noise is None),
            "rows": _rows(data),
        },
        "inliers": inliers,
    }
    return Estimate(
        *out.transforms,
        method=f"consensus({init})",
        wall_time=time.perf_counter() - t0,
        diagnostics=diag,
        initial=best,
    )


def _subset_size(subset_size, minimum, n):
    """The subset size asked for (checked), else :func:`_default_subset_size`."""
    if subset_size is None:
        return _default_subset_size(minimum, n)
    s = int(subset_size)
    if not 1 <= s < n:
        raise ValueError(f"Expected `subset_size` between 1 and n - 1 = {n - 1}, got {s}")
    return s


def _ransac(n, s, hypothesis, residuals, given, rng, max_trials, min_trials, confidence):
    """The consensus search of every chain: seeded subsets of ``s`` of ``n`` measurements,
    each one's ``hypothesis(index)`` scored by the median whitened norm of ``residuals(est)``
    (n, 6) over every measurement, until the trials the best hypothesis's inlier share needs.

    ``given``: the measured stream's (rotation, translation) scales, or None (then the first
    solvable subset's robust scales are the yardstick). Returns ``(best, score, residuals,
    trials, failures)``, ``best`` None where every subset failed.
    """
    # Fewer distinct subsets than trials (small n): drawing more would only repeat fits.
    distinct = math.comb(n, s)
    max_trials, min_trials = min(max_trials, distinct), min(min_trials, distinct)
    ref = given
    best, best_score, best_r = None, np.inf, None
    trials, failures, needed = 0, 0, max_trials
    while trials < min(max_trials, max(min_trials, needed)):
        trials += 1
        idx = np.sort(rng.choice(n, size=s, replace=False))
        try:
            est = hypothesis(idx)
        except (ValueError, np.linalg.LinAlgError):  # a degenerate subset: draw another
            failures += 1
            continue
        r = residuals(est)
        if not np.all(np.isfinite(r)):
            failures += 1
            continue
        if ref is None:
            # Least median of squares needs one yardstick for all hypotheses (each one's own robust
            # scales would give every hypothesis the same median): the first solvable subset's
            # scales.
            ref = robust_scales(r)
        score = float(np.median(whitened_norms(r, ref)))
        if best is None or score < best_score:
            best, best_score, best_r = est, score, r
            sc = given if given is not None else robust_scales(r)
            eps = float(np.mean(whitened_norms(r, sc) ** 2 <= INLIER_CHI2))
            needed = _trials_needed(eps, s, confidence)
    return best, best_score, best_r, trials, failures


def _default_subset_size(minimum, n):
    """One more than the initializer's minimum, within what ``n`` measurements allow."""
    minimum = max(int(minimum), 1)
    if n - 1 < minimum:
        return n  # no proper subset is solvable: one hypothesis from all, then the inlier refit
    return min(minimum + 1, n - 1)


def _trials_needed(eps, s, confidence):
    good = eps**s
    if good >= 1.0:
        return 0
    if good <= 0.0:
        return np.inf
    return int(np.ceil(np.log(1.0 - confidence) / np.log(1.0 - good)))


def robust_refine(
    data, estimate, robust, init="dq", init_options=None, noise=None, rng=0, **options
):
    """Apply ``robust`` (one of :data:`ROBUST`) after ``estimate`` (the initializer's, on all data).

    ``"consensus"`` alone returns the inlier refit; ``"consensus+LOSS"`` reweights it with the loss;
    ``"huber"``/``"cauchy"`` reweight starting from ``estimate``. ``options`` go to :func:`irls`
    (``max_nfev`` also to :func:`consensus`).
    """
    if robust not in ROBUST:
        raise ValueError(f"Expected `robust` to be None or one of {ROBUST}, got {robust!r}")
    stages = robust.split("+")
    start = estimate
    if stages[0] == "consensus":
        cap = {k: v for k, v in options.items() if k == "max_nfev"}
        start = consensus(data, init=init, init_options=init_options, noise=noise, rng=rng, **cap)
        stages = stages[1:]
    if not stages:
        return start
    return irls(data, start, loss=stages[0], noise=noise, **options)
