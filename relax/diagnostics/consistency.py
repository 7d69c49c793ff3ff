r"""Consistency: whether the data, as given, can be explained by some X, Y, Z.

After a fit, :func:`check_consistency` compares the residuals with the noise
that is plausible (given, or :data:`PLAUSIBLE_NOISE`), so that data which no
X, Y, Z explains is reported, never returned as a confident answer. Before
one, :func:`check_magnitudes` refuses translations no robot can produce and
:func:`check_units` flags translations that look like millimetres. The usual
cause of inconsistent data being a different frame convention,
:func:`check_conventions` repeats a calibration with A, B and C inverted in
every combination and says when one fits much better.
"""

from __future__ import annotations

import itertools
import warnings
from dataclasses import replace

import numpy as np

from ..data import HELD_STILL, CalibrationData
from ..residuals import tangent_residuals
from ..se3 import inverse_transform
from ..units import deg_to_rad, m_to_mm, rad_to_deg
from .findings import Finding

__all__ = [
    "check_consistency",
    "residual_consistency",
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
    "ROUGH_SLACK",
    "CONVENTION_STEPS",
]

#: Per-axis standard deviations (rotation rad, translation m) of the residual that are still
#: plausible for robot kinematics plus an optical tracker when no noise model is given: 1 deg and
#: 5 mm.
PLAUSIBLE_NOISE = (deg_to_rad(1.0), 5e-3)
#: Residuals whose median exceeds this multiple of the plausible median are inconsistent.
CONSISTENCY_FACTOR = 3.0
#: Median of the norm of a 3-vector of independent unit normals, sqrt(chi2_3.ppf(0.5)).
_MEDIAN_NORM3 = 1.5381722544
#: The same for six normals, sqrt(chi2_6.ppf(0.5)).
_MEDIAN_NORM6 = 2.3126004038
#: Translations larger than this (metres) cannot be real robot or tracker poses.
MAX_TRANSLATION_M = 1e4
#: A median translation (in the file's units) above this is implausible in metres and likely
#: millimetres.
MM_SUSPECT = 20.0
#: Another convention "fits much better" when both its median residuals are below this fraction.
BETTER = 0.2
#: A cheap fit's median rotation residual (a rotation-only closed form) above this multiple of
#: what "much better" asks rules its convention out without the full fit: refining moves the
#: translations far more than the rotations (measured on simulated Puma560 sets, n = 40: 0.56
#: deg closed form against 0.42 deg refined; 5.6 mm against 0.8 mm).
ROUGH_SLACK = 3.0


def check_consistency(
    data,
    estimate,
    noise=None,
    plausible=PLAUSIBLE_NOISE,
    factor=CONSISTENCY_FACTOR,
    inliers=None,
    residuals=None,
) -> dict:
    r"""Whether the residuals at ``estimate`` are within plausible noise.

    With a noise model, each residual is whitened by its propagated covariance
    (:meth:`relax.noise.NoiseModel.whitening`) and the median whitened norm of
    the (inlier) measurements is compared with ``factor`` times the median of
    :math:`\chi_6`. Without one, the median rotation and translation residual
    norms are compared with ``factor`` times :math:`1.538\,\sigma` (the median
    norm of three independent normals) for the per-axis ``plausible`` deviations.

    Parameters
    ----------
    data : CalibrationData
    estimate : Estimate or (X, Y, Z)
    noise : NoiseModel, optional
    plausible : (float, float)
        Per-axis (rad, m) residual deviations still plausible when ``noise`` is None.
    factor : float
    inliers : ndarray of bool, shape (N,), optional
        Judge only these (a robust fit's inliers, over the same rows); fewer than half inliers
        is inconsistent by itself.
    residuals : (ndarray, dict), optional
        The tangent residuals (N, 6) at ``estimate`` of the rows :func:`fitted_rows` gives and
        its row counts, when the caller has them already (used when ``noise`` is None).

    Returns
    -------
    dict
        ``consistent`` (bool), ``median_rotation_deg``, ``median_translation_mm``,
        ``rms_rotation_deg``, ``rms_translation_mm``, ``limit_rotation_deg``,
        ``limit_translation_mm``, ``inlier_fraction``, ``rows`` (the rows judged, see
        :func:`fitted_rows`), ``message`` and ``reason`` (the message without its advice, for
        ``axbycz check``, which is that advice).

    Notes
    -----
    The rows judged are those the fit used (:func:`fitted_rows`): every row of
    ``data.measurements()`` (joint and paired held-still) unless the estimate's
    ``diagnostics["rows"]`` says it fitted the joint rows only (``"frobenius"``,
    ``"two-stage"``).
    """
    Ts = estimate.transforms if hasattr(estimate, "transforms") else tuple(estimate)
    if residuals is None or noise is not None:
        (A, B, C), rows = fitted_rows(data, estimate)
        r, _, P = tangent_residuals(A, B, C, *Ts, jacobian=False)
    else:
        r, rows = np.asarray(residuals[0]), residuals[1]
    e = None
    if noise is not None:
        # Each residual whitened by its own propagated covariance: e^2 ~ chi^2_6 under the model.
        L = noise.whitening(A, Ts[0], Ts[2], P)
        e = np.linalg.norm(np.einsum("nij,nj->ni", L, r), axis=1)
    return residual_consistency(r, rows, inliers, e, plausible, factor)


def residual_consistency(
    r,
    rows,
    inliers=None,
    whitened=None,
    plausible=PLAUSIBLE_NOISE,
    factor=CONSISTENCY_FACTOR,
    unknowns="X, Y, Z",
    advice="check frame conventions and units with `axbycz check`, and row correspondence",
) -> dict:
    """The judgement of :func:`check_consistency` on residuals of any chain.

    Parameters
    ----------
    r : ndarray, shape (N, 6)
        Tangent residuals (rotation first, rad and m).
    rows : dict
        What the N rows are (reported as given; :func:`rows_text` words it).
    inliers : ndarray of bool, shape (N,), optional
    whitened : ndarray, shape (N,), optional
        Each residual's whitened norm under a given noise model; None: judge against
        ``plausible``.
    plausible, factor
        As in :func:`check_consistency`.
    unknowns : str
        Named in the reason ("no X, Y, Z fits these data").
    advice : str
        Appended to the message.

    Returns
    -------
    dict
        The record of :func:`check_consistency`.
    """
    N = len(r)
    rot, tr = np.linalg.norm(r[:, :3], axis=1), np.linalg.norm(r[:, 3:], axis=1)
    use = np.ones(N, bool) if inliers is None else np.asarray(inliers, bool)
    if use.shape != (N,):
        raise ValueError(
            f"Expected `inliers` to have shape ({N},) (the rows fitted: {rows_text(rows)}), "
            f"got {use.shape}"
        )
    frac = float(use.mean())
    if not use.any():  # no inliers at all: judge (and report) the residuals of every measurement
        use = np.ones(N, bool)
    med_r, med_t = float(np.median(rot[use])), float(np.median(tr[use]))
    out = {
        "median_rotation_deg": float(rad_to_deg(med_r)),
        "median_translation_mm": float(m_to_mm(med_t)),
        "rms_rotation_deg": float(rad_to_deg(np.sqrt(np.mean(rot**2)))),
        "rms_translation_mm": float(m_to_mm(np.sqrt(np.mean(tr**2)))),
        "inlier_fraction": frac,
        "rows": rows,
        "noise": "given" if whitened is not None else "plausible default",
    }
    why = []
    if frac < 0.5:
        why.append(f"only {100 * frac:.0f}% of the measurements are inliers")
    if whitened is not None:
        e = np.asarray(whitened, dtype=float)
        med_e = float(np.median(e[use]))
        lim_e = factor * _MEDIAN_NORM6
        out.update(median_whitened=med_e, limit_whitened=lim_e)
        if med_e > lim_e:
            why.append(
                f"median residuals {out['median_rotation_deg']:.3g} deg and "
                f"{out['median_translation_mm']:.3g} mm are {med_e / _MEDIAN_NORM6:.3g} times "
                f"what the given noise explains (limit {factor:g})"
            )
    else:
        lim = factor * _MEDIAN_NORM3 * np.asarray(plausible, dtype=float)
        out.update(
            limit_rotation_deg=float(rad_to_deg(lim[0])),
            limit_translation_mm=float(m_to_mm(lim[1])),
        )
        if med_r > lim[0] or med_t > lim[1]:
            why.append(
                f"median residuals {out['median_rotation_deg']:.3g} deg and "
                f"{out['median_translation_mm']:.3g} mm exceed the plausible "
                f"{out['limit_rotation_deg']:.3g} deg and "
                f"{out['limit_translation_mm']:.3g} mm"
            )
    ok = not why
    out["consistent"] = ok
    if ok:
        out["message"] = out["reason"] = "residuals within plausible noise"
    else:
        out["reason"] = f"no {unknowns} fits these data: " + "; ".join(why)
        out["message"] = out["reason"] + f" ({advice})"
    return out


def fitted_rows(data, estimate=None):
    """The rows a fit at ``estimate`` used, and their counts.

    Every row of ``data.measurements()`` (the joint rows, then the paired held-still rows),
    unless ``estimate.diagnostics["rows"]`` records that the fit used none of the held-still
    rows (the ``"frobenius"`` and ``"two-stage"`` objectives): then the joint rows.

    Returns
    -------
    (A, B, C) : tuple of ndarray, shape (N, 4, 4)
    rows : dict
        ``{"joint": n, "held_still": k, "n": N}``.
    """
    record = getattr(estimate, "diagnostics", {}).get("rows")
    if record is not None and record.get("held_still", 0) == 0:
        arrays = (data.A, data.B, data.C)
    else:
        arrays = data.measurements()
    N = len(arrays[0])
    return arrays, {"joint": data.n, "held_still": N - data.n, "n": N}


def rows_text(rows):
    """``"45: 5 joint + 40 held-still"`` (or ``"5"``) for a :func:`fitted_rows` count."""
    if not rows.get("held_still"):
        return f"{rows['n']}"
    return f"{rows['n']}: {rows['joint']} joint + {rows['held_still']} held-still"


def check_magnitudes(data, limit=MAX_TRANSLATION_M):
    """Refuse translations no robot or tracker can produce (larger than ``limit`` metres).

    Raises
    ------
    ValueError
        Naming the array and its largest translation.
    """
    arrays = [("A", data.A), ("B", data.B), ("C", data.C)]
    if data.has_hand_eye:
        arrays += [("A_he", data.A_he), ("B_he", data.B_he), ("C_he", data.C_he)]
    for name, T in arrays:
        big = float(np.abs(T[:, :3, 3]).max())
        if big > limit:
            raise ValueError(
                f"Expected `{name}` translations in metres below {limit:g}, got up to {big:.3g}"
            )


def check_units(data, limit=MM_SUSPECT) -> list:
    """Flag A, B or C whose translations look like millimetres (median norm above ``limit``).

    Parameters
    ----------
    data : CalibrationData or relax.chain.ChainData
        (A chain's data: every stream.)
    limit : float
        Median translation norm, in the data's units, implausible in metres.

    Returns
    -------
    list of Finding
        One ``"error"`` finding (``what="units"``) per suspect array; empty when plausible.
    """
    out = []
    streams = getattr(data, "streams", None) or {k: getattr(data, k) for k in "ABC"}
    for key, T in streams.items():
        med = float(np.median(np.linalg.norm(T[:, :3, 3], axis=1)))
        if med > limit:
            out.append(
                Finding(
                    "error",
                    "units",
                    f"translations of {key} look like millimetres (median |t| = {med:.4g}); "
                    f"the file format expects metres: divide them by 1000",
                )
            )
    return out


def inverted(data, which) -> CalibrationData:
    """``data`` with the measurements named in ``which`` (a subset of ``"ABC"``) inverted.

    Every held-still group's A, B, C are inverted with the joint ones (and kept, so that the
    inverted data have the same rows as ``data``).
    """
    keys = ["A", "B", "C"] + [f"{m}_{sfx}" for sfx, _ in HELD_STILL.values() for m in "ABC"]
    flipped = {
        k: inverse_transform(getattr(data, k))
        for k in keys
        if k[0] in which and getattr(data, k) is not None
    }
    return replace(data, **flipped, metadata=dict(data.metadata))


def median_residuals(data, estimate):
    """Median rotation (deg) and translation (mm) residual norms at ``estimate``, and the residuals,
    over the rows the fit used (:func:`fitted_rows`: every row of ``data.measurements()``, the
    joint rows then the paired held-still rows, unless it fitted the joint rows only).

    Returns
    -------
    rotation_deg, translation_mm : float
    r : ndarray, shape (N, 6)
        Tangent residuals (rad, m).
    """
    r = tangent_residuals(*fitted_rows(data, estimate)[0], *estimate.transforms, jacobian=False)[0]
    return (
        float(rad_to_deg(np.median(np.linalg.norm(r[:, :3], axis=1)))),
        float(m_to_mm(np.median(np.linalg.norm(r[:, 3:], axis=1)))),
        r,
    )


def attempt(solve, data):
    """Run ``solve(data)`` quietly.

    Returns
    -------
    estimate : Estimate or None
    error : str or None
        The first line of the message when it raised ``ValueError`` or ``LinAlgError``.
    warnings : list of str
        The messages of the warnings it issued.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            est = solve(data)
        except (ValueError, np.linalg.LinAlgError) as exc:
            return None, str(exc).splitlines()[0] if str(exc) else type(exc).__name__, []
    return est, None, [str(w.message) for w in caught]


#: Calls of ``progress`` by :func:`check_conventions`: one per inversion, one for the refit.
CONVENTION_STEPS = 8


def check_conventions(data, solve, base, better=BETTER, fit=None, progress=None, fits=None):
    """Median residuals for every inversion of A, B, C, and the best one if it fits much better.

    Parameters
    ----------
    data : CalibrationData
    solve : callable
        ``solve(data) -> Estimate``, the calibration to repeat (for example
        ``functools.partial(relax.calibrate, init="dq")``).
    base : (float, float)
        Median rotation (deg) and translation (mm) residuals of the data as given.
    better : float
        Another convention fits much better when both its medians are below this fraction of
        ``base``.
    fit : callable, optional
        A cheaper ``fit(data) -> Estimate`` for the table (for example the closed form
        :func:`relax.sdp.rounding.lift_estimate`); the best inversion it finds is then fitted again
        by ``solve``, whose residuals decide and are reported. An unrefined fit's residuals are no
        smaller than the refined ones, so it can miss a convention only when the refined fit is
        within a factor of ``better`` too; one whose rotation residual exceeds :data:`ROUGH_SLACK`
        times that is not fitted again. Default: ``solve`` for every inversion.
    progress : callable, optional
        Called with a short description :data:`CONVENTION_STEPS` times, after each inversion
        and after the refit (skipped or not).
    fits : dict, optional
        ``{which: Estimate}``, the inversion ``which`` (a tuple of ``"A"``, ``"B"``, ``"C"``)
        already fitted cheaply (all at once, :mod:`relax.diagnostics.rotation_screen`), in place of
        ``fit`` for the table.

    Returns
    -------
    rows : list of dict
        Per inversion ``convention`` (``"inverted A, C"``, ...) and ``median_rotation_deg``,
        ``median_translation_mm``, or ``error`` when it does not solve; ``refined`` True on the
        row that ``solve`` fitted again.
    best : dict or None
        The row that fits much better, if any.
    """
    fit = fit or solve
    step = progress or (lambda what: None)
    rows = []
    for k in range(1, 4):
        for which in itertools.combinations("ABC", k):
            known = (fits or {}).get(which)
            how = fit if known is None else lambda d, e=known: e
            rows.append(_convention_row(data, which, how))
            step(rows[-1]["convention"])
    fits = [r for r in rows if "error" not in r]
    if not fits:
        step("no convention solves")
        return [{k: v for k, v in r.items() if k != "which"} for r in rows], None
    cand = min(
        fits,
        key=lambda r: (
            r["median_rotation_deg"] / max(base[0], 1e-12)
            + r["median_translation_mm"] / max(base[1], 1e-12)
        ),
    )
    if fit is not solve and cand["median_rotation_deg"] < ROUGH_SLACK * better * base[0]:
        i = rows.index(cand)
        refit = _convention_row(data, cand["which"], solve)
        if "error" in refit:  # the closed form's residuals stand: solve could not do better
            refit = cand
        rows[i] = cand = {**refit, "refined": True}
    step("refit of the best")
    for r in rows:
        r.pop("which", None)
    if (
        "error" not in cand
        and cand["median_rotation_deg"] < better * base[0]
        and cand["median_translation_mm"] < better * base[1]
    ):
        return rows, cand
    return rows, None


def _convention_row(data, which, solve):
    """A row of :func:`check_conventions`: ``data`` with ``which`` inverted, fitted by ``solve``."""
    tag = "inverted " + ", ".join(which)
    flipped = inverted(data, which)
    est, err, _ = attempt(solve, flipped)
    if est is None:
        return {"convention": tag, "which": which, "error": err}
    med_r, med_t, _ = median_residuals(flipped, est)
    return {
        "convention": tag,
        "which": which,
        "median_rotation_deg": med_r,
        "median_translation_mm": med_t,
    }
