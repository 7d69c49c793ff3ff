"""Held-out validation: splits, the binomial interval, predictive coverage against simulations."""

import numpy as np
import pytest
from scipy.stats import binomtest, chi2, t

from relax.io import load_nao
from studies.simulate import ABC, B_ONLY, Noise, simulate
from uncertainty.coverage import binomial_bounds
from uncertainty.validate import clopper_pearson, split_indices, validate

#: Heavy tails planted: Student's t with 4 degrees of freedom on B, B_ONLY's standard deviations.
HEAVY = Noise(B=B_ONLY.B, distribution="student-t")


def test_folds_partition_and_random_splits_have_their_fraction():
    folds = split_indices(23, 5, rng=1)
    held = np.concatenate([te for _, te in folds])
    np.testing.assert_array_equal(np.sort(held), np.arange(23))
    for tr, te in folds:
        assert len(np.intersect1d(tr, te)) == 0 and len(tr) + len(te) == 23
    for tr, te in split_indices(40, 3, fraction=0.75, rng=2):
        assert len(tr) == 30 and len(te) == 10 and len(np.intersect1d(tr, te)) == 0
    a = split_indices(40, 3, fraction=0.5, rng=7)
    b = split_indices(40, 3, fraction=0.5, rng=7)
    assert all(np.array_equal(x[1], y[1]) for x, y in zip(a, b))  # seeded


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"splits": 1}, "folds"),
        ({"splits": 3, "fraction": 1.5}, "fraction"),
        ({"splits": 0, "fraction": 0.5}, "splits"),
    ],
)
def test_bad_splits_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        split_indices(20, rng=0, **kwargs)


@pytest.mark.parametrize("s, n", [(0, 10), (3, 10), (91, 100), (100, 100)])
def test_clopper_pearson_matches_scipy(s, n):
    ci = binomtest(s, n).proportion_ci(0.95, method="exact")
    np.testing.assert_allclose(clopper_pearson(s, n), (ci.low, ci.high), atol=1e-9)


def test_validate_refuses_bad_arguments():
    sim = simulate(20, 10, B_ONLY, rng=0)
    with pytest.raises(ValueError, match="posterior"):
        validate(sim.data, 4, posterior="mcmc")
    with pytest.raises(ValueError, match="level"):
        validate(sim.data, 4, level=1.5)
    with pytest.raises(ValueError, match="CalibrationData"):
        validate(sim.data.A, 4)


def _pooled(noise, sets, n=60, folds=5, seed=0):
    """d2 (N, 2) pooled over ``sets`` simulated data sets, each cross-validated."""
    out = []
    for s in range(sets):
        sim = simulate(n, 20, noise, rng=seed + s)
        out.append(validate(sim.data, folds, rng=s).d2)
    return np.concatenate(out)


def test_predictive_coverage_when_the_model_is_right():
    """Gaussian B noise, the model's own: 8 sets x 60 held-out = 480 predictions per part.

    The coverage of the 95 % region must lie in Binomial(480, 0.95)'s 99.9 % acceptance
    region (the held-out residuals of one fold share its estimate, a slight dependence the
    bound ignores), and the PIT mean (uniform: 0.5, sd 0.013) within 4 sd.
    """
    d2 = _pooled(B_ONLY, 8)
    lo, hi = binomial_bounds(len(d2), 0.95, 0.999)
    cover = np.mean(d2 <= chi2.ppf(0.95, 3), axis=0)
    assert np.all((cover >= lo) & (cover <= hi)), (cover, lo, hi)
    pit = chi2.cdf(d2, 3).mean(axis=0)
    assert np.all(np.abs(pit - 0.5) < 4 * np.sqrt(1 / 12 / len(d2))), pit


def test_planted_heavy_tails_fail_the_bound_and_the_widening_is_recovered():
    """Student-t(4) on B: the Gaussian 95 % region misses more than 5 %.

    The true widening factor of the rotation part is that of the planted noise's own d2 (sum of
    three squared unit-variance t(4) components, by a 10^6 Monte Carlo), which the held-out
    estimate must recover within 10 % (the estimate's own spread adds a little Gaussian to
    both sides).
    """
    d2 = _pooled(HEAVY, 8)
    cover = np.mean(d2 <= chi2.ppf(0.95, 3), axis=0)
    assert np.all(cover < 0.95)
    z = t.rvs(4, size=(10**6, 3), random_state=np.random.default_rng(1)) / np.sqrt(2)
    true = np.sqrt(np.quantile(np.sum(z**2, axis=1), 0.95) / chi2.ppf(0.95, 3))
    got = np.sqrt(np.quantile(d2, 0.95, axis=0) / chi2.ppf(0.95, 3))
    assert true > 1.05
    np.testing.assert_allclose(got, true, rtol=0.10)


def test_validation_summary_and_verdict_on_a_simulation():
    sim = simulate(40, 20, HEAVY, rng=3)
    v = validate(sim.data, 4, rng=0)
    s = v.summary()
    assert s["held_out_evaluations"] == 40 and s["trials"] == 40
    assert set(s["coverage"]) == {"rotation", "translation"}
    assert sum(s["pit_histogram"]["rotation"]) == 40
    for part in ("rotation", "translation"):
        lo, hi = s["coverage_interval_95"][part]
        assert lo <= s["coverage"][part] <= hi
        assert s["achieved"][part]["median"] <= s["achieved"][part]["p95"]
        assert s["predicted"][part]["median"] < s["predicted"][part]["p95"]
    # the widened region holds exactly the level on these data
    c = v.widening()
    assert np.all(np.mean(v.d2 / c**2 <= chi2.ppf(0.95, 3) + 1e-12, axis=0) >= 0.95)
    assert "rotation:" in v.verdict() and "translation:" in v.verdict()
    # each part's sentence says its verdict first: with rotation's d2 x4 (its region too small
    # by x2) the rotation bound fails; "held for 80 %" beside "held, 92 % inside" read as held
    from dataclasses import replace

    moved = replace(v, d2=v.d2 * np.array([4.0, 1.0]))
    assert moved.verdicts()[0] == "failed"
    rot = moved.verdict().split("; ")[0]
    assert rot.startswith("rotation: the stated 95 % bound failed, ") and "widen by x" in rot


def test_random_splits_count_distinct_measurements():
    sim = simulate(30, 20, B_ONLY, rng=4)
    v = validate(sim.data, 3, fraction=0.5, rng=0)
    assert len(v.index) == 45 and v.trials == len(np.unique(v.index)) <= 30


def test_the_dual_robot_chain_by_name_is_the_default():
    sim = simulate(24, 20, B_ONLY, rng=5)
    a = validate(sim.data, 3, rng=0)
    b = validate(sim.data, 3, rng=0, chain="A X B = Y C Z")
    np.testing.assert_array_equal(a.d2, b.d2)
    assert b.chain == "A X B = Y C Z" and b.per_split[0]["verdict"] is not None


@pytest.mark.parametrize("equation", ["A X B = Y", "A X B Y = Z C W D"])
def test_predictive_coverage_of_another_chain(equation):
    """Another chain through relax.chain (the measured stream held out), its model right:
    8 sets x 40 held-out predictions = 320 per part, the 95 % region's coverage in
    Binomial(320, 0.95)'s 99.9 % acceptance region, the PIT mean within 4 sd of 0.5."""
    from test_chain_uncertainty import chain_set

    d2 = []
    for s in range(8):
        streams, _ = chain_set(100 + s, equation, n=40)
        v = validate(streams, 4, rng=s, chain=equation)
        assert v.chain == equation and len(v.index) == 40
        d2.append(v.d2)
    d2 = np.concatenate(d2)
    lo, hi = binomial_bounds(len(d2), 0.95, 0.999)
    cover = np.mean(d2 <= chi2.ppf(0.95, 3), axis=0)
    assert np.all((cover >= lo) & (cover <= hi)), (cover, lo, hi)
    pit = chi2.cdf(d2, 3).mean(axis=0)
    assert np.all(np.abs(pit - 0.5) < 4 * np.sqrt(1 / 12 / len(d2))), pit


def test_another_chain_with_the_posterior():
    """A X = Y B with emcee draws on 2 folds of 24: every held-out prediction made, and most
    (>= 75 % of 24 per part; 95 % expected, P(< 75 %) < 1e-4) inside the predictive region."""
    from test_chain_uncertainty import chain_set

    streams, _ = chain_set(9, "A X = Y B", n=24)
    v = validate(streams, 2, posterior="emcee", rng=0, chain="A X = Y B")
    assert v.d2.shape == (24, 2) and np.all(v.coverage() >= 0.75), v.coverage()


def test_the_dual_robot_chain_needs_its_streams():
    from test_chain_uncertainty import chain_set

    streams, _ = chain_set(0, "A X B = Y", n=12)
    with pytest.raises(ValueError, match="CalibrationData"):
        validate(streams, 3)


@pytest.mark.slow
def test_emcee_predictive_agrees_with_laplace_on_gaussian_data():
    """The draws' spread and the linearised covariance give the same d2 to a few per cent."""
    sim = simulate(30, 20, B_ONLY, rng=6)
    lap = validate(sim.data, 3, rng=0)
    mc = validate(sim.data, 3, rng=0, posterior="emcee")
    np.testing.assert_array_equal(lap.index, mc.index)
    np.testing.assert_allclose(mc.d2, lap.d2, rtol=0.15, atol=0.05)


@pytest.mark.slow
def test_nao_ten_folds_runs_and_reports_both_parts():
    v = validate(load_nao(), 10, rng=0)
    assert v.trials == 298 and len(v.index) == 298
    cov = v.coverage()
    assert np.all((cov > 0.8) & (cov < 1.0))


@pytest.mark.slow
@pytest.mark.parametrize("noise", [B_ONLY, ABC], ids=["B-only", "ABC"])
def test_predictive_coverage_over_200_held_out_sets(noise):
    """The issue's criterion: 200 data sets x 5 folds (1000 held-out sets, 12 000 predictions
    per part), coverage of the 95 % predictive region in 92-98 % for rotation and translation
    separately, the model right (B's noise alone, or A's, B's and C's, as "auto" finds them)."""
    d2 = _pooled(noise, 200, seed=1000)
    cover = np.mean(d2 <= chi2.ppf(0.95, 3), axis=0)
    print(f"coverage over {len(d2)} predictions (rotation, translation): {cover}")
    assert np.all((cover >= 0.92) & (cover <= 0.98)), cover


@pytest.mark.slow
def test_planted_heavy_tails_widening_restores_95_percent_on_fresh_data():
    """Student-t(4) on B: the verdict says the bound failed (one large data set, 10 folds); the
    widening factor from 100 cross-validated sets agrees within 10 % with the one fresh data
    need (100 other sets), and the widened region holds 95 % +- 2 % on those fresh data."""
    big = validate(simulate(600, 20, HEAVY, rng=77).data, 10, rng=0)
    assert "failed" in big.verdicts() and "widen by x" in big.verdict()
    q = chi2.ppf(0.95, 3)
    fitted = np.sqrt(np.quantile(_pooled(HEAVY, 100, seed=2000), 0.95, axis=0) / q)
    fresh = _pooled(HEAVY, 100, seed=3000)
    need = np.sqrt(np.quantile(fresh, 0.95, axis=0) / q)
    assert np.all(fitted > 1.03)
    np.testing.assert_allclose(fitted, need, rtol=0.10)
    restored = np.mean(fresh <= fitted**2 * q, axis=0)
    print(
        f"big set: {big.verdict()}; widening {fitted}, fresh data need {need}, restored {restored}"
    )
    assert np.all(np.abs(restored - 0.95) <= 0.02), restored
