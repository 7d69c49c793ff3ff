"""``axbycz validate --target``: the GUM budget's options and its call (:mod:`uncertainty.gum`)."""

from __future__ import annotations

import numpy as np


def add_arguments(p):
    from uncertainty.budget import FRAMES

    p.add_argument(
        "--target",
        default=None,
        metavar="X,Y,Z",
        help="also a GUM (JCGM 100) budget of this target point in FRAME, millimetres, with the "
        "validated misfit as a source and the JCGM 101 Monte Carlo check",
    )
    p.add_argument(
        "--frame",
        default="T",
        help="frame of the target: " + "; ".join(f"{k}: {v}" for k, v in FRAMES.items()),
    )
    p.add_argument(
        "--tracker-in-loop",
        action="store_true",
        help="the target is located through the tracker at use time (frames T, F2)",
    )
    p.add_argument(
        "--robot-sd",
        default=None,
        metavar="ROT_DEG,TRANS_MM",
        help="pose repeatability of the robot carrying the target (data sheet; default: the noise "
        "model's)",
    )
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


def options(args):
    """The budget's checked options, or None without ``--target``."""
    if args.target is None:
        return None
    from uncertainty.budget import FRAMES

    from .report import _robot_sd, _target

    if args.frame not in FRAMES:
        raise ValueError(f"Expected `--frame` to be one of {', '.join(FRAMES)}, got {args.frame!r}")
    if args.tracker_in_loop and args.frame not in ("T", "F2"):
        raise ValueError(f"Expected `--frame` T or F2 with --tracker-in-loop, got {args.frame!r}")
    k = args.k
    if k != "ws":
        try:
            k = float(k)
        except ValueError:
            raise ValueError(f"Expected `--k` 'ws' or a number, got {args.k!r}") from None
        if not np.isfinite(k) or k <= 0:
            raise ValueError(f"Expected `--k` > 0, got {args.k!r}")
    trials = args.mc_trials
    if trials != "adaptive":
        try:
            trials = int(trials)
        except ValueError:
            raise ValueError(
                f"Expected `--mc-trials` 'adaptive' or an integer, got {args.mc_trials!r}"
            ) from None
        if trials < 1000:
            raise ValueError(f"Expected `--mc-trials` >= 1000, got {trials}")
    return {
        "target": _target(args.target),
        "frame": args.frame,
        "robot_sd": _robot_sd(args.robot_sd),
        "tracker_in_loop": args.tracker_in_loop,
        "coverage": k,
        "trials": trials,
    }


def budget(data, args, opts, validation):
    """The GUM budget of the calibration on all of ``data``, the validated misfit a source."""
    from relax.calibrate import calibrate
    from uncertainty.coverage import laplace_moments
    from uncertainty.gum import gum_budget

    est = calibrate(data, init=args.init)
    _, cov, noise = laplace_moments(data, est)
    k = int(np.argmax(validation.widening()))
    misfit = (float(validation.widening()[k]), float(validation.widening_sd(args.seed)[k]))
    return gum_budget(data, est, cov, noise, misfit=misfit, rng=args.seed, **opts)
