"""Fu et al. 2020: exact on noise-free data, the shared optimum, its held-still group declared."""

import numpy as np
import pytest

import relax
from baselines.fu2020 import fu_initializer, solve_yz_dual_quaternion
from relax.registry import get_initializer
from studies.scramble import simulate_held_still
from studies.simulate import TABLE2, Noise, simulate


def test_noise_free_recovery_is_exact():
    for seed in range(3):
        sim = simulate_held_still(m=40, groups=2, noise=Noise(), rng=seed)
        est = fu_initializer(sim.data)
        assert est.method == "fu"
        for T, truth in zip(est.transforms, sim.truth):
            assert np.max(np.abs(T - truth)) < 1e-8
        # The last two singular values of the stacked Y, Z equations vanish, the third does not.
        sv = est.diagnostics["singular_values"]
        assert sv[1] < 1e-10 and sv[2] < 1e-10 and sv[0] > 1e-3


def test_step_two_is_independent_of_the_measurements_signs():
    """Each transform's dual quaternion has two signs; the chained sign choice must absorb them."""
    sim = simulate(n=30, m=0, noise=Noise(), rng=4)
    d, (X, Y, Z) = sim.data, sim.truth
    # Half-turns about random axes make canonical (w >= 0) signs disagree along the chain.
    Yh, Zh, _ = solve_yz_dual_quaternion(d.A, d.B, d.C, X)
    assert np.max(np.abs(Yh - Y)) < 1e-8 and np.max(np.abs(Zh - Z)) < 1e-8


def test_refined_reaches_the_common_optimum():
    sim = simulate_held_still(m=40, groups=2, noise=Noise(B=TABLE2.B), rng=7)
    ours = relax.calibrate(sim.data, init="fu")
    ref = relax.calibrate(sim.data, init="kron")
    for T, R in zip(ours.transforms, ref.transforms):
        assert np.max(np.abs(T - R)) < 1e-7


def test_registered_with_reference_and_its_held_still_group():
    init = get_initializer("fu")
    assert "10.1109/LRA.2020.2988407" in init.reference
    assert init.requirements.held_still == ("C",)
    sim = simulate(n=20, m=0, noise=Noise(), rng=0)
    with pytest.raises(ValueError, match="fu"):
        relax.calibrate(sim.data, init="fu")


def test_called_directly_without_a_c_fixed_group_says_so():
    """Not numpy's "need at least one array to concatenate" from the empty group."""
    from baselines.fu2020 import fu_initializer

    sim = simulate(n=20, m=5, noise=Noise(), rng=0)
    with pytest.raises(ValueError, match="'fu' needs a C-fixed group"):
        fu_initializer(sim.data)
