"""The fast paths of the default calibration (issue 24) give what the slow ones gave.

- :func:`relax.sdp.joint.polish_product` (Newton ascent over the three unit quaternions) reaches
  the optimum that the certificate's lower bound proves global, where the alternating sweeps
  stopped far from it; on noise-free data the true rotations.
- The shared residual kernel and its kept evaluations (:mod:`relax.residuals`) are bit-identical
  to a fresh kernel, read-only, and never shared between arrays that merely hold equal values.
- :meth:`CalibrationData.as_measurements` without re-validation equals the validated data set.
"""

import warnings

import numpy as np
import pytest

from relax.chain.kernel import ChainKernel
from relax.chain.model import DEFAULT_CHAIN, Chain
from relax.data import CalibrationData
from relax.quaternion import quaternion_from_matrix
from relax.residuals import tangent_residuals
from relax.sdp import certificate, joint, lift
from studies.simulate import TABLE2, Noise, simulate


def _cost(W, n, factors):
    u = joint._product(factors)
    return 8.0 * n * (1.0 - u @ W @ u)


def test_newton_polish_reaches_the_certified_optimum_where_sweeps_stall(nao_halves):
    # A NAO half without its hand-eye groups: the head's rotations nearly share one axis, and 200
    # alternating sweeps from the top eigenvector of W stop at 9 times the optimum (measured).
    cal = nao_halves(0)[0]
    W = lift.cost_matrix(cal.A, cal.B, cal.C)
    start = joint.round_product(np.linalg.eigh(W)[1][:, -1])
    swept, sweeps = joint.maximize_product(W, start)
    polished, steps = joint.polish_product(W, start)
    cert = certificate.joint_certificate(W, joint._product(polished), cal.n)
    if not certificate.summarize(cert["cost"], cert["lower_bound"], cal.n, 1e-4)["certified"]:
        cert = certificate.improve_joint_certificate(W, joint._product(polished), cal.n, cert["mu"])
    # the bound holds for any multipliers: the polished point is the global optimum to 1e-9
    assert _cost(W, cal.n, polished) <= cert["lower_bound"] * (1 + 1e-9)
    assert steps < 50 and sweeps == 200
    assert _cost(W, cal.n, swept) > 2 * _cost(W, cal.n, polished)


def test_newton_polish_is_exact_on_noise_free_data():
    sim = simulate(20, 0, Noise(), rng=3)
    d = sim.data
    W = lift.cost_matrix(d.A, d.B, d.C)
    rng = np.random.default_rng(0)
    # a start off the truth: each true quaternion turned by a random perturbation
    truth = [quaternion_from_matrix(T[:3, :3]) for T in sim.truth]
    start = [q + 0.2 * rng.standard_normal(4) for q in truth]
    f, _ = joint.polish_product(W, start)
    assert _cost(W, d.n, f) == pytest.approx(0.0, abs=1e-10)
    for q, t in zip(f, truth):
        assert min(np.abs(q - t).max(), np.abs(q + t).max()) < 1e-7  # up to the sign of q


def test_newton_polish_never_lowers_the_value():
    d = simulate(12, 0, TABLE2.scaled(30), rng=5).data
    W = lift.cost_matrix(d.A, d.B, d.C)
    rng = np.random.default_rng(1)
    for _ in range(5):
        start = [rng.standard_normal(4) for _ in range(3)]
        f, _ = joint.polish_product(W, start)
        assert _cost(W, d.n, f) <= _cost(W, d.n, [s / np.linalg.norm(s) for s in start]) + 1e-12


@pytest.fixture(scope="module")
def sim():
    return simulate(15, 5, TABLE2, rng=2)


def test_shared_kernel_is_bit_identical_and_read_only(sim):
    d = sim.data
    Ts = np.stack(sim.truth)
    fresh = ChainKernel(Chain.parse(DEFAULT_CHAIN), {"A": d.A, "B": d.B, "C": d.C}).evaluate(Ts)
    first = tangent_residuals(d.A, d.B, d.C, *Ts)
    again = tangent_residuals(d.A, d.B, d.C, *Ts)
    for a, b, c in zip(fresh, first, again):
        np.testing.assert_array_equal(a, b)
        assert b is c and not b.flags.writeable  # kept, and nobody may change it
    # residuals only, then with the Jacobian: the kept one without it is not returned as J
    Ts2 = Ts.copy()
    Ts2[0, 0, 3] += 1e-3
    r, J, _ = tangent_residuals(d.A, d.B, d.C, *Ts2, jacobian=False)
    assert J is None
    r2, J2, _ = tangent_residuals(d.A, d.B, d.C, *Ts2)
    np.testing.assert_array_equal(r, r2)
    assert J2 is not None and J2.shape == (d.n, 6, 18)


def test_kernel_not_shared_by_equal_values_or_writable_arrays(sim):
    d = sim.data
    Ts = np.stack(sim.truth)
    A = d.A.copy()  # writable: a caller's own array may change between calls
    r1 = tangent_residuals(A, d.B, d.C, *Ts)[0]
    A[0, 0, 3] += 0.01
    r2 = tangent_residuals(A, d.B, d.C, *Ts)[0]
    assert r1.flags.writeable and np.abs(r1[0] - r2[0]).max() > 1e-4
    other = CalibrationData(d.A.copy(), d.B.copy(), d.C.copy())  # same values, new arrays
    out = tangent_residuals(other.A, other.B, other.C, *Ts)[0]
    np.testing.assert_array_equal(out, tangent_residuals(d.A, d.B, d.C, *Ts)[0])
    assert out is not tangent_residuals(d.A, d.B, d.C, *Ts)[0]


def test_as_measurements_equals_the_validated_data_set(sim):
    d = sim.data  # joint rows and a hand-eye group of paired rows
    m = d.as_measurements()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # validating again would project or warn about nothing
        checked = CalibrationData(*d.measurements(), name=d.name, metadata=dict(d.metadata))
    assert m.n == checked.n == d.n + d.A_he.shape[0]
    for key in ("A", "B", "C"):
        np.testing.assert_array_equal(getattr(m, key), getattr(checked, key))
        assert not getattr(m, key).flags.writeable
    assert not m.has_hand_eye and m.held_still_paired and m.name == d.name
    assert m.measurements()[0] is m.A
    assert d.measurements()[0] is d.measurements()[0]  # formed once


def test_kept_evaluations_are_bounded_and_freed_data_dropped(sim, monkeypatch):
    import gc

    from relax import residuals

    d = sim.data
    Ts = np.stack(sim.truth)
    Ts[1, 1, 3] += 2e-3  # a point no other test evaluated
    monkeypatch.setattr(residuals, "_MEMO_BYTES", 1000)  # below one evaluation of these data
    r, J, _ = tangent_residuals(d.A, d.B, d.C, *Ts)
    assert r.flags.writeable and J.flags.writeable  # not kept: evaluated anew every time
    assert tangent_residuals(d.A, d.B, d.C, *Ts)[0] is not r
    other = CalibrationData(d.A.copy(), d.B.copy(), d.C.copy())
    tangent_residuals(other.A, other.B, other.C, *Ts)
    ids = (id(other.A), id(other.B), id(other.C))
    assert ids in residuals._KERNELS
    del other
    gc.collect()
    tangent_residuals(d.A, d.B, d.C, *Ts)
    assert ids not in residuals._KERNELS
