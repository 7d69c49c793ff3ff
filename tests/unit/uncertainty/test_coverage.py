"""Calibration of the uncertainty over simulated data sets with known Gaussian noise.

Bounds: each coordinate's coverage over N sets is Binomial(N, 0.95) / N under a calibrated
posterior; the fast tests accept its two-sided 99.9 % region (``binomial_bounds``), the slow
one the issue's 92-98 %. The squared Mahalanobis distance of the truth is chi-square(18) per
set (mean 18, sd 6), so its mean over N sets has sd 6 / sqrt(N).
"""

from functools import partial

import numpy as np
import pytest

from relax.noise import NoiseModel
from relax.units import deg_to_rad, mm_to_m
from studies.simulate import ABC, Noise, noise_model, simulated_set
from uncertainty.coverage import binomial_bounds, coverage_check, truth_offsets


def test_truth_offsets_recover_a_known_perturbation():
    from relax.estimate import Estimate
    from relax.se3 import exp_se3

    data, truth = simulated_set(0, n=5)
    d = np.random.default_rng(0).normal(size=18) * 1e-2
    E = exp_se3(d.reshape(3, 6))
    est = Estimate(*(T @ np.linalg.inv(e) for T, e in zip(truth, E)), method="shifted")
    np.testing.assert_allclose(truth_offsets(est, truth), d, atol=1e-12)


def test_laplace_coverage_fast():
    """200 data sets, n = 30, A, B, C noise known (Laplace): every rate in the 99.9 % band.

    The mean d2 is within 10 % of 18.
    """
    r = coverage_check(partial(simulated_set, n=30), 200, noise_model(ABC), "laplace", seed=0)
    lo, hi = binomial_bounds(200)  # (0.905, 0.985)
    assert np.all((r.rates >= lo) & (r.rates <= hi)), dict(r.table())
    assert abs(r.mean_d2 - 18) < 1.8, r.mean_d2


def test_emcee_coverage_fast():
    """8 sets with emcee (B-only noise known, n = 30): mean d2 within 4 sd (6 / sqrt(8)) of 18."""
    noise = Noise(B=(deg_to_rad(0.5), mm_to_m(0.5)), distribution="gaussian")
    model = NoiseModel(B=noise.B)
    r = coverage_check(
        partial(simulated_set, n=30, noise=noise), 8, model, "emcee", seed=3, check_every=50
    )
    assert abs(r.mean_d2 - 18) < 4 * 6 / np.sqrt(8), r.mean_d2
    assert r.rates.mean() > 0.85


def test_miscalibrated_covariance_is_caught():
    """Negative control: telling the posterior the noise is half its true size fails the check."""
    half = NoiseModel(
        B=tuple(0.5 * np.array(noise_model(ABC).B)),
        A=tuple(0.5 * np.array(noise_model(ABC).A)),
        C=tuple(0.5 * np.array(noise_model(ABC).C)),
    )
    r = coverage_check(partial(simulated_set, n=30), 60, half, "laplace", seed=1)
    assert r.mean_d2 > 18 * 3 and r.rates.mean() < 0.8


def test_bad_arguments():
    with pytest.raises(ValueError, match="sets"):
        coverage_check(simulated_set, 0)
    with pytest.raises(ValueError, match="noise"):
        coverage_check(simulated_set, 2, noise=(1, 2))
    with pytest.raises(ValueError, match="method"):
        coverage_check(partial(simulated_set, n=10), 1, noise_model(ABC), "bootstrap")


@pytest.mark.slow
def test_laplace_coverage_1000_sets_n120():
    """The issue's check: 1000 sets (>= 200), n = 120: each rate in 92-98 %, mean d2 within 10 %."""
    r = coverage_check(partial(simulated_set, n=120), 1000, noise_model(ABC), "laplace", seed=10)
    assert np.all((r.rates >= 0.92) & (r.rates <= 0.98)), dict(r.table())
    assert abs(r.mean_d2 - 18) < 1.8, r.mean_d2


@pytest.mark.slow
def test_emcee_coverage_40_sets():
    """40 sets with the emcee posterior (A, B, C noise known, n = 30): rates in the 99.9 % band.

    The mean d2 is within 4 sd of 18.
    """
    r = coverage_check(partial(simulated_set, n=30), 40, noise_model(ABC), "emcee", seed=11)
    lo, hi = binomial_bounds(40)
    assert np.all((r.rates >= lo) & (r.rates <= hi)), dict(r.table())
    assert abs(r.mean_d2 - 18) < 4 * 6 / np.sqrt(40), r.mean_d2


def test_unknown_robot_noise_laplace_calibrated():
    """A, B, C noise of unknown level (n = 40): the default model ("auto") is calibrated.

    Bounds, 40 sets: the mean coverage of 18 correlated coordinates, each Binomial(40, 0.95)
    (sd 3.4 %), within 0.95 +- 0.07; the distance ratio, a mean of 40 chi-square(18) / 18
    (sd 0.053), within 1 +- 0.21 (4 sd). B-only was overconfident (measured on these sets:
    distance ratio 1.22 against 1.08; 40 sets do not separate the two decisively, paired
    t = 2.2, so that is not asserted).
    """
    from functools import partial

    from studies.simulate import ABC, simulated_set

    draw = partial(simulated_set, n=40, noise=ABC)
    auto = coverage_check(draw, 40, "auto", "laplace", seed=11)
    parts = auto.part_rates()
    assert 0.88 <= parts["overall"] <= 1.0 and 0.79 <= auto.distance_ratio <= 1.21, (parts, auto)
    assert parts["rotation"] >= 0.85 and parts["translation"] >= 0.85, parts
