"""Variance components of a chain's noise (relax.chain.problem): the Förstner update's fixed point
against the profiled scales, recovery of known components, bad input."""

import numpy as np
import pytest

import relax
from relax.chain import Chain, ChainData, ChainEstimate, ChainKernel
from relax.chain.calibrate import refine_chain
from relax.chain.problem import _component_update, variance_components
from relax.refiner.scales import gram, leverage, profiled_scales, sums_of_squares
from relax.se3 import exp_se3

_SCALE = np.array([1, 1, 1, 0.3, 0.3, 0.3])


def eye_in_hand(n, rng, camera, robot):
    """A X B = Y with noise on B (camera) and A (robot), lever arms of about 0.5 m."""
    chain = Chain.parse("A X B = Y")
    X, Y = exp_se3(rng.normal(size=(2, 6)) * _SCALE)
    A = exp_se3(rng.normal(size=(n, 6)) * _SCALE)
    B = np.linalg.inv(X) @ np.linalg.inv(A) @ Y
    An = A @ exp_se3(rng.normal(size=(n, 6)) * np.repeat(robot, 3))
    Bn = B @ exp_se3(rng.normal(size=(n, 6)) * np.repeat(camera, 3))
    return chain, np.stack([X, Y]), {"A": An, "B": Bn}


def test_fixed_point_without_other_streams_is_the_profiled_scales():
    # B's rotation and translation alone: the update's fixed point solves
    # s_r = S_r / (3n - h_r(s)), s_t = S_t / (3n - h_t(s)), the profiled scales with the hat
    # matrix's leverage (relax.refiner.scales), iterated here from that module's functions
    rng = np.random.default_rng(0)
    chain, U, streams = eye_in_hand(25, rng, (2e-3, 1e-3), (0.0, 0.0))
    kernel = ChainKernel(chain, streams)
    r, J, _ = kernel.evaluate(U)
    C = variance_components(kernel, U, streams, ())
    s = np.array([1e-6, 1e-6])
    for _ in range(200):
        s = _component_update(s, C, np.zeros((25, 6, 6)), r, J, None)
    scales, lev = (1e-3, 1e-3), None
    for _ in range(200):
        lev = leverage(gram(J), scales)
        scales = profiled_scales(sums_of_squares(r, None), J.shape[-1], lev)
    np.testing.assert_allclose(np.sqrt(s), scales, rtol=1e-9)


def test_components_recovered():
    # robot rotation noise as large as the camera's: its lever arm makes it the larger part of
    # the translation residuals. Over 6 sets of n = 150, each component's mean estimate within
    # 12 % of the truth (the translation and A rotation components trade against each other:
    # single-set deviations up to ~10 % measured)
    truth = np.array([1.5e-3**2, 0.5e-3**2 + 0.2e-3**2, 1.5e-3**2])
    est = []
    for seed in range(6):
        chain, U, streams = eye_in_hand(
            150, np.random.default_rng(seed), (1.5e-3, 0.5e-3), (1.5e-3, 0.2e-3)
        )
        data = ChainData(streams)
        start = refine_chain(data, chain, _start(U), max_nfev=5)
        fit = refine_chain(data, chain, start, estimate=("A",))
        comp = fit.diagnostics["noise"]["components"]
        est.append([comp["B_rotation"], comp["translation"], comp["A_rotation"]])
        assert fit.diagnostics["noise"]["estimated"] == ["B", "A"]
        assert fit.diagnostics["noise"]["scales"]["A"][1] == 0.0
    np.testing.assert_allclose(np.mean(est, axis=0), truth, rtol=0.12)


def _start(U):
    return ChainEstimate("A X B = Y", {"X": U[0], "Y": U[1]}, "truth")


def test_estimate_names_a_stream_of_the_chain():
    rng = np.random.default_rng(1)
    chain, U, streams = eye_in_hand(10, rng, (1e-3, 1e-3), (1e-3, 1e-3))
    with pytest.raises(ValueError, match="`estimate`"):
        refine_chain(ChainData(streams), chain, _start(U), estimate=("B",))
    with pytest.raises(ValueError, match="`estimate`"):
        refine_chain(ChainData(streams), chain, _start(U), estimate=("C",))


def test_calibrate_passes_estimate_to_the_chain_refiner():
    chain, U, streams = eye_in_hand(40, np.random.default_rng(2), (1e-3, 1e-3), (1e-3, 1e-4))
    est = relax.calibrate(streams, chain="A X B = Y", init="linear", estimate=("A",))
    assert set(est.diagnostics["noise"]["components"]) == {
        "B_rotation",
        "translation",
        "A_rotation",
    }
    assert (
        relax.calibrate(streams, chain="A X B = Y", init="linear").diagnostics["noise"][
            "components"
        ]
        is None
    )
