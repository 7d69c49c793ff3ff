"""The whole-estimate certificate (:func:`relax.sdp.se3_relax.certify_se3`) and its weights.

Independent checks: noise-free data (the truth is the global optimum, cost zero); the bound
against the surrogate's cost at many local solutions polished from random starts (no local
solution may lie below a valid bound); the default constraint set, which cannot certify; the
surrogate's weights against the ML cost computed from the tangent residuals and the noise
model's covariances.
"""

import numpy as np
import pytest

from relax.estimate import Estimate
from relax.residuals import tangent_residuals
from relax.sdp import se3_lift
from relax.sdp.se3_relax import ROUNDING, certify_se3, length_unit, normalised_weights, polish
from relax.se3 import exp_se3
from relax.so3 import exp_so3
from studies.simulate import TABLE2, noise_model, simulate


def _case(n, scale, seed, hand_eye=30):
    sim = simulate(n, hand_eye, TABLE2.scaled(scale), np.random.default_rng(seed))
    return sim.data, Estimate(*sim.truth, method="truth"), noise_model(TABLE2)


def _weighted(data, est, noise):
    """The certificate's surrogate (normalised weights), and the weight scale to undo them.

    Over every row of A X B = Y C Z (the paired hand-eye rows too), as the certificate.
    """
    data = data.as_measurements()
    L = length_unit(*est.transforms)
    *weights, c = normalised_weights(data, est, noise)
    M = se3_lift.weighted_residual_matrices(data, L, *weights).reshape(-1, se3_lift.DIM)
    return M, M.T @ M, L, c


def _local_costs(M, Q, L, rng, count, near=None):
    """Surrogate costs of ``count`` local solutions polished from random starts.

    Starts anywhere (random rotations, translations within 1 m); with ``near`` (an estimate),
    every second start is a perturbation of it instead.
    """
    costs = []
    for k in range(count):
        if near is not None and k % 2:
            starts = [T @ exp_se3(rng.normal(size=6) * 0.3) for T in near.transforms]
        else:
            starts = []
            for _ in range(3):
                T = np.eye(4)
                T[:3, :3] = exp_so3(rng.normal(size=3) * 2.0)
                T[:3, 3] = rng.uniform(-1, 1, size=3)
                starts.append(T)
        poses, *_ = polish(Q, *starts, L, max_iter=200)
        costs.append(float(np.sum((M @ se3_lift.lift_vector(*poses, L)) ** 2)))
    return costs


def test_noise_free_gap_is_zero_to_rounding():
    data, est, noise = _case(30, 0.0, 0)
    c = certify_se3(data, est, noise=noise)
    assert c["tight"] and c["reduced_eigenvalue"] > 0
    assert c["cost"] < 1e-18
    assert abs(c["cost"] - c["bound"]) <= ROUNDING * c["cost_scale"]
    assert c["distance_deg"] < 1e-9 and c["distance_mm"] < 1e-9


@pytest.mark.parametrize("n,seed", [(20, 1), (120, 0)])
def test_paper_noise_certified_and_never_above_local_solutions(n, seed):
    data, est, noise = _case(n, 1.0, seed)
    c = certify_se3(data, est, noise=noise)
    assert c["tight"] and c["reduced_eigenvalue"] > 0 and c["relative_gap"] < 1e-6
    assert c["distance_deg"] < 0.5 and c["distance_mm"] < 5.0  # the truth's basin
    M, Q, L, _ = _weighted(data, est, noise)
    rng = np.random.default_rng(seed + 10)
    costs = _local_costs(M, Q, L, rng, 24, near=est)
    # Valid up to the rounding of the bound's own arithmetic (reported; ~1e-7 relative here).
    assert c["bound"] <= min(costs) + c["rounding"]
    assert c["rounding"] < 1e-6 * c["cost"]
    assert c["cost"] <= min(costs) * (1 + 1e-9)


@pytest.mark.parametrize("scale,seed", [(1.0, 2), (30.0, 3)])
def test_n10_certified_and_never_above_local_solutions(scale, seed):
    """n = 10 (120 residual rows for the 145-entry lift): the sharp search stages certify it.

    The former smooth stages (beta 30, 300, 3000) ended at -2e-4 here (no certificate found).
    """
    data, est, _ = _case(10, scale, seed, hand_eye=0)  # the joint rows alone
    noise = noise_model(TABLE2.scaled(scale))
    c = certify_se3(data, est, noise=noise)
    assert c["tight"] and c["reduced_eigenvalue"] > 0 and c["evaluations"] > 10
    assert c["cost"] - c["bound"] <= 1e-6 * c["cost"]  # the gap itself, no floored denominator
    M, Q, L, _ = _weighted(data, est, noise)
    rng = np.random.default_rng(seed + 20)
    costs = _local_costs(M, Q, L, rng, 12)
    assert c["bound"] <= min(costs) + c["rounding"]


def test_the_default_set_does_not_certify_where_the_redundant_one_does():
    """The check can fail: with the 169 default rows no multiplier makes S PSD (measured -0.1)."""
    data, est, noise = _case(20, 1.0, 1)
    c = certify_se3(data, est, noise=noise, constraints="default")
    assert not c["tight"] and c["reduced_eigenvalue"] < -1e-3
    assert c["bound"] < c["cost"]
    assert certify_se3(data, est, noise=noise, constraints="redundant")["tight"]


def test_weights_carry_the_lever_arms_of_the_ml_cost():
    """The surrogate at the truth against the ML cost sum r_i^T Sigma_i^-1 r_i (n = 120, 1x).

    Measured: surrogate 764.7, ML with the block-diagonal Sigma_i (the rotation-translation
    correlation dropped, as in the surrogate) 766.7, full ML 725.6; B's scales alone 5x more.
    """
    data, est, noise = _case(120, 1.0, 3, hand_eye=0)  # the ML cost below: the joint rows
    M, _, L, c = _weighted(data, est, noise)
    surrogate = c**2 * float(np.sum((M @ se3_lift.lift_vector(*est.transforms, L)) ** 2))
    X, Y, Z = est.transforms
    r = tangent_residuals(data.A, data.B, data.C, X, Y, Z, jacobian=False)
    r = r[0] if isinstance(r, tuple) else r
    B_pred = np.linalg.solve(data.A @ X, Y @ data.C @ Z)
    S = noise.covariances(data.A, X, Z, B_pred)
    ml = float(np.einsum("ni,nij,nj->", r, np.linalg.inv(S), r))
    S[:, :3, 3:] = S[:, 3:, :3] = 0.0
    block = float(np.einsum("ni,nij,nj->", r, np.linalg.inv(S), r))
    assert abs(surrogate - block) < 0.01 * block  # chordal vs geodesic: second order
    assert abs(surrogate - ml) < 0.1 * ml  # the dropped correlation
    # Without A's and C's noise (B's scales alone) the translation terms are over-weighted.
    b_only = certify_se3(data, est, noise=noise.B)
    b_only = b_only["cost"] * b_only["weight_scale"] ** 2  # in the noise model's units
    assert b_only > 5 * ml
