"""The rotation screen of the hypotheses and the screen every verdict runs (issue 22).

Independent checks: the shared-moment form of the lift's cost against the lift's own measurement
vectors (relax.sdp.lift) and against the Frobenius cost computed directly from the repaired
streams (relax.diagnostics.hypotheses.apply_hypothesis, not the screen's sign and lag algebra);
exact recovery of a planted inversion and lag on noise-free data; the batched alternating
maximisation against one problem at a time; the verdict of calibrate against check's on NAO
with two planted mistakes (one verdict).
"""

import re
import time
import warnings

import numpy as np
import pytest

from relax import calibrate
from relax.data import CalibrationData
from relax.diagnostics.hypotheses import Hypothesis, apply_hypothesis
from relax.diagnostics.quick_screen import screen_findings
from relax.diagnostics.rotation_screen import RotationScreen, _trilinear
from relax.errors import DegenerateMotionError
from relax.quality import check_data, estimate_findings, judge
from relax.sdp.joint import maximize_product, maximize_products, round_product
from relax.sdp.lift import project_L, quaternion_vectors
from relax.se3 import inverse_transform
from studies.planted import plant
from studies.simulate import random_design, simulate


@pytest.fixture(scope="module")
def exact():
    return random_design(40, seed=5)


def _frobenius(d, R):
    """Mean over rows of ||R_A R_X R_B - R_Y R_C R_Z||_F^2, straight from the streams."""
    RX, RY, RZ = R
    RA, RB, RC = (T[:, :3, :3] for T in (d.A, d.B, d.C))
    return float(np.mean(np.sum((RA @ RX @ RB - RY @ RC @ RZ) ** 2, axis=(1, 2))))


def test_trilinear_map_is_the_lifts_measurement_vectors():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(3, 7, 4))
    q /= np.linalg.norm(q, axis=2, keepdims=True)
    z = np.einsum("na,nb,nc->nabc", *q).reshape(7, 64)
    assert np.allclose(z @ _trilinear().T, quaternion_vectors(*q), atol=1e-14)


@pytest.mark.parametrize("h", [Hypothesis(), Hypothesis(inverted="AC", lag_stream="B", lag=2)])
def test_cost_is_the_frobenius_cost_of_the_repaired_streams(h):
    """Noisy data: the screen's cost at its rotations equals the cost computed directly."""
    d = simulate(30, 0, rng=3).data
    fit = RotationScreen(d).fits([(h.inverted, h.lag_stream, h.lag)])[0]
    direct = _frobenius(apply_hypothesis(d, h), fit.rotations)
    assert fit.cost == pytest.approx(direct, rel=1e-9, abs=1e-12)
    assert fit.rows == d.n - abs(h.lag)


def test_exact_data_planted_inversion_and_lag(exact):
    """Noise-free data with C inverted and A one row late: that hypothesis costs 0 at the true
    rotations, every other convention of the same pairing far more, warm starts alike."""
    d = exact.data
    h = Hypothesis(inverted="C", lag_stream="A", lag=1)
    planted = apply_hypothesis(d, Hypothesis(inverted="C"))  # undoing an inversion plants it
    A = np.concatenate([planted.A[:1], planted.A])  # A's row i + 1 holds the others' row i
    B = np.concatenate([planted.B, planted.B[-1:]])
    C = np.concatenate([planted.C, planted.C[-1:]])
    file = CalibrationData(A, B, C)
    rs = RotationScreen(file)
    keys = [(s, "A", 1) for s in ("", "A", "B", "C", "AB", "AC", "BC", "ABC")]
    fits = rs.fits(keys)
    true = fits[keys.index(("C", "A", 1))]
    assert true.cost < 1e-12  # 8 (1 - u'Wu): round-off of a difference from 1
    for got, want in zip(true.rotations, exact.truth):
        assert np.allclose(got, want[:3, :3], atol=1e-9)
    assert min(f.cost for k, f in zip(keys, fits) if k[0] != "C") > 1e-2
    assert apply_hypothesis(file, h).n == d.n


def test_batched_maximisation_equals_one_at_a_time():
    rng = np.random.default_rng(1)
    W, F = [], []
    for _ in range(6):
        m = rng.normal(size=(50, 64))
        W.append(project_L(m.T @ m / 50))
        F.append(round_product(np.linalg.eigh(W[-1])[1][:, -1]))
    W = np.array(W)
    f, sweeps = maximize_products(W, np.array(F), max_iter=30)
    for k in range(6):
        one, s = maximize_product(W[k], F[k], max_iter=30)
        assert np.allclose(np.array(one), f[k], atol=1e-12) and s == sweeps[k]
    assert np.array_equal(project_L(W), np.array([project_L(w) for w in W]))


@pytest.mark.parametrize("robot", ["A", "C"])
def test_calibrate_refuses_a_robot_that_does_not_rotate_at_once(robot):
    """Consistent data with one robot's rotation held: refused before any initializer runs."""
    sim = simulate(40, 0, rng=0)
    d, (X, Y, Z) = sim.data, sim.truth
    A, C = np.array(d.A), np.array(d.C)
    T = A if robot == "A" else C
    T[:, :3, :3] = T[0, :3, :3]
    B = inverse_transform(A @ X) @ Y @ C @ Z
    t0 = time.process_time()
    name = "navigation robot (A)" if robot == "A" else "operation robot (C)"
    with pytest.raises(DegenerateMotionError, match=re.escape(f"{name} does not rotate")):
        calibrate(CalibrationData(A, B, C))
    assert time.process_time() - t0 < 1.0  # the SDP took 6.8 s CPU to find out with A held


def _fit(d):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return calibrate(d)


def test_one_verdict_on_nao_with_two_mistakes(nao):
    """NAO with the robots exchanged and B x0.01 fits (2.1 deg, 4.0 mm): calibrate's verdict now
    warns as check's does; the clean set stays ok."""
    clean = _fit(nao)
    assert judge(estimate_findings(nao, clean), clean).verdict == "ok"
    bad = plant(plant(nao, "robots exchanged"), "B x0.01")
    est = _fit(bad)
    assert est.diagnostics["consistency"]["consistent"]
    found = screen_findings(bad, est)
    assert len(found) == 1 and "robots 1 and 2 exchanged" in found[0].message
    verdict = judge(estimate_findings(bad, est), est)
    assert verdict.verdict == "warning"
    report = check_data(bad, "auto")
    assert report.verdict.verdict == verdict.verdict
    assert found[0].message in report.verdict.reasons


def test_screen_findings_quiet_on_clean_simulated_sets():
    for seed in (1, 2):
        d = simulate(40, 0, rng=seed).data
        assert screen_findings(d, _fit(d)) == []


def test_check_repair_reason_joins_an_existing_warning(nao):
    """A repair proposal is judged again through the one judge: its reason is among the verdict's
    reasons even when the verdict was a warning already."""
    from studies.commands.check import _repair

    bad = plant(nao, "B x0.01")
    before = check_data(bad, "auto")
    assert before.verdict.verdict == "warning"
    after = check_data(bad, "auto", repair=_repair)
    assert after.repair["changes"]
    assert any(r.startswith("`axbycz repair` would change") for r in after.verdict.reasons)
    assert set(before.verdict.reasons) < set(after.verdict.reasons)
