"""PEM (LibC3P): exact on noise-free data, the authors' C++ reproduced, the shared optimum."""

import json
from pathlib import Path

import numpy as np
import pytest

import relax
from baselines.pem import pem_initializer, pem_residual, pem_solve
from studies.simulate import TABLE2, Noise, simulate

FIXTURE = json.loads((Path(__file__).parents[2] / "fixtures/peers/pem_libc3p.json").read_text())


def _design(kind, seed):
    noise = Noise() if kind == "free" else Noise(B=TABLE2.B)
    return simulate(n=40, m=0, noise=noise, rng=seed)


def test_noise_free_recovery_is_exact():
    sim = _design("free", 0)
    est = pem_initializer(sim.data, rng=0)
    for T, truth in zip(est.transforms, sim.truth):
        assert np.max(np.abs(T - truth)) < 1e-8
    assert np.max(np.abs(pem_residual(sim.data.A, sim.data.B, sim.data.C, *sim.truth))) < 1e-12


@pytest.mark.parametrize("kind", ["free", "bonly"])
def test_identity_run_matches_the_authors_cpp(kind):
    """From the identity the LM schedule is deterministic: ours must land where LibC3P's does."""
    design = FIXTURE["designs"][kind]
    for seed, ref in list(zip(design["seeds"], design["restarts_1"]["XYZ"]))[:12]:
        d = _design(kind, seed).data
        X, Y, Z, info = pem_solve(d.A, d.B, d.C, restarts=1)
        assert info["run"] == 0
        assert np.max(np.abs(np.stack([X, Y, Z])[:, :3] - np.array(ref))) < 1e-8


def test_restarts_are_seeded_and_keep_the_best_run():
    d = _design("bonly", 100).data
    a = pem_solve(d.A, d.B, d.C, restarts=3, rng=5)
    b = pem_solve(d.A, d.B, d.C, restarts=3, rng=5)
    assert a[3]["costs"] == b[3]["costs"]
    assert a[3]["cost"] == min(a[3]["costs"]) and len(a[3]["costs"]) == 3


def test_far_start_restarts_reach_the_minimum():
    """Restarts are what rescues a bad start: a random start far from truth may fail alone."""
    sim = _design("free", 3)
    X, Y, Z, info = pem_solve(sim.data.A, sim.data.B, sim.data.C, restarts=6, rng=1)
    assert info["cost"] < 1e-20
    assert max(info["costs"]) > 1.0  # at least one random start ended in another basin


def test_refined_reaches_the_common_optimum():
    d = _design("bonly", 101).data
    ours = relax.calibrate(d, init="pem", init_options={"rng": 0})
    ref = relax.calibrate(d, init="kron")
    for T, R in zip(ours.transforms, ref.transforms):
        assert np.max(np.abs(T - R)) < 1e-7


def test_bad_options_name_the_argument():
    d = _design("free", 0).data
    with pytest.raises(ValueError, match="restarts"):
        pem_initializer(d, restarts=0)
    with pytest.raises(ValueError, match="max_iterations"):
        pem_initializer(d, max_iterations=1.5)


def test_half_turn_truth_is_recovered_with_enough_restarts():
    """The closed forms' 180-degree edge case (tests/unit/relax/test_edge_cases.py) for PEM.

    PEM is a search from random starts, so there it is tested with its own option: a start
    among 12 lands in the truth's basin and the kept run is exact.
    """
    from relax.residuals import predict_B
    from relax.se3 import exp_se3, make_transform
    from relax.so3 import exp_so3

    def rot(axis, angle):
        return exp_so3(angle * np.asarray(axis, float) / np.linalg.norm(axis))

    truth = (
        make_transform(rot([1, 2, 3], np.pi), [0.1, -0.2, 0.3]),
        make_transform(rot([-2, 1, 0.5], np.pi), [1.0, 0.5, -0.2]),
        make_transform(rot([0, 0, 1], np.pi), [0.02, 0.05, 0.1]),
    )
    rng = np.random.default_rng(0)
    A, C = (exp_se3(rng.normal(size=(12, 6))) for _ in range(2))
    B = predict_B(A, C, *truth)
    X, Y, Z, info = pem_solve(A, B, C, restarts=12, rng=0)
    assert info["cost"] < 1e-20
    for T, R in zip((X, Y, Z), truth):
        assert np.max(np.abs(T - R)) < 1e-8
