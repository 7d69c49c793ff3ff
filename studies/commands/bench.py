"""``axbycz bench``: single-core timings of the default calibration against its targets and the C++
peer (studies.bench.calibrate), then of the initializers and the refiner (studies.bench.methods)."""

from __future__ import annotations

import subprocess
import sys

NAME = "bench"
HELP = (
    "time the default calibrate() against its targets and the C++ peer, then every initializer "
    "and the refiner at n = 30, 120, 1000 (one thread)"
)
ORDER = 60


def add_arguments(p):
    p.add_argument("--sizes", default="30,120,1000", help="comma-separated n (default 30,120,1000)")
    p.add_argument(
        "--methods", default=None, help="comma-separated initializers (default all registered)"
    )
    p.add_argument("--quick", action="store_true", help="fewer repetitions")
    p.add_argument(
        "--only",
        choices=("calibrate", "methods"),
        default=None,
        help="one of the two tables (default both)",
    )


def run(args):
    # A fresh interpreter: studies.bench.methods sets one BLAS thread before its numpy import (here
    # numpy is loaded already).
    quick = ["--quick"] if args.quick else []
    if args.only != "methods":
        rc = subprocess.call([sys.executable, "-m", "studies.bench.calibrate"] + quick)
        if rc or args.only == "calibrate":
            return rc
    cmd = [sys.executable, "-m", "studies.bench.methods", "--sizes", args.sizes]
    if args.methods:
        cmd += ["--methods", args.methods]
    return subprocess.call(cmd + quick)
