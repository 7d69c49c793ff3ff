"""Robot-world hand-eye: Shah and Li against cv2.calibrateRobotWorldHandEye, the hand-eye solvers
as chain initializers against cv2.calibrateHandEye, exact recovery on every chain they serve.

OpenCV's arguments, mapped (``docs/chains.md``):

- ``calibrateRobotWorldHandEye(R_world2cam, t_world2cam, R_base2gripper, t_base2gripper)``
  solves ``world2cam_i base2world = gripper2cam base2gripper_i``: our ``"A X = Y B"`` with
  A = world2cam, B = base2gripper, X = base2world, Y = gripper2cam.
- ``calibrateHandEye(R_gripper2base, ..., R_target2cam, ...)`` (eye-in-hand) assumes
  ``gripper2base_i cam2gripper target2cam_i`` constant: our ``"A X B = Y"`` with
  A = gripper2base, B = target2cam, X = cam2gripper, Y = target2base.
"""

import tomllib
from importlib import import_module
from pathlib import Path

import numpy as np
import pytest

import relax
from baselines.hand_eye_chains import HAND_EYE_CHAIN, ROBOT_WORLD_CHAINS, robot_world_streams
from baselines.robot_world import li, shah
from relax.chain import Chain, ChainData, ChainKernel
from relax.errors import DegenerateMotionError
from relax.registry import auto_plan, initializers, register_initializer
from relax.se3 import exp_se3, inverse_transform, make_transform
from relax.so3 import exp_so3, rotation_angle
from studies.simulate import perturb

cv2 = pytest.importorskip("cv2")

ROOT = Path(__file__).resolve().parents[3]
NEW = ("tsai", "park", "horaud", "andreff", "daniilidis", "shah", "li")
_SCALE = np.array([1, 1, 1, 0.3, 0.3, 0.3])


@pytest.fixture(scope="module", autouse=True)
def registered():
    """The entry points of pyproject.toml, registered where the installed package predates them
    (the shared environment is installed from another checkout)."""
    eps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["entry-points"]
    eps = eps["axbycz.initializers"]
    have = initializers()
    for name in NEW:
        module, attr = eps[name].split(":")
        spec = getattr(import_module(module), attr)
        assert spec.name == name
        if name not in have:
            register_initializer(spec)
    return eps


def err(T, U):
    D = inverse_transform(U) @ T
    return float(rotation_angle(D[:3, :3])), float(np.linalg.norm(T[:3, 3] - U[:3, 3]))


def robot_world(n, rng, noise=None):
    """A_i X = Y B_i: random poses A, truths X, Y, B solved (then noise on B)."""
    X, Y = exp_se3(rng.normal(size=(2, 6)) * _SCALE)
    A = exp_se3(rng.normal(size=(n, 6)) * _SCALE)
    B = perturb(inverse_transform(Y) @ A @ X, noise, "gaussian", rng)
    return A, B, X, Y


def opencv_robot_world(A, B, method):
    R1, t1, R2, t2 = cv2.calibrateRobotWorldHandEye(
        list(A[:, :3, :3]),
        list(A[:, :3, 3:]),
        list(B[:, :3, :3]),
        list(B[:, :3, 3:]),
        method=method,
    )
    return make_transform(R1, np.ravel(t1)), make_transform(R2, np.ravel(t2))


SOLVERS = {"shah": (shah, "SHAH"), "li": (li, "LI")}


@pytest.mark.parametrize("name", sorted(SOLVERS))
@pytest.mark.parametrize("seed", [0, 1])
def test_robot_world_exact_and_equal_to_opencv(name, seed):
    solver, flag = SOLVERS[name]
    flag = getattr(cv2, f"CALIB_ROBOT_WORLD_HAND_EYE_{flag}")
    rng = np.random.default_rng(seed)
    A, B, X, Y = robot_world(20, rng)
    Xh, Yh = solver(A, B)
    assert max(err(Xh, X) + err(Yh, Y)) < 1e-12
    # noisy: same equations as OpenCV's, so the same result to rounding; both near the truth
    A, B, X, Y = robot_world(20, rng, noise=(0.01, 0.003))
    (Xh, Yh), (Xc, Yc) = solver(A, B), opencv_robot_world(A, B, flag)
    assert max(err(Xh, Xc) + err(Yh, Yc)) < 1e-10
    assert max(err(Xh, X)[0], err(Yh, Y)[0]) < 0.02


def test_robot_world_refuses_single_axis_rotations_and_bad_shapes():
    rng = np.random.default_rng(3)
    axis = np.array([0.0, 0.0, 1.0])
    A = make_transform(exp_so3(np.outer(rng.uniform(0.2, 2, 8), axis)), rng.normal(size=(8, 3)))
    X, Y = exp_se3(rng.normal(size=(2, 6)))
    B = inverse_transform(Y) @ A @ X
    for solver in (shah, li):
        with pytest.raises(DegenerateMotionError, match="undetermined|singular"):
            solver(A, B)
        with pytest.raises(ValueError, match=r"`A` to have shape \(n, 4, 4\)"):
            solver(A[:, :3], B)
        with pytest.raises(DegenerateMotionError, match="at least 3"):
            solver(A[:2], B[:2])


def chain_streams(equation, n, rng):
    """Noise-free streams of a chain (the measured one solved from the others) and its truth."""
    chain = Chain.parse(equation)
    U = exp_se3(rng.normal(size=(len(chain.unknowns), 6)) * _SCALE)
    streams = {s: exp_se3(rng.normal(size=(n, 6)) * _SCALE) for s in chain.streams}
    streams[chain.measured] = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    streams[chain.measured] = ChainKernel(chain, streams).predict(U)
    return chain, U, streams


@pytest.mark.parametrize("name", NEW)
@pytest.mark.parametrize("equation", (HAND_EYE_CHAIN, *ROBOT_WORLD_CHAINS))
def test_initializers_exact_on_every_chain_they_serve(name, equation):
    spec = initializers()[name]
    chain, U, streams = chain_streams(equation, 12, np.random.default_rng(4))
    if not spec.requirements.serves(chain):
        assert name in ("shah", "li") and equation == HAND_EYE_CHAIN
        with pytest.raises(ValueError, match="initializer of"):
            relax.calibrate(ChainData(streams), chain=equation, init=name)
        return
    est = spec(ChainData(streams), chain=chain)
    assert est.method == name and tuple(est.unknowns) == chain.unknowns
    assert np.abs(est.transforms - U).max() < 1e-9
    refined = relax.calibrate(ChainData(streams), chain=equation, init=name)
    assert refined.method == f"{name}+ml" and np.abs(refined.transforms - U).max() < 1e-9


def test_auto_ranks_the_published_solvers_above_linear():
    rng = np.random.default_rng(5)
    for equation, first in (("A X B = Y", "shah"), ("A X = Y B", "shah"), ("A X = X B", "park")):
        chain, _, streams = chain_streams(equation, 10, rng)
        order = [s.name for s in auto_plan(ChainData(streams), chain)[0]]
        assert order[0] == first and order.index("linear") > max(
            order.index(n) for n in NEW if n in order
        )
        est = relax.calibrate(ChainData(streams), chain=equation)
        assert est.diagnostics["init_choice"]["used"] == first


def test_eye_in_hand_is_robot_world_with_b_inverted():
    # A X B = Y  <=>  A X = Y B^-1, and OpenCV's calibrateRobotWorldHandEye takes the chain
    # inverted, B Y^-1 = X^-1 A^-1: world2cam = B (target2cam), base2gripper = A^-1, and returns
    # base2world = Y^-1, gripper2cam = X^-1. Noise-free all agree exactly; with noise the
    # rotations still do (the same bilinear problem, transposed), the translations are least
    # squares in other frames, so they differ by a fraction of the noise.
    rng = np.random.default_rng(6)
    chain, U, streams = chain_streams("A X B = Y", 15, rng)
    for noise in (None, (0.005, 0.002)):
        noisy = {**streams, "B": perturb(streams["B"], noise, "gaussian", rng)}
        A1, B1 = robot_world_streams(chain, noisy)
        np.testing.assert_allclose(B1, inverse_transform(noisy["B"]), atol=1e-15)
        X, Y = shah(A1, B1)
        Xw, Yw = opencv_robot_world(
            noisy["B"], inverse_transform(noisy["A"]), cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH
        )
        (rx, tx), (ry, ty) = err(X, inverse_transform(Yw)), err(Y, inverse_transform(Xw))
        assert max(rx, ry) < 1e-10
        assert max(tx, ty) < (1e-10 if noise is None else 2e-3)
        if noise is None:
            assert max(err(X, U[0]) + err(Y, U[1])) < 1e-10
    with pytest.raises(ValueError, match="Expected `chain`"):
        robot_world_streams(Chain.parse("A X = X B"), streams)


HAND_EYE = ("tsai", "park", "horaud", "andreff", "daniilidis")


@pytest.mark.parametrize("name", HAND_EYE)
def test_hand_eye_initializers_on_poses_equal_opencv(name):
    # eye-in-hand poses with rotations below 120 degrees between any two (trace > 0: every
    # quaternion sign convention agrees); OpenCV forms the pairs i < j as Hg_j^-1 Hg_i, ours
    # j < i, so the poses go to OpenCV in reverse order and the motions are the same
    rng = np.random.default_rng(7)
    X, Y = exp_se3(rng.normal(size=(2, 6)) * _SCALE)
    w = rng.normal(size=(20, 3))
    w *= np.radians(50) * rng.uniform(0.2, 1, (20, 1)) / np.linalg.norm(w, axis=1, keepdims=True)
    A = make_transform(exp_so3(w), rng.uniform(-0.3, 0.3, (20, 3)))
    B = perturb(inverse_transform(X) @ inverse_transform(A) @ Y, (0.003, 0.001), "gaussian", rng)
    est = initializers()[name](ChainData({"A": A, "B": B}), chain=Chain.parse("A X B = Y"))
    Ar, Br = A[::-1], B[::-1]
    R, t = cv2.calibrateHandEye(
        list(Ar[:, :3, :3]),
        list(Ar[:, :3, 3:]),
        list(Br[:, :3, :3]),
        list(Br[:, :3, 3:]),
        method=getattr(cv2, f"CALIB_HAND_EYE_{name.upper()}"),
    )
    rot, tr = err(est["X"], make_transform(R, np.ravel(t)))
    # OpenCV 5.1's Tsai differs from its published source by up to 2e-4 rad (test_hand_eye.py)
    assert max(rot, tr) < (1e-3 if name == "tsai" else 1e-10)
    assert err(est["X"], X)[0] < 0.01 and err(est["Y"], Y)[0] < 0.01
