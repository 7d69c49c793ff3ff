"""The user-facing entry point: an initializer, then the shared refiner."""

from __future__ import annotations

import inspect
import time
import warnings

import numpy as np

from .chain.calibrate import calibrate_chain
from .chain.model import DEFAULT_CHAIN, Chain
from .data import CalibrationData
from .diagnostics import (
    AXIS_TOL_DEG,
    analyze_motions,
    check_consistency,
    check_motions,
    predicted_precision,
)
from .errors import (
    DegeneracyWarning,
    DegenerateMotionError,
    InconsistentDataWarning,
    InitializerFallbackWarning,
)
from .estimate import Estimate
from .noise import NoiseModel
from .refiner import refine as _refine
from .registry import AUTO, HELD_STILL, auto_plan, get_initializer
from .robust import robust_refine

__all__ = ["calibrate"]


def calibrate(
    data: CalibrationData,
    init=AUTO,
    refine=True,
    objective="ml",
    noise=None,
    init_options=None,
    robust=None,
    chain=None,
    **refine_options,
) -> Estimate:
    """Calibrate X, Y, Z from a data set (or the unknowns of another chain).

    Parameters
    ----------
    data : CalibrationData
        (With ``chain``: a :class:`relax.chain.ChainData` or a dict of streams too.)
    init : str
        A registered initializer (see ``relax.initializers()``; ``axbycz methods``), or
        ``"auto"`` (default): chosen from the data by the initializers' declared requirements
        (:func:`relax.registry.auto_plan`): ``dq`` where a hand-eye group exists, else the
        certified ``sdp``; a candidate that fails hands over to the next with an
        :class:`InitializerFallbackWarning`. ``diagnostics["init_choice"]`` says which was
        used and why (:class:`relax.contracts.InitChoiceRecord`).
    refine : bool
        Run the shared Levenberg–Marquardt refiner after the initializer.
    objective : {"ml", "frobenius", "two-stage"}
        The refiner's objective (see :func:`relax.refine`).
    noise : NoiseModel or {"auto", "B", "ABC"}, optional
        For the ``"ml"`` objective: the noise scales, or which of them to
        estimate from the data (see :func:`relax.refine`); default ``"auto"``.
    init_options : dict, optional
        Passed to the initializer (for example ``{"hand_eye": "park"}``); with ``"auto"``, each
        candidate gets the options its signature accepts (the others are recorded as ignored).
    robust : {None, "huber", "cauchy", "consensus", "consensus+huber", "consensus+cauchy"}
        Robust estimation after the initializer (see :mod:`relax.robust`):
        a consensus stage over random subsets with ``init`` (seeded), and/or
        the Huber or Cauchy loss by reweighting the ``"ml"`` refiner. Every row of
        ``data.measurements()`` (the joint rows, then the paired held-still rows) is
        reweighted and flagged alike; the flags, shape (``data.n_measurements``,), are in
        ``diagnostics["inliers"]`` (:func:`relax.contracts.inlier_flags`), their order in
        ``diagnostics["robust"]["rows"]``.
    chain : str or relax.chain.Chain, optional
        Another closed chain (``"A X B = Y"``, ``"A X = Y B"``, ``"A X = X B"``,
        ``"A X B Y = Z C W D"``): then :func:`relax.chain.calibrate_chain` solves it and returns a
        :class:`relax.chain.ChainEstimate`. ``None`` or ``"A X B = Y C Z"``: this function's own
        path (held-still groups, variance components, diagnostics), on the same kernel.
    **refine_options
        Passed to :func:`relax.refine` (for example ``max_nfev``, the cap on residual
        evaluations, which a :class:`relax.errors.ConvergenceWarning` advises raising; with
        ``robust``, only ``max_nfev`` applies, to every stage). With ``chain``: ``max_nfev`` and
        ``estimate`` (streams whose rotation noise is a variance component, see
        :mod:`relax.chain.problem`).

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
        When there are fewer joint measurements than the initializer declared (with
        ``"auto"``: than every candidate declared), or the motions leave part of X, Y, Z
        undetermined; the message says which (see :mod:`relax.diagnostics`).
    """
    if chain is not None and not Chain.parse(chain).is_default:
        options = {k: v for k, v in refine_options.items() if k in ("max_nfev", "estimate")}
        est = calibrate_chain(
            data,
            chain,
            init=init,
            refine=refine,
            noise=noise,
            init_options=init_options,
            robust=robust,
            **options,
        )
        choice = est.diagnostics["init_choice"]
        if choice["requested"] != choice["used"]:  # why "auto" chose it, as for X, Y, Z
            spec = get_initializer(choice["used"])
            choice["reason"] = _auto_reason(spec, choice["skipped"], choice["failed"])
        return est
    if not isinstance(data, CalibrationData):
        raise ValueError(f"Expected `data` to be a CalibrationData, got {type(data).__name__}")
    if robust is not None and (not refine or objective != "ml"):
        raise ValueError(
            f"Expected `robust` with refine=True and objective='ml', got refine={refine}, "
            f"objective={objective!r}"
        )
    _check_rotating(data)
    spec, est, choice, options = _initialize(data, init, init_options or {})
    groups = spec.requirements.motion_groups
    # The checks need a noise model; what the refiner is asked to estimate ("auto", ...) is not one.
    model = noise if isinstance(noise, NoiseModel) else None
    if not refine:
        return est.with_(
            diagnostics={
                **est.diagnostics,
                "consistency": _consistency(data, est, model),
                "init_choice": choice,
            }
        )
    # The refiner needs the joint measurements to determine X, Y, Z, whatever the initializer: say
    # what they leave undetermined rather than return an arbitrary point of a flat valley.
    ident = check_motions(data, motion_groups=groups, estimate=est, noise=model)
    if robust is not None:
        # The refiner's evaluation cap reaches every robust stage: the convergence warning's
        # advice (a larger `max_nfev`) holds for a robust fit too.
        out = robust_refine(
            data,
            est,
            robust,
            init=spec.name,
            init_options=options,
            noise=model,
            **{k: v for k, v in refine_options.items() if k == "max_nfev"},
        )
        inliers = out.diagnostics["inliers"]
    else:
        out = _refine(data, est, objective=objective, noise=noise, **refine_options)
        inliers = None
    # How precisely the motions determine each part, at the result and under its noise model.
    # The flags index every row of data.measurements(): the inliers among them, as joint rows.
    used = (
        data
        if inliers is None
        else data.as_measurements().subset(np.flatnonzero(inliers))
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
            "init_choice": choice,
            "consistency": consistency,
            "identifiability": ident.to_dict(),
        }
    )


def _check_rotating(data):
    """Raise up front when robot A or C does not rotate over the measurement rows: no initializer
    can then determine X's (Z's) translation, and some take seconds to find out (the SDP took 6.8
    s CPU on n = 40 with A's rotation held, against 0.9 s with C's)."""
    rep = analyze_motions(data)
    for key in ("A", "C"):
        if rep.spreads[key].rotation_deg[0] < AXIS_TOL_DEG:
            what = f"{'X' if key == 'A' else 'Z'}.translation"
            found = [f.message for f in rep.findings if f.what == what and f.group is None]
            raise DegenerateMotionError("; ".join(found))


def _run_initializer(spec, data, options):
    """``spec(data, **options)`` after its declared checks; degenerate motions explained."""
    t0 = time.perf_counter()
    try:
        spec.check(data)
        est = spec(data, **options)
    except DegenerateMotionError as exc:
        found = [f.message for f in analyze_motions(data).errors(spec.requirements.motion_groups)]
        if not found:
            raise
        raise DegenerateMotionError(f"{exc}; {'; '.join(found)}") from exc
    if est.wall_time == 0.0:
        est = est.with_(wall_time=time.perf_counter() - t0)
    return est


def _accepted(spec, options):
    """The ``options`` that ``spec``'s function takes by name (all of them if it takes ``**``)."""
    params = inspect.signature(spec.function).parameters.values()
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        return dict(options)
    names = {p.name for p in params}
    return {k: v for k, v in options.items() if k in names}


def _first_line(exc):
    return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__


def _initialize(data, init, options):
    """Run the named initializer, or ``"auto"``'s choice.

    Returns
    -------
    spec : Initializer
        The one whose estimate is returned.
    estimate : Estimate
    choice : dict
        :class:`relax.contracts.InitChoiceRecord`.
    options : dict
        The options ``spec`` was given (for a consensus stage that runs it again).
    """
    if init != AUTO:
        spec = get_initializer(init)
        if not spec.requirements.serves(Chain.parse(DEFAULT_CHAIN)):
            raise ValueError(
                f"Expected `init` to be an initializer of {DEFAULT_CHAIN!r}, got {init!r}, which "
                f"serves other chains ({', '.join(spec.requirements.chains)}): pass `chain=`"
            )
        est = _run_initializer(spec, data, options)
        choice = {"requested": init, "used": init, "reason": "named by the caller"}
        return spec, est, {**choice, "skipped": [], "failed": [], "options_ignored": []}, options
    eligible, skipped = auto_plan(data)
    failed, errors = [], []
    for spec in eligible:
        opts = _accepted(spec, options)
        try:
            est = _run_initializer(spec, data, opts)
        except (ValueError, np.linalg.LinAlgError) as exc:
            # Visible, never quiet: the next candidate runs, and the warning and record say why.
            failed.append({"name": spec.name, "reason": _first_line(exc)})
            errors.append(exc)
            continue
        reason = _auto_reason(spec, skipped, failed)
        if failed:
            warnings.warn(
                f"init 'auto': used {spec.name!r} because {reason}",
                InitializerFallbackWarning,
                stacklevel=3,
            )
        choice = {
            "requested": AUTO,
            "used": spec.name,
            "reason": reason,
            "skipped": skipped,
            "failed": failed,
            "options_ignored": sorted(set(options) - set(opts)),
        }
        return spec, est, choice, opts
    kind = (
        DegenerateMotionError
        if all(isinstance(e, DegenerateMotionError) for e in errors)
        else ValueError
    )
    raise kind(
        "init 'auto': every initializer that accepts these data failed: "
        + "; ".join(f"{f['name']}: {f['reason']}" for f in failed)
    ) from errors[0]


def _auto_reason(spec, skipped, failed):
    """Why ``"auto"`` used ``spec``: the candidates ranked before it that were skipped or failed."""
    before = [s["reason"] for s in skipped if get_initializer(s["name"]).auto_rank < spec.auto_rank]
    before += [f"{f['name']!r} failed: {f['reason']}" for f in failed]
    if before:
        return "; ".join(before)
    needs = [HELD_STILL[k].split(" (")[0] for k in spec.requirements.held_still]
    return f"the data have {' and '.join(needs)}" if needs else "its first choice"


def _consistency(data, est, model, inliers=None):
    """Residuals against plausible noise; a warning when no X, Y, Z explains the data.

    Never a quiet answer: inconsistent data always warn.
    """
    consistency = check_consistency(data, est, noise=model, inliers=inliers)
    if not consistency["consistent"]:
        warnings.warn(consistency["message"], InconsistentDataWarning, stacklevel=3)
    return consistency
