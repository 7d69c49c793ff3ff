"""``axbycz plan CANDIDATES --prior PRIOR.json --n N``: which poses to measure next.

The prior X, Y, Z and the noise are needed: ``--prior PRIOR.json`` and ``--noise-B``, or
``--after DATA`` (calibrated, its noise estimated), or ``--prior builtin``: the simulated cell
whose X, Y, Z ``axbycz candidates`` uses to keep the marker in view (built-in robots and the
restricted pools), with its simulated noise unless ``--noise-B`` is given.

The JSON: ``selected`` holds 0-based indices of CANDIDATES' data rows (the header not counted),
in measuring order; ``target_mm`` the target as given (mm, in ``frame``). With ``--after`` alone,
the data's fit is judged as ``calibrate`` judges it (``verdict``, ``reasons``; exit 3 for
inconsistent data unless ``--accept-inconsistent``).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from relax.units import mm_to_m

from ._chain import add_chain_argument, add_stream_noise_argument, other_chain, refuse_stream_noise
from ._common import (
    INCONSISTENT_MARK,
    add_accept_argument,
    add_noise_arguments,
    check_writable,
    load_data,
    noise_from_args,
    print_json,
)
from ._target_args import parse_target as _target
from .posterior import judged_estimate

NAME = "plan"
HELP = "plan the poses to measure: N of the candidate configurations that minimise the error"
DESCRIPTION = (
    "Plan the poses to measure: N of the candidate configurations that minimise the error. "
    "Needs a prior X, Y, Z and the noise: --prior PRIOR.json with --noise-B, or --after DATA "
    "(calibrated, its noise estimated), or --prior builtin (the simulated cell of `axbycz "
    "candidates`, with its noise unless --noise-B is given). JSON: `selected` holds 0-based "
    "indices of the CANDIDATES rows (header not counted), in measuring order; `target_mm` is "
    "the target in mm in `frame`."
)
#: ``--prior builtin``: the X, Y, Z that ``axbycz candidates`` draws its pools against.
BUILTIN_PRIOR = "builtin"
DEFAULT_TARGET_MM = (0.0, 0.0, 150.0)
ORDER = 35


def add_arguments(p):
    p.add_argument("candidates", metavar="CANDIDATES", help="candidates CSV (A_* and C_*, no B)")
    add_chain_argument(p)
    add_stream_noise_argument(p)
    p.add_argument(
        "--prior",
        default=None,
        help="X, Y, Z as JSON (what `calibrate --json` prints), or `builtin`: the simulated cell "
        "of `axbycz candidates` (needed unless --after)",
    )
    p.add_argument("--n", type=int, required=True, help="how many poses to choose")
    from uncertainty.design import CRITERIA

    p.add_argument(
        "--criterion",
        default="target",
        choices=tuple(CRITERIA),
        help="what the poses minimise: "
        + "; ".join(f"{k}: {v}" for k, v in CRITERIA.items())
        + " (default target)",
    )
    p.add_argument(
        "--target", default=None, help="target point X,Y,Z in mm in FRAME (default 0,0,150)"
    )
    p.add_argument("--frame", default="T", help="frame of the target: T, F2, B2, E (default T)")
    p.add_argument("--use", default=None, help="use configurations (candidates CSV); default all")
    add_noise_arguments(
        p, "{what} noise, per-axis standard deviations (B needed unless --after or --prior builtin)"
    )
    p.add_argument("--after", default=None, help="data already measured: plan the next N")
    add_accept_argument(p)
    p.add_argument("--out", default=None, help="write the chosen rows of CANDIDATES here")
    p.add_argument("--force", action="store_true", help="overwrite --out")
    p.add_argument("--random", type=int, default=100, help="random subsets for the comparison")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _inputs(args):
    """Everything read and checked before any computation: (pool, prior, noise, I0, use, ...).

    With ``--after`` alone the data are calibrated and judged (:func:`relax.quality.judge`, as
    ``calibrate`` judges them); the verdict is the last item, None where nothing was fitted. An
    inconsistent fit is refused (the prior is then None) unless ``--accept-inconsistent``.
    """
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
    verdict = None
    if args.prior == BUILTIN_PRIOR:
        from studies.scenarios import EXPERIMENT_TRUTH, POLARIS_NOISE
        from studies.simulate import noise_model

        prior = EXPERIMENT_TRUTH
        if noise is None:
            noise = noise_model(POLARIS_NOISE)
    elif args.prior:
        prior = load_prior(args.prior)
    elif data is not None:
        est, verdict, go_on = judged_estimate(args, data, noise)
        if not go_on:
            return (None,) * 7 + (verdict,)
        prior = est.transforms
        if noise is None:
            from relax.information import recorded_noise

            noise = recorded_noise(data, est)
    else:
        raise ValueError(
            "Expected `--prior PRIOR.json` (or `--after DATA` to calibrate one, or `--prior "
            "builtin` for the simulated cell of `axbycz candidates`)"
        )
    if noise is None:
        raise ValueError(
            "Expected `--noise-B ROT_DEG,TRANS_MM` with `--prior PRIOR.json` (or `--after DATA` "
            "to estimate it)"
        )
    use = load_candidates(args.use) if args.use else pool
    target = _target(args.target) if args.target else mm_to_m(np.array(DEFAULT_TARGET_MM))
    return out, pool, prior, noise, data, use, target, verdict


def run(args):
    chain = other_chain(args)
    if chain is not None:  # CANDIDATES: the chain's streams but the measured one
        from ._plan_chain import plan_chain_command

        return plan_chain_command(args, chain)
    refuse_stream_noise(args)
    from uncertainty import design

    t0 = time.perf_counter()
    out, pool, prior, noise, data, use, target, verdict = _inputs(args)
    if prior is None:  # the data of --after refused as inconsistent
        return verdict.exit_code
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
        # in the unit it came in (--target is mm); selected: 0-based rows of CANDIDATES
        "target_mm": (
            [float(v) for v in args.target.split(",")] if args.target else list(DEFAULT_TARGET_MM)
        ),
        "frame": args.frame,
        "n_candidates": len(pool),
        "noise": noise.to_dict(),
        "wall_time_s": time.perf_counter() - t0,
    }
    if verdict is not None:  # the fit of --after (relax.quality.judge)
        result.update(verdict.to_dict())
    if args.json:
        print_json(result)
        return 0
    if verdict is not None:
        if verdict.verdict == "inconsistent":
            print(f"{INCONSISTENT_MARK} (accepted with --accept-inconsistent)")
        print(f"{args.after}: {verdict.line()}")
    p, r = predicted, rnd
    print(f"chosen {args.n} of {len(pool)} candidates ({d.method}), in measuring order:")
    print("  " + " ".join(str(i) for i in d.selected))
    print(
        f"tip RMS {p['target_rms_mm']:.4f} mm, 95 % {p['target_95_mm']:.4f} mm, worst 95 % "
        f"{p['target_worst_95_mm']:.4f} mm (median of {args.random} random {args.n}-pose "
        f"subsets: {r['target_rms_mm']:.4f}, {r['target_95_mm']:.4f}, "
        f"{r['target_worst_95_mm']:.4f} mm; tip RMS planned / random "
        f"{p['target_rms_mm'] / r['target_rms_mm']:.2f})"
    )
    print(
        f"criterion {args.criterion} ({design.CRITERIA[args.criterion]}): {p['criterion']:.6g}; "
        f"relaxation bound {p['bound']:.6g} (rounding gap {d.gap:.3g})"
    )
    if out is not None:
        print(f"wrote {out}")
    return 0
