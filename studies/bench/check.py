"""Benchmark: ``axbycz check`` against ``axbycz calibrate`` of the same file (issue 22, item 5).

Targets: ``check`` at most 4x a ``calibrate`` of the same file, ``check --robust`` at most 5x,
n = 10-150. Each row times :func:`relax.quality.check_data` (what ``check`` runs, without file
reading and printing) and :func:`relax.calibrate` with the same options, on simulated data (two
Puma560, Table 2 noise) of three kinds:

- ``joint``: joint measurements only (``init="auto"`` takes the certified ``sdp``);
- ``hand-eye``: the same with 30 hand-eye measurements (``auto`` takes ``dq``);
- ``outliers``: ``joint`` with 30 % of the tracker poses paired with the wrong robot poses, which
  no X, Y, Z fits: ``calibrate`` refuses, and ``check`` also tries ``--robust`` to say whether
  outliers explain it;
- ``nao``, ``nao-exchanged``: the bundled NAO data (298 rows, every size alike; one row is
  enough), as given and with the robots exchanged (:func:`studies.planted.plant`).

The clock is the process's CPU time with one BLAS thread (median of repeated calls after a warm-up,
:func:`studies.bench.methods.cpu_time`), so other load on a shared machine inflates it less than
wall time. Columns: CPU ms of calibrate, check without the repair search (``--no-repair``) and
their ratio; ``check+R``, check as the CLI runs it (with ``axbycz repair``'s hypothesis search,
:func:`relax.diagnostics.rank_hypotheses`) and its ratio to calibrate; ``repair``
(:func:`relax.repair.repair_data`) and its ratio; the same with ``--robust`` (consensus+huber)
for calibrate and check (``--no-robust`` skips them), and check --robust over a plain calibrate.

Run as ``python -m studies.bench.check [--sizes 10,40,120,150] [--kinds joint,hand-eye,outliers]
[--no-robust]``.

Measured on 21 Dec 2026 (the shared 2-core machine, loaded; n = 10, 40, 120, 150): check over
calibrate 2.8, 2.5, 2.2, 1.6 (joint) and 3.3, 2.7, 2.8, 2.5 (hand-eye); check --robust over
calibrate --robust 1.0-1.4 (joint), 1.4-2.1 (hand-eye), i.e. 5.0-8.5x (joint) and 6.0-10.8x
(hand-eye) a plain calibrate; outliers 3.2, 7.1, 9.8, 9.1 (the --robust attempt is most of it).
With the repair search (``check+R``, joint; the same machine, loaded, ``--quick``): 5.9, 14.9,
19.6, 14.3x calibrate and ``repair`` 3.1, 12.6, 15.5, 14.2x before the screen shared inverses and
skipped re-validation; after: 5.2, 11.0, 11.9, 9.5x and 2.1, 6.9, 12.5, 8.6x (hand-eye, n = 10,
40, 120: 4.9, 11.5, 10.7x and 1.6, 8.8, 9.4x, from 11.0, 22.9, 23.9x and 5.2, 17.3, 21.9x).
After the two-tier screen (rotations alone first, :mod:`relax.diagnostics.rotation_screen`), the
same machine and load, ``--no-robust``: check+R 2.5, 3.1, 3.4, 2.0x (joint) and 3.0, 3.4, 3.6,
3.6x (hand-eye), repair 0.8-1.7x, check 1.9-2.4x (before it, in the same session, ``--quick``:
4.8, 12.1, 13.5, 9.4x and 6.3, 13.7, 12.5, 11.4x; repair 2.1-11.7x; check 2.4-3.7x); NAO
(``--quick``) check+R 6.1x, repair 4.2x, nao-exchanged 6.5x and 3.6x; outliers check+R 3.6,
13.0, 15.3, 13.3x (check's ``--robust`` attempt most of it).
Before the change this benchmark came with (issue 22), check_data took 9.5 s CPU on a joint set
of n = 40 against 0.14 s for calibrate: an SDP per consensus subset and per convention.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # single-core figures by definition, before numpy is imported

import argparse  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

KINDS = ("joint", "hand-eye", "outliers", "nao", "nao-exchanged")
SIZES = (10, 40, 120, 150)
ROBUST = "consensus+huber"
#: Fraction of the joint rows re-paired in the ``outliers`` kind.
OUTLIER_FRACTION = 0.3


def data_set(kind, n, seed=0):
    """A data set of ``kind`` (see the module docstring) with ``n`` joint rows (the NAO kinds:
    all of its rows, whatever ``n``)."""
    from relax import CalibrationData

    if kind.startswith("nao"):
        from relax.io import load_nao

        from ..planted import plant

        return plant(load_nao(), "robots exchanged" if kind == "nao-exchanged" else "clean")

    from ..simulate import simulate

    sim = simulate(n, 30 if kind == "hand-eye" else 0, rng=seed)
    d = sim.data
    if kind != "outliers":
        return d
    rng = np.random.default_rng(seed)
    rows = rng.choice(n, max(2, int(OUTLIER_FRACTION * n)), replace=False)
    B = d.B.copy()
    B[rows] = B[np.roll(rows, 1)]
    return CalibrationData(d.A, B, d.C)


def measure(data, quick=False, robust=True):
    """Median CPU seconds on ``data`` of calibrate, check (``--no-repair``), check as the CLI runs
    it (with ``axbycz repair``'s hypothesis search), ``repair`` (the search and the held-still
    tagging, :func:`relax.repair.repair_data`), then calibrate --robust and check --robust (NaN
    when not ``robust``)."""
    from relax import calibrate
    from relax.errors import DegenerateMotionError
    from relax.quality import check_data
    from relax.repair import repair_data

    from ..commands.check import _repair
    from .methods import cpu_time

    def rep():
        try:
            repair_data(data)
        except ValueError:  # fewer than 10 joint rows: check reports it, as here
            pass

    def cal(robust):
        def run():
            try:
                calibrate(data, robust=robust)
            except DegenerateMotionError:
                pass

        return run

    reps = {"min_total": 0.0, "min_reps": 2 if quick else 5}
    out = (
        cpu_time(cal(None), **reps)[0],
        cpu_time(lambda: check_data(data, "auto"), **reps)[0],
        cpu_time(lambda: check_data(data, "auto", repair=_repair), **reps)[0],
        cpu_time(rep, **reps)[0],
    )
    if not robust:
        return out + (float("nan"), float("nan"))
    return out + (
        cpu_time(cal(ROBUST), **reps)[0],
        cpu_time(lambda: check_data(data, "auto", robust=ROBUST), **reps)[0],
    )


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m studies.bench.check")
    parser.add_argument("--sizes", default=",".join(map(str, SIZES)), help="comma-separated n")
    parser.add_argument("--kinds", default=",".join(KINDS), help=f"of {', '.join(KINDS)}")
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")
    parser.add_argument("--no-robust", action="store_true", help="skip the --robust columns")
    args = parser.parse_args(argv)
    kinds = [k for k in args.kinds.split(",") if k]
    unknown = sorted(set(kinds) - set(KINDS))
    if unknown:
        parser.error(f"argument --kinds: expected some of {', '.join(KINDS)}, got {unknown}")
    warnings.simplefilter("ignore")  # refused and uncertified cases are rows, not warnings
    print(
        f"{'kind':>13} {'n':>4} {'calibrate':>10} {'check':>8} {'ratio':>6} "
        f"{'check+R':>8} {'ratio':>6} {'repair':>8} {'ratio':>6} "
        f"{'cal -r':>8} {'check -r':>9} {'ratio':>6} {'/cal':>6}   (CPU ms, one BLAS thread)"
    )
    for kind in kinds:
        sizes = [int(x) for x in args.sizes.split(",") if x]
        for n in sizes[:1] if kind.startswith("nao") else sizes:
            d = data_set(kind, n)
            c, k, kR, rep, cr, kr = (1e3 * t for t in measure(d, args.quick, not args.no_robust))
            print(
                f"{kind:>13} {d.n:4d} {c:10.1f} {k:8.1f} {k / c:6.2f} "
                f"{kR:8.1f} {kR / c:6.2f} {rep:8.1f} {rep / c:6.2f} "
                f"{cr:8.1f} {kr:9.1f} {kr / cr:6.2f} {kr / c:6.2f}"
            )


if __name__ == "__main__":
    main()
