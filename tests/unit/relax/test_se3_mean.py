"""SE(3) mean and covariance: exact constructions, equivariance, errors."""

import numpy as np
import pytest

from relax.se3 import adjoint, exp_se3, inverse_transform, log_se3
from relax.se3_mean import inverse_covariance, se3_mean, se3_mean_covariance


def _centred_set(rng, n=40, scale=(0.4, 0.2)):
    """M and n tangent vectors with zero mean, so that M is the exact mean of M exp(xi_i)."""
    M = exp_se3(rng.standard_normal(6))
    xi = rng.standard_normal((n, 6)) * np.repeat(scale, 3)
    xi -= xi.mean(axis=0)
    return M, xi, M @ exp_se3(xi)


def test_exact_mean_and_covariance_of_a_constructed_set():
    rng = np.random.default_rng(0)
    M, xi, T = _centred_set(rng)
    mean, cov = se3_mean_covariance(T)
    np.testing.assert_allclose(mean, M, atol=1e-13)
    np.testing.assert_allclose(cov, xi.T @ xi / len(xi), atol=1e-13)
    # the defining property: the tangent vectors at the mean sum to zero
    np.testing.assert_allclose(log_se3(inverse_transform(mean) @ T).sum(axis=0), 0, atol=1e-12)


def test_two_transforms_meet_halfway():
    rng = np.random.default_rng(1)
    T1, D = exp_se3(rng.standard_normal((2, 6)) * [1, 1, 1, 0.5, 0.5, 0.5])
    T2 = T1 @ D
    np.testing.assert_allclose(
        se3_mean(np.stack([T1, T2])), T1 @ exp_se3(0.5 * log_se3(D)), atol=1e-13
    )


def test_equivariance_left_right_and_inverse():
    rng = np.random.default_rng(2)
    _, _, T = _centred_set(rng)
    L, R = exp_se3(rng.standard_normal((2, 6)))
    M, S = se3_mean_covariance(T)
    M2, S2 = se3_mean_covariance(L @ T @ R)
    np.testing.assert_allclose(M2, L @ M @ R, atol=1e-12)
    AdR = adjoint(inverse_transform(R))
    np.testing.assert_allclose(S2, AdR @ S @ AdR.T, atol=1e-12)
    Mi, Si = se3_mean_covariance(inverse_transform(T))
    np.testing.assert_allclose(Mi, inverse_transform(M), atol=1e-12)
    np.testing.assert_allclose(Si, inverse_covariance(M, S), atol=1e-12)


def test_order_does_not_matter():
    rng = np.random.default_rng(3)
    _, _, T = _centred_set(rng, n=25)
    M, S = se3_mean_covariance(T)
    M2, S2 = se3_mean_covariance(T[rng.permutation(len(T))])
    np.testing.assert_allclose(M2, M, atol=1e-14)
    np.testing.assert_allclose(S2, S, atol=1e-14)


def test_single_transform_and_bad_input():
    T = exp_se3(np.array([0.1, -0.2, 0.3, 1.0, 2.0, 3.0]))
    M, S = se3_mean_covariance(T[None])
    np.testing.assert_allclose(M, T, atol=1e-15)
    np.testing.assert_allclose(S, 0, atol=1e-15)
    with pytest.raises(ValueError, match=r"Expected `T` to have shape \(n, 4, 4\)"):
        se3_mean(np.eye(4))
    with pytest.raises(ValueError, match="converge within 1 iterations"):
        se3_mean_covariance(_centred_set(np.random.default_rng(4))[2], max_iter=1)
