"""One verdict on a data set and its fit, and the data-quality report that ``axbycz check`` prints.

:func:`judge` is the one place a verdict is decided, for every command:

======================  =========  =====================================================
verdict                 exit code  when
======================  =========  =====================================================
``ok``                  0          the fit explains the data within plausible noise
``warning``             0          it does, with something worth reading (weak directions,
                                   suspected outliers, units, another convention, ...)
``inconsistent``        3          no X, Y, Z explains the data as given
                                   (:func:`relax.diagnostics.check_consistency`)
``undetermined``        4          the motions cannot determine X, Y, Z (too few, degenerate)
======================  =========  =====================================================

Bad input (a malformed file, an unknown option) exits 2 before any verdict. ``inconsistent``
and ``undetermined`` rest only on what :func:`relax.calibrate` itself computes (its
consistency record, its :class:`relax.errors.DegenerateMotionError`), so ``check`` and
``calibrate`` of one file with the same options agree on them by construction; ``check``'s
extra findings (conventions, outliers) can only turn ``ok`` into ``warning``.

:func:`check_data` lives beside :mod:`relax.diagnostics` rather than in it because it runs
:func:`relax.calibrate`, which itself uses the diagnostics. It fits once, as ``calibrate`` does,
and reuses that fit for every figure it prints.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from .calibrate import calibrate
from .contracts import inlier_flags
from .diagnostics import (
    Finding,
    IdentifiabilityReport,
    analyze_motions,
    check_conventions,
    check_magnitudes,
    check_units,
    median_residuals,
)
from .diagnostics.consistency import CONVENTION_STEPS
from .diagnostics.findings import fit_findings
from .diagnostics.quick_screen import screen_findings
from .diagnostics.rotation_screen import RotationScreen
from .errors import (
    ConvergenceWarning,
    DegeneracyWarning,
    DegenerateMotionError,
    InconsistentDataWarning,
)
from .registry import AUTO, auto_plan, get_initializer
from .robust import INLIER_CHI2, robust_scales, whitened_norms
from .sdp.rounding import lift_hypothesis
from .units import m_to_mm, rad_to_deg

__all__ = [
    "VERDICTS",
    "EXIT_CODES",
    "BAD_INPUT",
    "Verdict",
    "judge",
    "estimate_findings",
    "DataReport",
    "check_data",
    "CHECK_STEPS",
]

#: The verdicts, best first.
VERDICTS = ("ok", "warning", "inconsistent", "undetermined")
#: Exit status of every command per verdict (README "Exit codes").
EXIT_CODES = {"ok": 0, "warning": 0, "inconsistent": 3, "undetermined": 4}
#: Exit status of bad input (a malformed file, an unknown option), before any verdict.
BAD_INPUT = 2
#: Suspected outliers are a warning above this fraction of the measurements, a note below: the
#: chi-square cut flags 0.1 % of inliers, and the bundled NAO set, a good one, has 7.7 % (23 of
#: 298) beyond it in a plain fit.
OUTLIER_WARN_FRACTION = 0.1
#: Outlier indices listed in the note (the rest are counted).
_LISTED = 20
#: How an outlier's group is named (:meth:`relax.data.CalibrationData.measurement_rows` kinds).
_GROUP_NAMES = {"joint": "joint", "A": "hand-eye", "C": "C-fixed", "B": "B-fixed"}
#: The robust method ``check`` tries when the fit as given is inconsistent (``--robust`` alone).
_ROBUST_HINT = "consensus+huber"


@dataclass(frozen=True)
class Verdict:
    """What :func:`judge` decided.

    Attributes
    ----------
    verdict : str
        One of :data:`VERDICTS`.
    reasons : tuple of str
        The sentences behind it (empty for ``ok``).
    """

    verdict: str
    reasons: tuple = ()

    @property
    def exit_code(self) -> int:
        return EXIT_CODES[self.verdict]

    @property
    def refused(self) -> bool:
        """Whether a command refuses to return an estimate without ``--accept-inconsistent``."""
        return self.verdict in ("inconsistent", "undetermined")

    def line(self) -> str:
        """One line for a user: ``verdict: warning (reason; reason)``."""
        return f"verdict: {self.verdict}" + (
            f" ({'; '.join(self.reasons)})" if self.reasons else ""
        )

    def to_dict(self) -> dict:
        return {"verdict": self.verdict, "reasons": list(self.reasons)}


def judge(findings=(), estimate=None, error=None) -> Verdict:
    """The verdict on a fit and its findings; the same rule in every command.

    Parameters
    ----------
    findings : sequence of Finding
        Any level other than ``"note"`` makes an otherwise good fit a ``warning``.
    estimate : Estimate, optional
        A :func:`relax.calibrate` result: ``diagnostics["consistency"]["consistent"]`` False is
        ``inconsistent``.
    error : BaseException or str, optional
        Why no estimate exists: a :class:`relax.errors.DegenerateMotionError` (or its message)
        is ``undetermined``.

    Returns
    -------
    Verdict
    """
    if error is not None or estimate is None:
        why = str(error) if error is not None else "no estimate"
        return Verdict("undetermined", (why.splitlines()[0] if why else "no estimate",))
    cons = estimate.diagnostics.get("consistency") or {}
    if not cons.get("consistent", True):
        why = cons.get("reason", cons.get("message", "residuals beyond plausible noise"))
        return Verdict("inconsistent", (why,))
    worth = tuple(dict.fromkeys(f.message for f in findings if f.level != "note"))
    return Verdict("warning", worth) if worth else Verdict("ok")


def estimate_findings(data, estimate, rotations=None) -> list:
    """What :func:`relax.calibrate` found at ``estimate``, as findings, plus the units check and
    the hypotheses screen.

    The consistency record (``"error"`` when inconsistent), the identifiability findings at the
    estimate, a refiner that stopped before converging, :func:`check_units` (millimetres
    suspected) and :func:`relax.diagnostics.quick_screen.screen_findings` (another convention or
    a named scale of B's translations fits decisively better) -- all cheap, so every command
    judges with them. ``rotations``: a rotation screen of ``data`` to reuse.
    """
    out = fit_findings(estimate.diagnostics)
    cons = estimate.diagnostics.get("consistency") or {}
    if cons.get("consistent", True):  # an inconsistent fit is refused whatever else fits
        out += screen_findings(data, estimate, rotations)
    return out + check_units(data)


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
        ``error``, or ``method``, median residuals (deg, mm; the figures the verdict judges and
        ``calibrate`` prints), ``consistency``, ``scales``, ``predicted_sd`` and
        ``expected_noise``.
    outliers : list of dict or None
        Per suspected outlier its ``index`` and residual (deg, mm); None when calibration failed.
    conventions : list of dict
        :func:`relax.diagnostics.check_conventions`'s rows.
    findings : list of Finding
    init_choice : dict or None
        The calibration's :class:`relax.contracts.InitChoiceRecord` (None when it failed);
        ``init`` is the initializer it used (with ``"auto"``, the one chosen).
    verdict : Verdict
    repair : object or None
        What a repair step proposed (the ``repair`` argument of :func:`check_data`), or None.
    estimate : Estimate or None
        The calibration's (not in :meth:`to_dict`).
    rotations : RotationScreen or None
        The rotation screen of the data (:mod:`relax.diagnostics.rotation_screen`), for a
        repair step to reuse (not in :meth:`to_dict`).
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
    verdict: Verdict = field(default_factory=lambda: Verdict("undetermined", ("not checked",)))
    repair: object = None
    estimate: object = field(default=None, repr=False)
    rotations: object = field(default=None, repr=False)

    @property
    def problems(self):
        return [f.message for f in self.findings if f.level == "error"]

    @property
    def notes(self):
        return [f.message for f in self.findings if f.level != "error"]

    @property
    def ok(self):
        return self.verdict.verdict in ("ok", "warning")

    def to_dict(self):
        out = {
            "verdict": self.verdict.verdict,
            "reasons": list(self.verdict.reasons),
            "findings": [
                {"level": f.level, "what": f.what, "message": f.message} for f in self.findings
            ],
            "repair": self.repair,
            "init": self.init,
            "init_choice": self.init_choice,
            "counts": self.counts,
            "motions": self.motions.to_dict(),
            "units": self.units,
            "calibration": self.calibration,
        }
        if self.outliers is not None:
            out["outliers"] = self.outliers
        out["conventions"] = self.conventions
        return out


def _counts(data):
    he = data.has_hand_eye
    return {
        "joint": data.n,
        "hand_eye": int(data.A_he.shape[0]) if he else 0,
        "hand_eye_groups": int(np.unique(data.he_group).size) if he else 0,
    }


def _outlier_flags(est, r, n):
    """The fit's outliers, shape (n,) over the rows of ``data.measurements()`` (joint, then
    paired held-still): a robust fit's own flags, else residuals beyond the chi-square cut.

    Without a robust fit the cut is applied at B scales from the median residual norms (50 %
    breakdown), as the robust stages of :mod:`relax.robust` do.
    """
    if est.diagnostics.get("inliers") is not None:
        return ~inlier_flags(est, n)
    return whitened_norms(r, robust_scales(r)) ** 2 > INLIER_CHI2


def _calibration(data, est, noise, robust):
    """The calibration's numbers, its outliers (as dicts) and the findings about them.

    Without a robust fit, outliers are looked for only in a fit that explains the data: the
    residuals of one that does not say nothing about single measurements.
    """
    _, _, r = median_residuals(data, est)  # every row of data.measurements()
    cons = est.diagnostics["consistency"]
    flags = _outlier_flags(est, r, len(r))
    if robust is None and not cons["consistent"]:
        flags[:] = False
    out_idx = np.flatnonzero(flags)
    cal = {
        "method": est.method,
        "median_rotation_deg": cons["median_rotation_deg"],
        "median_translation_mm": cons["median_translation_mm"],
        "consistency": cons,
        "scales": est.diagnostics.get("robust", {}).get("scales"),
        "predicted_sd": est.diagnostics.get("identifiability", {}).get("predicted_sd"),
        "expected_noise": None if noise is None else noise.to_dict(),
    }
    kind, row = data.measurement_rows()
    outliers = [
        {
            "index": int(i),
            "group": _GROUP_NAMES[str(kind[i])],
            "row": int(row[i]),
            "rotation_deg": float(rad_to_deg(np.linalg.norm(r[i, :3]))),
            "translation_mm": float(m_to_mm(np.linalg.norm(r[i, 3:]))),
        }
        for i in out_idx
    ]
    found = []
    if out_idx.size:
        listed = ", ".join(f"{_GROUP_NAMES[str(kind[i])]} {row[i]}" for i in out_idx[:_LISTED]) + (
            " ..." if out_idx.size > _LISTED else ""
        )
        advice = "" if robust else "; `--robust` leaves such measurements out of the fit"
        heavy = out_idx.size > OUTLIER_WARN_FRACTION * len(r)
        found.append(
            Finding(
                "warning" if heavy else "note",
                "outliers",
                f"{out_idx.size} of {len(r)} measurements suspected as outliers (group and row "
                f"in it, from 0): {listed}{advice}",
            )
        )
    return cal, outliers, found


def _robust_hint(data, init, noise):
    """When the fit as given is inconsistent: whether ``--robust`` makes it fit (a finding)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            est = calibrate(data, init=init, noise=noise, robust=_ROBUST_HINT)
    except (ValueError, np.linalg.LinAlgError):
        return None
    if not est.diagnostics["consistency"]["consistent"]:
        return None
    n = data.n_measurements
    kept = int(inlier_flags(est, n).sum())
    return Finding(
        "note",
        "outliers",
        f"with `--robust` the data fit: {n - kept} of {n} measurements left out as "
        f"outliers, median residuals {est.diagnostics['consistency']['median_rotation_deg']:.3g} "
        f"deg, {est.diagnostics['consistency']['median_translation_mm']:.3g} mm",
    )


def _convention_finding(better, base, calibrated, consistent):
    as_given = f" against {base[0]:.3g} deg, {base[1]:.3g} mm as given" if calibrated else ""
    return Finding(
        "error" if not consistent else "warning",
        "convention",
        f"the data fit much better with {better['convention']}: median residuals "
        f"{better['median_rotation_deg']:.3g} deg, {better['median_translation_mm']:.3g} mm"
        f"{as_given} (this file's frames may follow the other convention)",
    )


#: Warnings whose content the estimate's diagnostics carry (:func:`estimate_findings`).
_SAID_ONCE = (ConvergenceWarning, DegeneracyWarning, InconsistentDataWarning)


def _warning_findings(caught, seen):
    """Warnings the calibration issued, once each; the refiner's own are in its diagnostics."""
    out = []
    for category, message in caught:
        # A sub-fit's convergence and degeneracy warnings repeat what the estimate's diagnostics
        # (estimate_findings) say once, and name Python arguments no command has.
        if issubclass(category, _SAID_ONCE) or message in seen:
            continue
        seen.add(message)
        out.append(Finding("warning", "calibration", message))
    return out


#: The steps of :func:`check_data`, for a progress bar's total: the calibration, the convention
#: table (:data:`relax.diagnostics.consistency.CONVENTION_STEPS`), the ``--robust`` hint.
CHECK_STEPS = 2 + CONVENTION_STEPS


def check_data(data, init, noise=None, robust=None, progress=None, repair=None) -> DataReport:
    """Counts, motion spreads, the fit ``calibrate`` makes, its residuals and outliers, units,
    conventions, and the verdict.

    Parameters
    ----------
    data : CalibrationData
    init : str
        A registered initializer, or ``"auto"`` (see :func:`relax.calibrate`): the motion
        findings that matter follow the initializer it chose.
    noise : NoiseModel, optional
        The expected noise; default: plausible noise (:data:`relax.diagnostics.PLAUSIBLE_NOISE`).
    robust : str or None
        Robust estimation for the calibration (see :func:`relax.calibrate`); the default, as
        for ``calibrate``, is none. When the fit as given is inconsistent, ``check`` also tries
        ``--robust`` and says whether it fits.
    progress : callable, optional
        Called with a short description after each of :data:`CHECK_STEPS` steps (a progress
        bar's ``update``).
    repair : callable, optional
        ``repair(data, report) -> object``: a repair step's proposal for the data, kept in
        ``report.repair`` (JSON-serialisable); None: no repair is attempted.

    Returns
    -------
    DataReport

    Raises
    ------
    ValueError
        Translations no robot can produce (:func:`relax.diagnostics.check_magnitudes`), an
        unknown ``init``, or data the initializer cannot take (as ``calibrate`` raises).
    """
    step = progress or (lambda what: None)
    check_magnitudes(data)
    est = err = None
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        try:
            est = calibrate(data, init=init, noise=noise, robust=robust)
        except DegenerateMotionError as exc:  # undetermined; any other ValueError is bad input
            err = exc
    caught = [(w.category, str(w.message)) for w in rec]
    step("calibration")
    choice = None
    if est is not None:
        choice = est.diagnostics["init_choice"]
        init = choice["used"]
    elif init == AUTO:
        try:
            init = auto_plan(data)[0][0].name  # what auto would try first
        except DegenerateMotionError:  # no initializer takes so few measurements
            pass
    groups = () if init == AUTO else get_initializer(init).requirements.motion_groups
    motions = analyze_motions(data)
    units = check_units(data)
    rep = DataReport(
        init,
        _counts(data),
        motions,
        [f.message for f in units] or ["translations are plausible in metres"],
        init_choice=choice,
    )
    base = (np.inf, np.inf)
    consistent = est is not None and est.diagnostics["consistency"]["consistent"]
    # One rotation screen for the hypotheses' finding, the seven inversions' table and a repair.
    rep.estimate, rep.rotations = est, RotationScreen(data) if data.n >= 5 else None
    if est is None:
        findings = motions.relevant(groups) + units
        rep.calibration = {"error": str(err).splitlines()[0]}
        findings.append(Finding("error", "calibration", f"calibration failed: {err}"))
    else:
        findings = estimate_findings(data, est, rep.rotations)
        findings += [
            f for f in motions.relevant(groups) if f.message not in {g.message for g in findings}
        ]
        rep.calibration, rep.outliers, found = _calibration(data, est, noise, robust)
        findings += found
        findings += _warning_findings(caught, {f.message for f in findings})
        cons = est.diagnostics["consistency"]
        base = (cons["median_rotation_deg"], cons["median_translation_mm"])
    solve = partial(calibrate, init=init, noise=noise)
    fit = lift_hypothesis if data.n >= 5 else solve
    fits = rep.rotations.inversions() if rep.rotations is not None else None
    rep.conventions, better = check_conventions(
        data, solve, base, fit=fit, progress=step, fits=fits
    )
    if better is not None:
        findings.append(_convention_finding(better, base, est is not None, consistent))
    # Outliers are the other common cause; a convention that explains the data rules them out.
    if est is not None and not consistent and robust is None and better is None:
        hint = _robust_hint(data, init, noise)
        if hint is not None:
            findings.append(hint)
    step("robust fit")
    rep.findings = findings
    rep.verdict = judge(findings, est, err)
    if repair is not None:
        rep.repair = repair(data, rep)
    return rep
