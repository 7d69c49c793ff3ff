"""Sui & Ding 2023: exact on noise-free data, the shared optimum, the paper's plotted accuracy."""

import numpy as np
import pytest

import relax
from baselines.sui2023 import (
    _quadratic_gradient,
    _regulariser,
    _rotor_gradient,
    _system,
    closed_form_rotors,
    consistent_signs,
    katyusha_rotors,
    sui_initializer,
)
from relax.errors import DegenerateMotionError
from relax.quaternion import quaternion_conjugate, quaternion_from_matrix, quaternion_multiply
from relax.registry import get_initializer
from relax.residuals import predict_B
from relax.se3 import exp_se3
from studies.peers.sui_paper import PAPER_FIGURES, READING_ERROR, TRUTH, accuracy, simulate_sui
from studies.simulate import TABLE2, Noise, simulate


def _max_error(est, truth):
    return max(np.max(np.abs(T - R)) for T, R in zip(est.transforms, truth))


@pytest.mark.parametrize("n", [5, 12, 40, 120])
def test_noise_free_recovery_is_exact(n):
    for seed in range(3):
        sim = simulate(n=n, m=0, noise=Noise(), rng=seed)
        est = sui_initializer(sim.data, rng=seed)
        assert est.method == "sui"
        assert _max_error(est, sim.truth) < 1e-8
        assert est.diagnostics["residual"] < 1e-12


def test_noise_free_recovery_on_the_authors_design():
    for seed in range(3):
        est = sui_initializer(simulate_sui(30, 0.0, seed), rng=seed)
        assert _max_error(est, TRUTH) < 1e-8


def _quaternions(data):
    return [quaternion_from_matrix(T[:, :3, :3]) for T in (data.A, data.B, data.C)]


def test_sign_search_makes_one_sign_hold_for_every_measurement():
    """Whatever signs the quaternions of B carry, the re-signed b satisfy a x b = +-(y c z)."""
    sim = simulate(n=25, m=0, noise=Noise(), rng=2)
    a, b, c = _quaternions(sim.data)
    flips = np.random.default_rng(0).choice([-1.0, 1.0], size=len(b))
    fixed = consistent_signs(a, b * flips[:, None], c, np.random.default_rng(1))
    x, y, z = (quaternion_from_matrix(T[:3, :3]) for T in sim.truth)
    left = quaternion_multiply(quaternion_multiply(a, x), fixed)
    right = quaternion_multiply(quaternion_multiply(y, c), z)
    s = np.sign(np.sum(left * right, axis=1))
    assert np.all(s == s[0])
    assert np.max(np.abs(left - s[0] * right)) < 1e-12
    # The closed form on the re-signed quaternions is exact, up to each rotor's sign.
    for q, truth in zip(closed_form_rotors(a, fixed, c), (x, y, z)):
        assert 1 - abs(q @ truth) < 1e-12


def test_gradients_are_the_geometric_calculus_ones():
    """Both evaluations (private kernels) against the rotor formulas and central differences.

    At a point off the unit sphere: d/dx = a* e b*, d/dy = -e (c z)*, d/dz = -(y c)* e with
    e = a x b - y c z, and central differences of |e|^2 / 2.
    """
    sim = simulate(n=3, m=0, noise=TABLE2, rng=5)
    a, b, c = (q[:1] for q in _quaternions(sim.data))
    P, W = _system(a, b, c)
    rows = np.concatenate([P, -W.reshape(1, 4, 16)], axis=2)[0]
    v = np.random.default_rng(3).normal(size=12)
    x, y, z = v[:4], v[4:8], v[8:]
    e = quaternion_multiply(quaternion_multiply(a[0], x), b[0]) - quaternion_multiply(
        quaternion_multiply(y, c[0]), z
    )
    conj = quaternion_conjugate
    rotor = np.concatenate(
        [
            quaternion_multiply(quaternion_multiply(conj(a[0]), e), conj(b[0])),
            -quaternion_multiply(e, conj(quaternion_multiply(c[0], z))),
            -quaternion_multiply(conj(quaternion_multiply(y, c[0])), e),
        ]
    )
    ours = _quadratic_gradient(rows.T @ rows, v)
    assert np.max(np.abs(ours - rotor)) < 1e-12
    floats = _rotor_gradient(*(tuple(q[0]) for q in (a, b, c)), v.tolist())
    assert np.max(np.abs(np.array(floats) - rotor)) < 1e-12

    def cost(u):
        r = quaternion_multiply(quaternion_multiply(a[0], u[:4]), b[0]) - quaternion_multiply(
            quaternion_multiply(u[4:8], c[0]), u[8:]
        )
        return 0.5 * r @ r

    h = 1e-6
    numeric = [(cost(v + h * d) - cost(v - h * d)) / (2 * h) for d in np.eye(12)]
    assert np.max(np.abs(ours - numeric)) < 1e-6 * max(1.0, np.max(np.abs(ours)))


def test_regulariser_is_the_authors():
    """mu (E + E~) v with E = v v~ - 1 (GC_DualRobot's get_regulatorG3), a private kernel."""
    v, mu = np.random.default_rng(4).normal(size=12), 0.1
    expected = []
    for q in v.reshape(3, 4):
        E = quaternion_multiply(q, quaternion_conjugate(q)) - np.array([1.0, 0, 0, 0])
        expected.append(mu * quaternion_multiply(quaternion_conjugate(E) + E, q))
    assert np.max(np.abs(np.array(_regulariser(v.tolist(), mu)) - np.concatenate(expected))) < 1e-12


def test_iteration_converges_from_a_given_start():
    sim = simulate(n=40, m=0, noise=Noise(), rng=3)
    rng = np.random.default_rng(0)
    start = tuple(T @ exp_se3(np.r_[0.3 * rng.normal(size=3), np.zeros(3)]) for T in sim.truth)
    est = sui_initializer(sim.data, start=start, rng=1)
    assert est.diagnostics["residual_start"] > 0.1
    assert _max_error(est, sim.truth) < 1e-8
    # iterations=0 returns the start's rotations unchanged.
    still = sui_initializer(sim.data, start=start, iterations=0)
    for T, S in zip(still.transforms, start):
        assert np.max(np.abs(T[:3, :3] - S[:3, :3])) < 1e-12


def test_iteration_lowers_the_rotor_cost_on_noisy_data():
    sim = simulate(n=40, m=0, noise=TABLE2, rng=8)
    a, b, c = _quaternions(sim.data)
    b = consistent_signs(a, b, c, np.random.default_rng(0))
    start = closed_form_rotors(a, b, c)
    end = katyusha_rotors(a, b, c, start, rng=0)

    def cost(q):
        left = quaternion_multiply(quaternion_multiply(a, q[0]), b)
        return np.sum((left - quaternion_multiply(quaternion_multiply(q[1], c), q[2])) ** 2)

    assert cost(end) < cost(start)


def test_seeded():
    d = simulate(n=30, m=0, noise=TABLE2, rng=4).data
    one, two = sui_initializer(d, rng=7), sui_initializer(d, rng=7)
    for T, S in zip(one.transforms, two.transforms):
        assert np.array_equal(T, S)


def test_refined_reaches_the_common_optimum():
    for seed in (7, 11):
        sim = simulate(n=40, m=30, noise=TABLE2, rng=seed)
        ours = relax.calibrate(sim.data, init="sui", init_options={"rng": seed})
        ref = relax.calibrate(sim.data, init="dq")
        assert ours.initial.method == "sui"
        for T, R in zip(ours.transforms, ref.transforms):
            assert np.max(np.abs(T - R)) < 1e-7


def test_registered_with_its_reference_and_minimum():
    init = get_initializer("sui")
    assert "10.1109/TASE.2023.3299969" in init.reference
    assert init.requirements.min_measurements == 5
    d = simulate(n=4, m=0, noise=Noise(), rng=0).data
    with pytest.raises(DegenerateMotionError, match="at least 5 joint measurements for init 'sui'"):
        relax.calibrate(d, init="sui")


def test_bad_options_name_the_argument():
    d = simulate(n=10, m=0, noise=Noise(), rng=0).data
    for kw, name in (
        ({"iterations": -1}, "iterations"),
        ({"iterations": 2.5}, "iterations"),
        ({"sign_subset": 4}, "sign_subset"),
        ({"sign_subset": 21}, "sign_subset"),
        ({"sign_trials": 0}, "sign_trials"),
        ({"start": np.eye(4)}, "start"),
    ):
        with pytest.raises(ValueError, match=f"`{name}`"):
            sui_initializer(d, **kw)


def test_rotations_about_one_axis_are_degenerate():
    sim = simulate(n=12, m=0, noise=Noise(), rng=0)
    # Every A, C a rotation about z: the rotor equations lose their one-dimensional null space.
    rng = np.random.default_rng(0)
    A = np.stack([exp_se3(np.r_[0, 0, t, rng.normal(size=3)]) for t in rng.uniform(-3, 3, 12)])
    C = np.stack([exp_se3(np.r_[0, 0, t, rng.normal(size=3)]) for t in rng.uniform(-3, 3, 12)])
    B = predict_B(A, C, *sim.truth)
    with pytest.raises(DegenerateMotionError):
        sui_initializer(relax.CalibrationData(A, B, C), rng=0)


def _within_the_figure(ours, sd, runs, level, paper):
    # The authors' mean is over 1000 runs, ours over `runs`: 3 combined standard errors plus
    # the reading error of the PNG.
    bound = READING_ERROR[level] + 3 * sd * np.sqrt(1 / runs + 1 / 1000)
    return np.abs(ours - np.array(paper)) <= bound


@pytest.mark.slow
@pytest.mark.parametrize("level", [0.5, 1.8])
@pytest.mark.parametrize("n, runs", [(30, 200), (270, 150)])
def test_the_papers_plotted_accuracy_is_reproduced(level, n, runs):
    """Figs. 4 and 6 of the paper (GC_DualRobot's Assets), "Proposed" at n = 30 and 270."""
    rot, trans, sd, dropped = accuracy(lambda d: sui_initializer(d, rng=0), n, level, runs)
    paper_rot, paper_trans = PAPER_FIGURES[level][n]
    assert dropped == 0
    assert np.all(_within_the_figure(rot, sd[0], runs, level, paper_rot)), (rot, paper_rot)
    assert np.all(_within_the_figure(trans, sd[1], runs, level, paper_trans)), (trans, paper_trans)
