"""The uncertainty of every chain (relax.chain): the Cramér–Rao bound, the posterior, coverage.

Bounds: a calibrated posterior's coverage of one coordinate over N sets is Binomial(N, 0.95) / N
(the fast tests accept its two-sided 99.9 % region, ``binomial_bounds``); the squared
Mahalanobis distance of the truth is chi-square(6k) per set (k unknowns), so its mean over N
sets has sd sqrt(12k / N).
"""

from functools import partial

import numpy as np
import pytest

from relax.chain import Chain, ChainData, ChainEstimate, refine_chain
from relax.data import CalibrationData
from relax.estimate import Estimate
from relax.noise import NoiseModel
from relax.se3 import exp_se3
from uncertainty.chain_bound import (
    chain_cramer_rao_bound,
    chain_laplace_covariance,
    noise_free_streams,
    parameter_names,
)
from uncertainty.coverage import binomial_bounds, coverage_check, truth_offsets
from uncertainty.laplace import cramer_rao_bound
from uncertainty.posterior import PosteriorModel
from uncertainty.posterior.chain import ChainPosteriorModel, sample_chain_posterior

CHAINS = ["A X B = Y", "A X = Y B", "A X = X B", "A X B Y = Z C W D"]
#: Poses spread over about a radian and 0.3 m; the measured stream's noise (0.1 deg, 0.5 mm).
_SPREAD = np.array([1, 1, 1, 0.3, 0.3, 0.3])
CAMERA = (np.radians(0.1), 0.5e-3)


def chain_set(seed, equation, n=30, noise=None):
    """A simulated data set of ``equation``: (streams, truth (k, 4, 4)).

    Random streams and unknowns, the measured stream solved from them, then Gaussian noise of
    ``noise`` ({stream: (rad, m)}, right perturbations; default the measured stream's
    :data:`CAMERA`).
    """
    rng = np.random.default_rng(seed)
    chain = Chain.parse(equation)
    truth = exp_se3(rng.normal(size=(len(chain.unknowns), 6)) * _SPREAD)
    design = {s: exp_se3(rng.normal(size=(n, 6)) * _SPREAD) for s in chain.streams}
    clean = noise_free_streams(chain, design, truth)
    noise = {chain.measured: CAMERA} if noise is None else noise
    out = dict(clean)
    for name, (r, t) in noise.items():
        out[name] = clean[name] @ exp_se3(rng.normal(size=(n, 6)) * np.repeat([r, t], 3))
    return out, truth


def _stated(r):
    """One line of a coverage result: chain, sets, mean and range of the rates, d2 ratio."""
    return (
        f"{r.chain}: {r.method}, {r.sets} sets, mean coverage {100 * r.rates.mean():.1f} % "
        f"(coordinates {100 * r.rates.min():.1f}-{100 * r.rates.max():.1f} %), "
        f"mean d2 {r.mean_d2:.2f} of {len(r.names)}"
    )


def test_dual_robot_bound_is_the_existing_one():
    """A X B = Y C Z through the chain engine: the CRB of uncertainty.laplace (a second
    implementation, relax.information) with A, B and C noise, to 1e-12 relative."""
    rng = np.random.default_rng(0)
    A, C = (exp_se3(rng.normal(size=(25, 6)) * _SPREAD) for _ in range(2))
    truth = exp_se3(rng.normal(size=(3, 6)) * _SPREAD)
    noise = NoiseModel(B=(1e-3, 1e-3), A=(2e-4, 3e-4), C=(5e-4, 1e-4))
    want = cramer_rao_bound(A, C, truth, noise)
    got = chain_cramer_rao_bound("A X B = Y C Z", {"A": A, "C": C}, truth, noise)
    assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max()


def test_dual_robot_posterior_is_the_existing_one():
    """The chain posterior of A X B = Y C Z against uncertainty.posterior.PosteriorModel (its
    own residuals): B's scales integrated out, and A, B, C noise given (the whitening of
    relax.noise against relax.chain's stream covariances), to 1e-9 in the log-density."""
    streams, truth = chain_set(1, "A X B = Y C Z", n=20)
    data = CalibrationData(A=streams["A"], B=streams["B"], C=streams["C"])
    est = Estimate(*truth, method="truth")
    cest = ChainEstimate("A X B = Y C Z", dict(zip("XYZ", truth)), "truth")
    delta = np.random.default_rng(2).normal(size=(6, 18)) * 2e-3
    noise = NoiseModel(B=(1e-3, 1e-3), A=(2e-4, 3e-4), C=(5e-4, 1e-4))
    for given in (None, noise):
        a = ChainPosteriorModel("A X B = Y C Z", streams, cest, given).log_prob(delta)
        b = PosteriorModel(data, est, given).log_prob(delta)
        np.testing.assert_allclose(a - a[0], b - b[0], atol=1e-9)


@pytest.mark.parametrize("equation", CHAINS)
def test_bound_is_the_spread_of_the_ml_estimate(equation):
    """The CRB at the truth against 40 ML refits under it (the measured stream's noise and, for
    the first stream, robot noise 0.02 deg / 0.1 mm, every scale given): the mean squared
    Mahalanobis distance of the errors is chi-square(6k) / 1 per set, mean 6k, within 4 sd of
    its mean over 40 sets (sqrt(12k / 40))."""
    chain = Chain.parse(equation)
    robot = chain.streams[0] if chain.streams[0] != chain.measured else chain.streams[1]
    noise = {chain.measured: CAMERA, robot: (np.radians(0.02), 0.1e-3)}
    p = chain.n_params
    d2 = []
    for seed in range(40):
        noisy, truth = chain_set(seed, equation, n=20, noise=noise)
        clean, _ = chain_set(seed, equation, n=20, noise={})
        crb = chain_cramer_rao_bound(chain, clean, truth, noise)
        start = ChainEstimate(chain.equation, dict(zip(chain.unknowns, truth)), "truth")
        est = refine_chain(ChainData(noisy), chain, start, noise=noise)
        e = truth_offsets(est, truth)
        d2.append(e @ np.linalg.solve(crb, e))
    assert abs(np.mean(d2) - p) < 4 * np.sqrt(2 * p / 40), np.mean(d2)


def test_bound_report_of_a_chain():
    """The JSON report: the bound at the estimate, one summary per unknown, its rotation RMS
    the square root of the trace of the rotation block."""
    from uncertainty.chain_bound import chain_bound_report

    streams, truth = chain_set(4, "A X = Y B")
    est = refine_chain(
        ChainData(streams),
        Chain.parse("A X = Y B"),
        ChainEstimate("A X = Y B", dict(zip("XY", truth)), "truth"),
    )
    rep = chain_bound_report("A X = Y B", streams, est)
    cov = np.array(rep["covariance"])
    assert set(rep["summary"]) == {"X", "Y"} and cov.shape == (12, 12)
    assert rep["summary"]["Y"]["rotation_rms_deg"] == pytest.approx(
        np.degrees(np.sqrt(np.trace(cov[6:9, 6:9])))
    )
    # at the ML estimate the bound (measured stream solved noise-free) is close to the Laplace
    np.testing.assert_allclose(np.diag(cov), np.diag(est.covariance), rtol=0.1)


def test_laplace_is_the_refiners_covariance():
    """At the refiner's recorded (profiled) scales the Laplace covariance is the refiner's own
    (two routes to the information: the solver's normal equations and the kernel's Jacobian)."""
    streams, truth = chain_set(3, "A X B = Y")
    start = ChainEstimate("A X B = Y", dict(zip("XY", truth)), "truth")
    est = refine_chain(ChainData(streams), Chain.parse("A X B = Y"), start)
    cov = chain_laplace_covariance("A X B = Y", streams, est)
    np.testing.assert_allclose(cov, est.covariance, rtol=1e-9, atol=1e-18)
    assert parameter_names("A X B = Y")[6] == "Y.wx"


@pytest.mark.parametrize("equation", CHAINS)
def test_laplace_coverage_fast(equation):
    """100 sets per chain, n = 20, the measured stream's scales unknown (profiled): every
    coordinate's coverage in Binomial(100, 0.95)'s 99.9 % region, the mean d2 within 4 sd."""
    r = coverage_check(partial(chain_set, equation=equation, n=20), 100, chain=equation, seed=0)
    lo, hi = binomial_bounds(100)
    p = len(r.names)
    assert np.all((r.rates >= lo) & (r.rates <= hi)), _stated(r)
    assert abs(r.mean_d2 - p) < 4 * np.sqrt(2 * p / 100), _stated(r)


def test_emcee_coverage_fast():
    """4 sets with the posterior of A X = Y B (n = 20, the scales integrated out): the mean
    d2 within 4 sd (sqrt(24 / 4)) of 12, and the sampler converged on each."""
    r = coverage_check(
        partial(chain_set, equation="A X = Y B", n=20),
        4,
        method="emcee",
        chain="A X = Y B",
        seed=5,
        check_every=50,
    )
    assert abs(r.mean_d2 - 12) < 4 * np.sqrt(24 / 4), _stated(r)
    assert r.rates.mean() > 0.8, _stated(r)


@pytest.fixture(scope="module")
def eye_in_hand():
    """A X B = Y (12 coordinates), n = 30, and its sampled posterior."""
    streams, _ = chain_set(7, "A X B = Y", n=30)
    return streams, sample_chain_posterior(streams, "A X B = Y", rng=0)


def test_chain_posterior_samples_the_laplace_shape(eye_in_hand):
    """The posterior's sd within 0.9-1.3 of the Laplace approximation's (integrating the
    scales out widens it a little: Student-t like, 3n = 90 degrees of freedom), converged,
    its noise draws around the true scales."""
    streams, post = eye_in_hand
    ratio = np.sqrt(np.diag(post.cov) / np.diag(post.laplace))
    assert post.converged and np.all((ratio > 0.9) & (ratio < 1.3)), ratio
    sr, st = np.median(post.noise_samples, axis=0)
    assert 0.7 < sr / CAMERA[0] < 1.3 and 0.7 < st / CAMERA[1] < 1.3, (sr, st)
    assert len(post.transforms) == 2 and post.intervals()[0]["name"] == "X.wx"


def test_budget_of_a_camera_point(eye_in_hand):
    """A point 0.3 m in front of the camera ({A X}: A_i X p): the draws' 95 % radial bound
    against the Laplace covariance propagated linearly (central differences of the point),
    within 15 % (the posterior is 0.9-1.3 times as wide); given bounds add by root-sum-square;
    a point on the target ({Y}) is the same at every measurement."""
    from uncertainty.chain_budget import chain_accuracy_budget, chain_frames

    streams, post = eye_in_hand
    assert set(chain_frames("A X B = Y")) == {"A X", "A X B", "Y"}
    b = chain_accuracy_budget(post, streams, [0.0, 0.0, 0.3], "A X", tracker_95_mm=0.4, rng=0)
    assert 0.85 < b.calibration_95 / b.linear_95 < 1.15, (b.calibration_95, b.linear_95)
    assert b.total_95 == pytest.approx(np.hypot(b.calibration_95, 0.4))
    assert b.to_dict()["frame_meaning"] == "predicted as A X p" and b.to_dict()["chain"]
    y = chain_accuracy_budget(post, streams, [0.1, 0.0, 0.0], "Y", rng=0)
    np.testing.assert_allclose(y.per_pose[:, 0], y.per_pose[0, 0])
    assert 0.85 < y.calibration_95 / y.linear_95 < 1.15


def test_budget_refusals(eye_in_hand):
    from uncertainty.budget import accuracy_budget
    from uncertainty.chain_budget import chain_accuracy_budget

    streams, post = eye_in_hand
    with pytest.raises(ValueError, match="prefix"):
        chain_accuracy_budget(post, streams, [0, 0, 0.1], "A")  # no unknown: no calibration term
    with pytest.raises(ValueError, match="prefix"):
        chain_accuracy_budget(post, streams, [0, 0, 0.1], "X B")
    with pytest.raises(ValueError, match="chain_accuracy_budget"):
        accuracy_budget(post, None, [0, 0, 0.1])


def test_bad_chain_arguments():
    streams, truth = chain_set(0, "A X B = Y", n=10)
    with pytest.raises(ValueError, match="measured stream 'B'"):
        chain_cramer_rao_bound("A X B = Y", streams, truth, {"A": (1e-3, 1e-3)})
    with pytest.raises(ValueError, match="streams of"):
        coverage_check(
            partial(chain_set, equation="A X B = Y"), 2, {"Q": (1, 1)}, chain="A X B = Y"
        )
    with pytest.raises(ValueError, match="ChainEstimate"):
        ChainPosteriorModel("A X B = Y", streams, None)
    with pytest.raises(ValueError, match="moves"):
        sample_chain_posterior(streams, "A X B = Y", moves="gibbs")


@pytest.mark.slow
@pytest.mark.parametrize("equation", CHAINS)
def test_emcee_coverage_per_chain(equation):
    """The issue's check per chain: the emcee posterior over 100 sets (n = 20, the measured
    stream's noise 0.1 deg / 0.5 mm of unknown level): mean coverage of the 95 % intervals in
    92-98 %, every coordinate in Binomial(100, 0.95)'s 99.9 % region (0.88-0.99), the mean d2
    within 4 sd of 6k."""
    r = coverage_check(
        partial(chain_set, equation=equation, n=20),
        100,
        method="emcee",
        chain=equation,
        seed=20,
        check_every=50,
    )
    print(_stated(r))
    p = len(r.names)
    lo, hi = binomial_bounds(100)
    assert 0.92 <= r.rates.mean() <= 0.98, _stated(r)
    assert np.all((r.rates >= lo) & (r.rates <= hi)), _stated(r)
    assert abs(r.mean_d2 - p) < 4 * np.sqrt(2 * p / 100), _stated(r)


@pytest.mark.slow
@pytest.mark.parametrize("equation", CHAINS)
def test_laplace_coverage_1000_sets_per_chain(equation):
    """Laplace (the refiner's profiled scales) over 1000 sets at n = 20: every coordinate's
    coverage in 92-98 %, the mean d2 within 4 sd of p nu / (nu - 2), its value where each
    coordinate is Student-t with nu = 3n - p / 2 degrees of freedom (the scales estimated from
    the residuals: 3n per part, p / 2 of them spent on the fit); 4 sd = 4 sqrt(2p / 1000)."""
    r = coverage_check(partial(chain_set, equation=equation, n=20), 1000, chain=equation, seed=30)
    print(_stated(r))
    p = len(r.names)
    nu = 3 * 20 - p / 2
    assert np.all((r.rates >= 0.92) & (r.rates <= 0.98)), _stated(r)
    assert abs(r.mean_d2 - p * nu / (nu - 2)) < 4 * np.sqrt(2 * p / 1000), _stated(r)
