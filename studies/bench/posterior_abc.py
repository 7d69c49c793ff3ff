"""Benchmark of the default posterior on the coverage family with robot noise of unknown level.

The coverage study's "ABC unknown" scenario (:mod:`studies.catalog._robot_coverage`): the paper's
simulation (two Puma560) with Gaussian noise on A, B and C at the Table 2 levels, n = 40, the
estimate refined from the truth under ``noise="auto"``, and the default posterior
(``sample_posterior(data, est, "auto")``: the score test picks ``"ABC"``, 22 dimensions) run to its
stopping rule. Targets (issue 25): over at least 200 sets no set beyond 60 s CPU, at most 1 %
reaching the 20 000-step cap, and the coverage of the 95 % intervals unchanged.

Per set it records the CPU time of ``sample_posterior`` (:func:`time.process_time`, one BLAS
thread), steps, convergence, the largest autocorrelation time, acceptance, ESS, and whether the
truth lies in each 95 % interval (:func:`uncertainty.coverage.posterior_coverage`). Rows are
appended to a JSON-lines file as each set finishes, so an interrupted run resumes where it
stopped (``--results``); the summary is computed from the file.

Run as ``python -m studies.bench.posterior_abc [--sets 200] [--results FILE.jsonl] [--jobs 1]``
(``--summary`` only summarises an existing file).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # before numpy: small batched matrices, threads only cost

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

#: Targets of issue 25.
MAX_CPU_S = 60.0
MAX_CAP_FRACTION = 0.01
FIRST_SEED = 1000


def bench_set(seed, n=40, max_steps=20000):
    """One data set of the family: a JSON-ready row (dict) of cost, diagnostics and coverage."""
    from relax.estimate import Estimate
    from relax.refiner import refine
    from studies.simulate import ABC, simulated_set
    from uncertainty.coverage import posterior_coverage
    from uncertainty.posterior import sample_posterior

    data, truth = simulated_set(seed, n=n, noise=ABC)
    est = refine(data, Estimate(*truth, method="truth"), noise="auto")
    c0 = time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the cap's warning: recorded below
        post = sample_posterior(data, est, "auto", rng=seed, max_steps=max_steps)
    cpu = time.process_time() - c0
    inside, d2 = posterior_coverage(post, truth)
    return {
        "seed": int(seed),
        "n": int(n),
        "max_steps": int(max_steps),
        "mode": post.mode,
        "cpu_s": cpu,
        "steps": int(post.steps),
        "converged": bool(post.converged),
        "at_cap": bool(not post.converged and post.steps >= max_steps),
        "tau_max": float(np.max(post.tau)),
        "acceptance": float(post.acceptance),
        "ess": float(post.ess),
        "d2": d2,
        "inside": [bool(v) for v in inside],
    }


def _read(path, n, max_steps):
    rows = {}
    if path is None or not Path(path).exists():
        return rows
    for line in Path(path).read_text().splitlines():
        if not line.strip():
            continue
        row = json.loads(line)
        if (row["n"], row["max_steps"]) != (n, max_steps):
            raise ValueError(
                f"Expected the rows of {str(path)!r} to have n = {n} and max_steps = {max_steps}, "
                f"got n = {row['n']}, max_steps = {row['max_steps']} (seed {row['seed']})"
            )
        rows[row["seed"]] = row
    return rows


def run(
    sets=200,
    n=40,
    max_steps=20000,
    results=None,
    jobs=1,
    first_seed=FIRST_SEED,
    log=None,
    seeds=None,
):
    """Rows (list of dict, by seed) for seeds ``first_seed .. first_seed + sets - 1``, or ``seeds``.

    Rows already in ``results`` (a JSON-lines file) are read, not recomputed; new ones are
    appended as they finish. ``jobs`` worker processes (each timed on its own CPU clock).
    """
    rows = _read(results, n, max_steps)
    seeds = list(range(first_seed, first_seed + sets)) if seeds is None else [int(s) for s in seeds]
    todo = [s for s in seeds if s not in rows]

    def keep(row):
        rows[row["seed"]] = row
        if results is not None:
            with open(results, "a") as f:
                f.write(json.dumps(row) + "\n")
        if log is not None:
            print(
                f"seed {row['seed']}: {row['cpu_s']:.1f} s CPU, {row['steps']} steps, "
                f"tau {row['tau_max']:.1f}, converged {row['converged']}",
                file=log,
                flush=True,
            )

    if jobs > 1 and todo:
        from concurrent.futures import ProcessPoolExecutor, as_completed
        from functools import partial

        with ProcessPoolExecutor(jobs) as ex:
            futures = [ex.submit(partial(bench_set, n=n, max_steps=max_steps), s) for s in todo]
            for fut in as_completed(futures):
                keep(fut.result())
    else:
        for s in todo:
            keep(bench_set(s, n, max_steps))
    return [rows[s] for s in sorted(set(seeds))]


def summary(rows):
    """CPU time per set (max, 99th percentile, median), fraction at the cap, coverage (dict)."""
    cpu = np.array([r["cpu_s"] for r in rows])
    inside = np.array([r["inside"] for r in rows], dtype=float).reshape(len(rows), 3, 2, 3)
    return {
        "sets": len(rows),
        "seeds": [min(r["seed"] for r in rows), max(r["seed"] for r in rows)],
        "cpu_s_max": float(cpu.max()),
        "cpu_s_p99": float(np.percentile(cpu, 99)),
        "cpu_s_median": float(np.median(cpu)),
        "cpu_s_total": float(cpu.sum()),
        "slowest_seed": int(rows[int(np.argmax(cpu))]["seed"]),
        "at_cap_fraction": float(np.mean([r["at_cap"] for r in rows])),
        "not_converged_fraction": float(np.mean([not r["converged"] for r in rows])),
        "steps_max": int(max(r["steps"] for r in rows)),
        "tau_max": float(max(r["tau_max"] for r in rows)),
        "coverage_overall": float(inside.mean()),
        "coverage_rotation": float(inside[:, :, 0].mean()),
        "coverage_translation": float(inside[:, :, 1].mean()),
        "distance_ratio": float(np.mean([r["d2"] for r in rows]) / 18.0),
    }


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sets", type=int, default=200)
    p.add_argument("--n", type=int, default=40)
    p.add_argument("--max-steps", type=int, default=20000)
    p.add_argument("--first-seed", type=int, default=FIRST_SEED)
    p.add_argument("--seeds", help="comma-separated seeds, in place of --sets and --first-seed")
    p.add_argument("--results", help="JSON-lines file of rows: read, resumed, appended")
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--summary", action="store_true", help="summarise --results, run nothing")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    if args.sets < 1:
        p.error(f"expected --sets >= 1, got {args.sets}")
    if args.summary:
        if not args.results:
            p.error("--summary needs --results")
        rows = sorted(_read(args.results, args.n, args.max_steps).values(), key=lambda r: r["seed"])
        if not rows:
            p.error(f"no rows in {args.results}")
    else:
        seeds = None if args.seeds is None else [int(v) for v in args.seeds.split(",")]
        rows = run(
            args.sets,
            args.n,
            args.max_steps,
            args.results,
            args.jobs,
            args.first_seed,
            sys.stderr,
            seeds,
        )
    s = summary(rows)
    if args.json:
        print(json.dumps(s, indent=2))
        return 0
    ok_cpu, ok_cap = s["cpu_s_max"] <= MAX_CPU_S, s["at_cap_fraction"] <= MAX_CAP_FRACTION
    print(
        f"{s['sets']} sets (seeds {s['seeds'][0]}-{s['seeds'][1]}), n = {args.n}, ABC noise of "
        f"unknown level, default posterior\n"
        f"CPU per set: max {s['cpu_s_max']:.1f} s (seed {s['slowest_seed']}), 99th pct "
        f"{s['cpu_s_p99']:.1f} s, median {s['cpu_s_median']:.1f} s, total {s['cpu_s_total']:.0f} s"
        f"  [target max <= {MAX_CPU_S:g} s: {'ok' if ok_cpu else 'MISSED'}]\n"
        f"at the {args.max_steps}-step cap: {100 * s['at_cap_fraction']:.1f} % "
        f"(not converged {100 * s['not_converged_fraction']:.1f} %), most steps {s['steps_max']}, "
        f"largest tau {s['tau_max']:.1f}  [target <= {100 * MAX_CAP_FRACTION:g} %: "
        f"{'ok' if ok_cap else 'MISSED'}]\n"
        f"coverage of the 95 % intervals: {100 * s['coverage_overall']:.1f} % overall, "
        f"{100 * s['coverage_rotation']:.1f} % rotations, "
        f"{100 * s['coverage_translation']:.1f} % translations; distance ratio "
        f"{s['distance_ratio']:.3f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
