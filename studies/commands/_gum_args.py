"""``axbycz validate --target``: the GUM budget's options and its call (:mod:`uncertainty.gum`)."""

from __future__ import annotations

import numpy as np

from ._target_args import add_location_arguments, check_location


def add_arguments(p):
    p.add_argument(
        "--target",
        default=None,
        metavar="X,Y,Z",
        help="also a GUM (JCGM 100) budget of this target point in FRAME, millimetres, with the "
        "validated misfit as a source and the JCGM 101 Monte Carlo check",
    )
    add_location_arguments(p)
    p.add_argument(
        "--k",
        default="ws",
        metavar="ws|K",
        help="coverage factor: ws (Welch-Satterthwaite, the default) or a stated number (2)",
    )
    p.add_argument(
        "--mc-trials",
        default="adaptive",
        metavar="adaptive|M",
        help="JCGM 101 Monte Carlo trials: adaptive (default) or a number >= 1000",
    )


def _keyword_or_number(text, option, keyword, kind, what):
    """``text`` if it is ``keyword``, else ``kind(text)``; ``option`` names it in the error."""
    if text == keyword:
        return text
    try:
        return kind(text)
    except ValueError:
        raise ValueError(f"Expected `{option}` {keyword!r} or {what}, got {text!r}") from None


def options(args):
    """The budget's checked options, or None without ``--target``."""
    if args.target is None:
        return None
    where = check_location(args)
    k = _keyword_or_number(args.k, "--k", "ws", float, "a number")
    if k != "ws" and (not np.isfinite(k) or k <= 0):
        raise ValueError(f"Expected `--k` > 0, got {args.k!r}")
    trials = _keyword_or_number(args.mc_trials, "--mc-trials", "adaptive", int, "an integer")
    if trials != "adaptive" and trials < 1000:
        raise ValueError(f"Expected `--mc-trials` >= 1000, got {trials}")
    return {
        **where,
        "coverage": k,
        "trials": trials,
    }


def budget(data, est, args, opts, validation):
    """The GUM budget of ``est``, the calibration on all of ``data``, the validated misfit a
    source."""
    from uncertainty.coverage import laplace_moments
    from uncertainty.gum import gum_budget

    _, cov, noise = laplace_moments(data, est)
    k = int(np.argmax(validation.widening()))
    misfit = (float(validation.widening()[k]), float(validation.widening_sd(args.seed)[k]))
    return gum_budget(data, est, cov, noise, misfit=misfit, rng=args.seed, **opts)
