"""``axbycz convert --A FILE --B FILE --C FILE --out DATA.csv``: public formats to a data set.

Reads the three measured transforms from the formats the field's data comes in (stacked 4x4
text, MATLAB ``.mat`` arrays or cells, pose CSVs with quaternions; see :mod:`relax.formats`),
converts units and frame conventions, and writes the canonical CSV or ``.npz`` of
``docs/file-formats.md``. ``--append`` adds a further set (a held-still group, or more joint
measurements) to a data set written before, so joint and hand-eye groups can be built one
recording at a time.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from relax.data import HELD_STILL
from relax.diagnostics.consistency import check_units
from relax.formats import QUAT_ORDERS, UNITS, add_measurements, parse_group, read_triple
from relax.io import load, save

NAME = "convert"
HELP = "convert stacked 4x4 text, MATLAB .mat or pose CSV files to a data set (.csv or .npz)"
ORDER = 5


def add_arguments(p):
    what = {
        "A": "navigation robot base -> flange",
        "B": "tracker -> tool",
        "C": "operation robot base -> flange",
    }
    for m in "ABC":
        p.add_argument(
            f"--{m}",
            required=True,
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


def run(args):
    paths = {m: getattr(args, m) for m in "ABC"}
    parse_group(args.group)  # a bad label fails before any file is read
    out = _check_out(args, paths.values())
    stacks = read_triple(
        paths,
        mat_key=_mat_key(args.mat_key),
        quat_order=args.quat_order,
        units=args.units,
        invert=_invert(args.invert),
    )
    base = load(out) if args.append else None
    data = add_measurements(base, stacks, args.group, name=out.stem)
    # Written beside the target and moved over it: a failure leaves the user's file as it was.
    tmp = out.with_name(f".{out.stem}.partial{out.suffix}")
    save(data, tmp, overwrite=True)
    os.replace(tmp, out)
    n = stacks["A"].T.shape[0]
    dev = ", ".join(f"{m} {s.deviation:.2g}" for m, s in stacks.items())
    print(f"added {n} {args.group} measurements; wrote {out}: {_summary(data)}")
    print(f"rotations projected onto SO(3); largest max|R^T R - I| as read: {dev}")
    for finding in check_units(data):
        print(f"axbycz: warning: {finding.message} (or pass --units mm)", file=sys.stderr)
    return 0
