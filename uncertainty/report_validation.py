"""The report's validation and GUM sections: predicted against achieved on held-out data first.

:func:`report_checks` runs what the report leads with (a cross-validation of the stated
uncertainty, :mod:`uncertainty.validate`, when the data allow holding measurements out) and the
GUM budget of the target (:mod:`uncertainty.gum`) with the validated misfit as a source;
:func:`validation_section` and :func:`gum_section` write them as HTML parts of
:func:`uncertainty.report.write_report`.
"""

from __future__ import annotations

import html

import numpy as np

from ._html import png as _png
from ._html import table as _table
from .budget import CARRIER, robot_scales
from .gum import UNCONVERGED, gum_budget
from .validate import PARTS, RESIDUALS_NOTE, validate

__all__ = ["MIN_PER_FOLD", "report_checks", "validation_section", "gum_section"]

#: Held-out measurements per fold; with fewer than 3 folds of these the report does not validate.
MIN_PER_FOLD = 8


def report_checks(
    posterior,
    data,
    budget,
    rng=0,
    folds=10,
    trials="adaptive",
    robot_sd=None,
    tracker_in_loop=False,
):
    """The validation (or None, with the reason) and the GUM budget for a report.

    Parameters
    ----------
    posterior : Posterior
    data : CalibrationData
    budget : Budget
        Its target and frame are the GUM budget's, at its worst configuration.
    rng : int
    folds : int
        At most this many folds, fewer where the data are few (:data:`MIN_PER_FOLD` each).
    trials : "adaptive" or int
        Of the JCGM 101 Monte Carlo (:func:`uncertainty.gum.gum_budget`).
    robot_sd : (float, float), optional
        The robot's pose error at use time (rad, m) from a data sheet, as the accuracy
        budget was given it (``report --robot-sd``).
    tracker_in_loop : bool
        As the accuracy budget's (``report --tracker-in-loop``).

    Returns
    -------
    (Validation or None, str, GumBudget)
        The reason is empty when validated.
    """
    from relax.information import recorded_noise

    k = min(int(folds), data.n // MIN_PER_FOLD)
    val, why = None, ""
    if k >= 3:
        val = validate(data, k, rng=rng)
    else:
        why = (
            f"Not validated: {data.n} joint measurements are too few to hold out 3 folds of "
            f"{MIN_PER_FOLD} (at least {3 * MIN_PER_FOLD} needed)."
        )
    misfit = None
    if val is not None:
        c, sd = val.widening(), val.widening_sd(rng)
        misfit = (float(c.max()), float(sd[int(np.argmax(c))]))
    noise = (
        posterior.noise if posterior.noise is not None else recorded_noise(data, posterior.estimate)
    )
    # The robot term from the source the accuracy budget beside it uses (a data sheet, the given
    # noise, or the posterior's estimate of the carrying robot's noise), so the two tables agree.
    robot = CARRIER.get(budget.frame)
    robot_source = "from a data sheet"
    if robot is not None:
        sd, robot_source = robot_scales(posterior, robot, robot_sd)
        robot_sd = None if sd is None else sd
    gum = gum_budget(
        data,
        posterior.estimate,
        posterior.laplace,
        noise,
        budget.target,
        budget.frame,
        pose=budget.worst_pose,
        misfit=misfit,
        rng=rng,
        trials=trials,
        robot_sd=robot_sd,
        robot_source=robot_source,
        tracker_in_loop=tracker_in_loop,
    )
    return val, why, gum


def _plot(val):
    from matplotlib import pyplot as plt

    levels, got = val.reliability()
    hist = val.pit_histogram()
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    axes[0].plot([0, 1], [0, 1], "k", lw=0.8)
    for k, part in enumerate(PARTS):
        axes[0].plot(levels, got[:, k], ".-", ms=3, label=part)
    axes[0].set_xlabel("stated level of the predictive region")
    axes[0].set_ylabel("held-out fraction inside")
    axes[0].set_title("reliability", fontsize=9)
    axes[0].legend(fontsize=7)
    edges = np.linspace(0, 1, hist.shape[0] + 1)
    for k, part in enumerate(PARTS):
        ax = axes[1 + k]
        ax.bar(edges[:-1], hist[:, k], width=np.diff(edges), align="edge", alpha=0.7)
        ax.axhline(len(val.index) / hist.shape[0], color="k", ls="--", lw=0.8, label="uniform")
        ax.set_xlabel(f"PIT of the held-out {part}")
        ax.set_title(f"PIT histogram, {part}", fontsize=9)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return _png(fig)


def validation_section(val, why="", rng=0):
    """HTML parts: predicted against achieved on held-out data, the verdict, the widened bound."""
    parts = ["<h2>Validation: predicted against achieved on held-out data</h2>"]
    parts.append(f"<p>{html.escape(RESIDUALS_NOTE)}</p>")
    if val is None:
        return parts + [f"<p>{html.escape(why)}</p>"]
    scheme = (
        f"{val.splits} folds"
        if val.fraction is None
        else f"{val.splits} random splits (training {100 * val.fraction:g} %)"
    )
    parts.append(
        f"<p>{scheme} of the {val.n} joint measurements, X, Y, Z and their uncertainty "
        f"({html.escape(val.posterior)}) computed on each training part alone; each held-out "
        "B predicted with its predictive distribution (estimate uncertainty plus measurement "
        "noise, in B's tangent space).</p>"
    )
    failed = "failed" in val.verdicts()
    # "Validation verdict", not "Verdict": the page opens with the data's verdict (ok, ...),
    # which a failed bound here does not contradict; the sentence says why
    parts.append(
        f"<p class='{'warn' if failed else ''}'>Validation verdict: "
        f"{html.escape(val.verdict())}</p>"
    )
    if failed:
        parts.append(
            "<p>The verdict at the top judges the fit against plausible noise; this one tests "
            "the stated uncertainty on measurements the fit did not see. Where the stated 95 % "
            "bound failed, use the widened bounds (widened p95 below; the GUM budget's model "
            "misfit term).</p>"
        )
    s = val.summary(rng)
    rows = []
    for part, unit in zip(PARTS, ("deg", "mm")):
        lo, hi = s["coverage_interval_95"][part]
        rows.append(
            (
                f"{part} [{unit}]",
                f"{s['achieved'][part]['median']:.3f}",
                f"{s['predicted'][part]['median']:.3f}",
                f"{s['achieved'][part]['p95']:.3f}",
                f"{s['predicted'][part]['p95']:.3f}",
                f"{s['predicted_widened'][part]['p95']:.3f}",
                f"{100 * s['coverage'][part]:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]",
                f"x{s['widening'][part]:.2f}",
            )
        )
    header = [
        "held-out error",
        "achieved median",
        "predicted median",
        "achieved p95",
        "predicted p95",
        "widened p95",
        f"inside the {round(100 * val.level)} % region (95 % CI)",
        "widening",
    ]
    parts.append(_table(header, rows))
    parts.append(
        "<p class='small'>Coverage interval: Clopper–Pearson on the distinct held-out "
        "measurements. Widening: the factor on the predictive region's size (every predictive "
        "covariance times its square) that makes it hold on these data; the widened p95 is "
        "the prediction with it (none below 1).</p>"
    )
    parts.append(f"<img alt='validation' src='{_plot(val)}'>")
    return parts


def gum_section(gum):
    """HTML parts: the JCGM 100 table of the target, the JCGM 101 check, the ISO 9283 terms."""
    mm = ", ".join(f"{1e3 * v:.2f}" for v in gum.target)
    parts = [
        "<h2>Uncertainty budget (GUM, JCGM 100)</h2>",
        f"<p>Measurand: the position in {{B1}} of the target ({mm}) mm in frame "
        f"<b>{html.escape(gum.frame)}</b> at configuration {gum.pose}, each axis a scalar "
        "measurand. Sensitivities at the estimate; the lever arm is the sensitivity to a "
        "source's rotation (mm per rad), 1 mm/mm to its translation.</p>",
    ]
    rows = []
    for r in gum.rows:
        rows.append(
            (
                r["source"],
                r["type"],
                "" if r["u_rotation_deg"] is None else f"{r['u_rotation_deg']:.4f}",
                "" if r["u_translation_mm"] is None else f"{r['u_translation_mm']:.4f}",
                "" if r["lever_arm_mm"] is None else f"{r['lever_arm_mm']:.0f}",
                *(f"{v:.4f}" for v in r["contribution_mm"]),
                "inf" if r["dof"] is None else f"{r['dof']:.0f}",
                r["note"],
            )
        )
    nu = ["inf" if not np.isfinite(v) else f"{v:.0f}" for v in gum.nu_eff]
    rows.append(("combined standard uncertainty u_c", "", "", "", "",
                 *(f"{v:.4f}" for v in gum.u_c), "/".join(nu),
                 "nu_eff by Welch–Satterthwaite"))  # fmt: skip
    rows.append(("coverage factor k", "", "", "", "", *(f"{v:.3f}" for v in gum.k), "",
                 gum.coverage_rule))  # fmt: skip
    rows.append(("expanded uncertainty U = k u_c", "", "", "", "", *(f"{v:.4f}" for v in gum.U),
                 "", f"radial 95 %: {gum.radial_95:.4f} mm"))  # fmt: skip
    header = ["source", "type", "u rot [deg]", "u trans [mm]", "lever arm [mm]",
              "u_i(x) [mm]", "u_i(y) [mm]", "u_i(z) [mm]", "dof", "note"]  # fmt: skip
    parts.append(_table(header, rows))
    mc = gum.monte_carlo
    ok = "validated" if mc["validated"] else "NOT validated"
    parts.append(
        f"<p>JCGM 101 Monte Carlo beside it: {mc['trials']} trials ({html.escape(mc['procedure'])}"
        f"), u = {', '.join(f'{v:.4f}' for v in mc['u_mm'])} mm; numerical tolerance "
        f"&delta; = {mc['tolerance_mm']:.2g} mm ({html.escape(mc['tolerance_rule'])}); largest "
        f"endpoint difference {max(mc['endpoint_difference_mm']):.2g} mm: the GUM interval is "
        f"<b>{ok}</b> ({html.escape(mc['validation_rule'])})"
        + ("" if mc["numerically_converged"] is not False else UNCONVERGED)
        + ".</p>"
    )
    parts.append("<p>ISO 9283:</p><ul>")
    parts += [f"<li>{html.escape(s)}</li>" for s in gum.iso_9283]
    parts.append("</ul>")
    return parts
