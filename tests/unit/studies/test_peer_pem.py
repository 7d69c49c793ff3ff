"""PEM's noisy statistics against the authors' C++ (LibC3P), recorded on the same draws.

The fixture holds the C++'s X, Y, Z per draw (120 B-only draws of two designs, 1 and 3 runs,
and 20 noise-free designs each); ours must give the same answer per draw where both succeed and
the same statistics within sampling error.
"""

import numpy as np
import pytest
from scipy import stats

from studies.peers import pem as peer_pem
from studies.peers.pem import DESIGNS, FAILURE_DEG, RUNS, load_fixture, statistics

FIX = load_fixture()


def test_fixture_has_every_design_and_run():
    for name in DESIGNS:
        for r in RUNS:
            assert FIX[f"{name}_XYZ_{r}"].shape == (peer_pem.DRAWS, 3, 3, 4)
            assert FIX[f"{name}_free_XYZ_{r}"].shape == (len(peer_pem.FREE_SEEDS), 3, 3, 4)
    assert "solveAXB_YCZ_PEM" in FIX["meta"]["source"]


@pytest.mark.parametrize("name", sorted(DESIGNS))
def test_first_draws_match_the_cpp_per_draw(name):
    """The fast version of the slow test: 4 draws from the identity, 2 with 3 runs."""
    sets = peer_pem.draws(name, 4)
    for r, count in ((1, 4), (3, 2)):
        ours, _ = peer_pem.run_ours(sets[:count], r)
        assert np.max(np.abs(ours - FIX[f"{name}_XYZ_{r}"][:count])) < 1e-8


def test_noise_free_designs_match_the_cpp_from_the_identity():
    sims = peer_pem.free_designs("libc3p")[:3]
    ours, _ = peer_pem.run_ours([s.data for s in sims], 1)
    assert np.max(np.abs(ours - FIX["libc3p_free_XYZ_1"][:3])) < 1e-8
    for o, s in zip(ours, sims):  # and the noise-free answer is the truth
        assert np.max(np.abs(o - np.stack(s.truth)[:, :3])) < 1e-8


def test_statistics_counts_failures_and_scores_the_rest():
    sim = peer_pem.design("libc3p")
    truth = np.stack(sim.truth)[:, :3]
    crb = peer_pem.bound("libc3p")
    turned = truth.copy()
    angle = np.deg2rad(2 * FAILURE_DEG)  # X turned by twice the threshold about z: a failure
    Rz = np.array(
        [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]]
    )
    turned[0, :, :3] = truth[0, :, :3] @ Rz
    shifted = truth.copy()
    shifted[1, 0, 3] += 1e-3  # Y 1 mm off: not a failure, error 1e-6 m^2
    s = statistics(np.stack([truth, turned, shifted]), np.array([1.0, 2.0, 3.0]), sim.truth, crb)
    assert s["failed"] == 1 and list(s["ok"]) == [True, False, True]
    assert s["median_ms"] == pytest.approx(2000.0)
    expected = np.zeros(6)
    expected[3] = 1e-6 / 2 / crb[3]  # the mean over the two scored draws
    assert np.allclose(s["ratio"], expected, rtol=1e-9, atol=1e-6)


def _clopper_pearson(k, n, level=0.95):
    a = (1 - level) / 2
    lo = 0.0 if k == 0 else stats.beta.ppf(a, k, n - k + 1)
    hi = 1.0 if k == n else stats.beta.ppf(1 - a, k + 1, n - k)
    return lo, hi


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(DESIGNS))
def test_all_draws_reproduce_the_cpp_statistics(name):
    """120 draws, 1 and 3 runs: per-draw agreement, ratios within 2 standard errors, and our
    failure count inside the C++'s 95 % Clopper-Pearson interval (0 of 120: at most 3.0 %)."""
    result = peer_pem.compare(name)
    for res in result.values():
        cpp, ours = res["cpp"], res["ours"]
        assert res["max_diff"] < 1e-8
        assert np.all(np.abs(ours["ratio"] - cpp["ratio"]) <= 2 * cpp["ratio_se"])
        lo, hi = _clopper_pearson(cpp["failed"], cpp["draws"])
        assert lo <= ours["failed"] / ours["draws"] <= hi


@pytest.mark.slow
def test_translation_scale_reproduces_the_issues_x_rotation_inefficiency():
    """The issue's C++ figure, X rotation 16.1: at translations of 0.3 m the C++ (and ours)
    give a ratio within 2 standard errors of it; with the authors' 1 m it is 3 times larger."""
    at03 = peer_pem.compare("t0.3", runs=(1,))[1]["cpp"]
    assert abs(at03["ratio"][0] - 16.1) <= 2 * at03["ratio_se"][0]
    at1 = peer_pem.compare("libc3p", runs=(1,))[1]["cpp"]
    assert at1["ratio"][0] > 3 * 16.1
