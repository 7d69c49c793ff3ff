"""The eye-in-hand study (issue 23's target): our ML on every pose against OpenCV's five
calibrateHandEye methods, and against the Cramér–Rao bound under the true noise model."""

import sys

import numpy as np
import pytest

from baselines.hand_eye_chains import DANIILIDIS
from relax.chain import Chain, ChainData, ChainKernel
from relax.so3 import rotation_angle
from studies.catalog import handeye
from studies.chain_sim import chain_bound

cv2 = pytest.importorskip("cv2")


def test_design_closes_the_chain_and_the_bound_is_the_information_inverse():
    clean = handeye.eye_in_hand_design(30, np.random.default_rng(0), aim_deg=10.0)
    truth = np.stack([handeye.X_TRUE, handeye.Y_TRUE])
    chain = Chain.parse(handeye.CHAIN)
    r = ChainKernel(chain, clean).evaluate(truth, False)[0]
    assert np.abs(r).max() < 1e-12
    # with the robot exact, the bound is the B-only information J^T J / sigma^2 per axis
    cam = handeye.CAMERA
    crb = chain_bound(chain, truth, clean, {"B": cam})
    J = ChainKernel(chain, clean).evaluate(truth)[1]
    w = 1.0 / np.repeat(np.square(cam), 3)
    H = np.einsum("nai,a,naj->ij", J, w, J)
    np.testing.assert_allclose(crb, np.linalg.inv(H), rtol=1e-9)
    # robot noise only adds: the bound with it dominates the one without
    with_robot = chain_bound(chain, truth, clean, {"B": cam, "A": handeye.ROBOT})
    assert np.linalg.eigvalsh(with_robot - crb).min() > -1e-18


def test_fast_ml_at_the_bound_and_beside_opencv():
    # 12 trials: the whitened error of X's six parameters is chi2(72)/72 at the bound, within
    # [0.55, 1.6] with probability 0.999; OpenCV's motion-pair methods sit at about 2 (200
    # trials: 2.0-2.3); the ML's translation is 0.6-0.93x OpenCV's best over seeds 0-5.
    r = handeye.eye_in_hand(12, seed=0, aim_deg=10.0)
    assert r["opencv"] and set(r["methods"]) == set(handeye.OPENCV_METHODS + handeye.OURS)
    ml = r["methods"]["ml-true"]
    assert 0.55 < ml["whitened"] < 1.6
    assert min(r["methods"][m]["whitened"] for m in handeye.OPENCV_METHODS) > 1.3 * ml["whitened"]
    assert ml["translation_vs_best_opencv"] < 0.95
    assert r["methods"]["ml-profiled"]["whitened"] < 1.6


@pytest.mark.parametrize("t", [3, 20])
def test_daniilidis_where_opencvs_quaternion_signs_flip(t):
    # Motions near 180 deg (any camera roll): OpenCV's Daniilidis takes each motion's canonical
    # quaternion sign and is ~1 deg off on these trials (measured 0.94, 1.00 deg); ours aligns
    # the signs first (baselines.hand_eye) and is as accurate as the other methods (0.052, 0.043)
    rng = np.random.default_rng([0, t])
    clean = handeye.eye_in_hand_design(30, rng, 3.0)
    A = handeye.perturb(clean["A"], handeye.ROBOT, "gaussian", rng)
    B = handeye.perturb(clean["B"], handeye.CAMERA, "gaussian", rng)
    R, _ = cv2.calibrateHandEye(
        list(A[:, :3, :3]),
        list(A[:, :3, 3:]),
        list(B[:, :3, :3]),
        list(B[:, :3, 3:]),
        method=cv2.CALIB_HAND_EYE_DANIILIDIS,
    )
    ours = DANIILIDIS(ChainData({"A": A, "B": B}), chain=Chain.parse(handeye.CHAIN))["X"]
    RX = handeye.X_TRUE[:3, :3]
    assert np.degrees(rotation_angle(RX.T @ R)) > 0.5
    assert np.degrees(rotation_angle(RX.T @ ours[:3, :3])) < 0.1


def test_without_opencv_our_solvers_stand_in(monkeypatch):
    rng = np.random.default_rng(1)
    clean = handeye.eye_in_hand_design(30, rng, 3.0)
    with_cv, ran = handeye._opencv(clean["A"], clean["B"])
    monkeypatch.setitem(sys.modules, "cv2", None)  # import cv2 now raises ImportError
    ours, ran_without = handeye._opencv(clean["A"], clean["B"])
    assert ran and not ran_without and set(ours) == set(handeye.OPENCV_METHODS)
    for m in handeye.OPENCV_METHODS:  # noise-free: both exact
        assert np.abs(ours[m] - handeye.X_TRUE).max() < 1e-9
        assert np.abs(with_cv[m] - handeye.X_TRUE).max() < 1e-9


def test_run_writes_the_tables(tmp_path):
    summary = handeye.run(tmp_path, quick=True)
    rows = (tmp_path / "handeye.csv").read_text().splitlines()
    assert rows[0].startswith("aim_deg,method,rotation_deg") and len(rows) == 1 + 9
    assert (tmp_path / "handeye.json").exists() and summary["files"][0] == "handeye.json"


def test_bad_designs_argument():
    with pytest.raises(ValueError, match="`designs`"):
        handeye.eye_in_hand(1, designs="all")


@pytest.fixture(scope="module")
def full():
    return {a: handeye.eye_in_hand(200, seed=0, aim_deg=a) for a in (3.0, 10.0)}


@pytest.mark.slow
@pytest.mark.parametrize("aim", [3.0, 10.0])
def test_full_figure_translation_and_bound(full, aim):
    # 200 trials (measured, ml-true: aim 3: MSE/CRB 1.021 / 1.003, translation 0.668x OpenCV's
    # best; aim 10: 1.087 / 1.015, 0.678x). Whitened: chi2(1200)/1200 at the bound, within
    # [0.87, 1.13] w.p. 0.999, for every weighting (measured 1.020-1.042).
    methods = full[aim]["methods"]
    ml = methods["ml-true"]
    assert ml["mse_over_crb_rotation"] <= 1.1 and ml["mse_over_crb_translation"] <= 1.1
    for m in ("ml-true", "ml-vce", "ml-profiled"):
        assert methods[m]["translation_vs_best_opencv"] <= 0.8
        assert methods[m]["rotation_vs_best_opencv"] < 1.0
        assert 0.87 < methods[m]["whitened"] < 1.13
    assert min(methods[m]["whitened"] for m in handeye.OPENCV_METHODS) > 1.5


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="issue 23's 0.8x on X's rotation: measured 0.819x (aim 10 deg), 0.943x (aim 3 deg); "
    "OpenCV's motion-pair rotations are already near the bound (MSE/CRB 1.12-1.62)",
)
def test_full_figure_rotation_target(full):
    assert full[10.0]["methods"]["ml-true"]["rotation_vs_best_opencv"] <= 0.8
