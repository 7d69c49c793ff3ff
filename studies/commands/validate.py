"""``axbycz validate FILE``: the stated accuracy checked against held-out measurements.

K folds (or K random splits with ``--fraction``), each calibrated with its uncertainty on the
training part alone; every held-out B predicted with its predictive distribution
(:mod:`uncertainty.validate`), and, with ``--target``, the GUM budget of a target point with the
validated misfit as one of its sources (:mod:`uncertainty.gum`). The fit of all the data is first
judged as ``calibrate`` judges it (:func:`relax.quality.judge`: ``verdict`` and ``reasons`` in the
JSON, the ``verdict:`` line; exit 3 for inconsistent data unless ``--accept-inconsistent``); the
coverage verdict of the predictions is ``validation.verdict`` (``validation verdict:``).
"""

from __future__ import annotations

import time

import numpy as np

from ._chain import add_chain_argument, refuse_chain
from ._common import (
    INCONSISTENT_MARK,
    add_accept_argument,
    add_data_argument,
    add_init_argument,
    data_line,
    load_data,
    print_json,
)
from .posterior import judged_estimate

NAME = "validate"
HELP = (
    "predicted against achieved accuracy on held-out measurements (K folds or random splits): "
    "coverage of the 95% predictive region, PIT, verdict and widening factor"
)
ORDER = 32


def add_arguments(p):
    add_chain_argument(p, served=False)
    add_data_argument(p)
    p.add_argument(
        "--splits",
        type=int,
        default=10,
        metavar="K",
        help="K folds, or K random splits (10)",
    )
    p.add_argument(
        "--fraction",
        type=float,
        default=None,
        metavar="F",
        help="training fraction of K random splits (default: K folds, each measurement held out "
        "once)",
    )
    add_init_argument(p)
    p.add_argument(
        "--posterior",
        choices=("laplace", "emcee"),
        default="laplace",
        help="the estimate's uncertainty on each training part (default laplace)",
    )
    p.add_argument(
        "--level", type=float, default=0.95, help="stated level of the predictive region (0.95)"
    )
    p.add_argument("--seed", type=int, default=0, help="random seed of the splits (default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_accept_argument(p)
    from . import _gum_args

    _gum_args.add_arguments(p)


def _row(label, a, p, cov, ci, c):
    return (
        f"  {label:<17}{a['median']:>8.3f}{a['p95']:>8.3f}   {p['median']:>8.3f}{p['p95']:>8.3f}"
        f"   {100 * cov:6.1f} % [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]   x{c:.2f}"
    )


def run(args):
    refuse_chain(
        args, NAME, "the coverage validation of the uncertainty (simulated sets at the estimate)"
    )
    from uncertainty.validate import PARTS, RESIDUALS_NOTE, validate

    if args.splits is None or args.splits < 1:
        raise ValueError(f"Expected `--splits` >= 1, got {args.splits!r}")
    if not 0 < args.level < 1:
        raise ValueError(f"Expected `--level` in (0, 1), got {args.level!r}")
    from . import _gum_args

    gum_options = _gum_args.options(args)  # checked before the work starts
    t0 = time.process_time()
    data = load_data(args.file)
    # The fit of all the data judged as `calibrate` judges it: inconsistent data are refused
    # before the K calibrations (exit 3) unless --accept-inconsistent.
    est, verdict, go_on = judged_estimate(args, data, None)
    if not go_on:
        return verdict.exit_code
    val = validate(
        data,
        splits=args.splits,
        fraction=args.fraction,
        init=args.init,
        posterior=args.posterior,
        level=args.level,
        rng=args.seed,
    )
    summary = val.summary(rng=args.seed)
    gum = None if gum_options is None else _gum_args.budget(data, est, args, gum_options, val)
    cpu = time.process_time() - t0
    if args.json:
        out = {
            **verdict.to_dict(),
            "validation": summary,
            "note": RESIDUALS_NOTE,
            "cpu_time_total_s": cpu,
        }
        if gum is not None:
            out["gum"] = gum.to_dict()
        print_json(out)
        return 0
    scheme = (
        f"{val.splits} folds"
        if val.fraction is None
        else f"{val.splits} random splits (training {100 * val.fraction:g} %)"
    )
    sizes = sorted({s["train"] for s in val.per_split})
    if verdict.verdict == "inconsistent":
        print(f"{INCONSISTENT_MARK} (accepted with --accept-inconsistent)")
    print(data_line(args.file, data))
    print(verdict.line())
    print(
        f"  {scheme}, training {sizes[0]}-{sizes[-1]} joint measurements, {val.posterior}, "
        f"seed {args.seed}; chain {val.chain}"
    )
    print(f"  {len(val.index)} held-out B predictions ({val.trials} distinct measurements)")
    pct = round(100 * val.level)
    print(
        f"  {'':<17}{'achieved':>16}   {'predicted':>16}   coverage of the {pct} % region"
        f"         widen"
    )
    print(f"  {'':<17}{'median':>8}{'p95':>8}   {'median':>8}{'p95':>8}   (95 % CI)")
    cov, ci, c = val.coverage(), val.intervals(), val.widening()
    for k, (part, unit) in enumerate(zip(PARTS, ("deg", "mm"))):
        print(
            _row(
                f"{part} [{unit}]",
                summary["achieved"][part],
                summary["predicted"][part],
                cov[k],
                ci[k],
                c[k],
            )
        )
    wide = summary["predicted_widened"]
    if np.any(c > 1):
        print(
            f"  widened predicted p95: rotation {wide['rotation']['p95']:.3f} deg, "
            f"translation {wide['translation']['p95']:.3f} mm"
        )
    hist = val.pit_histogram()
    for k, part in enumerate(PARTS):
        print(
            f"  PIT histogram, {part} (10 bins, uniform {len(val.index) / 10:.0f} each): "
            + " ".join(str(int(v)) for v in hist[:, k])
        )
    # The coverage verdict of the stated bound; the data's verdict is the line above.
    print(f"validation verdict: {val.verdict()}")
    print(RESIDUALS_NOTE)
    if gum is not None:
        for line in gum.lines():
            print(line)
    for note in val.notes[:5]:
        print(f"note: {note}")
    print(f"cpu time {cpu:.1f} s")
    return 0
