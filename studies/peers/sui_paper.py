"""Sui & Ding 2023's simulation (their Figs. 4-6) rebuilt, and the figures it is compared with.

The authors' Julia (GC_DualRobot) does not run here (no Julia), so ``sui`` is compared with the
numbers their paper plots. The design, read from their ``Benchmark/BenchmarkUtils/configAll.jl``
and ``project_utils/AXBYCZ_utils.jl`` (``get_ABC_noiseSₘ``, ``add_noiseSₘ``):

- two UR10 arms (:func:`ur10`), every joint uniform in [-pi, pi], both moving;
- the truths of ``configAll.jl`` (:data:`TRUTH`);
- noise on A, B and C alike: a translation of length ``level_mm (1 + 0.2 (u - 1/2))`` applied in
  the base frame and a rotation of angle ``level_deg (1 + 0.2 (u - 1/2))`` in the body frame
  (``fix=true``, uniform), each about a direction ``(u_1, u_2, u_3) - 1/2`` normalised;
- the error of X, Y, Z against the truth (geodesic angle, translation distance), averaged over
  runs after dropping runs with any error above 0.2 rad or 0.2 m (their plotting script).

:data:`PAPER_FIGURES` holds the "Proposed" curve read off the figures (to about 0.2 units).
"""

from __future__ import annotations

import numpy as np

from relax.data import CalibrationData
from relax.metrics import pose_errors
from relax.residuals import predict_B
from relax.se3 import make_transform
from relax.so3 import exp_so3
from relax.units import deg_to_rad, mm_to_m

from ..robots import DHRobot

__all__ = [
    "ur10",
    "TRUTH",
    "PAPER_FIGURES",
    "READING_ERROR",
    "PAPER_RUNTIME_MS",
    "SOURCE",
    "perturb_fixed",
    "simulate_sui",
    "accuracy",
]

#: Where the figures and the design come from.
SOURCE = (
    "Ssz990220/GC_DualRobot (commit 511150f), Assets/Low Noise Result.png and High Noise "
    "Result.png (the paper's Figs. 4 and 6: mean error over 1000 runs, uniform noise) and "
    "RunTime.png (Fig. 8), design from Benchmark/BenchmarkUtils/configAll.jl"
)

#: The "Proposed" curve at n = 30 and 270: {noise level (deg and mm): {n: ((X, Y, Z) rotation
#: [1e-3 rad], (X, Y, Z) translation [mm])}}, read off the PNGs by the centres of the red
#: markers against the grid lines (reading error about 0.05 at 0.5, 0.2 at 1.8).
PAPER_FIGURES = {
    0.5: {
        30: ((2.65, 2.60, 2.62), (2.84, 2.70, 2.71)),
        270: ((0.83, 0.85, 0.84), (0.89, 0.82, 0.86)),
    },
    1.8: {
        30: ((9.56, 9.44, 9.60), (10.1, 10.0, 9.74)),
        270: ((2.90, 3.00, 3.11), (3.23, 3.08, 3.20)),
    },
}
#: The reading error of :data:`PAPER_FIGURES` per level.
READING_ERROR = {0.5: 0.05, 1.8: 0.2}
#: The paper's Fig. 8 (Assets/RunTime.png, ``Paper_Compute_Speed_Benchmark.jl``): median ms of
#: 100 iterations alone (start and translations excluded), Julia, at n: "Proposed" (their
#: ``katyushaX`` on the rotors) and "Wang" (Wang et al.'s iterative solver, which this toolkit
#: does not have: ``kron`` is its closed-form step). Read to about 0.08 ms.
PAPER_RUNTIME_MS = {
    "Proposed": {30: 0.15, 120: 0.52, 300: 1.45},
    "Wang": {30: 0.73, 120: 2.45, 300: 6.16},
}


def ur10() -> DHRobot:
    """The UR10 of GC_DualRobot's ``utils/UR10.jl`` (standard DH), joints in [-pi, pi]."""
    return DHRobot(
        name="UR10",
        a=mm_to_m(np.array([0.0, -612.0, -572.3, 0.0, 0.0, 0.0])),
        d=mm_to_m(np.array([127.3, 0.0, 0.0, 163.941, 115.7, 92.2])),
        alpha=np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0]),
        qlim=np.tile([-np.pi, np.pi], (6, 1)),
    )


def _rot(axis, angle):
    return make_transform(exp_so3(angle * np.eye(3)[axis]), np.zeros(3))


def _trans(t):
    return make_transform(np.eye(3), mm_to_m(np.asarray(t, dtype=float)))


#: X, Y, Z of ``configAll.jl`` (translations in mm there, metres here).
TRUTH = (
    _trans([0, 0, 270]) @ _rot(0, np.pi / 3) @ _rot(1, np.pi / 6),
    _trans([1700, 0, 200]) @ _rot(2, np.pi) @ _rot(1, -np.pi / 6) @ _rot(0, np.pi / 12),
    _trans([0, 0, 100]) @ _rot(0, np.pi) @ _rot(1, 0.1),
)


def _directions(n, rng):
    v = rng.random((n, 3)) - 0.5
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def perturb_fixed(T, angle, distance, rng):
    """``Trans(d) T Rot(theta)`` with ``|d|, theta`` within 10 % of the levels (``fix=true``).

    Parameters
    ----------
    T : ndarray, shape (n, 4, 4)
    angle, distance : float
        Levels in radians and metres.
    rng : numpy.random.Generator

    Returns
    -------
    ndarray, shape (n, 4, 4)
    """
    n = len(T)
    # The authors draw the translation's direction, its length, the angle, then the axis.
    d = _directions(n, rng) * (distance * (1 + 0.2 * (rng.random(n) - 0.5)))[:, None]
    theta = angle * (1 + 0.2 * (rng.random(n) - 0.5))
    R = make_transform(exp_so3(theta[:, None] * _directions(n, rng)), np.zeros((n, 3)))
    return make_transform(np.eye(3), d) @ T @ R


def simulate_sui(n, level, rng):
    """One data set of the authors' design at noise ``level`` (degrees and millimetres).

    Returns
    -------
    CalibrationData
    """
    rng = np.random.default_rng(rng)
    robot = ur10()
    A = robot.fkine(robot.random_configurations(n, rng))
    C = robot.fkine(robot.random_configurations(n, rng))
    B = predict_B(A, C, *TRUTH)
    angle, dist = deg_to_rad(level), mm_to_m(level)
    noisy = [perturb_fixed(T, angle, dist, rng) for T in (A, B, C)]
    return CalibrationData(*noisy, name=f"sui-2023-{level}")


def accuracy(solve, n, level, runs, seed=0):
    """Mean errors of ``solve(data) -> Estimate`` over ``runs`` data sets, as the paper plots.

    Returns
    -------
    rotation : ndarray, shape (3,)
        Mean X, Y, Z rotation errors [1e-3 rad].
    translation : ndarray, shape (3,)
        Mean translation errors [mm].
    sd : ndarray, shape (2, 3)
        Their standard deviations over the kept runs (same units).
    dropped : int
        Runs with an error above 0.2 rad or 0.2 m (left out, as the authors do).
    """
    errs = []
    for k in range(runs):
        e = pose_errors(solve(simulate_sui(n, level, [seed, k])), TRUTH)
        errs.append([e[name][j] for j in (0, 1) for name in "XYZ"])
    errs = np.array(errs)
    keep = np.all(errs <= 0.2, axis=1)
    kept = 1e3 * errs[keep]
    return (
        kept[:, :3].mean(0),
        kept[:, 3:].mean(0),
        kept.std(0, ddof=1).reshape(2, 3),
        int(np.sum(~keep)),
    )
