"""Benchmark of ``axbycz plan`` on 600 candidates, N = 20: ``python -m studies.bench.plan``.

The command as a user runs it (``python -m studies.cli plan POOL.csv --prior PRIOR.json --n 20
--noise-B 0.1,0.25 --target 0,0,150 --json``, target criterion, 100 random subsets for the
comparison), in a child process with one BLAS thread; the figure is the child's CPU time (user +
system, :func:`resource.getrusage`), imports included, so a single-core time that other load
inflates less than wall time. The pool is :func:`studies.pools.restricted_pool` (600, +-20 deg,
+-15 cm, seed 0) and the prior its truth. Prints each run's CPU and wall seconds and the load
average before and after.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from relax.jsonio import dump

ROOT = Path(__file__).resolve().parents[2]


def _files(folder, n, rotation_deg):
    from uncertainty.candidates import save_candidates

    from ..pools import restricted_pool

    pool = restricted_pool(n, rotation_deg, 0.15, rng=0)
    save_candidates(folder / "pool.csv", pool.A, pool.C)
    dump(dict(zip("XYZ", pool.truth)), folder / "prior.json")
    return folder / "pool.csv", folder / "prior.json"


def run_once(pool, prior, N=20):
    """``(cpu_s, wall_s)`` of one ``plan`` command in a child process."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    env["PYTHONPATH"] = str(ROOT)
    cmd = [sys.executable, "-m", "studies.cli", "plan", str(pool), "--prior", str(prior)]
    cmd += ["--n", str(N), "--noise-B", "0.1,0.25", "--target", "0,0,150", "--json"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, capture_output=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, wall


def main(argv=None):
    p = argparse.ArgumentParser(
        prog="python -m studies.bench.plan", description=__doc__.split("\n")[0]
    )
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--n", type=int, default=600, help="candidates (default 600)")
    p.add_argument("--rotation", type=float, default=20.0, help="+-deg of the pool (default 20)")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        pool, prior = _files(Path(tmp), args.n, args.rotation)
        print(f"load average before: {os.getloadavg()[0]:.1f}")
        for k in range(args.runs):
            cpu, wall = run_once(pool, prior)
            print(f"run {k + 1}: {cpu:.2f} s CPU, {wall:.2f} s wall ({args.n} candidates, N = 20)")
        print(f"load average after: {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
