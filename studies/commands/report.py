"""``axbycz report FILE --target x,y,z --frame T --out DIR``: a self-contained HTML report.

The report shows the uncertainty of the calibration.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ._chain import add_chain_argument, refuse_chain
from ._common import init_line, print_json
from ._target_args import add_location_arguments, check_location
from .posterior import add_sampler_arguments, sample

NAME = "report"
HELP = (
    "write an HTML report: estimates, 95% intervals, accuracy budget of a target point, plots, "
    "diagnostics"
)
ORDER = 31


def add_arguments(p):
    add_chain_argument(p, served=False)
    add_sampler_arguments(p)
    p.add_argument(
        "--target", required=True, metavar="X,Y,Z", help="target point in FRAME, millimetres"
    )
    p.add_argument(
        "--tracker-mm",
        type=float,
        default=None,
        help="the tracker's 95%% radial error bound in mm, combined by root-sum-square (default: "
        "estimated from B's noise with --tracker-in-loop, else 0)",
    )
    add_location_arguments(p)
    p.add_argument("--out", required=True, metavar="DIR", help="folder for report.html")
    p.add_argument(
        "--json", action="store_true", help="print the budget and the report's path as JSON"
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing report")
    p.add_argument(
        "--no-validate",
        action="store_true",
        help="leave out the validation on held-out folds and the GUM budget (faster)",
    )


def run(args):
    refuse_chain(args, NAME, "the HTML report (posterior, accuracy budget of a target point)")
    from uncertainty.budget import accuracy_budget
    from uncertainty.report import write_report

    where = check_location(args)
    if args.tracker_mm is not None and (not np.isfinite(args.tracker_mm) or args.tracker_mm < 0):
        raise ValueError(f"Expected `--tracker-mm` >= 0, got {args.tracker_mm!r}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"Expected `--out` to be a folder, got the file {str(out)!r}")
    if (out / "report.html").exists() and not args.force:
        raise ValueError(
            f"Refusing to overwrite {str(out / 'report.html')!r} "
            "(pass --force or choose another folder)"
        )
    data, post, verdict = sample(args)
    if post is None:
        return verdict.exit_code
    choice = post.estimate.diagnostics.get("init_choice")
    started = f"; {init_line(choice)}" if choice else ""
    budget = accuracy_budget(
        post,
        data,
        where["target"],
        where["frame"],
        tracker_95_mm=args.tracker_mm,
        rng=args.seed,
        robot_sd=where["robot_sd"],
        tracker_source="given (--tracker-mm)",
        tracker_in_loop=where["tracker_in_loop"],
    )
    from uncertainty.report_validation import report_checks

    # the GUM budget with the same robot and tracker terms as the accuracy budget above it
    checks = (
        None
        if args.no_validate
        else report_checks(
            post,
            data,
            budget,
            rng=args.seed,
            robot_sd=where["robot_sd"],
            tracker_in_loop=where["tracker_in_loop"],
        )
    )
    path = write_report(
        post,
        data,
        budget,
        out,
        title=f"Calibration report: {Path(args.file).name}",
        source=f"input {args.file}{started}",
        rng=args.seed,
        verdict=verdict.to_dict(),
        checks=checks,
    )
    if args.json:
        extra = {}
        if checks is not None:
            val, why, gum = checks
            extra = {"validation": why if val is None else val.summary(args.seed)}
            extra["gum"] = gum.to_dict()
        print_json({"report": str(path), **verdict.to_dict(), "budget": budget.to_dict(), **extra})
        return 0
    print(f"report written to {path}")
    print(verdict.line())
    if choice:
        print(init_line(choice))
    if checks is not None:
        print(f"validation verdict: {checks[1] or checks[0].verdict()}")
    print(
        f"target 95% bounds: calibration {budget.calibration_95:.3f} mm, "
        f"tracker {budget.tracker_95:.3f} mm ({budget.tracker_source}), "
        f"robot {budget.robot_95:.3f} mm ({budget.robot_source}), "
        f"total (RSS) {budget.total_95:.3f} mm"
    )
    return 0
