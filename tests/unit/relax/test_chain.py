"""The chain engine: parsing, the one kernel (against finite differences and the A X B = Y C Z
formula), exact recovery of every chain on noise-free data."""

import numpy as np
import pytest

import relax
from relax.chain import Chain, ChainData, ChainKernel
from relax.chain.linear import linear_closed_form
from relax.errors import DegenerateMotionError
from relax.registry import auto_plan
from relax.residuals import predict_B
from relax.se3 import exp_se3, log_se3

CHAINS = [
    "A X B = Y C Z",
    "A X B = Y",
    "A X = Y B",
    "A X = X B",
    "A X B Y = Z C W D",
    "A X^-1 B = Y^-1 C Z",
]
_SCALE = np.array([1, 1, 1, 0.3, 0.3, 0.3])


def simulate(equation, n, rng, noise=0.0):
    """Noise-free streams (the measured one solved from the others), then noise on it."""
    chain = Chain.parse(equation)
    U = exp_se3(rng.normal(size=(len(chain.unknowns), 6)) * _SCALE)
    streams = {s: exp_se3(rng.normal(size=(n, 6)) * _SCALE) for s in chain.streams}
    streams[chain.measured] = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    streams[chain.measured] = ChainKernel(chain, streams).predict(U)
    if noise:
        S = chain.measured
        streams[S] = streams[S] @ exp_se3(rng.normal(size=(n, 6)) * noise)
    return chain, U, streams


def test_parse_normalises_and_solves_for_the_measured_stream():
    c = Chain.parse("AXB=YCZ")
    assert c.equation == "A X B = Y C Z" and c.unknowns == ("X", "Y", "Z")
    assert [str(f) for f in c.predicted] == ["X^-1", "A^-1", "Y", "C", "Z"]
    assert Chain.parse("A X B Y = Z C W D").unknowns == ("X", "Y", "Z", "W")
    assert Chain.parse("A X = Y B").measured == "B"
    assert Chain.parse("A X = Y B", measured="A").predicted[0].name == "Y"


@pytest.mark.parametrize(
    "equation, match",
    [
        ("A X B", "one '='"),
        ("A X = = B", "one '='"),
        ("A B = C", "unknown"),
        ("A X B = Y B", "once"),
    ],
)
def test_parse_errors_name_the_problem(equation, match):
    with pytest.raises(ValueError, match=match):
        Chain.parse(equation)


def test_kernel_matches_the_dual_robot_formula():
    rng = np.random.default_rng(0)
    A, B, C = (exp_se3(rng.normal(size=(20, 6))) for _ in range(3))
    Ts = exp_se3(rng.normal(size=(3, 6)))
    r, J, P = ChainKernel(Chain.parse("A X B = Y C Z"), {"A": A, "B": B, "C": C}).evaluate(Ts)
    Bp = predict_B(A, C, *Ts)
    np.testing.assert_allclose(P, Bp, atol=1e-12)
    np.testing.assert_allclose(r, log_se3(np.linalg.inv(B) @ Bp), atol=1e-10)


@pytest.mark.parametrize("equation", CHAINS)
def test_jacobians_against_central_differences(equation):
    rng = np.random.default_rng(1)
    chain, _, streams = simulate(equation, 8, rng)
    streams = {k: v @ exp_se3(rng.normal(size=(8, 6)) * 0.3) for k, v in streams.items()}
    kernel = ChainKernel(chain, streams)
    U = exp_se3(rng.normal(size=(len(chain.unknowns), 6)))
    _, J, _ = kernel.evaluate(U)
    h, p = 1e-6, chain.n_params
    for q in range(p):
        d = np.zeros(p)
        d[q] = h
        rp = kernel.evaluate(U @ exp_se3(d.reshape(-1, 6)), False)[0]
        rm = kernel.evaluate(U @ exp_se3(-d.reshape(-1, 6)), False)[0]
        np.testing.assert_allclose(J[:, :, q], (rp - rm) / (2 * h), atol=1e-7)


@pytest.mark.parametrize("equation", CHAINS)
def test_stream_jacobians_at_a_closed_chain(equation):
    # at zero residual the first-order noise map is exact to O(h)
    rng = np.random.default_rng(2)
    chain, U, streams = simulate(equation, 6, rng)
    G = ChainKernel(chain, streams).stream_jacobians(U, streams)
    h = 1e-6
    for s in chain.streams:
        for q in range(6):
            e = np.zeros(6)
            e[q] = h
            moved = {**streams, s: streams[s] @ exp_se3(e)}
            r = ChainKernel(chain, moved).evaluate(U, False)[0]
            np.testing.assert_allclose(G[s][:, :, q], r / h, atol=1e-5)


@pytest.mark.parametrize("equation", CHAINS)
def test_every_chain_exact_on_noise_free_data(equation):
    rng = np.random.default_rng(3)
    chain, U, streams = simulate(equation, 20, rng)
    Ts, _ = linear_closed_form(chain, streams)
    assert np.abs(Ts - U).max() <= 1e-9
    if not chain.is_default:
        # init "auto": the first initializer that serves the chain (linear, or a published
        # solver of this chain ranked above it: baselines.hand_eye_chains)
        first = auto_plan(ChainData(streams), chain)[0][0].name
        est = relax.calibrate(ChainData(streams), chain=equation)
        assert est.method == f"{first}+ml"
        assert np.abs(est.transforms - U).max() <= 1e-9
        est = relax.calibrate(ChainData(streams), chain=equation, init="linear")
        assert est.method == "linear+ml" and np.abs(est.transforms - U).max() <= 1e-9


@pytest.mark.parametrize("equation", ["A X B = Y", "A X = X B", "A X B Y = Z C W D"])
def test_ml_standard_errors_match_the_spread(equation):
    # the Laplace covariance against the spread of 40 seeded refits (a loose statistical bound:
    # the ratio of RMS error to predicted sd within 0.6-1.6 over 40 x 6k coordinates)
    rng = np.random.default_rng(4)
    chain, U, clean = simulate(equation, 30, rng)
    z = []
    for _ in range(40):
        S = chain.measured
        noisy = {**clean, S: clean[S] @ exp_se3(rng.normal(size=(30, 6)) * 1e-3)}
        est = relax.calibrate(noisy, chain=equation)
        d = np.concatenate([log_se3(np.linalg.inv(u) @ t) for u, t in zip(U, est.transforms)])
        z.append(d / np.sqrt(np.diag(est.covariance)))
    ratio = np.sqrt(np.mean(np.square(z)))
    assert 0.6 < ratio < 1.6


def test_degenerate_motions_are_named():
    rng = np.random.default_rng(5)
    chain, U, streams = simulate("A X = X B", 10, rng)
    axis = np.array([0, 0, 1.0])
    A = exp_se3(np.concatenate([np.outer(rng.normal(size=10), axis), rng.normal(size=(10, 3))], 1))
    streams = {"A": A, "B": np.linalg.inv(U[0]) @ A @ U[0]}
    with pytest.raises(DegenerateMotionError, match="undetermined"):
        relax.calibrate(streams, chain="A X = X B")


def test_too_few_measurements_for_the_lift():
    rng = np.random.default_rng(6)
    chain, _, streams = simulate("A X B Y = Z C W D", 12, rng)
    with pytest.raises(DegenerateMotionError, match="at least 18 measurements"):
        linear_closed_form(chain, streams)


def test_missing_stream_is_named():
    data = ChainData({"A": np.eye(4)[None], "B": np.eye(4)[None]})
    with pytest.raises(ValueError, match="missing C"):
        data.require(Chain.parse("A X B = Y C Z"))


def test_a_product_of_unknowns_is_undetermined():
    # with the data's streams A, B the letter C is an unknown too: Y C is one transform
    rng = np.random.default_rng(7)
    _, _, streams = simulate("A X B = Y", 20, rng)
    with pytest.raises(DegenerateMotionError, match="undetermined"):
        relax.calibrate(streams, chain="A X B = Y C")


def test_stream_covariances_are_the_noise_models_for_the_dual_robot_chain():
    # one noise model: the chain's per-stream propagation equals relax.noise's A, B, C formula
    from relax.chain.problem import stream_covariances
    from relax.noise import NoiseModel

    rng = np.random.default_rng(8)
    A, B, C = (exp_se3(rng.normal(size=(10, 6))) for _ in range(3))
    Ts = exp_se3(rng.normal(size=(3, 6)))
    kernel = ChainKernel(Chain.parse("A X B = Y C Z"), {"A": A, "B": B, "C": C})
    model = NoiseModel(B=(1e-3, 2e-3), A=(3e-4, 1e-4), C=(5e-4, 3e-4))
    expected = model.covariances(A, Ts[0], Ts[2], kernel.predict(Ts))
    got = stream_covariances(
        kernel, Ts, {"A": A, "B": B, "C": C}, {"B": model.B, "A": model.A, "C": model.C}
    )
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-18)
