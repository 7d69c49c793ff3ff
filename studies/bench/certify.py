"""Benchmark of the whole-estimate certificate's dual check (``calibrate --certify se3``).

Target (issue 18): the dual check at most 50 ms at n = 120. Each case simulates the paper's
data (section 3.1, Table 2 noise times ``--noise``, 30 hand-eye measurements), takes the truth as
the estimate (weights from the simulation's noise model) and times
:func:`relax.sdp.se3_relax.certify_se3` with the redundant set (weights, polish, multipliers,
search, bound: the whole call) after one warm-up call that builds the constraint set. The clock
is the process's CPU time with one BLAS thread, so other load on a shared machine inflates it
less than wall time. Printed per (n, noise): median, minimum and maximum CPU ms over the data
sets, their search evaluations and how many were certified.

Run as ``python -m studies.bench.certify [--sizes 30,60,120] [--noise 1,10] [--sets 10]``.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # single-core figures by definition, before numpy is imported

import argparse  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402


def _cases(n, scale, sets):
    from relax.estimate import Estimate

    from ..simulate import TABLE2, noise_model, simulate

    noise = TABLE2.scaled(scale)
    for k in range(sets):
        sim = simulate(n, 30, noise, np.random.default_rng(1000 * k + n))
        yield sim.data, Estimate(*sim.truth, method="truth"), noise_model(noise)


def measure(n, scale, sets, constraints="redundant"):
    """CPU seconds, evaluations and ``tight`` of ``certify_se3`` on ``sets`` data sets.

    Returns
    -------
    times : ndarray, shape (sets,)
    evaluations : ndarray, shape (sets,)
    tight : ndarray of bool, shape (sets,)
    """
    from relax.sdp.se3_relax import certify_se3

    times, evals, tight = [], [], []
    for data, est, noise in _cases(n, scale, sets):
        t0 = time.process_time()
        c = certify_se3(data, est, noise=noise, constraints=constraints)
        times.append(time.process_time() - t0)
        evals.append(c["evaluations"])
        tight.append(c["tight"])
    return np.array(times), np.array(evals), np.array(tight)


def _floats(text):
    return [float(x) for x in text.split(",") if x]


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m studies.bench.certify")
    parser.add_argument("--sizes", default="30,60,120", help="comma-separated n")
    parser.add_argument("--noise", default="1,10", help="Table 2 noise multiples")
    parser.add_argument("--sets", type=int, default=10, help="data sets per cell")
    args = parser.parse_args(argv)
    if args.sets < 1:
        parser.error(f"argument --sets: expected a positive integer, got {args.sets}")
    warnings.simplefilter("ignore")  # uncertified cases are rows of the table, not warnings
    measure(30, 1.0, 1)  # warm-up: builds and caches the constraint set
    print(f"{'n':>5} {'noise':>6} {'median ms':>10} {'min':>7} {'max':>7} {'evals':>9} tight")
    for n in (int(x) for x in _floats(args.sizes)):
        for scale in _floats(args.noise):
            t, e, ok = measure(n, scale, args.sets)
            ms = 1e3 * t
            print(
                f"{n:5d} {scale:6g} {np.median(ms):10.1f} {ms.min():7.1f} {ms.max():7.1f} "
                f"{int(e.min()):>4d}-{int(e.max()):<4d} {int(ok.sum())}/{ok.size}"
            )


if __name__ == "__main__":
    main()
