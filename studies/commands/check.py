"""``axbycz check FILE``: a data-quality report before trusting a calibration.

Counts; motion spreads of both robots (and of the hand-eye group) with what
they leave undetermined; the fit that ``calibrate`` makes with the same options,
its residuals against the expected noise; the measurements suspected as outliers
(and, when the data do not fit, whether ``--robust`` makes them fit); a units
check (translations that look like millimetres); and a convention check that
inverts A, B and C in every combination and says when another convention
fits much better. The checks and the verdict are :func:`relax.quality.check_data`'s;
this command formats its report and exits with the verdict's code
(:data:`relax.quality.EXIT_CODES`: 0 ok or warning, 3 inconsistent, 4 undetermined).
"""

from __future__ import annotations

from relax.diagnostics.held_still import rigidity_sentence
from relax.units import m_to_mm, rad_to_deg

from ._chain import add_chain_argument, other_chain
from ._common import (
    add_data_argument,
    add_init_argument,
    add_noise_arguments,
    add_robust_argument,
    figures_line,
    init_line,
    load_data,
    noise_from_args,
    print_json,
    progress_bar,
)

NAME = "check"
HELP = (
    "data-quality report and verdict: counts, motion spreads, residuals, outliers, units and "
    "frame conventions"
)
ORDER = 15


def add_arguments(p):
    add_chain_argument(p)
    add_data_argument(p)
    add_init_argument(p)
    add_noise_arguments(
        p, "expected {what} noise, per-axis standard deviations (as for `calibrate`)"
    )
    add_robust_argument(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--no-repair", action="store_true", help="skip `axbycz repair`'s hypotheses (faster)"
    )


def _repair(data, report):
    """``axbycz repair``'s proposal, as ``check --json``'s ``repair``; one that changes something
    is a warning finding, and the verdict is judged again with it (:func:`relax.quality.judge`)."""
    from relax.diagnostics.findings import Finding
    from relax.quality import judge
    from relax.repair import repair_data

    from .repair import verdict_of

    try:
        _, changes, ranking, runs = repair_data(
            data, rotations=report.rotations, start=report.estimate
        )
    except ValueError as exc:  # fewer than 10 joint measurements
        return {"verdict": "not ranked", "changes": [], "message": str(exc)}
    loose = [rigidity_sentence(r) for r in runs if not r["rigidity"]["rigid"]]
    report.findings += [Finding("warning", "rigidity", m) for m in loose]
    if changes:
        msg = "`axbycz repair` would change: " + "; ".join(changes)
        report.findings.append(Finding("warning", "repair", msg))
    if changes or loose:
        report.verdict = judge(report.findings, report.estimate, report.calibration.get("error"))
    d = ranking.to_dict()
    return {
        **{k: d[k] for k in ("message", "notes", "margin")},
        "verdict": verdict_of(ranking, changes),
        "changes": changes,
        "held_still": runs,
        "table": d["table"][:5],
    }


def run(args):
    chain = other_chain(args)
    if chain is not None:
        from ._check_chain import check_chain_command

        return check_chain_command(args, chain)
    from relax.quality import CHECK_STEPS, check_data  # here: `axbycz --help` needs none of it

    data = load_data(args.file)
    noise = noise_from_args(args)
    with progress_bar(CHECK_STEPS, "check") as bar:
        report = check_data(
            data,
            args.init,
            noise,
            args.robust,
            progress=bar.step,
            repair=None if args.no_repair else _repair,
        )
    out = {"file": str(args.file), **report.to_dict()}
    if args.json:
        print_json(out)
    else:
        _print(out)
    return report.verdict.exit_code


def _print(rep):
    c = rep["counts"]
    print(
        f"{rep['file']}: {c['joint']} joint measurements, {c['hand_eye']} hand-eye measurements "
        f"in {c['hand_eye_groups']} group(s); "
        + (init_line(rep["init_choice"]) if rep["init_choice"] else f"initializer {rep['init']}")
    )
    for key, sp in rep["motions"]["spreads"].items():
        rot = ", ".join(f"{v:.3g}" for v in sp["rotation_deg"])
        tr = ", ".join(f"{v:.3g}" for v in sp["translation_mm"])
        print(
            f"  motion spread {key:8s} rotation RMS about principal axes [{rot}] deg; "
            f"translation [{tr}] mm"
        )
    cal = rep["calibration"]
    if "error" not in cal:
        cons = cal["consistency"]
        print(f"  B residuals after {cal['method']}: {figures_line(cons)}")
        if cal["scales"]:
            s = cal["scales"]
            print(
                f"  noise scale of the inliers: {rad_to_deg(s['rotation_rad']):.3g} deg, "
                f"{m_to_mm(s['translation_m']):.3g} mm per axis"
            )
        if cal.get("predicted_sd"):
            worst = "; ".join(
                f"{k} {v['rotation_deg'][0]:.3g} deg, {v['translation_mm'][0]:.3g} mm"
                for k, v in cal["predicted_sd"].items()
            )
            print(f"  predicted precision (1 sd, worst direction): {worst}")
        if "limit_whitened" in cons:
            print(
                "  against the expected noise: median whitened residual "
                f"{cons['median_whitened']:.3g} (limit {cons['limit_whitened']:.3g})"
            )
        elif "limit_rotation_deg" in cons:
            print(
                f"  plausible limits (no --noise-B given): median residual norms below "
                f"{cons['limit_rotation_deg']:.3g} deg and {cons['limit_translation_mm']:.3g} mm"
            )
    for row in rep["conventions"]:
        if "error" in row:
            print(f"  convention {row['convention']:22s} does not solve: {row['error']}")
        else:
            print(
                f"  convention {row['convention']:22s} "
                f"median residuals {row['median_rotation_deg']:.4g} deg, "
                f"{row['median_translation_mm']:.4g} mm"
                + (" (refined)" if row.get("refined") else " (closed form)")
            )
    for f in rep["findings"]:
        label = {"error": "PROBLEM", "warning": "warning", "note": "note"}[f["level"]]
        print(f"  {label}: {f['message']}")
    if rep.get("repair"):
        print(f"  repair: {rep['repair']['verdict']} ({rep['repair']['message']})")
    reasons = f" ({len(rep['reasons'])} reason(s) above)" if rep["reasons"] else ""
    print(f"  verdict: {rep['verdict']}{reasons}")
