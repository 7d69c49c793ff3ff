"""The refiner timing table of ``docs/noise-model.md``: ``python -m studies.bench.refine``.

CPU time with one BLAS thread, minimum of 9 runs (4 at n = 1000), both solvers, noise estimated
or given, on the efficiency study's fixed Puma designs (B-only data: 0.2 deg, 0.5 mm; A, B, C data:
the Table 2 levels as standard deviations), from a start 0.5 deg and 5 mm per axis off the truth.
"""

from __future__ import annotations

from functools import partial

from .methods import cpu_time  # first: it sets one BLAS thread before numpy is loaded

import numpy as np  # noqa: E402  (isort: skip)


def _start_near(truth, rng):
    from relax.estimate import Estimate
    from relax.se3 import exp_se3
    from relax.units import deg_to_rad

    xi = np.zeros((3, 6))
    xi[:, :3] = deg_to_rad(0.5) * rng.choice([-1, 1], (3, 3))
    xi[:, 3:] = 0.005 * rng.choice([-1, 1], (3, 3))
    return Estimate(*(T @ exp_se3(x) for T, x in zip(truth, xi)), method="near")


def main(sizes=(30, 120, 1000)):
    from relax.refiner import refine

    from ..simulate import ABC, B_ONLY, fixed_design, noise_model, noisy_data

    print("| n | data | noise | manifold | evaluations | scipy (MINPACK) | evaluations |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for n in sizes:
        sim = fixed_design(n)
        for label, nz, estimated in (("B only", B_ONLY, "B"), ("A, B, C", ABC, "ABC")):
            rng = np.random.default_rng(n)
            d = noisy_data(sim, nz, rng)
            start = _start_near(sim.truth, rng)
            for name, kw in (
                (f"estimated (auto → {estimated})", {}),
                ("given", {"noise": noise_model(nz)}),
            ):
                cells = []
                for solver in ("manifold", "scipy"):
                    reps = 4 if n >= 1000 else 9
                    t = cpu_time(
                        partial(refine, d, start, solver=solver, **kw), min_reps=reps, max_reps=reps
                    )[1]
                    nfev = refine(d, start, solver=solver, **kw).diagnostics["nfev"]
                    cells += [f"{1e3 * t:.3g} ms", str(nfev)]
                print(f"| {n} | {label} | {name} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
