"""``axbycz demo``: the paper's section 3.1 study on built-in simulated data."""

from __future__ import annotations

import time
from pathlib import Path

from ._common import check_writable

NAME = "demo"
HELP = (
    "run the paper's section 3.1 simulation study (sizes 10..120): a table and a Figure 2-style "
    "box plot"
)
ORDER = 5


def add_arguments(p):
    from .. import paper31

    p.add_argument("--out", default="axbycz-demo", help="output folder (default axbycz-demo)")
    p.add_argument("--trials", type=int, default=20, help="repeated trials per size (default 20)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the first trial (default 0)")
    p.add_argument(
        "--sizes",
        default=",".join(map(str, paper31.SIZES)),
        help="comma-separated training sizes (default 10,20,...,120)",
    )
    p.add_argument(
        "--force", action="store_true", help="overwrite earlier demo outputs in the folder"
    )


def run(args):
    from .. import paper31

    if args.trials < 1:
        raise ValueError(f"Expected --trials >= 1, got {args.trials}")
    try:
        sizes = tuple(int(v) for v in args.sizes.split(","))
    except ValueError:
        raise ValueError(
            f"Expected --sizes to be comma-separated integers, got {args.sizes!r}"
        ) from None
    if min(sizes) < 3:
        raise ValueError(f"Expected every training size to be at least 3, got {min(sizes)}")
    out = Path(args.out)
    paths = [
        check_writable(out / name, args.force)
        for name in ("trials.csv", "summary.csv", "figure2.png")
    ]
    t0 = time.perf_counter()
    rows = paper31.run(trials=args.trials, seed=args.seed, sizes=sizes)
    summary = paper31.summarize(rows)
    paper31.write_csv(rows, paths[0])
    paper31.write_csv(summary, paths[1])
    paper31.plot_figure2(rows, paths[2])
    print(
        f"Qin et al. 2022, section 3.1: two Puma560, Table 2 noise, {args.trials} trials per size "
        f"(seeds {args.seed}..{args.seed + args.trials - 1}); errors on 100 noise-free held-out "
        "configurations, mean over configurations, median over trials"
    )
    print(paper31.format_table(summary))
    print(f"wrote {', '.join(str(p) for p in paths)} in {time.perf_counter() - t0:.1f} s")
    return 0
