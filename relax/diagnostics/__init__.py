"""Diagnostics of a calibration data set, one module per question.

- :mod:`relax.diagnostics.identifiability`: what do the motions determine? Motion spreads,
  the linearised rank check and its null space, predicted precision (:func:`check_motions`).
- :mod:`relax.diagnostics.consistency`: can any X, Y, Z explain the data as given? Residuals
  against plausible noise, magnitudes, units and frame conventions.
- :mod:`relax.diagnostics.conventions`: which convention, pairing and scale make a file fit?
  Hypotheses (:mod:`~relax.diagnostics.hypotheses`) ranked by one score; held-still rows found
  (:mod:`~relax.diagnostics.held_still`); :func:`repair_data` (:mod:`~relax.repair`)
  undoes the decisive one (``axbycz repair``).
- :mod:`relax.diagnostics.findings`: the :class:`Finding` both report.

The warnings they issue are in :mod:`relax.errors`; the whole data-quality report that
``axbycz check`` prints is :func:`relax.quality.check_data` (it runs a calibration, which uses
these checks).
"""

from __future__ import annotations

from .._lazy import lazy_exports

# On first use: a command or relax.quality reading one check does not import the others.
__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "BETTER": "relax.diagnostics.consistency",
        "CONSISTENCY_FACTOR": "relax.diagnostics.consistency",
        "MAX_TRANSLATION_M": "relax.diagnostics.consistency",
        "MM_SUSPECT": "relax.diagnostics.consistency",
        "PLAUSIBLE_NOISE": "relax.diagnostics.consistency",
        "attempt": "relax.diagnostics.consistency",
        "check_consistency": "relax.diagnostics.consistency",
        "check_conventions": "relax.diagnostics.consistency",
        "check_magnitudes": "relax.diagnostics.consistency",
        "check_units": "relax.diagnostics.consistency",
        "fitted_rows": "relax.diagnostics.consistency",
        "inverted": "relax.diagnostics.consistency",
        "median_residuals": "relax.diagnostics.consistency",
        "rows_text": "relax.diagnostics.consistency",
        "Ranking": "relax.diagnostics.conventions",
        "Scored": "relax.diagnostics.conventions",
        "rank_hypotheses": "relax.diagnostics.conventions",
        "LEVELS": "relax.diagnostics.findings",
        "Finding": "relax.diagnostics.findings",
        "StillRun": "relax.diagnostics.held_still",
        "detect_held_still": "relax.diagnostics.held_still",
        "tag_held_still": "relax.diagnostics.held_still",
        "Hypothesis": "relax.diagnostics.hypotheses",
        "apply_hypothesis": "relax.diagnostics.hypotheses",
        "ANISOTROPY_WARN": "relax.diagnostics.identifiability",
        "AXIS_TOL_DEG": "relax.diagnostics.identifiability",
        "COND_WARN": "relax.diagnostics.identifiability",
        "RANK_RTOL": "relax.diagnostics.identifiability",
        "WEAK_AXIS_DEG": "relax.diagnostics.identifiability",
        "IdentifiabilityReport": "relax.diagnostics.identifiability",
        "MotionSpread": "relax.diagnostics.identifiability",
        "analyze_motions": "relax.diagnostics.identifiability",
        "check_motions": "relax.diagnostics.identifiability",
        "describe_null_space": "relax.diagnostics.identifiability",
        "linearised": "relax.diagnostics.identifiability",
        "motion_spread": "relax.diagnostics.identifiability",
        "predicted_precision": "relax.diagnostics.identifiability",
    },
)

__all__ = [
    "Hypothesis",
    "apply_hypothesis",
    "rank_hypotheses",
    "Ranking",
    "Scored",
    "StillRun",
    "detect_held_still",
    "tag_held_still",
    "Finding",
    "LEVELS",
    "MotionSpread",
    "IdentifiabilityReport",
    "motion_spread",
    "analyze_motions",
    "linearised",
    "check_motions",
    "describe_null_space",
    "predicted_precision",
    "check_consistency",
    "check_magnitudes",
    "check_units",
    "check_conventions",
    "inverted",
    "median_residuals",
    "fitted_rows",
    "rows_text",
    "attempt",
    "PLAUSIBLE_NOISE",
    "CONSISTENCY_FACTOR",
    "MAX_TRANSLATION_M",
    "MM_SUSPECT",
    "BETTER",
    "AXIS_TOL_DEG",
    "WEAK_AXIS_DEG",
    "RANK_RTOL",
    "COND_WARN",
    "ANISOTROPY_WARN",
]
