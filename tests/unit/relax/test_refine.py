"""The shared refiner: residual, Jacobian and whitening math, the solvers, stop rules, scales."""

import dataclasses

import numpy as np
import pytest

from relax.data import CalibrationData
from relax.errors import ConvergenceWarning
from relax.estimate import Estimate
from relax.noise import NoiseModel
from relax.refiner import (
    OBJECTIVES,
    component_score_test,
    estimate_noise_scales,
    fit_variance_components,
    refine,
    variance_components,
)
from relax.refiner.frobenius import FrobeniusProblem
from relax.refiner.tangent import TangentProblem
from relax.residuals import predict_B, tangent_residuals
from relax.se3 import exp_se3, inverse_transform, log_se3
from relax.units import deg_to_rad, mm_to_m
from studies.simulate import (
    ABC,
    B_ONLY,
    fixed_design,
    noise_model,
    noisy_data,
    perturbed_start,
)


def _random_transforms(rng, n, t_scale=0.5):
    return exp_se3(np.c_[rng.normal(size=(n, 3)), t_scale * rng.normal(size=(n, 3))])


def _problem(rng, n=12):
    X, Y, Z = _random_transforms(rng, 3)
    Y[:3, 3] *= 4  # a robot-robot lever arm of metres, as in the paper
    A, C = _random_transforms(rng, n), _random_transforms(rng, n)
    B = predict_B(A, C, X, Y, Z) @ exp_se3(
        0.05 * rng.normal(size=(n, 6))
    )  # away from zero residual
    return CalibrationData(A, B, C), np.stack([X, Y, Z])


def _fd_jacobian(f, Ts, h=1e-6):
    """Central differences of f over the 18 right-perturbation coordinates of Ts (3, 4, 4)."""
    cols = []
    for k in range(18):
        d = np.zeros(18)
        d[k] = h
        plus = Ts @ exp_se3(d.reshape(3, 6))
        minus = Ts @ exp_se3(-d.reshape(3, 6))
        cols.append((f(plus) - f(minus)) / (2 * h))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize(
    "noise",
    [NoiseModel(B=(0.01, 0.002)), NoiseModel(B=(0.01, 0.002), A=(0.004, 0.001), C=(0.003, 0.0005))],
)
def test_whitened_jacobian_matches_finite_differences(noise):
    rng = np.random.default_rng(1)
    data, Ts = _problem(rng)
    problem = TangentProblem(data, noise, None)
    raw = problem.evaluate(Ts)
    problem.reweight(Ts, raw)  # whitening held fixed at Ts, as in one LM step
    r, J = problem.weigh(raw)
    fd = _fd_jacobian(lambda T: problem.weigh(problem.evaluate(T), jacobian=False)[0], Ts)
    assert np.allclose(J, fd, atol=1e-6 * np.abs(J).max())


def test_frobenius_jacobian_matches_finite_differences():
    rng = np.random.default_rng(2)
    data, Ts = _problem(rng)
    problem = FrobeniusProblem(data, None, length_scale=0.3)
    r, J = problem.weigh(problem.evaluate(Ts))
    fd = _fd_jacobian(lambda T: problem.weigh(problem.evaluate(T))[0], Ts)
    assert np.allclose(J, fd, atol=1e-6 * np.abs(J).max())


def test_whitening_inverts_the_covariance():
    rng = np.random.default_rng(3)
    data, (X, Y, Z) = _problem(rng)
    noise = NoiseModel(B=(0.01, 0.002), A=(0.004, 0.001), C=(0.003, 0.0005))
    P = predict_B(data.A, data.C, X, Y, Z)
    S = noise.covariances(data.A, X, Z, P)
    L = noise.whitening(data.A, X, Z, P)
    assert np.allclose(np.swapaxes(L, 1, 2) @ L @ S, np.eye(6), atol=1e-9)


def test_propagated_covariance_matches_monte_carlo():
    """Residual covariance at the truth under A, B, C noise, against 40000 draws per measurement."""
    rng = np.random.default_rng(4)
    data, (X, Y, Z) = _problem(rng, n=4)
    A, C = data.A, data.C
    B = predict_B(A, C, X, Y, Z)
    noise = NoiseModel(B=(0.002, 0.0005), A=(0.003, 0.0008), C=(0.0025, 0.0004))
    S = noise.covariances(A, X, Z, B)
    k = 40000
    rep = lambda T: np.repeat(T, k, axis=0)  # noqa: E731
    xi = lambda s: rng.standard_normal((4 * k, 6)) * np.repeat(s, 3)  # noqa: E731
    An, Bn, Cn = (
        rep(A) @ exp_se3(xi(noise.A)),
        rep(B) @ exp_se3(xi(noise.B)),
        rep(C) @ exp_se3(xi(noise.C)),
    )
    r = tangent_residuals(An, Bn, Cn, X, Y, Z, jacobian=False)[0].reshape(4, k, 6)
    emp = np.einsum("nki,nkj->nij", r, r) / k
    # Sampling error of a covariance entry: sqrt((S_ii S_jj + S_ij^2) / k); 5 of those, plus 3% for
    # the second-order terms the first-order propagation leaves out.
    d = np.sqrt(np.einsum("nii->ni", S))
    tol = (
        5 * np.sqrt((d[:, :, None] ** 2 * d[:, None, :] ** 2 + S**2) / k)
        + 0.03 * d[:, :, None] * d[:, None, :]
    )
    assert np.all(np.abs(emp - S) <= tol)
    # and the A and C terms matter: B's covariance alone is far off
    assert np.any(np.abs(emp - NoiseModel(B=noise.B).covariances(A, X, Z, B)) > 10 * tol)


@pytest.mark.parametrize("objective", OBJECTIVES)
@pytest.mark.parametrize("solver", ["manifold", "scipy"])
def test_exact_recovery_on_noise_free_data(objective, solver):
    sim = fixed_design(20, m=0, seed=3)
    start = perturbed_start(
        sim.truth, np.random.default_rng(0), rotation=deg_to_rad(3), translation=mm_to_m(30)
    )
    est = refine(sim.data, start, objective=objective, solver=solver)
    for T, E in zip(sim.truth, est.transforms):
        assert np.abs(log_se3(inverse_transform(T) @ E)).max() < 1e-9
    assert est.diagnostics["converged"]
    assert est.method == f"truth-perturbed+{objective}"


@pytest.mark.parametrize("noise", [None, "b", "abc", "estimate-abc"])
def test_manifold_and_scipy_reach_the_same_optimum(noise):
    """MINPACK's LM (an independent implementation) as the oracle of the hand-rolled one."""
    rng = np.random.default_rng(5)
    sim = fixed_design(40, m=0, seed=1)
    nz = ABC if "abc" in str(noise) else B_ONLY
    data = noisy_data(sim, nz, rng)
    model = (
        {None: None, "estimate-abc": "ABC"}.get(noise)
        if noise in (None, "estimate-abc")
        else noise_model(nz)
    )
    start = perturbed_start(sim.truth, rng)
    a = refine(data, start, noise=model)
    b = refine(data, start, noise=model, solver="scipy")
    for Ta, Tb, (s_r, s_t) in zip(
        a.transforms, b.transforms, [(2e-4, 2e-4), (2e-4, 1e-3), (2e-4, 2e-4)]
    ):
        d = log_se3(inverse_transform(Ta) @ Tb)
        # within 1e-4 of a rough standard deviation: the same optimum
        assert np.abs(d[:3]).max() < 1e-4 * s_r and np.abs(d[3:]).max() < 1e-4 * s_t
    # The scales converge linearly with X, Y, Z and each solver stops on its own rule: they agree to
    # 1e-4 (their standard error is about 10%).
    for key in ("B", "A", "C"):
        assert np.allclose(
            a.diagnostics["noise"][key] or 0, b.diagnostics["noise"][key] or 0, rtol=1e-4, atol=1e-9
        )
    assert a.diagnostics["nfev"] <= b.diagnostics["nfev"]


def test_stop_rule_and_evaluation_cap():
    rng = np.random.default_rng(6)
    sim = fixed_design(40, m=0, seed=1)
    data = noisy_data(sim, B_ONLY, rng)
    start = perturbed_start(sim.truth, rng)
    est = refine(data, start)
    d = est.diagnostics
    assert d["converged"] and d["status"] in (1, 4) and d["decrement"] < 1e-9
    assert d["nfev"] <= 8 and d["solver"] == "manifold"
    with pytest.warns(ConvergenceWarning, match="max_nfev"):
        capped = refine(data, start, max_nfev=2)
    assert not capped.diagnostics["converged"] and capped.diagnostics["nfev"] == 2
    # one more refinement from the optimum moves it by nothing and stops at once
    again = refine(data, est)
    assert again.diagnostics["nfev"] == 1
    assert np.allclose(np.stack(again.transforms), np.stack(est.transforms), atol=1e-15)


def test_estimated_scales_are_the_profiled_maximum():
    """The reported scales are the closed-form ones of the result's residuals.

    X, Y, Z in turn are the weighted fit for those scales (a fixed point of the alternation).
    """
    rng = np.random.default_rng(7)
    sim = fixed_design(40, m=0, seed=1)
    data = noisy_data(sim, B_ONLY, rng)
    est = refine(data, perturbed_start(sim.truth, rng))
    noise = est.diagnostics["noise"]
    assert noise["estimated"] and noise["units"].startswith("rad, m")
    given = refine(data, est, noise=NoiseModel(B=noise["B"]))
    assert given.diagnostics["nfev"] == 1  # nothing left to do at the given scales
    r, J, _ = tangent_residuals(data.A, data.B, data.C, *est.transforms)
    Jw = (J / np.repeat(noise["B"], 3)[None, :, None]).reshape(-1, 18)
    h = np.sum(np.linalg.qr(Jw)[0] ** 2, axis=1).reshape(-1, 6)  # hat-matrix diagonal, by QR
    lev = (h[:, :3].sum(), h[:, 3:].sum())
    assert np.isclose(sum(lev), 18.0)
    assert np.allclose(noise["B"], estimate_noise_scales(r, leverage=lev), rtol=1e-6)
    # Rotation rows take far fewer than half of the 18 degrees of freedom here (the translations
    # carry most of the rotation information through lever arms), so the even split would bias the
    # scales.
    assert lev[0] < 6


def test_weights_drop_and_duplicate_measurements():
    rng = np.random.default_rng(8)
    sim = fixed_design(30, m=0, seed=2)
    data = noisy_data(sim, B_ONLY, rng)
    start = perturbed_start(sim.truth, rng)
    w = np.ones(data.n)
    w[:5] = 0.0
    w[5:8] = 2.0
    idx = np.r_[np.arange(5, 8), np.arange(5, data.n)]
    sub = CalibrationData(data.A[idx], data.B[idx], data.C[idx])
    for noise in (None, noise_model(B_ONLY)):
        a = refine(data, start, weights=w, noise=noise)
        b = refine(sub, start, noise=noise)
        assert np.allclose(np.stack(a.transforms), np.stack(b.transforms), atol=1e-10)
        assert np.allclose(a.diagnostics["noise"]["B"], b.diagnostics["noise"]["B"], rtol=1e-8)
    # and with A's and C's noise estimated too (the same optimum; both stop within 1e-5 sd of it)
    data = noisy_data(sim, ABC, rng)
    sub = CalibrationData(data.A[idx], data.B[idx], data.C[idx])
    a = refine(data, start, weights=w, noise="ABC")
    b = refine(sub, start, noise="ABC")
    for Ta, Tb in zip(a.transforms, b.transforms):
        d = log_se3(inverse_transform(Ta) @ Tb)
        assert np.abs(d[:3]).max() < 1e-8 and np.abs(d[3:]).max() < 1e-8
    for key in ("B", "A", "C"):
        assert np.allclose(
            a.diagnostics["noise"][key] or 0, b.diagnostics["noise"][key] or 0, rtol=1e-4, atol=1e-9
        )


def test_bad_arguments():
    sim = fixed_design(10, m=0, seed=0)
    start = Estimate(*sim.truth, method="truth")
    with pytest.raises(ValueError, match="objective"):
        refine(sim.data, start, objective="l1")
    with pytest.raises(ValueError, match="solver"):
        refine(sim.data, start, solver="newton")
    with pytest.raises(ValueError, match="noise"):
        refine(sim.data, start, noise=(0.1, 0.1))
    with pytest.raises(ValueError, match="noise"):
        refine(sim.data, start, noise="A")
    with pytest.raises(ValueError, match="weights"):
        refine(sim.data, start, weights=np.ones(3))
    with pytest.raises(ValueError, match="weights"):
        refine(sim.data, start, weights=np.r_[np.ones(2), np.zeros(8)])
    with pytest.raises(ValueError, match="max_nfev"):
        refine(sim.data, start, max_nfev=0)
    with pytest.raises(ValueError, match="shape"):
        estimate_noise_scales(np.zeros((4, 3)))


def _component_residuals(rng, sim, s, draws=1):
    """Residuals drawn exactly from the covariance sum_k s_k G_k at the truth: (draws, n, 6)."""
    X, Y, Z = sim.truth
    G = variance_components(sim.data.A, X, Z, sim.data.B)
    chol = np.linalg.cholesky(np.tensordot(s, G, axes=1))
    return G, np.einsum("nij,dnj->dni", chol, rng.standard_normal((draws, sim.data.n, 6)))


def test_variance_components_reproduce_the_noise_model():
    sim = fixed_design(20, m=0, seed=0)
    X, Y, Z = sim.truth
    s = np.array([2e-5, 3e-7, 1e-5, 5e-6])
    G = variance_components(sim.data.A, X, Z, sim.data.B)
    model = NoiseModel(B=np.sqrt(s[:2]), A=(np.sqrt(s[2]), 0.0), C=(np.sqrt(s[3]), 0.0))
    assert np.allclose(np.tensordot(s, G, axes=1), model.covariances(sim.data.A, X, Z, sim.data.B))
    # translation noise of A and C acts exactly like B's
    lumped = NoiseModel(B=(np.sqrt(s[0]), np.sqrt(s[1] + 2e-7)), A=(np.sqrt(s[2]), 0.0))
    split = NoiseModel(B=(np.sqrt(s[0]), np.sqrt(s[1])), A=(np.sqrt(s[2]), np.sqrt(2e-7)))
    assert np.allclose(
        lumped.covariances(sim.data.A, X, Z, sim.data.B),
        split.covariances(sim.data.A, X, Z, sim.data.B),
    )


def test_fit_variance_components_recovers_the_truth():
    """600 measurements: each component within 4 standard errors (inverse Fisher information)."""
    rng = np.random.default_rng(9)
    sim = fixed_design(600, m=0, seed=0)
    s = np.array([np.radians(0.5) ** 2, 0.6e-3**2, np.radians(0.25) ** 2, np.radians(0.25) ** 2])
    G, r = _component_residuals(rng, sim, s)
    est = fit_variance_components(r[0], G, iterations=20)
    W = np.linalg.inv(np.tensordot(s, G, axes=1))
    WG = W[None] @ G
    F = 0.5 * np.einsum("knij,lnji->kl", WG, WG)
    se = np.sqrt(np.diag(np.linalg.inv(F)))
    assert np.all(np.abs(est - s) <= 4 * se), (est, s, se)
    # and without A, C noise their components come out near zero (clipped at 0)
    G, r = _component_residuals(rng, sim, np.r_[s[:2], 0.0, 0.0])
    est0 = fit_variance_components(r[0], G, iterations=20)
    assert np.all(est0[2:] <= 4 * se[2:]) and np.all(est0[2:] >= 0)


def test_score_statistic_is_chi_square_without_a_and_c_noise():
    """At the true B-only variances the statistic is chi-square with 2 degrees of freedom:
    mean 2 (sd of the mean of 300: 0.12) and about 5% above 5.99; with A and C noise it is large."""
    rng = np.random.default_rng(10)
    sim = fixed_design(40, m=0, seed=0)
    s = np.array([np.radians(0.2) ** 2, 0.5e-3**2, 0.0, 0.0])
    G, r = _component_residuals(rng, sim, s, draws=300)
    stats = np.array([component_score_test(ri, G, s[:2]) for ri in r])
    assert abs(stats.mean() - 2) < 4 * 2 / np.sqrt(300)
    assert 0.01 < np.mean(stats > 5.99) < 0.11
    s_abc = np.array(
        [np.radians(0.5) ** 2, 0.6e-3**2, np.radians(0.25) ** 2, np.radians(0.25) ** 2]
    )
    G, r = _component_residuals(rng, sim, s_abc, draws=20)
    b_only = [fit_variance_components(ri, G, iterations=0)[:2] for ri in r]  # the B-only start
    assert np.median([component_score_test(ri, G, b) for ri, b in zip(r, b_only)]) > 13.8  # >> 5.99


def test_coupling_of_estimated_scales_matches_finite_differences():
    """The profile correction K = c F^-1 c^T: c against central differences of the gradient in the
    variances, and F^-1 c^T against central differences of the re-estimated variances in X, Y, Z."""
    rng = np.random.default_rng(12)
    sim = fixed_design(40, m=0, seed=0)
    data = noisy_data(sim, ABC, rng)
    Ts = np.stack(refine(data, perturbed_start(sim.truth, rng), noise=noise_model(ABC)).transforms)
    problem = TangentProblem(data, "ABC", None)
    raw = problem.evaluate(Ts)
    for _ in range(10):  # the variances at their fixed point for these X, Y, Z
        problem.reweight(Ts, raw)
    r, J, _ = raw
    s, G = problem.components.copy(), problem.G
    assert np.all(s > 0)

    def gradient(v):
        W = np.linalg.inv(np.tensordot(v, G, axes=1))
        return np.einsum("nia,nij,nj->a", J, W, r)

    W = np.linalg.inv(np.tensordot(s, G, axes=1))
    c = np.einsum(
        "nia,nij,knj->ak", J, W, np.einsum("knij,nj->kni", G, np.einsum("nij,nj->ni", W, r))
    )
    h = 1e-3 * s
    dg = np.stack(
        [
            (gradient(s + h[k] * np.eye(4)[k]) - gradient(s - h[k] * np.eye(4)[k])) / (2 * h[k])
            for k in range(4)
        ],
        axis=1,
    )
    assert np.allclose(dg, -c, rtol=1e-5, atol=1e-5 * np.abs(c).max())

    def variances(T):
        """The re-estimated variances at T, iterated to their fixed point."""
        p = TangentProblem(data, "ABC", None)
        p.components, p.noise = s.copy(), problem.noise
        raw_T = p.evaluate(T)
        for _ in range(10):
            p.reweight(T, raw_T)
        return p.components

    cols = []
    for k in range(18):
        d = np.zeros(18)
        d[k] = 1e-5
        cols.append(
            (variances(Ts @ exp_se3(d.reshape(3, 6))) - variances(Ts @ exp_se3(-d.reshape(3, 6))))
            / 2e-5
        )
    ds = np.stack(cols, axis=1)
    from relax.refiner import component_hessian

    Hs = component_hessian(s, G, r, problem.D)
    pred = np.linalg.solve(Hs, c.T)
    # 10% (measured 4.5%): the correction D and the adjoints in G also move with X, Y, Z, which
    # K leaves out
    assert np.abs(ds - pred).max() < 0.10 * np.abs(ds).max()
    K = problem.coupling(raw)
    assert np.allclose(K, c @ pred) and np.all(np.linalg.eigvalsh(K) > -1e-9 * np.abs(K).max())

    # the observed information against second differences of the restricted likelihood
    def f(v):
        S = np.tensordot(v, G, axes=1)
        E = r[:, :, None] * r[:, None, :] + problem.D
        return 0.5 * np.sum(np.linalg.slogdet(S)[1] + np.einsum("nij,nji->n", np.linalg.inv(S), E))

    fd = np.zeros((4, 4))
    for k in range(4):
        for m in range(4):
            a, b = np.eye(4)[k] * h[k], np.eye(4)[m] * h[m]
            fd[k, m] = (f(s + a + b) - f(s + a - b) - f(s - a + b) + f(s - a - b)) / (
                4 * h[k] * h[m]
            )
    assert np.allclose(fd, Hs, rtol=1e-4, atol=1e-4 * np.abs(Hs).max())


def test_far_start_keeps_the_likelier_of_the_direct_and_chordal_routes(nao_halves):
    # NAO, split seed 9: the Kronecker closed form starts 162 degrees off (its null space is not
    # identified there), and ML from it alone ended 89 degrees off the common optimum (measured
    # before the chordal route existed). Both routes now run and the likelier end is kept.
    import warnings

    from relax.calibrate import calibrate
    from relax.metrics import pose_errors
    from relax.refiner import FAR_START_DEG

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # NAO's head rotations nearly share one axis
        cal, _ = nao_halves(9)
        kron = calibrate(cal, init="kron", refine=False)
        ref = calibrate(cal, init="wu")
    out = refine(cal, kron)
    far = out.diagnostics["far_start"]
    assert far["median_residual_deg"] > FAR_START_DEG
    assert (
        far["kept"] == "chordal"
        and far["score_kind"] == "profiled_nll"
        and far["score"][1] < far["score"][0]
    )
    assert max(e[0] for e in pose_errors(out, ref).values()) < 1e-6
    # A start near the optimum takes one route only.
    assert "far_start" not in refine(cal, ref).diagnostics


def test_abc_needs_four_measurements_and_keeps_b_variances_positive():
    sim = fixed_design(6, seed=2)
    rng = np.random.default_rng(2)
    # the six joint rows alone (the hand-eye group's 30 rows not as measurements)
    data = dataclasses.replace(noisy_data(sim, ABC, rng), held_still_paired=False)
    start = perturbed_start(sim.truth, rng)
    with pytest.raises(ValueError, match="at least 4 joint measurements"):
        refine(data, start, noise="ABC", weights=np.r_[np.ones(3), np.zeros(3)])
    # Six measurements cannot separate four variances well; B's stayed positive only by a floor
    # fixed for the whole fit (a floor relative to each step's own variances let them reach zero
    # here).
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = refine(data, start, noise="ABC")
    NoiseModel(B=out.diagnostics["noise"]["B"])  # raises unless strictly positive
    assert min(out.diagnostics["noise"]["B"]) > 0
