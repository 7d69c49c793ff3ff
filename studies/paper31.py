"""The paper's section 3.1 study: errors against training size, closed form and refined (Figure 2).

Each trial simulates the paper's set-up (two Puma560, 30 hand-eye and 120
joint measurements with Table 2 noise), calibrates on the first n joint
measurements for n = 10, 20, ..., 120, and evaluates on 100 fresh, noise-free
configurations: ``B_cal = (A X)^-1 Y C Z`` against ``B_true`` as ZYX Euler
angle and xyz translation differences (eqs. 26–27), so that the figures show
the calibration's error, not the test measurements' noise.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from relax.calibrate import calibrate
from relax.metrics import b_errors, pose_errors
from relax.refiner import refine
from relax.units import m_to_mm, rad_to_deg

from .simulate import TABLE2, Noise, simulate

__all__ = [
    "SIZES",
    "COMPONENTS",
    "trial",
    "run",
    "summarize",
    "write_csv",
    "format_table",
    "plot_figure2",
]

SIZES = tuple(range(10, 121, 10))
COMPONENTS = ("alpha_deg", "beta_deg", "gamma_deg", "x_mm", "y_mm", "z_mm")
_TEST_SEED_OFFSET = 1_000_003


def trial(seed, sizes=SIZES, init="dq", objective="ml", noise=TABLE2, n_test=100):
    """One trial: rows (dicts) for every size, for the closed form and the refined estimate."""
    sim = simulate(n=max(sizes), m=30, noise=noise, rng=seed)
    test = simulate(n=n_test, m=0, noise=Noise(), rng=seed + _TEST_SEED_OFFSET)
    rows = []
    for n in sizes:
        data = sim.data.subset(np.arange(n))
        e0 = calibrate(data, init=init, refine=False)
        e1 = refine(data, e0, objective=objective)
        for est in (e0, e1):
            err = b_errors(test.data.A, test.data.B, test.data.C, *est.transforms)
            mean_abs = np.r_[
                rad_to_deg(np.abs(err["euler"]).mean(0)),
                m_to_mm(np.abs(err["translation"]).mean(0)),
            ]
            pe = pose_errors(est, sim.truth)
            row = {"seed": seed, "n": n, "method": est.method, "time_ms": 1e3 * est.wall_time}
            row.update(dict(zip(COMPONENTS, mean_abs)))
            for k in "XYZ":
                row[f"{k}_rot_deg"] = float(rad_to_deg(pe[k][0]))
                row[f"{k}_trans_mm"] = m_to_mm(pe[k][1])
            rows.append(row)
    return rows


def run(trials=20, seed=0, sizes=SIZES, init="dq", objective="ml"):
    """All trials (seeds ``seed, seed+1, ...``); returns the list of rows."""
    rows = []
    for t in range(trials):
        rows += trial(seed + t, sizes, init, objective)
    return rows


def summarize(rows):
    """Median over trials per (method, n) of every numeric column."""
    keys = [k for k in rows[0] if k not in ("seed", "n", "method")]
    out = []
    for method in dict.fromkeys(r["method"] for r in rows):
        for n in sorted({r["n"] for r in rows}):
            sel = [r for r in rows if r["method"] == method and r["n"] == n]
            out.append(
                {
                    "method": method,
                    "n": n,
                    "trials": len(sel),
                    **{k: float(np.median([r[k] for r in sel])) for k in keys},
                }
            )
    return out


def write_csv(rows, path):
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def format_table(summary):
    """A plain-text table: B errors (test-set mean, median over trials) and X, Y, Z errors."""
    lines = [
        f"{'method':>8} {'n':>4} | {'B: a,b,g (deg)':^26} | {'B: x,y,z (mm)':^26} | "
        f"{'X,Y,Z rotation (deg)':^26} | {'X,Y,Z translation (mm)':^26}"
    ]
    for s in summary:
        lines.append(
            f"{s['method']:>8} {s['n']:>4} | {_cells(s, COMPONENTS[:3], '8.4f')} | "
            f"{_cells(s, COMPONENTS[3:], '8.4f')} | "
            f"{_cells(s, ['X_rot_deg', 'Y_rot_deg', 'Z_rot_deg'], '8.4f')} | "
            f"{_cells(s, ['X_trans_mm', 'Y_trans_mm', 'Z_trans_mm'], '8.4f')}"
        )
    return "\n".join(lines)


def _cells(row, keys, fmt):
    """The entries ``keys`` of ``row``, each formatted with ``fmt``, joined by spaces."""
    return " ".join(format(row[k], fmt) for k in keys)


def plot_figure2(rows, path):
    """Box plots of the six B error components against n, closed form and refined.

    In the style of the paper's Figure 2.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = list(dict.fromkeys(r["method"] for r in rows))
    sizes = sorted({r["n"] for r in rows})
    labels = {
        "alpha_deg": "α error (deg)",
        "beta_deg": "β error (deg)",
        "gamma_deg": "γ error (deg)",
        "x_mm": "x error (mm)",
        "y_mm": "y error (mm)",
        "z_mm": "z error (mm)",
    }
    colors = ["#9ecae1", "#de2d26", "#31a354", "#756bb1"]
    fig, axes = plt.subplots(2, 3, figsize=(15, 7.5), sharex=True)
    width = 0.8 / len(methods)
    for ax, comp in zip(axes.ravel(), COMPONENTS):
        for j, method in enumerate(methods):
            data = [[r[comp] for r in rows if r["method"] == method and r["n"] == n] for n in sizes]
            pos = np.arange(len(sizes)) + (j - (len(methods) - 1) / 2) * width
            bp = ax.boxplot(
                data, positions=pos, widths=width * 0.9, patch_artist=True, showfliers=False
            )
            for patch in bp["boxes"]:
                patch.set_facecolor(colors[j % len(colors)])
            ax.plot([], [], "s", color=colors[j % len(colors)], label=method)
        ax.set_xticks(np.arange(len(sizes)), [str(n) for n in sizes])
        ax.set_ylabel(labels[comp])
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("training size n")
    axes[0, 0].legend()
    fig.suptitle(
        "Errors of B_cal = (AX)⁻¹YCZ against B_true on 100 held-out configurations "
        "(two Puma560, Table 2 noise; Qin et al. 2022, Fig. 2)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
