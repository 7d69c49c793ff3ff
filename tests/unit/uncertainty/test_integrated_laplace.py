"""The Laplace approximation with unknown robot noise (scales integrated out) against emcee."""

import warnings

import numpy as np
import pytest
from scipy.stats import multivariate_normal, multivariate_t

from relax.estimate import Estimate
from relax.refiner import refine
from studies.simulate import ABC, simulate
from uncertainty.laplace import laplace_covariance
from uncertainty.posterior import PosteriorModel, sample_posterior
from uncertainty.posterior.integrated import PROPOSAL_DOF, _proposal, integrated_laplace


def _ratios(seed, n=40):
    """emcee over Laplace variance ratios (18,), and emcee over the refiner's plug-in (18,)."""
    sim = simulate(n, 0, ABC, rng=seed)
    est = refine(sim.data, Estimate(*sim.truth, method="truth"), noise="auto")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        post = sample_posterior(sim.data, est, rng=seed)
    assert post.mode == "components" and post.converged
    model = PosteriorModel(sim.data, post.estimate, "ABC")
    plug = laplace_covariance(sim.data, post.estimate, model.plug_in_noise())
    emcee_var = np.diag(post.cov)
    return emcee_var / np.diag(post.laplace), emcee_var / np.diag(plug)


@pytest.mark.parametrize("seed", [1002, pytest.param(1012, marks=pytest.mark.slow)])
def test_laplace_agrees_with_emcee_at_n40(seed):
    """A, B, C noise of unknown level, n = 40: every coordinate's variance within 20 %.

    Seeds whose translations were 1.17-1.19 times the previous (scale-averaged) correction;
    1012 is slow-only (as in the 20 sets of the next test), 1002 the default run's."""
    ratio, _ = _ratios(seed)
    assert np.all((ratio > 0.8) & (ratio < 1.2)), ratio


@pytest.mark.slow
def test_laplace_agrees_with_emcee_on_20_sets():
    """20 sets (seeds 1000-1019, n = 40): within 20 % per coordinate on every set, where the
    plug-in of the refiner's scales is not (it misses the scales' uncertainty)."""
    ratios, plug = zip(*(_ratios(seed) for seed in range(1000, 1020)))
    ratios, plug = np.array(ratios), np.array(plug)
    assert np.all((ratios > 0.8) & (ratios < 1.2)), (ratios.min(), ratios.max())
    assert plug.max() > 1.2  # the check tells the corrections apart


def test_proposal_density_is_the_mixture():
    """The proposal's log-density is the equal mixture of the log-normal (in sigma) and the
    Student-t, as scipy computes them, up to one constant."""
    mean_u = np.log([5e-3, 5e-4, 2e-3, 1e-3])
    A = np.array([[1.0, 0.2, 0.0, 0.1], [0.2, 1.0, 0.3, 0.0], [0, 0.3, 1.0, 0.4], [0.1, 0, 0.4, 1]])
    cov_u = 0.05 * A
    coords, log_q = _proposal(mean_u, cov_u, 400, seed=3)
    pos = np.all(coords[:, 1:] > 0, axis=1)
    u = np.column_stack([coords[:, 0], np.log(np.where(pos[:, None], coords[:, 1:], 1.0))])
    jac = np.r_[1.0, np.exp(mean_u[1:])]
    centre = np.r_[mean_u[0], np.exp(mean_u[1:])]
    ln = multivariate_normal(mean_u, cov_u).pdf(u) / np.prod(np.exp(u[:, 1:]), axis=1) * pos
    t = multivariate_t(centre, cov_u * np.outer(jac, jac), df=PROPOSAL_DOF).pdf(coords)
    ref = np.log(ln + t)
    np.testing.assert_allclose(log_q - ref, (log_q - ref)[0], atol=1e-9)


def test_integrated_laplace_tends_to_the_plug_in_with_much_data():
    """n = 400: the scales are well determined, so integrating them out changes the
    delta block by a few per cent only, and the importance weights are even."""
    sim = simulate(400, 0, ABC, rng=7)
    est = refine(sim.data, Estimate(*sim.truth, method="truth"), noise="ABC")
    model = PosteriorModel(sim.data, est, "ABC")
    mean, cov, effective = integrated_laplace(model)
    plug = laplace_covariance(sim.data, est, model.plug_in_noise())
    ratio = np.diag(cov[:18, :18]) / np.diag(plug)
    assert np.all((ratio > 0.97) & (ratio < 1.1)), ratio
    assert effective > 60 and np.all(np.abs(mean[:18]) < 0.2 * np.sqrt(np.diag(plug)))
    np.testing.assert_allclose(cov, cov.T)
    assert np.linalg.eigvalsh(cov)[0] > 0
