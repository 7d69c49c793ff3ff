r"""The accuracy budget of a target point as the GUM (JCGM 100:2008) writes it, checked by JCGM 101.

Measurand: the position :math:`y \in \mathbb R^3` of a target point :math:`p` in the
navigation robot's base {B1}, at one robot configuration :math:`(A_w, C_w)` (by default the
measured configuration where the calibration's contribution is largest), each axis of {B1} a
scalar measurand. Measurement function, by the frame :math:`p` is given in
(:data:`uncertainty.budget.FRAMES`), with the inputs as right perturbations:

==========  ========================================================================
frame       :math:`y`
==========  ========================================================================
``T``       :math:`Y e^{\delta_Y} \, C_w e^{\gamma} \, Z e^{\delta_Z} \, e^{\beta} p`
``F2``      :math:`Y e^{\delta_Y} \, C_w e^{\gamma} \, Z e^{\beta} Z^{-1} p`
``B2``      :math:`Y e^{\delta_Y} p`
``E``       :math:`A_w e^{\alpha} \, X e^{\delta_X} p`
==========  ========================================================================

:math:`\delta` the calibration's estimate error (covariance :math:`\Sigma_\theta`, the
Laplace approximation), :math:`\gamma`, :math:`\alpha` the pose error of the robot that
carries the point at use time (its noise scales), :math:`\beta` the tracker's error on the
marker where the tracker is in the loop (``tracker_in_loop``; B's noise scales). A misfit
found by validation (:mod:`uncertainty.validate`: the predictive region had to grow by
:math:`c > 1`) is one more source, :math:`u^2 = (c^2 - 1)\,u^2_{model}`, every modelled term
scaled alike.

JCGM 100: :math:`u_c^2(y_k) = \sum_{ij} c_{ki} c_{kj} u(x_i, x_j)` with the sensitivities
:math:`c = \partial y/\partial x` at the estimate (the rows per source, plus one row for the
correlation of X, Y and Z, eq. 16); the effective degrees of freedom by Welch–Satterthwaite
(G.4.1), X, Y, Z and their correlation one input (they are estimated together), and the
coverage factor :math:`k = t_{0.975,\nu_{eff}}` (or a stated k = 2); expanded uncertainty
:math:`U = k u_c`. JCGM 101 Monte Carlo: the inputs drawn from their PDFs (Type A inputs as
scaled t with their degrees of freedom, 6.4.9; Type B Gaussian), propagated through the
nonlinear function above, adaptive (7.9: batches of :math:`10^4` until twice the standard
deviation of every batch mean is within the numerical tolerance :math:`\delta`, half a unit in
the second significant digit of :math:`u(y)`) or a stated number of trials, and the GUM result
validated when both endpoints of its interval are within :math:`\delta` of the Monte Carlo's
probabilistically symmetric interval (8.2).

ISO 9283 (manipulating industrial robots, performance criteria): the robot terms are pose
repeatability (RP, the random spread of attained poses); pose accuracy (AP, the systematic
offset between commanded and attained pose) is not in the budget except as far as validation
on held-out configurations of the calibrated workspace finds it (the misfit term), nor are
distance accuracy, path criteria or drift.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial

import numpy as np
from scipy.stats import t as student_t

from relax.se3 import exp_se3
from relax.so3 import hat
from relax.units import DEG_PER_RAD, MM_PER_M

from .budget import FRAMES, _check

__all__ = ["GumBudget", "gum_budget", "ISO_9283"]

#: What the budget includes and leaves out, in ISO 9283's terms.
ISO_9283 = (
    "Included: the robot's random pose error at use time, ISO 9283 pose repeatability (RP), "
    "through the robot noise terms.",
    "Not included: ISO 9283 pose accuracy (AP, the systematic offset of the attained from the "
    "commanded pose), except as far as validation on held-out configurations finds it (the "
    "misfit term, within the calibrated workspace); nor distance accuracy, path criteria, "
    "stabilisation or drift.",
)

_BATCH = 10_000  # JCGM 101 7.9.4: M = max(100 / (1 - p), 10^4) for p = 0.95
_MAX_BATCHES = 100
UNCONVERGED = " (the Monte Carlo's own numerical tolerance not reached in these trials)"


def _block(R, q):
    """d(point)/d(xi) (3, 6) for a right perturbation of a frame of rotation R at point q in it."""
    return np.concatenate([-R @ hat(q), R], axis=1)


@dataclass(frozen=True)
class _Source:
    name: str
    kind: str  # "A" (statistical) or "B"
    J: np.ndarray  # (3, 6k): sensitivities of y to the source's coordinates
    cov: np.ndarray  # (6k, 6k)
    dof: float
    note: str = ""


@dataclass(frozen=True, eq=False)
class GumBudget:
    """A JCGM 100 budget of a target point and its JCGM 101 check (lengths in mm).

    Attributes
    ----------
    rows : list of dict
        One per source: ``source``, ``type``, ``u_rotation_deg`` and ``u_translation_mm``
        (its standard uncertainty per axis), ``lever_arm_mm`` (the sensitivity: mm of the point
        per rad of the source's rotation is the lever arm; 1 mm/mm for translation),
        ``contribution_mm`` (3,) (u_i(y) per axis of {B1}; signed square root for the
        correlation row), ``dof``, ``note``.
    u_c, nu_eff, k, U : ndarray, shape (3,)
        Per axis of {B1}.
    y : ndarray, shape (3,)
        The best estimate of the target in {B1} (mm).
    cov : ndarray, shape (3, 3)
        The combined covariance (mm^2).
    monte_carlo : dict
        JCGM 101: trials, batches, tolerance, mean, u, interval, and the validation of 8.2.
    """

    target: tuple
    frame: str
    pose: int
    rows: list
    y: np.ndarray
    cov: np.ndarray
    u_c: np.ndarray
    nu_eff: np.ndarray
    k: np.ndarray
    U: np.ndarray
    coverage_rule: str
    radial_95: float
    monte_carlo: dict
    iso_9283: tuple = ISO_9283
    notes: tuple = field(default_factory=tuple)

    def to_dict(self) -> dict:
        return {
            "standard": "JCGM 100:2008 (GUM), checked by JCGM 101:2008 (Monte Carlo)",
            "measurand": f"position of the target in {{B1}} at configuration {self.pose}, "
            "each axis a scalar measurand (mm)",
            "target_m": list(self.target),
            "frame": self.frame,
            "frame_meaning": FRAMES[self.frame],
            "pose": self.pose,
            "y_mm": self.y.tolist(),
            "rows": self.rows,
            "combined_standard_uncertainty_mm": self.u_c.tolist(),
            "radial_standard_uncertainty_mm": float(np.sqrt(np.trace(self.cov))),
            "effective_dof": [None if not np.isfinite(v) else float(v) for v in self.nu_eff],
            "coverage_factor": self.k.tolist(),
            "coverage_rule": self.coverage_rule,
            "expanded_uncertainty_mm": self.U.tolist(),
            "radial_95_mm": self.radial_95,
            "covariance_mm2": self.cov.tolist(),
            "monte_carlo": self.monte_carlo,
            "iso_9283": list(self.iso_9283),
            "notes": list(self.notes),
        }

    def lines(self) -> list:
        """The table as text lines."""
        p = self.target
        out = [
            f"GUM budget (JCGM 100) of the target {tuple(round(v * MM_PER_M, 2) for v in p)}"
            f" mm in frame {self.frame}, position in {{B1}} at configuration {self.pose}:",
            f"  {'source':<34}{'type':>5}{'u rot':>9}{'u trans':>9}{'lever':>8}"
            f"{'u_i(x)':>9}{'u_i(y)':>8}{'u_i(z)':>8}{'dof':>8}",
            f"  {'':<34}{'':>5}{'[deg]':>9}{'[mm]':>9}{'[mm]':>8}{'[mm]':>9}{'[mm]':>8}{'[mm]':>8}",
        ]
        for r in self.rows:
            u_r = "" if r["u_rotation_deg"] is None else f"{r['u_rotation_deg']:.4f}"
            u_t = "" if r["u_translation_mm"] is None else f"{r['u_translation_mm']:.4f}"
            lev = "" if r["lever_arm_mm"] is None else f"{r['lever_arm_mm']:.0f}"
            dof = "inf" if r["dof"] is None else f"{r['dof']:.0f}"
            c = r["contribution_mm"]
            out.append(
                f"  {r['source']:<34}{r['type']:>5}{u_r:>9}{u_t:>9}{lev:>8}"
                f"{c[0]:>9.4f}{c[1]:>8.4f}{c[2]:>8.4f}{dof:>8}"
            )
        nu = ["inf" if not np.isfinite(v) else f"{v:.0f}" for v in self.nu_eff]
        out.append(
            "  combined standard uncertainty u_c [mm]  "
            + "  ".join(f"{v:.4f}" for v in self.u_c)
            + f"  (nu_eff {', '.join(nu)})"
        )
        out.append(
            f"  coverage factor k ({self.coverage_rule}) "
            + ", ".join(f"{v:.3f}" for v in self.k)
            + "; expanded U [mm] "
            + ", ".join(f"{v:.4f}" for v in self.U)
            + f"; radial 95 % {self.radial_95:.4f} mm"
        )
        mc = self.monte_carlo
        out.append(
            f"  JCGM 101 Monte Carlo ({mc['trials']} trials, {mc['procedure']}): u "
            + ", ".join(f"{v:.4f}" for v in mc["u_mm"])
            + f" mm; tolerance delta {mc['tolerance_mm']:.2g} mm; endpoint differences "
            + ", ".join(f"{v:.2g}" for v in mc["endpoint_difference_mm"])
            + f" mm: GUM {'validated' if mc['validated'] else 'NOT validated'}"
            + ("" if mc["numerically_converged"] is not False else UNCONVERGED)
        )
        out += [f"  ISO 9283: {s}" for s in self.iso_9283]
        return out


def _sources(
    data, estimate, cov, noise, p, frame, pose, robot_sd, tracker_in_loop, dof_cal, robot_source
):
    X, Y, Z = (np.asarray(T, dtype=float) for T in estimate.transforms)
    A, C = data.A[pose], data.C[pose]
    ph = np.append(p, 1.0)
    J = np.zeros((3, 18))
    robot, tracker, robot_J, tracker_J = None, None, None, None
    if frame == "E":
        J[:, 0:6] = _block((A @ X)[:3, :3], p)
        robot, robot_J = "A", _block(A[:3, :3], (X @ ph)[:3])
    else:
        q = {"T": C @ Z @ ph, "F2": C @ ph, "B2": ph}[frame][:3]
        J[:, 6:12] = _block(Y[:3, :3], q)
        if frame == "T":
            J[:, 12:18] = _block((Y @ C @ Z)[:3, :3], p)
        if frame in ("T", "F2"):
            robot = "C"
            robot_J = _block((Y @ C)[:3, :3], ((Z @ ph)[:3] if frame == "T" else p))
            if tracker_in_loop:
                qm = p if frame == "T" else (np.linalg.inv(Z) @ ph)[:3]
                tracker, tracker_J = "B", _block((Y @ C @ Z)[:3, :3], qm)
    estimated = bool((estimate.diagnostics.get("noise") or {}).get("estimated", True))
    nu_noise = dof_cal if estimated else np.inf
    out = []
    for k, name in enumerate("XYZ"):
        Jk = J[:, 6 * k : 6 * k + 6]
        out.append(
            _Source(
                f"{name} estimate",
                "A",
                Jk,
                cov[6 * k : 6 * k + 6, 6 * k : 6 * k + 6],
                dof_cal,
                "" if np.any(Jk) else "not in this measurement function",
            )
        )
    carriers = {"A": "navigation robot (A) noise at use", "C": "operation robot (C) noise at use"}
    for key in ("A", "C"):
        if key == robot:
            sd, nu, note = _robot_sd(noise, key, robot_sd, nu_noise, robot_source)
            out.append(
                _Source(
                    carriers[key],
                    "A" if np.isfinite(nu) else "B",
                    robot_J,
                    np.diag(np.repeat(np.square(sd), 3)),
                    nu,
                    note,
                )
            )
        else:
            out.append(
                _Source(
                    carriers[key],
                    "B",
                    np.zeros((3, 6)),
                    np.zeros((6, 6)),
                    np.inf,
                    "not in this measurement function",
                )
            )
    if tracker is not None:
        sd = np.asarray(noise.B, dtype=float)
        out.append(
            _Source(
                "tracker (B) noise at use",
                "A" if np.isfinite(nu_noise) else "B",
                tracker_J,
                np.diag(np.repeat(sd**2, 3)),
                nu_noise,
                "B's noise scales" + (" (estimated)" if estimated else " (given)"),
            )
        )
    else:
        out.append(
            _Source(
                "tracker (B) noise at use",
                "B",
                np.zeros((3, 6)),
                np.zeros((6, 6)),
                np.inf,
                "tracker not in the loop at use time",
            )
        )
    return J, out


def _robot_sd(noise, key, robot_sd, nu_noise, source="from a data sheet"):
    if robot_sd is not None:
        return np.asarray(robot_sd, dtype=float), np.inf, source
    sd = getattr(noise, key)
    if sd is None or not np.any(sd):
        return np.zeros(2), np.inf, "none in the noise model: the robot taken as exact"
    return np.asarray(sd, dtype=float), nu_noise, "the noise model's"


def _lever(J):
    """The sensitivity of a source: the lever arm (mm per rad of rotation), 0 if not involved."""
    return float(np.linalg.norm(J[:, :3], 2)) * MM_PER_M


def gum_budget(
    data,
    estimate,
    cov,
    noise,
    target,
    frame="T",
    *,
    pose=None,
    robot_sd=None,
    robot_source="from a data sheet",
    tracker_in_loop=False,
    misfit=None,
    coverage="ws",
    level=0.95,
    trials="adaptive",
    digits=2,
    rng=None,
) -> GumBudget:
    """The JCGM 100 budget of a target point, with its JCGM 101 Monte Carlo check.

    Parameters
    ----------
    data : CalibrationData
        Its joint configurations (A_i, C_i); ``data.n`` sets the degrees of freedom.
    estimate : Estimate
    cov : ndarray, shape (18, 18)
        Covariance of the estimate's tangent coordinates (the Laplace approximation, rad, m).
    noise : NoiseModel
        Noise scales (B's for the tracker, A's or C's for the robot at use time).
    target : array_like, shape (3,)
        Metres, in ``frame``.
    frame : {"T", "F2", "B2", "E"}
    pose : int, optional
        The configuration; default the one where the calibration's contribution is largest.
    robot_sd : (float, float), optional
        Robot pose repeatability (rad, m per axis) from a data sheet (Type B).
    robot_source : str
        Where ``robot_sd`` came from, as the row states it (the accuracy budget's estimate of
        the robot's noise, say, rather than a data sheet).
    tracker_in_loop : bool
        The target located through the tracker at use time (frames T, F2).
    misfit : (float, float), optional
        Validation's widening factor and its standard deviation (the larger of rotation's and
        translation's): a source when above 1.
    coverage : {"ws", 2.0}
        k from Welch–Satterthwaite, or a stated k.
    level : float
        Coverage probability (0.95).
    trials : "adaptive" or int
        JCGM 101 trials: the adaptive procedure, or a stated number.
    digits : int
        Significant digits of u(y) behind the numerical tolerance (JCGM 101 7.9.2).
    rng : numpy.random.Generator or int or None

    Returns
    -------
    GumBudget
    """
    p = _check(target, frame)
    cov = np.asarray(cov, dtype=float)
    if cov.shape != (18, 18):
        raise ValueError(f"Expected `cov` to have shape (18, 18), got {cov.shape}")
    if coverage != "ws" and not (np.isfinite(coverage) and coverage > 0):
        raise ValueError(f"Expected `coverage` 'ws' or a positive k, got {coverage!r}")
    if trials != "adaptive" and int(trials) < 1000:
        raise ValueError(f"Expected `trials` 'adaptive' or >= 1000, got {trials!r}")
    rng = np.random.default_rng(rng)
    X, Y, Z = estimate.transforms
    if pose is None:  # where the calibration's contribution is largest
        from .budget import point_jacobian

        Jall = point_jacobian(X, Y, Z, data.A, data.C, p, frame)
        pose = int(np.argmax(np.einsum("nij,jk,nik->n", Jall, cov, Jall)))
    if not 0 <= int(pose) < data.n:
        raise ValueError(f"Expected `pose` in [0, {data.n}), got {pose!r}")
    pose = int(pose)
    dof_cal = float(3 * data.n - 9)  # residual components per scale minus the fit's share
    J, sources = _sources(
        data, estimate, cov, noise, p, frame, pose, robot_sd, tracker_in_loop, dof_cal, robot_source
    )
    f2 = MM_PER_M**2
    rows, var_terms, nus = [], [], []
    for s in sources:
        V = s.J @ s.cov @ s.J.T * f2
        sd = np.sqrt(np.diag(s.cov))
        rows.append(
            {
                "source": s.name,
                "type": s.kind,
                "u_rotation_deg": float(np.sqrt(np.mean(sd[:3] ** 2)) * DEG_PER_RAD),
                "u_translation_mm": float(np.sqrt(np.mean(sd[3:] ** 2)) * MM_PER_M),
                "lever_arm_mm": _lever(s.J),
                "contribution_mm": np.sqrt(np.diag(V)).tolist(),
                "dof": None if not np.isfinite(s.dof) else s.dof,
                "note": s.note,
            }
        )
    cal = J @ cov @ J.T * f2
    blocks = sum(sources[k].J @ sources[k].cov @ sources[k].J.T for k in range(3)) * f2
    corr = np.diag(cal - blocks)
    rows.append(
        {
            "source": "correlation of X, Y, Z (eq. 16)",
            "type": "A",
            "u_rotation_deg": None,
            "u_translation_mm": None,
            "lever_arm_mm": None,
            "contribution_mm": (np.sign(corr) * np.sqrt(np.abs(corr))).tolist(),
            "dof": dof_cal,
            "note": "twice the covariance terms; signed square root",
        }
    )
    use = [s.J @ s.cov @ s.J.T * f2 for s in sources[3:]]
    modelled = cal + sum(use)
    var_terms = [np.diag(cal)] + [np.diag(u) for u in use]
    nus = [dof_cal] + [s.dof for s in sources[3:]]
    c, c_sd = (1.0, 0.0) if misfit is None else (float(misfit[0]), float(misfit[1]))
    mis = max(c * c - 1.0, 0.0) * modelled
    nu_m = np.inf
    if misfit is not None:
        s2 = max(c * c - 1.0, 0.0)
        nu_m = 0.5 * (s2 / (c * c_sd)) ** 2 if s2 > 0 and c_sd > 0 else np.inf  # G.4.2
        rows.append(
            {
                "source": "model misfit (validation)",
                "type": "A",
                "u_rotation_deg": None,
                "u_translation_mm": None,
                "lever_arm_mm": None,
                "contribution_mm": np.sqrt(np.diag(mis)).tolist(),
                "dof": None if not np.isfinite(nu_m) else float(nu_m),
                "note": f"widening x{c:.3f} (sd {c_sd:.3f}) of the held-out predictive region: "
                "(c^2 - 1) times the modelled variance" + ("" if c > 1 else "; none (c <= 1)"),
            }
        )
        var_terms.append(np.diag(mis))
        nus.append(nu_m)
    total = modelled + mis
    u_c = np.sqrt(np.diag(total))
    ws = sum((v**2 / n for v, n in zip(var_terms, nus) if np.isfinite(n)), np.zeros(3))
    # G.4.1; no finite-dof term (every input Type B, or their variance 0): infinite
    nu_eff = np.divide(u_c**4, ws, out=np.full(3, np.inf), where=ws > 0)
    if coverage == "ws":
        k = student_t.ppf(0.5 + level / 2, np.minimum(nu_eff, 1e9))
        rule = "Welch-Satterthwaite, t quantile"
    else:
        k = np.full(3, float(coverage))
        rule = f"k = {float(coverage):g} stated"
    U = k * u_c
    y = _point(estimate, data, pose, p, frame, None) * MM_PER_M
    z = rng.standard_normal((200_000, 3)) @ np.linalg.cholesky(total + 1e-18 * np.eye(3)).T
    radial = float(np.quantile(np.linalg.norm(z, axis=1), level))
    # the Monte Carlo's inputs: each a covariance and its degrees of freedom (inf: Gaussian)
    inputs = {"XYZ": (cov, dof_cal), "misfit": (mis, nu_m)}
    inputs.update({key: (s.cov, s.dof) for key, s in zip("ACB", sources[3:6])})
    point = partial(_point, estimate, data, pose, p, frame)
    mc = _monte_carlo(point, inputs, (y, U, u_c), level, trials, digits, rng)
    return GumBudget(
        target=tuple(float(v) for v in p),
        frame=frame,
        pose=pose,
        rows=rows,
        y=y,
        cov=total,
        u_c=u_c,
        nu_eff=nu_eff,
        k=k,
        U=U,
        coverage_rule=rule,
        radial_95=radial,
        monte_carlo=mc,
    )


def _point(estimate, data, pose, p, frame, xi):
    """The measurement function: y (M, 3) in metres for input draws ``xi`` (dict of (M, 6))."""
    X, Y, Z = (np.asarray(T, dtype=float) for T in estimate.transforms)
    A, C = data.A[pose], data.C[pose]
    v = np.append(p, 1.0)
    # right to left: v <- T exp(xi_key) v; an input without draws (or xi None) is the identity
    steps = {
        "T": ((np.eye(4), "B"), (Z, "Z"), (C, "C"), (Y, "Y")),
        "F2": ((Z, "B"), (C, "C"), (Y, "Y")),
        "B2": ((Y, "Y"),),
        "E": ((X, "X"), (A, "A")),
    }[frame]
    if frame == "F2":
        v = np.linalg.solve(Z, v)
    xi = {} if xi is None else xi
    for T, key in steps:
        if key in xi:
            v = np.einsum("mij,mj->mi" if v.ndim == 2 else "mij,j->mi", exp_se3(xi[key]), v)
        v = v @ T.T
    return v[..., :3]


def _draw(cov, nu, M, rng):
    """M draws (M, d) of N(0, cov), or of the scaled t with ``nu`` degrees of freedom (6.4.9)."""
    d = cov.shape[0]
    w, V = np.linalg.eigh(cov)
    x = rng.standard_normal((M, d)) @ (V * np.sqrt(np.maximum(w, 0.0))).T
    if np.isfinite(nu):
        x *= np.sqrt(nu / rng.chisquare(nu, (M, 1)))
    return x


def _tolerance(u, digits):
    """JCGM 101 7.9.2: u = c 10^l with ``digits`` significant digits; delta = 10^l / 2."""
    u = float(np.min(u))
    ell = np.floor(np.log10(u)) - (digits - 1)
    return 0.5 * 10.0**ell


def _monte_carlo(point, inputs, gum, level, trials, digits, rng):
    """JCGM 101: ``point(xi)`` (M, 3) for drawn ``inputs`` against the GUM's ``(y, U, u_c)``."""
    y0, U, u_c = gum
    a = (1 - level) / 2
    delta = _tolerance(u_c, digits)
    cov, dof_cal = inputs["XYZ"]
    mis, nu_m = inputs["misfit"]
    use = {key: inputs[key] for key in "ACB"}

    def batch(M):
        d = _draw(cov, dof_cal, M, rng)
        xi = {"X": d[:, 0:6], "Y": d[:, 6:12], "Z": d[:, 12:18]}
        for key, (c, nu) in use.items():
            if np.any(c):
                xi[key] = _draw(c, nu, M, rng)
        yy = point(xi) * MM_PER_M
        if np.any(mis):  # a scaled t with the misfit's degrees of freedom, as the GUM's k
            yy = yy + _draw(mis, nu_m, M, rng)
        lo, hi = np.quantile(yy, [a, 1 - a], axis=0)
        return np.stack([yy.mean(0), yy.std(0, ddof=1), lo, hi]), yy

    results, pooled = [], []
    M = _BATCH if trials == "adaptive" else int(trials)
    n_batches = _MAX_BATCHES if trials == "adaptive" else max(1, M // _BATCH)
    per = _BATCH if trials == "adaptive" else M // n_batches
    converged = False
    for h in range(n_batches):
        r, yy = batch(per)
        results.append(r)
        pooled.append(yy)
        if trials == "adaptive" and h >= 1:
            s = np.std(results, axis=0, ddof=1) / np.sqrt(len(results))
            if np.all(2 * s <= delta):
                converged = True
                break
    yy = np.concatenate(pooled)
    lo, hi = np.quantile(yy, [a, 1 - a], axis=0)
    s = np.std(results, axis=0, ddof=1) / np.sqrt(len(results)) if len(results) > 1 else None
    converged = converged or (s is not None and bool(np.all(2 * s <= delta)))
    diff = np.maximum(np.abs(y0 - U - lo), np.abs(y0 + U - hi))
    return {
        "procedure": "adaptive (JCGM 101 7.9)" if trials == "adaptive" else "stated trials",
        "trials": int(len(yy)),
        "batches": len(results),
        "numerically_converged": bool(converged) if s is not None else None,
        "numerical_sd_mm": None if s is None else s.tolist(),
        "tolerance_mm": delta,
        "tolerance_rule": f"half a unit in the {digits}nd significant digit of the smallest u_c "
        "(JCGM 101 7.9.2)",
        "mean_mm": yy.mean(0).tolist(),
        "u_mm": yy.std(0, ddof=1).tolist(),
        "interval_mm": np.stack([lo, hi], -1).tolist(),
        "radial_95_mm": float(np.quantile(np.linalg.norm(yy - y0, axis=1), level)),
        "endpoint_difference_mm": diff.tolist(),
        "validated": bool(np.all(diff <= delta)),
        "validation_rule": "|y - U - y_low| and |y + U - y_high| <= delta per axis (JCGM 101 8.2)",
    }
