"""Wu et al. (2016): closed form with sign enumeration, rotation iteration, translations."""

import numpy as np
import pytest

from baselines.wu2016 import (
    MIN_MEASUREMENTS,
    _right_operator,
    _sign_patterns,
    wu_closed_form,
    wu_initializer,
    wu_iterate,
)
from relax.calibrate import calibrate
from relax.data import CalibrationData
from relax.errors import DegenerateMotionError
from relax.estimate import Estimate
from relax.metrics import pose_errors
from relax.quaternion import quaternion_multiply
from relax.refiner import refine
from relax.registry import initializers
from relax.residuals import predict_B
from relax.se3 import make_transform
from relax.so3 import exp_so3, rotation_angle
from studies.simulate import PAPER_TRUTH, TABLE2, Noise, simulate


def max_errors(est, truth):
    pe = pose_errors(est, truth)
    return max(v[0] for v in pe.values()), max(v[1] for v in pe.values())


def test_registered():
    assert "wu" in initializers()
    assert "A" not in initializers()["wu"].requirements.held_still


def test_right_operator_is_the_bilinear_product():
    """Private kernel: ``_right_operator(q_C)`` applied to ``q_Y (x) q_Z`` is ``q_Y q_C q_Z``."""
    rng = np.random.default_rng(0)
    qY, qC, qZ = (q / np.linalg.norm(q, axis=1, keepdims=True) for q in rng.normal(size=(3, 6, 4)))
    WC = _right_operator(qC)
    yz = np.einsum("na,nb->nab", qY, qZ).reshape(6, 16)
    expected = quaternion_multiply(quaternion_multiply(qY, qC), qZ)
    assert np.abs(np.einsum("nij,nj->ni", WC, yz) - expected).max() < 1e-14


def test_sign_patterns_are_all_distinct_with_first_fixed():
    """Private kernel: ``_sign_patterns``, the quaternion signs Wu's method enumerates."""
    S = _sign_patterns(10)
    assert S.shape == (512, 10)
    assert np.all(S[:, 0] == 1)
    assert len({tuple(s) for s in S}) == 512


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_noise_free_recovery(seed):
    sim = simulate(n=120, m=0, noise=Noise(), rng=seed)
    est = wu_initializer(sim.data)
    assert max(max_errors(est, sim.truth)) < 1e-8
    assert est.method == "wu" and est.wall_time > 0
    assert est.diagnostics["sign_patterns"] == 512 and est.diagnostics["converged"]


def test_closed_form_alone_is_exact_on_noise_free_data():
    # The enumeration must find the sign pattern of the canonical quaternions.
    sim = simulate(n=10, m=0, noise=Noise(), rng=3)
    R = [T[:, :3, :3] for T in (sim.data.A, sim.data.B, sim.data.C)]
    *Rs, diag = wu_closed_form(*R)
    for Rest, T in zip(Rs, sim.truth):
        assert rotation_angle(Rest.T @ T[:3, :3]) < 1e-8
    assert diag["eigenvalue"] < 1e-12


def test_noise_free_recovery_at_the_minimum():
    sim = simulate(n=MIN_MEASUREMENTS, m=0, noise=Noise(), rng=7)
    assert max(max_errors(wu_initializer(sim.data), sim.truth)) < 1e-8


def test_too_few_measurements_raise():
    assert MIN_MEASUREMENTS == 5
    sim = simulate(n=MIN_MEASUREMENTS - 1, m=0, noise=Noise(), rng=7)
    with pytest.raises(DegenerateMotionError, match="at least 5 joint measurements"):
        wu_initializer(sim.data)


def test_rotations_about_one_axis_raise():
    rng = np.random.default_rng(0)
    z = np.array([0.0, 0.0, 1.0])
    A = make_transform(exp_so3(rng.uniform(-3, 3, (20, 1)) * z), rng.normal(size=(20, 3)))
    C = make_transform(exp_so3(rng.uniform(-3, 3, (20, 1)) * z), rng.normal(size=(20, 3)))
    with pytest.raises(DegenerateMotionError):
        wu_initializer(CalibrationData(A, predict_B(A, C, *PAPER_TRUTH), C))


def test_bad_options_raise(paper_sim):
    d = paper_sim(20, 0, 0).data
    with pytest.raises(ValueError, match="max_iterations"):
        wu_initializer(d, max_iterations=-1)
    with pytest.raises(ValueError, match="tol"):
        wu_initializer(d, tol=0.0)
    with pytest.raises(ValueError, match="only `max_iterations` and `tol`"):
        calibrate(d, init="wu", init_options={"hand_eye": "park"})


def test_iteration_reaches_the_refiners_two_stage_optimum():
    # Wu's iteration (Gauss-Newton, exponential updates) and the shared refiner's
    # "two-stage" objective (MINPACK LM) minimise the same rotation cost.
    sim = simulate(n=120, m=0, noise=TABLE2, rng=11)
    wu = wu_initializer(sim.data)
    start = Estimate(*calibrate(sim.data, init="kron", refine=False).transforms, method="kron")
    lm = refine(sim.data, start, objective="two-stage")
    for a, b in zip(wu.transforms, lm.transforms):
        assert rotation_angle(a[:3, :3].T @ b[:3, :3]) < 1e-7
        assert np.linalg.norm(a[:3, 3] - b[:3, 3]) < 1e-7


def test_iteration_cap_is_respected():
    sim = simulate(n=30, m=0, noise=TABLE2, rng=2)
    R = [T[:, :3, :3] for T in (sim.data.A, sim.data.B, sim.data.C)]
    Rs = wu_closed_form(*R)[:3]
    *_, info = wu_iterate(*R, *Rs, max_iterations=1)
    assert info["iterations"] == 1 and not info["converged"]


@pytest.mark.parametrize("seed", [100, 101, 102])
def test_paper_noise_before_and_after_refinement(seed):
    # Table 2 noise, n = 120. Over 40 seeds (100-139) the largest errors over X, Y, Z
    # were 2.2 mrad / 1.8 mm for Wu's method and 2.2 mrad / 1.6 mm after the ML
    # refiner; the bounds are about twice those.
    sim = simulate(n=120, m=0, noise=TABLE2, rng=seed)
    init = calibrate(sim.data, init="wu", refine=False)
    rot, tr = max_errors(init, sim.truth)
    assert rot < 5e-3 and tr < 4e-3
    refined = calibrate(sim.data, init="wu")
    rot, tr = max_errors(refined, sim.truth)
    assert rot < 5e-3 and tr < 3.5e-3
    assert refined.method == "wu+ml" and "iterations" in refined.diagnostics["init"]
    # The same refiner from another start reaches the same optimum.
    other = calibrate(sim.data, init="kron")
    for a, b in zip(refined.transforms, other.transforms):
        assert np.abs(a - b).max() < 1e-6


@pytest.mark.parametrize("scale,seed", [(0.0, 0), (1.0, 1), (10.0, 2), (30.0, 3)])
def test_pruned_enumeration_selects_as_the_full_one(monkeypatch, scale, seed):
    # The bounds only skip patterns that cannot be among the five best: solving all
    # 512 eigenproblems must give the same pattern and rotations.
    import baselines.wu2016 as wu2016

    sim = simulate(n=30, m=0, noise=TABLE2.scaled(scale), rng=seed)
    R = [T[:, :3, :3] for T in (sim.data.A, sim.data.B, sim.data.C)]
    pruned = wu_closed_form(*R)
    monkeypatch.setattr(wu2016, "_possible_best", lambda Q, H, m, k: np.arange(len(Q)))
    full = wu_closed_form(*R)
    assert full[3]["patterns_solved_exactly"] == 512 > pruned[3]["patterns_solved_exactly"]
    assert full[3]["sign_flips"] == pruned[3]["sign_flips"]
    for a, b in zip(pruned[:3], full[:3]):
        assert np.abs(a - b).max() < 1e-12
