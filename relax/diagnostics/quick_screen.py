"""The hypotheses screen every verdict runs: does an undone mistake fit decisively better?

:func:`relax.quality.judge` decides every command's verdict from the findings of
:func:`relax.quality.estimate_findings`; :func:`screen_findings` is the part of those that asks
what ``axbycz repair`` asks (:func:`relax.diagnostics.conventions.rank_hypotheses`), cheaply
enough for ``calibrate``: the rotations alone of the eight convention classes
(:class:`relax.diagnostics.rotation_screen.RotationScreen`, a few milliseconds), and B's
least-squares translation scale at the estimate. Only a class whose rotations fit decisively
better than the file as given, or a scale that snaps to a named factor (millimetres, a marker
size in the wrong unit), is fitted further (its closed form, then the capped refinement of the
ranking) and compared, by the same score, with the estimate itself. Lags are left to ``check``
and ``repair`` (their screen costs more than a calibration).
"""

from __future__ import annotations

from dataclasses import replace

from ..estimate import Estimate
from ..translation import solve_translations
from .conventions import DECISIVE, MAX_NFEV, _quiet, _rotation_score, _Scorer, _snapped
from .findings import Finding
from .hypotheses import Hypothesis, conventions

__all__ = ["screen_findings", "MIN_ROWS", "RIVALS"]

#: Fewest joint rows screened (as :func:`relax.diagnostics.conventions.rank_hypotheses` needs).
MIN_ROWS = 10
#: Classes fitted further at most, the best by their rotations first.
RIVALS = 2


def screen_findings(data, estimate, rotations=None, margin=DECISIVE) -> list:
    """A warning when a convention class or a named scale of B's translations fits ``data``
    decisively better than ``estimate`` does; else nothing.

    Parameters
    ----------
    data : CalibrationData
    estimate : Estimate
        The calibration of ``data`` as given.
    rotations : RotationScreen, optional
        A screen of ``data`` to reuse.
    margin : float
        Nats by which the other must score better (the ranking's decisive margin).

    Returns
    -------
    list of Finding
        At most one, ``what="hypothesis"``.
    """
    if data.n < MIN_ROWS:
        return []
    sc = _Scorer(data, False, True, MAX_NFEV, rotations)
    given = Hypothesis()
    mine = sc.scored(given, data, estimate, True)
    if mine is None:
        return []
    reps = conventions()
    fits = dict(zip(reps, sc.rotations.fits([(h.inverted, "", 0) for h in reps])))
    rivals = sorted(
        (h for h in reps if _rotation_score(fits[given], fits[h].cost, data.n) > margin),
        key=lambda h: fits[h].cost,
    )[:RIVALS]
    found = []
    for h in rivals:  # its best member and scale at the closed form, then refined
        starts = sorted(sc.screen(h, fits[h]), key=lambda s: s.score)
        if starts:
            s = starts[0]
            found.append(sc.refined(s.hypothesis, s.estimate) or s)
    R = [T[:3, :3] for T in estimate.transforms]
    s_fit = sc.scale_fit(data, R)
    named = _snapped(s_fit) if s_fit is not None else 1.0
    if named != 1.0:
        h = replace(given, scale=named)
        d = sc.apply(h)
        Ts, _ = _quiet(solve_translations, d.A, d.B, d.C, *R)
        if Ts is not None:
            found.append(sc.refined(h, Estimate(*Ts, method="hypothesis")))
    better = [s for s in found if s is not None and s.score < mine.score - margin]
    if not better:
        return []
    best = min(better, key=lambda s: s.score)
    return [
        Finding(
            "warning",
            "hypothesis",
            f"a mistake in the file is likely: undoing {best.hypothesis.label()} fits "
            f"{mine.score - best.score:.3g} nats better (median residuals "
            f"{best.median_rotation_deg:.3g} deg, {best.median_translation_mm:.3g} mm); "
            "`axbycz repair` searches every hypothesis, lags too, and writes the repaired file",
        )
    ]
