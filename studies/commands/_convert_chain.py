"""``axbycz convert --chain EQUATION --stream S=FILE ... --out DATA.csv``: another chain's streams.

Each stream of the chain is read from its own file in any format of :mod:`relax.formats` (stacked
4x4 text, ``.mat``, pose files), with the units, quaternion order and inversions of the A, B, C
conversion, and written as the chain's data set (:func:`relax.io.save_streams`: CSV columns
``S_tx..S_qz`` or ``.npz`` arrays). ``--A``, ``--B``, ``--C`` name the files of streams A, B, C.
"""

from __future__ import annotations

import os
import sys

from ._chain import DEFAULT


def add_stream_files_argument(parser):
    parser.add_argument(
        "--stream",
        action="append",
        default=None,
        metavar="S=FILE",
        help="with --chain: the file of stream S (any stream of the chain; repeatable)",
    )


def _pairs(values, what):
    out = {}
    for item in values or ():
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not value.strip():
            raise ValueError(f"Expected `{what}` as S=VALUE, got {item!r}")
        out[name.strip()] = value.strip()
    return out


def convert_chain_command(args, chain, check_out):
    """Read each stream of ``chain``'s file, write the data set; exit status."""
    from relax.chain import ChainData
    from relax.diagnostics.consistency import check_units
    from relax.formats import read_transforms
    from relax.io import save_streams

    for opt in ("append", "repair"):
        if getattr(args, opt):
            raise ValueError(
                f"`convert --chain '{chain.equation}'`: --{opt} is not yet available for this "
                f"chain (only for '{DEFAULT}')"
            )
    if args.group != "joint":
        raise ValueError(
            f"`convert --chain '{chain.equation}'`: held-still groups (--group) belong to "
            f"'{DEFAULT}'; every row of another chain is a measurement"
        )
    files = {m: getattr(args, m) for m in "ABC" if getattr(args, m) is not None}
    files.update(_pairs(args.stream, "--stream"))
    missing = [s for s in chain.streams if s not in files]
    extra = [s for s in files if s not in chain.streams]
    if missing or extra:
        raise ValueError(
            f"Expected one file per stream of {chain.equation!r} ({', '.join(chain.streams)}), "
            + (f"missing {', '.join(missing)}" if missing else f"got {', '.join(extra)} too")
            + " (--stream S=FILE, or --A/--B/--C)"
        )
    invert = {v.strip() for item in args.invert for v in item.split(",") if v.strip()}
    if invert - set(chain.streams):
        raise ValueError(
            f"Expected `--invert` to name streams of {chain.equation!r}, got "
            f"{', '.join(sorted(invert - set(chain.streams)))}"
        )
    keys = args.mat_key
    keys = _pairs(keys.split(","), "--mat-key") if keys and "=" in keys else keys
    out = check_out(args, files.values())
    stacks = {
        s: read_transforms(
            files[s],
            s,
            mat_key=keys.get(s) if isinstance(keys, dict) else keys,
            quat_order=args.quat_order,
            units=args.units,
            invert=s in invert,
        )
        for s in chain.streams
    }
    counts = {s: len(st.T) for s, st in stacks.items()}
    if len(set(counts.values())) != 1:
        got = ", ".join(f"{counts[s]} in {s} ({stacks[s].source!r})" for s in stacks)
        raise ValueError(f"Expected every stream to hold the same number of transforms, got {got}")
    data = ChainData({s: st.T for s, st in stacks.items()}, name=out.stem)
    # Written beside the target and moved over it: a failure leaves the user's file as it was.
    tmp = out.with_name(f".{out.stem}.partial{out.suffix}")
    save_streams(data, tmp, overwrite=True)
    os.replace(tmp, out)
    print(
        f"wrote {out}: {data.n} measurements of {', '.join(chain.streams)} (chain {chain.equation})"
    )
    dev = ", ".join(f"{s} {st.deviation:.2g}" for s, st in stacks.items())
    print(f"rotations projected onto SO(3); largest max|R^T R - I| as read: {dev}")
    for finding in check_units(data):
        print(f"axbycz: warning: {finding.message} (or pass --units mm)", file=sys.stderr)
    return 0
