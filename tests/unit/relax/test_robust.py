"""Robust estimation: loss weights, consensus, and accuracy with 20% gross outliers in B."""

import time
import warnings

import numpy as np
import pytest

from relax import CalibrationData, calibrate, pose_errors
from relax.errors import InconsistentDataWarning
from relax.noise import NoiseModel
from relax.robust import (
    INLIER_CHI2,
    TUNING,
    consensus,
    irls,
    loss_weights,
    model_whitened_norms,
    robust_refine,
    robust_scales,
)
from relax.se3 import exp_se3
from studies.simulate import simulate


def test_written_out_quantiles_are_scipys():
    # relax.robust writes its chi-square quantiles out (no scipy.stats import at start-up)
    from scipy.stats import chi2

    from relax.robust import _MEDIAN_NORM3

    assert TUNING == {
        "huber": float(np.sqrt(chi2.ppf(0.95, 6))),
        "cauchy": float(np.sqrt(chi2.ppf(0.99, 6))),
    }
    assert INLIER_CHI2 == float(chi2.ppf(0.999, 6))
    assert _MEDIAN_NORM3 == float(np.sqrt(chi2.ppf(0.5, 3)))


def contaminate(data, fraction, rng, deg=(10.0, 40.0), m=(0.01, 0.05)):
    """Replace ``fraction`` of the joint B by gross outliers: random axes, tens of degrees, cm."""
    n = data.n
    k = int(round(fraction * n))
    idx = np.sort(rng.choice(n, k, replace=False))
    ax = rng.normal(size=(k, 3))
    ax /= np.linalg.norm(ax, axis=1, keepdims=True)
    d = rng.normal(size=(k, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    xi = np.concatenate(
        [ax * np.radians(rng.uniform(*deg, k))[:, None], d * rng.uniform(*m, k)[:, None]], axis=1
    )
    B = data.B.copy()
    B[idx] = B[idx] @ exp_se3(xi)
    return CalibrationData(data.A, B, data.C, data.A_he, data.B_he, data.C_he, data.he_group), idx


def initial(data):
    """The dq initializer's estimate.

    On contaminated data it is (rightly) flagged inconsistent: not the point here.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", InconsistentDataWarning)
        return calibrate(data, refine=False)


def errors(est, truth):
    e = pose_errors(est, truth)
    return np.array([[e[k][0], e[k][1]] for k in "XYZ"])  # (3, 2): rotation rad, translation m


def test_loss_weights_match_their_definitions():
    e = np.array([0.0, 1.0, TUNING["huber"], 10.0, 1e6])
    w = loss_weights(e, "huber")
    assert np.allclose(w[:3], 1.0) and np.isclose(w[3], TUNING["huber"] / 10.0)
    c = 2.0
    wc = loss_weights(e, "cauchy", c=c)
    assert np.allclose(wc, 1.0 / (1.0 + (e / c) ** 2))
    # psi(e) = w(e) e: Huber's is bounded by c, Cauchy's redescends to zero
    assert np.all(w * e <= TUNING["huber"] + 1e-12)
    assert wc[-1] * e[-1] < 1e-5
    with pytest.raises(ValueError, match="loss"):
        loss_weights(e, "tukey")


def test_robust_scales_recover_gaussian_sigma_under_contamination():
    rng = np.random.default_rng(0)
    r = np.concatenate(
        [rng.normal(size=(4000, 3)) * 0.01, rng.normal(size=(4000, 3)) * 0.002], axis=1
    )
    r[:800] *= 100.0  # 20% gross outliers
    s_r, s_t = robust_scales(r)
    # the median of a 20%-contaminated set sits at the inliers' 62.5% point: 15% high, not 100x
    assert 1.0 < s_r / 0.01 < 1.3 and 1.0 < s_t / 0.002 < 1.3
    assert np.allclose(robust_scales(r[800:]), (0.01, 0.002), rtol=0.05)


def test_robust_on_clean_data_matches_ml_and_flags_nearly_all_inliers():
    sim = simulate(60, 30, rng=3)
    ml = calibrate(sim.data)
    for robust in ("huber", "cauchy", "consensus+huber"):
        est = calibrate(sim.data, robust=robust)
        inl = est.diagnostics["inliers"]
        # one flag per row of measurements(): 60 joint rows, then the 30 hand-eye rows
        assert inl.shape == (sim.data.n_measurements,) == (90,) and inl.dtype == bool
        assert inl.mean() >= 0.95, (
            robust
        )  # false-alarm rate of the 0.999 chi^2 cut is well below 5%
        # on clean data the robust estimate is about as accurate as ML (rotation and translation
        # errors of X, Y, Z together); a dropped inlier and re-estimated scales move it by a
        # fraction of the error
        er, em = errors(est, sim.truth), errors(ml, sim.truth)
        assert np.all(np.linalg.norm(er, axis=0) <= 1.5 * np.linalg.norm(em, axis=0)), robust


@pytest.mark.parametrize(
    "robust",
    [
        "consensus+huber",
        pytest.param("consensus+cauchy", marks=pytest.mark.slow),
        pytest.param("huber", marks=pytest.mark.slow),
    ],
)
def test_twenty_percent_gross_outliers(robust):
    """The issue's acceptance test: errors within twice the clean ones, >= 90% of outliers flagged.

    The errors are compared as root mean squares over five seeded data sets (one draw's clean error
    can be arbitrarily small); each of X, Y, Z, rotation and translation separately.
    """
    clean, rob, flagged, false = [], [], [], []
    for seed in range(5):
        sim = simulate(60, 30, rng=seed)
        clean.append(errors(calibrate(sim.data), sim.truth))
        bad, idx = contaminate(sim.data, 0.2, np.random.default_rng(100 + seed))
        est = calibrate(bad, robust=robust)
        rob.append(errors(est, sim.truth))
        inl = est.diagnostics["inliers"]
        flagged.append(np.mean(~inl[idx]))
        false.append(np.mean(~np.delete(inl, idx)))
    rms_clean = np.sqrt(np.mean(np.square(clean), axis=0))
    rms_rob = np.sqrt(np.mean(np.square(rob), axis=0))
    assert np.all(rms_rob <= 2.0 * rms_clean), rms_rob / rms_clean
    assert min(flagged) >= 0.9
    assert np.mean(false) <= 0.05


def test_outliers_ruin_the_plain_estimate():
    """Negative control: without robust estimation the same outliers cost far more than twice."""
    sim = simulate(60, 30, rng=0)
    bad, _ = contaminate(sim.data, 0.2, np.random.default_rng(100))
    plain = errors(calibrate(bad), sim.truth)
    clean = errors(calibrate(sim.data), sim.truth)
    assert np.max(plain / clean) > 3.0


def test_consensus_is_seeded_and_stops_adaptively(paper_sim):
    sim = paper_sim(60, 30, 1)
    bad, idx = contaminate(sim.data, 0.2, np.random.default_rng(7))
    a = consensus(bad, rng=5)
    b = consensus(bad, rng=5)
    assert np.array_equal(np.stack(a.transforms), np.stack(b.transforms))
    info = a.diagnostics["robust"]["consensus"]
    # 80% inliers, subsets of 4: 0.999 confidence needs about 14 subsets, so the floor of 20 applies
    assert info["trials"] == 20 and info["subset_size"] == 4
    assert np.all(~a.diagnostics["inliers"][idx])
    # at 40% outliers the same confidence needs more subsets
    worse, idx2 = contaminate(sim.data, 0.4, np.random.default_rng(8))
    c = consensus(worse, rng=5)
    assert c.diagnostics["robust"]["consensus"]["trials"] > 20
    assert np.mean(~c.diagnostics["inliers"][idx2]) >= 0.9


def test_given_noise_is_used_for_the_weights():
    sim = simulate(40, 30, rng=2)
    bad, idx = contaminate(sim.data, 0.2, np.random.default_rng(3))
    noise = NoiseModel(B=(np.radians(0.4), 5e-3))
    est = robust_refine(bad, initial(bad), "consensus+cauchy", noise=noise)
    s = est.diagnostics["robust"]["scales"]
    assert s["estimated"] is False and np.isclose(s["rotation_rad"], np.radians(0.4))
    assert np.all(~est.diagnostics["inliers"][idx])


def test_irls_flags_follow_the_chi2_cut():
    """Flags are the chi^2_6 cut of residuals whitened by the final noise model.

    The model's A and C parts included.
    """
    sim = simulate(40, 30, rng=4)
    bad, idx = contaminate(sim.data, 0.1, np.random.default_rng(4))
    est = irls(bad, initial(bad), "cauchy")
    s = est.diagnostics["robust"]["scales"]
    model = NoiseModel(B=(s["rotation_rad"], s["translation_m"]), A=s["A"], C=s["C"])
    e = model_whitened_norms(bad, est.transforms, model)
    assert np.array_equal(est.diagnostics["inliers"], e**2 <= INLIER_CHI2)
    assert np.all(~est.diagnostics["inliers"][idx])
    # the model is the refiner's own estimate from the inliers
    assert np.allclose(est.diagnostics["noise"]["B"], model.B)


def test_bad_robust_option():
    sim = simulate(10, 10, rng=0)
    with pytest.raises(ValueError, match="robust"):
        calibrate(sim.data, robust="l1")
    with pytest.raises(ValueError, match="robust"):
        calibrate(sim.data, robust="huber", objective="frobenius")


@pytest.mark.slow
def test_consensus_timing_and_rates_report():
    """Longer run (20 seeds) of the acceptance test; prints rates and the consensus stage's time."""
    times, flagged = [], []
    for seed in range(20):
        sim = simulate(120, 30, rng=seed)
        bad, idx = contaminate(sim.data, 0.2, np.random.default_rng(200 + seed))
        t0 = time.perf_counter()
        est = consensus(bad, rng=seed)
        times.append(time.perf_counter() - t0)
        flagged.append(np.mean(~est.diagnostics["inliers"][idx]))
    print(f"consensus: median {np.median(times):.3f} s, flagged min {min(flagged):.3f}")
    assert min(flagged) >= 0.9
