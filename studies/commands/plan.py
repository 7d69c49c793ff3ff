"""``axbycz plan CANDIDATES --prior PRIOR.json --n N``: which poses to measure next."""

from __future__ import annotations

import sys
import time

import numpy as np

from relax.units import mm_to_m

from ._common import add_noise_arguments, check_writable, load_data, noise_from_args, print_json
from .report import _target

NAME = "plan"
HELP = "plan the poses to measure: N of the candidate configurations that minimise the error"
ORDER = 35


def add_arguments(p):
    p.add_argument("candidates", metavar="CANDIDATES", help="candidates CSV (A_* and C_*, no B)")
    p.add_argument("--prior", default=None, help="X, Y, Z as JSON (what `calibrate --json` prints)")
    p.add_argument("--n", type=int, required=True, help="how many poses to choose")
    p.add_argument("--criterion", default="target", choices=("target", "d", "a"))
    p.add_argument(
        "--target", default=None, help="target point X,Y,Z in mm in FRAME (default 0,0,150)"
    )
    p.add_argument("--frame", default="T", help="frame of the target: T, F2, B2, E (default T)")
    p.add_argument("--use", default=None, help="use configurations (candidates CSV); default all")
    add_noise_arguments(p, "{what} noise, per-axis standard deviations")
    p.add_argument("--after", default=None, help="data already measured: plan the next N")
    p.add_argument("--out", default=None, help="write the chosen rows of CANDIDATES here")
    p.add_argument("--force", action="store_true", help="overwrite --out")
    p.add_argument("--random", type=int, default=100, help="random subsets for the comparison")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _inputs(args):
    """Everything read and checked before any computation: (pool, prior, noise, I0, use, ...)."""
    from uncertainty.budget import FRAMES
    from uncertainty.candidates import load_candidates, load_prior

    out = check_writable(args.out, args.force) if args.out else None
    if args.frame not in FRAMES:
        raise ValueError(f"Expected `--frame` to be one of {', '.join(FRAMES)}, got {args.frame!r}")
    pool = load_candidates(args.candidates)
    if args.n < 1 or args.n > len(pool):
        raise ValueError(
            f"Expected `--n` between 1 and the {len(pool)} candidates of "
            f"{args.candidates!r}, got {args.n}"
        )
    noise = noise_from_args(args)
    data = load_data(args.after) if args.after else None
    if args.prior:
        prior = load_prior(args.prior)
    elif data is not None:
        from relax.calibrate import calibrate

        est = calibrate(data, noise=noise)
        prior = est.transforms
        if noise is None:
            from relax.information import recorded_noise

            noise = recorded_noise(data, est)
    else:
        raise ValueError("Expected `--prior PRIOR.json` (or `--after DATA` to calibrate one)")
    if noise is None:
        raise ValueError("Expected `--noise-B ROT_DEG,TRANS_MM` (or `--after DATA` to estimate it)")
    use = load_candidates(args.use) if args.use else pool
    target = _target(args.target) if args.target else np.array([0.0, 0.0, mm_to_m(150.0)])
    return out, pool, prior, noise, data, use, target


def run(args):
    from uncertainty import design

    t0 = time.perf_counter()
    out, pool, prior, noise, data, use, target = _inputs(args)
    contributions = design.candidate_information(pool.A, pool.C, prior, noise)
    I0 = None if data is None else design.information_of(data, prior, noise)
    criterion = (
        design.make_criterion(args.criterion, prior, (use.A, use.C), target, args.frame)
        if args.criterion == "target"
        else design.make_criterion(args.criterion)
    )
    figures_of = design.make_criterion("target", prior, (use.A, use.C), target, args.frame)
    d = design.plan(contributions, args.n, criterion, I0)
    predicted = design.design_figures(d.info, figures_of)
    predicted.update(
        criterion=criterion.value(d.info) if args.criterion != "d" else -d.value,
        criterion_name=args.criterion,
        bound=d.bound if args.criterion != "d" else -d.bound,
        rounding_gap=d.gap,
        method=d.method,
    )
    progress = not args.json and sys.stderr.isatty()
    base = np.zeros((18, 18)) if I0 is None else I0
    rnd = design.random_figures(contributions, args.n, figures_of, base, args.random, 0, progress)
    if args.criterion != "target":  # the same subsets (same seed), judged by the criterion
        rnd["criterion"] = design.random_figures(
            contributions, args.n, criterion, base, args.random, 0
        )["criterion"]
    if out is not None:
        pool.write(out, d.selected)
    result = {
        "selected": [int(i) for i in d.selected],
        "predicted": predicted,
        "random": {**rnd, "subsets": args.random},
        "target_m": list(target),
        "frame": args.frame,
        "n_candidates": len(pool),
        "noise": noise.to_dict(),
        "wall_time_s": time.perf_counter() - t0,
    }
    if args.json:
        print_json(result)
        return 0
    p, r = predicted, rnd
    print(f"chosen {args.n} of {len(pool)} candidates ({d.method}), in measuring order:")
    print("  " + " ".join(str(i) for i in d.selected))
    print(
        f"tip RMS {p['target_rms_mm']:.4f} mm, 95 % {p['target_95_mm']:.4f} mm, worst 95 % "
        f"{p['target_worst_95_mm']:.4f} mm (random {args.n}: {r['target_rms_mm']:.4f}, "
        f"{r['target_95_mm']:.4f}, {r['target_worst_95_mm']:.4f} mm; "
        f"{p['target_rms_mm'] / r['target_rms_mm']:.2f}x)"
    )
    print(
        f"criterion {args.criterion}: {p['criterion']:.6g}; relaxation bound {p['bound']:.6g} "
        f"(rounding gap {d.gap:.3g})"
    )
    if out is not None:
        print(f"wrote {out}")
    return 0
