"""SDP relaxations (relax.sdp): lift identities, exact recovery, certificates, failures.

Each certificate is checked independently.
"""

import json
import warnings

import numpy as np
import pytest

import relax
from baselines.sdp_xy import conditional_sdp_initializer
from relax import CalibrationData, pose_errors, refine
from relax.errors import DegenerateMotionError, SDPWarning
from relax.estimate import Estimate
from relax.sdp import (
    certificate,
    certify_rotations,
    conditional,
    initializers,
    joint,
    joint_sdp_initializer,
    lift,
    solver,
)
from relax.se3 import exp_se3
from relax.so3 import exp_so3
from studies.simulate import TABLE2, Noise, simulate


def _max_errors(est, truth):
    e = pose_errors(est, truth)
    return max(v[0] for v in e.values()), max(v[1] for v in e.values())


def _random_rotations(rng, k=3):
    return [exp_so3(rng.uniform(-np.pi, np.pi, 3) * rng.uniform(0, 1)) for _ in range(k)]


@pytest.fixture(scope="module")
def noisy():
    return simulate(30, 10, TABLE2, rng=11)


# --- the lifts and the bounds, independent of any solver ------------------------------------


def test_quaternion_cost_equals_rotation_matrix_cost():
    rng = np.random.default_rng(0)
    d = simulate(25, 0, TABLE2.scaled(20), rng=1).data
    W = lift.cost_matrix(d.A, d.B, d.C)
    for _ in range(5):
        R = _random_rotations(rng)
        u = lift.product_vector(*R)
        assert 8 * d.n * (1 - u @ W @ u) == pytest.approx(
            lift.rotation_cost(d.A, d.B, d.C, *R), rel=1e-12
        )


def test_complement_basis_is_orthonormal_and_vanishes_on_products():
    k, p, q, c = lift.complement_basis()
    assert k.max() + 1 == 1080  # 2080 symmetric entries - 1000 moments
    rng = np.random.default_rng(1)
    mu = rng.standard_normal(1080)
    N = lift.complement_matrix(mu)
    np.testing.assert_allclose(lift.complement_coordinates(N), mu, atol=1e-12)  # orthonormal basis
    assert np.abs(lift.project_L(N)).max() < 1e-14
    for _ in range(5):
        a, b, cc = (x / np.linalg.norm(x) for x in rng.standard_normal((3, 4)))
        u = np.kron(np.kron(a, b), cc)
        assert abs(u @ N @ u) < 1e-12
        np.testing.assert_allclose(lift.complement_times(u) @ mu, N @ u, atol=1e-12)


def test_joint_bound_is_valid_for_arbitrary_multipliers(noisy):
    # Weak duality: 8n(1 - lambda_max(W - N)) is below the cost of every rotation triple, for
    # every N.
    d = noisy.data
    W = lift.cost_matrix(d.A, d.B, d.C)
    rng = np.random.default_rng(2)
    for _ in range(5):
        N = lift.complement_matrix(0.05 * rng.standard_normal(1080))
        bound = 8 * d.n * (1 - np.linalg.eigvalsh(W - N)[-1])
        for _ in range(20):
            assert bound <= lift.rotation_cost(d.A, d.B, d.C, *_random_rotations(rng)) + 1e-9


def test_conditional_constraints_hold_at_rotations_and_are_independent():
    mats = conditional.constraint_matrices()
    assert len(mats) == 41  # 1 + 2 x 21, less the two trace identities
    rng = np.random.default_rng(3)
    RX, RY = _random_rotations(rng, 2)
    v = conditional.stack(RX, RY)
    vals = np.einsum("kij,i,j->k", mats, v, v)
    np.testing.assert_allclose(vals, np.r_[1.0, np.zeros(len(mats) - 1)], atol=1e-12)
    # A reflection violates the handedness rows: they are really there.
    v_bad = conditional.stack(-RX, RY)
    assert np.abs(np.einsum("kij,i,j->k", mats, v_bad, v_bad)[1:]).max() > 0.5
    vecs = np.array([solver.svec(M) for M in mats])
    assert np.linalg.matrix_rank(vecs) == len(mats)


def test_conditional_cost_matrix_matches_the_sum():
    d = simulate(20, 0, TABLE2.scaled(10), rng=4).data
    rng = np.random.default_rng(4)
    RX, RY, RZ = _random_rotations(rng)
    K = conditional.conditional_cost_matrix(d.A, d.B, d.C, RZ)
    f = 6 * d.n - 2 * RX.T.ravel() @ K @ RY.T.ravel()
    assert f == pytest.approx(lift.rotation_cost(d.A, d.B, d.C, RX, RY, RZ), rel=1e-12)


def test_svec_round_trip():
    M = np.random.default_rng(5).standard_normal((6, 6))
    M = M + M.T
    np.testing.assert_allclose(solver.smat(solver.svec(M), 6), M)
    assert solver.svec(M) @ solver.svec(M) == pytest.approx(np.sum(M * M))  # isometry


# --- exact recovery and certificates --------------------------------------------------------


@pytest.mark.parametrize("init", [joint_sdp_initializer, conditional_sdp_initializer])
def test_noise_free_exact_recovery_with_certificate(init):
    sim = simulate(30, 10, Noise(), rng=6)
    est = init(sim.data)
    rot, trans = _max_errors(est, sim.truth)
    assert rot < 1e-9 and trans < 1e-9
    dg = est.diagnostics
    assert dg["certified"] is True
    assert dg["gap_relative"] < 1e-6
    assert dg["refined_cost"] < 1e-12
    assert dg["lower_bound"] <= dg["refined_cost"] + 1e-10


@pytest.mark.parametrize("scale", [1, 30])
def test_joint_certified_and_no_worse_than_lm_from_the_truth(scale):
    sim = simulate(30, 0, TABLE2.scaled(scale), rng=7)
    d = sim.data
    est = joint_sdp_initializer(d)
    dg = est.diagnostics
    assert dg["certified"] and 0 <= dg["gap_relative"] + 1e-9 <= 1e-4 + 1e-9
    # LM from the truth reaches a local optimum of the same cost: the certified one is no worse,
    # and the bound is below it (an independent check of the bound's validity).
    lm = refine(d, Estimate(*sim.truth, method="truth"), objective="two-stage")
    lm_cost = lift.rotation_cost(d.A, d.B, d.C, *(T[:3, :3] for T in lm.transforms))
    assert dg["refined_cost"] <= lm_cost * (1 + 1e-9)
    assert dg["lower_bound"] <= lm_cost + 1e-9


def test_conditional_certified_against_lm_from_the_truth(noisy):
    d = noisy.data
    est = conditional_sdp_initializer(d, Z=noisy.truth[2])
    dg = est.diagnostics
    assert dg["certified"] and dg["status"] == "solved" and dg["eigenvalue_ratio"] < 1e-6
    # With R_Z fixed at the truth, Newton from the true R_X, R_Y reaches the same optimum.
    K = conditional.conditional_cost_matrix(d.A, d.B, d.C, noisy.truth[2][:3, :3])
    RX, RY, _ = conditional.newton_xy(K, noisy.truth[0][:3, :3], noisy.truth[1][:3, :3])
    local = lift.rotation_cost(d.A, d.B, d.C, RX, RY, noisy.truth[2][:3, :3])
    assert dg["refined_cost"] == pytest.approx(local, rel=1e-9)
    assert dg["lower_bound"] <= local + 1e-12
    # The solver's own dual objective is only near the bound (here it can even exceed the optimum,
    # its dual point being slightly infeasible): that is why the bound is recomputed.
    assert dg["solver_dual_objective"] == pytest.approx(dg["lower_bound"], rel=1e-3)


@pytest.mark.parametrize("method", ["scs", "clarabel"])
def test_joint_sdp_solvers_agree_with_certify_path(method):
    d = simulate(
        12, 0, TABLE2.scaled(10), rng=8
    ).data  # minimum-norm multipliers fail here; the search does not
    fast = joint_sdp_initializer(d)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SDPWarning)  # Clarabel stops at "AlmostSolved" on this cone
        ipm = joint_sdp_initializer(d, method=method)
    assert ipm.diagnostics["solver"] == method
    assert ipm.diagnostics["interior_point"] and not fast.diagnostics["interior_point"]
    assert fast.diagnostics["attempts"][0]["multiplier_search_iterations"] > 0
    assert ipm.diagnostics["eigenvalue_ratio"] < 1e-6  # rank one: the lift is tight here
    assert ipm.diagnostics["certified"]
    assert ipm.diagnostics["refined_cost"] == pytest.approx(
        fast.diagnostics["refined_cost"], rel=1e-8
    )
    for T1, T2 in zip(fast.transforms, ipm.transforms):
        np.testing.assert_allclose(T1, T2, atol=1e-7)


def test_joint_cost_matrix_does_not_grow_with_n():
    sim = simulate(200, 0, TABLE2, rng=9)
    W = lift.cost_matrix(sim.data.A, sim.data.B, sim.data.C)
    assert W.shape == (64, 64)
    rec = joint.solve_joint(W, sim.data.n)
    assert certificate.summarize(rec["cost"], rec["lower_bound"], sim.data.n)["certified"]


def test_multistart_lm_never_beats_the_bound_and_its_best_is_the_certified_optimum():
    # Heavy noise (100x Table 2, n = 10): the rotation cost has many local minima. LM from 40 random
    # starts, an independent search, must never go below the certified lower bound, and the best
    # of them must not beat the relaxation's answer.
    d = simulate(10, 0, TABLE2.scaled(100), rng=3).data
    est = joint_sdp_initializer(d)
    dg = est.diagnostics
    assert dg["certified"]
    rng = np.random.default_rng(14)
    costs = []
    for _ in range(40):
        start = [exp_se3(np.r_[2.0 * rng.standard_normal(3), np.zeros(3)]) for _ in range(3)]
        lm = refine(d, Estimate(*start, method="random"), objective="two-stage")
        costs.append(lift.rotation_cost(d.A, d.B, d.C, *(T[:3, :3] for T in lm.transforms)))
    costs = np.array(costs)
    assert np.all(costs >= dg["lower_bound"] - 1e-9)
    assert costs.min() >= dg["refined_cost"] * (1 - 1e-9)
    assert len(np.unique(costs.round(6))) > 3  # the landscape really has several local minima


# --- the a-posteriori certificate -----------------------------------------------------------


@pytest.mark.parametrize("axis,turned", [((0.0, 0.0, 1.0), "XY"), ((1.0, 0.0, 0.0), "XYZ")])
def test_aposteriori_certifies_the_global_and_rejects_a_local_minimum(axis, turned):
    sim = simulate(30, 0, TABLE2.scaled(10), rng=10)
    d = sim.data
    good = refine(d, Estimate(*sim.truth, method="truth"), objective="two-stage")
    c = certify_rotations(d, good)
    assert c["certified"] and c["lower_bound"] <= c["estimate_cost"] + 1e-9
    # LM started far away (the poses in `turned` rotated by 180 degrees about `axis`) stops in
    # another local minimum, deterministically for this data set (measured: cost 129 and 107
    # against 0.72 at the global one); a certificate there would be a wrong proof.
    flip = exp_se3(np.r_[np.pi * np.array(axis), np.zeros(3)])
    start = [T @ flip if name in turned else T for name, T in zip("XYZ", sim.truth, strict=True)]
    bad = refine(d, Estimate(*start, method="flip"), objective="two-stage")
    bad_cost = lift.rotation_cost(d.A, d.B, d.C, *(T[:3, :3] for T in bad.transforms))
    assert bad_cost > 100 * c["local_cost"]  # a local minimum, not the global one
    cb = certify_rotations(d, bad)
    assert not cb["certified"] and cb["lower_bound"] <= c["local_cost"] + 1e-9


def test_aposteriori_conditional_and_bad_problem(noisy):
    est = conditional_sdp_initializer(noisy.data)
    c = certify_rotations(noisy.data, est, problem="conditional")
    assert c["certified"] and c["local_cost"] == pytest.approx(
        est.diagnostics["refined_cost"], rel=1e-9
    )
    with pytest.raises(ValueError, match="problem"):
        certify_rotations(noisy.data, est, problem="xyz")


# --- failure handling and bad input ---------------------------------------------------------


def _missing(*args, **kwargs):
    raise ImportError("No module named 'clarabel'")


def test_missing_solver_joint_is_reported_and_the_bound_still_checked(monkeypatch, paper_sim):
    monkeypatch.setattr(joint, "solve_conic", _missing)
    d = paper_sim(20, 0, 12).data
    with pytest.warns(SDPWarning, match="recomputed"):
        est = joint_sdp_initializer(d, method="clarabel")
    dg = est.diagnostics
    assert dg["status"] == "missing" and "clarabel is not installed" in dg["solver_error"]
    assert dg["fallback"]["to"] == "certify"
    assert dg["certified"] and dg["gap_relative"] <= 1e-4


def test_missing_solver_and_no_certificate_falls_back_to_kron(monkeypatch, paper_sim):
    monkeypatch.setattr(joint, "solve_conic", _missing)
    monkeypatch.setattr(joint, "solve_conic_scs", _missing)

    def never(W, u, n, mu0=None, **kw):
        return {"cost": 8 * n * (1 - u @ W @ u), "lower_bound": -np.inf, "mu": np.zeros(1080)}

    monkeypatch.setattr(joint, "joint_certificate", never)
    monkeypatch.setattr(joint, "improve_joint_certificate", never)
    monkeypatch.setattr(initializers, "joint_certificate", never)
    d = paper_sim(20, 0, 12).data
    with pytest.warns(SDPWarning, match="fell back to 'kron'"):
        est = joint_sdp_initializer(d)
    dg = est.diagnostics
    assert (
        "scs is not installed" in dg["solver_error"]
        and "clarabel is not installed" in dg["solver_error"]
    )
    assert dg["fallback"]["to"] == "kron"
    assert dg["certified"] is False and dg["gap"] == np.inf  # no bound, no claim
    if "kron" in relax.initializers():
        assert np.isfinite(dg["fallback"]["cost"]) and "used" in dg["fallback"]


def test_missing_solver_conditional_falls_back_to_dq(monkeypatch, noisy):
    monkeypatch.setattr(conditional, "solve_conic", _missing)
    with pytest.warns(SDPWarning, match="fall-back"):
        est = conditional_sdp_initializer(noisy.data)
    dg = est.diagnostics
    assert dg["status"] == "missing" and dg["fallback"]["to"] == "dq" and dg["fallback"]["used"]
    assert dg["certified"]  # the a-posteriori certificate of dq's refined rotations
    monkeypatch.undo()
    est_ok = conditional_sdp_initializer(noisy.data)
    for T1, T2 in zip(est.transforms, est_ok.transforms):
        np.testing.assert_allclose(T1, T2, atol=1e-8)


def test_unconverged_solver_is_reported(monkeypatch, noisy):
    real = conditional.solve_conic
    monkeypatch.setattr(
        conditional, "solve_conic", lambda *a, **k: real(*a, **{**k, "max_iter": 1})
    )
    with pytest.warns(SDPWarning, match="MaxIterations"):
        est = conditional_sdp_initializer(noisy.data)
    dg = est.diagnostics
    assert (
        dg["status"] != "solved"
        and dg["solver_status"] == "MaxIterations"
        and dg["iterations"] == 1
    )
    # One interior-point iteration rounds to the right basin; the claim rests on the recomputed
    # bound.
    assert dg["certified"] and dg["lower_bound"] <= dg["refined_cost"] + 1e-9


def test_bad_input(noisy):
    d = noisy.data
    with pytest.raises(ValueError, match="`Z` to have shape"):
        conditional_sdp_initializer(d, Z=np.eye(3))
    no_he = CalibrationData(d.A, d.B, d.C)
    with pytest.raises(ValueError, match="hand-eye group"):
        conditional_sdp_initializer(no_he)
    with pytest.raises(DegenerateMotionError):
        joint_sdp_initializer(d.subset([0, 1]))
    with pytest.raises(ValueError, match="`method`"):
        joint_sdp_initializer(d, method="magic")
    with pytest.raises(ValueError, match="CalibrationData"):
        joint_sdp_initializer({"A": d.A})


# --- through calibrate() and the command line -----------------------------------------------


@pytest.mark.parametrize("init", ["sdp", "sdp-xy"])
def test_cli_json_shows_the_certificate(tmp_path, capsys, init):
    from studies.cli import main

    sim = simulate(30, 10, TABLE2, rng=13)
    path = relax.save(sim.data, tmp_path / "data.csv")
    with warnings.catch_warnings():
        warnings.simplefilter("error", SDPWarning)  # a certified run warns about nothing
        assert main(["calibrate", str(path), "--init", init, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    dg = out["diagnostics"]["init"]
    for key in (
        "solver",
        "status",
        "solver_time_s",
        "eigenvalue_ratio",
        "lower_bound",
        "rounded_cost",
        "refined_cost",
        "gap",
        "gap_relative",
        "certified",
        "tolerance",
    ):
        assert key in dg, key
    assert dg["certified"] is True
    assert max(
        v[0] for v in pose_errors(tuple(np.array(out[k]) for k in "XYZ"), sim.truth).values()
    ) < np.radians(0.5)
