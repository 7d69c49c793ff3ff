"""Benchmark of the ``axbycz`` start-up: ``python -m studies.bench.startup``.

Target (issue 24): at most 0.5 s. Each command runs as a user runs it (``python -m studies.cli
...``) in a child process with one BLAS thread; the figure is the child's CPU time (user + system,
:func:`resource.getrusage`), a single-core time that other load inflates less than wall time.
Beside them, as references, ``python -c "import numpy"`` and ``python -c "import numpy,
scipy.linalg"`` (:data:`FLOORS`: the refiner's LAPACK calls need scipy.linalg). Commands:
``--help``; ``calibrate FILE`` on the paper's simulated data at n = 120 with its
hand-eye group; ``methods`` (every initializer's module loaded). The child runs the command twice
(:func:`studies.cli.main`, output discarded); the start-up is the child's CPU time less the
second, warm run's (:func:`time.process_time`): the interpreter, the imports and whatever else
only a first run pays. Beside each: which of the heavy optional imports (:data:`HEAVY`) the
command made, read from the child's ``sys.modules``. Prints the medians of ``--runs`` and the
load average before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

#: Modules no command should import unless it uses them.
HEAVY = (
    "cvxpy",
    "matplotlib",
    "emcee",
    "pandas",
    "h5py",
    "scipy.optimize",
    "scipy.stats",
    "scipy.sparse",
    "scipy.linalg",
    "scipy.special",
)

# Runs the command twice in this interpreter, then prints the second run's CPU seconds and the
# HEAVY modules imported (stderr, last line).
_PROBE = (
    "import contextlib, io, json, sys, time\n"
    "from studies.cli import main\n"
    "def once():\n"
    "    out = io.StringIO()\n"
    "    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):\n"
    "        try:\n"
    "            main(sys.argv[1:])\n"
    "        except SystemExit:\n"
    "            pass\n"
    "once()\n"
    "t = time.process_time()\n"
    "once()\n"
    "warm = time.process_time() - t\n"
    "heavy = {heavy!r}\n"
    "print(json.dumps([warm, sorted(m for m in heavy if m in sys.modules)]), file=sys.stderr)\n"
)


def child_env():
    """The environment of a timed child: one BLAS thread, this checkout first on the path."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    env["PYTHONPATH"] = str(ROOT)
    return env


#: What no command can start below, measured beside them (the machine's load moves every figure).
FLOORS = {
    "(import numpy)": "import numpy",
    "(numpy+linalg)": "import numpy, scipy.linalg",
}


def _floor(code, runs):
    cpu, wall = [], []
    for _ in range(runs):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], env=child_env(), check=True, cwd=ROOT)
        wall.append(time.perf_counter() - t0)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu.append((after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime))
    c = statistics.median(cpu)
    return {"cpu_s": c, "wall_s": statistics.median(wall), "startup_s": c, "warm_s": 0.0}


def run_once(args):
    """One child running ``axbycz ARGS`` twice: ``(cpu_s, wall_s, warm_s, heavy modules)``."""
    cmd = [sys.executable, "-c", _PROBE.format(heavy=HEAVY), *args]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run(cmd, env=child_env(), capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    warm, heavy = json.loads(out.stderr.strip().splitlines()[-1])
    return cpu, wall, warm, heavy


def measure(runs=5):
    """``{name: {"cpu_s", "wall_s", "startup_s", "warm_s", "heavy"}}``, medians over ``runs``.

    ``cpu_s``: the first run's CPU (the child's less the warm run); ``wall_s``: the child's, both
    runs; ``startup_s``: ``cpu_s`` less the warm run's.
    """
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "sim120.csv"
        subprocess.run(
            [sys.executable, "-m", "studies.cli", "simulate", "--out", str(data)],
            env=child_env(),
            check=True,
            capture_output=True,
            cwd=ROOT,
        )
        commands = {
            "--help": ["--help"],
            "calibrate FILE": ["calibrate", str(data)],
            "methods": ["methods"],
        }
        rows = {name: _floor(code, runs) for name, code in FLOORS.items()}
        for name, args in commands.items():
            got = [run_once(args) for _ in range(runs)]
            cpu = [g[0] - g[2] for g in got]  # the cold run alone
            startup = [g[0] - 2 * g[2] for g in got]  # the cold run less the work of a warm one
            rows[name] = {
                "cpu_s": statistics.median(cpu),
                "wall_s": statistics.median(g[1] for g in got),
                "startup_s": statistics.median(startup),
                "warm_s": statistics.median(g[2] for g in got),
                "heavy": got[-1][3],
            }
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(
        prog="python -m studies.bench.startup", description=__doc__.split("\n")[0]
    )
    p.add_argument("--runs", type=int, default=5, help="runs of each command (default 5)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    load0 = os.getloadavg()[0]
    rows = measure(args.runs)
    load1 = os.getloadavg()[0]
    if args.json:
        print(json.dumps({"load_before": load0, "load_after": load1, "commands": rows}, indent=2))
        return 0
    print(f"load average before: {load0:.1f}; medians of {args.runs} runs, one BLAS thread")
    print(f"{'command':<16} {'CPU s':>6} {'wall s':>6} {'start-up s':>10}  target <= 0.5 s")
    for name, r in rows.items():
        ok = "ok" if r["startup_s"] <= 0.5 else "MISSED"
        heavy = ", ".join(r["heavy"]) or "none" if "heavy" in r else "-"
        print(
            f"{name:<16} {r['cpu_s']:>6.2f} {r['wall_s']:>6.2f} {r['startup_s']:>10.2f}  {ok}; "
            f"heavy imports: {heavy}"
        )
    print(f"load average after: {load1:.1f}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
