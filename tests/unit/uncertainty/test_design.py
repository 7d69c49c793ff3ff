"""Experiment design: information, criteria, the certified bound, exchange, bad input."""

import itertools

import numpy as np
import pytest

from relax.information import fisher_contributions, fisher_information
from relax.noise import NoiseModel
from relax.residuals import predict_B
from relax.units import deg_to_rad, mm_to_m
from studies.pools import restricted_pool
from studies.scenarios import EXPERIMENT_TRUTH
from uncertainty import design
from uncertainty.budget import point_jacobian
from uncertainty.laplace import cramer_rao_bound

NOISE = NoiseModel(B=(deg_to_rad(0.1), mm_to_m(0.25)))
ABC = NoiseModel(
    B=(deg_to_rad(0.1), mm_to_m(0.25)), A=(deg_to_rad(0.02), mm_to_m(0.05)), C=(0.0003, 0.0001)
)
TIP = np.array([0.0, 0.0, 0.15])


@pytest.fixture(scope="module")
def pool():
    return restricted_pool(60, 30.0, 0.15, rng=3)


@pytest.mark.parametrize("noise", [NOISE, ABC])
def test_contributions_sum_to_the_fisher_information(pool, noise):
    X, Y, Z = pool.truth
    B = predict_B(pool.A, pool.C, X, Y, Z)
    parts = fisher_contributions(pool.A, B, pool.C, X, Y, Z, noise)
    full = fisher_information(pool.A, B, pool.C, X, Y, Z, noise)
    # Summation order differs: entries near zero agree to rounding of the largest entry.
    np.testing.assert_allclose(parts.sum(0), full, rtol=1e-10, atol=1e-13 * np.abs(full).max())


def test_target_criterion_is_the_mean_squared_tip_error_of_the_crb(pool):
    Ic = design.candidate_information(pool.A, pool.C, pool.truth, NOISE)
    crit = design.make_criterion("target", pool.truth, (pool.A, pool.C), TIP, "T")
    pick = np.arange(0, 60, 3)
    crb = cramer_rao_bound(pool.A[pick], pool.C[pick], pool.truth, NOISE)  # the oracle
    G = point_jacobian(*pool.truth, pool.A, pool.C, TIP, "T")
    mse = np.mean(np.trace(G @ crb @ G.transpose(0, 2, 1), axis1=1, axis2=2))
    info = Ic[pick].sum(0)
    assert crit.value(info) == pytest.approx(mse, rel=1e-9)
    figures = design.design_figures(info, crit)
    assert figures["target_rms_mm"] == pytest.approx(1e3 * np.sqrt(mse), rel=1e-9)
    assert figures["target_rms_mm"] < figures["target_95_mm"] <= figures["target_worst_95_mm"]
    a = design.make_criterion("a")
    assert a.value(info) == pytest.approx(np.trace(crb), rel=1e-9)
    assert -design.make_criterion("d").value(info) == pytest.approx(
        np.linalg.slogdet(info)[1], rel=1e-12
    )


@pytest.mark.parametrize("name", ["target", "a", "d"])
def test_gradient_matches_finite_differences(pool, name):
    Ic = design.candidate_information(pool.A, pool.C, pool.truth, NOISE)
    crit = design.make_criterion(name, pool.truth, (pool.A, pool.C), TIP, "T")
    info = Ic[:25].sum(0)
    g = crit.gradient(info, Ic[25:28])
    h = 1e-4
    fd = [(crit.value(info + h * Ik) - crit.value(info - h * Ik)) / (2 * h) for Ik in Ic[25:28]]
    np.testing.assert_allclose(g, fd, rtol=1e-5)


@pytest.mark.parametrize("name", ["target", "a", "d"])
def test_bound_is_below_the_exhaustive_optimum_and_the_design(name):
    small = restricted_pool(12, 30.0, 0.15, rng=5)
    Ic = design.candidate_information(small.A, small.C, small.truth, NOISE)
    crit = design.make_criterion(name, small.truth, (small.A, small.C), TIP, "T")
    N = 5
    best = min(crit.value(Ic[list(s)].sum(0)) for s in itertools.combinations(range(12), N))
    d = design.plan(Ic, N, crit)
    assert d.method == "relaxation+exchange"
    tol = 1e-9 * abs(best)
    assert d.bound <= best + tol and best <= d.value + tol
    assert d.value == pytest.approx(crit.value(Ic[d.selected].sum(0)), rel=1e-12)
    assert sorted(d.selected) == sorted(set(d.selected.tolist())) and len(d.selected) == N
    assert d.gap >= 0


def test_planned_beats_random_and_greedy_agrees(pool):
    Ic = design.candidate_information(pool.A, pool.C, pool.truth, NOISE)
    crit = design.make_criterion("target", pool.truth, (pool.A, pool.C), TIP, "T")
    d = design.plan(Ic, 12, crit)
    g = design.plan(Ic, 12, crit, relax=False)
    rnd = design.random_figures(Ic, 12, crit, subsets=50)
    planned = design.design_figures(d.info, crit)
    assert planned["target_rms_mm"] < rnd["target_rms_mm"]
    assert d.bound <= g.value and d.bound <= d.value


def test_sequential_design_counts_the_data_already_measured(pool):
    Ic = design.candidate_information(pool.A, pool.C, pool.truth, NOISE)
    crit = design.make_criterion("target", pool.truth, (pool.A, pool.C), TIP, "T")
    first = design.plan(Ic, 10, crit)
    I0 = Ic[first.selected].sum(0)
    rest = np.setdiff1d(np.arange(60), first.selected)
    nxt = design.plan(Ic[rest], 4, crit, I0=I0)
    assert nxt.value == pytest.approx(crit.value(I0 + Ic[rest][nxt.selected].sum(0)), rel=1e-12)
    assert nxt.value < first.value and nxt.bound <= nxt.value


def test_undetermined_pool_names_the_coordinates(pool):
    Ic = design.candidate_information(pool.A[:1], pool.C[:1], pool.truth, NOISE)
    crit = design.make_criterion("d")
    with pytest.raises(ValueError, match="undetermined direction"):
        design.plan(Ic, 1, crit)
    with pytest.raises(ValueError, match="`n`"):
        design.plan(Ic, 2, crit)
    with pytest.raises(ValueError, match="`frame`"):
        design.make_criterion("target", pool.truth, (pool.A, pool.C), TIP, "W")


@pytest.mark.parametrize("rotations", ["angle", "axes", "vector", "ball"])
def test_restricted_pool_stays_in_its_stated_ranges(rotations):
    from relax.se3 import log_se3
    from studies.pools import _nominal
    from studies.scenarios import in_view

    pool = restricted_pool(40, 45.0, 0.15, rng=4, rotations=rotations)
    nominal = _nominal(np.random.default_rng(4))  # the pool's first draw from the same seed
    for T, T0 in zip((pool.A, pool.C), nominal):
        assert np.all(np.abs(T[:, :3, 3] - T0[:3, 3]) <= 0.15 + 1e-12)
        rel = np.broadcast_to(np.eye(4), T.shape).copy()
        rel[:, :3, :3] = np.einsum("ji,njk->nik", T0[:3, :3], T[:, :3, :3])  # R0^T R
        w = log_se3(rel)[:, :3]
        limit = np.deg2rad(45.0) + 1e-9
        if rotations == "axes":
            assert np.all(np.abs(w) <= limit)
        else:
            assert np.all(np.linalg.norm(w, axis=1) <= limit)
    assert np.all(in_view(predict_B(pool.A, pool.C, *EXPERIMENT_TRUTH)))


@pytest.mark.parametrize(
    "rotations, cdf",
    [  # the CDF of the rotation angle t of each reading, theta = 2 rad
        ("angle", lambda t: t / 2),  # signed angle uniform in +-theta: |angle| uniform
        ("vector", lambda t: (t / 2) ** 3),  # uniform in the ball: volume ~ |w|^3
        ("ball", lambda t: (t - np.sin(t)) / (2 - np.sin(2.0))),  # Haar: density ~ 1 - cos t
    ],
)
def test_restricted_pool_rotation_angles_follow_their_reading(rotations, cdf):
    from scipy.stats import kstest

    from relax.so3 import log_so3
    from studies.pools import _nominal

    theta = np.rad2deg(2.0)
    pool = restricted_pool(1500, theta, 0.15, rng=6, view=None, rotations=rotations)
    A0, _ = _nominal(np.random.default_rng(6))
    t = np.linalg.norm(log_so3(np.einsum("ji,njk->nik", A0[:3, :3], pool.A[:, :3, :3])), axis=1)
    assert kstest(t, cdf).pvalue > 1e-3


def test_figure_quantiles_are_numpys_to_the_bit():
    """private kernels: design_figures' pooled and worst-configuration quantiles (selection in a
    bracket, dominated configurations skipped) equal np.quantile's, ties and small sets too."""
    rng = np.random.default_rng(0)
    draws = design._quantile_draws()
    for trial, u in enumerate([1, 9, 30, 150, 600, 600, 601, 700]):
        scale = 10 ** rng.uniform(-8, -4, size=(u, 1))
        lam = np.sort(np.abs(rng.normal(size=(u, 3))) * scale, axis=1)
        if trial % 3 == 0:
            lam[: u // 2] = lam[0]  # repeated configurations
        sq = draws @ lam.T
        for q in (0.5, 0.95, 0.999):
            assert design._pooled_quantile(draws, lam, q) == float(np.quantile(sq, q))
        worst = float(np.quantile(sq, 0.95, axis=0).max())
        assert design._worst_quantile(draws, lam, 0.95) == worst
