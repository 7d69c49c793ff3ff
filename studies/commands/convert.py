"""``axbycz convert --A FILE --B FILE --C FILE --out DATA.csv``: public formats to a data set.

With ``--chain`` another chain's streams (``--stream S=FILE``), :mod:`._convert_chain`.

Reads the three measured transforms from the formats the field's data comes in (stacked 4x4
text, MATLAB ``.mat`` arrays or cells, pose CSVs with quaternions; see :mod:`relax.formats`),
converts units and frame conventions, and writes the canonical CSV or ``.npz`` of
``docs/file-formats.md``. ``--append`` adds a further set (a held-still group, or more joint
measurements) to a data set written before, so joint and hand-eye groups can be built one
recording at a time.
"""

from __future__ import annotations

import itertools
import os
import sys
from pathlib import Path

import numpy as np

from relax.data import HELD_STILL
from relax.formats import QUAT_ORDERS, UNITS, add_measurements, parse_group, read_triple
from relax.io import load, save

from ._chain import add_chain_argument, other_chain
from ._convert_chain import add_stream_files_argument, convert_chain_command
from .repair import add_repair_options, print_report, repair_options, report, write_repaired

NAME = "convert"
HELP = "convert stacked 4x4 text, MATLAB .mat or pose CSV files to a data set (.csv or .npz)"
ORDER = 5


def add_arguments(p):
    add_chain_argument(p)
    add_stream_files_argument(p)
    what = {
        "A": "navigation robot base -> flange",
        "B": "tracker -> tool",
        "C": "operation robot base -> flange",
    }
    for m in "ABC":
        p.add_argument(
            f"--{m}",
            default=None,
            metavar="FILE",
            help=f"{m} ({what[m]}): stacked 4x4 text, .mat, or poses (x y z + quaternion)",
        )
    p.add_argument(
        "--out", required=True, metavar="FILE", help="the data set to write (.csv or .npz)"
    )
    p.add_argument(
        "--group",
        default="joint",
        help="which measurements these are: joint (default), hand_eye (navigation robot held "
        "still), fixed_C, fixed_B; ':K' numbers the still pose (default: a new one)",
    )
    p.add_argument(
        "--append",
        action="store_true",
        help="add these measurements to the existing --out data set (rewritten in place)",
    )
    p.add_argument(
        "--mat-key",
        default=None,
        metavar="KEY|A=KEY,B=KEY,C=KEY",
        help="variable of the .mat files (needed when a file holds several)",
    )
    p.add_argument(
        "--quat-order",
        default="xyzw",
        choices=QUAT_ORDERS,
        help="quaternion order of pose files without a header (default xyzw, as ROS)",
    )
    p.add_argument(
        "--units",
        default="m",
        choices=tuple(UNITS),
        help="translation units of the files (default m)",
    )
    p.add_argument(
        "--invert",
        action="append",
        default=[],
        metavar="A|B|C",
        help="the file holds the inverse transform (the other frame convention); "
        "repeatable, or A,B",
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing --out")
    p.add_argument(
        "--repair",
        action="store_true",
        help="find and undo mistakes on the way in, as `axbycz repair` does, and the quaternion "
        "order of pose files without a header; writes OUT.repair.json beside --out",
    )
    add_repair_options(p)


def _mat_key(text):
    """One variable name for all .mat files, or ``{"A": key, ...}`` from ``A=KEY,B=KEY``."""
    if text is None or "=" not in text:
        return text
    keys = {}
    for part in text.split(","):
        m, sep, key = part.partition("=")
        if not sep or m.strip() not in ("A", "B", "C") or not key.strip():
            raise ValueError(f"Expected `--mat-key` as KEY or A=KEY,B=KEY,C=KEY, got {text!r}")
        keys[m.strip()] = key.strip()
    return keys


def _invert(values):
    letters = "".join(v.replace(",", "").replace(" ", "") for v in values)
    bad = sorted(set(letters) - set("ABC"))
    if bad:
        raise ValueError(f"Expected `--invert` to name A, B or C, got {', '.join(values)!r}")
    return letters


def _check_out(args, inputs):
    out = Path(args.out)
    if out.suffix.lower() not in (".csv", ".npz"):
        raise ValueError(f"Expected `--out` to end in .csv or .npz, got {out.name!r}")
    for src in inputs:
        if out.exists() and os.path.samefile(out, src):
            raise ValueError(
                f"Expected `--out` to differ from the input {src!r}, got the same file"
            )
    if args.append:
        if not out.exists():
            raise ValueError(
                f"Expected `--out` to be an existing data set with --append, got {str(out)!r}"
            )
    elif out.exists() and not args.force:
        raise ValueError(
            f"Refusing to overwrite existing {str(out)!r} (pass --force, or --append to add to it)"
        )
    return out


def _summary(data):
    parts = [f"{data.n} joint"]
    for kind, (sfx, label) in HELD_STILL.items():
        if data.has_held_still(kind):
            g = getattr(data, f"{sfx}_group")
            parts.append(f"{len(g)} {label} ({len(set(g.tolist()))} still pose(s))")
    return ", ".join(parts)


def _read(paths, args, order):
    return read_triple(
        paths,
        mat_key=_mat_key(args.mat_key),
        quat_order=order,
        units=args.units,
        invert=_invert(args.invert),
    )


def _quaternion_orders(paths, args, base, stacks):
    """The readings of the pose files' quaternion orders that fit best, and what changed.

    A headerless pose file reads differently in the other order; each combination of the files
    that do is scored (:func:`relax.diagnostics.conventions.screen_score`), and another than
    ``--quat-order`` is taken only when it is likelier by the margin.
    """
    from relax.diagnostics.conventions import screen_score

    other_order = next(o for o in QUAT_ORDERS if o != args.quat_order)
    other = _read(paths, args, other_order)
    differ = [m for m in "ABC" if not np.array_equal(stacks[m].T, other[m].T)]
    best, best_score, given_score = (), None, None
    for k in range(len(differ) + 1):
        for flip in itertools.combinations(differ, k):
            trial = {m: other[m] if m in flip else stacks[m] for m in "ABC"}
            score = screen_score(add_measurements(base, trial, args.group))
            if not flip:
                given_score = score
            if best_score is None or score < best_score:
                best, best_score = flip, score
    if not best or given_score - best_score < args.margin:
        return stacks, []
    words = [f"{m}'s quaternions read as {other_order} (not {args.quat_order})" for m in best]
    return {m: other[m] if m in best else stacks[m] for m in "ABC"}, words


def run(args):
    chain = other_chain(args)
    if chain is not None:
        return convert_chain_command(args, chain, _check_out)
    missing = [f"--{m}" for m in "ABC" if getattr(args, m) is None]
    if missing or args.stream:
        raise ValueError(
            "Expected --A, --B and --C (the files of A X B = Y C Z's streams), "
            + (f"missing {', '.join(missing)}" if missing else "got --stream (for --chain)")
        )
    from relax.diagnostics.consistency import check_units
    from relax.repair import repair_data

    paths = {m: getattr(args, m) for m in "ABC"}
    parse_group(args.group)  # a bad label fails before any file is read
    out = _check_out(args, paths.values())
    stacks = _read(paths, args, args.quat_order)
    base = load(out) if args.append else None
    orders = []
    if args.repair:
        stacks, orders = _quaternion_orders(paths, args, base, stacks)
    data = add_measurements(base, stacks, args.group, name=out.stem)
    rep = None
    if args.repair:
        fixed, changes, ranking, runs = repair_data(data, **repair_options(args))
        data = data if fixed is None else fixed
        rep = report(
            ", ".join(str(p) for p in paths.values()), out, data, orders + changes, ranking, runs
        )
        if fixed is None:
            rep["verdict"] = ranking.verdict
    # Written beside the target and moved over it: a failure leaves the user's file as it was.
    if rep is not None:
        write_repaired(data, out, rep)
    else:
        tmp = out.with_name(f".{out.stem}.partial{out.suffix}")
        save(data, tmp, overwrite=True)
        os.replace(tmp, out)
    n = stacks["A"].T.shape[0]
    dev = ", ".join(f"{m} {s.deviation:.2g}" for m, s in stacks.items())
    print(f"added {n} {args.group} measurements; wrote {out}: {_summary(data)}")
    print(f"rotations projected onto SO(3); largest max|R^T R - I| as read: {dev}")
    for finding in check_units(data):
        print(f"axbycz: warning: {finding.message} (or pass --units mm)", file=sys.stderr)
    if rep is not None:
        print_report(rep)
        return 0 if rep["verdict"] in ("repaired", "nothing to repair") else 1
    return 0
