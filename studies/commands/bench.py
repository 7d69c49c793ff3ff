"""``axbycz bench``: single-core timings of the initializers and the refiner (studies.bench)."""

from __future__ import annotations

import subprocess
import sys

NAME = "bench"
HELP = "time every initializer and the refiner at n = 30, 120, 1000 (one thread)"
ORDER = 60


def add_arguments(p):
    p.add_argument("--sizes", default="30,120,1000", help="comma-separated n (default 30,120,1000)")
    p.add_argument(
        "--methods", default=None, help="comma-separated initializers (default all registered)"
    )
    p.add_argument("--quick", action="store_true", help="fewer repetitions")


def run(args):
    # A fresh interpreter: studies.bench.methods sets one BLAS thread before its numpy import (here
    # numpy is loaded already).
    cmd = [sys.executable, "-m", "studies.bench.methods", "--sizes", args.sizes]
    if args.methods:
        cmd += ["--methods", args.methods]
    if args.quick:
        cmd.append("--quick")
    return subprocess.call(cmd)
