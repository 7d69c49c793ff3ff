r"""Which convention, pairing and scale make a data file fit: hypotheses ranked by one score.

The hypotheses (:mod:`relax.diagnostics.hypotheses`): each stream inverted, the robots' roles
exchanged, one stream paired up to ``max_lag`` rows late, and B's translations at an unknown
scale, in every combination. Held-still structure is found separately
(:mod:`relax.diagnostics.held_still`): it changes no fit.

**Score.** Each hypothesis is fitted and scored by the profiled negative log-likelihood of B's
residuals, per axis Gaussian with a rotation and a translation scale estimated from the
residuals (what the ``"ml"`` refiner with ``noise="B"`` minimises), per row and times the
file's row count n, so that hypotheses dropping rows (a lag) compare with the others; an
estimated scale costs :math:`\tfrac12\log n` more (one parameter, BIC). Differences are in nats.
``robust=True`` estimates the two noise scales from the residuals' median instead of their mean,
so that a few outliers do not decide.

**Search.** Fast and vectorised over rows, in two tiers. First the rotations alone of every
hypothesis (:class:`relax.diagnostics.rotation_screen.RotationScreen`: one 64 x 64 moment matrix
per row pairing serves the eight inversions; the lift's rounded eigenvector, improved by
alternating 4 x 4 eigenproblems): the eight convention classes without lag, then the lags of the
file as given and of the two best classes, each started from its unlagged rotations, when a
class fits rotations within plausible noise, else the lags of the file as given from scratch and,
when none of them fits either, those of every class (a lag spoils every convention alike). Then
the full closed form only for the file as given and the :data:`FULL_TOP` hypotheses whose
rotations fit within :data:`ROTATION_MARGIN` nats of the best's: translations and B's scale by one
linear least squares (:func:`relax.translation.solve_translations_and_scale`: the rotations do
not depend on the scale, so the scale is estimated, never enumerated), then the score, for the
hypothesis and its partner. Last a capped refinement (``max_nfev``) of the best few and of the
file as given, each with its partner (started from the relabelled estimate). Inside a class the
member naming fewer mistakes is kept unless the other is likelier by ``margin``; with as many,
the likelier.

**Verdict.** ``"nothing to repair"`` when the file as given ranks first, or fits and no other
hypothesis beats it by ``margin``; ``"repair"`` when the best fits (residuals within plausible
noise, :func:`check_consistency`) and beats the next by ``margin``; ``"ambiguous"`` when it
fits but does not; ``"no fit"`` when nothing fits.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import DegeneracyWarning
from ..estimate import Estimate
from ..refiner import refine
from ..residuals import tangent_residuals
from ..translation import solve_translations, solve_translations_and_scale
from ..units import m_to_mm, rad_to_deg
from .consistency import CONSISTENCY_FACTOR, PLAUSIBLE_NOISE, check_consistency, fitted_rows
from .hypotheses import (
    Hypothesis,
    apply_hypothesis,
    conventions,
    partner_estimate,
    stream_inverses,
)
from .rotation_screen import RotationScreen

__all__ = [
    "Scored",
    "Ranking",
    "rank_hypotheses",
    "screen_score",
    "DECISIVE",
    "SCALE_TOL",
    "MAX_LAG",
    "SCALE_NOTE",
]

#: A hypothesis is decisively better when likelier by this many nats (a likelihood ratio e^10).
DECISIVE = 10.0
#: B's scale is left at 1 within this relative distance: a file's mistakes (units, a marker's
#: size in the wrong units) are gross, while a tracker's or a marker's own scale error (the NAO
#: data's B fits best at x0.87) is part of the sensor and is reported, not repaired.
SCALE_TOL = 0.2
#: A least-squares scale this far from 1 is reported in the verdict's notes.
SCALE_NOTE = 0.02
#: Factors a file's translations are commonly off by (units); an estimated scale within
#: :data:`SCALE_TOL` of one is taken as it, the rest as the sensor's own scale.
NAMED_SCALES = (1.0, 1e-3, 1e3, 1e-2, 1e2, 1e-1, 1e1)


def _snapped(s):
    """The named factor within :data:`SCALE_TOL` of scale ``s``, else ``s`` itself."""
    for f in NAMED_SCALES:
        if abs(np.log(s / f)) <= np.log1p(SCALE_TOL):
            return f
    return float(s)


#: Largest lag searched, in rows.
MAX_LAG = 3
#: Hypotheses refined besides the file as given.
REFINE_TOP = 3
#: Cap on the refiner's residual evaluations per hypothesis.
MAX_NFEV = 30
#: Noise scales below this (rad, m) are round-off: exact data do not rank on it.
_SCALE_FLOOR = 1e-9
#: Median of a chi-square with 3 degrees of freedom (robust scale of a 3-vector's squared norm).
_CHI2_3_MEDIAN = 2.365973884375338
#: Hypotheses given the full closed form besides the file as given: the best by their rotations.
FULL_TOP = 4
#: ... and only those whose rotations alone score within this many nats of the best's. Rotations
#: and translations add up in the score; the rotations of a wrong convention or pairing are off
#: by far more (on the bundled NAO data the classes beyond 29 nats of the best end >= 1160 nats
#: behind once fitted in full; on simulated sets the wrong ones are >= 1000 nats off).
ROTATION_MARGIN = 10 * DECISIVE
#: A class fits rotations within plausible noise below this mean cost per row (squared Frobenius
#: distance, about 6 sigma^2 per row for a per-axis rotation noise sigma).
ROTATION_FIT = 6.0 * (CONSISTENCY_FACTOR * PLAUSIBLE_NOISE[0]) ** 2
#: Starts further than this (median rotation residual, degrees) are not refined: far from any
#: fit, they would take the refiner's far-start routes for nothing.
_REFINE_DEG = 30.0


@dataclass
class Scored:
    """One hypothesis fitted and scored.

    Attributes
    ----------
    hypothesis : Hypothesis
    score : float
        Profiled negative log-likelihood (nats) scaled to the file's n rows, with the scale's
        penalty.
    sigma : (float, float)
        B's noise scales estimated from the residuals (rad, m per axis).
    median_rotation_deg, median_translation_mm : float
        Median residual norms.
    refined : bool
        Scored after the capped refinement (else at the closed-form start).
    consistent : bool
        Residuals within plausible noise (:func:`check_consistency`).
    estimate : Estimate
    partner_score : float or None
        The score of the class's other member, when it was refined too.
    scale_fit : float or None
        B's least-squares translation scale at this fit (relative to ``hypothesis.scale``).
    """

    hypothesis: Hypothesis
    score: float
    sigma: tuple
    median_rotation_deg: float
    median_translation_mm: float
    refined: bool
    consistent: bool
    estimate: Estimate = field(repr=False)
    partner_score: float | None = None
    scale_fit: float | None = None

    def row(self, best) -> dict:
        """One row of the ranked table, ``delta`` from the score ``best``."""
        h = self.hypothesis
        return {
            "hypothesis": h.label(),
            "changes": h.words(),
            **h.to_dict(),
            "score": self.score,
            "delta": self.score - best,
            "sigma_rotation_deg": float(rad_to_deg(self.sigma[0])),
            "sigma_translation_mm": float(m_to_mm(self.sigma[1])),
            "median_rotation_deg": self.median_rotation_deg,
            "median_translation_mm": self.median_translation_mm,
            "refined": self.refined,
            "consistent": self.consistent,
            "partner": h.partner().label(),
            "partner_delta": (
                None if self.partner_score is None else self.partner_score - self.score
            ),
            "scale_fit": self.scale_fit,
        }


@dataclass
class Ranking:
    """The hypotheses ranked, best first (one per class, lag and scale), and the verdict.

    Attributes
    ----------
    entries : list of Scored
    verdict : {"nothing to repair", "repair", "ambiguous", "no fit"}
    margin : float
        Score of the second entry minus the first's (nats); inf with one entry.
    decisive : float
        The margin asked for.
    given : Scored
        The file as given.
    seconds : float
        CPU time of the ranking.
    screened : (int, int)
        Hypotheses fitted in full, of those whose rotations were screened (the others' rotations
        fit more than :data:`ROTATION_MARGIN` nats worse than the best's, and they are not in
        ``entries``).
    """

    entries: list
    verdict: str
    margin: float
    decisive: float
    given: Scored
    seconds: float
    screened: tuple = (0, 0)

    @property
    def best(self) -> Scored:
        return self.entries[0]

    @property
    def chosen(self) -> Hypothesis | None:
        """The hypothesis to apply: the best on ``"repair"``, the file as given on ``"nothing to
        repair"``, None otherwise."""
        if self.verdict == "repair":
            return self.best.hypothesis
        return self.given.hypothesis if self.verdict == "nothing to repair" else None

    def message(self) -> str:
        """One sentence on the verdict."""
        b, m = self.best, self.margin
        if self.verdict == "repair":
            return f"fits once undone: {b.hypothesis.label()} (by {m:.3g} nats over the next)"
        if self.verdict == "nothing to repair":
            return "the file as given fits best" + (
                "" if self.best is self.given else f" within {self.decisive:g} nats"
            )
        if self.verdict == "ambiguous":
            return (
                f"{b.hypothesis.label()} fits, but only {m:.3g} nats better than "
                f"{self.entries[1].hypothesis.label()} (asked {self.decisive:g})"
            )
        return (
            f"no hypothesis makes the data fit (best: {b.hypothesis.label()}, median residuals "
            f"{b.median_rotation_deg:.3g} deg, {b.median_translation_mm:.3g} mm)"
        )

    def notes(self) -> list[str]:
        """What the ranking found but does not repair (a small scale of B's translations)."""
        e = self.entries[0] if self.verdict != "nothing to repair" else self.given
        s = e.scale_fit
        if s is None or abs(s - 1.0) <= SCALE_NOTE:
            return []
        return [
            f"B's translations fit best x{s:.4g}: the tracker's or the marker's scale may be "
            f"{100 * abs(s - 1):.0f} % off (not repaired within {100 * SCALE_TOL:.0f} %)"
        ]

    def to_dict(self) -> dict:
        best = self.best.score
        return {
            "verdict": self.verdict,
            "message": self.message(),
            "notes": self.notes(),
            "best": self.best.hypothesis.to_dict(),
            "margin": self.margin,
            "decisive": self.decisive,
            "seconds": self.seconds,
            "screened": {"fitted": self.screened[0], "rotations": self.screened[1]},
            "table": [e.row(best) for e in self.entries],
        }


def _quiet(fn, *args, **kwargs):
    """``fn(...)`` and whether it warned of degeneracy; ValueError / LinAlgError -> None."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            out = fn(*args, **kwargs)
        except (ValueError, np.linalg.LinAlgError):
            out = None
    return out, any(issubclass(w.category, DegeneracyWarning) for w in caught)


def _per_row(r, robust):
    """Profiled Gaussian negative log-likelihood per row of residuals r (m, 6); the scales."""
    sq = np.stack([np.sum(r[:, :3] ** 2, axis=1), np.sum(r[:, 3:] ** 2, axis=1)])
    var = np.median(sq, axis=1) / _CHI2_3_MEDIAN if robust else np.mean(sq, axis=1) / 3.0
    var = np.maximum(var, _SCALE_FLOOR**2)
    nll = 1.5 * float(np.sum(np.log(2 * np.pi * var) + 1.0))
    return nll, tuple(float(v) for v in np.sqrt(var))


class _Scorer:
    """Scores hypotheses on one file with shared options."""

    def __init__(self, data, robust, scale, max_nfev, rotations=None):
        self.data, self.robust, self.scale, self.max_nfev = data, robust, scale, max_nfev
        self.n = data.n
        self.penalty = 0.5 * np.log(self.n)
        self.inverses = stream_inverses(data)
        self.rotations = RotationScreen(data) if rotations is None else rotations

    def apply(self, h):
        """``data`` with ``h`` undone, from the shared inverses and without re-validation (the
        screen's many hypotheses are all the validated file's own transforms)."""
        return apply_hypothesis(self.data, h, inverses=self.inverses, check=False)

    def scored(self, h, d, Ts, refined):
        est = Ts if isinstance(Ts, Estimate) else Estimate(*Ts, method="hypothesis")
        # One evaluation of the residuals for the score (the joint rows, first) and consistency
        # (every row the fit used).
        (A, B, C), rows = fitted_rows(d, est)
        r_all = tangent_residuals(A, B, C, *est.transforms, jacobian=False)[0]
        r = r_all[: d.n]
        if not np.isfinite(r).all():
            return None
        nll, sigma = _per_row(r, self.robust)
        score = self.n * nll + (self.penalty if h.scale != 1.0 else 0.0)
        cons = check_consistency(d, est, residuals=(r_all, rows))
        return Scored(
            h,
            float(score),
            sigma,
            float(rad_to_deg(np.median(np.linalg.norm(r[:, :3], axis=1)))),
            float(m_to_mm(np.median(np.linalg.norm(r[:, 3:], axis=1)))),
            refined,
            bool(cons["consistent"]),
            est,
        )

    def scale_fit(self, d, R):
        """B's least-squares translation scale on ``d`` at rotations ``R``; None if not positive."""
        if not self.scale:
            return None
        fit, _ = _quiet(solve_translations_and_scale, d.A, d.B, d.C, *R)
        return float(fit[3]) if fit is not None and fit[3] > 0 else None

    def screen(self, h, fit):
        """``h`` and its partner at the rotations ``fit`` (of ``h``, a
        :class:`relax.diagnostics.rotation_screen.RotationFit`), at scale 1 and at B's LS scale.

        The scaled variant is kept where the LS scale is more than :data:`SCALE_TOL` from 1; the
        LS scale is recorded either way (``scale_fit``).
        """
        d = self.apply(h)
        R = fit.rotations
        variants = []
        Ts, _ = _quiet(solve_translations, d.A, d.B, d.C, *R)
        s_fit = self.scale_fit(d, R)
        if Ts is not None:
            variants.append((h, d, Ts))
        s_new = _snapped(h.scale * s_fit) if s_fit is not None else 1.0
        if s_new != 1.0:
            hs = replace(h, scale=s_new)
            ds = self.apply(hs)
            Ts_s, _ = _quiet(solve_translations, ds.A, ds.B, ds.C, *R)
            if Ts_s is not None:
                variants.append((hs, ds, Ts_s))
        out = []
        for hv, dv, Tv in variants:
            for hp, dp, Tp in ((hv, dv, Tv), (hv.partner(), None, partner_estimate(Tv))):
                dp = self.apply(hp) if dp is None else dp
                sc = self.scored(hp, dp, Tp, False)
                if sc is not None:
                    sc.scale_fit = s_fit if hv is h else 1.0
                    out.append(sc)
        return out

    def refined(self, h, start):
        """``h`` after the capped refinement from ``start`` (B's scale re-estimated once)."""
        d = self.apply(h)
        est, _ = _quiet(refine, d, start, objective="ml", noise="B", max_nfev=self.max_nfev)
        if est is None:
            return None
        R = [T[:3, :3] for T in est.transforms]
        s_fit = self.scale_fit(d, R)
        s_new = _snapped(h.scale * s_fit) if h.scale != 1.0 and s_fit is not None else h.scale
        if s_new != h.scale:
            h = replace(h, scale=s_new)
            d = self.apply(h)
            X, Y, Z = est.transforms
            Ts, _ = _quiet(solve_translations, d.A, d.B, d.C, X[:3, :3], Y[:3, :3], Z[:3, :3])
            if Ts is not None:
                again, _ = _quiet(
                    refine,
                    d,
                    Estimate(*Ts, method="hypothesis"),
                    objective="ml",
                    noise="B",
                    max_nfev=self.max_nfev,
                )
                est = again if again is not None else est
            s_fit = self.scale_fit(d, [T[:3, :3] for T in est.transforms])
        out = self.scored(h, d, est, True)
        if out is not None:
            out.scale_fit = s_fit
        return out


def _rotation_score(fit, cost_best, n):
    """Nats by which the rotations of ``fit`` score behind those costing ``cost_best`` (per row),
    scaled to the file's n rows as the score is."""
    floor = 6.0 * _SCALE_FLOOR**2  # exact data do not rank on round-off
    return 1.5 * n * np.log(max(fit.cost, floor) / max(cost_best, floor))


def _search(sc, n, max_lag):
    """Screened hypotheses: rotations of every convention and pairing, then the full closed form
    of the few that fit them best (see the module's docstring)."""
    rs = sc.rotations
    given = Hypothesis()
    reps = conventions()  # one per class, the robots not exchanged: the partner's rotations agree
    fits = dict(zip(reps, rs.fits([(h.inverted, "", 0) for h in reps])))
    lags = _lags(n, max_lag)

    def lagged(classes, warm):
        hyps = [replace(h, lag_stream=m, lag=k) for h in classes for m, k in lags]
        keys = [(h.inverted, h.lag_stream, h.lag) for h in hyps]
        starts = [fits[replace(h, lag_stream="", lag=0)] for h in hyps] if warm else None
        return dict(zip(hyps, rs.fits(keys, starts)))

    def any_fits(found):
        return min(f.cost for f in found.values()) <= ROTATION_FIT

    others = sorted((h for h in reps if h != given), key=lambda h: fits[h].cost)
    if lags and any_fits(fits):
        # A class fits: a lag can hide only where consecutive rows are alike, and there the
        # unlagged rotations are a nearby start.
        fits.update(lagged([given] + others[:2], warm=True))
    elif lags:
        # Nothing fits without a lag, and a lag spoils every convention alike: the file's own
        # first (a lag alone is the likelier mistake), then every other class.
        found = lagged([given], warm=False)
        fits.update(found)
        if not any_fits(found):
            fits.update(lagged(others, warm=False))
    best = min(f.cost for f in fits.values())
    ranked = sorted(
        (h for h in fits if h != given and _rotation_score(fits[h], best, n) <= ROTATION_MARGIN),
        key=lambda h: fits[h].cost,
    )
    chosen = [given] + ranked[:FULL_TOP]
    sc.screened, sc.order = (len(chosen), len(fits)), chosen
    return [s for h in chosen for s in sc.screen(h, fits[h])]


def _lags(n, max_lag):
    return [
        (m, k) for m in "ABC" for k in range(-max_lag, max_lag + 1) if k != 0 and n - abs(k) >= 10
    ]


def _best_per_key(scored):
    """The lowest score per (class, lag, scaled) key, in score order."""
    best = {}
    for s in scored:
        key = s.hypothesis.class_key()
        if key not in best or s.score < best[key].score:
            best[key] = s
    return sorted(best.values(), key=lambda s: s.score)


def _to_refine(screened, order, top):
    """The ``top`` starts to refine besides the file as given: its scaled variant first, then per
    convention class in the order of their rotations' fit, the class's best closed form at any
    scale. Scores at the closed form rank badly where rotations barely vary (NAO: the refinement
    moves them by 700-2400 nats), the rotations' fit does not; the refinement re-estimates B's
    scale, so one start per class suffices."""
    given = Hypothesis().class_key()

    def key(h):  # scales merged, but the file as given at another scale is a class of its own
        k = h.class_key()
        return "scaled" if h.scale != 1.0 and k[:3] == given[:3] else k[:3] + (False,)

    best = {}
    for s in screened:
        k = key(s.hypothesis)
        if k not in best or s.score < best[k].score:
            best[k] = s
    keys = ["scaled"] + [key(h) for h in order]
    return [best[k] for k in dict.fromkeys(keys) if k in best and k != given][:top]


def _member(a, b, margin):
    """Inside a class: the member naming fewer mistakes unless the other is ``margin`` likelier."""
    if b is None:
        return a
    if a.hypothesis.changes != b.hypothesis.changes:
        simple, other = (a, b) if a.hypothesis.changes < b.hypothesis.changes else (b, a)
        chosen = other if other.score < simple.score - margin else simple
    else:
        chosen = a if a.score <= b.score else b
    chosen.partner_score = (b if chosen is a else a).score
    return chosen


def rank_hypotheses(
    data,
    *,
    max_lag=MAX_LAG,
    scale=True,
    robust=False,
    margin=DECISIVE,
    refine_top=REFINE_TOP,
    max_nfev=MAX_NFEV,
    rotations=None,
    start=None,
) -> Ranking:
    """Rank the hypotheses of what is wrong with ``data`` by one score (see the module).

    Parameters
    ----------
    data : CalibrationData
        At least 10 joint measurements.
    max_lag : int
        Largest lag (rows) searched; 0 for none.
    scale : bool
        Estimate B's translation scale.
    robust : bool
        Noise scales from the residuals' median (outliers do not decide).
    margin : float
        Nats by which a hypothesis must beat the next to be applied.
    refine_top : int
        Hypotheses refined besides the file as given.
    max_nfev : int
        Cap on the refiner's evaluations per hypothesis.
    rotations : RotationScreen, optional
        A :class:`relax.diagnostics.rotation_screen.RotationScreen` of ``data`` whose fits are
        reused (``axbycz check`` screens the inversions for its own table first).
    start : Estimate, optional
        X, Y, Z of ``data`` as given (a :func:`relax.calibrate` of it): the file as given is
        refined from it rather than from its closed form.

    Returns
    -------
    Ranking

    Raises
    ------
    ValueError
        Fewer than 10 joint measurements, or arguments out of range.
    """
    t0 = time.process_time()
    if data.n < 10:
        raise ValueError(
            f"Expected at least 10 joint measurements to rank hypotheses, got {data.n}"
        )
    if not 0 <= int(max_lag) <= 10:
        raise ValueError(f"Expected `max_lag` in 0..10, got {max_lag}")
    if margin < 0:
        raise ValueError(f"Expected `margin` >= 0, got {margin}")
    sc = _Scorer(data, robust, scale, int(max_nfev), rotations)
    screened = _search(sc, data.n, int(max_lag))
    by_key = _best_per_key(screened)
    given_h = Hypothesis()
    chosen = _to_refine(screened, sc.order, refine_top)
    start_given = min(
        (s for s in screened if s.hypothesis == given_h), key=lambda s: s.score, default=None
    )
    entries = []
    for s in ([start_given] if start_given else []) + chosen:
        if s is not start_given and s.median_rotation_deg > _REFINE_DEG:
            continue
        h = s.hypothesis
        a = sc.refined(h, start if s is start_given and start is not None else s.estimate) or s
        b = None
        if a.refined:
            b = sc.refined(
                h.partner(), Estimate(*partner_estimate(a.estimate.transforms), method="partner")
            )
        entries.append(_member(a, b, margin))
    entries = _best_per_key(entries)  # a refined scale may have come back to another's
    refined_keys = {e.hypothesis.class_key() for e in entries}
    entries += [s for s in by_key if s.hypothesis.class_key() not in refined_keys]
    entries.sort(key=lambda e: e.score)
    if not entries:
        raise ValueError("Expected a closed-form start for some hypothesis, got none")
    given = next((e for e in entries if e.hypothesis.class_key() == given_h.class_key()), None)
    if given is None:  # no start on the file as given at all
        given = entries[-1]
    best = entries[0]
    gap = entries[1].score - best.score if len(entries) > 1 else float("inf")
    if best.hypothesis.is_given:
        verdict = "nothing to repair" if best.consistent else "no fit"
    elif best.consistent and gap >= margin:
        verdict = "repair"
    elif given.hypothesis.is_given and given.consistent and given.score - best.score < margin:
        verdict = "nothing to repair"
    else:
        verdict = "ambiguous" if best.consistent else "no fit"
    return Ranking(
        entries, verdict, gap, float(margin), given, time.process_time() - t0, sc.screened
    )


def screen_score(data, margin=DECISIVE) -> float:
    """The best closed-form score of the conventions without lag: cheap, to compare readings of
    the same files (a quaternion order) before ranking one of them."""
    sc = _Scorer(data, False, True, MAX_NFEV)
    reps = conventions()
    fits = sc.rotations.fits([(h.inverted, "", 0) for h in reps])
    out = [s for h, f in zip(reps, fits) for s in sc.screen(h, f)]
    return min((s.score for s in out), default=float("inf"))
