"""The emcee posterior over X, Y, Z: log-probability, sampling, Laplace agreement, backends."""

import warnings

import numpy as np
import pytest

from relax.estimate import Estimate
from relax.noise import NoiseModel
from relax.refiner import refine
from relax.residuals import tangent_residuals
from relax.se3 import exp_se3
from relax.units import DEG_PER_RAD, MM_PER_M, deg_to_rad, mm_to_m
from studies.simulate import B_ONLY, TABLE2, Noise, simulate
from uncertainty.posterior import PosteriorModel, sample_posterior


def _refined(n, noise, seed, model_noise=None):
    sim = simulate(n, 0, noise, rng=seed)
    # Start at the truth: the refiner then finds the ML estimate without an initializer's help.
    est = refine(sim.data, Estimate(*sim.truth, method="truth"), noise=model_noise)
    return sim, est


@pytest.fixture(scope="module")
def paper120():
    sim, est = _refined(120, TABLE2, 1)
    post = sample_posterior(sim.data, est, rng=0)
    return sim, est, post


def test_log_prob_matches_direct_residuals():
    """The fast log-probability equals the one built from relax.residuals.tangent_residuals."""
    sim, est = _refined(20, TABLE2, 3)
    d = sim.data
    rng = np.random.default_rng(0)
    theta = rng.normal(size=(5, 18)) * 2e-2
    theta[0] = 0
    noise = NoiseModel(B=(0.01, 0.001), A=(0.004, 0.0004))
    fixed = PosteriorModel(d, est, noise)
    marg = PosteriorModel(d, est)
    X0, Y0, Z0 = est.transforms
    P0 = tangent_residuals(d.A, d.B, d.C, X0, Y0, Z0, jacobian=False)[2]
    L = noise.whitening(d.A, X0, Z0, P0)
    lp_f, lp_m = fixed.log_prob(theta), marg.log_prob(theta)
    ref_f, ref_m = [], []
    for th in theta:
        E = exp_se3(th.reshape(3, 6))
        X, Y, Z = X0 @ E[0], Y0 @ E[1], Z0 @ E[2]
        r = tangent_residuals(d.A, d.B, d.C, X, Y, Z, jacobian=False)[0]
        np.testing.assert_allclose(fixed.residuals(th[None])[0], r, atol=1e-12)
        th_rot = np.linalg.norm(th.reshape(3, 6)[:, :3], axis=1)
        haar = (
            2 * np.sum(np.log(2 * (1 - np.cos(th_rot)) / th_rot**2)) if np.all(th_rot > 0) else 0.0
        )
        rw = np.einsum("nij,nj->ni", L, r)
        ref_f.append(-0.5 * np.sum(rw**2) + haar)
        ref_m.append(
            -1.5 * d.n * (np.log(np.sum(r[:, :3] ** 2)) + np.log(np.sum(r[:, 3:] ** 2))) + haar
        )
    np.testing.assert_allclose(lp_f - lp_f[0], np.array(ref_f) - ref_f[0], rtol=1e-9, atol=1e-8)
    np.testing.assert_allclose(lp_m - lp_m[0], np.array(ref_m) - ref_m[0], rtol=1e-9, atol=1e-8)


def test_fast_log_handles_large_rotations():
    """Residual rotations beyond 90 degrees take the robust route and stay exact."""
    sim, est = _refined(10, TABLE2, 4)
    m = PosteriorModel(sim.data, est)
    th = np.zeros((1, 18))
    th[0, 12:15] = [2.0, -1.0, 0.5]  # 2.3 rad on Z
    E = exp_se3(th.reshape(3, 6))
    X0, Y0, Z0 = est.transforms
    r = tangent_residuals(sim.data.A, sim.data.B, sim.data.C, X0, Y0, Z0 @ E[2], jacobian=False)[0]
    np.testing.assert_allclose(m.residuals(th)[0], r, atol=1e-10)


def test_laplace_and_emcee_agree_at_paper_noise(paper120):
    """Variances of the 18 coordinates within 20 % of the Laplace approximation (n=120, Table 2)."""
    _, _, post = paper120
    ratio = np.diag(post.cov) / np.diag(post.laplace)
    assert np.all((ratio > 0.8) & (ratio < 1.2)), ratio
    # every direction, not only the axes: generalised eigenvalues of (emcee, Laplace)
    L = np.linalg.cholesky(post.laplace)
    Li = np.linalg.inv(L)
    eig = np.linalg.eigvalsh(Li @ post.cov @ Li.T)
    assert eig.min() > 0.8 and eig.max() < 1.2, eig
    assert post.converged and post.steps > 50 * post.tau.max()
    assert post.walkers >= 4 * 18 and 0.1 < post.acceptance < 1
    assert post.ess >= 2000


def test_posterior_near_the_cramer_rao_bound():
    """Known Gaussian B noise, n=120: posterior variances within 20 % of the bound at the truth."""
    from uncertainty.laplace import cramer_rao_bound

    noise = Noise(B=(deg_to_rad(0.5), mm_to_m(0.5)), distribution="gaussian")
    model = NoiseModel(B=noise.B)
    sim, est = _refined(120, noise, 12, model_noise=model)
    post = sample_posterior(sim.data, est, model, rng=6)
    crb = cramer_rao_bound(sim.data.A, sim.data.C, sim.truth, model)
    ratio = np.diag(post.cov) / np.diag(crb)
    assert np.all((ratio > 0.8) & (ratio < 1.2)), ratio


def test_posterior_outputs(paper120):
    sim, est, post = paper120
    X, Y, Z = post.transforms
    S = post.samples.shape[0]
    assert X.shape == Y.shape == Z.shape == (S, 4, 4)
    assert post.cov.shape == (18, 18) and post.mean.shape == (18,)
    iv = post.intervals()
    assert [i["unit"] for i in iv[:6]] == ["deg"] * 3 + ["mm"] * 3
    sd = np.sqrt(np.diag(post.cov))
    # a Gaussian's 95 % interval is 3.92 sd wide
    widths = np.array([i["upper"] - i["lower"] for i in iv]) / np.tile(
        np.r_[[DEG_PER_RAD] * 3, [MM_PER_M] * 3], 3
    )
    np.testing.assert_allclose(widths / sd, 3.92, rtol=0.08)
    ns = post.noise_samples
    # Table 2 puts noise on A and C too: the default ("auto") finds it and samples A's and C's
    # rotation scales beside B's; uniform half-widths 0.5 deg (B) and 0.25 deg (A, C) are
    # standard deviations 0.289 deg and 0.144 deg
    assert post.mode == "components" and post.noise_selection["model"] == "ABC"
    assert ns.shape == (S, 4)
    med = np.rad2deg(np.median(ns, axis=0))
    assert 0.2 < med[0] < 0.4 and 0.08 < med[2] < 0.22 and 0.05 < med[3] < 0.3, med
    summary = post.summary()
    assert summary["noise_selection"]["abc_score"] > summary["noise_selection"]["threshold"]
    assert len(summary["noise_C"]["sigma_rotation_deg"]) == 3
    assert summary["diagnostics"]["converged"] and len(summary["intervals_95"]) == 18


def _importance_reference(model, draws, rng):
    """Self-normalised importance sampling from a wide multivariate t about the Laplace Gaussian."""
    mean, cov = model.laplace()
    nu, d = 4.0, mean.size
    L = np.linalg.cholesky(cov) * 1.5
    z = rng.standard_normal((draws, d))
    w = np.sqrt(nu / rng.chisquare(nu, size=draws))[:, None]
    x = mean + (z * w) @ L.T
    u = np.linalg.solve(L, (x - mean).T).T
    logq = -0.5 * (nu + d) * np.log1p(np.sum(u * u, axis=1) / nu)
    logp = np.concatenate([model.log_prob(x[k : k + 5000]) for k in range(0, draws, 5000)])
    lw = logp - logq
    wt = np.exp(lw - lw.max())
    wt /= wt.sum()
    m = wt @ x
    c = (x - m).T @ ((x - m) * wt[:, None])
    return m, c, 1.0 / np.sum(wt**2)


def _non_gaussian_case():
    return _refined(8, TABLE2.scaled(6.0), 5)


def test_default_moves_sample_a_non_gaussian_posterior():
    """Few measurements, large noise: emcee's draws agree with an importance-sampling reference."""
    from relax.refiner import refine as _refine

    sim, est = _non_gaussian_case()
    a = sample_posterior(sim.data, est, rng=1)
    model = PosteriorModel(sim.data, _refine(sim.data, est, noise="B"))
    m, c, ess = _importance_reference(model, 200_000, np.random.default_rng(2))
    assert ess > 3000, ess
    sd = np.sqrt(np.diag(c))
    # MC error of emcee's mean: sd / sqrt(ESS ~ 1e4); of the variances ~ 2-3 %
    assert np.all(np.abs(a.mean - m[:18]) < 0.1 * sd), (a.mean - m[:18]) / sd
    ratio = np.diag(a.cov) / np.diag(c)
    assert np.all((ratio > 0.85) & (ratio < 1.15)), ratio
    # and the posterior here is not the Laplace Gaussian, so the check has teeth
    lap = np.diag(c) / np.diag(a.laplace)
    assert np.max(np.abs(lap - 1)) > 0.25, lap


@pytest.mark.slow
def test_differential_evolution_alone_agrees():
    """The same non-Gaussian posterior with DE moves only (no Laplace proposal)."""
    sim, est = _non_gaussian_case()
    a = sample_posterior(sim.data, est, rng=1)
    b = sample_posterior(sim.data, est, moves="de", rng=2, max_steps=30000)
    sd = np.sqrt(np.diag(b.cov))
    assert np.all(np.abs(a.mean - b.mean) < 0.15 * sd), (a.mean - b.mean) / sd
    ratio = np.diag(a.cov) / np.diag(b.cov)
    assert np.all((ratio > 0.8) & (ratio < 1.25)), ratio


def test_sampled_noise_scales_match_marginal():
    """Sampling log-sigma explicitly (20-d) gives the posterior of integrating it out (18-d)."""
    sim, est = _refined(30, Noise(B=(deg_to_rad(0.5), mm_to_m(0.5)), distribution="gaussian"), 6)
    m = sample_posterior(sim.data, est, rng=3)
    s = sample_posterior(sim.data, est, sample_noise=True, rng=4)
    assert s.mode == "sampled" and m.mode == "marginal" and s.tau.shape == (20,)
    ratio = np.diag(s.cov) / np.diag(m.cov)
    assert np.all((ratio > 0.85) & (ratio < 1.18)), ratio
    np.testing.assert_allclose(
        np.median(s.noise_samples, 0), np.median(m.noise_samples, 0), rtol=0.03
    )


def test_fixed_noise_with_A_and_C():
    """Known A, B, C noise: 18-d posterior, covariance near Laplace's from the propagated model."""
    noise = Noise(
        A=(deg_to_rad(0.25), mm_to_m(0.25)),
        B=(deg_to_rad(0.5), mm_to_m(0.5)),
        C=(deg_to_rad(0.25), mm_to_m(0.25)),
        distribution="gaussian",
    )
    model = NoiseModel(B=noise.B, A=noise.A, C=noise.C)
    sim, est = _refined(40, noise, 7, model_noise=model)
    post = sample_posterior(sim.data, est, model, rng=5)
    assert post.mode == "fixed" and post.noise_samples is None
    ratio = np.diag(post.cov) / np.diag(post.laplace)
    assert np.all((ratio > 0.85) & (ratio < 1.18)), ratio


def test_cap_warns_and_reports_not_converged():
    sim, est = _refined(20, TABLE2, 8)
    with pytest.warns(RuntimeWarning, match="cap of 60 steps"):
        post = sample_posterior(sim.data, est, moves="stretch", max_steps=60, check_every=30, rng=0)
    assert not post.converged and post.warnings and post.steps == 60


def test_bad_arguments():
    sim, est = _refined(10, TABLE2, 9)
    with pytest.raises(ValueError, match="walkers"):
        sample_posterior(sim.data, est, walkers=21)
    with pytest.raises(ValueError, match="walkers"):
        sample_posterior(sim.data, est, walkers=70)
    with pytest.raises(ValueError, match="moves"):
        sample_posterior(sim.data, est, moves="slice")
    with pytest.raises(ValueError, match="noise"):
        sample_posterior(sim.data, est, noise=(0.01, 0.001))
    with pytest.raises(ValueError, match="data"):
        sample_posterior(sim.data.A, est)
    with pytest.raises(ValueError, match="theta"):
        PosteriorModel(sim.data, est).log_prob(np.zeros((2, 17)))


def test_hdf5_backend_resumes(tmp_path):
    pytest.importorskip("h5py")
    sim, est = _refined(20, TABLE2, 10)
    path = tmp_path / "chain.h5"
    # B's scales only (noise="B"): the backend is the same for every mode, and "auto" would pick
    # "ABC" on Table 2 noise, whose warm-up chains were 90 % of this test's time.
    b = {"noise": "B"}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        first = sample_posterior(
            sim.data, est, backend=path, max_steps=100, **b, tau_multiple=1e6, rng=0
        )
        assert first.steps == 100
        with pytest.raises(ValueError, match="overwrite"):
            sample_posterior(sim.data, est, backend=path, max_steps=150, rng=0, **b)
        more = sample_posterior(
            sim.data, est, backend=path, resume=True, max_steps=150, tau_multiple=1e6, rng=1, **b
        )
    assert more.steps == 150
    other, est2 = _refined(20, TABLE2, 11)
    with pytest.raises(ValueError, match="belong"):
        sample_posterior(other.data, est2, backend=path, resume=True, max_steps=200, **b)


def test_to_arviz(paper120):
    az = pytest.importorskip("arviz")
    _, _, post = paper120
    idata = post.to_arviz()
    assert idata.posterior["Y_vx"].shape == (1, len(post.samples))
    assert float(idata.posterior["Y_vx"].std()) == pytest.approx(np.sqrt(post.cov[9, 9]), rel=1e-3)
    assert float(az.ess(idata, var_names=["Y_vx"])["Y_vx"]) > 1000


def test_component_likelihood_matches_scipy():
    """The 3x3 Schur-complement likelihood against scipy's Gaussian with Sigma_i(s) built whole."""
    from scipy.stats import multivariate_normal

    from uncertainty.posterior.components import ComponentLikelihood

    sim = simulate(8, 0, TABLE2, rng=3)
    X, Y, Z = sim.truth
    d = sim.data
    r, _, P = tangent_residuals(d.A, d.B, d.C, X, Y, Z, jacobian=False)
    lik = ComponentLikelihood.at(X, Z, P)
    rng = np.random.default_rng(1)
    s = np.exp(rng.normal(-9, 1.5, (4, 4)))
    rr = r[None] + rng.normal(0, 1e-3, (4,) + r.shape)
    ours = lik.log_likelihood(rr, s)
    ref = [
        sum(
            multivariate_normal(np.zeros(6), S).logpdf(x) for x, S in zip(rr[k], lik.covariances(v))
        )
        + 3 * d.n * np.log(2 * np.pi)
        for k, v in enumerate(s)
    ]
    np.testing.assert_allclose(ours, ref, rtol=1e-10)


def test_components_log_prob_and_noise_choice():
    """ "ABC": 22-d log-posterior = Haar + Gaussian likelihood of Sigma_i(s) + uniform-sigma priors;
    "auto" follows the refiner's score test; bad choices are refused."""
    from uncertainty.posterior.components import ComponentLikelihood
    from uncertainty.posterior.model import _log_haar

    sim, est = _refined(30, TABLE2, 5, model_noise="auto")
    assert est.diagnostics["noise"]["estimated_components"] == "ABC"
    model = PosteriorModel(sim.data, est, "ABC")
    assert model.ndim == 22 and model.mode == "components"
    rng = np.random.default_rng(2)
    # A's or C's scale may be estimated at zero: draw around a floor of a tenth of B's rotation
    sd = np.sqrt(np.maximum(model.variances_at_mode, 0.01 * model.variances_at_mode[0]))
    sd = sd * rng.uniform(0.7, 1.3, (3, 4))
    theta = np.concatenate([rng.normal(0, 1e-4, (3, 18)), np.log(sd[:, :1]), sd[:, 1:]], axis=1)
    r = model.residuals(theta)
    X, _, Z = est.transforms
    P = tangent_residuals(sim.data.A, sim.data.B, sim.data.C, *est.transforms, jacobian=False)[2]
    ll = ComponentLikelihood.at(X, Z, P).log_likelihood(r, sd**2)
    # the uniform prior on every sigma: density sigma_B = e^u in B's coordinate u = log sigma_B
    prior = theta[:, 18]
    np.testing.assert_allclose(
        model.log_prob(theta), ll + _log_haar(theta[:, :18]) + prior, rtol=1e-12
    )
    bad = theta.copy()
    bad[0, 20] = -1e-3  # a negative scale
    assert model.log_prob(bad)[0] == -np.inf
    with pytest.raises(ValueError, match="noise"):
        sample_posterior(sim.data, est, noise="AB")
    with pytest.raises(ValueError, match="sample_noise"):
        sample_posterior(sim.data, est, noise="ABC", sample_noise=True)


def test_auto_keeps_b_only_data_b_only():
    """B-only noise: the score test finds no robot noise, so the default is the B-only posterior."""
    sim, est = _refined(30, Noise(B=(deg_to_rad(0.5), mm_to_m(0.5)), distribution="gaussian"), 6)
    post = sample_posterior(sim.data, est, rng=3)
    assert post.mode == "marginal" and post.noise_selection["model"] == "B"
    assert post.noise_selection["abc_score"] < post.noise_selection["threshold"]
    assert post.summary()["noise_selection"]["requested"] == "auto"


def test_abc_chosen_on_b_only_data_accepts_after_the_burn_in():
    """The fast version of the next test: the same data, 200 steps after the DE burn-in and the
    warm-up (their cost is fixed). Without the burn-in the chain accepted 0.09 from the Laplace
    start (docs/uncertainty.md); with it, measured 0.41 and largest tau 5.9 at 200 steps."""
    sim, est = _refined(120, B_ONLY, 32, model_noise="auto")
    assert est.diagnostics["noise"]["estimated_components"] == "ABC"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # 200 steps: the cap is the point
        post = sample_posterior(sim.data, est, rng=32, max_steps=200)
    assert post.mode == "components" and post.steps == 200
    assert 0.2 <= post.acceptance <= 0.6 and np.all(np.isfinite(post.tau))


@pytest.mark.slow
def test_abc_chosen_on_b_only_data_converges():
    """B-only data where the score test picks "ABC" (n = 120, seed 32: statistic 6.8): C's scale
    reaches zero and the Laplace start sits far from its posterior. The DE burn-in before the
    warm-up lets the default sampler converge: before it, acceptance 0.09 and tau > 200 at
    1500 steps, running to the cap (docs/uncertainty.md); with it, measured 0.39 and largest
    tau 14.9, converged at 800 steps with ESS 4542."""
    sim, est = _refined(120, B_ONLY, 32, model_noise="auto")
    assert est.diagnostics["noise"]["estimated_components"] == "ABC"
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # the cap's warning fails the test
        post = sample_posterior(sim.data, est, rng=32, max_steps=2000)
    assert post.mode == "components" and post.converged and post.steps <= 2000
    assert np.all(np.isfinite(post.tau)) and post.tau.max() < 30
    assert 0.2 <= post.acceptance <= 0.6
    assert post.ess >= 2000


def test_b_rotation_scale_has_no_plateau_at_zero():
    """A, B, C noise of unknown level, n = 40, seed 1063 (the coverage family): C's rotation
    noise can stand in for B's, and with the old 1/sigma prior on B's rotation scale the
    posterior had a plateau in log sigma_B down to the 1e-9 bound (at delta = 0 only 4.5 below
    the mode at log sigma_B = -15). Measured before the uniform prior: not converged at 3000
    steps, tau 68 in log sigma_B and growing, 8.5 % of draws more than 1 below its median
    (47 s CPU); with it: converged at 1100 steps, tau 20, 0.3 % (15 s CPU)."""
    from studies.simulate import ABC

    sim, est = _refined(40, ABC, 1063, model_noise="auto")
    assert est.diagnostics["noise"]["estimated_components"] == "ABC"
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # the cap's warning fails the test
        post = sample_posterior(sim.data, est, rng=1063, max_steps=2000)
    assert post.converged and post.tau.max() < 40, post.tau.max()
    log_b = np.log(post.noise_samples[:, 0])
    assert np.mean(log_b < np.median(log_b) - 1.0) < 0.02


def test_autocorr_time_is_emceess():
    """The sampler's batched autocorrelation time equals emcee's integrated_time (tol=0)."""
    from emcee.autocorr import integrated_time

    from uncertainty.posterior.sampler import autocorr_time

    rng = np.random.default_rng(0)
    for shape in [(300, 40, 5), (37, 6, 2), (64, 8, 3)]:
        x = np.cumsum(rng.normal(size=shape), axis=0) * 0.1 + rng.normal(size=shape)
        np.testing.assert_allclose(autocorr_time(x), integrated_time(x, tol=0), rtol=1e-12)


def test_walker_kernel_matches_the_refiners_residuals_for_many_walkers():
    """The component-major kernel (chunks of walkers) gives relax.residuals' residuals per walker,
    and log_prob of a batch equals the walkers' log_prob one at a time."""
    sim, est = _refined(30, TABLE2, 6)
    m = PosteriorModel(sim.data, est, "ABC")
    rng = np.random.default_rng(3)
    mean, cov = m.laplace()
    theta = mean + rng.multivariate_normal(np.zeros(m.ndim), cov, size=500)  # > one chunk
    X0, Y0, Z0 = est.transforms
    r = m.residuals(theta)
    for k in (0, 250, 499):
        E = exp_se3(theta[k, :18].reshape(3, 6))
        ref = tangent_residuals(
            sim.data.A, sim.data.B, sim.data.C, X0 @ E[0], Y0 @ E[1], Z0 @ E[2], jacobian=False
        )[0]
        np.testing.assert_allclose(r[k], ref, atol=1e-12)
    one = np.array([m.log_prob(th[None])[0] for th in theta[:60]])
    np.testing.assert_allclose(m.log_prob(theta)[:60], one, rtol=1e-12)


def test_kernel_exp_is_relaxs():
    """private kernel: the walkers' Rodrigues exponential equals relax.se3.exp_se3 to rounding,
    from below the series' threshold to large angles."""
    from uncertainty.posterior.kernel import _exp_top

    rng = np.random.default_rng(5)
    for scale in (1e-7, 1e-3, 0.3, 2.0):
        xi = rng.normal(size=(40, 6)) * scale
        np.testing.assert_allclose(_exp_top(xi), exp_se3(xi)[:, :3, :4], rtol=0, atol=1e-14)
