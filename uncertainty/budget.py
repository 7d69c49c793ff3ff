r"""Accuracy budget: the posterior of X, Y, Z propagated to a target point.

A point :math:`p` given in a frame of the chain is predicted in the navigation
robot's base {B1} through the calibrated transforms, at each measured robot
configuration :math:`(A_i, C_i)`:

==========  =====================================  ==========================
frame       meaning                                prediction in {B1}
==========  =====================================  ==========================
``T``       tool / marker (e.g. the tool tip)      :math:`Y C_i Z p`
``F2``      operation robot flange                 :math:`Y C_i p`
``B2``      operation robot base                   :math:`Y p`
``E``       tracker / camera                       :math:`A_i X p`
==========  =====================================  ==========================

For every posterior draw :math:`(X_s, Y_s, Z_s)` the error is
:math:`e_{s,i} = p_{s,i} - \hat p_i` against the prediction at the estimate;
the calibration's 95 % bound is the 0.95 quantile of :math:`|e|` (a radial
bound, mm), and per axis the equal-tailed 95 % interval.

At use time the robot that carries the point does not reach its commanded pose exactly: a
point predicted through :math:`C` (frames ``T``, ``F2``) moves with the operation robot's pose
error :math:`C\exp(\gamma^\wedge)`, one predicted through :math:`A` (frame ``E``) with the
navigation robot's. For a point :math:`q` in the robot's flange frame the error is
:math:`R(-q^\wedge\omega + v)`, of covariance
:math:`\sigma_r^2(|q|^2 I - qq^\top) + \sigma_t^2 I` in the flange's axes (the rotation
:math:`R` leaves its radial bound unchanged): the robot term is that Gaussian's 95 % radial
bound. Its per-axis scales come, in this order, from ``robot_sd`` (a data sheet), from a noise
model given to the posterior (given) or from the posterior's own draws of the robot's rotation
noise (estimated; its translation noise is not separable from B's, ``docs/noise-model.md``, so
it is 0 unless given). The tracker term is its 95 % radial bound, given (a data sheet), or,
where the tracker is in the loop at use time (``tracker_in_loop``: the target is located through
the tracked marker {T}, as :math:`A_i X B p`) and no bound is given, estimated from B's noise:
the same pose-error Gaussian with B's per-axis scales (the posterior's medians, or a given noise
model) at the point in the marker's frame (:func:`tracker_scales`). The tracker and robot terms
are combined with the calibration term by root-sum-square,

.. math::

    b_{total} = \sqrt{b_{calibration}^2 + b_{tracker}^2 + b_{robot}^2},

which assumes the two errors independent and of similar (near-Gaussian)
shape; :data:`ASSUMPTIONS` states it and the rest, and every report prints them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from relax.data import CalibrationData
from relax.so3 import hat
from relax.units import MM_PER_M

from .posterior import Posterior, draws_to_transforms

__all__ = [
    "FRAMES",
    "ASSUMPTIONS",
    "Budget",
    "accuracy_budget",
    "predict_point",
    "point_jacobian",
    "robot_scales",
    "tracker_scales",
]


#: Frames a target point may be given in, with their meaning.
FRAMES = {
    "T": "tool / marker {T} (e.g. the tool tip), predicted as Y C_i Z p",
    "F2": "operation robot flange {F2}, predicted as Y C_i p",
    "B2": "operation robot base {B2}, predicted as Y p",
    "E": "tracker / camera {E}, predicted as A_i X p",
}

#: The assumptions behind every budget; printed with it.
ASSUMPTIONS = (
    "Calibration error: the spread of the point predicted through posterior draws of X, Y, Z "
    "around its prediction at the estimate, at the measured robot configurations; robot "
    "kinematics (A, C) taken as exact at prediction time unless their noise was part of the model.",
    "Combination rule: root-sum-square of 95 % bounds, "
    "total = sqrt(calibration^2 + tracker^2 + robot^2), "
    "valid for independent errors of similar, near-Gaussian shape (exact for 1-D Gaussians; "
    "approximate for 3-D radial bounds).",
    "The posterior is conditional on the model: Gaussian noise in B's tangent space (plus A and C "
    "noise where given), no outliers, a rigid and time-invariant chain.",
)


def _check(target, frame):
    p = np.asarray(target, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"Expected `target` to be 3 finite coordinates in metres, got {target!r}")
    if frame not in FRAMES:
        raise ValueError(f"Expected `frame` to be one of {tuple(FRAMES)}, got {frame!r}")
    return p


def predict_point(X, Y, Z, A, C, target, frame):
    """The target point in {B1}, shape (S, n, 3).

    For draws X, Y, Z (S, 4, 4) and configurations A, C (n, 4, 4).
    """
    p = np.append(_check(target, frame), 1.0)
    X, Y, Z = (np.asarray(T, dtype=float) for T in (X, Y, Z))
    if frame == "T":
        q = np.einsum("nij,sj->sni", C, Z @ p)
        return np.einsum("sij,snj->sni", Y, q)[..., :3]
    if frame == "F2":
        return np.einsum("sij,nj->sni", Y, C @ p)[..., :3]
    if frame == "B2":
        return np.broadcast_to((Y @ p)[:, None, :3], (Y.shape[0], len(C), 3))
    return np.einsum("nij,sj->sni", A, X @ p)[..., :3]


def point_jacobian(X, Y, Z, A, C, target, frame):
    r"""Derivative (n, 3, 18) of the predicted point with respect to :math:`\delta` at (X, Y, Z).

    With :math:`T\exp(\xi^\wedge)q \approx Tq + R_T(-q^\wedge\omega + v)`.
    """
    p = _check(target, frame)
    n = len(C)
    J = np.zeros((n, 3, 18))

    def block(
        Rleft, q
    ):  # Rleft (n, 3, 3) maps the perturbed frame to {B1}; q (n, 3) the point in it
        return np.concatenate([-Rleft @ hat(q), Rleft], axis=2)

    if frame == "E":
        J[:, :, 0:6] = block(A[:, :3, :3] @ X[:3, :3], np.broadcast_to(p, (n, 3)))
        return J
    if frame == "T":
        CZ = C @ Z
        J[:, :, 12:18] = block((Y @ CZ)[:, :3, :3], np.broadcast_to(p, (n, 3)))
        q = (CZ @ np.append(p, 1.0))[:, :3]
    elif frame == "F2":
        q = (C @ np.append(p, 1.0))[:, :3]
    else:
        q = np.broadcast_to(p, (n, 3))
    J[:, :, 6:12] = block(np.broadcast_to(Y[:3, :3], (n, 3, 3)), q)
    return J


@dataclass(frozen=True)
class Budget:
    """An accuracy budget for one target point (all lengths in mm).

    Attributes
    ----------
    per_pose : ndarray, shape (n, 3)
        Per configuration: calibration 95 % radial bound, RMS error, mean error norm (bias).
    axis_95 : ndarray, shape (n, 3, 2)
        Per configuration, the equal-tailed 95 % interval of each axis of the error in {B1}.
    calibration_95, tracker_95, total_95 : float
        At the worst configuration; total by root-sum-square.
    median_calibration_95 : float
        The median over configurations.
    worst_pose : int
    linear_95 : float
        The same bound from the Laplace covariance propagated linearly (a cross-check).
    """

    target: tuple
    frame: str
    per_pose: np.ndarray
    axis_95: np.ndarray
    calibration_95: float
    median_calibration_95: float
    tracker_95: float
    total_95: float
    worst_pose: int
    linear_95: float
    draws: int
    assumptions: tuple = ASSUMPTIONS
    robot_95: float = 0.0
    robot_source: str = "none: the robot taken as exact at use time"
    tracker_source: str = "given"

    def rows(self):
        """Table rows (label, value in mm)."""
        return [
            ("calibration, 95 % radial bound at the worst configuration", self.calibration_95),
            ("calibration, 95 % radial bound, median configuration", self.median_calibration_95),
            ("calibration, same from the Laplace covariance (linear)", self.linear_95),
            (f"tracker, 95 % radial bound ({self.tracker_source})", self.tracker_95),
            (f"robot pose at use time, 95 % radial bound ({self.robot_source})", self.robot_95),
            ("total, root-sum-square", self.total_95),
        ]

    @property
    def frame_meaning(self) -> str:
        """What the frame is and how the point is predicted (:data:`FRAMES`)."""
        return FRAMES[self.frame]

    def to_dict(self):
        w = self.worst_pose
        return {
            "target_m": list(self.target),
            "frame": self.frame,
            "frame_meaning": self.frame_meaning,
            "calibration_95_mm": self.calibration_95,
            "median_calibration_95_mm": self.median_calibration_95,
            "linear_calibration_95_mm": self.linear_95,
            "tracker_95_mm": self.tracker_95,
            "tracker_source": self.tracker_source,
            "robot_95_mm": self.robot_95,
            "robot_source": self.robot_source,
            "total_95_mm": self.total_95,
            "worst_pose": w,
            "axis_95_mm_at_worst": self.axis_95[w].tolist(),
            "rms_mm_at_worst": float(self.per_pose[w, 1]),
            "draws": self.draws,
            "rule": "total = sqrt(calibration^2 + tracker^2 + robot^2)",
            "assumptions": list(self.assumptions),
        }


def _error_figures(e, level):
    """Per-configuration figures of target-point error draws ``e`` (S, n, 3) in mm: ``per_pose``
    (n, 3) (the radial ``level`` quantile, the RMS error, the mean error's norm), the equal-tailed
    ``level`` interval per axis (n, 3, 2), and the worst configuration's index."""
    radial = np.linalg.norm(e, axis=2)
    a = (1 - level) / 2
    per_pose = np.stack(
        [
            np.quantile(radial, level, axis=0),
            np.sqrt(np.mean(radial**2, axis=0)),
            np.linalg.norm(e.mean(axis=0), axis=1),
        ],
        -1,
    )
    axis = np.moveaxis(np.quantile(e, [a, 1 - a], axis=0), 0, -1)
    return per_pose, axis, int(np.argmax(per_pose[:, 0]))


def _radial_quantile_gaussian(cov, level, rng, draws=20000):
    L = np.linalg.cholesky(cov + 1e-30 * np.eye(3))
    e = rng.standard_normal((draws, 3)) @ L.T
    return float(np.quantile(np.linalg.norm(e, axis=1), level))


#: The robot that carries a point given in each frame at use time (B2: none).
CARRIER = {"T": "C", "F2": "C", "E": "A"}  # E: A_i X p, the point carried by A through X


def _flange_point(Z, p, frame):
    """The point in the flange of the robot that carries it (3,), and that robot, or None."""
    if frame == "T":
        return (np.asarray(Z) @ np.append(p, 1.0))[:3], CARRIER[frame]
    if frame in CARRIER:
        return p, CARRIER[frame]
    return None, None


def robot_scales(posterior: Posterior, robot, robot_sd=None):
    """The robot's per-axis (rotation rad, translation m) pose error and its source.

    Parameters
    ----------
    posterior : Posterior
    robot : {"A", "C"}
    robot_sd : (float, float), optional
        From a data sheet; taken first.

    Returns
    -------
    (float, float) or None, str
    """
    if robot_sd is not None:
        sd = np.asarray(robot_sd, dtype=float)
        if sd.shape != (2,) or not np.all(np.isfinite(sd)) or np.any(sd < 0):
            raise ValueError(
                f"Expected `robot_sd` to be (rotation rad, translation m) >= 0, got {robot_sd!r}"
            )
        return (float(sd[0]), float(sd[1])), "from a data sheet"
    given = posterior.noise
    if given is not None and getattr(given, robot) is not None:
        return getattr(given, robot), "given"
    if posterior.mode == "components":
        col = 2 if robot == "A" else 3
        sd = float(np.median(posterior.noise_samples[:, col]))
        return (sd, 0.0), (
            f"estimated: {robot}'s rotation noise, posterior median; its translation noise is "
            "not separable from B's and is left out"
        )
    return None, "none: the robot taken as exact at use time"


def tracker_scales(posterior: Posterior):
    """B's per-axis (rotation rad, translation m) noise for the tracker term, and its source.

    B is the tracker's measurement of the marker, so its noise is the tracker's at use time.

    Parameters
    ----------
    posterior : Posterior

    Returns
    -------
    (float, float), str
        A given noise model's B scales; else the posterior medians of B's rotation and
        translation scales. With A's and C's noise unknown (``"components"``) the translation
        scale is that of A, B and C together (not separable, ``docs/noise-model.md``): an upper
        bound of B's own, said so in the source.
    """
    given = posterior.noise
    if given is not None:
        return tuple(float(v) for v in given.B), "given: B's noise model"
    if posterior.noise_samples is None:
        raise ValueError("Expected a posterior with B's noise given or estimated, got neither")
    sd = np.median(posterior.noise_samples[:, :2], axis=0)
    source = (
        f"estimated from B's noise: posterior medians {np.rad2deg(sd[0]):.3g} deg, "
        f"{sd[1] * MM_PER_M:.3g} mm"
    )
    if posterior.mode == "components":
        source += " (translation of A, B and C together: an upper bound of the tracker's)"
    return (float(sd[0]), float(sd[1])), source


def _marker_point(Z, p, frame):
    """The target in the tracked marker's frame {T} (3,), where the tracker locates it."""
    if frame == "T":
        return p
    if frame == "F2":  # Z maps {T} to {F2}
        return (np.linalg.inv(np.asarray(Z)) @ np.append(p, 1.0))[:3]
    raise ValueError(
        f"Expected `frame` 'T' or 'F2' with `tracker_in_loop` (a point the tracked marker "
        f"carries), got {frame!r}"
    )


def _robot_term(q, sd, level, rng):
    """95 % radial bound (mm) of the point error ``R(-q^ w + v)`` for a robot pose error ``sd``."""
    q = np.asarray(q, dtype=float)
    cov = sd[0] ** 2 * (q @ q * np.eye(3) - np.outer(q, q)) + sd[1] ** 2 * np.eye(3)
    # rank 2 without translation noise (no error along q): a square root by eigenvalues, not
    # a Cholesky factor, which rounding can make fail
    w, V = np.linalg.eigh(cov * MM_PER_M**2)
    e = rng.standard_normal((20000, 3)) @ (V * np.sqrt(np.maximum(w, 0.0))).T
    return float(np.quantile(np.linalg.norm(e, axis=1), level))


def accuracy_budget(
    posterior: Posterior,
    data: CalibrationData,
    target,
    frame="T",
    tracker_95_mm=None,
    level=0.95,
    max_draws=4000,
    rng=None,
    robot_sd=None,
    tracker_source="given",
    tracker_in_loop=False,
) -> Budget:
    """Propagate posterior draws to a target point and combine with a tracker error.

    Parameters
    ----------
    posterior : Posterior
    data : CalibrationData
        Its joint measurements give the robot configurations (A_i, C_i).
    target : array_like, shape (3,)
        The point in ``frame``, metres.
    frame : {"T", "F2", "B2", "E"}
        See :data:`FRAMES`.
    tracker_95_mm : float, optional
        The tracker's 95 % radial error bound (mm), from its specification. ``None`` (not
        given): estimated from B's noise with ``tracker_in_loop``, else 0.
    level : float
        Credible level of the bounds.
    max_draws : int
        Posterior draws used (evenly spaced subset).
    rng : numpy.random.Generator or int or None
        For the Monte Carlo of the linear cross-check and of the robot term.
    robot_sd : (float, float), optional
        Per-axis pose error (rotation rad, translation m) of the robot that carries the point
        at use time (C for frames ``T`` and ``F2``, A for ``E``), from its data sheet; default
        the posterior's noise model (module docstring).
    tracker_source : str
        Where ``tracker_95_mm`` comes from (for example ``"data sheet"``), for the table.
    tracker_in_loop : bool
        The target is located through the tracker at use time (frames ``T`` and ``F2``, the
        point on the tracked marker): without ``tracker_95_mm`` the tracker term is estimated
        from B's noise (:func:`tracker_scales`).

    Returns
    -------
    Budget
    """
    if type(posterior).__name__ == "ChainPosterior":
        # the frames T, F2, B2, E and the robot and tracker terms are A X B = Y C Z's
        raise ValueError(
            f"Expected a Posterior of 'A X B = Y C Z', got one of {posterior.chain!r}: its "
            f"budget is uncertainty.chain_budget.chain_accuracy_budget (a frame written as a "
            f"prefix of a side of the chain, given tracker and robot bounds)"
        )
    if not isinstance(posterior, Posterior):
        raise ValueError(f"Expected `posterior` to be a Posterior, got {type(posterior).__name__}")
    if not isinstance(data, CalibrationData):
        raise ValueError(f"Expected `data` to be a CalibrationData, got {type(data).__name__}")
    p = _check(target, frame)
    if tracker_95_mm is not None and (not np.isfinite(tracker_95_mm) or tracker_95_mm < 0):
        raise ValueError(
            f"Expected `tracker_95_mm` to be a finite number >= 0, got {tracker_95_mm!r}"
        )
    if not 0 < level < 1:
        raise ValueError(f"Expected `level` in (0, 1), got {level!r}")
    rng = np.random.default_rng(rng)
    S = posterior.samples.shape[0]
    idx = np.linspace(0, S - 1, min(S, int(max_draws))).astype(int)
    Xs, Ys, Zs = draws_to_transforms(posterior.estimate, posterior.samples[idx])
    X, Y, Z = posterior.estimate.transforms
    pts = predict_point(Xs, Ys, Zs, data.A, data.C, p, frame)
    ref = predict_point(X[None], Y[None], Z[None], data.A, data.C, p, frame)[0]
    e = (pts - ref[None]) * MM_PER_M  # (S, n, 3)
    per_pose, axis, w = _error_figures(e, level)
    Jw = point_jacobian(X, Y, Z, data.A[w : w + 1], data.C[w : w + 1], p, frame)[0] * MM_PER_M
    linear = _radial_quantile_gaussian(Jw @ posterior.laplace @ Jw.T, level, rng)
    calib = float(per_pose[w, 0])
    q, robot = _flange_point(Z, p, frame)
    robot_95, robot_source = 0.0, "none: frame B2 is not carried by a robot"
    if robot is not None:
        sd, robot_source = robot_scales(posterior, robot, robot_sd)
        robot_95 = 0.0 if sd is None else _robot_term(q, sd, level, rng)
    tracker_95, tracker_source = _tracker_term(
        posterior, Z, p, frame, tracker_95_mm, tracker_source, tracker_in_loop, level, rng
    )
    return Budget(
        target=tuple(float(v) for v in p),
        frame=frame,
        per_pose=per_pose,
        axis_95=axis,
        calibration_95=calib,
        median_calibration_95=float(np.median(per_pose[:, 0])),
        tracker_95=tracker_95,
        total_95=float(np.sqrt(calib**2 + tracker_95**2 + robot_95**2)),
        worst_pose=w,
        linear_95=linear,
        draws=len(idx),
        robot_95=float(robot_95),
        robot_source=robot_source,
        tracker_source=tracker_source,
    )


def _tracker_term(posterior, Z, p, frame, given_mm, source, in_loop, level, rng):
    """The tracker's 95 % radial bound (mm) and its source (:func:`accuracy_budget`)."""
    q = _marker_point(Z, p, frame) if in_loop else None  # refuses a frame no marker carries
    if given_mm is not None:
        return float(given_mm), (str(source) if given_mm > 0 else "none given")
    if not in_loop:
        return 0.0, "none given"
    sd, source = tracker_scales(posterior)
    return _robot_term(q, sd, level, rng), source
