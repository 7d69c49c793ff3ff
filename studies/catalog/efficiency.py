r"""Efficiency: each method's mean squared error against the Cramér–Rao bound.

For every unknown (X, Y, Z) and part (rotation, translation) the study reports

.. math::

    \text{ratio} = \frac{\tfrac1N\sum_k e_k^2}{\tfrac1N\sum_k \operatorname{tr} S_k},

with :math:`e_k` the geodesic rotation angle [rad] or translation error [m]
of trial *k* and :math:`S_k` the matching 3x3 block of the bound
(:func:`uncertainty.laplace.cramer_rao_bound`) of that trial's design: of every
measurement row the ML refiner uses (the joint rows and the paired held-still rows,
``CalibrationData.measurements``; the 30 hand-eye rows of ``fixed-b`` and ``fixed-abc``
included). A ratio of 1 is the best any unbiased estimator can do; ``+two-stage`` and
``+frobenius``, which use the joint rows only, are measured against the same bound.

Scenarios: ``fixed-b`` and ``fixed-abc`` keep one design (the paper's two
Puma560 and printed X, Y, Z; the same A, C in every trial, so that the bound
is one matrix) with Gaussian noise on B only (0.2 deg, 0.5 mm per axis, times
the noise level) or on A, B and C (the Table 2 levels as standard deviations,
times the level). From :mod:`studies.scenarios` (when present) the ones whose
noise is Gaussian are added, each trial with its own design and bound. ``held-b``
(full grid only) is one fixed design of an A-fixed and a C-fixed group of 40 rows
(Ma et al.'s set-up, every row also a joint measurement) with ``fixed-b``'s noise,
where the methods that need a C-fixed group (``fu``, ``prob1``, ``prob3``) run too.

Methods: every registered initializer alone, and followed by the shared
refiner: ``+ml`` (the default: maximum likelihood, noise scales estimated,
``noise="auto"``), ``+ml-known-noise`` (maximum likelihood given the
simulation's noise model), ``+two-stage`` (the paper's section 2.3) and
``+frobenius`` (the unweighted residual of A X B - Y C Z).

Files under ``out``: ``efficiency.csv`` (one row per scenario, variant, size
and noise level: ``<part>_ratio``, ``<part>_ratio_se``, trials, failures,
median time), ``efficiency_trials.csv`` (every trial) and ``efficiency.png``.

References
----------
S. M. Kay, *Fundamentals of Statistical Signal Processing: Estimation
Theory*, Prentice Hall, 1993, chapter 3 (the Cramér–Rao bound).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from pathlib import Path

import numpy as np

from relax.refiner import refine
from relax.registry import get_initializer, initializers
from uncertainty.efficiency import PARTS, bound_parts, ratio_spread, squared_errors
from uncertainty.laplace import cramer_rao_bound

from ..runner import Study, run_study
from ..scenarios import SCENARIOS, draw
from ..simulate import ABC, B_ONLY, Noise, fixed_design, noise_model, noisy_data, perturb
from . import _plots
from ._trials import dual_robot_initializers, seeded_options

NAME = "efficiency"
HELP = "mean squared error of every method against the Cramér-Rao bound, per unknown and part"

__all__ = [
    "PARTS",
    "squared_errors",
    "bound_parts",
    "ratio_spread",
    "trial",
    "summarize",
    "run",
]


_FIXED = {"fixed-b": B_ONLY, "fixed-abc": ABC}
#: ``held-b``: one fixed design of Ma et al.'s held-still groups (an A-fixed and a C-fixed
#: group of ``size / 2`` rows each, both robots Puma560, the paper's X, Y, Z; every row also a
#: joint measurement), B-only noise as ``fixed-b``: the scenario where ``fu`` and ``prob1``,
#: ``prob3`` (which need a C-fixed group) run beside the others.
_HELD = {"held-b": B_ONLY}
#: Suffixes of the rows of one initializer: alone, and refined with each objective;
#: ``+ml-known-noise`` is the ML refinement given the simulation's noise model instead of
#: estimating B's scales.
VARIANTS = ("", "+ml", "+ml-known-noise", "+two-stage", "+frobenius")


# -- one trial (a task of the study runner) -----------------------------------------------------


def _draw(config, rng):
    """(data, truth, bound, noise model) of one trial."""
    name, n, level = config["scenario"], int(config["size"]), float(config["noise"])
    if name in _FIXED:
        sim = fixed_design(n, seed=config.get("design_seed", 0))
        nz = _FIXED[name].scaled(level)
        crb = _fixed_bound(n, config.get("design_seed", 0), name, level)
        return noisy_data(sim, nz, rng), sim.truth, crb, noise_model(nz)
    if name in _HELD:
        sim = _held_design(n, config.get("design_seed", 0))
        nz = _HELD[name].scaled(level)
        crb = _held_bound(n, config.get("design_seed", 0), level)
        return _held_noisy(sim.data, nz, rng), sim.truth, crb, noise_model(nz)
    d = draw(name, n, level, rng)
    # The bound at the measured A, C: they differ from the true ones by the noise (second order).
    return d.data, d.truth, _bound(d.data, d.truth, d.noise), d.noise


def _bound(data, truth, noise):
    """The bound of every measurement row (the joint and the paired held-still rows), as the ML
    refiner uses them (``relax.data.CalibrationData.measurements``)."""
    A, _, C = data.measurements()
    return cramer_rao_bound(A, C, truth, noise)


@functools.lru_cache(maxsize=64)
def _fixed_bound(n, seed, name, level):
    sim = fixed_design(n, seed=seed)
    return _bound(sim.data, sim.truth, noise_model(_FIXED[name].scaled(level)))


@functools.lru_cache(maxsize=8)
def _held_design(n, seed):
    """The noise-free held-still design of ``held-b``: two groups of ``n // 2`` rows."""
    from ..scramble import simulate_held_still

    return simulate_held_still(m=n // 2, groups=1, kinds=("A", "C"), noise=Noise(), rng=[seed, 7])


@functools.lru_cache(maxsize=16)
def _held_bound(n, seed, level):
    sim = _held_design(n, seed)
    return _bound(sim.data, sim.truth, noise_model(_HELD["held-b"].scaled(level)))


def _held_noisy(d, noise, rng):
    """B-only noise on the joint rows, the groups holding the same noisy rows (A group first)."""
    B = perturb(d.B, noise.B, noise.distribution, rng)
    m = len(d.B_he)
    return dataclasses.replace(d, B=B, B_he=B[:m], B_fc=B[m:])


def trial(config, rng) -> list[dict]:
    """Rows for one initializer (``config["method"]``) alone and with each refiner objective."""
    data, truth, crb, model = _draw(config, rng)
    bound = bound_parts(crb)
    spec = get_initializer(config["method"])
    rows = []

    def row(variant, est, seconds, error=None):
        r = {"variant": config["method"] + variant, "time_s": seconds, "failed": error is not None}
        sq = squared_errors(est, truth) if error is None else np.full(6, np.nan)
        for k, part in enumerate(PARTS):
            r[f"{part}_sq"] = float(sq[k])
            r[f"{part}_bound"] = float(bound[k])
        if error is not None:
            r["error"] = error
        rows.append(r)

    if spec.requirements.missing(data, spec.requirements.motion_groups):
        return rows
    t0 = time.perf_counter()
    try:
        est = spec.function(data, **seeded_options(config["method"], rng))
    except (
        ValueError
    ) as exc:  # a method's failure on a draw is a result (a failure rate), not a crash
        for v in VARIANTS:
            row(v, None, 0.0, str(exc))
        return rows
    row("", est, time.perf_counter() - t0)
    for v in VARIANTS[1:]:
        t0 = time.perf_counter()
        ref = (
            refine(data, est, noise=model)
            if v == "+ml-known-noise"
            else refine(data, est, objective=v[1:])
        )
        row(v, ref, time.perf_counter() - t0)
    return rows


def summarize(table):
    """Ratios of mean squared error to mean bound per scenario, variant, size, noise level and part.

    Returns a pandas DataFrame with one row per group: ``trials``, ``failed``,
    ``<part>_ratio`` and ``<part>_ratio_se`` (standard error of the ratio, delta
    method over trials) and the median ``time_s``.
    """
    import pandas as pd

    out = []
    for key, g in table.groupby(["scenario", "variant", "size", "noise"], sort=True):
        ok = g[~g["failed"].astype(bool)]
        r = dict(zip(["scenario", "variant", "size", "noise"], key))
        r["trials"], r["failed"] = len(g), int(g["failed"].astype(bool).sum())
        for part in PARTS:
            e, b = ok[f"{part}_sq"].to_numpy(float), ok[f"{part}_bound"].to_numpy(float)
            if len(e) < 2:
                r[f"{part}_ratio"] = r[f"{part}_ratio_se"] = np.nan
                continue
            ratio = e.mean() / b.mean()
            r[f"{part}_ratio"] = ratio
            r[f"{part}_ratio_se"] = np.std(e - ratio * b, ddof=1) / np.sqrt(len(e)) / b.mean()
        r["time_s"] = float(ok["time_s"].median()) if len(ok) else np.nan
        out.append(r)
    return pd.DataFrame(out)


def _plot(summary, path, command):
    """One row per (scenario, sweep over n or noise), one column per part; the initializers alone
    (dashed) and the refinements of the first of them (solid: they agree from every start)."""
    plt = _plots.pyplot()
    panels = []
    for sc, s in summary.groupby("scenario"):
        at1 = s[s["noise"] == 1.0]
        if at1["size"].nunique() > 1:
            panels.append((sc, "size", at1))
        big = (
            s[s["size"] == s["size"].max()]
            if s["noise"].nunique() == 1
            else s[s["size"] == s[s["noise"] != 1.0]["size"].max()]
        )
        if big["noise"].nunique() > 1:
            panels.append((sc, "noise", big))
        if not panels or panels[-1][0] != sc:
            panels.append((sc, "size", s))
    fig, axes = plt.subplots(len(panels), 6, figsize=(20, 3.3 * len(panels)), squeeze=False)
    for i, (sc, by, s) in enumerate(panels):
        inits = sorted(v for v in s["variant"].unique() if "+" not in v)
        lead = "dq" if "dq" in inits else inits[0]
        lines = [(v, "--") for v in inits] + [
            (lead + v, "-") for v in VARIANTS[1:] if lead + v in set(s["variant"])
        ]
        for j, part in enumerate(PARTS):
            ax = axes[i, j]
            for variant, ls in lines:
                g = s[s["variant"] == variant].sort_values(by)
                ax.errorbar(
                    g[by],
                    g[f"{part}_ratio"],
                    yerr=2 * g[f"{part}_ratio_se"],
                    marker="o",
                    ms=3,
                    ls=ls,
                    capsize=2,
                    label=variant,
                )
            ax.axhline(1.0, color="k", lw=0.8, ls=":")
            ax.set_yscale("log")
            if by == "noise":
                ax.set_xscale("log")
                ticks = sorted(s[by].unique())
                ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
                ax.minorticks_off()
            ax.grid(alpha=0.3)
            ax.set_title(f"{sc}: {part.replace('_', ' ')}", fontsize=9)
            ax.set_xlabel(
                "n (joint measurements)" if by == "size" else "noise level (x base)", fontsize=8
            )
            if j == 0:
                ax.set_ylabel("MSE / Cramér–Rao bound")
        axes[i, -1].legend(fontsize=6, loc="upper right")
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    return str(_plots.save(fig, path, command))


def _scenario_grid(quick):
    """(scenarios, sizes, noise levels, trials) per block of the study."""
    if quick:
        return [(("fixed-b", "fixed-abc"), (40,), (1.0,), 12)]
    blocks = [
        (("fixed-b", "fixed-abc"), (30, 60, 120), (1.0,), 100),
        (("fixed-b", "fixed-abc"), (60,), (0.5, 2.0, 4.0, 8.0), 100),
    ]
    extra = tuple(s for s in ("paper31-gaussian", "experiment32") if s in SCENARIOS)
    if extra:
        blocks.append((extra, (30, 60, 120), (1.0,), 100))
    blocks.append((("held-b",), (80,), (1.0,), 100))
    return blocks


def _merged(summary, out):
    """``summary`` with the rows of ``out/efficiency.csv`` of the cells it did not run kept."""
    import pandas as pd

    old = out / "efficiency.csv"
    if not old.exists():
        return summary
    prev = pd.read_csv(old)
    ran = set(zip(summary["scenario"], summary["variant"].str.partition("+")[0]))
    cell = zip(prev["scenario"], prev["variant"].str.partition("+")[0])
    keep = prev[[c not in ran for c in cell]]
    return pd.concat([keep, summary], ignore_index=True).sort_values(
        ["scenario", "variant", "size", "noise"], ignore_index=True
    )


def run(
    out, quick=False, seed=0, jobs=1, scheduler=None, progress=True, methods=None, scenarios=None
) -> dict:
    """Run the study; write ``efficiency_trials.csv``, ``efficiency.csv``, ``efficiency.png``.

    All three go under ``out``. ``methods`` (initializer names) and ``scenarios`` run only
    those cells of the grid and keep the other rows of an existing ``efficiency.csv`` (each
    cell's seed depends only on the cell, so the table is the one a run of the whole grid
    gives; ``efficiency_trials.csv`` then holds the new trials only).

    Returns a summary: the table's path, the figure's and, per scenario, the
    ratios of each variant at its largest size.
    """
    import pandas as pd

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    merge = methods is not None or scenarios is not None
    methods = tuple(
        sorted(methods if methods is not None else dual_robot_initializers(initializers()))
    )
    tables = []
    for b, (scen, sizes, levels, trials) in enumerate(_scenario_grid(quick)):
        scen = tuple(s for s in scen if scenarios is None or s in scenarios)
        if not scen:
            continue
        study = Study(
            name=f"efficiency-{b}",
            trial=trial,
            scenarios=scen,
            methods=methods,
            sizes=sizes,
            noise_levels=levels,
            trials=trials,
            seed=seed,
            params={"design_seed": seed},
        )
        tables.append(
            run_study(study, out / f"runs-{b}", jobs=jobs, scheduler=scheduler, progress=progress)
        )
    table = pd.concat(tables, ignore_index=True)
    table.to_csv(out / "efficiency_trials.csv", index=False)
    summary = summarize(table)
    if merge:
        summary = _merged(summary, out)
    summary.to_csv(out / "efficiency.csv", index=False)
    shown = summary[
        summary["trials"] > summary["failed"]
    ]  # methods that never ran (missing groups) left out
    fig = _plot(shown, out / "efficiency.png", _plots.study_command(NAME, quick))
    head = {}
    for sc, s in shown.groupby("scenario"):
        s = s[(s["size"] == s["size"].max()) & (s["noise"] == 1.0)]
        head[sc] = {
            v: {p: round(float(g[f"{p}_ratio"].iloc[0]), 3) for p in PARTS}
            for v, g in s.groupby("variant")
        }
    return {
        "tasks": int(len(table)),
        "failed": int(table["failed"].astype(bool).sum()),
        "figures": [fig],
        "table": str(out / "efficiency.csv"),
        "MSE/CRB at the largest n, noise x1": head,
    }
