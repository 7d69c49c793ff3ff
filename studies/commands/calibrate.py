"""``axbycz calibrate FILE``: an initializer, then the shared refiner."""

from __future__ import annotations

import sys
import warnings

from relax.errors import InconsistentDataWarning

from ._chain import (
    add_chain_argument,
    add_stream_noise_argument,
    calibrate_chain_command,
    other_chain,
    refuse_stream_noise,
)
from ._common import (
    add_accept_argument,
    add_data_argument,
    add_init_argument,
    add_noise_arguments,
    add_robust_argument,
    certificate_line,
    crb_line,
    figures_line,
    init_line,
    load_data,
    noise_from_args,
    print_json,
    refuse_or_mark,
)
from ._export import add_export_arguments, export_targets, write_exports

NAME = "calibrate"
HELP = "calibrate X, Y, Z from a file of measurements"
ORDER = 10


def add_arguments(p):
    from relax.refiner import OBJECTIVES

    add_data_argument(p)
    add_chain_argument(p)
    add_stream_noise_argument(p)
    add_init_argument(p)
    p.add_argument(
        "--no-refine",
        action="store_true",
        help="report the initializer's estimate without refinement",
    )
    p.add_argument(
        "--objective", default="ml", choices=OBJECTIVES, help="refiner objective (default ml)"
    )
    p.add_argument(
        "--hand-eye", default=None, help="hand-eye solver for the Z0 step of 'dq' (default tsai)"
    )
    add_robust_argument(p)
    add_accept_argument(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_noise_arguments(
        p, "{what} noise, per-axis standard deviations (default: estimated from the data)"
    )
    p.add_argument(
        "--crb",
        action="store_true",
        help="report the Cramér-Rao bound of this design at the estimate",
    )
    p.add_argument(
        "--certify",
        choices=("se3",),
        default=None,
        help="se3: certify that the SE(3) surrogate of the ML cost, polished from the refined "
        "X, Y, Z, is at its global optimum (tight), and say whether the estimate lies within "
        "its own 95%% region of that optimum (estimate_in_basin); diagnostics.certificate.se3; "
        "needs the ml objective",
    )
    add_export_arguments(p)


def _matrix(T):
    return "\n".join("  [" + " ".join(f"{v: .6f}" for v in row) + "]" for row in T)


def _certify_error(args):
    """Why ``--certify se3`` cannot run with these options, or None."""
    if args.certify and (args.no_refine or args.objective != "ml"):
        return (
            "--certify se3 needs the ML refiner's noise model: expected the 'ml' objective "
            f"with refinement, got --objective {args.objective}"
            + (" --no-refine" if args.no_refine else "")
        )
    return None


def run(args):
    chain = other_chain(args)
    if chain is not None:
        return calibrate_chain_command(args, chain)
    refuse_stream_noise(args)
    # The pipeline is imported here, not with the command: `axbycz --help` needs none of it.
    from relax.calibrate import calibrate
    from relax.diagnostics import check_magnitudes, fitted_rows, rows_text
    from relax.metrics import b_errors, summarize_b_errors
    from relax.quality import estimate_findings, judge

    exports = export_targets(args)
    problem = _certify_error(args)
    if problem:
        print(f"axbycz: error: {problem}", file=sys.stderr)
        return 2
    data = load_data(args.file)
    opts = {"hand_eye": args.hand_eye} if args.hand_eye else {}
    check_magnitudes(data)
    with warnings.catch_warnings():
        # Inconsistency is reported below (exit status or a prominent warning), not as a stray line.
        warnings.simplefilter("ignore", InconsistentDataWarning)
        est = calibrate(
            data,
            init=args.init,
            refine=not args.no_refine,
            objective=args.objective,
            init_options=opts,
            robust=args.robust,
            noise=noise_from_args(args),
        )
    # Over every row the fit used (joint and paired held-still), as the consistency check judges.
    rows_used, rows = fitted_rows(data, est)
    summary = {**summarize_b_errors(b_errors(*rows_used, *est.transforms)), "rows": rows}
    verdict = judge(estimate_findings(data, est), est)
    if not refuse_or_mark(verdict, args.accept_inconsistent, est):
        return verdict.exit_code
    crb = None
    if args.crb:
        from uncertainty.laplace import bound_report

        crb = bound_report(data, est, noise_from_args(args))
    if args.certify == "se3":
        from relax.sdp.se3_relax import certify_se3

        est.diagnostics.setdefault("certificate", {})["se3"] = certify_se3(data, est)
    write_exports(args, exports, est, data, verdict)
    if args.json:
        out = est.to_dict()
        out.update(verdict.to_dict())
        out["residuals"] = summary
        if crb is not None:
            out["crb"] = crb
        print_json(out)
        return 0
    print(f"{data!r}  method={est.method}")
    print(init_line(est.diagnostics["init_choice"]))
    print(verdict.line())
    for name, T in zip("XYZ", est.transforms):
        print(f"{name} =\n{_matrix(T)}")
    print(f"B residuals: {figures_line(est.diagnostics['consistency'])} (n = {rows_text(rows)})")
    total = est.wall_time + (est.initial.wall_time if est.initial is not None else 0.0)
    print(f"time {1e3 * total:.2f} ms")
    if args.certify == "se3":
        print(certificate_line(est.diagnostics["certificate"]["se3"]))
    if crb is not None:
        print(crb_line(crb))
    return 0
