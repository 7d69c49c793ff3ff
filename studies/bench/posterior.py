"""Benchmark of the emcee posterior at n = 120: effective samples and time.

Target (issue 5): at least 2000 effective samples in at most 30 s at n = 120 on
2 cores. Each run simulates the paper's data (Table 2 noise, uniform), refines,
and samples the posterior with the noise scales unknown (the default, ``"auto"``: Table 2 puts
noise on A and C too, so the refiner's score test finds it and A's and C's rotation scales are
sampled beside B's, 22 dimensions; before issue 17, B's scales alone, integrated out) to the
stopping rule (chain longer than 50 autocorrelation times, tau stable), then
prints walkers, steps, tau, acceptance, ESS, wall and CPU time, ESS per second.

Run as ``python -m studies.bench.posterior [--moves laplace-de,de,stretch] [--repeat 3] [--json]``;
numbers are measured on the machine at hand (shared machines give noisy wall times, so the
CPU time of the process is printed too).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault(
    "OPENBLAS_NUM_THREADS", "1"
)  # before numpy: small batched matrices, threads only cost

import emcee  # noqa: E402, F401 (the sampler imports it where used: a one-off, not a run's time)
import numpy as np  # noqa: E402

from relax.estimate import Estimate  # noqa: E402
from relax.jsonio import dumps  # noqa: E402
from relax.refiner import refine  # noqa: E402
from studies.simulate import TABLE2, simulate  # noqa: E402
from uncertainty.posterior import MOVES, sample_posterior  # noqa: E402


def bench(moves, seed, n=120, max_steps=20000):
    sim = simulate(n, 0, TABLE2, rng=seed)
    est = refine(sim.data, Estimate(*sim.truth, method="truth"), noise="B")
    c0, t0 = time.process_time(), time.perf_counter()
    post = sample_posterior(sim.data, est, moves=moves, rng=seed, max_steps=max_steps)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    ratio = np.diag(post.cov) / np.diag(post.laplace)
    return {
        "moves": moves,
        "seed": seed,
        "n": n,
        "walkers": post.walkers,
        "steps": post.steps,
        "tau_max": float(post.tau.max()),
        "tau_median": float(np.median(post.tau)),
        "acceptance": post.acceptance,
        "ess": post.ess,
        "draws": int(len(post.samples)),
        "converged": post.converged,
        "wall_s": wall,
        "cpu_s": cpu,
        "ess_per_s": post.ess / wall,
        "var_ratio_min": float(ratio.min()),
        "var_ratio_max": float(ratio.max()),
    }


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--moves", default="laplace-de,de", help=f"comma-separated, of {', '.join(MOVES)}"
    )
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--max-steps", type=int, default=20000)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    rows = [
        bench(m, s, max_steps=args.max_steps)
        for m in args.moves.split(",")
        for s in range(args.repeat)
    ]
    if args.json:
        print(dumps(rows, indent=2))
        return 0
    print(
        f"{'moves':<11} {'seed':>4} {'walk':>4} {'steps':>6} {'tau':>7} {'acc':>5} {'ESS':>7} "
        f"{'wall s':>7} {'cpu s':>6} {'ESS/s':>7} {'var/Laplace':>12}  "
        "target: ESS >= 2000 within 30 s"
    )
    for r in rows:
        ok = r["ess"] >= 2000 and r["wall_s"] <= 30
        print(
            f"{r['moves']:<11} {r['seed']:>4} {r['walkers']:>4} {r['steps']:>6} "
            f"{r['tau_max']:>7.2f} {r['acceptance']:>5.2f} {r['ess']:>7.0f} {r['wall_s']:>7.2f} "
            f"{r['cpu_s']:>6.2f} {r['ess_per_s']:>7.0f} "
            f"{r['var_ratio_min']:>5.2f}-{r['var_ratio_max']:<5.2f}  {'ok' if ok else 'MISSED'}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
