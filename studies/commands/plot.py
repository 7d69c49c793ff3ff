"""``axbycz plot FILE --out cell.png [--target X,Y,Z --frame T]``: the calibrated cell."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from relax.units import MM_PER_M, m_to_mm

from ._chain import add_chain_argument, refuse_chain
from ._common import check_writable, load_data, noise_from_args
from ._target_args import parse_target as _target
from .posterior import add_sampler_arguments, judged_estimate, sample

NAME = "plot"
HELP = (
    "draw the calibrated cell: robot bases, flanges, tracker and tool frames as axes triads, "
    "the measured configurations, and a target point with its 95% ellipsoid"
)
ORDER = 32

#: Image formats matplotlib writes without extra dependencies.
SUFFIXES = (".png", ".svg", ".pdf")


def add_arguments(p):
    add_chain_argument(p, served=False)
    from uncertainty.budget import FRAMES

    add_sampler_arguments(p)
    p.add_argument("--out", required=True, metavar="IMAGE", help="output image (.png, .svg, .pdf)")
    p.add_argument(
        "--target",
        default=None,
        metavar="X,Y,Z",
        help="target point in FRAME, millimetres: adds its 95%% ellipsoid (samples the posterior)",
    )
    p.add_argument(
        "--frame",
        default=None,
        help="frame of the target (default T): "
        + "; ".join(f"{k}: {v}" for k, v in FRAMES.items()),
    )
    p.add_argument(
        "--configuration",
        type=int,
        default=None,
        metavar="I",
        help="joint measurement whose frames are drawn (default: the target's worst, else 0)",
    )
    p.add_argument("--dpi", type=int, default=110, help="resolution of a .png (default 110)")
    p.add_argument("--force", action="store_true", help="overwrite an existing image")


def _checked(args):
    """The output path and the target (metres) or None; every check before any computation."""
    from uncertainty.budget import FRAMES

    if Path(args.out).suffix.lower() not in SUFFIXES:
        raise ValueError(f"Expected `--out` to end in {', '.join(SUFFIXES)}, got {str(args.out)!r}")
    if Path(args.out).is_dir():
        raise ValueError(f"Expected `--out` to name an image file, got the folder {args.out!r}")
    if args.target is None and args.frame is not None:
        raise ValueError(f"Expected `--target` with `--frame` (got --frame {args.frame!r} alone)")
    frame = args.frame or "T"
    if frame not in FRAMES:
        raise ValueError(f"Expected `--frame` to be one of {', '.join(FRAMES)}, got {frame!r}")
    if args.dpi < 20 or args.dpi > 1200:
        raise ValueError(f"Expected `--dpi` between 20 and 1200, got {args.dpi}")
    target = None if args.target is None else _target(args.target)
    return check_writable(args.out, args.force), target, frame


def _configuration(args, n):
    if args.configuration is not None and not 0 <= args.configuration < n:
        raise ValueError(
            f"Expected `--configuration` between 0 and {n - 1} (joint measurements), "
            f"got {args.configuration}"
        )
    return args.configuration


def _describe(frames, i):
    return f"frames at configuration {i}, origins in {{B1}} [mm]: " + ", ".join(
        f"{k} ({', '.join(f'{v:.1f}' for v in m_to_mm(T[:3, 3]))})" for k, T in frames.items()
    )


def run(args):
    refuse_chain(args, NAME, "the plot of the cell (frames named for X, Y, Z)")
    from uncertainty.budget import accuracy_budget
    from uncertainty.cell import cell_figure, cell_frames, ellipsoid_axes, target_cloud

    path, target, frame = _checked(args)
    cloud = None
    if target is None:
        data = load_data(args.file)
        i = _configuration(args, data.n)
        est, verdict, go_on = judged_estimate(args, data, noise_from_args(args))
        if not go_on:
            return verdict.exit_code
    else:
        data, post, verdict = sample(args)
        if post is None:
            return verdict.exit_code
        i = _configuration(args, data.n)
        est = post.estimate
        budget = accuracy_budget(post, data, target, frame, rng=args.seed)
        cloud = target_cloud(post, data, budget, configuration=i)
    mark = "INCONSISTENT DATA, DO NOT USE: " if verdict.verdict == "inconsistent" else ""
    fig = cell_figure(
        *est.transforms,
        data,
        configuration=i,
        target=cloud,
        title=mark
        + f"Calibrated cell: {Path(args.file).name} (estimate {est.method}; "
        + f"verdict {verdict.verdict})",
    )
    fig.savefig(path, dpi=args.dpi)
    shown = cloud.configuration if cloud is not None else (i or 0)
    print(f"cell picture written to {path}")
    print(verdict.line())
    print(_describe(cell_frames(*est.transforms, data.A[shown], data.C[shown]), shown))
    if cloud is not None:
        radii, _ = ellipsoid_axes(cloud.cov * MM_PER_M**2)
        print(
            f"target at {', '.join(f'{v:.2f}' for v in m_to_mm(cloud.point))} mm in {{B1}}: "
            f"95% ellipsoid semi-axes {', '.join(f'{r:.3f}' for r in np.sort(radii)[::-1])} mm, "
            f"budget's 95% radial bound {cloud.radial_95_mm:.3f} mm"
        )
    return 0
