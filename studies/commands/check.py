"""``axbycz check FILE``: a data-quality report before trusting a calibration.

Counts; motion spreads of both robots (and of the hand-eye group) with what
they leave undetermined; residuals of a robust calibration against the
expected noise; the measurements suspected as outliers; a units check
(translations that look like millimetres); and a convention check that
inverts A, B and C in every combination and says when another convention
fits much better. The checks are :func:`relax.quality.check_data`'s; this
command formats its report. Exits 1 when it finds a problem, 0 otherwise.
"""

from __future__ import annotations

from relax.quality import check_data
from relax.units import m_to_mm, rad_to_deg

from ._common import (
    ROBUST_DEFAULT,
    add_data_argument,
    add_init_argument,
    add_noise_arguments,
    add_robust_argument,
    init_line,
    load_data,
    noise_from_args,
    print_json,
)

NAME = "check"
HELP = (
    "data-quality report: counts, motion spreads, residuals, outliers, units and frame conventions"
)
ORDER = 15


def add_arguments(p):
    add_data_argument(p)
    add_init_argument(p)
    add_noise_arguments(
        p, "expected {what} noise, per-axis standard deviations (as for `calibrate`)"
    )
    add_robust_argument(p, default=ROBUST_DEFAULT)
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args):
    data = load_data(args.file)
    noise = noise_from_args(args)
    report = check_data(data, args.init, noise, args.robust)
    out = {"file": str(args.file), **report.to_dict()}
    if args.json:
        print_json(out)
    else:
        _print(out)
    return 0 if report.ok else 1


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
        print(
            f"  residuals after {cal['method']}: median {cal['median_rotation_deg']:.4g} deg, "
            f"{cal['median_translation_mm']:.4g} mm; "
            f"RMS {cons.get('rms_rotation_deg', float('nan')):.4g} deg, "
            f"{cons.get('rms_translation_mm', float('nan')):.4g} mm"
        )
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
                f"{cons['median_whitened']:.3g} "
                f"(limit {cons['limit_whitened']:.3g})"
            )
        elif "limit_rotation_deg" in cons:
            print(
                f"  plausible limits (no --noise-B given): {cons['limit_rotation_deg']:.3g} deg, "
                f"{cons['limit_translation_mm']:.3g} mm median"
            )
    for row in rep["conventions"]:
        if "error" in row:
            print(f"  convention {row['convention']:22s} does not solve: {row['error']}")
        else:
            print(
                f"  convention {row['convention']:22s} "
                f"median residuals {row['median_rotation_deg']:.4g} deg, "
                f"{row['median_translation_mm']:.4g} mm"
            )
    for msg in rep["notes"]:
        print(f"  note: {msg}")
    for msg in rep["problems"]:
        print(f"  PROBLEM: {msg}")
    print("  OK: no problem found" if rep["ok"] else f"  {len(rep['problems'])} problem(s) found")
