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

from .consistency import (
    BETTER,
    CONSISTENCY_FACTOR,
    MAX_TRANSLATION_M,
    MM_SUSPECT,
    PLAUSIBLE_NOISE,
    attempt,
    check_consistency,
    check_conventions,
    check_magnitudes,
    check_units,
    fitted_rows,
    inverted,
    median_residuals,
    rows_text,
)
from .conventions import Ranking, Scored, rank_hypotheses
from .findings import LEVELS, Finding
from .held_still import StillRun, detect_held_still, tag_held_still
from .hypotheses import Hypothesis, apply_hypothesis
from .identifiability import (
    ANISOTROPY_WARN,
    AXIS_TOL_DEG,
    COND_WARN,
    RANK_RTOL,
    WEAK_AXIS_DEG,
    IdentifiabilityReport,
    MotionSpread,
    analyze_motions,
    check_motions,
    describe_null_space,
    linearised,
    motion_spread,
    predicted_precision,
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
