"""Ma et al.'s correspondence-free Prob1 / Prob2 and Ruan's refinement."""

import numpy as np
import pytest

from baselines.ma2018 import (
    SIGN_MATRICES,
    _covariance_residual,
    batch_candidates,
    group_statistics,
    prob1_initializer,
    prob2_initializer,
    ruan_refinement,
)
from relax import calibrate
from relax.data import CalibrationData
from relax.errors import DegenerateMotionError
from relax.metrics import b_errors, pose_errors, summarize_b_errors
from relax.se3 import adjoint, exp_se3, inverse_transform
from studies.scramble import scramble, simulate_held_still
from studies.simulate import Noise

#: Noise-free recovery achieved: about 4e-15 (rad and m) over seeds 0-4; the tolerance leaves room
#: for rounding.
EXACT = 1e-11


def _max_error(est, truth):
    return max(max(v) for v in pose_errors(est, truth).values())


@pytest.fixture(scope="module")
def clean():
    return [simulate_held_still(m=40, groups=2, noise=Noise(), rng=seed) for seed in range(3)]


@pytest.mark.parametrize("init", [prob1_initializer, prob2_initializer])
def test_noise_free_recovery_and_scrambling_changes_nothing(clean, init):
    for k, sim in enumerate(clean):
        est = init(sim.data)
        assert _max_error(est, sim.truth) < EXACT, est.method
        for fraction in (0.3, 1.0):
            mixed = scramble(sim.data, fraction, rng=10 + k)
            assert not np.array_equal(mixed.B_he, sim.data.B_he)
            other = init(mixed)
            for T, U in zip(est.transforms, other.transforms):
                np.testing.assert_allclose(U, T, atol=1e-12)
        refined = init(sim.data, refine_iterative=True)
        assert refined.method.endswith("+ruan") and refined.initial is not None
        assert _max_error(refined, sim.truth) < EXACT


def test_eight_sign_candidates_four_proper_truth_among_them(clean):
    sim = clean[0]
    X, _, Z = sim.truth
    stats = group_statistics(sim.data, "A")
    assert SIGN_MATRICES.shape == (8, 3, 3) and len({tuple(np.diag(S)) for S in SIGN_MATRICES}) == 8
    cands, info = batch_candidates(stats)
    assert cands.shape == (4, 4, 4) and len(info["signs"]) == 4
    assert np.allclose(np.linalg.det(cands[:, :3, :3]), 1.0)
    # every candidate satisfies the rotation block of the (pooled, equal-size groups) covariance
    # equation; only the truth satisfies each group's, and all of it
    errs = [np.linalg.norm(inverse_transform(Z) @ U - np.eye(4)) for U in cands]
    assert min(errs) < EXACT and sorted(errs)[1] > 0.1
    SP, SQ = (np.mean([getattr(s, k)[:3, :3] for s in stats], axis=0) for k in ("SP", "SQ"))
    for U in cands:
        Rt = U[:3, :3].T
        np.testing.assert_allclose(Rt @ SP @ Rt.T, SQ, atol=1e-13)
    for s in stats:
        Ad = adjoint(inverse_transform(Z))
        np.testing.assert_allclose(Ad @ s.SP @ Ad.T, s.SQ, atol=1e-13)
    # the C-fixed group gives X the same way
    assert (
        min(
            np.linalg.norm(inverse_transform(X) @ U - np.eye(4))
            for U in batch_candidates(group_statistics(sim.data, "C"))[0]
        )
        < EXACT
    )


def test_covariance_jacobian_matches_finite_differences(clean):
    """Private kernel: the Jacobian of ``_covariance_residual`` against central differences."""
    s = group_statistics(clean[0].data, "A")[0]
    U = exp_se3(np.array([0.3, -0.2, 0.5, 0.1, 0.2, -0.3]))
    r0, J = _covariance_residual(s, U)
    h = 1e-6
    for k in range(6):
        e = np.zeros(6)
        e[k] = h
        rp, _ = _covariance_residual(s, U @ exp_se3(e))
        rm, _ = _covariance_residual(s, U @ exp_se3(-e))
        np.testing.assert_allclose((rp - rm) / (2 * h), J[:, k], atol=1e-7)


def test_refinement_converges_back_from_a_perturbed_start(clean):
    sim = clean[1]
    stats = group_statistics(sim.data, "A") + group_statistics(sim.data, "C")
    rng = np.random.default_rng(0)
    start = [T @ exp_se3(rng.normal(0, [0.03] * 3 + [0.01] * 3)) for T in sim.truth]
    (X, Y, Z), info = ruan_refinement(stats, *start)
    assert info["converged"] and info["rank"] == 18
    assert _max_error((X, Y, Z), sim.truth) < EXACT
    assert all(b <= a for a, b in zip(info["cost"], info["cost"][1:]))


def test_noisy_simulation_refinement_improves_prob1():
    """Table 2 noise, 80 rows a group: Ruan's refinement lowers Prob1's rotation error (3 seeds)."""
    before, after = [], []
    for seed in range(3):
        sim = simulate_held_still(m=80, groups=1, kinds=("A", "C"), rng=seed)
        for store, est in (
            (before, prob1_initializer(sim.data)),
            (after, prob1_initializer(sim.data, refine_iterative=True)),
        ):
            store.append(max(v[0] for v in pose_errors(est, sim.truth).values()))
    # measured: Prob1 worst rotation error 1.51, 0.77, 1.45 deg; refined 0.19, 0.14, 0.39 deg
    assert np.degrees(np.mean(after)) < 0.5 < np.degrees(np.mean(before))


def test_missing_groups_and_degenerate_motion(clean):
    d = clean[0].data
    with pytest.raises(ValueError, match="'prob1' needs a C-fixed group"):
        prob1_initializer(CalibrationData(d.A, d.B, d.C, d.A_he, d.B_he, d.C_he))
    with pytest.raises(ValueError, match="'prob2' needs a B-fixed group"):
        prob2_initializer(
            CalibrationData(
                d.A, d.B, d.C, d.A_he, d.B_he, d.C_he, A_fc=d.A_fc, B_fc=d.B_fc, C_fc=d.C_fc
            )
        )
    with pytest.raises(ValueError, match=r"`groups` of the A-fixed group among \[0, 1\]"):
        prob1_initializer(d, groups_A=[7])
    # the operation robot turning about one axis only in the A-fixed group: R_Z is not determined
    X, Y, Z = clean[0].truth
    A = np.repeat(d.A_he[:1], 10, axis=0)
    C = d.C_he[0] @ exp_se3(np.outer(np.linspace(-0.3, 0.3, 10), [0, 0, 1, 0.1, 0, 0]))
    B = inverse_transform(A @ X) @ Y @ C @ Z
    flat = CalibrationData(d.A, d.B, d.C, A, B, C, A_fc=d.A_fc, B_fc=d.B_fc, C_fc=d.C_fc)
    with pytest.raises(DegenerateMotionError, match="spread about three axes"):
        prob1_initializer(flat)


def test_registry_and_known_noise_option(clean):
    sim = simulate_held_still(m=60, groups=1, kinds=("A", "C"), rng=4)
    est = calibrate(sim.data, init="prob1", refine=False)
    assert est.method == "prob1" and est.wall_time > 0
    # noise covariance given: still a valid estimate, and identical to the default on clean data
    from relax.noise import NoiseModel

    e0 = prob1_initializer(clean[0].data)
    e1 = prob1_initializer(clean[0].data, noise=NoiseModel(B=(1e-12, 1e-12)))
    np.testing.assert_allclose(e1.X, e0.X, atol=1e-9)


def test_nao_held_out_scrambled_and_not(nao):
    """Leave one still pose of each kind out, calibrate on the other four, evaluate B on those rows.

    Measured medians (prob1 + Ruan): 0.97 / 0.95 / 0.80 deg and 1.84 / 2.17 / 2.01 mm, identical
    when every row of the calibration groups is scrambled.
    """
    d = nao
    mixed = scramble(d, 1.0, rng=0)
    for k in range(3):
        keep = [g for g in range(3) if g != k]
        test = np.concatenate([d.he_group == k, d.fc_group == k])
        meds = []
        for data in (d, mixed):
            est = prob1_initializer(data, groups_A=keep, groups_C=keep, refine_iterative=True)
            s = summarize_b_errors(b_errors(d.A[test], d.B[test], d.C[test], *est.transforms))
            meds.append((s["median_rotation_deg"], s["median_translation_mm"]))
        np.testing.assert_allclose(meds[1], meds[0], rtol=1e-6)
        assert meds[0][0] < 1.1 and meds[0][1] < 2.5, meds
