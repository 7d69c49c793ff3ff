"""The efficiency statistics (:mod:`uncertainty.efficiency`) against a simulation of the bound."""

import numpy as np

from uncertainty.efficiency import bound_parts, ratio_spread


def test_ratio_spread_matches_simulation(fixed_b_crb):
    crb = fixed_b_crb
    rng = np.random.default_rng(2)
    e = rng.multivariate_normal(np.zeros(18), crb, size=20000)
    sq = np.stack([np.sum(e[:, 3 * k : 3 * k + 3] ** 2, axis=1) for k in range(6)], axis=1)
    rel = sq / bound_parts(crb)
    assert np.allclose(rel.mean(axis=0), 1, atol=0.04)
    assert np.allclose(rel.std(axis=0), ratio_spread(crb), rtol=0.06)
