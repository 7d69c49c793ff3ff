"""Ma et al.'s Prob3: exact on noise-free groups, registered, and the authors' MATLAB on NAO."""

import json
from pathlib import Path

import numpy as np

import relax
from baselines.ma2018 import prob1_initializer, prob3_initializer
from relax.metrics import pose_errors
from studies.scramble import simulate_held_still
from studies.simulate import TABLE2, Noise

FIXTURE = json.loads(
    (Path(__file__).parents[2] / "fixtures/peers/prob3_octave_nao.json").read_text()
)


def _max_error(est, truth):
    return max(max(v) for v in pose_errors(est, truth).values())


def test_noise_free_recovery_is_exact():
    for seed in range(2):
        sim = simulate_held_still(m=40, groups=2, noise=Noise(), rng=seed)
        est = prob3_initializer(sim.data)
        assert est.method == "prob3" and est.initial is None
        assert _max_error(est, sim.truth) < 1e-11


def test_noisy_prob3_is_prob1_refined_and_better():
    sim = simulate_held_still(m=40, groups=2, noise=Noise(B=TABLE2.B), rng=3)
    p1, p3 = prob1_initializer(sim.data), relax.calibrate(sim.data, init="prob3", refine=False)
    assert p3.method == "prob3"
    assert _max_error(p3, sim.truth) < _max_error(p1, sim.truth)


def test_authors_matlab_on_nao_has_no_finite_prob3():
    """Recorded from Ma's MATLAB under octave: Prob3 from its Prob1 returns NaN on NAO.

    So there is no finite answer to agree with (the issue's "where that code returns a
    finite result"); ours is finite and its residuals are smaller than the MATLAB Prob1's.
    """
    assert FIXTURE["prob3"]["finite"] is False
    d = relax.load_nao()
    ours = prob3_initializer(d)
    assert all(np.isfinite(T).all() for T in ours.transforms)
    theirs = [np.array(T) for T in FIXTURE["prob1"]["XYZ"]]
    r_ours = relax.residuals.frobenius_residuals(d.A, d.B, d.C, *ours.transforms)[0]
    r_theirs = relax.residuals.frobenius_residuals(d.A, d.B, d.C, *theirs)[0]
    assert np.sum(r_ours**2) < np.sum(r_theirs**2)
