"""The Cramér–Rao bound, and the ML refiner's mean squared error against it.

Design: the paper's two Puma560 and printed X, Y, Z, 40 joint measurements in
random configurations, the same A and C in every draw (``fixed_design``).
Start: the truth right-perturbed by 2 deg and 20 mm per axis (Gaussian), far
outside the bound (about 0.1 deg, 1 mm), so that the refiner's own
convergence is part of what is tested; ``test_start_does_not_matter`` shows
that the dual-quaternion start reaches the same optimum.

Statistics: if the refiner is efficient, each draw's squared error of a part
with bound block S has mean tr S and variance 2 tr S^2
(``ratio_spread``), so the ratio of the mean of N draws to the bound has
standard deviation ``ratio_spread / sqrt(N)``; the fast tests accept 4 of
those, the slow ones the issue's 10% (B only) and 15% (A, B, C), which are
more than 4 of those at N = 1200.
"""

import numpy as np
import pytest

from relax.calibrate import calibrate
from relax.information import fisher_information
from relax.refiner import refine
from relax.residuals import predict_B, tangent_residuals
from relax.se3 import exp_se3, inverse_transform, log_se3
from studies.simulate import (
    ABC,
    B_ONLY,
    Noise,
    fixed_design,
    noise_model,
    noisy_data,
    perturbed_start,
)
from uncertainty.efficiency import PARTS, bound_parts, ratio_spread, squared_errors
from uncertainty.laplace import (
    PARAMETER_NAMES,
    cramer_rao_bound,
    laplace_covariance,
    summarize_covariance,
)

N_DESIGN = 40


def _draws(nz, draws, seed, objective="ml", given=False, n=N_DESIGN):
    """Squared errors (draws, 6), tangent errors (draws, 18) and the refiner's noise diagnostics."""
    sim = fixed_design(n, m=0, seed=0)
    rng = np.random.default_rng(seed)
    model = noise_model(nz) if given else None
    sq, tan, scales = [], [], []
    for _ in range(draws):
        data = noisy_data(sim, nz, rng)
        est = refine(data, perturbed_start(sim.truth, rng), objective=objective, noise=model)
        assert est.diagnostics["converged"]
        sq.append(squared_errors(est, sim.truth))
        tan.append(
            np.concatenate(
                [log_se3(inverse_transform(T) @ E) for T, E in zip(sim.truth, est.transforms)]
            )
        )
        if objective == "ml":
            scales.append(
                {**est.diagnostics["noise"], "abc_score": est.diagnostics.get("abc_score")}
            )
    return np.array(sq), np.array(tan), scales


def _bound(nz, n=N_DESIGN):
    sim = fixed_design(n, m=0, seed=0)
    return cramer_rao_bound(sim.data.A, sim.data.C, sim.truth, noise_model(nz))


def _ratios(sq, crb):
    return sq.mean(axis=0) / bound_parts(crb), ratio_spread(crb) / np.sqrt(len(sq))


# -- the bound itself ------------------------------------------------------------------------------


def test_fisher_information_matches_finite_differences():
    """Information of the analytic Jacobian against central differences of the whitened residual."""
    sim = fixed_design(15, m=0, seed=4)
    X, Y, Z = sim.truth
    d = sim.data
    noise = noise_model(ABC)
    P = predict_B(d.A, d.C, X, Y, Z)
    L = noise.whitening(d.A, X, Z, P)

    def whitened(Ts):
        r = tangent_residuals(d.A, d.B, d.C, *Ts, jacobian=False)[0]
        return np.einsum("nij,nj->ni", L, r).ravel()

    Ts, h, cols = np.stack(sim.truth), 1e-6, []
    for k in range(18):
        e = np.zeros(18)
        e[k] = h
        cols.append(
            (whitened(Ts @ exp_se3(e.reshape(3, 6))) - whitened(Ts @ exp_se3(-e.reshape(3, 6))))
            / (2 * h)
        )
    J = np.stack(cols, axis=1)
    info = fisher_information(d.A, d.B, d.C, X, Y, Z, noise)
    assert np.allclose(info, J.T @ J, rtol=1e-5, atol=1e-6 * np.abs(info).max())


def test_bound_scales_with_the_noise_and_summaries_are_traces():
    crb = _bound(B_ONLY)
    assert crb.shape == (18, 18) and np.allclose(crb, crb.T) and np.all(np.linalg.eigvalsh(crb) > 0)
    assert np.allclose(_bound(B_ONLY.scaled(3.0)), 9.0 * crb)
    s = summarize_covariance(crb)
    for k, name in enumerate("XYZ"):
        assert np.isclose(
            s[name]["rotation_sq"], np.trace(crb[6 * k : 6 * k + 3, 6 * k : 6 * k + 3])
        )
        assert np.isclose(
            s[name]["translation_sq"], np.trace(crb[6 * k + 3 : 6 * k + 6, 6 * k + 3 : 6 * k + 6])
        )
    assert len(PARAMETER_NAMES) == 18 and PARAMETER_NAMES[9] == "Y.vx"
    # A and C noise can only add to the bound
    b_part = _bound(Noise(B=ABC.B, distribution="gaussian"))
    assert np.all(np.linalg.eigvalsh(_bound(ABC) - b_part) > -1e-12 * np.abs(b_part).max())


def test_degenerate_design_raises():
    sim = fixed_design(6, m=0, seed=0)
    A = np.repeat(sim.data.A[:1], 6, axis=0)
    C = np.repeat(sim.data.C[:1], 6, axis=0)
    with pytest.raises(ValueError, match="not determined"):
        cramer_rao_bound(A, C, sim.truth, noise_model(B_ONLY))


def test_laplace_at_the_ml_estimate_is_close_to_the_bound():
    sim = fixed_design(N_DESIGN, m=0, seed=0)
    data = noisy_data(sim, B_ONLY, np.random.default_rng(11))
    est = refine(
        data, perturbed_start(sim.truth, np.random.default_rng(12)), noise=noise_model(B_ONLY)
    )
    lap = laplace_covariance(data, est)  # the scales recorded by the refiner (here the given ones)
    # same noise model; only the point differs (by about one standard deviation, ~0.1 deg)
    assert np.allclose(lap, _bound(B_ONLY), rtol=0.02, atol=0.02 * np.abs(np.diag(lap)).min())


# -- efficiency: fast versions ---------------------------------------------------------------------


def test_ml_refinement_attains_the_bound_b_only():
    """400 draws: every part within 4 standard deviations of the ratio (about +-16%), and the whole
    18-dimensional error distribution: mean of e' CRB^-1 e / 18 within 4 of its sd (about +-5%)."""
    crb = _bound(B_ONLY)
    sq, tan, scales = _draws(B_ONLY, 400, seed=1)
    ratio, sd = _ratios(sq, crb)
    assert np.all(np.abs(ratio - 1) <= 4 * sd), dict(zip(PARTS, np.round(ratio, 3)))
    m = np.einsum("ki,ij,kj->k", tan, np.linalg.inv(crb), tan) / 18
    assert abs(m.mean() - 1) <= 4 * np.sqrt(2 / 18 / len(m))
    # the estimated scales are unbiased (leverage-corrected): E[s^2] = sigma^2 within 4 sd of
    # the mean
    rel = np.array([d["B"] for d in scales]) ** 2 / np.square(B_ONLY.B)
    assert np.all(np.abs(rel.mean(axis=0) - 1) <= 4 * rel.std(axis=0, ddof=1) / np.sqrt(len(rel)))
    # The default looked for A and C noise, found none and kept B's model. The score statistic is
    # chi-square with 2 degrees of freedom at the true X, Y, Z (tests/unit/relax/test_refine.py); at
    # the fit, which absorbs part of the residuals' variation, it is smaller (conservative): mean
    # below 2 + 4 sd.
    stat = np.array([d["abc_score"] for d in scales])
    assert 0.5 < stat.mean() < 2 + 4 * 2 / np.sqrt(len(stat))
    assert np.mean([d["estimated_components"] == "B" for d in scales]) > 0.95  # the test's level


def test_frobenius_refinement_fails_the_same_check():
    """The check has power: the unweighted Frobenius LM is far from the bound on X's rotation.

    The DESIGN measured 13x.
    """
    crb = _bound(B_ONLY)
    sq, _, _ = _draws(B_ONLY, 100, seed=2, objective="frobenius")
    ratio, sd = _ratios(sq, crb)
    assert ratio[PARTS.index("X_rotation")] > 1 + 20 * sd[0]


def test_ml_refinement_attains_the_bound_abc_given_noise():
    """Noise on A, B, C (Table 2 levels as Gaussian sd), its model given: 300 draws."""
    crb = _bound(ABC)
    sq, _, _ = _draws(ABC, 300, seed=3, given=True)
    ratio, sd = _ratios(sq, crb)
    assert np.all(np.abs(ratio - 1) <= 4 * sd), dict(zip(PARTS, np.round(ratio, 3)))


def test_default_refinement_attains_the_bound_abc_estimated_noise():
    """Noise on A, B, C and no noise model given: the default detects A's and C's rotation noise.

    It estimates that noise and is efficient (100 draws, 4 sd); the scales it reports are right on
    average.
    """
    crb = _bound(ABC)
    sq, _, noise = _draws(ABC, 100, seed=5)
    ratio, sd = _ratios(sq, crb)
    assert np.all(np.abs(ratio - 1) <= 4 * sd), dict(zip(PARTS, np.round(ratio, 3)))
    assert all(d["estimated_components"] == "ABC" for d in noise)
    v = np.array(
        [
            [d["B"][0] ** 2, d["B"][1] ** 2, (d["A"] or [0])[0] ** 2, (d["C"] or [0])[0] ** 2]
            for d in noise
        ]
    )
    truth = np.array(
        [ABC.B[0] ** 2, ABC.B[1] ** 2 + ABC.A[1] ** 2 + ABC.C[1] ** 2, ABC.A[0] ** 2, ABC.C[0] ** 2]
    )
    se = v.std(axis=0, ddof=1) / np.sqrt(len(v))
    assert np.all(np.abs(v.mean(axis=0) - truth) <= 4 * se + 0.03 * truth), (v.mean(axis=0), truth)


def test_start_does_not_matter():
    """The refiner reaches one optimum from the dual-quaternion start and from the perturbed truth.

    The dual-quaternion initializer uses a hand-eye group of 30.
    """
    sim = fixed_design(N_DESIGN, m=30, seed=0)
    rng = np.random.default_rng(4)
    for _ in range(3):
        data = noisy_data(sim, B_ONLY, rng)
        a = calibrate(data, init="dq")
        b = refine(data, perturbed_start(sim.truth, rng))
        for Ta, Tb in zip(a.transforms, b.transforms):
            d = log_se3(inverse_transform(Ta) @ Tb)
            assert np.abs(d[:3]).max() < 1e-8 and np.abs(d[3:]).max() < 1e-8


# -- efficiency: the criteria (slow) -------------------------------------------------------


@pytest.mark.slow
def test_ml_refinement_within_10_percent_of_the_bound_b_only():
    crb = _bound(B_ONLY)
    sq, _, scales = _draws(B_ONLY, 1200, seed=21)
    ratio, sd = _ratios(sq, crb)
    print("B only, 1200 draws: ratio", dict(zip(PARTS, np.round(ratio, 3))), "sd", np.round(sd, 3))
    assert np.all(np.abs(ratio - 1) <= 0.10)


@pytest.mark.slow
def test_default_refinement_within_15_percent_of_the_bound_abc_estimated_noise():
    crb = _bound(ABC)
    sq, _, _ = _draws(ABC, 1200, seed=23)
    ratio, sd = _ratios(sq, crb)
    print(
        "A, B, C, noise estimated, 1200 draws: ratio",
        dict(zip(PARTS, np.round(ratio, 3))),
        "sd",
        np.round(sd, 3),
    )
    assert np.all(np.abs(ratio - 1) <= 0.15)


@pytest.mark.slow
def test_ml_refinement_within_15_percent_of_the_bound_abc():
    crb = _bound(ABC)
    sq, _, _ = _draws(ABC, 1200, seed=22, given=True)
    ratio, sd = _ratios(sq, crb)
    print("A, B, C, 1200 draws: ratio", dict(zip(PARTS, np.round(ratio, 3))), "sd", np.round(sd, 3))
    assert np.all(np.abs(ratio - 1) <= 0.15)
