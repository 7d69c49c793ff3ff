"""Interactive speed: the default ``calibrate(data)`` against its targets and the C++ peer.

Run as ``python -m studies.bench.calibrate`` (or ``axbycz bench``, which prints this table first).
The clock is the process's CPU time with one BLAS thread (:func:`studies.bench.methods.cpu_time`'s
conventions: median and minimum over repeated calls); every call gets a fresh copy of the data,
so nothing formed for one data set (the measurement rows, the residual kernel) is reused by the
next. The targets are issue 24's; the peer figure is LibC3P's C++ PEM, one run, from
``studies/PEERS.md`` (3.7 ms at n = 40 with 1 m translations, 7.7 ms with 0.3 m; recorded there,
not re-run here).
"""

from __future__ import annotations

import argparse
import time

from .methods import cpu_time  # noqa: F401  (first: one BLAS thread before numpy is loaded)

import numpy as np  # noqa: E402  (isort: skip)

#: LibC3P's C++ PEM, one run, median ms (studies/PEERS.md, "PEM on noisy draws", n = 40).
PEER = "LibC3P PEM (C++, 1 run, n = 40): 3.7-7.7 ms"


def cases(quick=False):
    """``(label, data factory, target seconds)`` of the benchmark.

    The simulated sets are the paper's (:func:`studies.simulate.simulate`, Table 2 noise, seed 0),
    with their hand-eye group of 30 or without it; the NAO halves are ``load_nao().split(0.5,
    rng=0)[0]`` (149 joint rows, its hand-eye groups) and the same rows without the groups.
    """
    from relax.data import CalibrationData
    from relax.io import load_nao

    from ..simulate import simulate

    def joint_only(d):
        return CalibrationData(d.A, d.B, d.C, name=d.name)

    sim40, sim120 = (simulate(n=n, m=30, rng=0).data for n in (40, 120))
    half = load_nao().split(0.5, rng=0)[0]
    out = [
        ("n = 40, hand-eye group", sim40, None),
        ("n = 120, hand-eye group", sim120, 0.005),
        ("n = 120, joint only", joint_only(sim120), 0.008),
        ("NAO half, hand-eye groups", half, 0.015),
        ("NAO half, joint only", joint_only(half), 0.015),
    ]
    if not quick:
        out.append(("n = 10^4, hand-eye group", simulate(n=10_000, m=30, rng=0).data, 0.3))
    return out


def fresh(data):
    """A copy of ``data`` with new arrays (so no cache keyed on them carries over)."""
    from dataclasses import fields

    from relax.data import CalibrationData

    values = {f.name: getattr(data, f.name) for f in fields(data)}
    return CalibrationData(
        **{k: v.copy() if isinstance(v, np.ndarray) else v for k, v in values.items()}
    )


def time_calibrate(data, reps):
    """Median and minimum CPU seconds of ``calibrate(data)`` over ``reps`` fresh copies."""
    import warnings

    from relax.calibrate import calibrate

    times = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # NAO's degeneracy warning: the timing is the point here
        calibrate(fresh(data))  # warm-up (imports, the lift's constant data)
        for _ in range(reps):
            d = fresh(data)
            t0 = time.process_time()
            calibrate(d)
            times.append(time.process_time() - t0)
    return float(np.median(times)), float(np.min(times))


def run(quick=False):
    """Rows ``(label, (median, min) seconds, target seconds or None)``."""
    rows = []
    for label, data, target in cases(quick):
        reps = 3 if data.n > 1000 else (3 if quick else 11)
        rows.append((label, time_calibrate(data, reps), target))
    return rows


def format_rows(rows):
    lines = [
        "default calibrate(data): ms CPU, one BLAS thread, median (minimum); " + PEER,
        f"{'data':28s} {'ms':>18s} {'target ms':>10s}  met",
    ]
    for label, (med, low), target in rows:
        cell = f"{1e3 * med:.1f} ({1e3 * low:.1f})"
        tcell = "-" if target is None else f"{1e3 * target:g}"
        met = "" if target is None else ("yes" if med <= target else "no")
        lines.append(f"{label:28s} {cell:>18s} {tcell:>10s}  {met}")
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(
        prog="python -m studies.bench.calibrate", description=__doc__.splitlines()[0]
    )
    p.add_argument("--quick", action="store_true", help="fewer repetitions, no n = 10^4")
    args = p.parse_args(argv)
    print(format_rows(run(quick=args.quick)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
