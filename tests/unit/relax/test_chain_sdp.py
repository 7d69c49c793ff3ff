"""The SDP relaxation and the SE(3) certificate of every chain (relax.sdp.chain_lift,
chain_sdp, chain_certify): the lift against the chain's own closure and against the 145-entry
lift of A X B = Y C Z, exact recovery on noise-free data, the certificate tight on noise-free
and low-noise data, valid below every local solution and refusing a planted local minimum."""

import numpy as np
import pytest

import relax
from relax import registry
from relax.chain import Chain, ChainData, ChainEstimate, ChainKernel
from relax.estimate import Estimate
from relax.registry import initializers, register_initializer
from relax.sdp import se3_lift
from relax.sdp.chain_certify import certify_chain, chain_weights
from relax.sdp.chain_lift import ChainLift
from relax.sdp.chain_sdp import CHAIN_SDP, chain_sdp
from relax.sdp.se3_multipliers import _zmax
from relax.sdp.se3_relax import certify_se3, surrogate_weights
from relax.se3 import exp_se3, inverse_transform

SMALL = ["A X B = Y", "A X = Y B", "A X = X B"]
TARGETS = SMALL + ["A X B Y = Z C W D"]
#: 0.1 deg / 0.5 mm on the measured stream (a tracker), as the issue's realistic noise
REALISTIC = (np.radians(0.1), 0.5e-3)
#: always solve the relaxation (not the certify-first default)
SCS = {"method": "scs"}


def simulate(equation, n, rng, noise=(0.0, 0.0)):
    """Streams of ``equation`` closed by the truth (the measured one solved), then noise on the
    measured stream: rotations N(0, 1) rad, translations N(0, 0.3) m."""
    chain = Chain.parse(equation)
    k = len(chain.unknowns)
    U = exp_se3(np.c_[rng.normal(size=(k, 3)), rng.normal(size=(k, 3)) * 0.3])
    streams = {
        s: exp_se3(np.c_[rng.normal(size=(n, 3)), rng.normal(size=(n, 3)) * 0.3])
        for s in chain.streams
    }
    streams[chain.measured] = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    streams[chain.measured] = ChainKernel(chain, streams).predict(U)
    if max(noise) > 0:
        sig = np.repeat(np.asarray(noise, float), 3)
        S = chain.measured
        streams[S] = streams[S] @ exp_se3(rng.normal(size=(n, 6)) * sig)
    return chain, U, ChainData(streams)


def _closure(chain, streams, U):
    P = dict(zip(chain.unknowns, U, strict=True))
    n = len(streams[chain.measured])

    def product(side):
        T = np.broadcast_to(np.eye(4), (n, 4, 4))
        for f in side:
            F = streams[f.name] if f.known else P[f.name]
            T = T @ (inverse_transform(F) if f.inverted else F)
        return T

    D = product(chain.left) - product(chain.right)
    return np.concatenate([D[:, :3, :3].reshape(n, 9), D[:, :3, 3]], axis=1)


@pytest.fixture(scope="module", autouse=True)
def _registered():
    # the entry point is read from the installed metadata (pip install -e . adds it); registered
    # here otherwise, and removed afterwards so that other modules see the registry as installed
    added = "chain-sdp" not in initializers()
    if added:
        register_initializer(CHAIN_SDP)
    yield
    if added:
        registry._REGISTRY.pop("chain-sdp", None)


def test_the_lift_of_the_dual_robot_chain_is_the_se3_lift():
    rng = np.random.default_rng(0)
    A, B, C = (exp_se3(rng.normal(size=(7, 6))) for _ in range(3))
    U, L = exp_se3(rng.normal(size=(3, 6))), 0.7
    lift = ChainLift(Chain.parse("A X B = Y C Z"))
    assert lift.dim == se3_lift.DIM
    data = type("D", (), {"A": A, "B": B, "C": C, "n": 7})
    M0 = se3_lift.residual_matrices(data, L, 1 / np.sqrt(2), 1.0)
    np.testing.assert_array_equal(lift.residual_matrices({"A": A, "B": B, "C": C}, L), M0)
    np.testing.assert_array_equal(lift.vector(U, L), se3_lift.lift_vector(*U, L))
    np.testing.assert_array_equal(lift.jacobian(U, L), se3_lift.tangent_jacobian(*U, L))
    np.testing.assert_array_equal(lift.zmax(L, 10.0), _zmax(L, 10.0))
    for name in ("default", "redundant"):
        assert (lift.constraints(name) != se3_lift.constraints(name)).nnz == 0


@pytest.mark.parametrize("equation", TARGETS + ["A X B = Y C Z", "A^-1 X B = Y C^-1 Z"])
@pytest.mark.parametrize("translations", [True, False])
def test_the_lift_is_the_chain_closure_and_feasible(equation, translations):
    rng = np.random.default_rng(1)
    chain = Chain.parse(equation)
    streams = {s: exp_se3(rng.normal(size=(6, 6))) for s in chain.streams}
    U, L = exp_se3(rng.normal(size=(len(chain.unknowns), 6))), 0.4
    lift = ChainLift(chain, translations)
    z = lift.vector(U, L) if translations else lift.vector(U)
    M = lift.residual_matrices(streams, L) if translations else lift.residual_matrices(streams)
    ref = _closure(chain, streams, U)
    ref[:, 9:] /= 1.0  # metres either way
    np.testing.assert_allclose(M @ z, ref if translations else ref[:, :9], atol=1e-13)
    A = lift.constraints("redundant")
    values = A @ np.outer(z, z).ravel()
    values[0] -= 1.0
    assert np.abs(values).max() < 1e-13
    # the Jacobian against central differences
    J, h = lift.jacobian(U, L), 1e-6
    for q in range(0, J.shape[1], 5):
        d = np.zeros(J.shape[1])
        d[q] = h
        zp = lift.vector(U @ exp_se3(d.reshape(-1, 6)), L)
        zm = lift.vector(U @ exp_se3(-d.reshape(-1, 6)), L)
        np.testing.assert_allclose(J[:, q], (zp - zm) / (2 * h), atol=1e-8)


@pytest.mark.parametrize(
    "equation, match",
    [("A X^-1 = Y B", "inverted unknown"), ("A X B Y C Z = D", "at most two")],
)
def test_the_lift_refuses_what_it_cannot_carry(equation, match):
    with pytest.raises(ValueError, match=match):
        ChainLift(Chain.parse(equation))


@pytest.mark.parametrize("equation", SMALL)
def test_chain_sdp_exact_on_noise_free_data(equation):
    chain, U, data = simulate(equation, 12, np.random.default_rng(2))
    est = chain_sdp(data, equation, method="scs")
    d = est.diagnostics
    assert d["status"] == "solved" and d["eigenvalue_ratio"] < 1e-8  # rank one: tight
    assert d["certified"] and d["candidate"] == "rounded SDP solution"
    assert np.abs(est.transforms - U).max() <= 1e-9
    ml = relax.calibrate(data, chain=equation, init="chain-sdp", init_options=SCS)
    assert ml.method == "chain-sdp+ml"
    assert np.abs(ml.transforms - U).max() <= 1e-9


def test_chain_sdp_certify_path_on_axby_zcwd():
    # the certify-first path: the linear candidate certified by the rotation lift's multipliers
    chain, U, data = simulate("A X B Y = Z C W D", 20, np.random.default_rng(3))
    est = relax.calibrate(data, chain=chain.equation, init="chain-sdp")
    d = est.diagnostics["init"]
    assert d["certified"] and d["constraint_rows"] == 4347 and d["lift_dim"] == 199
    assert np.abs(est.transforms - U).max() <= 1e-9


@pytest.mark.slow
def test_chain_sdp_solves_axby_zcwd_exactly():
    # SCS on one 199 x 199 cone and 4347 multipliers: 7-9 s CPU (the default set, 243 rows,
    # is not tight: eigenvalue ratio 1/3, uncertified at 1x noise)
    chain, U, data = simulate("A X B Y = Z C W D", 30, np.random.default_rng(5))
    est = chain_sdp(data, chain.equation, method="scs")
    assert est.diagnostics["eigenvalue_ratio"] < 1e-8 and est.diagnostics["certified"]
    ml = relax.calibrate(
        data, chain=chain.equation, init="chain-sdp", init_options={"method": "scs"}
    )
    assert np.abs(ml.transforms - U).max() <= 1e-9


def test_chain_sdp_low_noise_matches_the_linear_start():
    # with noise the certified rotation optimum and the linear start reach the same ML estimate
    chain, U, data = simulate("A X = Y B", 15, np.random.default_rng(4), REALISTIC)
    a = relax.calibrate(
        data, chain=chain.equation, init="chain-sdp", init_options={"method": "scs"}
    )
    b = relax.calibrate(data, chain=chain.equation, init="linear")
    assert a.diagnostics["init"]["certified"]
    assert np.abs(a.transforms - b.transforms).max() < 1e-8


def test_weights_of_the_dual_robot_chain_are_certify_se3s():
    from studies.simulate import TABLE2, noise_model
    from studies.simulate import simulate as simulate_dual

    sim = simulate_dual(12, 0, TABLE2, np.random.default_rng(0))
    pair = noise_model(TABLE2).B
    est = Estimate(*sim.truth, method="truth")
    sd0, W0 = surrogate_weights(sim.data, est, noise=pair)
    data = ChainData.from_calibration(sim.data)
    chain = Chain.parse("A X B = Y C Z")
    sd, T = chain_weights(chain, data.streams, np.stack(sim.truth), {"B": pair})
    np.testing.assert_allclose(sd, sd0, rtol=1e-12)
    assert np.abs(T[:, :, :9]).max() < 1e-9 * np.abs(W0).max()  # no lever arm after B
    np.testing.assert_allclose(T[:, :, 9:], W0, rtol=1e-10, atol=1e-8 * np.abs(W0).max())
    # and the certificate: the same surrogate, the same verdict and cost
    ce = ChainEstimate(chain.equation, dict(zip("XYZ", sim.truth, strict=True)), "truth")
    c = certify_chain(data, chain, ce, noise={"B": pair})
    c0 = certify_se3(sim.data, est, noise=pair)
    assert c["tight"] == c0["tight"]
    assert c["cost"] == pytest.approx(c0["cost"], rel=1e-9)


@pytest.mark.parametrize("equation", TARGETS + ["A X B = Y C Z", "A X B^-1 = Y", "B X = Y A"])
def test_translation_rows_whiten_the_ml_residual(equation):
    # T_i D_i = -+ L_i^-1 v_i to first order (v the refiner's translation residual), and the
    # rotation rows' squares 2 |omega|^2, at a small residual (1e-4)
    chain, U, data = simulate(equation, 5, np.random.default_rng(0), (1e-4, 1e-4))
    streams = data.require(chain)
    sd, T = chain_weights(chain, streams, U, {chain.measured: (1.0, 1.0)})
    lift = ChainLift(chain)
    D = lift.residual_matrices(streams, 1.0) @ lift.vector(U, 1.0)
    r = ChainKernel(chain, streams).evaluate(U, False)[0]
    got = np.einsum("nij,nj->ni", T, D)
    err = min(np.abs(got + r[:, 3:]).max(), np.abs(got - r[:, 3:]).max())  # D's sign: S's side
    assert err < 3e-4 * np.abs(r[:, 3:]).max()
    np.testing.assert_allclose(np.sum(D[:, :9] ** 2, 1), 2 * np.sum(r[:, :3] ** 2, 1), rtol=1e-6)


@pytest.mark.parametrize("equation", TARGETS)
def test_certificate_tight_on_noise_free_data(equation):
    chain, U, data = simulate(equation, 20, np.random.default_rng(6))
    est = relax.calibrate(data, chain=equation)
    c = certify_chain(data, equation, est)
    assert c["tight"], c["reason"]
    # the surrogate's optimum is the truth: the polish may drift along directions flat to
    # rounding (steps within 16 eps of the cost are accepted), measured up to 1.7e-6 deg
    assert c["distance_deg"] < 1e-5 and c["distance_mm"] < 1e-5


@pytest.mark.parametrize("equation", TARGETS)
def test_certificate_tight_at_realistic_noise(equation):
    # n = 40 for the 265-entry lift of A X B Y = Z C W D: at n = 20 (240 residual rows) the
    # search needs its sharp stages (209 evaluations, 3 s CPU), at n = 120 3-5
    n = 40 if len(Chain.parse(equation).unknowns) == 4 else 20
    chain, U, data = simulate(equation, n, np.random.default_rng(7), REALISTIC)
    est = relax.calibrate(data, chain=equation)
    c = certify_chain(data, equation, est)
    assert c["tight"] and c["estimate_in_basin"], c["reason"]
    assert c["bound"] <= c["cost"] * (1 + 1e-9)
    assert c["lift_dim"] == ChainLift(chain).dim


def test_certificate_tight_with_robot_noise_given():
    # the eye-in-hand setting: camera B 0.1 deg / 0.5 mm, robot A 0.02 deg / 0.1 mm,
    # A's scales given to the refiner (B's profiled): A's noise reaches the weights through the
    # adjoints, lever arms included
    robot = (np.radians(0.02), 0.1e-3)
    chain, U, data = simulate("A X B = Y", 30, np.random.default_rng(8), REALISTIC)
    A = data["A"] @ exp_se3(np.random.default_rng(9).normal(size=(30, 6)) * np.repeat(robot, 3))
    data = ChainData({"A": A, "B": data["B"]})
    est = relax.calibrate(data, chain="A X B = Y", noise={"A": robot})
    c = certify_chain(data, "A X B = Y", est)
    assert c["tight"] and c["estimate_in_basin"], c["reason"]


def _local_minimum(equation, rng_data, rng_starts, tries=40):
    """A converged local minimum of the surrogate above the certified global cost, with the
    certificate of the ML estimate (n = 8 at 10x noise, where such minima exist)."""
    chain, U, data = simulate(equation, 8, rng_data, (np.radians(1.0), 5e-3))
    est = relax.calibrate(data, chain=equation)
    best = certify_chain(data, equation, est)
    for _ in range(tries):
        k = len(chain.unknowns)
        T = exp_se3(np.c_[rng_starts.normal(size=(k, 3)) * 2, rng_starts.normal(size=(k, 3)) * 0.3])
        c = certify_chain(data, equation, est.with_(unknowns=dict(zip(chain.unknowns, T))))
        for _ in range(3):  # polish on to convergence (100 steps each)
            if c["polish_converged"]:
                break
            c = certify_chain(data, equation, est.with_(unknowns=dict(c["optimum"])))
        if c["polish_converged"] and c["cost"] > 1.5 * best["cost"]:
            return best, c
    raise AssertionError("no local minimum found")


def test_certificate_refuses_a_planted_local_minimum():
    best, local = _local_minimum("A X B = Y", np.random.default_rng(1), np.random.default_rng(0))
    assert best["tight"]
    assert not local["tight"] and local["reason"]
    # its bound is still a valid bound: below the certified global optimum
    assert local["bound"] <= best["cost"] * (1 + 1e-9)


def _tight_fraction(equation, n, sets, seed0, scale=1.0):
    noise = (REALISTIC[0] * scale, REALISTIC[1] * scale)
    tight = []
    for s in range(sets):
        chain, U, data = simulate(equation, n, np.random.default_rng(seed0 + s), noise)
        est = relax.calibrate(data, chain=equation)
        tight.append(certify_chain(data, equation, est)["tight"])
    return float(np.mean(tight))


@pytest.mark.parametrize(
    "equation, n, sets", [(e, 10, 8) for e in SMALL] + [("A X B Y = Z C W D", 120, 3)]
)
def test_tight_fraction_fast(equation, n, sets):
    # the fast version of the slow statistic below: every set tight (measured: 40/40 per chain
    # and n, so a failure here is a regression, not chance)
    assert _tight_fraction(equation, n, sets, 100) == 1.0


#: (chain, n, sets) of the slow statistic: 40 sets where a check takes milliseconds; A X B Y =
#: Z C W D at n = 20 takes seconds a check (its 265-entry lift against 12 n residual rows), so
#: 20 sets. Not at n = 10: measured 0 of 6 tight there (the search stalls at a smallest reduced
#: eigenvalue of -7e-5 after 600-938 evaluations), 2 of 3 at n = 13, 3 of 3 at n = 16
#: (docs/uncertainty.md, "Every chain").
SLOW = [(e, n, 40) for e in SMALL for n in (10, 30, 120)] + [
    ("A X B Y = Z C W D", 120, 40),
    ("A X B Y = Z C W D", 30, 40),
    ("A X B Y = Z C W D", 20, 20),
]


@pytest.mark.slow
@pytest.mark.parametrize("equation, n, sets", SLOW)
def test_tight_in_95_percent_at_realistic_noise(equation, n, sets):
    # the target: tight in >= 95 % of sets at 0.1 deg / 0.5 mm (the seeds of the
    # measured table)
    assert _tight_fraction(equation, n, sets, 1000 + n) >= 0.95
