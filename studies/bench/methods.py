"""Benchmark: every registered initializer and the refiner's objectives at n = 30, 120, 1000.

Run as ``python -m studies.bench.methods`` or ``axbycz bench``. BLAS is limited to one thread (the
environment variables are set before numpy is imported), and the clock is the process's CPU time
(:func:`time.process_time`), so the figures are single-core times that other load on the machine
inflates less than wall time. Each cell is the median and, in brackets, the minimum over repeated
calls on the paper's simulated data (two Puma560, Table 2 noise, 30 hand-eye measurements).
Initializer rows time the registered function alone; the ``pipeline`` row times the default
``calibrate(data)`` (dq, the default refiner and the diagnostics).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # single-core figures by definition, whatever the caller's environment

import argparse  # noqa: E402
import time  # noqa: E402
from functools import partial  # noqa: E402

import numpy as np  # noqa: E402

SIZES = (30, 120, 1000)
#: Refiner variants: the default ML (noise model chosen by the data: with the simulation's A and C
#: noise it estimates their rotation noise too), ML with B's scales only, and the two published
#: objectives.
REFINERS = {
    "ml": {},
    "ml noise=B": {"noise": "B"},
    "two-stage": {"objective": "two-stage"},
    "frobenius": {"objective": "frobenius"},
}


def cpu_time(fn, min_total=0.3, min_reps=5, max_reps=200):
    fn()  # warm-up (imports, caches, compiled problems)
    times = []
    t_start = time.process_time()
    while len(times) < min_reps or (
        time.process_time() - t_start < min_total and len(times) < max_reps
    ):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    # The median is the figure; the minimum is what the machine does without interference from other
    # processes on the shared host (the lower bound that Python's timeit documentation recommends).
    return float(np.median(times)), float(np.min(times))


def run(sizes=SIZES, methods=None, refiners=REFINERS, seed=0, quick=False):
    """Rows ``(kind, name, n, (median, min) seconds)``.

    ``kind`` is 'initializer', 'refiner' or 'pipeline'.
    """
    from relax.calibrate import calibrate
    from relax.chain import DEFAULT_CHAIN, Chain
    from relax.refiner import refine
    from relax.registry import get_initializer, initializers

    from ..simulate import simulate

    kw = dict(min_total=0.05, min_reps=2) if quick else {}
    rows = []
    dual = Chain.parse(DEFAULT_CHAIN)  # the other chains' initializers take a ChainData
    names = methods or sorted(n for n, s in initializers().items() if s.requirements.serves(dual))
    for n in sizes:
        data = simulate(n=n, m=30, rng=seed).data
        for name in names:
            # The initializer alone, as registered: calibrate() adds its data checks (timed below).
            entry = get_initializer(name)
            init = entry.function
            # What the data lack is said as declared (fu needs a C-fixed group, which the
            # simulation has not), not as whatever the function trips over first.
            unmet = entry.requirements.unmet(data, name)
            if unmet:
                print(
                    f"  skipped {name} at n = {n}: {unmet} (the paper's simulation: {data.n} "
                    "joint measurements and a hand-eye group)"
                )
                continue
            try:
                t = cpu_time(partial(init, data), **kw)
            except ValueError as exc:  # e.g. a method that needs data this set lacks
                print(f"  skipped {name} at n = {n}: {exc}")
                continue
            rows.append(("initializer", name, n, t))
        start = calibrate(data, init="dq", refine=False)
        for name, options in refiners.items():
            rows.append(
                ("refiner", name, n, cpu_time(partial(refine, data, start, **options), **kw))
            )
        # What a user's default call costs end to end: dq, the default refiner, and the
        # identifiability and consistency diagnostics.
        rows.append(("pipeline", "calibrate", n, cpu_time(partial(calibrate, data), **kw)))
    return rows


def _cell(t):
    return f"{1e3 * t[0]:.3f} ({1e3 * t[1]:.3f})"


def format_rows(rows):
    sizes = sorted({r[2] for r in rows})
    keys = list(dict.fromkeys((r[0], r[1]) for r in rows))
    table = {(r[0], r[1], r[2]): r[3] for r in rows}
    head = f"{'':12s} {'method':12s}" + "".join(f"{'n = ' + str(n):>18s}" for n in sizes)
    lines = [head + "   (ms CPU, one thread: median (minimum))"]
    for kind, name in keys:
        cells = "".join(
            f"{_cell(table[(kind, name, n)]):>18s}" if (kind, name, n) in table else f"{'-':>18s}"
            for n in sizes
        )
        lines.append(f"{kind:12s} {name:12s}{cells}")
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(
        prog="python -m studies.bench.methods", description=__doc__.splitlines()[0]
    )
    p.add_argument(
        "--sizes", default=",".join(map(str, SIZES)), help="comma-separated n (default 30,120,1000)"
    )
    p.add_argument(
        "--methods", default=None, help="comma-separated initializers (default all registered)"
    )
    p.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = p.parse_args(argv)
    sizes = tuple(int(s) for s in args.sizes.split(","))
    methods = args.methods.split(",") if args.methods else None
    print(format_rows(run(sizes, methods, quick=args.quick)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
