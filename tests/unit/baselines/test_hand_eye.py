"""Hand-eye solvers for the Z0 step, checked against OpenCV's cv2.calibrateHandEye.

Mapping of our problem to OpenCV's inputs. With the navigation robot held still,
``C_i Z B_i^-1`` is the same for every i; OpenCV's ``cv2.calibrateHandEye`` assumes
``gripper2base_i @ cam2gripper @ target2cam_i`` is the same for every i. So

    gripper2base_i = C_i,   target2cam_i = B_i^-1,   cam2gripper = Z.

OpenCV forms, for every pair i < j of the poses it is given, the motions
``gripper2base_j^-1 gripper2base_i`` and ``target2cam_j target2cam_i^-1``, that is
``C_j^-1 C_i`` and ``B_j^-1 B_i`` with j > i, the inverses of our
:func:`baselines.hand_eye.hand_eye_motions` (``C_j^-1 C_i`` with j < i). The rotation
equations of an inverted motion are the same equations, but the translation
equations are not, so the poses are passed to OpenCV in reverse order: then its
motions are exactly ours, pair for pair.
"""

import numpy as np
import pytest

from baselines.hand_eye import (
    HAND_EYE_SOLVERS,
    _least_squares,
    _robot_world_quaternions,
    hand_eye_motions,
    robot_world_rotations,
    solve_hand_eye,
    tsai_lenz,
)
from relax.calibrate import calibrate
from relax.errors import DegenerateMotionError
from relax.metrics import pose_errors
from relax.quaternion import quaternion_from_matrix, quaternion_of_nearest_rotation
from relax.se3 import exp_se3, inverse_transform, make_transform
from relax.so3 import exp_so3, project_so3
from studies.simulate import TABLE2, Noise, perturb, simulate

cv2 = pytest.importorskip("cv2")

CV_METHODS = {
    "tsai": cv2.CALIB_HAND_EYE_TSAI,
    "park": cv2.CALIB_HAND_EYE_PARK,
    "horaud": cv2.CALIB_HAND_EYE_HORAUD,
    "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
    "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
}


def opencv_z(C, B, method):
    """Z from cv2.calibrateHandEye with the mapping of the module docstring."""
    C, Binv = C[::-1], inverse_transform(B)[::-1]
    R, t = cv2.calibrateHandEye(
        list(C[:, :3, :3]),
        list(C[:, :3, 3]),
        list(Binv[:, :3, :3]),
        list(Binv[:, :3, 3]),
        method=CV_METHODS[method],
    )
    return make_transform(R, np.ravel(t))


def z_error(Z1, Z2):
    return pose_errors((Z1, Z1, Z1), (Z2, Z2, Z2))["Z"]


def moderate_group(m=20, noise=TABLE2, rng=0):
    """A still group whose pairwise motions all rotate by less than 120 degrees.

    Below 120 degrees (trace > 0) every quaternion convention, OpenCV's included,
    gives the same signs, so the solvers must agree with OpenCV to rounding.
    """
    rng = np.random.default_rng(rng)
    Z = exp_se3(np.r_[rng.normal(size=3), 0.1 * rng.normal(size=3)])
    W = exp_se3(np.r_[rng.normal(size=3), rng.normal(size=3)])
    w = rng.normal(size=(m, 3))
    w *= np.radians(50) * rng.uniform(0.2, 1.0, (m, 1)) / np.linalg.norm(w, axis=1, keepdims=True)
    C = make_transform(exp_so3(w), rng.uniform(-0.3, 0.3, (m, 3)))
    B = inverse_transform(W) @ C @ Z
    return perturb(C, noise.C, "uniform", rng), perturb(B, noise.B, "uniform", rng), Z


@pytest.mark.parametrize("method", sorted(CV_METHODS))
def test_noise_free_recovers_truth_and_matches_opencv(method):
    sim = simulate(n=10, m=30, noise=Noise(), rng=3)
    d = sim.data
    M, N = hand_eye_motions(d.C_he, d.B_he, d.he_group)
    Z = solve_hand_eye(M, N, method)
    rot, tr = z_error(Z, sim.truth[2])
    assert rot < 1e-10 and tr < 1e-10
    rot, tr = z_error(Z, opencv_z(d.C_he, d.B_he, method))
    assert rot < 1e-10 and tr < 1e-10


@pytest.mark.parametrize("method", sorted(CV_METHODS))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_noisy_motions_match_opencv(method, seed):
    # Same motions, same equations: Park-Martin, Horaud, Andreff and Daniilidis agree with
    # OpenCV to rounding. OpenCV 5.1's Tsai does not: a re-implementation of the formulation
    # in OpenCV's published source (calibrateHandEyeTsai) agrees with ours to 1e-15,
    # while the installed cv2 5.1.0 differs by up to 1.6e-4 rad / 3e-5 m on these
    # groups (both equally far from the truth, about 5 mrad at Table 2 noise), so
    # Tsai is held to 1 mrad / 1 mm, well below the noise-induced error.
    C, B, Z = moderate_group(rng=seed)
    M, N = hand_eye_motions(C, B)
    ours, theirs = solve_hand_eye(M, N, method), opencv_z(C, B, method)
    rot, tr = z_error(ours, theirs)
    tol = 1e-3 if method == "tsai" else 1e-10
    assert rot < tol and tr < tol
    if method == "tsai":
        assert z_error(ours, Z)[0] < 1.5 * z_error(theirs, Z)[0]


@pytest.mark.parametrize("method", sorted(CV_METHODS))
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_accuracy_with_motions_near_180_degrees(method, seed):
    # Puma560 still groups have motions up to 180 degrees, where canonical quaternion
    # signs flip under noise; the signs are aligned first, so each solver stays
    # accurate. Bound: 6 mrad and 3 mm at Table 2 noise (measured: <= 3.1 mrad, 1.4 mm
    # over these seeds; OpenCV's Tsai, without alignment, was 10 mrad off with seed 1
    # before the alignment was added).
    sim = simulate(n=10, m=30, noise=TABLE2, rng=seed)
    d = sim.data
    M, N = hand_eye_motions(d.C_he, d.B_he, d.he_group)
    assert (
        np.degrees(np.arccos(np.clip((np.trace(M[:, :3, :3], axis1=1, axis2=2) - 1) / 2, -1, 1)))
        > 179
    ).any()
    rot, tr = z_error(solve_hand_eye(M, N, method), sim.truth[2])
    assert rot < 6e-3 and tr < 3e-3


@pytest.mark.parametrize("method", sorted(CV_METHODS))
def test_degenerate_motions_raise(method):
    rng = np.random.default_rng(0)
    Z = exp_se3(rng.normal(size=6))
    axis = np.array([0.0, 0.0, 1.0])
    M = make_transform(exp_so3(rng.uniform(0.3, 2.0, (5, 1)) * axis), rng.normal(size=(5, 3)))
    N = inverse_transform(Z) @ M @ Z
    with pytest.raises(DegenerateMotionError):
        solve_hand_eye(M, N, method)  # all rotations about one axis
    with pytest.raises(DegenerateMotionError):
        solve_hand_eye(M[:1], N[:1], method)


def test_solvers_are_selectable_by_name():
    assert set(HAND_EYE_SOLVERS) == {"tsai", "park", "horaud", "andreff", "daniilidis"}


def test_bad_input_and_unknown_method():
    M = np.tile(np.eye(4), (3, 1, 1))
    with pytest.raises(ValueError, match="hand_eye"):
        solve_hand_eye(M, M, "shiu")
    with pytest.raises(ValueError, match=r"`M` to have shape \(p, 4, 4\)"):
        solve_hand_eye(M[:, :3], M, "park")
    with pytest.raises(ValueError, match="same number"):
        solve_hand_eye(M, M[:2], "park")


@pytest.mark.parametrize("method", ["park", "daniilidis"])
def test_dq_initializer_takes_hand_eye_option(method):
    sim = simulate(n=20, m=30, noise=Noise(), rng=5)
    est = calibrate(sim.data, init="dq", refine=False, init_options={"hand_eye": method})
    assert est.diagnostics["Z0"] == method
    for rot, tr in pose_errors(est, sim.truth).values():
        assert rot < 1e-8 and tr < 1e-8
    refined = calibrate(
        simulate(n=40, m=30, rng=5).data, init="dq", init_options={"hand_eye": method}
    )
    assert refined.diagnostics["init"]["Z0"] == method


def test_tsai_recovers_a_half_turn_z_and_still_refuses_single_axis_motions():
    """At exactly 180 deg Tsai's Gibbs vector is infinite; the rotated-frame solve recovers Z.

    It recovers Z exactly, and single-axis motions are still refused.
    """
    rng = np.random.default_rng(11)
    Z = make_transform(exp_so3(np.pi * np.array([0.6, 0.0, 0.8])), [0.02, 0.05, 0.1])
    C = exp_se3(rng.standard_normal((10, 6)))
    M = inverse_transform(C[:-1]) @ C[1:]
    N = inverse_transform(Z) @ M @ Z
    np.testing.assert_allclose(tsai_lenz(M, N), Z, atol=1e-12)
    axis = np.array([0.0, 0.0, 1.0])
    M1 = make_transform(
        exp_so3(np.outer(rng.uniform(0.2, 2.0, 6), axis)), rng.standard_normal((6, 3))
    )
    with pytest.raises(DegenerateMotionError, match="two distinct axes"):
        tsai_lenz(M1, inverse_transform(Z) @ M1 @ Z)


def test_pair_quaternions_match_converted_motions():
    """The relative products q_Cj^* q_Ci (with w >= 0) are the quaternions of the motions."""
    d = simulate(n=10, m=12, noise=TABLE2, rng=4).data
    group = np.repeat([0, 1], 6)
    M, N, (qm, qn) = hand_eye_motions(d.C_he, d.B_he, group, quaternions=True)
    M2, N2 = hand_eye_motions(d.C_he, d.B_he, group)
    assert M.shape == (30, 4, 4) and np.array_equal(M, M2) and np.array_equal(N, N2)
    np.testing.assert_allclose(qm, quaternion_from_matrix(M[:, :3, :3]), atol=1e-14)
    np.testing.assert_allclose(qn, quaternion_from_matrix(N[:, :3, :3]), atol=1e-14)
    assert (qm[:, 0] >= 0).all() and (qn[:, 0] >= 0).all()
    j, i = np.triu_indices(6, 1)  # group 0's pairs come first, in this order
    k = np.flatnonzero((j == 2) & (i == 4))[0]
    np.testing.assert_allclose(M[k], inverse_transform(d.C_he[2]) @ d.C_he[4], atol=1e-15)
    np.testing.assert_allclose(N[15 + k], inverse_transform(d.B_he[8]) @ d.B_he[10], atol=1e-15)


@pytest.mark.parametrize("method", sorted(CV_METHODS))
def test_given_quaternions_change_nothing_but_rounding(method):
    sim = simulate(n=10, m=30, noise=TABLE2, rng=6)
    d = sim.data
    M, N, q = hand_eye_motions(d.C_he, d.B_he, d.he_group, quaternions=True)
    np.testing.assert_allclose(
        solve_hand_eye(M, N, method, quaternions=q), solve_hand_eye(M, N, method), atol=1e-13
    )
    with pytest.raises(ValueError, match="quaternions"):
        solve_hand_eye(M, N, method, quaternions=(q[0][:-1], q[1][:-1]))


def test_robot_world_quaternions_are_those_of_the_projected_rotations():
    """The nearest-rotation quaternion (leading eigenvector of Bar-Itzhack's matrix) is the SVD
    projection's.

    Private kernel: ``_robot_world_quaternions``, the quaternions of the robot-world rotations.
    """
    rng = np.random.default_rng(8)
    RA = exp_so3(rng.normal(size=(40, 3)))
    RX, RY = exp_so3(rng.normal(size=(2, 3)))
    RB = perturb(make_transform(RY.T @ RA @ RX, np.zeros(3)), (0.05, 0.0), "gaussian", rng)[
        :, :3, :3
    ]
    qx, qy = _robot_world_quaternions(RA, RB)
    for q, R in zip((qx, qy), robot_world_rotations(RA, RB)):
        np.testing.assert_allclose(q, quaternion_from_matrix(R), atol=1e-12)
    M = rng.normal(size=(50, 3, 3))  # any matrix, either handedness
    np.testing.assert_allclose(
        quaternion_of_nearest_rotation(M), quaternion_from_matrix(project_so3(M)), atol=1e-10
    )


def test_least_squares_takes_lstsq_when_ill_conditioned():
    """Private kernel: ``_least_squares`` solves the stack by ``lstsq`` when ill conditioned."""
    rng = np.random.default_rng(9)
    L, r = rng.normal(size=(300, 3)), rng.normal(size=300)
    x, rank = _least_squares(
        L.T @ L, r @ L, lambda: pytest.fail("lstsq path taken for a well-conditioned system")
    )
    np.testing.assert_allclose(x, np.linalg.lstsq(L, r, rcond=None)[0], rtol=1e-12, atol=1e-14)
    assert rank == 3
    L[:, 2] = L[:, 0] + 1e-7 * L[:, 1]  # condition number ~1e7: normal equations would lose 1e-2
    x, rank = _least_squares(L.T @ L, r @ L, lambda: (L, r))
    np.testing.assert_array_equal(x, np.linalg.lstsq(L, r, rcond=None)[0])
    L[:, 2] = L[:, 0]
    assert _least_squares(L.T @ L, r @ L, lambda: (L, r))[1] == 2


@pytest.mark.parametrize("method", sorted(HAND_EYE_SOLVERS))
def test_exact_half_turn_motions_with_the_poses_quaternions(method):
    # Motions of exactly 180 degrees (w = 0): the quaternions built from the poses may take the
    # other sign than the matrix conversion, and every solver must still recover Z exactly
    # (Daniilidis, which uses the signs of both real parts, did not before it re-aligned them).
    rng = np.random.default_rng(0)
    Z = make_transform(
        exp_so3(0.7 * np.array([0.3, 0.2, 1.0]) / np.linalg.norm([0.3, 0.2, 1.0])),
        np.array([0.1, -0.05, 0.2]),
    )
    base = make_transform(exp_so3(np.array([0.1, 0.2, 0.3])), rng.normal(size=3))
    axes = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [0, 1, 1], [1, 0, 1]], float)
    C = np.stack(
        [base]
        + [
            base @ make_transform(exp_so3(np.pi * a / np.linalg.norm(a)), 0.1 * rng.normal(size=3))
            for a in axes[1:]
        ]
    )
    B = inverse_transform(Z) @ C @ Z  # C_j^-1 C_i Z = Z B_j^-1 B_i
    M, N, q = hand_eye_motions(C, B, quaternions=True)
    Zh = HAND_EYE_SOLVERS[method](M, N, quaternions=q)
    assert np.abs(Zh - Z).max() < 1e-9
