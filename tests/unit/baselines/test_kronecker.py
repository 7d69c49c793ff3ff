"""The Kronecker closed form (Wang et al. 2021) as an initializer."""

import numpy as np
import pytest

from baselines.kronecker import MIN_MEASUREMENTS, _gram, _system, kronecker_initializer
from relax.calibrate import calibrate
from relax.data import CalibrationData
from relax.errors import DegenerateMotionError
from relax.metrics import pose_errors
from relax.registry import initializers
from relax.residuals import predict_B
from relax.se3 import make_transform
from relax.so3 import exp_so3
from studies.simulate import PAPER_TRUTH, TABLE2, Noise, simulate


def max_errors(est, truth):
    pe = pose_errors(est, truth)
    return max(v[0] for v in pe.values()), max(v[1] for v in pe.values())


def one_axis_data(n=20, rng=0):
    """Every rotation (A, C, so B with the paper's truths) about z: R_X, R_Y, R_Z undetermined."""
    rng = np.random.default_rng(rng)
    z = np.array([0.0, 0.0, 1.0])
    A = make_transform(exp_so3(rng.uniform(-3, 3, (n, 1)) * z), rng.normal(size=(n, 3)))
    C = make_transform(exp_so3(rng.uniform(-3, 3, (n, 1)) * z), rng.normal(size=(n, 3)))
    return CalibrationData(A, predict_B(A, C, *PAPER_TRUTH), C)


def test_registered():
    assert "kron" in initializers()
    assert "A" not in initializers()["kron"].requirements.held_still


def test_gram_matches_the_stacked_system():
    """Private kernel: ``_gram`` (the 9x9 Gram matrix) is ``K^T K`` of ``_system``'s stack."""
    d = simulate(n=15, m=0, rng=4).data
    R = [T[:, :3, :3] for T in (d.A, d.B, d.C)]
    K = _system(*R)
    assert np.abs(K.T @ K - _gram(*R)).max() < 1e-12


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_noise_free_recovery(seed):
    sim = simulate(n=120, m=0, noise=Noise(), rng=seed)
    est = kronecker_initializer(sim.data)
    assert max(max_errors(est, sim.truth)) < 1e-8
    assert est.method == "kron" and est.wall_time > 0
    assert est.diagnostics["rank_one_ratio"] < 1e-10


def test_noise_free_recovery_at_the_minimum():
    sim = simulate(n=MIN_MEASUREMENTS, m=0, noise=Noise(), rng=7)
    assert max(max_errors(kronecker_initializer(sim.data), sim.truth)) < 1e-8


def test_too_few_measurements_raise():
    assert MIN_MEASUREMENTS == 10
    sim = simulate(n=MIN_MEASUREMENTS - 1, m=0, noise=Noise(), rng=7)
    with pytest.raises(DegenerateMotionError, match="at least 10 joint measurements"):
        kronecker_initializer(sim.data)
    with pytest.raises(DegenerateMotionError, match="at least 10"):
        calibrate(sim.data, init="kron")


def test_rotations_about_one_axis_raise():
    with pytest.raises(DegenerateMotionError, match="null space"):
        kronecker_initializer(one_axis_data())


def test_unknown_option_raises(paper_sim):
    with pytest.raises(ValueError, match="no options"):
        kronecker_initializer(paper_sim(20, 0, 0).data, hand_eye="park")


@pytest.mark.parametrize("seed", [100, 101, 102])
def test_paper_noise_before_and_after_refinement(seed):
    # Table 2 noise, n = 120. Over 40 seeds (100-139) the largest errors over X, Y, Z
    # were 2.2 mrad / 1.9 mm for the closed form and 2.2 mrad / 1.6 mm after the ML
    # refiner; the bounds are about twice those.
    sim = simulate(n=120, m=0, noise=TABLE2, rng=seed)
    init = calibrate(sim.data, init="kron", refine=False)
    rot, tr = max_errors(init, sim.truth)
    assert rot < 5e-3 and tr < 4e-3
    refined = calibrate(sim.data, init="kron")
    rot, tr = max_errors(refined, sim.truth)
    assert rot < 5e-3 and tr < 3.5e-3
    assert refined.method == "kron+ml" and refined.initial.method == "kron"
    assert "rank_one_ratio" in refined.diagnostics["init"]


def test_refinement_improves_rotation_on_average():
    # Mean over 10 seeds of the largest rotation error: refined below closed form
    # (measured over seeds 100-139: median 0.95 vs 1.23 mrad).
    before, after = [], []
    for seed in range(200, 210):
        sim = simulate(n=120, m=0, noise=TABLE2, rng=seed)
        before.append(max_errors(calibrate(sim.data, init="kron", refine=False), sim.truth)[0])
        after.append(max_errors(calibrate(sim.data, init="kron"), sim.truth)[0])
    assert np.mean(after) < np.mean(before)


def test_poorly_separated_null_vector_warns_on_nao(nao):
    # NAO's head and hand rotations nearly share one axis each: the noise fills the
    # near-null space (measured gap 1.007, rank-one ratio 0.99), so the closed form
    # says it is unreliable; at Table 2 noise on the Puma560 design the gap is about 100.
    import warnings

    from relax.errors import DegeneracyWarning

    with pytest.warns(DegeneracyWarning, match="poorly separated"):
        est = kronecker_initializer(nao)
    assert est.diagnostics["null_space_gap"] < 3
    with warnings.catch_warnings():
        warnings.simplefilter("error", DegeneracyWarning)
        est = kronecker_initializer(simulate(n=120, m=0, noise=TABLE2, rng=0).data)
    assert est.diagnostics["null_space_gap"] > 30
