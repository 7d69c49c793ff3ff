r"""A chain's data-quality screen (``axbycz check --chain``): the fit, its outliers, the
stream directions, the units, and the verdict of :func:`relax.quality.judge`.

The fit is :func:`relax.calibrate` with the options ``calibrate --chain`` takes, so the two
agree on the verdict. The outliers are the measurements whose squared whitened residual (the
measured stream's scales as estimated or given, the other streams' given ones propagated:
:func:`relax.chain.robust.chain_whitened_norms`) exceeds the 0.999 quantile of
:math:`\chi^2_6`, a warning above :data:`relax.quality.OUTLIER_WARN_FRACTION` of them. The
usual cause of data no chain explains being a stream recorded in the other direction (camera to
target for target to camera), every combination of the chain's streams is inverted and fitted
again, and one whose median residuals are both below :data:`relax.diagnostics.BETTER` of the
data's as given is reported (:func:`relax.diagnostics.check_conventions` for A X B = Y C Z).
"""

from __future__ import annotations

import itertools
import warnings
from functools import partial

import numpy as np

from ..calibrate import calibrate
from ..diagnostics.consistency import BETTER, ROUGH_SLACK, attempt
from ..diagnostics.findings import Finding
from ..errors import DegenerateMotionError, InconsistentDataWarning
from ..quality import OUTLIER_WARN_FRACTION, judge
from ..robust import INLIER_CHI2
from ..se3 import inverse_transform
from .calibrate import calibrate_chain
from .data import ChainData
from .kernel import ChainKernel
from .quality import chain_findings
from .robust import chain_whitened_norms

__all__ = ["check_chain", "chain_conventions", "chain_outliers"]


def chain_outliers(data, chain, estimate, noise=None) -> np.ndarray:
    """Indices of the measurements beyond the :math:`\\chi^2_6` 0.999 cut at ``estimate``."""
    streams = data.require(chain)
    scales = {k: tuple(v) for k, v in dict(noise or {}).items() if v is not None}
    if chain.measured not in scales:
        scales[chain.measured] = tuple(estimate.diagnostics["noise"]["scales"][chain.measured])
    e = chain_whitened_norms(ChainKernel(chain, streams), estimate.transforms, streams, scales)
    return np.flatnonzero(e**2 > INLIER_CHI2)


def _medians(est):
    c = est.diagnostics["consistency"]
    return c["median_rotation_deg"], c["median_translation_mm"]


def chain_conventions(data, chain, base, noise=None, better=BETTER):
    """Median residuals with every combination of the chain's streams inverted.

    Parameters
    ----------
    data : relax.chain.ChainData
    chain : relax.chain.Chain
    base : (float, float)
        Median rotation (deg) and translation (mm) residuals of the data as given.
    noise : mapping of str to (float, float), optional
    better : float

    Returns
    -------
    rows : list of dict
        ``convention`` (``"inverted A, B"``), ``median_rotation_deg``,
        ``median_translation_mm`` of the closed form (``refined`` True on the one row fitted
        again by the ML refiner), or ``error`` where that inversion does not solve.
    best : dict or None
        The likeliest row, refined, when its medians are both below ``better`` times ``base``;
        its ``alike`` lists the other rows that are (the chain's symmetries: ``"A X B = Y"`` with
        A and B inverted is itself with X and Y exchanged).
    """
    streams = data.require(chain)
    rough = partial(calibrate_chain, chain=chain, noise=noise, refine=False)

    def row(which, solve):
        flipped = ChainData(
            {s: inverse_transform(T) if s in which else T for s, T in streams.items()}
        )
        est, err, _ = attempt(solve, flipped)
        out = {"convention": "inverted " + ", ".join(which), "which": which}
        if est is None:
            return {**out, "error": err}
        med_r, med_t = _medians(est)
        return {**out, "median_rotation_deg": med_r, "median_translation_mm": med_t}

    # The closed form for the table, the ML fit for the likeliest one only (as check_conventions:
    # refining moves the rotations little, so a rough rotation far off rules one out).
    rows = [
        row(which, rough)
        for k in range(1, len(streams) + 1)
        for which in itertools.combinations(chain.streams, k)
    ]
    fits = [r for r in rows if "error" not in r]
    score = lambda r: (  # noqa: E731
        r["median_rotation_deg"] / max(base[0], 1e-12)
        + r["median_translation_mm"] / max(base[1], 1e-12)
    )
    cand = min(fits, key=score, default=None)
    if cand is not None and cand["median_rotation_deg"] < ROUGH_SLACK * better * base[0]:
        refit = row(cand["which"], partial(rough, refine=True))
        if "error" not in refit:
            rows[rows.index(cand)] = cand = {**refit, "refined": True}
    for r in rows:
        r.pop("which", None)

    def much(r):
        return (
            "error" not in r
            and r["median_rotation_deg"] < better * base[0]
            and r["median_translation_mm"] < better * base[1]
        )

    if cand is not None and much(cand):
        # another inversion explaining the data as well (A X B = Y: inverting A and B swaps the
        # roles of X and Y): the residuals alone cannot tell them apart
        alike = [r["convention"] for r in rows if r is not cand and much(r)]
        return rows, {**cand, "alike": alike}
    return rows, None


def check_chain(data, chain, init="auto", noise=None, robust=None, conventions=True) -> dict:
    """The data-quality report of a chain's data set.

    Parameters
    ----------
    data : relax.chain.ChainData
    chain : relax.chain.Chain
    init, noise, robust
        As for :func:`relax.chain.calibrate_chain` (``calibrate --chain``'s options).
    conventions : bool
        Screen the inverted streams.

    Returns
    -------
    dict
        ``verdict`` (a :class:`relax.quality.Verdict`), ``estimate`` (a ChainEstimate, None when
        undetermined), ``findings``, ``outliers`` (indices), ``conventions`` (rows) and
        ``better`` (the row that fits much better, or None).
    """
    out = {"estimate": None, "findings": [], "outliers": [], "conventions": [], "better": None}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", InconsistentDataWarning)  # the verdict says it
        try:
            est = calibrate(data, init=init, noise=noise, robust=robust, chain=chain)
        except DegenerateMotionError as exc:
            return {**out, "verdict": judge(error=exc)}
    findings = chain_findings(data, est)
    if "noise" in est.diagnostics:
        idx = chain_outliers(data, chain, est, noise)
        out["outliers"] = idx.tolist()
        if idx.size:
            frac = idx.size / data.n
            listed = ", ".join(map(str, idx[:20])) + (" ..." if idx.size > 20 else "")
            findings.append(
                Finding(
                    "warning" if frac > OUTLIER_WARN_FRACTION else "note",
                    "outliers",
                    f"{idx.size} of {data.n} measurements beyond the chi-square cut (rows "
                    f"{listed}, 0-based); `--robust` down-weights them",
                )
            )
    if conventions:
        rows, best = chain_conventions(data, chain, _medians(est), noise)
        out.update(conventions=rows, better=best)
        if best is not None:
            findings.append(
                Finding(
                    "warning",
                    "conventions",
                    f"the fit is much better with {best['convention']} (median residuals "
                    f"{best['median_rotation_deg']:.3g} deg, {best['median_translation_mm']:.3g} "
                    f"mm): the file may hold the inverse transforms of "
                    f"{best['convention'].removeprefix('inverted ')}"
                    + (
                        f" ({'; '.join(best['alike'])} fits as well: the residuals cannot tell "
                        f"them apart)"
                        if best["alike"]
                        else ""
                    ),
                )
            )
    return {**out, "estimate": est, "findings": findings, "verdict": judge(findings, est)}
