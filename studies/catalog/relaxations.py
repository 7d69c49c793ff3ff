"""``relaxations``: a tightness laboratory over lifts x constraint sets, through the cvxpy forms.

Data: the section 3.1 simulation (two Puma560, the printed X, Y, Z, 30 hand-eye measurements)
with the paper's Table 2 noise times 1, 10, 30, for n = 10, 20, 30, 60, 120.

Per trial (one data set) and per relaxation (:func:`relax.sdp.formulate`):

- ``joint`` (quaternion-tensor lift, 64 x 64; its only set: the default one is already the
  complete one, see :mod:`relax.sdp.formulate`);
- ``conditional/default`` and ``conditional/redundant`` (Shor lift in ``[h; vec R_X; vec R_Y]``
  given the true R_Z, 41 or 41 + 18 constraints);
- ``se3/default``, ``se3/redundant``, ``se3/learned`` (the full-SE(3) surrogate's 145-entry lift,
  :mod:`relax.sdp.se3_relax`), weighted by the trial's noise model (A, B and C: lever arms
  included); ``se3/redundant`` is the certificate of ``calibrate --certify se3``.

Two questions each:

- **dual check** (cheap): the estimate at hand is the truth, polished to the nearest local
  optimum of the problem; multipliers of stationarity and one eigenvalue check
  (``Formulation.certify``; for se3 the multipliers are searched over the stationarity space,
  at most :data:`SEARCH` eigendecompositions). ``check_tight``: its relative gap at most
  :data:`TOL_CHECK`.
- **full solve**: the cvxpy problem (SCS for ``joint``, Clarabel for ``conditional``).
  ``cost_tight``: the rounded solution's cost minus the solver's bound, relative, at most
  :data:`TOL_FULL` (the solvers' own accuracy); ``rank_tight``: the second eigenvalue of the
  solved moment matrix at most :data:`RANK_TOL` times the first. The se3 SDP is not solved here:
  through cvxpy/SCS it took about 180 s at n = 10 (measured with an earlier, larger redundant set;
  the set has 3049 redundant rows now), beyond this grid's budget.

The certificate takes every row of A X B = Y C Z, the paired hand-eye rows too, as the ML
refiner now does: a re-run's se3 rows have 30 more rows per data set than the run below.

Outputs: ``table.csv`` (one row per trial and relaxation), ``summary.csv`` and
``relaxations.png``.

Result (full run, seed 0, one job on the 2 shared cores: 50 trials per cell for every variant,
750 data sets each; the certificate's first 750 and the other variants' first 20 trials at load
3-8, 1125 s of worker time, the other variants' trials 20-49 resumed at load 2-4, 819 s):

- ``se3/redundant`` (the certificate): tight (relative gap <= 1e-6) in 750/750, 50/50 in every
  cell, n = 10 included (the former search, smooth stages only, certified 0/60 there and 0/20
  at n = 20, 30x). Certified gaps -7e-12 to 1.3e-7 (this run's gap had the former floored
  denominator; ``check_gap`` is now the gap over the cost, the rounding apart). Median search
  evaluations 5-6 at 1x for n >= 20, 91-157 at n = 10. Median wall time of the check (load
  3-8): 43 ms at n = 120, 1x
  (70 at 10x, 81 at 30x), 0.44-0.88 s at n = 10. The certified optimum's distance from the
  truth (the estimate here) at n = 120, 1x: median 0.048 deg and 0.21 mm. The optimal cost is
  1.8-7.4 per measurement.
- ``se3/default`` 0/750 and ``se3/learned`` 0/750: the 169 default rows and the learned set
  leave the certificate matrix indefinite at every n and noise.
- ``joint``: the dual check certifies 750/750, cost-tight in 0.93 of the 1x sets (0.80-1 per
  cell; rank one: solver accuracy on the small optimal cost). ``conditional``: dual check
  724/750 (default; 0.78-0.88 at n = 10, 1 from n = 20) and 577/750 (redundant; 0.06-0.24 at
  n = 10, 1 from n = 60), cost-tight 0.76-1 and 0.90-1.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import numpy as np

from ..runner import Study, run_study
from . import _plots

NAME = "relaxations"
HELP = "tightness laboratory: lifts x constraint sets (cvxpy forms) vs n and noise; dual check"

FULL = {"sizes": (10, 20, 30, 60, 120), "noise": (1.0, 10.0, 30.0), "trials": 50}
QUICK = {"sizes": (10, 30), "noise": (1.0, 30.0), "trials": 1}
#: Trials of each cell that run every relaxation; the certificate (se3/redundant) runs on all.
ALL_RELAXATIONS_TRIALS = 50
#: The whole-estimate certificate: the others are the laboratory's comparisons.
CERTIFICATE = ("se3", "redundant")
#: Eigendecompositions of the multiplier search per se3 row (``certify_se3``'s default is 600;
#: the sets that never certify would otherwise spend 5 s each).
SEARCH = {"redundant": 600, "default": 100, "learned": 100}
HAND_EYE = 30
#: Relative gap of the cheap dual check accepted as tight (the issue's goal).
TOL_CHECK = 1e-6
#: Relative gap of a full solve accepted as cost-tight (first-order solvers reach about 1e-7).
TOL_FULL = 1e-5
#: Eigenvalue ratio lambda_2 / lambda_1 of the moment matrix accepted as rank one.
RANK_TOL = 1e-6
RELAXATIONS = (
    ("joint", "default"),
    ("conditional", "default"),
    ("conditional", "redundant"),
    ("se3", "default"),
    ("se3", "redundant"),
    ("se3", "learned"),
)
SCS = {"eps": 1e-9, "max_iters": 50000}
CLARABEL = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}


def _rank_ratio(M):
    ev = np.linalg.eigvalsh(0.5 * (M + M.T))
    return float(max(ev[-2], 0.0) / ev[-1])


def _relative(cost, bound, n):
    from relax.sdp.certificate import COST_FLOOR

    return float((cost - bound) / max(cost, COST_FLOOR * n))


def _full_joint(f, d):
    from relax.sdp.lift import rotation_cost

    sol = f.solve(solver="SCS", **SCS)
    cost = rotation_cost(d.A, d.B, d.C, *f.round())
    return sol, cost


def _full_conditional(f, d):
    from relax.sdp.conditional import cost_matrix_19, stack

    sol = f.solve(solver="CLARABEL", **CLARABEL)
    v = stack(*f.round())
    return sol, d.n * float(v @ cost_matrix_19(f.Kmat, d.n) @ v)


def _row(relaxation, constraints, f, d, estimate, noise):
    row = {"method": f"{relaxation}/{constraints}", "relaxation": relaxation, "set": constraints}
    t0 = time.perf_counter()
    if relaxation == "se3":
        from relax.sdp.se3_relax import certify_se3

        c = certify_se3(
            d,
            estimate,
            noise=noise,
            constraints=constraints,
            max_evaluations=SEARCH[constraints],
        )
        row.update(check_gap=c["relative_gap"], check_tight=c["tight"], check_time_s=c["time_s"])
        row.update(
            cost_per_measurement=c["cost"] * c["weight_scale"] ** 2 / d.n,  # chi-square units
            reduced_eigenvalue=c["reduced_eigenvalue"],
            evaluations=c["evaluations"],
            constraint_rows=c["constraint_rows"],
            distance_deg=c["distance_deg"],
            distance_mm=c["distance_mm"],
        )
        return row
    c = f.certify(estimate, tol=TOL_CHECK)
    row.update(
        check_gap=c["gap_relative"],
        check_tight=bool(c["gap_relative"] <= TOL_CHECK),
        check_time_s=time.perf_counter() - t0,
    )
    t1 = time.perf_counter()
    sol, cost = (_full_joint if relaxation == "joint" else _full_conditional)(f, d)
    gap = _relative(cost, sol["bound"], d.n)
    ratio = _rank_ratio(f.moment_matrix())
    row.update(
        full_status=sol["status"],
        full_gap=gap,
        cost_tight=bool(abs(gap) <= TOL_FULL),
        rank_ratio=ratio,
        rank_tight=bool(ratio <= RANK_TOL),
        full_time_s=time.perf_counter() - t1,
    )
    return row


def trial(config, rng):
    """One data set, every relaxation of :data:`RELAXATIONS` (rows per relaxation)."""
    from relax.estimate import Estimate
    from relax.sdp import formulate

    from ..simulate import TABLE2, noise_model, simulate

    noise = TABLE2.scaled(float(config["noise"]))
    sim = simulate(int(config["size"]), HAND_EYE, noise, rng)
    d = sim.data
    truth = Estimate(*sim.truth, method="truth")
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # uncertified runs are rows of the table
        every = int(config["trial"]) < ALL_RELAXATIONS_TRIALS
        for relaxation, constraints in RELAXATIONS:
            if not every and (relaxation, constraints) != CERTIFICATE:
                continue
            f = None
            if relaxation == "joint":
                f = formulate(d, "joint")
            elif relaxation == "conditional":
                f = formulate(d, "conditional", constraints=constraints, Z=sim.truth[2])
            rows.append(_row(relaxation, constraints, f, d, truth, noise_model(noise)))
    return rows


def study(quick=False, seed=0):
    cfg = QUICK if quick else FULL
    return Study(
        NAME,
        trial,
        scenarios=("paper31",),
        methods=("all",),
        sizes=cfg["sizes"],
        noise_levels=cfg["noise"],
        trials=cfg["trials"],
        seed=seed,
    )


def _fraction(g, col):
    if col not in g or g[col].isna().all():
        return float("nan")
    return float(g[col].dropna().astype(bool).mean())


def summarize(df):
    """Fractions tight (check, cost, rank), median gaps and times per relaxation, n and noise."""
    import pandas as pd

    out = []
    for (method, size, noise), g in df.groupby(["method", "size", "noise"], sort=True):
        row = {"method": method, "size": size, "noise": noise, "trials": len(g)}
        row["check_tight"] = _fraction(g, "check_tight")
        row["cost_tight"] = _fraction(g, "cost_tight")
        row["rank_tight"] = _fraction(g, "rank_tight")
        row["median_check_gap"] = float(np.nanmedian(g["check_gap"].astype(float)))
        gaps = g["full_gap"].astype(float) if "full_gap" in g else pd.Series([np.nan])
        row["median_full_gap"] = float(np.nanmedian(gaps)) if gaps.notna().any() else np.nan
        row["median_check_ms"] = 1e3 * float(g["check_time_s"].median())
        full = g["full_time_s"].astype(float) if "full_time_s" in g else pd.Series([np.nan])
        row["median_full_ms"] = 1e3 * float(full.median()) if full.notna().any() else np.nan
        out.append(row)
    return pd.DataFrame(out)


def plot(summary, out, quick):
    plt = _plots.pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    for (method, noise), g in summary.groupby(["method", "noise"]):
        ls = {1.0: "-", 10.0: "--", 30.0: ":"}.get(float(noise), "-.")
        axes[0].plot(g["size"], g["check_tight"], marker="o", ls=ls, label=f"{method} {noise:g}x")
        if g["cost_tight"].notna().any():
            axes[1].plot(
                g["size"], g["cost_tight"], marker="o", ls=ls, label=f"{method} {noise:g}x"
            )
    axes[0].set_title(f"dual check tight (rel. gap <= {TOL_CHECK:g})")
    axes[1].set_title(f"full solve cost-tight (rel. gap <= {TOL_FULL:g})")
    for ax in axes[:2]:
        ax.set_ylim(-0.05, 1.05)
        ax.set_ylabel("fraction of trials")
    for method, g in summary.groupby("method"):
        t = g.groupby("size")[["median_check_ms", "median_full_ms"]].median()
        axes[2].plot(t.index, t["median_check_ms"], marker="o", label=f"{method} check")
        if t["median_full_ms"].notna().any():
            axes[2].plot(t.index, t["median_full_ms"], marker="s", ls="--", label=f"{method} full")
    axes[2].set_yscale("log")
    axes[2].set_ylabel("median time (ms)")
    axes[2].set_title("time of the dual check and of the full solve")
    for ax in axes:
        ax.set_xlabel("n (joint measurements)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    fig.suptitle("Relaxation laboratory: lifts x constraint sets (section 3.1 simulation)")
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return str(_plots.save(fig, Path(out) / "relaxations.png", _plots.study_command(NAME, quick)))


def run(out, quick=False, seed=0, jobs=1, scheduler=None, progress=True):
    out = Path(out)
    df = run_study(study(quick, seed), out, jobs=jobs, scheduler=scheduler, progress=progress)
    summary = summarize(df)
    summary.to_csv(out / "summary.csv", index=False)
    fig = plot(summary, out, quick)
    by = summary.groupby("method")
    return {
        "tasks": int(df[["size", "noise", "trial"]].drop_duplicates().shape[0]),
        "figures": [fig],
        "table": str(out / "summary.csv"),
        "fraction check tight": {m: round(float(g["check_tight"].mean()), 3) for m, g in by},
        "fraction cost tight": {
            m: round(float(g["cost_tight"].mean()), 3)
            for m, g in by
            if g["cost_tight"].notna().any()
        },
    }


def page_table(out):
    """Markdown for the results page: fractions and medians per relaxation and noise (all n)."""
    import pandas as pd

    s = pd.read_csv(Path(out) / "summary.csv")
    cols = ["check_tight", "cost_tight", "rank_tight", "median_check_ms", "median_full_ms"]
    g = s.groupby(["method", "noise"])[cols].mean().reset_index()
    gaps = s.groupby(["method", "noise"])[["median_check_gap", "median_full_gap"]].median()
    g = g.merge(gaps.reset_index(), on=["method", "noise"])
    at120 = s[s["size"] == s["size"].max()].groupby("method")["median_check_ms"].median()
    lines = ["| " + " | ".join(g.columns) + " |", "|" + "---|" * len(g.columns)]
    lines += [
        "| " + " | ".join(f"{v:.3g}" if isinstance(v, float) else str(v) for v in r) + " |"
        for r in g.itertuples(index=False)
    ]
    timing = ", ".join(f"`{m}` {v:.1f} ms" for m, v in at120.items())
    return (
        "Fraction tight (mean over n of each cell's fraction; nan: not run) and medians, per "
        "relaxation and noise (the full grid per n: `summary.csv`):\n\n"
        + "\n".join(lines)
        + f"\n\nMedian time of the dual check at n = {int(s['size'].max())}: {timing}."
        + "\n\n"
        + _certificate_table(s)
    )


def _certificate_table(s):
    """Markdown: the certificate's (se3/redundant) tight count per n and noise."""
    c = s[s["method"] == "/".join(CERTIFICATE)]
    if c.empty:
        return ""
    noises = sorted(c["noise"].unique())
    lines = [
        "| n | " + " | ".join(f"{v:g}x" for v in noises) + " |",
        "|---" * (1 + len(noises)) + "|",
    ]
    for size, g in c.groupby("size"):
        cells = []
        for v in noises:
            r = g[g["noise"] == v]
            cells.append(
                f"{round(float(r['check_tight'].iloc[0]) * int(r['trials'].iloc[0]))}/"
                f"{int(r['trials'].iloc[0])}"
                if len(r)
                else "-"
            )
        lines.append(f"| {int(size)} | " + " | ".join(cells) + " |")
    return (
        "The whole-estimate certificate (`se3/redundant`, `calibrate --certify se3`): data sets "
        "certified tight (relative gap <= 1e-6) per n and noise:\n\n" + "\n".join(lines)
    )
