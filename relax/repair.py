"""Repair a data set: undo the decisive hypothesis, tag the held-still rows found.

It calibrates (to judge a set whose held-still rows, once tagged, fit), so it sits beside
:mod:`relax.calibrate` rather than in :mod:`relax.diagnostics`, which calibrate uses.

:func:`repair_data` is what ``axbycz repair`` and ``convert --repair`` run: the ranking of
:func:`relax.diagnostics.conventions.rank_hypotheses`, the chosen hypothesis undone
(:func:`relax.diagnostics.hypotheses.apply_hypothesis`), then the held-still runs of
:func:`relax.diagnostics.held_still.detect_held_still` tagged as groups.
"""

from __future__ import annotations

import warnings

import numpy as np

from .diagnostics.conventions import rank_hypotheses
from .diagnostics.held_still import (
    MIN_ROWS,
    REPEATABILITY,
    detect_held_still,
    rigidity,
    tag_held_still,
)
from .diagnostics.hypotheses import apply_hypothesis

__all__ = ["repair_data"]


def repair_data(
    data,
    ranking=None,
    *,
    repeatability=REPEATABILITY,
    min_rows=MIN_ROWS,
    held_still=True,
    **options,
):
    """Rank the hypotheses, undo the chosen one and tag the held-still rows found.

    Parameters
    ----------
    data : CalibrationData
    ranking : Ranking, optional
        From :func:`rank_hypotheses` (computed with ``options`` when not given).
    repeatability : (float, float)
        For :func:`relax.diagnostics.held_still.detect_held_still` (rad, m).
    min_rows : int
    held_still : bool
        Look for held-still rows.

    Returns
    -------
    repaired : CalibrationData or None
        None when the ranking applies nothing (``"ambiguous"``, ``"no fit"``).
    changes : list of str
        What was changed, in words; empty when nothing was.
    ranking : Ranking
    runs : list of dict
        The held-still runs found (:meth:`StillRun.to_dict`, with ``label`` when tagged and
        ``rigidity``, :func:`relax.diagnostics.held_still.rigidity`).
    """
    ranking = rank_hypotheses(data, **options) if ranking is None else ranking
    h = ranking.chosen
    if h is None and not held_still:
        return None, [], ranking, []
    out = data if h is None or h.is_given else apply_hypothesis(data, h)
    changes = [] if h is None else list(h.words())
    runs = []
    if held_still:
        found = detect_held_still(out, repeatability, min_rows)
        rigid = {id(r): rigidity(out, r) for r in found}  # the rows as found, before tagging
        out, tagged = tag_held_still(out, found)
        labels = {id(r): lab for r, lab in tagged}
        for r in found:
            runs.append({**r.to_dict(), "label": labels.get(id(r)), "rigidity": rigid[id(r)]})
        changes += [r.describe(lab) for r, lab in tagged]
        # No hypothesis fits the rows as joint rows, but tagged as held-still groups they may:
        # the initializers that solve a hand-eye problem from a group then apply.
        if h is None and tagged and _fits(out):
            return out, changes, ranking, runs
    if h is None:
        return None, [], ranking, runs
    return out, changes, ranking, runs


def _fits(data):
    """Whether :func:`relax.calibrate` (default options) finds residuals within plausible noise."""
    from .calibrate import calibrate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            est = calibrate(data)
        except (ValueError, np.linalg.LinAlgError):
            return False
    return bool(est.diagnostics["consistency"]["consistent"])
