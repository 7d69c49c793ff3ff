"""The user-facing entry point: an initializer, then the shared refiner."""

from __future__ import annotations

import time
import warnings

import numpy as np

from .data import CalibrationData
from .diagnostics import analyze_motions, check_consistency, check_motions, predicted_precision
from .errors import DegeneracyWarning, DegenerateMotionError, InconsistentDataWarning
from .estimate import Estimate
from .noise import NoiseModel
from .refiner import refine as _refine
from .registry import get_initializer
from .robust import robust_refine

__all__ = ["calibrate"]


def calibrate(
    data: CalibrationData,
    init="dq",
    refine=True,
    objective="ml",
    noise=None,
    init_options=None,
    robust=None,
    **refine_options,
) -> Estimate:
    """Calibrate X, Y, Z from a data set.

    Parameters
    ----------
    data : CalibrationData
    init : str
        A registered initializer (see ``relax.initializers()``; ``axbycz methods``).
    refine : bool
        Run the shared Levenberg–Marquardt refiner after the initializer.
    objective : {"ml", "frobenius", "two-stage"}
        The refiner's objective (see :func:`relax.refine`).
    noise : NoiseModel or {"auto", "B", "ABC"}, optional
        For the ``"ml"`` objective: the noise scales, or which of them to
        estimate from the data (see :func:`relax.refine`); default ``"auto"``.
    init_options : dict, optional
        Passed to the initializer (for example ``{"hand_eye": "park"}``).
    robust : {None, "huber", "cauchy", "consensus", "consensus+huber", "consensus+cauchy"}
        Robust estimation after the initializer (see :mod:`relax.robust`):
        a consensus stage over random subsets with ``init`` (seeded), and/or
        the Huber or Cauchy loss by reweighting the ``"ml"`` refiner. Each
        measurement's inlier flag is in ``diagnostics["inliers"]``.
    **refine_options
        Passed to :func:`relax.refine`.

    Returns
    -------
    Estimate
        The refined estimate (its ``initial`` is the initializer's, whose
        diagnostics are also under ``diagnostics["init"]``), or the
        initializer's own when ``refine=False``. ``diagnostics["consistency"]``
        compares the residuals with plausible noise (see
        :func:`relax.diagnostics.check_consistency`); when they are far beyond
        it, ``consistent`` is False and an :class:`InconsistentDataWarning` is
        issued.

    Raises
    ------
    ValueError
        When the data lack a held-still group the initializer declared
        (:class:`relax.registry.Requirements`).
    DegenerateMotionError
        When there are fewer joint measurements than the initializer declared, or
        the motions leave part of X, Y, Z undetermined; the message says which
        (see :mod:`relax.diagnostics`).
    """
    if not isinstance(data, CalibrationData):
        raise ValueError(f"Expected `data` to be a CalibrationData, got {type(data).__name__}")
    spec = get_initializer(init)
    groups = spec.requirements.motion_groups
    if robust is not None and (not refine or objective != "ml"):
        raise ValueError(
            f"Expected `robust` with refine=True and objective='ml', got refine={refine}, "
            f"objective={objective!r}"
        )
    t0 = time.perf_counter()
    try:
        spec.check(data)
        est = spec(data, **(init_options or {}))
    except DegenerateMotionError as exc:
        report = analyze_motions(data)
        found = [f.message for f in report.errors(groups)]
        if not found:
            raise
        raise DegenerateMotionError(f"{exc}; {'; '.join(found)}") from exc
    if est.wall_time == 0.0:
        est = est.with_(wall_time=time.perf_counter() - t0)
    # The checks need a noise model; what the refiner is asked to estimate ("auto", ...) is not one.
    model = noise if isinstance(noise, NoiseModel) else None
    if not refine:
        return est.with_(
            diagnostics={**est.diagnostics, "consistency": _consistency(data, est, model)}
        )
    # The refiner needs the joint measurements to determine X, Y, Z, whatever the initializer: say
    # what they leave undetermined rather than return an arbitrary point of a flat valley.
    ident = check_motions(data, motion_groups=groups, estimate=est, noise=model)
    if robust is not None:
        out = robust_refine(data, est, robust, init=init, init_options=init_options, noise=model)
        inliers = out.diagnostics["inliers"]
    else:
        out = _refine(data, est, objective=objective, noise=noise, **refine_options)
        inliers = None
    # How precisely the motions determine each part, at the result and under its noise model.
    used = (
        data
        if inliers is None
        else data.subset(np.flatnonzero(inliers))
        if inliers.sum() >= 3
        else None
    )
    ident.precision, weak = (
        predicted_precision(used, out, model) if used is not None else (None, [])
    )
    for f in weak:
        warnings.warn(f.message, DegeneracyWarning, stacklevel=2)
    ident.findings += weak
    consistency = _consistency(data, out, model, inliers)
    # The initializer's diagnostics (certificates, singular values) stay visible at the top level.
    return out.with_(
        diagnostics={
            **out.diagnostics,
            "init": est.diagnostics,
            "consistency": consistency,
            "identifiability": ident.to_dict(),
        }
    )


def _consistency(data, est, model, inliers=None):
    """Residuals against plausible noise; a warning when no X, Y, Z explains the data.

    Never a quiet answer: inconsistent data always warn.
    """
    consistency = check_consistency(data, est, noise=model, inliers=inliers)
    if not consistency["consistent"]:
        warnings.warn(consistency["message"], InconsistentDataWarning, stacklevel=3)
    return consistency
