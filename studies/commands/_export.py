"""``--export FILE`` for ``axbycz calibrate``: X, Y, Z as JSON, YAML or URDF with named frames."""

from __future__ import annotations

import sys
from pathlib import Path

from relax.export import DEFAULT_FRAMES, FORMATS, export_format, parse_frames, write_export

from ._common import check_writable

__all__ = ["add_export_arguments", "export_targets", "write_exports"]


def add_export_arguments(p):
    """``--export`` (repeatable), ``--frames``, ``--quat-order``, ``--force``."""
    p.add_argument(
        "--export",
        action="append",
        default=[],
        metavar="FILE",
        help=f"also write X, Y, Z to FILE ({', '.join(FORMATS)}); repeatable",
    )
    p.add_argument(
        "--frames",
        default=None,
        metavar="SYM=NAME,...",
        help="frame names of the export, e.g. B1=world,F1=tool0 (defaults: "
        + ", ".join(f"{k}={v}" for k, v in DEFAULT_FRAMES.items())
        + ")",
    )
    p.add_argument(
        "--quat-order",
        default="wxyz",
        choices=("wxyz", "xyzw"),
        help="quaternion order of a .json/.yaml export (default wxyz; xyzw as ROS)",
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing --export file")


def export_targets(args):
    """The export paths, checked before any work: known suffixes, no file overwritten."""
    paths = [Path(p) for p in args.export]
    for path in paths:
        export_format(path)
        check_writable(path, args.force)
    if len({p.resolve() for p in paths}) != len(paths):
        raise ValueError(f"Expected distinct `--export` files, got {', '.join(args.export)}")
    parse_frames(args.frames)
    return paths


def write_exports(args, paths, est, data, verdict=None):
    """Write each export file; a line per file on stderr (stdout may be JSON).

    ``verdict`` (:class:`relax.quality.Verdict`) goes in as the ``verdict`` field (a comment in
    URDF), with its reasons when it is not ``ok``.
    """
    metadata = {"method": est.method, "source": data.name or str(args.file), "n": data.n}
    if verdict is not None:
        metadata["verdict"] = verdict.verdict
        if verdict.reasons:
            metadata["verdict_reasons"] = list(verdict.reasons)
    for path in paths:
        write_export(est, path, args.frames, args.quat_order, metadata, overwrite=args.force)
        print(f"wrote {path}", file=sys.stderr)
