"""Repair a data set: undo the decisive hypothesis, tag the held-still rows found.

:func:`repair_data` is what ``axbycz repair`` and ``convert --repair`` run: the ranking of
:func:`relax.diagnostics.conventions.rank_hypotheses`, the chosen hypothesis undone
(:func:`relax.diagnostics.hypotheses.apply_hypothesis`), then the held-still runs of
:func:`relax.diagnostics.held_still.detect_held_still` tagged as groups.
"""

from __future__ import annotations

from .conventions import rank_hypotheses
from .held_still import MIN_ROWS, REPEATABILITY, detect_held_still, tag_held_still
from .hypotheses import apply_hypothesis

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
        The held-still runs found (:meth:`StillRun.to_dict`, with ``label`` when tagged).
    """
    ranking = rank_hypotheses(data, **options) if ranking is None else ranking
    h = ranking.chosen
    if h is None:
        return None, [], ranking, []
    out = apply_hypothesis(data, h) if not h.is_given else data
    changes = list(h.words())
    runs = []
    if held_still:
        found = detect_held_still(out, repeatability, min_rows)
        out, tagged = tag_held_still(out, found)
        labels = {id(r): lab for r, lab in tagged}
        for r in found:
            runs.append({**r.to_dict(), "label": labels.get(id(r))})
        changes += [r.describe(lab) for r, lab in tagged]
    return out, changes, ranking, runs
