"""Our chains against LibC3P's C++ on the same AXBY = ZCWD and AX = YB data (the fixture holds
its outputs; studies/peers/c3p_chains.py says how they were made)."""

import pytest

from studies.peers import c3p_chains as c3p


@pytest.fixture(scope="module")
def fixture():
    return c3p.load_fixture()


def test_the_fixture_ran_on_the_data_our_simulator_gives(fixture):
    c3p.check_inputs(fixture)
    assert "LibC3P" in fixture["meta"]["source"] and fixture["meta"]["digests"]


@pytest.mark.parametrize("chain", sorted(c3p.CHAINS))
def test_libc3p_recovers_our_truth_on_noise_free_data(fixture, chain):
    # an outside oracle for our letters and orders: LibC3P's X, Y (Z, W) are ours
    sets = c3p.data_sets(chain, free=True)
    for key in (k for k in fixture if k.startswith(f"{chain}_free_") and k.endswith("_T")):
        s = c3p.scores(fixture[key], sets)
        assert s["max_rotation_deg"] < 1e-8 and s["max_translation_mm"] < 1e-7, key


@pytest.mark.parametrize("chain", sorted(c3p.CHAINS))
def test_our_ml_beats_libc3p_on_the_same_noisy_sets(fixture, chain):
    # 40 sets at noise x1: LibC3P's unweighted Frobenius LM measured 1.2-4.0 times the bound
    # per part on AXBY = ZCWD and 1.4-3.0 on AX = YB; the ML given the noise is near 1 (a mean
    # of 40 ratios: standard error about 0.13) and below LibC3P's in every part, set for set the
    # same data
    sets = c3p.data_sets(chain)
    ours = c3p.scores(c3p.run_ours(sets, known=True)[0], sets)
    theirs = c3p.scores(fixture[f"{chain}_draws_PEM_T"], sets)
    parts = [k for k in ours if k.endswith(("_rotation", "_translation"))]
    assert len(parts) == 2 * len(sets[0].chain.unknowns)
    for p in parts:
        assert 0.6 < ours[p] < 1.6, (p, ours[p])
        assert ours[p] < theirs[p], (p, ours[p], theirs[p])
