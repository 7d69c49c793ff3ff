r"""Identifiability: what the motions determine of :math:`A_i X B_i = Y C_i Z`.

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
which direction in which frame). :func:`predicted_precision` turns the Fisher
information into standard deviations along each block's principal directions.

Findings about a held-still group carry its kind (``Finding.group``); they
concern only the initializers that solve from that group's motions
(``Requirements.motion_groups`` in :mod:`relax.registry`). The count, the spreads of A
and C and the linearised problem are over every measurement row
(:meth:`relax.data.CalibrationData.measurements`: the joint rows and the paired held-still
rows), as the ML refiner uses them.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from ..contracts import noise_model
from ..errors import DegeneracyWarning, DegenerateMotionError
from ..information import fisher_information, recorded_noise
from ..residuals import tangent_residuals
from ..so3 import log_so3
from ..units import DEG_PER_RAD, MM_PER_M, m_to_mm, rad_to_deg
from ..variance.components import _Factors, _model_variances
from .findings import Finding

__all__ = [
    "MotionSpread",
    "IdentifiabilityReport",
    "motion_spread",
    "analyze_motions",
    "linearised",
    "check_motions",
    "describe_null_space",
    "predicted_precision",
    "AXIS_TOL_DEG",
    "WEAK_AXIS_DEG",
    "RANK_RTOL",
    "COND_WARN",
    "ANISOTROPY_WARN",
]

#: Off-axis rotation spread (RMS, degrees) below which motions count as sharing one axis: robot and
#: tracker rotation noise is typically 0.1-0.5 deg, so a smaller spread cannot be told from noise
#: about one axis.
AXIS_TOL_DEG = 0.5
#: Off-axis spread (RMS, degrees) below which the spread is noted; whether the translation along the
#: axis is then poorly determined depends on n and the noise, which :func:`predicted_precision`
#: weighs.
WEAK_AXIS_DEG = 3.0
#: Relative singular value of the equilibrated, whitened Jacobian below which a direction is
#: unobservable.
RANK_RTOL = 1e-8
#: Condition number above which the linearised problem is reported as ill-conditioned.
COND_WARN = 1e6

_FRAMES = {"X": "{F1}", "Y": "{B1}", "Z": "{F2}"}
_ROBOTS = {
    "A": ("navigation robot", "X", "{F1}"),
    "C": ("operation robot", "Z", "{F2}"),
}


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
        return {
            "rotation_deg": self.rotation_deg.tolist(),
            "axes": self.axes.tolist(),
            "translation_mm": self.translation_mm.tolist(),
            "n": self.n,
        }


@dataclass
class IdentifiabilityReport:
    """What the motions (and, at an estimate, the linearised problem) determine."""

    spreads: dict = field(default_factory=dict)
    findings: list = field(default_factory=list)
    singular_values: np.ndarray | None = None
    condition: float | None = None
    null_space: np.ndarray | None = None
    precision: dict | None = None

    def relevant(self, motion_groups=("A",)):
        """The findings that concern a solver using the held-still groups ``motion_groups``."""
        return [f for f in self.findings if f.applies(motion_groups)]

    def errors(self, motion_groups=("A",)):
        return [f for f in self.relevant(motion_groups) if f.level == "error"]

    def warnings(self, motion_groups=("A",)):
        return [f for f in self.relevant(motion_groups) if f.level == "warning"]

    def notes(self, motion_groups=("A",)):
        return [f for f in self.relevant(motion_groups) if f.level == "note"]

    def to_dict(self):
        out = {
            "spreads": {k: v.to_dict() for k, v in self.spreads.items()},
            "findings": [
                {"level": f.level, "what": f.what, "message": f.message} for f in self.findings
            ],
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
    return _spread(T, _relative_rotations(T))


def _relative_rotations(T):
    """:math:`\\log(R_0^\top R_i)` (n, 3) of transforms ``T`` (n, 4, 4), radians."""
    return log_so3(np.swapaxes(T[:1, :3, :3], 1, 2) @ T[:, :3, :3])


def _spread(T, w):
    """:func:`motion_spread` of ``T`` from its relative rotation vectors ``w``."""
    rot, axes = _principal(w)
    tr, _ = _principal(T[:, :3, 3] - T[:, :3, 3].mean(axis=0))
    return MotionSpread(rad_to_deg(rot), axes, m_to_mm(tr), T.shape[0])


def _principal(w):
    """RMS spreads (3,) along the principal axes (3, 3 rows) of vectors ``w`` (n, 3), descending."""
    w = np.asarray(w, dtype=float)
    # The SVD of w itself (not the eigenvalues of w^T w, whose square roots lose half the digits).
    _, s, Vt = np.linalg.svd(np.linalg.qr(w, mode="r") if len(w) > 3 else w, full_matrices=True)
    return np.r_[s, np.zeros(3 - s.size)] / np.sqrt(len(w)), Vt


def _fmt(v):
    v = np.asarray(v, dtype=float)
    v = v * np.sign(
        v[np.argmax(np.abs(v))]
    )  # an axis has no sign: show its largest component positive
    return "(" + ", ".join(f"{x:.3f}" for x in v + 0.0) + ")"


def _spread_findings(key, sp, tol_deg, weak_deg, he=False):
    group = "A" if he else None
    robot, unknown, frame = _ROBOTS[key]
    label = f"the hand-eye group's {robot}" if he else f"the {robot}"
    if he:
        consequence = "the hand-eye step (Z0) cannot determine Z"
    else:
        consequence = None
    out = []
    if sp.n < 2 or sp.rotation_deg[0] < tol_deg:
        msg = (
            f"{label} ({key}) does not rotate "
            f"(largest rotation spread {sp.rotation_deg[0]:.3g} deg RMS): "
            + (
                consequence
                if he
                else f"{unknown}'s translation is not determined (only its sum with Y's)"
            )
        )
        out.append(Finding("error", f"{unknown}.translation", msg, group))
    elif sp.rotation_deg[1] < tol_deg:
        axis = _fmt(sp.axes[0])
        msg = (
            f"{label}'s rotations ({key}) share one axis, {axis} in its flange frame {frame} "
            f"(off-axis spread {sp.rotation_deg[1]:.3g} deg RMS): "
            + (
                consequence + " (its rotation about and translation along that axis)"
                if he
                else f"{unknown}'s translation along it is not determined"
            )
        )
        out.append(Finding("error", f"{unknown}.translation", msg, group))
    elif sp.rotation_deg[1] < weak_deg:
        axis = _fmt(sp.axes[0])
        msg = (
            f"{label}'s rotations ({key}) nearly share one axis, {axis} in {frame} "
            f"(off-axis spread only {sp.rotation_deg[1]:.3g} deg RMS): "
            + (
                "Z0 from the hand-eye step rests on small rotations"
                if he
                else f"{unknown}'s translation along it rests on small rotations"
            )
        )
        # Whether that matters depends on n and the noise: the predicted precision decides (a note
        # here).
        out.append(Finding("note", f"{unknown}.translation", msg, group))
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
        ``spreads`` has keys ``"A"``, ``"C"`` (over every measurement row) and, with a
        hand-eye group, ``"C_he[g]"`` per still group.
    """
    rep = IdentifiabilityReport()
    # Every paired row measures A X B = Y C Z (relax.data): the count and the joint spreads are the
    # refiner's, over all of them; the held-still groups' own spreads follow below.
    rows = data.as_measurements()
    n, what = rows.n, "joint measurement" if rows is data else "measurement"
    if n < 3:
        rep.findings.append(
            Finding(
                "error",
                "count",
                f"only {n} {what}(s): at least 3 are needed to determine X, Y, Z "
                f"(each gives 6 equations for 18 unknowns)",
            )
        )
    elif n == 3:
        rep.findings.append(
            Finding(
                "warning",
                "count",
                f"only 3 {what}s: their 18 equations for the 18 unknowns of X, Y, Z "
                "leave no redundancy (unless Z comes from the hand-eye group), so the residuals "
                "cannot reveal a bad measurement and other exact solutions may exist",
            )
        )
    for key in ("A", "C"):
        sp = motion_spread(getattr(rows, key))
        rep.spreads[key] = sp
        rep.findings += _spread_findings(key, sp, tol_deg, weak_deg)
    if data.has_hand_eye:
        pooled = []
        for g in np.unique(data.he_group):
            T = np.asarray(data.C_he[data.he_group == g], dtype=float)
            pooled.append(_relative_rotations(T))
            rep.spreads[f"C_he[{int(g)}]"] = _spread(T, pooled[-1])
        # Hand-eye calibration needs two distinct axes over all pairs of all groups: use the best
        # group's spread as a lower bound and pool the rotation vectors for the decision.
        w = np.concatenate([rad_to_deg(v) for v in pooled])
        s, axes = _principal(w)
        pooled = MotionSpread(s, axes, np.zeros(3), len(w))
        if len(w) < 3:
            rep.findings.append(
                Finding(
                    "error",
                    "Z0",
                    f"the hand-eye group has {len(w)} measurement(s): at least 3 "
                    "(two relative motions about distinct axes) are needed for Z0",
                    "A",
                )
            )
        else:
            rep.findings += _spread_findings("C", pooled, tol_deg, weak_deg, he=True)
    return rep


def _noise_scales(estimate, noise, r):
    if noise is not None:
        return np.asarray(noise.B, dtype=float)
    recorded = noise_model(estimate) if estimate is not None else None
    if recorded is not None:
        return np.asarray(recorded.B, dtype=float)
    # Without a noise model the rows are scaled by nominal tracker noise (1 mrad, 1 mm); only the
    # ratio of rotation to translation scale matters for the rank, and columns are equilibrated.
    return np.array([1e-3, 1e-3])


def describe_null_space(N, transforms, rtol=0.1):
    """Plain-language description of unobservable directions ``N`` (k, 18) at ``transforms``.

    ``transforms`` are the X, Y, Z at which ``N`` was computed. Each block (rotation or
    translation of X, Y or Z) that the null space touches is named, with its directions in the
    block's parent frame (the right perturbation of T acts through T's rotation).
    """
    N = np.atleast_2d(N)
    if N.size == 0:
        return []
    parts = []
    scale = np.abs(N).max()
    for b, name in enumerate("XYZ"):
        R = np.asarray(transforms[b])[:3, :3]
        for j, kind in enumerate(("rotation about", "translation along")):
            M = N[:, 6 * b + 3 * j : 6 * b + 3 * j + 3] @ R.T  # directions in the parent frame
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
    r, J, _ = tangent_residuals(*data.measurements(), *Ts)
    sr, st = _noise_scales(estimate if hasattr(estimate, "diagnostics") else None, noise, r)
    w = np.r_[np.full(3, 1.0 / sr), np.full(3, 1.0 / st)]
    W = (J * w[None, :, None]).reshape(-1, 18)
    col = np.linalg.norm(W, axis=0)
    col = np.where(col > 0, col, 1.0)
    if W.shape[0] >= 18:
        # W = Q R: R (18 x 18) has W's singular values and right singular vectors, at a fraction of
        # the cost.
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
        rep.findings.append(
            Finding(
                "error",
                "linearised",
                f"the linearised problem has {int(null.sum())} unobservable direction(s): "
                f"{'; '.join(parts) or 'mixed'} not determined by these motions",
            )
        )
    elif rep.condition > COND_WARN:
        v = Vt[-1] / col
        parts = describe_null_space(v / np.linalg.norm(v), Ts)
        rep.findings.append(
            Finding(
                "warning",
                "linearised",
                f"the linearised problem is ill-conditioned "
                f"(condition number {rep.condition:.3g}): "
                f"{'; '.join(parts)} poorly determined",
            )
        )
    return rep


#: A block whose predicted standard deviation along its worst direction exceeds this multiple of its
#: best direction's is reported as poorly determined along that direction.
ANISOTROPY_WARN = 10.0


def predicted_precision(data, estimate, noise=None, ratio=ANISOTROPY_WARN):
    r"""Predicted standard deviations of X, Y, Z along their principal directions, with findings.

    From the inverse Fisher information :math:`(\sum_i J_i^\top\Sigma_i^{-1}J_i)^{-1}` at
    ``estimate`` (:func:`relax.information.fisher_information`), under ``noise`` or the model the
    refiner recorded. Each rotation and translation block is rotated into its parent frame; a block
    whose worst direction is ``ratio`` times less precise than its best is poorly determined along
    it (a warning naming the direction and both standard deviations).

    Returns
    -------
    precision : dict
        ``{"X": {"rotation_deg": (3,), "rotation_axes": (3, 3), "translation_mm": (3,),
        "translation_axes": (3, 3)}, ...}``, descending, axes as rows.
    findings : list of Finding
    """
    model = noise if noise is not None else recorded_noise(data, estimate)
    Ts = estimate.transforms
    info = _information(data, Ts, model)
    w = np.linalg.eigvalsh(info)
    if w[0] <= 1e-12 * w[-1]:
        return None, []
    cov = np.linalg.inv(info)
    precision, findings = {}, []
    for b, name in enumerate("XYZ"):
        R = np.asarray(Ts[b])[:3, :3]
        entry = {}
        for j, (kind, unit, scale) in enumerate(
            (("rotation", "deg", DEG_PER_RAD), ("translation", "mm", MM_PER_M))
        ):
            S = R @ cov[6 * b + 3 * j : 6 * b + 3 * j + 3, 6 * b + 3 * j : 6 * b + 3 * j + 3] @ R.T
            lam, V = np.linalg.eigh(S)
            sd = scale * np.sqrt(np.maximum(lam[::-1], 0.0))
            entry[f"{kind}_{unit}"] = sd
            entry[f"{kind}_axes"] = V[:, ::-1].T
            if sd[0] > ratio * max(sd[2], 1e-300):
                along = "about" if j == 0 else "along"
                findings.append(
                    Finding(
                        "warning",
                        f"{name}.{kind}",
                        f"{name}'s {kind} {along} {_fmt(V[:, -1])} in {_FRAMES[name]} "
                        f"is poorly determined by these motions: "
                        f"predicted standard deviation {sd[0]:.3g} {unit}, "
                        f"against {sd[2]:.3g} {unit} in the best direction",
                    )
                )
        precision[name] = entry
    return precision, findings


def _information(data, Ts, model):
    """:func:`~relax.information.fisher_information` at ``Ts`` under ``model``, with A or C noise
    as :math:`\\sum_i J_i^\top\\Sigma_i^{-1}J_i` from the components' inverse covariances (one
    3x3 inverse per row, :class:`relax.variance.components._Factors`) instead of a Cholesky
    factor and its inverse per row: equal to rounding (measured <= 2.6e-15 relative on the
    bench's sets; n = 10^4 44 -> 27 ms CPU).
    """
    if model.b_only:
        return fisher_information(*data.measurements(), *Ts, model)
    A, B, C = data.measurements()
    _, J, P = tangent_residuals(A, B, C, *Ts)
    W = _Factors.at(Ts[0], Ts[2], P).inverse(_model_variances(model))
    return J.reshape(-1, 18).T @ (W @ J).reshape(-1, 18)


def _message(findings):
    return "; ".join(f.message for f in findings)


def check_motions(
    data, motion_groups=("A",), estimate=None, noise=None, warn=True
) -> IdentifiabilityReport:
    """Analyse the motions and the linearised problem; raise on what cannot be determined.

    The linearised problem is checked at ``estimate`` when one is given.

    Parameters
    ----------
    data : CalibrationData
    motion_groups : tuple of str
        The held-still groups whose motions the solver uses (``Requirements.motion_groups``): their
        findings are errors for such a solver and are left out otherwise (a solver that ignores a
        group can proceed).
    estimate : Estimate, optional
        Also check the linearised problem there.
    noise : NoiseModel, optional
    warn : bool
        Emit a :class:`DegeneracyWarning` for the warnings (an ill-conditioned linearised problem,
        n = 3).

    Raises
    ------
    DegenerateMotionError
        With every error finding in its message.
    """
    rep = analyze_motions(data)
    if estimate is not None and data.n_measurements >= 3:
        lin = linearised(data, estimate, noise)
        rep.singular_values, rep.condition, rep.null_space = (
            lin.singular_values,
            lin.condition,
            lin.null_space,
        )
        # A spread finding already names what the null space is; keep the linearised one only when
        # new.
        spread_errors = [f for f in rep.errors(motion_groups) if f.group is None]
        rep.findings += [f for f in lin.findings if not (spread_errors and f.level == "error")]
    errors = rep.errors(motion_groups)
    if errors:
        raise DegenerateMotionError(f"Degenerate motions: {_message(errors)}")
    if warn:
        for f in rep.warnings(motion_groups):
            warnings.warn(f.message, DegeneracyWarning, stacklevel=3)
    return rep
