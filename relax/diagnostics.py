r"""Identifiability, degeneracy and consistency checks for :math:`A_i X B_i = Y C_i Z`.

Two kinds of analysis, both cheap (one residual evaluation, one SVD):

*Motion spread* (data only, before solving). The relative rotations
:math:`R_{A_0}^\top R_{A_i}` of the navigation robot and :math:`R_{C_0}^\top
R_{C_i}` of the operation robot, as rotation vectors in the flange frames, are
decomposed into principal axes. When every rotation of the navigation robot
fixes one axis :math:`k` (:math:`R_{A_i} k = R_{A_0} k` for all i), shifting
:math:`t_X` by :math:`s k` moves every :math:`A_i X` by the same
:math:`s R_{A_0} k`, which a shift of :math:`t_Y` absorbs exactly: X's
translation along k is not determined. Likewise Z's translation along the
operation robot's common axis (a shift of :math:`t_Z` by :math:`s k` moves
:math:`Y C_i Z` by :math:`s R_Y R_{C_0} k`).

*Linearised problem* (at an estimate). The Jacobian of the tangent residuals
:math:`r_i = \log(B_i^{-1}\hat B_i)^\vee` with respect to the right
perturbations :math:`(\delta_X, \delta_Y, \delta_Z)`, rows whitened by the
noise scales and columns equilibrated, is decomposed by the SVD; directions
with relative singular value below :data:`RANK_RTOL` are not observable and
are described in words (which of X, Y, Z, rotation or translation, along
which direction in which frame).

After a fit, :func:`check_consistency` compares the residuals with the noise
that is plausible (given, or :data:`PLAUSIBLE_NOISE`), so that data which no
X, Y, Z explains is reported, never returned as a confident answer.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from .residuals import tangent_residuals
from .so3 import log_so3
from .translation import DegenerateMotionError

__all__ = [
    "DegeneracyWarning", "InconsistentDataWarning", "ConvergenceWarning", "Finding", "MotionSpread", "IdentifiabilityReport",
    "motion_spread", "analyze_motions", "linearised", "check_motions", "check_consistency",
    "check_magnitudes", "describe_null_space", "min_measurements", "predicted_precision", "PLAUSIBLE_NOISE", "AXIS_TOL_DEG", "WEAK_AXIS_DEG", "RANK_RTOL",
]

#: Off-axis rotation spread (RMS, degrees) below which motions count as sharing one axis: robot and tracker
#: rotation noise is typically 0.1-0.5 deg, so a smaller spread cannot be told from noise about one axis.
AXIS_TOL_DEG = 0.5
#: Off-axis spread (RMS, degrees) below which the spread is noted; whether the translation along the axis is
#: then poorly determined depends on n and the noise, which :func:`predicted_precision` weighs.
WEAK_AXIS_DEG = 3.0
#: Relative singular value of the equilibrated, whitened Jacobian below which a direction is unobservable.
RANK_RTOL = 1e-8
#: Condition number above which the linearised problem is reported as ill-conditioned.
COND_WARN = 1e6
#: Per-axis standard deviations (rotation rad, translation m) of the residual that are still plausible
#: for robot kinematics plus an optical tracker when no noise model is given: 1 deg and 5 mm.
PLAUSIBLE_NOISE = (np.radians(1.0), 5e-3)
#: Residuals whose median exceeds this multiple of the plausible median are inconsistent.
CONSISTENCY_FACTOR = 3.0
#: Median of the norm of a 3-vector of independent unit normals, sqrt(chi2_3.ppf(0.5)).
_MEDIAN_NORM3 = 1.5381722544
#: The same for six normals, sqrt(chi2_6.ppf(0.5)).
_MEDIAN_NORM6 = 2.3126004038
#: Translations larger than this (metres) cannot be real robot or tracker poses.
MAX_TRANSLATION_M = 1e4

_FRAMES = {"X": "{F1}", "Y": "{B1}", "Z": "{F2}"}
_ROBOTS = {
    "A": ("navigation robot", "X", "{F1}"),
    "C": ("operation robot", "Z", "{F2}"),
}


class DegeneracyWarning(UserWarning):
    """Some part of X, Y, Z is only weakly determined by the motions."""


class InconsistentDataWarning(UserWarning):
    """No X, Y, Z explains the data within plausible noise."""


class ConvergenceWarning(UserWarning):
    """The refiner stopped at its evaluation cap, before its stop rule was met."""


@dataclass(frozen=True)
class Finding:
    """One diagnostic: ``level`` ``"error"`` (cannot be determined), ``"warning"`` or ``"note"``.

    ``needs_hand_eye`` marks findings that concern only solvers using the
    hand-eye group (the Z0 step).
    """

    level: str
    what: str
    message: str
    needs_hand_eye: bool = False


@dataclass(frozen=True)
class MotionSpread:
    """Principal spreads of a set of rigid motions.

    Attributes
    ----------
    rotation_deg : ndarray, shape (3,)
        RMS rotation (degrees) about the three principal axes of the relative
        rotations, descending.
    axes : ndarray, shape (3, 3)
        The principal axes (rows), in the moving frame (the flange).
    translation_mm : ndarray, shape (3,)
        RMS spread of the translations (mm) along their principal directions, descending.
    n : int
    """

    rotation_deg: np.ndarray
    axes: np.ndarray
    translation_mm: np.ndarray
    n: int

    def to_dict(self):
        return {"rotation_deg": self.rotation_deg.tolist(), "axes": self.axes.tolist(),
                "translation_mm": self.translation_mm.tolist(), "n": self.n}


@dataclass
class IdentifiabilityReport:
    """What the motions (and, at an estimate, the linearised problem) determine."""

    spreads: dict = field(default_factory=dict)
    findings: list = field(default_factory=list)
    singular_values: np.ndarray | None = None
    condition: float | None = None
    null_space: np.ndarray | None = None
    precision: dict | None = None

    def errors(self, hand_eye=True):
        return [f for f in self.findings if f.level == "error" and (hand_eye or not f.needs_hand_eye)]

    def warnings(self, hand_eye=True):
        return [f for f in self.findings if f.level == "warning" and (hand_eye or not f.needs_hand_eye)]

    def notes(self, hand_eye=True):
        return [f for f in self.findings if f.level == "note" and (hand_eye or not f.needs_hand_eye)]

    def to_dict(self):
        out = {
            "spreads": {k: v.to_dict() for k, v in self.spreads.items()},
            "findings": [{"level": f.level, "what": f.what, "message": f.message} for f in self.findings],
        }
        if self.singular_values is not None:
            out["singular_values"] = self.singular_values.tolist()
            out["condition"] = self.condition
            out["null_space_dim"] = 0 if self.null_space is None else int(self.null_space.shape[0])
        if self.precision is not None:
            out["predicted_sd"] = self.precision
        return out


def motion_spread(T) -> MotionSpread:
    """Principal rotation and translation spreads of transforms ``T`` (n, 4, 4).

    Rotations are taken relative to the first one, :math:`\\log(R_0^\\top R_i)`,
    in the moving frame; a set that fixes one axis gives vectors along it
    whatever the reference, so the second spread is zero exactly then.
    """
    T = np.asarray(T, dtype=float)
    n = T.shape[0]
    rot, axes = _principal(log_so3(np.swapaxes(T[:1, :3, :3], 1, 2) @ T[:, :3, :3]))
    tr, _ = _principal(T[:, :3, 3] - T[:, :3, 3].mean(axis=0))
    return MotionSpread(np.degrees(rot), axes, 1e3 * tr, n)


def _principal(w):
    """RMS spreads (3,) along the principal axes (3, 3 rows) of vectors ``w`` (n, 3), descending."""
    w = np.asarray(w, dtype=float)
    # The SVD of w itself (not the eigenvalues of w^T w, whose square roots lose half the digits).
    _, s, Vt = np.linalg.svd(np.linalg.qr(w, mode="r") if len(w) > 3 else w, full_matrices=True)
    return np.r_[s, np.zeros(3 - s.size)] / np.sqrt(len(w)), Vt


def _fmt(v):
    v = np.asarray(v, dtype=float)
    v = v * np.sign(v[np.argmax(np.abs(v))])  # an axis has no sign: show its largest component positive
    return "(" + ", ".join(f"{x:.3f}" for x in v + 0.0) + ")"


def _spread_findings(key, sp, tol_deg, weak_deg, he=False):
    robot, unknown, frame = _ROBOTS[key]
    label = f"the hand-eye group's {robot}" if he else f"the {robot}"
    if he:
        consequence = "the hand-eye step (Z0) cannot determine Z"
    else:
        consequence = None
    out = []
    if sp.n < 2 or sp.rotation_deg[0] < tol_deg:
        msg = (f"{label} ({key}) does not rotate (largest rotation spread {sp.rotation_deg[0]:.3g} deg RMS): "
               + (consequence if he else f"{unknown}'s translation is not determined (only its sum with Y's)"))
        out.append(Finding("error", f"{unknown}.translation", msg, he))
    elif sp.rotation_deg[1] < tol_deg:
        axis = _fmt(sp.axes[0])
        msg = (f"{label}'s rotations ({key}) share one axis, {axis} in its flange frame {frame} "
               f"(off-axis spread {sp.rotation_deg[1]:.3g} deg RMS): "
               + (consequence + " (its rotation about and translation along that axis)" if he
                  else f"{unknown}'s translation along it is not determined"))
        out.append(Finding("error", f"{unknown}.translation", msg, he))
    elif sp.rotation_deg[1] < weak_deg:
        axis = _fmt(sp.axes[0])
        msg = (f"{label}'s rotations ({key}) nearly share one axis, {axis} in {frame} "
               f"(off-axis spread only {sp.rotation_deg[1]:.3g} deg RMS): "
               + ("Z0 from the hand-eye step rests on small rotations" if he
                  else f"{unknown}'s translation along it rests on small rotations"))
        # Whether that matters depends on n and the noise: the predicted precision decides (a note here).
        out.append(Finding("note", f"{unknown}.translation", msg, he))
    return out


def analyze_motions(data, tol_deg=AXIS_TOL_DEG, weak_deg=WEAK_AXIS_DEG) -> IdentifiabilityReport:
    """Motion spreads of A and C (and of the hand-eye group's C and B) with their findings.

    Parameters
    ----------
    data : CalibrationData
    tol_deg, weak_deg : float
        Off-axis spreads (RMS degrees) below which motions share an axis
        (an error: something is not determined) or nearly do (a warning).

    Returns
    -------
    IdentifiabilityReport
        ``spreads`` has keys ``"A"``, ``"C"`` and, with a hand-eye group,
        ``"C_he[g]"`` per still group.
    """
    rep = IdentifiabilityReport()
    if data.n < 3:
        rep.findings.append(Finding(
            "error", "count", f"only {data.n} joint measurement(s): at least 3 are needed to determine X, Y, Z "
            f"(each gives 6 equations for 18 unknowns)"))
    elif data.n == 3:
        rep.findings.append(Finding(
            "warning", "count", "only 3 joint measurements: their 18 equations for the 18 unknowns of X, Y, Z leave "
            "no redundancy (unless Z comes from the hand-eye group), so the residuals cannot reveal a bad "
            "measurement and other exact solutions may exist"))
    for key in ("A", "C"):
        sp = motion_spread(getattr(data, key))
        rep.spreads[key] = sp
        rep.findings += _spread_findings(key, sp, tol_deg, weak_deg)
    if data.has_hand_eye:
        groups = np.unique(data.he_group)
        sps = {}
        for g in groups:
            sps[int(g)] = sp = motion_spread(data.C_he[data.he_group == g])
            rep.spreads[f"C_he[{int(g)}]"] = sp
        # Hand-eye calibration needs two distinct axes over all pairs of all groups: use the best group's
        # spread as a lower bound and pool the rotation vectors for the decision.
        w = np.concatenate([np.degrees(log_so3(np.swapaxes(data.C_he[data.he_group == g][:1, :3, :3], 1, 2)
                                                @ data.C_he[data.he_group == g][:, :3, :3])) for g in groups])
        s, axes = _principal(w)
        pooled = MotionSpread(s, axes, np.zeros(3), len(w))
        if len(w) < 3:
            rep.findings.append(Finding("error", "Z0", f"the hand-eye group has {len(w)} measurement(s): at least 3 "
                                        "(two relative motions about distinct axes) are needed for Z0", True))
        else:
            rep.findings += _spread_findings("C", pooled, tol_deg, weak_deg, he=True)
    return rep


def min_measurements(init, default=3) -> int:
    """The fewest joint measurements initializer ``init`` accepts: its module's ``MIN_MEASUREMENTS``, else ``default``.

    ``default`` is 3: each measurement gives six equations for the 18 unknowns.
    """
    import importlib
    import inspect

    from .registry import get_initializer

    fn = get_initializer(init).load()
    module = inspect.getmodule(fn) or importlib.import_module(fn.__module__)
    return int(getattr(module, "MIN_MEASUREMENTS", default))


def _noise_scales(estimate, noise, r):
    if noise is not None:
        return np.asarray(noise.B, dtype=float)
    rec = getattr(estimate, "diagnostics", {}).get("noise") if estimate is not None else None
    if rec and "B" in rec:
        return np.asarray(rec["B"], dtype=float)
    # Without a noise model the rows are scaled by nominal tracker noise (1 mrad, 1 mm); only the
    # ratio of rotation to translation scale matters for the rank, and columns are equilibrated.
    return np.array([1e-3, 1e-3])


def describe_null_space(N, transforms, rtol=0.1):
    """Plain-language description of unobservable directions ``N`` (k, 18) at ``transforms`` (X, Y, Z).

    Each block (rotation or translation of X, Y or Z) that the null space
    touches is named, with its directions in the block's parent frame (the
    right perturbation of T acts through T's rotation).
    """
    N = np.atleast_2d(N)
    if N.size == 0:
        return []
    parts = []
    scale = np.abs(N).max()
    for b, name in enumerate("XYZ"):
        R = np.asarray(transforms[b])[:3, :3]
        for j, kind in enumerate(("rotation about", "translation along")):
            M = N[:, 6 * b + 3 * j: 6 * b + 3 * j + 3] @ R.T  # directions in the parent frame
            U, s, Vt = np.linalg.svd(M)
            k = int(np.sum(s > rtol * scale))
            if k == 0:
                continue
            what = "rotation" if j == 0 else "translation"
            if k == 3:
                parts.append(f"{name}'s {what} (every direction)")
            elif k == 2:
                parts.append(f"{name}'s {what} perpendicular to {_fmt(Vt[2])} in {_FRAMES[name]}")
            else:
                parts.append(f"{name}'s {kind} {_fmt(Vt[0])} in {_FRAMES[name]}")
    return parts


def linearised(data, estimate, noise=None, rtol=RANK_RTOL) -> IdentifiabilityReport:
    r"""Singular values of the whitened, equilibrated Jacobian at ``estimate``.

    Parameters
    ----------
    data : CalibrationData
    estimate : Estimate or (X, Y, Z)
    noise : NoiseModel, optional
        Row whitening; default the scales in ``estimate.diagnostics["noise"]``,
        else nominal ones.
    rtol : float
        Relative singular value below which a direction is unobservable.

    Returns
    -------
    IdentifiabilityReport
        ``singular_values`` (18,), ``condition``, ``null_space`` (k, 18) in
        the physical coordinates :math:`(\delta_X, \delta_Y, \delta_Z)`, and a
        finding per rank deficiency (error) or ill-conditioning (warning).
    """
    Ts = estimate.transforms if hasattr(estimate, "transforms") else tuple(estimate)
    r, J, _ = tangent_residuals(data.A, data.B, data.C, *Ts)
    sr, st = _noise_scales(estimate if hasattr(estimate, "diagnostics") else None, noise, r)
    w = np.r_[np.full(3, 1.0 / sr), np.full(3, 1.0 / st)]
    W = (J * w[None, :, None]).reshape(-1, 18)
    col = np.linalg.norm(W, axis=0)
    col = np.where(col > 0, col, 1.0)
    if W.shape[0] >= 18:
        # W = Q R: R (18 x 18) has W's singular values and right singular vectors, at a fraction of the cost.
        _, s, Vt = np.linalg.svd(np.linalg.qr(W / col, mode="r"))
    else:  # fewer equations than unknowns: the missing directions are null too
        _, s, Vt = np.linalg.svd(W / col, full_matrices=True)
        s = np.r_[s, np.zeros(18 - s.size)]
    rep = IdentifiabilityReport(singular_values=s)
    rep.condition = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    null = s < rtol * s[0]
    if null.any():
        N = Vt[null] / col  # back to physical coordinates
        N /= np.linalg.norm(N, axis=1, keepdims=True)
        rep.null_space = N
        parts = describe_null_space(N, Ts)
        rep.findings.append(Finding(
            "error", "linearised",
            f"the linearised problem has {int(null.sum())} unobservable direction(s): "
            f"{'; '.join(parts) or 'mixed'} not determined by these motions"))
    elif rep.condition > COND_WARN:
        v = Vt[-1] / col
        parts = describe_null_space(v / np.linalg.norm(v), Ts)
        rep.findings.append(Finding(
            "warning", "linearised",
            f"the linearised problem is ill-conditioned (condition number {rep.condition:.3g}): "
            f"{'; '.join(parts)} poorly determined"))
    return rep


#: A block whose predicted standard deviation along its worst direction exceeds this multiple of its best
#: direction's is reported as poorly determined along that direction.
ANISOTROPY_WARN = 10.0


def predicted_precision(data, estimate, noise=None, ratio=ANISOTROPY_WARN):
    r"""Predicted standard deviations of X, Y, Z along their principal directions, with findings.

    From the inverse Fisher information :math:`(\sum_i J_i^\top\Sigma_i^{-1}J_i)^{-1}` at ``estimate``
    (:func:`uncertainty.laplace.fisher_information`), under ``noise`` or the model the refiner recorded.
    Each rotation and translation block is rotated into its parent frame; a block whose worst direction is
    ``ratio`` times less precise than its best is poorly determined along it (a warning naming the direction
    and both standard deviations).

    Returns
    -------
    precision : dict
        ``{"X": {"rotation_deg": (3,), "rotation_axes": (3, 3), "translation_mm": (3,),
        "translation_axes": (3, 3)}, ...}``, descending, axes as rows.
    findings : list of Finding
    """
    from uncertainty.laplace import fisher_information, recorded_noise  # lazily: relax imports no sibling at load

    model = noise if noise is not None else recorded_noise(data, estimate)
    Ts = estimate.transforms
    info = fisher_information(data.A, data.B, data.C, *Ts, model)
    w = np.linalg.eigvalsh(info)
    if w[0] <= 1e-12 * w[-1]:
        return None, []
    cov = np.linalg.inv(info)
    precision, findings = {}, []
    for b, name in enumerate("XYZ"):
        R = np.asarray(Ts[b])[:3, :3]
        entry = {}
        for j, (kind, unit, scale) in enumerate((("rotation", "deg", np.degrees(1.0)), ("translation", "mm", 1e3))):
            S = R @ cov[6 * b + 3 * j: 6 * b + 3 * j + 3, 6 * b + 3 * j: 6 * b + 3 * j + 3] @ R.T
            lam, V = np.linalg.eigh(S)
            sd = scale * np.sqrt(np.maximum(lam[::-1], 0.0))
            entry[f"{kind}_{unit}"] = sd
            entry[f"{kind}_axes"] = V[:, ::-1].T
            if sd[0] > ratio * max(sd[2], 1e-300):
                along = "about" if j == 0 else "along"
                findings.append(Finding(
                    "warning", f"{name}.{kind}",
                    f"{name}'s {kind} {along} {_fmt(V[:, -1])} in {_FRAMES[name]} is poorly determined by these "
                    f"motions: predicted standard deviation {sd[0]:.3g} {unit}, against {sd[2]:.3g} {unit} in the "
                    f"best direction"))
        precision[name] = entry
    return precision, findings


def _message(findings):
    return "; ".join(f.message for f in findings)


def check_motions(data, needs_hand_eye=True, estimate=None, noise=None, warn=True) -> IdentifiabilityReport:
    """Analyse motions (and the linearised problem at ``estimate``); raise on what cannot be determined.

    Parameters
    ----------
    data : CalibrationData
    needs_hand_eye : bool
        Whether the solver uses the hand-eye group: the group's findings are errors for such a solver and
        are left out otherwise (a solver that ignores the group can proceed).
    estimate : Estimate, optional
        Also check the linearised problem there.
    noise : NoiseModel, optional
    warn : bool
        Emit a :class:`DegeneracyWarning` for the warnings (an ill-conditioned linearised problem, n = 3).

    Raises
    ------
    DegenerateMotionError
        With every error finding in its message.
    """
    rep = analyze_motions(data)
    if estimate is not None and data.n >= 3:
        lin = linearised(data, estimate, noise)
        rep.singular_values, rep.condition, rep.null_space = lin.singular_values, lin.condition, lin.null_space
        # A spread finding already names what the null space is; keep the linearised one only when new.
        spread_errors = [f for f in rep.errors(needs_hand_eye) if not f.needs_hand_eye]
        rep.findings += [f for f in lin.findings if not (spread_errors and f.level == "error")]
    errors = rep.errors(needs_hand_eye)
    if errors:
        raise DegenerateMotionError(f"Degenerate motions: {_message(errors)}")
    if warn:
        for f in rep.warnings(needs_hand_eye):
            warnings.warn(f.message, DegeneracyWarning, stacklevel=3)
    return rep


def check_consistency(data, estimate, noise=None, plausible=PLAUSIBLE_NOISE, factor=CONSISTENCY_FACTOR,
                      inliers=None) -> dict:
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
    inliers : ndarray of bool, shape (n,), optional
        Judge only these (a robust fit's inliers); fewer than half inliers is inconsistent by itself.

    Returns
    -------
    dict
        ``consistent`` (bool), ``median_rotation_deg``, ``median_translation_mm``, ``rms_rotation_deg``,
        ``rms_translation_mm``, ``limit_rotation_deg``, ``limit_translation_mm``, ``inlier_fraction``,
        ``message``.
    """
    Ts = estimate.transforms if hasattr(estimate, "transforms") else tuple(estimate)
    r = tangent_residuals(data.A, data.B, data.C, *Ts, jacobian=False)[0]
    rot, tr = np.linalg.norm(r[:, :3], axis=1), np.linalg.norm(r[:, 3:], axis=1)
    use = np.ones(data.n, bool) if inliers is None else np.asarray(inliers, bool)
    frac = float(use.mean())
    if not use.any():  # no inliers at all: judge (and report) the residuals of every measurement
        use = np.ones(data.n, bool)
    med_r, med_t = float(np.median(rot[use])), float(np.median(tr[use]))
    out = {
        "median_rotation_deg": float(np.degrees(med_r)),
        "median_translation_mm": 1e3 * med_t,
        "rms_rotation_deg": float(np.degrees(np.sqrt(np.mean(rot**2)))),
        "rms_translation_mm": float(1e3 * np.sqrt(np.mean(tr**2))),
        "inlier_fraction": frac,
        "noise": "given" if noise is not None else "plausible default",
    }
    why = []
    if frac < 0.5:
        why.append(f"only {100 * frac:.0f}% of the measurements are inliers")
    if noise is not None:
        # Each residual whitened by its own propagated covariance: e^2 ~ chi^2_6 under the model.
        _, _, P = tangent_residuals(data.A, data.B, data.C, *Ts, jacobian=False)
        L = noise.whitening(data.A, Ts[0], Ts[2], P)
        e = np.linalg.norm(np.einsum("nij,nj->ni", L, r), axis=1)
        med_e = float(np.median(e[use]))
        lim_e = factor * _MEDIAN_NORM6
        out.update(median_whitened=med_e, limit_whitened=lim_e)
        if med_e > lim_e:
            why.append(f"median residuals {out['median_rotation_deg']:.3g} deg and {out['median_translation_mm']:.3g} "
                       f"mm are {med_e / _MEDIAN_NORM6:.3g} times what the given noise explains (limit {factor:g})")
    else:
        lim = factor * _MEDIAN_NORM3 * np.asarray(plausible, dtype=float)
        out.update(limit_rotation_deg=float(np.degrees(lim[0])), limit_translation_mm=float(1e3 * lim[1]))
        if med_r > lim[0] or med_t > lim[1]:
            why.append(f"median residuals {out['median_rotation_deg']:.3g} deg and {out['median_translation_mm']:.3g} "
                       f"mm exceed the plausible {out['limit_rotation_deg']:.3g} deg and "
                       f"{out['limit_translation_mm']:.3g} mm")
    ok = not why
    out["consistent"] = ok
    if ok:
        out["message"] = "residuals within plausible noise"
    else:
        out["message"] = ("no X, Y, Z fits these data: " + "; ".join(why)
                          + " (check frame conventions and units with `axbycz check`, and row correspondence)")
    return out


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
            raise ValueError(f"Expected `{name}` translations in metres below {limit:g}, got up to {big:.3g}")
