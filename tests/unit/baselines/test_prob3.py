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


# -- against the MATLAB on simulated held-still groups (tests/fixtures/peers/prob3_octave_sim.json)


def _sim_fixture():
    from studies.peers.prob3 import load_fixture

    return load_fixture()


def test_fixture_records_every_simulated_case():
    from studies.peers.prob3 import CASES

    fix = _sim_fixture()
    assert set(fix["cases"]) == set(CASES)
    # the MATLAB's Prob1 is finite everywhere, its Prob3 not (it diverges at the paper's noise)
    assert all(c["prob1"]["finite"] for c in fix["cases"].values())
    assert not any(c["prob3"]["finite"] for n, c in fix["cases"].items() if n.startswith("bx1_"))


def test_noise_free_groups_agree_with_the_matlab_to_1e_6():
    """Where the MATLAB's Prob3 is finite and the data noise-free: the same X, Y, Z to 1e-6
    (measured: 2e-9, the MATLAB's own error against the truth; ours 4e-15)."""
    from studies.peers.prob3 import compare

    result = compare(names=[f"free_{s}" for s in range(4)])
    for per in result.values():
        for r in per.values():
            assert r["finite"] and r["diff"] < 1e-6
            assert r["ours_error"] < 1e-11


def _ruan_cost(data, T):
    from baselines.ma2018 import group_statistics, ruan_refinement

    stats = group_statistics(data, "A") + group_statistics(data, "C")
    _, info = ruan_refinement(stats, *T, max_iter=0)
    return info["cost"][0]


def test_noisy_groups_where_the_matlab_is_finite_ours_is_the_least_squares_point():
    """With noise the two differ (by about 7e-6 at 1e-3 x Table 2's B noise, growing with it):
    the MATLAB iterates xi = (M'M)^-1 M'b with M linearised about the measured covariance, not
    the residual's Jacobian, and stops at a step or mean residual below 1e-5, so it ends away
    from the equations' least-squares point; ours is at it: a smaller cost at ours."""
    from studies.peers.prob3 import CASES, case_data

    fix = _sim_fixture()["cases"]
    finite = [n for n in CASES if CASES[n][0] > 0 and fix[n]["prob3"]["finite"]]
    assert finite  # the small-noise cases
    for name in finite:
        d = case_data(name).data
        ours = prob3_initializer(d).transforms
        theirs = []
        for T in fix[name]["prob3"]["XYZ"]:
            M = np.eye(4)
            M[:3] = T
            theirs.append(M)
        assert _ruan_cost(d, ours) < _ruan_cost(d, theirs)
