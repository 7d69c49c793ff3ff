r"""``scramble``: errors against the fraction of scrambled correspondences, correspondence-free
or not.

Reproduces the comparison of Ma et al. (2018, section 6 and their
``main_comparison_disorder.m``): a fraction 0–100 % of the rows of every
held-still group (and of the joint measurements) has its B stream (C in the
B-fixed group) permuted (:func:`studies.scramble.scramble`), and every method
calibrates from what is left:

- ``prob1``, ``prob2`` (:mod:`baselines.ma2018`) and the same followed by
  Ruan's refinement (``+ruan``), from the held-still groups' means and
  covariances only;
- every correspondence-based initializer registered at run time (``dq``,
  ``kron``, ``wu``, ``sdp``, ...) alone, as the source compares closed forms,
  and followed by the shared maximum-likelihood refiner (``+ml``), from the
  joint measurements, which are all the groups' rows concatenated (and the
  A-fixed group as the hand-eye group).

Every percentage of a trial scrambles the same data set (the runner's
``share_sizes``), so the correspondence-free methods' curves are flat by
construction of the methods, not by chance. One task runs one initializer and
reports it raw and refined (``+ruan`` or ``+ml``) from the same estimate.

The grid is the source's (0, 20, ..., 100 %); ``sim`` has 6 trials, ``nao``
one per left-out still pose (3). The SDP initializers take up to about 25 s a
task on the NAO folds, most of the study's time.

Scenarios
---------
``sim``
    Two Puma560 (:func:`studies.scramble.simulate_held_still`): one still pose
    per kind (A, C and B fixed), 50 rows each, Table 2 noise. Errors: the
    rotation [deg] and translation [mm] errors of X, Y, Z against the truth,
    and the median B error of ``B_cal = (A X)^-1 Y C Z`` against the noise-free
    B of 100 fresh all-moving configurations.
``nao``
    The NAO data (:func:`relax.io.load_nao`): trial k leaves still pose k of the
    A-fixed and of the C-fixed group out, calibrates from the other four (they
    are scrambled), and reports the median B error on the left-out rows (not
    scrambled). ``prob2`` needs a B-fixed group, which the NAO data lacks.

References
----------
Q. Ma, Z. Goh, S. Ruan, G. S. Chirikjian, "Probabilistic approaches to the
AXB=YCZ calibration problem in multi-robot systems", Autonomous Robots 42,
2018. https://doi.org/10.1007/s10514-018-9744-8
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from relax.data import CalibrationData
from relax.io import load_nao
from relax.metrics import b_errors, pose_errors
from relax.refiner import refine
from relax.registry import HELD_STILL, get_initializer, initializers
from relax.units import m_to_mm, rad_to_deg

from ..runner import Study, run_study
from ..scramble import scramble, simulate_held_still
from ..simulate import Noise, simulate
from . import _plots
from ._trials import dual_robot_initializers

NAME = "scramble"
HELP = (
    "Ma et al. 2018: errors against the fraction of scrambled correspondences, prob1/prob2 "
    "against the others"
)

#: Correspondence-free initializers (always run, with Ruan's refinement as their second variant).
FREE = ("prob1", "prob2", "prob3")
FULL = {"percent": (0, 20, 40, 60, 80, 100), "trials": 6}
QUICK = {"percent": (0, 50, 100), "trials": 2}
_NAO_FOLDS = 3


def methods() -> tuple:
    """The correspondence-free initializers, then every other registered one (one task each)."""
    return FREE + tuple(
        name for name in dual_robot_initializers(initializers()) if name not in FREE
    )


def _estimates(init, data):
    """``[(variant, Estimate)]``: the initializer raw and refined (Ruan's or the ML refiner)."""
    if init in FREE:
        est = get_initializer(init).function(data, refine_iterative=True)
        return [("", est.initial), ("ruan", est)]
    spec = get_initializer(init)
    missing = spec.requirements.missing(data, spec.requirements.motion_groups)
    if missing:
        raise ValueError(
            f"Initializer {init!r} needs {' and '.join(HELD_STILL[k] for k in missing)}"
        )
    raw = spec.function(data)
    return [("", raw), ("ml", refine(data, raw))]


def nao_fold(data, k):
    """Leave still pose ``k`` of both held-still kinds out.

    Returns (calibration data, held-out (A, B, C)).
    """
    keep_a, keep_c = data.he_group != k, data.fc_group != k
    if keep_a.all() or keep_c.all():
        raise ValueError(
            "Expected `k` to be a still pose of the NAO groups "
            f"{sorted(set(data.he_group))}, got {k!r}"
        )
    he = dict(
        A_he=data.A_he[keep_a],
        B_he=data.B_he[keep_a],
        C_he=data.C_he[keep_a],
        he_group=data.he_group[keep_a],
    )
    fc = dict(
        A_fc=data.A_fc[keep_c],
        B_fc=data.B_fc[keep_c],
        C_fc=data.C_fc[keep_c],
        fc_group=data.fc_group[keep_c],
    )
    joint = [np.concatenate([he[f"{m}_he"], fc[f"{m}_fc"]]) for m in "ABC"]
    train = CalibrationData(*joint, name=f"{data.name}-without-{k}", **he, **fc)
    test = tuple(
        np.concatenate([getattr(data, f"{m}_he")[~keep_a], getattr(data, f"{m}_fc")[~keep_c]])
        for m in "ABC"
    )
    return train, test


def trial(config, rng):
    """One initializer, raw and refined, at one scrambled percentage of one data set or NAO fold."""
    method, fraction = config["method"], config["size"] / 100.0
    if config["scenario"] == "sim":
        sim = simulate_held_still(m=config["m"], groups=1, rng=rng)
        fresh = simulate(n=100, m=0, noise=Noise(), rng=rng)
        train = sim.data
        A, B, C = fresh.data.A, fresh.B_true, fresh.data.C
    else:
        train, (A, B, C) = nao_fold(load_nao(), int(config["trial"]) % _NAO_FOLDS)
    train = scramble(train, fraction, rng)
    variants = ("", "ruan") if method in FREE else ("", "ml")
    if method == "prob2" and not train.has_fixed_B:
        return [{"variant": v, "ok": False, "error": "no B-fixed group"} for v in variants]
    try:
        with warnings.catch_warnings():
            # scrambled data are inconsistent on purpose; the errors below say how much it matters
            warnings.simplefilter("ignore")
            ests = _estimates(method, train)
    except Exception as exc:  # noqa: BLE001 - a method's failure is a result
        msg = f"{type(exc).__name__}: {exc}".splitlines()[0][:300]
        return [{"variant": v, "ok": False, "error": msg} for v in variants]
    rows = []
    for variant, est in ests:
        e = b_errors(A, B, C, *est.transforms)
        row = {
            "variant": variant,
            "ok": True,
            "error": "",
            "b_rotation_deg": float(rad_to_deg(np.median(e["angle"]))),
            "b_translation_mm": float(m_to_mm(np.median(e["distance"]))),
            "time_s": float(est.wall_time),
        }
        if config["scenario"] == "sim":
            for name, (rot, tr) in pose_errors(est, sim.truth).items():
                row[f"{name}_rotation_deg"] = rad_to_deg(rot)
                row[f"{name}_translation_mm"] = m_to_mm(tr)
        rows.append(row)
    return rows


def studies(quick=False, seed=0) -> tuple:
    """The ``sim`` study and the ``nao`` study (one trial per left-out still pose)."""
    cfg = QUICK if quick else FULL
    kw = dict(
        methods=methods(), sizes=cfg["percent"], seed=seed, params={"m": 50}, share_sizes=True
    )
    return (
        Study(NAME, trial, scenarios=("sim",), trials=cfg["trials"], **kw),
        Study(
            NAME,
            trial,
            scenarios=("nao",),
            trials=min(cfg["trials"], _NAO_FOLDS) if quick else _NAO_FOLDS,
            **kw,
        ),
    )


def _styles(names):
    """One colour per initializer; dashed raw, solid refined; the correspondence-free ones thick."""
    inits = sorted({m.partition("+")[0] for m in names}, key=lambda i: (i not in FREE, i))
    colours = {i: f"C{k % 10}" for k, i in enumerate(inits)}
    out = {}
    for m in names:
        init, _, variant = m.partition("+")
        out[m] = {
            "color": colours[init],
            "ls": "-" if variant else "--",
            "lw": 2.6 if init in FREE else 1.2,
        }
    return out


def plot(df, out, quick=False):
    """scramble.png: median held-out B errors against the scrambled percentage (sim and NAO);
    scramble_xyz.png: the simulation's X, Y, Z errors (Ma et al.'s panels)."""
    out = Path(out)
    ok = df[df["ok"]]
    styles = _styles(sorted(ok["method"].unique()))
    plt = _plots.pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(12, 8), squeeze=False)
    titles = {"sim": "simulation (Puma560, Table 2 noise)", "nao": "NAO, left-out still poses"}
    for r, sc in enumerate(("sim", "nao")):
        sel = ok[ok["scenario"] == sc]
        for c, (col, label) in enumerate(
            (
                ("b_rotation_deg", "B rotation error (deg)"),
                ("b_translation_mm", "B translation error (mm)"),
            )
        ):
            ax = axes[r, c]
            if len(sel):
                _plots.lines_by_method(ax, sel, "size", col, styles=styles)
            ax.set_xlabel("scrambled correspondences (%)")
            ax.set_ylabel(f"median {label}")
            ax.set_title(titles[sc], fontsize=9)
        axes[r, 1].legend(fontsize=7, ncol=2)
    fig.suptitle(
        "Held-out B errors against the fraction of scrambled correspondences, median over trials"
    )
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    paths = [str(_plots.save(fig, out / "scramble.png", _plots.study_command(NAME, quick)))]
    sim = ok[ok["scenario"] == "sim"]
    if len(sim):
        fig, axes = plt.subplots(2, 3, figsize=(14, 7.5))
        for j, T in enumerate("XYZ"):
            for i, (part, unit) in enumerate((("rotation", "deg"), ("translation", "mm"))):
                ax = axes[i, j]
                _plots.lines_by_method(ax, sim, "size", f"{T}_{part}_{unit}", styles=styles)
                ax.set_ylabel(f"{T} {part} error ({unit})")
                ax.set_xlabel("scrambled correspondences (%)")
        axes[0, 2].legend(fontsize=7, ncol=2)
        fig.suptitle("Simulation: errors of X, Y, Z against the truth, median over trials")
        fig.tight_layout(rect=(0, 0.03, 1, 1))
        paths.append(
            str(_plots.save(fig, out / "scramble_xyz.png", _plots.study_command(NAME, quick)))
        )
    return paths


def summarize(df):
    """Median B errors per scenario, method and percentage (rows with ``ok`` only)."""
    ok = df[df["ok"]]
    cols = ["b_rotation_deg", "b_translation_mm"]
    return ok.groupby(["scenario", "method", "size"])[cols].median().reset_index()


def run(out, quick=False, seed=0, jobs=1, scheduler=None, progress=True):
    import pandas as pd

    out = Path(out)
    parts = [
        run_study(st, out / st.scenarios[0], jobs=jobs, scheduler=scheduler, progress=progress)
        for st in studies(quick, seed)
    ]
    df = pd.concat(parts, ignore_index=True)
    df["method"] = [
        m if not v else f"{m}+{v}" for m, v in zip(df["method"], df["variant"].fillna(""))
    ]
    df = df.drop(columns=["variant"])
    df.to_csv(out / "table.csv", index=False)
    figures = plot(df, out, quick)
    med = summarize(df)
    med.to_csv(out / "summary.csv", index=False)
    top = max(med["size"]) if len(med) else 100
    at = {
        f"{sc} {m}": (
            round(float(g["b_rotation_deg"].iloc[0]), 3),
            round(float(g["b_translation_mm"].iloc[0]), 2),
        )
        for (sc, m), g in med[med["size"].isin([0])].groupby(["scenario", "method"])
    }
    at_top = {
        f"{sc} {m}": (
            round(float(g["b_rotation_deg"].iloc[0]), 3),
            round(float(g["b_translation_mm"].iloc[0]), 2),
        )
        for (sc, m), g in med[med["size"] == top].groupby(["scenario", "method"])
    }
    return {
        "tasks": int(len(df)),
        "failed": int((~df["ok"]).sum()),
        "figures": figures,
        "table": str(out / "table.csv"),
        "median B error at 0% scrambled (deg, mm)": at,
        f"median B error at {top}% scrambled (deg, mm)": at_top,
    }
