"""A target point's options (``--target``, ``--frame``, ``--tracker-in-loop``, ``--robot-sd``).

One definition and one check for ``axbycz report`` and ``axbycz validate --target`` (and the
parsers of ``--target`` and ``--robot-sd`` for ``plot`` and ``plan``).
"""

from __future__ import annotations

import numpy as np

from relax.units import mm_to_m

from ._common import rotation_translation

__all__ = ["add_location_arguments", "check_location", "parse_robot_sd", "parse_target"]


def add_location_arguments(p):
    """``--frame``, ``--tracker-in-loop`` and ``--robot-sd`` (the caller adds ``--target``)."""
    from uncertainty.budget import FRAMES

    p.add_argument(
        "--frame",
        default="T",
        help="frame of the target: " + "; ".join(f"{k}: {v}" for k, v in FRAMES.items()),
    )
    p.add_argument(
        "--tracker-in-loop",
        action="store_true",
        help="the target is located through the tracker at use time (frames T and F2): the "
        "tracker's error on the marker is a source, estimated from B's noise",
    )
    p.add_argument(
        "--robot-sd",
        default=None,
        metavar="ROT_DEG,TRANS_MM",
        help="per-axis pose error (repeatability) of the robot that carries the target at use "
        "time (C for frames T and F2, A for E), from its data sheet (default: the noise model's)",
    )


def parse_target(text):
    """``--target`` X,Y,Z in millimetres as a (3,) array in metres."""
    try:
        v = np.array([float(x) for x in text.split(",")])
    except ValueError:
        v = None
    if v is None or v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(
            f"Expected `--target` as X,Y,Z in millimetres (three numbers), got {text!r}"
        )
    return mm_to_m(v)


def parse_robot_sd(text):
    """``--robot-sd`` ROT_DEG,TRANS_MM as (rad, m), or None."""
    if text is None:
        return None
    rot, trans = rotation_translation(text, "--robot-sd")
    if not (np.isfinite(rot) and np.isfinite(trans)) or rot < 0 or trans < 0:
        raise ValueError(f"Expected `--robot-sd` >= 0 and finite, got {text!r}")
    return rot, trans


def check_location(args):
    """The checked target options: ``target`` (m), ``frame``, ``robot_sd``, ``tracker_in_loop``."""
    from uncertainty.budget import FRAMES

    target = parse_target(args.target)
    if args.frame not in FRAMES:
        raise ValueError(f"Expected `--frame` to be one of {', '.join(FRAMES)}, got {args.frame!r}")
    if args.tracker_in_loop and args.frame not in ("T", "F2"):
        raise ValueError(
            f"Expected `--frame` T or F2 with --tracker-in-loop (a point on the tracked marker), "
            f"got {args.frame!r}"
        )
    return {
        "target": target,
        "frame": args.frame,
        "robot_sd": parse_robot_sd(args.robot_sd),
        "tracker_in_loop": args.tracker_in_loop,
    }
