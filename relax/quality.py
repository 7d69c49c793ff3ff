"""The data-quality report: the checks of :mod:`relax.diagnostics` on a data set, and a fit.

:func:`check_data` is what ``axbycz check`` prints. It lives beside :mod:`relax.diagnostics` rather
than in it because it runs :func:`relax.calibrate`, which itself uses the diagnostics.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial

import numpy as np

from .calibrate import calibrate
from .contracts import inlier_flags
from .diagnostics import (
    Finding,
    IdentifiabilityReport,
    analyze_motions,
    attempt,
    check_conventions,
    check_magnitudes,
    check_units,
    median_residuals,
)
from .registry import AUTO, auto_plan, get_initializer
from .units import m_to_mm, rad_to_deg

__all__ = ["DataReport", "check_data"]

#: Outlier indices listed in the note (the rest are counted).
_LISTED = 20


@dataclass
class DataReport:
    """What :func:`check_data` found, with its numbers.

    Attributes
    ----------
    init : str
    counts : dict
        ``joint``, ``hand_eye`` and ``hand_eye_groups``.
    motions : IdentifiabilityReport
    units : list of str
        The units findings' messages, or a sentence that the translations are plausible.
    calibration : dict
        ``error``, or ``method``, median residuals (deg, mm), ``consistency``, ``scales``,
        ``predicted_sd`` and ``expected_noise``.
    outliers : list of dict or None
        Per suspected outlier its ``index`` and residual (deg, mm); None when calibration failed.
    conventions : list of dict
        :func:`relax.diagnostics.check_conventions`'s rows.
    findings : list of Finding
        Level ``"error"``: a problem; any other level: a note.
    init_choice : dict or None
        The calibration's :class:`relax.contracts.InitChoiceRecord` (None when it failed);
        ``init`` is the initializer it used (with ``"auto"``, the one chosen).
    """

    init: str
    counts: dict
    motions: IdentifiabilityReport
    units: list = field(default_factory=list)
    calibration: dict = field(default_factory=dict)
    outliers: list | None = None
    conventions: list = field(default_factory=list)
    findings: list = field(default_factory=list)
    init_choice: dict | None = None

    @property
    def problems(self):
        return [f.message for f in self.findings if f.level == "error"]

    @property
    def notes(self):
        return [f.message for f in self.findings if f.level != "error"]

    @property
    def ok(self):
        return not self.problems

    def to_dict(self):
        out = {
            "init": self.init,
            "init_choice": self.init_choice,
            "counts": self.counts,
            "motions": self.motions.to_dict(),
            "units": self.units,
            "calibration": self.calibration,
        }
        if self.outliers is not None:
            out["outliers"] = self.outliers
        out.update(
            conventions=self.conventions, problems=self.problems, notes=self.notes, ok=self.ok
        )
        return out


def _counts(data):
    he = data.has_hand_eye
    return {
        "joint": data.n,
        "hand_eye": int(data.A_he.shape[0]) if he else 0,
        "hand_eye_groups": int(np.unique(data.he_group).size) if he else 0,
    }


def _calibration(data, est, noise):
    """The calibration's numbers, its outliers (as dicts) and the findings about them."""
    med_r, med_t, r = median_residuals(data, est)
    cons = est.diagnostics["consistency"]
    inl = inlier_flags(est, data.n)
    out_idx = np.flatnonzero(~inl)
    cal = {
        "method": est.method,
        "median_rotation_deg": med_r,
        "median_translation_mm": med_t,
        "consistency": cons,
        "scales": est.diagnostics.get("robust", {}).get("scales"),
        "predicted_sd": est.diagnostics.get("identifiability", {}).get("predicted_sd"),
        "expected_noise": None if noise is None else noise.to_dict(),
    }
    outliers = [
        {
            "index": int(i),
            "rotation_deg": float(rad_to_deg(np.linalg.norm(r[i, :3]))),
            "translation_mm": float(m_to_mm(np.linalg.norm(r[i, 3:]))),
        }
        for i in out_idx
    ]
    found = []
    if cons and not cons.get("consistent", True):
        found.append(Finding("error", "consistency", cons["message"]))
    if out_idx.size:
        listed = ", ".join(map(str, out_idx[:_LISTED])) + (" ..." if out_idx.size > _LISTED else "")
        found.append(
            Finding(
                "note",
                "outliers",
                f"{out_idx.size} of {data.n} measurements suspected as outliers (rows of the "
                f"joint group, from 0): {listed}",
            )
        )
    return cal, outliers, found


def _convention_finding(better, base, calibrated):
    as_given = f" against {base[0]:.3g} deg, {base[1]:.3g} mm as given" if calibrated else ""
    return Finding(
        "error",
        "convention",
        f"the data fit much better with {better['convention']}: median residuals "
        f"{better['median_rotation_deg']:.3g} deg, {better['median_translation_mm']:.3g} mm"
        f"{as_given} (this file's frames may follow the other convention)",
    )


def check_data(data, init, noise=None, robust="consensus+huber") -> DataReport:
    """Counts, motion spreads, a robust calibration's residuals and outliers, units and conventions.

    Parameters
    ----------
    data : CalibrationData
    init : str
        A registered initializer, or ``"auto"`` (see :func:`relax.calibrate`): the motion
        findings that matter and the convention fits then follow the initializer it chose.
    noise : NoiseModel, optional
        The expected noise; default: plausible noise (:data:`relax.diagnostics.PLAUSIBLE_NOISE`).
    robust : str or None
        Robust estimation for the calibration (see :func:`relax.calibrate`).

    Returns
    -------
    DataReport

    Raises
    ------
    ValueError
        Translations no robot can produce (:func:`relax.diagnostics.check_magnitudes`), or an
        unknown ``init``.
    """
    check_magnitudes(data)
    est, err, caught = attempt(partial(calibrate, init=init, noise=noise, robust=robust), data)
    if est is not None:
        choice = est.diagnostics["init_choice"]
        init = choice["used"]
    elif init == AUTO:
        choice, init = None, auto_plan(data)[0][0].name  # what auto would try first
    else:
        choice = None
    groups = get_initializer(init).requirements.motion_groups
    motions = analyze_motions(data)
    findings = motions.relevant(groups)
    units = check_units(data)
    findings += units
    rep = DataReport(
        init,
        _counts(data),
        motions,
        [f.message for f in units] or ["translations are plausible in metres"],
        init_choice=choice,
    )
    base = (np.inf, np.inf)
    if est is None:
        rep.calibration = {"error": err}
        findings.append(Finding("error", "calibration", f"calibration failed: {err}"))
    else:
        rep.calibration, rep.outliers, found = _calibration(data, est, noise)
        findings += found
        seen = {f.message for f in findings}
        findings += [Finding("warning", "calibration", m) for m in caught if m not in seen]
        base = (rep.calibration["median_rotation_deg"], rep.calibration["median_translation_mm"])
    rep.conventions, better = check_conventions(
        data, partial(calibrate, init=init, noise=noise), base
    )
    if better is not None:
        findings.append(_convention_finding(better, base, est is not None))
    rep.findings = findings
    return rep
