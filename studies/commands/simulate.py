"""``axbycz simulate --out FILE``: a simulated data set of the paper's section 3.1."""

from __future__ import annotations

from relax.io import save
from relax.jsonio import dump

from ._chain import add_chain_argument, refuse_chain
from ._common import check_writable

NAME = "simulate"
HELP = "write a simulated data set (two Puma560, the paper's truths and Table 2 noise)"
ORDER = 30


def add_arguments(p):
    add_chain_argument(p, served=False)
    p.add_argument("--out", required=True, help="output file (.csv or .npz)")
    p.add_argument("--n", type=int, default=120, help="joint measurements (default 120)")
    p.add_argument(
        "--m",
        type=int,
        default=30,
        help="hand-eye measurements, navigation robot still (default 30)",
    )
    p.add_argument(
        "--noise-scale",
        type=float,
        default=1.0,
        help="multiple of the paper's Table 2 noise (default 1)",
    )
    p.add_argument(
        "--gaussian",
        action="store_true",
        help="Gaussian noise with Table 2 levels as standard deviations",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--truth-out", default=None, help="also write the true X, Y, Z as JSON here")
    p.add_argument("--force", action="store_true", help="overwrite existing output files")


def run(args):
    from ..simulate import TABLE2, simulate

    refuse_chain(
        args,
        NAME,
        "simulating (two Puma560 robots, A X B = Y C Z)",
        hint="relax.io.save_streams writes any chain's streams (CSV columns S_tx..S_qz, npz)",
    )
    if args.n < 1 or args.m < 0:
        raise ValueError(f"Expected --n >= 1 and --m >= 0, got {args.n} and {args.m}")
    if not str(args.out).lower().endswith((".csv", ".npz")):
        raise ValueError(f"Expected --out to end in .csv or .npz, got {args.out!r}")
    noise = TABLE2.scaled(args.noise_scale)
    if args.gaussian:
        noise = type(noise)(noise.A, noise.B, noise.C, "gaussian")
    out = check_writable(args.out, args.force)
    truth_out = check_writable(args.truth_out, args.force) if args.truth_out else None
    sim = simulate(n=args.n, m=args.m, noise=noise, rng=args.seed)
    save(sim.data, out, overwrite=True)
    if truth_out:
        dump(dict(zip("XYZ", sim.truth)), truth_out, indent=2)
    print(f"wrote {out} ({args.n} joint + {args.m} hand-eye measurements, seed {args.seed})")
    return 0
