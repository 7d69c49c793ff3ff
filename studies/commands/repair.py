"""``axbycz repair FILE --out FIXED.csv``: find convention, pairing and scale mistakes; undo them.

Ranks the hypotheses of :func:`relax.diagnostics.rank_hypotheses` (each stream inverted, the
robots exchanged, one stream paired up to 3 rows late, B's translations at a wrong scale, in
combination) by one score, applies the best when it fits and beats the next by the margin, tags
the held-still rows found (:func:`relax.diagnostics.detect_held_still`) and writes a new data
set, never FILE. What was changed is printed in words and stated in a sidecar JSON next to the
output (``FIXED.csv.repair.json``, see ``docs/file-formats.md``).

Exit codes: 0 when repaired or nothing needed repairing (the output is then an unchanged copy),
1 when no hypothesis makes the data fit or none is decisive (nothing written), 2 on bad input.
"""

from __future__ import annotations

import os
from pathlib import Path

from relax.diagnostics.held_still import rigidity_sentence
from relax.io import save
from relax.jsonio import dump
from relax.units import m_to_mm, rad_to_deg

from ._chain import add_chain_argument, refuse_chain
from ._common import add_data_argument, load_data, print_json, rotation_translation

NAME = "repair"
HELP = "find and undo inverted transforms, exchanged robots, wrong scales, mis-paired rows"
ORDER = 6
#: The sidecar's suffix, after the output's own.
SIDECAR = ".repair.json"


def add_repair_options(p):
    """The options ``repair`` and ``convert --repair`` share."""
    from relax.diagnostics.conventions import DECISIVE, MAX_LAG
    from relax.diagnostics.held_still import MIN_ROWS, REPEATABILITY

    p.add_argument(
        "--margin",
        type=float,
        default=DECISIVE,
        metavar="NATS",
        help=f"how much likelier (nats) the best hypothesis must be than the next to be applied "
        f"(default {DECISIVE:g})",
    )
    p.add_argument(
        "--max-lag",
        type=int,
        default=MAX_LAG,
        metavar="ROWS",
        help=f"largest row offset searched between the streams (default {MAX_LAG}; 0: none)",
    )
    p.add_argument(
        "--no-scale", action="store_true", help="do not estimate a scale of B's translations"
    )
    p.add_argument(
        "--repeatability",
        default=None,
        metavar="ROT_DEG,TRANS_MM",
        help="how still a held-still robot stays, for finding held-still rows (default "
        f"{rad_to_deg(REPEATABILITY[0]):g},{m_to_mm(REPEATABILITY[1]):g})",
    )
    p.add_argument(
        "--min-rows",
        type=int,
        default=MIN_ROWS,
        help=f"fewest consecutive rows of a held-still group (default {MIN_ROWS})",
    )
    p.add_argument(
        "--robust",
        action="store_true",
        help="score with noise scales from the residuals' median (outliers do not decide)",
    )


def repair_options(args) -> dict:
    """``repair_data``'s keyword arguments from the shared options."""
    from relax.diagnostics.held_still import REPEATABILITY

    rep = (
        REPEATABILITY
        if args.repeatability is None
        else rotation_translation(args.repeatability, "--repeatability")
    )
    return {
        "margin": args.margin,
        "max_lag": args.max_lag,
        "scale": not args.no_scale,
        "robust": args.robust,
        "repeatability": rep,
        "min_rows": args.min_rows,
    }


def add_arguments(p):
    add_chain_argument(p, served=False)
    add_data_argument(p)
    p.add_argument(
        "--out", required=True, metavar="FILE", help="the repaired data set (.csv or .npz)"
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing --out")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_repair_options(p)


def sidecar(out) -> Path:
    """The sidecar JSON of a written data set ``out``."""
    out = Path(out)
    return out.with_name(out.name + SIDECAR)


def check_out(out, source, force):
    """``out`` as a path to write: .csv/.npz, not ``source``, not existing unless ``force``."""
    out = Path(out)
    if out.suffix.lower() not in (".csv", ".npz"):
        raise ValueError(f"Expected `--out` to end in .csv or .npz, got {out.name!r}")
    if source is not None and out.exists() and Path(source).exists():
        if os.path.samefile(out, source):
            raise ValueError(f"Expected `--out` to differ from the input {str(source)!r}")
    for path in (out, sidecar(out)):
        if path.exists() and not force:
            raise ValueError(f"Refusing to overwrite existing {str(path)!r} (pass --force)")
    out.parent.mkdir(parents=True, exist_ok=True)
    return out


def verdict_of(ranking, changes) -> str:
    """``repaired``, ``nothing to repair``, ``ambiguous`` or ``no fit``."""
    if ranking.chosen is None:
        return ranking.verdict
    return "repaired" if changes else "nothing to repair"


def report(source, out, repaired, changes, ranking, runs, top=8) -> dict:
    """What ``--json`` prints and the sidecar holds."""
    return {
        "file": str(source),
        "out": None if out is None else str(out),
        "verdict": verdict_of(ranking, changes),
        "changes": changes,
        "notes": ranking.notes(),
        "message": ranking.message(),
        "margin": ranking.margin,
        "decisive": ranking.decisive,
        "seconds": ranking.seconds,
        "rows": None if repaired is None else repaired.n,
        "held_still": runs,
        "table": ranking.to_dict()["table"][:top],
    }


def write_repaired(data, out, rep):
    """Write ``data`` to ``out`` (via a temporary beside it) and the sidecar ``rep``."""
    out = Path(out)
    tmp = out.with_name(f".{out.stem}.partial{out.suffix}")
    save(data, tmp, overwrite=True)
    os.replace(tmp, out)
    dump(rep, sidecar(out), indent=2)


def print_report(rep):
    """The text form of :func:`report`."""
    print(f"{rep['file']}: {rep['verdict']} ({rep['message']}; {rep['seconds']:.2f} s)")
    for c in rep["changes"]:
        print(f"  changed: {c}")
    for n in rep["notes"]:
        print(f"  note: {n}")
    for r in rep["held_still"]:
        if not r["rigidity"]["rigid"]:
            print(f"  not explained: {rigidity_sentence(r)}")
    print("  hypotheses (score: profiled negative log-likelihood, nats above the best):")
    for row in rep["table"]:
        print(
            f"    {row['delta']:10.1f}  {row['median_rotation_deg']:8.3g} deg "
            f"{row['median_translation_mm']:8.3g} mm  {row['hypothesis']}"
            + ("" if row["refined"] else "  (closed form only)")
        )
    if rep["out"]:
        print(f"wrote {rep['out']} ({rep['rows']} joint rows) and {sidecar(rep['out']).name}")


def run(args):
    from relax.repair import repair_data  # here: `axbycz --help` needs none of it

    refuse_chain(
        args,
        NAME,
        "the repair search (inverted streams, exchanged robots, mis-paired rows, B's scale)",
        hint="`axbycz check --chain` screens its streams for inverted transforms",
    )
    data = load_data(args.file)
    out = check_out(args.out, args.file, args.force)
    repaired, changes, ranking, runs = repair_data(data, **repair_options(args))
    rep = report(args.file, out if repaired is not None else None, repaired, changes, ranking, runs)
    if repaired is not None:
        write_repaired(repaired, out, rep)
    if args.json:
        print_json(rep)
    else:
        print_report(rep)
    return 0 if repaired is not None else 1
