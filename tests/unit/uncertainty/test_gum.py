"""The GUM (JCGM 100) budget of a target point against the Laplace budget and JCGM 101."""

import numpy as np
import pytest
from scipy.stats import norm

from relax.estimate import Estimate
from relax.noise import NoiseModel
from studies.simulate import B_ONLY, simulate
from uncertainty.budget import accuracy_budget
from uncertainty.gum import gum_budget
from uncertainty.laplace import laplace_covariance
from uncertainty.posterior import Posterior

TARGET = np.array([0.01, -0.02, 0.15])


@pytest.fixture(scope="module")
def case():
    sim = simulate(40, 0, B_ONLY, rng=31)
    noise = NoiseModel(B=B_ONLY.B)
    est = Estimate(*sim.truth, method="truth", diagnostics={"noise": {"estimated": False}})
    cov = laplace_covariance(sim.data, est, noise)
    return sim.data, est, cov, noise


def _laplace_posterior(est, cov, draws, seed):
    x = np.random.default_rng(seed).multivariate_normal(np.zeros(18), cov, size=draws)
    return Posterior(
        estimate=est, samples=x, noise_samples=None, mean=x.mean(0), cov=cov, laplace=cov,
        tau=np.ones(18), acceptance=1.0, ess=draws, steps=1, walkers=1, burn=0, thin=1,
        converged=True, wall_time=0.0, mode="fixed", moves="none",
    )  # fmt: skip


def test_combined_uncertainty_equals_the_laplace_budget(case):
    """u_c (radial) against the budget's RMS over 40 000 Laplace draws propagated through the
    nonlinear chain (MC sd ~0.2 %), and the radial 95 % bound against its linear one."""
    data, est, cov, noise = case
    post = _laplace_posterior(est, cov, 40_000, 1)
    b = accuracy_budget(post, data, TARGET, "T", max_draws=40_000, rng=2)
    g = gum_budget(data, est, cov, noise, TARGET, "T", pose=b.worst_pose, rng=3, trials=20_000)
    np.testing.assert_allclose(np.sqrt(np.trace(g.cov)), b.per_pose[b.worst_pose, 1], rtol=0.01)
    np.testing.assert_allclose(g.radial_95, b.linear_95, rtol=0.01)
    # the rows add up (JCGM 100 eq. 16): X, Y, Z blocks plus the signed correlation row
    c = np.array([r["contribution_mm"] for r in g.rows])
    np.testing.assert_allclose(np.sum(np.sign(c) * c**2, axis=0), g.u_c**2, rtol=1e-10)


def test_robot_term_matches_the_point_error_formula(case):
    """C's pose error sigma at use time: cov R (s_r^2 (|q|^2 I - q q^T) + s_t^2 I) R^T."""
    data, est, cov, noise = case
    sd = (np.deg2rad(0.05), 0.2e-3)
    g = gum_budget(data, est, cov, noise, TARGET, "T", pose=3, robot_sd=sd, trials=20_000, rng=4)
    X, Y, Z = est.transforms
    q = (Z @ np.append(TARGET, 1))[:3]
    R = (Y @ data.C[3])[:3, :3]
    V = R @ (sd[0] ** 2 * (q @ q * np.eye(3) - np.outer(q, q)) + sd[1] ** 2 * np.eye(3)) @ R.T
    row = next(r for r in g.rows if r["source"].startswith("operation robot"))
    np.testing.assert_allclose(row["contribution_mm"], np.sqrt(np.diag(V)) * 1e3, rtol=1e-10)
    assert row["type"] == "B" and row["dof"] is None


def test_known_noise_gives_gaussian_k_and_a_stated_k(case):
    data, est, cov, noise = case
    g = gum_budget(data, est, cov, noise, TARGET, "T", pose=0, trials=20_000, rng=5)
    # the Type A degrees of freedom 3n - 9 = 111 (the estimate's covariance): k near 1.98
    assert np.all(g.nu_eff > 100) and np.all(np.abs(g.k - 1.98) < 0.01)
    g2 = gum_budget(data, est, cov, noise, TARGET, "T", pose=0, coverage=2, trials=20_000, rng=5)
    np.testing.assert_allclose(g2.U, 2 * g2.u_c)
    assert g2.coverage_rule == "k = 2 stated"


def test_jcgm101_adaptive_monte_carlo_validates_the_gum_result(case):
    data, est, cov, noise = case
    g = gum_budget(data, est, cov, noise, TARGET, "T", rng=6, misfit=(1.1, 0.01))
    mc = g.monte_carlo
    assert mc["numerically_converged"] and mc["trials"] >= 20_000
    assert mc["validated"], mc
    assert max(mc["endpoint_difference_mm"]) <= mc["tolerance_mm"]
    np.testing.assert_allclose(mc["u_mm"], g.u_c, rtol=0.02)
    row = next(r for r in g.rows if r["source"].startswith("model misfit"))
    np.testing.assert_allclose(
        np.square(row["contribution_mm"]), (1.1**2 - 1) / 1.1**2 * g.u_c**2, rtol=1e-10
    )


def test_jcgm101_finds_a_nonlinear_case_the_gum_gets_wrong(case):
    """30 deg of rotation uncertainty in Y at a 0.6 m lever arm: the linearised interval is off
    by far more than the tolerance, and the check says so."""
    data, est, cov, noise = case
    big = cov.copy()
    big[6:9, 6:9] = np.eye(3) * np.deg2rad(30) ** 2
    g = gum_budget(data, est, big, noise, TARGET, "T", pose=0, trials=40_000, rng=7)
    assert not g.monte_carlo["validated"]
    assert max(g.monte_carlo["endpoint_difference_mm"]) > 10 * g.monte_carlo["tolerance_mm"]


def test_tracker_in_loop_and_frames(case):
    data, est, cov, noise = case
    # the tracker's 0.2 deg at a 0.15 m lever arm bends the mean by ~0.003 mm, about delta at
    # two significant digits (0.005 mm): one digit (delta 0.05 mm) validates
    g = gum_budget(data, est, cov, noise, TARGET, "T", pose=1, tracker_in_loop=True, rng=8,
                   digits=1)  # fmt: skip
    row = next(r for r in g.rows if r["source"].startswith("tracker"))
    assert row["type"] == "B" and max(row["contribution_mm"]) > 0
    assert g.monte_carlo["validated"] and g.monte_carlo["tolerance_mm"] == 0.05
    np.testing.assert_allclose(g.monte_carlo["u_mm"], g.u_c, rtol=0.02)
    e = gum_budget(data, est, cov, noise, TARGET, "E", pose=1, trials=20_000, rng=8)
    x = next(r for r in e.rows if r["source"] == "X estimate")
    y = next(r for r in e.rows if r["source"] == "Y estimate")
    assert max(x["contribution_mm"]) > 0 and max(y["contribution_mm"]) == 0
    with pytest.raises(ValueError, match="cov"):
        gum_budget(data, est, cov[:6, :6], noise, TARGET)
    with pytest.raises(ValueError, match="coverage"):
        gum_budget(data, est, cov, noise, TARGET, coverage=-1)


def test_gaussian_k_when_every_input_is_type_b(case):
    data, est, cov, noise = case
    g = gum_budget(data, est, cov * 0, noise, TARGET, "T", pose=2, robot_sd=(1e-3, 1e-4),
                   trials=20_000, rng=9)  # fmt: skip
    np.testing.assert_allclose(g.k, norm.ppf(0.975), rtol=1e-6)
