"""``axbycz candidates --robots NAME,NAME | --urdf A.urdf,C.urdf --out POOL.csv``."""

from __future__ import annotations

from relax.units import m_to_mm

from ._chain import add_chain_argument, refuse_chain
from ._common import check_writable

NAME = "candidates"
HELP = "generate a candidate pool for `axbycz plan`: robot configurations with the marker in view"
ORDER = 34


def add_arguments(p):
    add_chain_argument(p, served=False)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--robots", help="built-in navigation,operation robots: puma560, panda, ur5")
    src.add_argument("--urdf", help="navigation,operation robots as URDF files: A.urdf,C.urdf")
    src.add_argument(
        "--restricted",
        metavar="ROT_DEG,TRANS_MM",
        help="a restricted workspace around a nominal Panda/UR5 pose (simulation)",
    )
    p.add_argument("--n", type=int, default=600, help="how many candidates (default 600)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="the candidates CSV to write")
    p.add_argument("--force", action="store_true", help="overwrite --out")


def _pair(text, what):
    parts = text.split(",")
    if len(parts) != 2 or not all(parts):
        raise ValueError(f"Expected `--{what}` as two comma-separated values, got {text!r}")
    return parts


def run(args):
    refuse_chain(
        args,
        NAME,
        "generating candidate poses (two robots, the marker in view)",
        hint="relax.io.save_streams writes any chain's streams (CSV columns S_tx..S_qz, npz)",
    )
    from studies import pools
    from uncertainty.candidates import save_candidates

    out = check_writable(args.out, args.force)
    if args.n < 1:
        raise ValueError(f"Expected `--n` >= 1, got {args.n}")
    if args.robots:
        pool = pools.robot_pool(_pair(args.robots, "robots"), args.n, rng=args.seed)
    elif args.urdf:
        robots = [pools.urdf_robot(path) for path in _pair(args.urdf, "urdf")]
        pool = pools.robot_pool(robots, args.n, rng=args.seed)
    else:
        try:
            rot, trans = (float(v) for v in _pair(args.restricted, "restricted"))
        except ValueError:
            raise ValueError(
                f"Expected `--restricted` as ROT_DEG,TRANS_MM, got {args.restricted!r}"
            ) from None
        pool = pools.restricted_pool(args.n, rot, trans / m_to_mm(1.0), rng=args.seed)
    save_candidates(out, pool.A, pool.C, pool.columns())
    print(f"wrote {len(pool)} candidates to {out}")
    return 0
