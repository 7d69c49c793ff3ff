"""``noise``: every method against the noise level, with the Cramér–Rao bound drawn in.

Scenario ``paper31-gaussian`` (two Puma560, the paper's truths, Gaussian noise
on A, B and C whose standard deviations are the Table 2 levels times the
noise factor), n = 40 joint measurements. The pseudo-method ``crb`` gives the
bound of each trial's design (:func:`uncertainty.laplace.cramer_rao_bound`,
summarised by :func:`uncertainty.laplace.summarize_covariance`); the figure
compares each method's root-mean-square error of X, Y, Z over trials with the
square root of the mean bound.

The same comparison runs on Wu et al. (2016)'s simulation at its three noise
levels (scenario ``wu2016``, n = 30), with the bound of Gaussian noise of the
same covariance (Wu's noise is uniform in angle and length, so that line is a
reference, not a bound); its tables are in the subfolder ``wu2016``. Two
bounds are drawn: for the joint measurements (which ``+two-stage`` and
``+frobenius`` use) and for the joint and hand-eye measurements together (which
``+ml`` uses, ``CalibrationData.measurements``; initializers with a Z0 step see
the hand-eye group too, so they can fall below the first).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..runner import Study, run_study
from . import _plots
from ._trials import applicable, method_trial, methods

NAME = "noise"
HELP = "every method against noise level (Table 2 x 0.25..8, Gaussian), with the Cramér-Rao bound"

FULL = {
    "levels": (0.25, 0.5, 1.0, 2.0, 4.0, 8.0),
    "trials": 10,
    "objectives": ("ml", "two-stage", "frobenius"),
    "n": 40,
}
QUICK = {"levels": (0.5, 2.0), "trials": 3, "objectives": ("ml",), "n": 30}
WU_LEVELS = ("small", "medium", "big")
_BOUNDS = {
    "crb": dict(color="k", lw=3, ls="-", alpha=0.5, label="Cramér–Rao bound, joint measurements"),
    "crb-all": dict(
        color="k", lw=1.5, ls="--", alpha=0.7, label="Cramér–Rao bound, joint + hand-eye"
    ),
}


def study(quick=False, seed=0):
    """The study, and the initializers left out because the scenario lacks data they need."""
    cfg = QUICK if quick else FULL
    ms, skipped = applicable(methods(cfg["objectives"]), "paper31-gaussian")
    return Study(
        NAME,
        method_trial,
        scenarios=("paper31-gaussian",),
        methods=ms + ("crb", "crb-all"),
        sizes=(cfg["n"],),
        noise_levels=cfg["levels"],
        trials=cfg["trials"],
        seed=seed,
    ), skipped


def study_wu(quick=False, seed=0):
    """Wu et al.'s simulation at its three noise levels, and the initializers left out."""
    cfg = QUICK if quick else FULL
    ms, skipped = applicable(methods(cfg["objectives"]), "wu2016", noise="small")
    return Study(
        f"{NAME}-wu2016",
        method_trial,
        scenarios=("wu2016",),
        methods=ms + ("crb", "crb-all"),
        sizes=(30,),
        noise_levels=WU_LEVELS,
        trials=cfg["trials"],
        seed=seed,
    ), skipped


def rms_table(df):
    """Root-mean-square error over trials of each unknown's rotation and translation.

    One row per method and noise level.

    For ``crb`` the same statistic of the bound: the square root of the mean of
    the per-trial bound on the mean squared error.
    """
    ok = df[df["ok"]]
    cols = [f"{k}_{p}" for k in "XYZ" for p in ("rot_deg", "trans_mm")]
    return (
        ok.groupby(["method", "noise"])[cols]
        .agg(lambda v: float(np.sqrt(np.mean(np.square(v)))))
        .reset_index()
    )


def plot(
    table,
    out,
    quick,
    name="noise.png",
    xlabel="noise level (× Table 2, Gaussian)",
    categorical=False,
    title="Section 3.1 simulation, Gaussian noise, n = 40 (quick: 30); +ml uses the joint and "
    "hand-eye measurements, +two-stage and +frobenius the joint ones",
):
    plt = _plots.pyplot()
    if categorical:  # named levels (Wu et al.'s): plot them in their order, evenly spaced
        order = {v: k for k, v in enumerate(WU_LEVELS)}
        table = table.assign(noise=table["noise"].map(order)).sort_values("noise")
    fig, axes = plt.subplots(2, 3, figsize=(15, 8), sharex=True)
    for j, k in enumerate("XYZ"):
        for i, (part, unit) in enumerate((("rot_deg", "deg"), ("trans_mm", "mm"))):
            ax = axes[i, j]
            for method, g in table.groupby("method"):
                style = (
                    _BOUNDS[method]
                    if method in _BOUNDS
                    else {"label": method, **_plots.method_style(method)}
                )
                ax.plot(g["noise"], g[f"{k}_{part}"], marker="o", ms=3, **style)
            ax.set_yscale("log")
            if categorical:
                ax.set_xticks(range(len(WU_LEVELS)), WU_LEVELS)
            else:
                ax.set_xscale("log")
                _plots.log_ticks(ax, sorted(table["noise"].unique()))
            ax.grid(alpha=0.3)
            ax.set_title(
                f"{k} {'rotation' if part == 'rot_deg' else 'translation'} RMS error ({unit})"
            )
    for ax in axes[1]:
        ax.set_xlabel(xlabel)
    axes[0, 2].legend(fontsize=7, ncol=2)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    return str(_plots.save(fig, Path(out) / name, _plots.study_command(NAME, quick)))


def run(out, quick=False, seed=0, jobs=1, scheduler=None, progress=True):
    out = Path(out)
    st, skipped = study(quick, seed)
    df = run_study(st, out, jobs=jobs, scheduler=scheduler, progress=progress)
    table = rms_table(df)
    table.to_csv(out / "rms.csv", index=False)
    fig = plot(table, out, quick)
    st_wu, skipped_wu = study_wu(quick, seed)
    df_wu = run_study(st_wu, out / "wu2016", jobs=jobs, scheduler=scheduler, progress=progress)
    table_wu = rms_table(df_wu)
    table_wu.to_csv(out / "wu2016" / "rms.csv", index=False)
    fig_wu = plot(
        table_wu,
        out,
        quick,
        name="noise_wu2016.png",
        categorical=True,
        xlabel="Wu et al. 2016 noise level",
        title="Wu et al. 2016 simulation, n = 30; bounds: Gaussian "
        "noise of the same covariance (a reference, not a bound for Wu's uniform noise)",
    )
    crb = table[table["method"] == "crb"].set_index("noise")
    ratio = {}
    for method, g in table[~table["method"].isin(list(_BOUNDS))].groupby("method"):
        g = g.set_index("noise")
        r = (
            g[["X_rot_deg", "Y_rot_deg", "Z_rot_deg"]]
            / crb[["X_rot_deg", "Y_rot_deg", "Z_rot_deg"]]
        ) ** 2
        ratio[method] = round(float(r.to_numpy().mean()), 3)
    return {
        "tasks": int(len(df)),
        "failed": int((~df["ok"]).sum()),
        "not applicable": skipped,
        "figures": [fig, fig_wu],
        "table": str(out / "table.csv"),
        "mean MSE/CRB of the rotations, over levels": ratio,
    }
