r"""``handeye``: eye-in-hand robot-world hand-eye, our ML beside OpenCV's five hand-eye methods.

The chain ``"A X B = Y"`` with A gripper->base (the robot's flange pose), X camera->gripper,
B target->camera (the camera's view of a calibration target) and Y target->base. Each trial:
a design of ``n`` poses (:func:`eye_in_hand_design`: the camera 0.3 to 0.8 m from the target,
its optical axis within 35 degrees of the target's normal, any roll about it, aimed at the
target's centre up to ``aim_deg`` per axis), Gaussian right-perturbation noise on B (the camera,
per-axis standard deviations ``camera``) and on A (the robot, ``robot``), then

- OpenCV's ``cv2.calibrateHandEye`` with each of its five methods on the poses
  (``R_gripper2base`` = A, ``R_target2cam`` = B, cam2gripper = X: it forms every pair of
  poses' motions itself); without OpenCV installed, :mod:`baselines.hand_eye`'s solvers of the
  same name (equal to OpenCV's to 1e-15, Tsai to 2e-4 rad, see the tests), and the summary
  says so;
- ours: Shah's closed form on every pose, then the ML refiner of the chain engine on every
  pose (not motion pairs), under two weightings: ``ml-profiled`` (B's scales profiled, A
  taken as exact: what ``relax.calibrate(data, chain="A X B = Y")`` does without a noise
  model), ``ml-vce`` (variance components estimated with X and Y: B's rotation, the common
  translation and A's rotation, :mod:`relax.chain.problem`) and ``ml-true`` (both streams'
  true scales given).

The bound: the Cramér–Rao bound of the design under the true noise model (camera and robot
noise propagated through :func:`relax.chain.problem.stream_covariances`), the inverse Fisher
information at the truth (:func:`studies.chain_sim.chain_bound`). Reported per method: X's
mean rotation error (deg) and translation error (mm) over trials, each over the best of
OpenCV's five, and MSE/CRB (the trace of X's rotation block, resp. translation block, of the
mean squared error of the right perturbation :math:`\log(X^{-1}\hat X)`, over that of the
bound).

:func:`eye_in_hand` is the computation, callable by other studies (``axbycz study chains``).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from baselines.hand_eye import HAND_EYE_SOLVERS, hand_eye_motions
from baselines.hand_eye_chains import SHAH
from relax.chain import Chain, ChainData
from relax.chain.calibrate import refine_chain
from relax.jsonio import dumps
from relax.se3 import inverse_transform, log_se3, make_transform
from relax.so3 import exp_so3
from studies.chain_sim import chain_bound
from studies.simulate import perturb

NAME = "handeye"
HELP = "eye-in-hand A X B = Y: ML on every pose vs OpenCV's five calibrateHandEye methods, MSE/CRB"

CHAIN = "A X B = Y"
#: Camera (B) and robot (A) noise of issue 23's target: per-axis sd (rad, m).
CAMERA = (np.radians(0.1), 0.5e-3)
ROBOT = (np.radians(0.02), 0.1e-3)
OPENCV_METHODS = ("tsai", "park", "horaud", "andreff", "daniilidis")
OURS = ("shah", "ml-profiled", "ml-vce", "ml-true")
#: The truth: X camera->gripper, Y target->base.
X_TRUE = make_transform(exp_so3(np.array([0.1, -0.2, 1.5])), [0.03, -0.05, 0.08])
Y_TRUE = make_transform(exp_so3(np.array([0.0, 0.0, 0.4])), [0.7, 0.1, 0.0])


def eye_in_hand_design(n, rng, aim_deg=3.0, X=X_TRUE, Y=Y_TRUE):
    """Noise-free streams of an eye-in-hand design: ``{"A": gripper->base, "B": target->camera}``.

    Parameters
    ----------
    n : int
    rng : numpy.random.Generator
    aim_deg : float
        Per-axis sd (degrees) of the camera's rotation away from looking at the target's centre.
    X, Y : ndarray, shape (4, 4)

    Returns
    -------
    dict of str to ndarray, shape (n, 4, 4)
    """
    tilt = np.radians(35.0) * np.sqrt(rng.uniform(0.0, 1.0, n))  # uniform over the cap
    azimuth = rng.uniform(0.0, 2 * np.pi, n)
    dist = rng.uniform(0.3, 0.8, n)
    axis = np.stack(
        [np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), np.cos(tilt)], 1
    )
    z = -axis  # the optical axis toward the target's centre
    x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    R = np.stack([x, np.cross(z, x), z], axis=2)
    roll = rng.uniform(-np.pi, np.pi, n)[:, None] * np.array([0.0, 0.0, 1.0])
    R = R @ exp_so3(roll) @ exp_so3(np.radians(aim_deg) * rng.standard_normal((n, 3)))
    cam2target = make_transform(R, dist[:, None] * axis)
    return {
        "A": Y @ cam2target @ inverse_transform(X),
        "B": inverse_transform(cam2target),
    }


def _opencv(A, B):
    """X by each of OpenCV's five methods (or ours of the same name without OpenCV)."""
    try:
        import cv2
    except ImportError:
        M, N, q = hand_eye_motions(A, inverse_transform(B), quaternions=True)
        return {m: HAND_EYE_SOLVERS[m](M, N, quaternions=q) for m in OPENCV_METHODS}, False
    flags = {m: getattr(cv2, f"CALIB_HAND_EYE_{m.upper()}") for m in OPENCV_METHODS}
    out = {}
    for m, flag in flags.items():
        R, t = cv2.calibrateHandEye(
            list(A[:, :3, :3]),
            list(A[:, :3, 3:]),
            list(B[:, :3, :3]),
            list(B[:, :3, 3:]),
            method=flag,
        )
        out[m] = make_transform(R, np.ravel(t))
    return out, True


def trial(clean, rng, camera=CAMERA, robot=ROBOT):
    """X's errors (right perturbations, (6,) each) of every method on one noisy copy of
    ``clean``, and whether OpenCV itself ran."""
    A = perturb(clean["A"], robot, "gaussian", rng)
    B = perturb(clean["B"], camera, "gaussian", rng)
    chain = Chain.parse(CHAIN)
    data = ChainData({"A": A, "B": B})
    found, opencv = _opencv(A, B)
    start = SHAH(data, chain=chain)
    found["shah"] = start["X"]
    found["ml-profiled"] = refine_chain(data, chain, start)["X"]
    found["ml-vce"] = refine_chain(data, chain, start, estimate=("A",))["X"]
    found["ml-true"] = refine_chain(data, chain, start, noise={"B": camera, "A": robot})["X"]
    inv = inverse_transform(X_TRUE)
    return {m: log_se3(inv @ X) for m, X in found.items()}, opencv


def eye_in_hand(trials=200, n=30, seed=0, aim_deg=3.0, camera=CAMERA, robot=ROBOT, designs="each"):
    """Our ML against OpenCV's five hand-eye methods on eye-in-hand designs (module docstring).

    Parameters
    ----------
    trials : int
    n : int
        Poses per data set.
    seed : int
        Trial t draws its design (with ``designs="each"``) and its noise from ``(seed, t)``.
    aim_deg : float
        See :func:`eye_in_hand_design`.
    camera, robot : (float, float)
        Per-axis sd (rad, m) of the B and A noise.
    designs : {"each", "one"}
        A new design per trial (MSE over the mean bound) or one design drawn from ``seed`` with
        only the noise drawn per trial.

    Returns
    -------
    dict
        ``methods``: per method ``rotation_deg``, ``translation_mm`` (mean errors of X),
        ``rotation_vs_best_opencv``, ``translation_vs_best_opencv``, ``mse_over_crb_rotation``,
        ``mse_over_crb_translation``, ``whitened`` (the mean over trials of
        :math:`e^\\top \\mathrm{CRB}^{-1} e / 6` of X's six parameters, each trial under its own
        design's bound: 1 at the bound); ``crb_sd``: the (mean) bound's X sd (deg, mm per axis);
        ``opencv``: whether cv2 ran; the settings; ``cpu_s``.
    """
    if designs not in ("each", "one"):
        raise ValueError(f"Expected `designs` to be 'each' or 'one', got {designs!r}")
    t0 = time.process_time()
    chain, truth = Chain.parse(CHAIN), np.stack([X_TRUE, Y_TRUE])
    scales = {"B": camera, "A": robot}
    errors, opencv, crb, clean, whitened = {}, True, np.zeros((6, 6)), None, {}
    for t in range(trials):
        rng = np.random.default_rng([seed, t])
        if clean is None or designs == "each":
            draw = rng if designs == "each" else np.random.default_rng(seed)
            clean = eye_in_hand_design(n, draw, aim_deg)
            bound = chain_bound(chain, truth, clean, scales)[:6, :6]
        crb += bound / trials
        e, ran = trial(clean, rng, camera, robot)
        opencv &= ran
        for m, v in e.items():
            errors.setdefault(m, []).append(v)
            whitened[m] = whitened.get(m, 0.0) + v @ np.linalg.solve(bound, v) / (6 * trials)
    table = {}
    for m, e in errors.items():
        e = np.array(e)
        mse = e.T @ e / len(e)
        table[m] = {
            "rotation_deg": float(np.degrees(np.linalg.norm(e[:, :3], axis=1)).mean()),
            "translation_mm": float(1e3 * np.linalg.norm(e[:, 3:], axis=1).mean()),
            "mse_over_crb_rotation": float(np.trace(mse[:3, :3]) / np.trace(crb[:3, :3])),
            "mse_over_crb_translation": float(np.trace(mse[3:, 3:]) / np.trace(crb[3:, 3:])),
            "whitened": float(whitened[m]),
        }
    for part in ("rotation_deg", "translation_mm"):
        best = min(table[m][part] for m in OPENCV_METHODS)
        for row in table.values():
            row[f"{part.split('_')[0]}_vs_best_opencv"] = row[part] / best
    sd = np.sqrt(np.diag(crb))
    return {
        "chain": CHAIN,
        "trials": trials,
        "n": n,
        "seed": seed,
        "aim_deg": aim_deg,
        "designs": designs,
        "camera": {"rotation_deg": float(np.degrees(camera[0])), "translation_mm": 1e3 * camera[1]},
        "robot": {"rotation_deg": float(np.degrees(robot[0])), "translation_mm": 1e3 * robot[1]},
        "crb_sd": {
            "rotation_deg": np.degrees(sd[:3]).tolist(),
            "translation_mm": (1e3 * sd[3:]).tolist(),
        },
        "opencv": opencv,
        "methods": table,
        "cpu_s": time.process_time() - t0,
    }


FULL = {"trials": 200, "aims": (3.0, 10.0)}
QUICK = {"trials": 10, "aims": (3.0,)}


def run(out, quick=False, seed=0, jobs=1):
    """Write ``handeye.json`` and ``handeye.csv`` (one row per aim and method) under ``out``."""
    cfg = QUICK if quick else FULL
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results = [eye_in_hand(cfg["trials"], seed=seed, aim_deg=a) for a in cfg["aims"]]
    (out / "handeye.json").write_text(dumps(results))
    cols = (
        "rotation_deg",
        "translation_mm",
        "rotation_vs_best_opencv",
        "translation_vs_best_opencv",
        "mse_over_crb_rotation",
        "mse_over_crb_translation",
        "whitened",
    )
    lines = ["aim_deg,method," + ",".join(cols)]
    for r in results:
        for m, row in r["methods"].items():
            lines.append(f"{r['aim_deg']},{m}," + ",".join(f"{row[c]:.6g}" for c in cols))
    (out / "handeye.csv").write_text("\n".join(lines) + "\n")
    return {"results": results, "files": ["handeye.json", "handeye.csv"]}


if __name__ == "__main__":  # pragma: no cover - a quick look from the shell
    print(json.dumps(eye_in_hand(20), indent=1))
