"""Robust estimation and the verdict's consistency record for chains (relax.chain.robust,
relax.chain.quality): checked against the plain ML fit of the clean rows (a second route)."""

import warnings

import numpy as np
import pytest

import relax
from relax.chain import ChainData
from relax.chain.quality import chain_consistency
from relax.errors import InconsistentDataWarning
from relax.se3 import exp_se3
from tests.unit.relax.test_chain import simulate

_OUT = [2, 7, 11, 30]
_NOISE = np.array([1e-3] * 3 + [5e-4] * 3)


def _with_outliers(equation, n=40, seed=0):
    rng = np.random.default_rng(seed)
    chain, U, streams = simulate(equation, n, rng)
    S = chain.measured
    noisy = streams[S] @ exp_se3(rng.normal(size=(n, 6)) * _NOISE)
    # gross errors: 17 deg and 50 mm on four rows
    noisy[_OUT] = noisy[_OUT] @ exp_se3(np.tile([0.3, 0, 0, 0.05, 0, 0], (len(_OUT), 1)))
    return chain, U, ChainData({**streams, S: noisy})


@pytest.mark.parametrize(
    "equation, robust",
    [
        ("A X B = Y", "huber"),
        ("A X B = Y", "consensus+huber"),
        ("A X = Y B", "cauchy"),
        ("A X = Y B", "consensus"),
        ("A X B Y = Z C W D", "huber"),
    ],
)
def test_robust_fit_is_the_ml_fit_of_the_clean_rows(equation, robust):
    chain, U, data = _with_outliers(equation)
    est = relax.calibrate(data, chain=equation, robust=robust)
    assert np.flatnonzero(~est.diagnostics["inliers"]).tolist() == _OUT
    clean = np.setdiff1d(np.arange(data.n), _OUT)
    ref = relax.calibrate(data.subset(clean), chain=equation)
    # the final inlier refit (weights 0/1) is the ML fit of the inliers, from another start
    np.testing.assert_allclose(est.transforms, ref.transforms, atol=1e-7)
    np.testing.assert_allclose(est.covariance, ref.covariance, rtol=1e-4, atol=1e-14)
    plain = relax.calibrate(data, chain=equation)
    err = [np.abs(e.transforms - U).max() for e in (plain, est)]
    assert err[1] < 0.1 * err[0]


def test_chain_verdict_inconsistent_and_given_noise():
    rng = np.random.default_rng(1)
    chain, U, streams = simulate("A X B = Y", 30, rng)
    noisy = streams["B"] @ exp_se3(rng.normal(size=(30, 6)) * _NOISE)
    data = ChainData({**streams, "B": noisy})
    est = relax.calibrate(data, chain="A X B = Y")
    assert est.diagnostics["consistency"]["consistent"]
    # the given noise ten times below what the residuals show: inconsistent
    small = {"B": (1e-4, 5e-5)}
    cons = chain_consistency(data, chain, est, noise=small)
    assert not cons["consistent"] and "no X, Y fits" in cons["reason"]
    assert cons["median_whitened"] > 5 * cons["limit_whitened"] / 3
    # at the true scales the median whitened norm is near the median of chi_6 (2.31)
    true = chain_consistency(data, chain, est, noise={"B": (1e-3, 5e-4)})
    assert true["consistent"] and 1.8 < true["median_whitened"] < 2.9
    # B replaced by other poses: no X, Y explains it against the plausible noise
    scrambled = ChainData({**streams, "B": exp_se3(rng.normal(size=(30, 6)))})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        bad = relax.calibrate(scrambled, chain="A X B = Y")
    assert not bad.diagnostics["consistency"]["consistent"]
    assert any(issubclass(w.category, InconsistentDataWarning) for w in caught)
