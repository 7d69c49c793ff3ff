"""Geometry against scipy's rotations (test-only oracle), round trips, angles near 0 and pi."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from relax.dual_quaternion import (
    dual_quaternion_conjugate,
    dual_quaternion_from_matrix,
    dual_quaternion_multiply,
    dual_quaternion_norm,
    matrix_from_dual_quaternion,
)
from relax.quaternion import (
    matrix_from_quaternion,
    quaternion_conjugate,
    quaternion_from_matrix,
    quaternion_from_scalar_last,
    quaternion_left_matrix,
    quaternion_multiply,
    quaternion_right_matrix,
    quaternion_to_scalar_last,
)
from relax.se3 import (
    adjoint,
    exp_se3,
    inverse_transform,
    jac_right_inv_se3,
    log_se3,
    make_transform,
)
from relax.so3 import (
    exp_so3,
    hat,
    jac_right_inv_so3,
    jac_right_so3,
    log_so3,
    project_so3,
    rotation_angle,
    vee,
)


def _rotvecs(rng, n=200):
    """Random rotation vectors with angles spread over [0, pi], including near 0 and near pi."""
    axis = rng.standard_normal((n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angles = np.concatenate(
        [
            rng.uniform(0, np.pi, n - 40),
            10.0 ** rng.uniform(-12, -4, 10),  # near identity
            np.pi - 10.0 ** rng.uniform(-12, -4, 10),  # near 180 degrees
            np.zeros(5),
            np.full(5, np.pi),
            [1e-8] * 5,
            [np.pi - 1e-9] * 5,
        ]
    )
    return axis * angles[:, None]


@pytest.fixture
def rng():
    return np.random.default_rng(20261214)


def test_exp_log_so3_against_scipy(rng):
    w = _rotvecs(rng)
    R = exp_so3(w)
    np.testing.assert_allclose(R, Rotation.from_rotvec(w).as_matrix(), atol=1e-14)
    w2 = log_so3(R)
    # At exactly pi, w and -w are the same rotation.
    same = np.allclose(exp_so3(w2), R, atol=1e-13)
    assert same
    ang = np.linalg.norm(w, axis=1)
    inner = ang < np.pi - 1e-6
    np.testing.assert_allclose(w2[inner], w[inner], atol=1e-9)
    np.testing.assert_allclose(rotation_angle(R), ang, atol=1e-9)


def test_log_so3_precise_near_identity_and_pi():
    for ang in (1e-10, 1e-7, np.pi - 1e-7, np.pi - 1e-10):
        w = ang * np.array([0.6, 0.0, 0.8])
        R = Rotation.from_rotvec(w).as_matrix()
        np.testing.assert_allclose(np.linalg.norm(log_so3(R)), ang, rtol=1e-6, atol=1e-15)


def test_quaternion_against_scipy_scalar_last(rng):
    w = _rotvecs(rng)
    ref = Rotation.from_rotvec(w)
    q = quaternion_from_matrix(ref.as_matrix())
    q_ref = quaternion_from_scalar_last(ref.as_quat())
    assert np.all(q[:, 0] >= 0)
    # Same rotation: q equals +-q_ref.
    dots = np.abs(np.sum(q * q_ref, axis=1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-12)
    np.testing.assert_allclose(matrix_from_quaternion(q), ref.as_matrix(), atol=1e-14)
    np.testing.assert_allclose(
        quaternion_to_scalar_last(quaternion_from_scalar_last(ref.as_quat())), ref.as_quat()
    )


def test_quaternion_product_is_hamilton_and_matches_matrix_product(rng):
    p, q = Rotation.random(50, random_state=1), Rotation.random(50, random_state=2)
    pq = quaternion_multiply(
        quaternion_from_scalar_last(p.as_quat()), quaternion_from_scalar_last(q.as_quat())
    )
    np.testing.assert_allclose(matrix_from_quaternion(pq), (p * q).as_matrix(), atol=1e-14)
    # i * j = k for Hamilton's convention.
    np.testing.assert_allclose(quaternion_multiply([0, 1, 0, 0], [0, 0, 1, 0]), [0, 0, 0, 1])


def test_left_right_matrices(rng):
    p, q = rng.standard_normal((2, 30, 4))
    pq = quaternion_multiply(p, q)
    np.testing.assert_allclose(
        np.einsum("nij,nj->ni", quaternion_left_matrix(p), q), pq, atol=1e-14
    )
    np.testing.assert_allclose(
        np.einsum("nij,nj->ni", quaternion_right_matrix(q), p), pq, atol=1e-14
    )
    u = p / np.linalg.norm(p, axis=1, keepdims=True)
    np.testing.assert_allclose(
        quaternion_multiply(u, quaternion_conjugate(u)), np.tile([1, 0, 0, 0], (30, 1)), atol=1e-14
    )


def test_hat_vee_and_projection(rng):
    w = rng.standard_normal((10, 3))
    u = rng.standard_normal((10, 3))
    np.testing.assert_allclose(np.einsum("nij,nj->ni", hat(w), u), np.cross(w, u), atol=1e-14)
    np.testing.assert_allclose(vee(hat(w)), w)
    R = Rotation.random(10, random_state=3).as_matrix()
    noisy = R + 1e-4 * rng.standard_normal(R.shape)
    P = project_so3(noisy)
    np.testing.assert_allclose(
        np.swapaxes(P, 1, 2) @ P, np.broadcast_to(np.eye(3), P.shape), atol=1e-13
    )
    np.testing.assert_allclose(np.linalg.det(P), 1.0)
    assert np.abs(P - R).max() < 1e-3
    # A reflection is projected onto a proper rotation, not onto itself.
    assert np.linalg.det(project_so3(-np.eye(3))) == pytest.approx(1.0)


def test_se3_exp_log_round_trip_and_inverse(rng):
    xi = np.concatenate([_rotvecs(rng, 100), rng.standard_normal((100, 3))], axis=1)
    T = exp_se3(xi)
    np.testing.assert_allclose(exp_se3(log_se3(T)), T, atol=1e-12)
    inner = np.linalg.norm(xi[:, :3], axis=1) < np.pi - 1e-6
    np.testing.assert_allclose(log_se3(T)[inner], xi[inner], atol=1e-8)
    np.testing.assert_allclose(
        inverse_transform(T) @ T, np.broadcast_to(np.eye(4), T.shape), atol=1e-12
    )
    np.testing.assert_allclose(inverse_transform(T), np.linalg.inv(T), atol=1e-12)


def test_exp_se3_matches_matrix_exponential(rng):
    from scipy.linalg import expm

    xi = rng.standard_normal((5, 6))
    for x in xi:
        M = np.zeros((4, 4))
        M[:3, :3], M[:3, 3] = hat(x[:3]), x[3:]
        np.testing.assert_allclose(exp_se3(x), expm(M), atol=1e-12)


def test_adjoint_definition(rng):
    T = exp_se3(rng.standard_normal((10, 6)))
    xi = 0.3 * rng.standard_normal((10, 6))
    lhs = T @ exp_se3(xi) @ inverse_transform(T)
    rhs = exp_se3(np.einsum("nij,nj->ni", adjoint(T), xi))
    np.testing.assert_allclose(lhs, rhs, atol=1e-12)


@pytest.mark.parametrize("scale", [1e-6, 0.3, 2.5])
def test_jacobians_by_finite_differences(rng, scale):
    w = scale * rng.standard_normal(3) / 1.7
    eps = 1e-6
    Jr = jac_right_so3(w)
    for k in range(3):
        d = np.zeros(3)
        d[k] = eps
        # exp(w + d) = exp(w) exp(J_r d)
        num = log_so3(exp_so3(w).T @ exp_so3(w + d)) / eps
        np.testing.assert_allclose(num, Jr[:, k], atol=1e-6)
    np.testing.assert_allclose(jac_right_inv_so3(w) @ Jr, np.eye(3), atol=1e-10)
    xi = np.concatenate([w, scale * rng.standard_normal(3)])
    Ji = jac_right_inv_se3(xi)
    for k in range(6):
        d = np.zeros(6)
        d[k] = eps
        num = (log_se3(exp_se3(xi) @ exp_se3(d)) - log_se3(exp_se3(xi) @ exp_se3(-d))) / (2 * eps)
        np.testing.assert_allclose(num, Ji[:, k], atol=1e-6)


def test_dual_quaternions_round_trip_and_product(rng):
    xi = np.concatenate([_rotvecs(rng, 60), rng.standard_normal((60, 3))], axis=1)
    T = exp_se3(xi)
    dq = dual_quaternion_from_matrix(T)
    np.testing.assert_allclose(matrix_from_dual_quaternion(dq), T, atol=1e-12)
    norm = dual_quaternion_norm(dq)
    np.testing.assert_allclose(norm, np.tile([1.0, 0.0], (60, 1)), atol=1e-12)
    T2 = T[::-1]
    prod = dual_quaternion_multiply(dq, dual_quaternion_from_matrix(T2))
    np.testing.assert_allclose(matrix_from_dual_quaternion(prod), T @ T2, atol=1e-12)
    inv = dual_quaternion_conjugate(dq)
    np.testing.assert_allclose(matrix_from_dual_quaternion(inv), inverse_transform(T), atol=1e-12)


def test_make_transform_against_scipy_and_broadcasts(rng):
    # scipy's rotations are the oracle: T applied to points is R p + t, exactly (one product and
    # one sum per entry: 1e-14 is a few ulps of the unit-sized values).
    R = Rotation.random(7, random_state=1)
    t = rng.standard_normal((7, 3))
    p = rng.standard_normal((7, 3))
    T = make_transform(R.as_matrix(), t)
    assert T.shape == (7, 4, 4) and np.all(T[:, 3] == [0, 0, 0, 1])
    got = np.einsum("nij,nj->ni", T, np.concatenate([p, np.ones((7, 1))], axis=1))
    np.testing.assert_allclose(got[:, :3], R.apply(p) + t, atol=1e-14)
    np.testing.assert_array_equal(got[:, 3], 1.0)
    # one rotation against many translations, many rotations against one translation
    one = make_transform(R[0].as_matrix(), t)
    assert one.shape == (7, 4, 4)
    np.testing.assert_array_equal(one[:, :3, :3], np.broadcast_to(R[0].as_matrix(), (7, 3, 3)))
    np.testing.assert_array_equal(one[:, :3, 3], t)
    many = make_transform(R.as_matrix(), t[0])
    np.testing.assert_array_equal(many[:, :3, :3], R.as_matrix())
    np.testing.assert_array_equal(many[:, :3, 3], np.broadcast_to(t[0], (7, 3)))
    # a (2, 1) stack of rotations against (3,) translations per row: shape (2, 3)
    grid = make_transform(R.as_matrix()[:2, None], t[:3])
    assert grid.shape == (2, 3, 4, 4)
    np.testing.assert_array_equal(grid[1, 2, :3, :3], R[1].as_matrix())
    np.testing.assert_array_equal(grid[1, 2, :3, 3], t[2])
    # the inverse composes to the identity, against scipy's inverse rotation
    inv = inverse_transform(T)
    np.testing.assert_allclose(inv[:, :3, :3], R.inv().as_matrix(), atol=1e-15)
    np.testing.assert_allclose(inv[:, :3, 3], -R.inv().apply(t), atol=1e-14)
