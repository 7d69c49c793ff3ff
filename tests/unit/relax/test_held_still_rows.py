"""Held-still rows as measurements of A X B = Y C Z (``CalibrationData.measurements``).

A file of two held-still groups (A fixed, C fixed) and a few moving rows: the refiner, the Fisher
information (Laplace, CRB), the identifiability check and the posterior use every paired row;
checked by exact recovery on noise-free data, against an independent finite-difference Hessian of
the log-likelihood, and by identity with the joint-only path where no held-still row enters.
"""

import dataclasses
import json
import warnings

import numpy as np
import pytest

from relax import calibrate
from relax.data import CalibrationData
from relax.diagnostics import check_consistency, check_motions, predicted_precision
from relax.errors import DegenerateMotionError
from relax.estimate import Estimate
from relax.io import load, save
from relax.noise import NoiseModel
from relax.refiner import refine
from relax.residuals import predict_B, tangent_residuals
from relax.se3 import exp_se3, inverse_transform, log_se3
from studies.cli import main
from studies.simulate import (
    B_ONLY,
    Noise,
    noise_model,
    perturb,
    perturbed_start,
    puma560,
    simulate,
)
from uncertainty.laplace import cramer_rao_bound, laplace_covariance
from uncertainty.posterior.model import PosteriorModel

#: Rows per held-still group.
M = 20


def two_groups(n=5, noise=None, seed=0):
    """An A-fixed and a C-fixed group of M rows each and ``n`` moving rows, and the truth."""
    rng = np.random.default_rng(seed)
    sim = simulate(n=n, m=0, noise=Noise(), rng=rng)
    X, Y, Z = sim.truth
    nav = op = puma560()
    A_he = np.repeat(nav.fkine(nav.random_configurations(1, rng)), M, 0)
    C_he = op.fkine(op.random_configurations(M, rng))
    C_fc = np.repeat(op.fkine(op.random_configurations(1, rng)), M, 0)
    A_fc = nav.fkine(nav.random_configurations(M, rng))
    d = sim.data
    arrays = dict(
        A=d.A,
        B=d.B,
        C=d.C,
        A_he=A_he,
        B_he=predict_B(A_he, C_he, X, Y, Z),
        C_he=C_he,
        A_fc=A_fc,
        B_fc=predict_B(A_fc, C_fc, X, Y, Z),
        C_fc=C_fc,
    )
    if noise is not None:  # every stream, each row drawn independently
        arrays = {
            k: perturb(v, getattr(noise, k[0]), noise.distribution, rng) for k, v in arrays.items()
        }
    return CalibrationData(**arrays), sim.truth


def _max_error(est, truth):
    return max(np.abs(a - b).max() for a, b in zip(est.transforms, truth))


def test_measurements_stack_paired_rows_once():
    data, _ = two_groups()
    A, B, C = data.measurements()
    assert data.n == 5 and data.n_measurements == 5 + 2 * M == len(A) == len(B) == len(C)
    assert np.array_equal(A, np.concatenate([data.A, data.A_he, data.A_fc]))
    assert np.array_equal(C, np.concatenate([data.C, data.C_he, data.C_fc]))
    rows = data.as_measurements()
    assert rows.n == 5 + 2 * M and not rows.has_hand_eye and not rows.has_fixed_C
    # not paired: the joint rows alone, the data set itself
    unpaired = dataclasses.replace(data, held_still_paired=False)
    assert unpaired.n_measurements == 5 and unpaired.as_measurements() is unpaired
    assert unpaired.measurements()[0] is unpaired.A
    # held-still rows that are the joint rows recorded again (as in the NAO data) add nothing,
    # also in a subset that keeps the groups whole
    copies = CalibrationData(A=A, B=B, C=C, A_he=data.A_he, B_he=data.B_he, C_he=data.C_he).subset(
        np.arange(10)
    )
    assert copies.n_measurements == 10 and copies.as_measurements() is copies
    with pytest.raises(ValueError, match="held_still_paired"):
        dataclasses.replace(data, held_still_paired="yes")


def test_noise_free_recovery_from_two_groups_and_two_moving_rows():
    """Two moving rows alone cannot determine X, Y, Z (12 equations); with the groups, exact."""
    data, truth = two_groups(n=2, seed=3)
    start = perturbed_start(truth, np.random.default_rng(4))
    est = refine(data, start, noise="B")
    assert _max_error(est, truth) < 1e-9
    assert est.diagnostics["rows"] == {"joint": 2, "held_still": 2 * M}
    # the joint rows alone are refused by the refiner and the identifiability check
    alone = dataclasses.replace(data, held_still_paired=False)
    with pytest.raises(ValueError, match="at least 3 joint measurements"):
        refine(alone, start)
    with pytest.raises(DegenerateMotionError, match="only 2 joint measurement"):
        check_motions(alone)
    check_motions(data, estimate=est)  # determined: nothing raised


def test_two_groups_and_five_rows_calibrate(tmp_path, capsys):
    data, truth = two_groups(n=5, seed=1)
    est = calibrate(data)
    assert _max_error(est, truth) < 1e-9
    # at noise: the error is that of the bound of all 45 rows (Mahalanobis, chi^2 with 18 dof;
    # 42.3 is its 0.999 quantile), and far below what the five joint rows alone give
    noisy, _ = two_groups(n=5, noise=B_ONLY, seed=1)
    est = calibrate(noisy)
    A, _, C = noisy.measurements()
    bound = cramer_rao_bound(A, C, truth, noise_model(B_ONLY))
    e = np.concatenate([log_se3(inverse_transform(T0) @ T) for T, T0 in zip(est.transforms, truth)])
    assert e @ np.linalg.solve(bound, e) < 42.3
    joint_only = calibrate(dataclasses.replace(noisy, held_still_paired=False))
    assert _max_error(est, truth) < 0.5 * _max_error(joint_only, truth)
    # the same file through the CLI
    path = tmp_path / "two_groups.csv"
    save(noisy, path)
    assert main(["calibrate", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert np.allclose(np.array(out["X"]), est.X, atol=1e-9)


def test_bound_with_held_still_rows_is_the_inverse_fisher_information_by_differences():
    """CRB and Laplace over all rows against the inverse of the log-likelihood's Hessian, by
    central second differences, with the rows of each group evaluated separately."""
    data, truth = two_groups(n=5, seed=5)
    sr, st = 2e-3, 5e-4
    w = np.repeat([1 / sr, 1 / st], 3)
    groups = [
        (data.A, data.B, data.C),
        (data.A_he, data.B_he, data.C_he),
        (data.A_fc, data.B_fc, data.C_fc),
    ]

    def nll(xi):
        Ts = np.stack(truth) @ exp_se3(xi.reshape(3, 6))
        return sum(
            0.5 * np.sum((tangent_residuals(A, B, C, *Ts, jacobian=False)[0] * w) ** 2)
            for A, B, C in groups
        )

    h, H = 1e-4, np.zeros((18, 18))
    E = np.eye(18) * h
    for i in range(18):
        for j in range(i, 18):
            H[i, j] = H[j, i] = (
                nll(E[i] + E[j]) - nll(E[i] - E[j]) - nll(E[j] - E[i]) + nll(-E[i] - E[j])
            ) / (4 * h * h)
    noise = NoiseModel(B=(sr, st))
    A, _, C = data.measurements()
    crb = cramer_rao_bound(A, C, truth, noise)
    assert np.allclose(np.linalg.inv(H), crb, rtol=1e-4, atol=1e-4 * np.abs(np.diag(crb)).min())
    lap = laplace_covariance(data, Estimate(*truth, method="truth"), noise)
    assert np.allclose(lap, crb, rtol=1e-12, atol=1e-12 * np.abs(crb).max())
    # the joint rows alone would have bounded nothing: five rows, a far larger bound
    joint = cramer_rao_bound(data.A, data.C, truth, noise)
    assert np.trace(joint) > 2 * np.trace(crb)
    precision, _ = predicted_precision(data, Estimate(*truth, method="truth"), noise)
    assert np.isclose(
        np.sum(np.square(precision["X"]["translation_mm"])),
        1e6 * np.trace(crb[3:6, 3:6]),
        rtol=1e-9,
    )


def test_posterior_likelihood_uses_every_row():
    data, truth = two_groups(n=5, noise=B_ONLY, seed=6)
    est = calibrate(data)
    model = PosteriorModel(data, est)
    assert model.n == data.n_measurements
    assert PosteriorModel(dataclasses.replace(data, held_still_paired=False), est).n == 5


def test_without_held_still_rows_the_results_are_today_s():
    """No paired held-still row: the refiner's path is the joint-only one, bit for bit."""
    data, truth = two_groups(n=12, noise=B_ONLY, seed=7)
    joint = CalibrationData(data.A, data.B, data.C)
    start = perturbed_start(truth, np.random.default_rng(8))
    a = refine(joint, start)
    b = refine(dataclasses.replace(data, held_still_paired=False), start)
    assert all(np.array_equal(x, y) for x, y in zip(a.transforms, b.transforms))
    assert a.diagnostics["nfev"] == b.diagnostics["nfev"]
    # weights for the joint rows: the held-still rows weigh one
    w = np.ones(data.n)
    c, d = refine(data, start, weights=w), refine(data, start)
    assert all(np.allclose(x, y, atol=1e-12) for x, y in zip(c.transforms, d.transforms))
    with pytest.raises(ValueError, match=r"12 \(joint rows\) or 52 \(all rows\)"):
        refine(data, start, weights=np.ones(7))


def test_npz_keeps_whether_held_still_rows_are_paired(tmp_path):
    data, _ = two_groups(n=5, seed=9)
    unpaired = dataclasses.replace(data, held_still_paired=False)
    save(unpaired, tmp_path / "u.npz")
    assert load(tmp_path / "u.npz").held_still_paired is False
    save(data, tmp_path / "p.npz")
    assert load(tmp_path / "p.npz").held_still_paired is True
    with pytest.raises(ValueError, match="save it as .npz"):
        save(unpaired, tmp_path / "u.csv")


def _planted_hand_eye_outlier(seed=6, row=7):
    """``two_groups`` with a gross error (about 15 deg, 70 mm) in hand-eye row ``row``'s B."""
    data, truth = two_groups(n=5, noise=B_ONLY, seed=seed)
    B_he = data.B_he.copy()
    B_he[row] = B_he[row] @ exp_se3(np.array([0.2, -0.1, 0.15, 0.05, 0.03, -0.04]))
    return dataclasses.replace(data, B_he=B_he), truth


@pytest.mark.parametrize("robust", ["huber", "cauchy", "consensus"])
def test_robust_losses_flag_and_drop_a_held_still_outlier(robust):
    """The robust stages weigh every row of ``measurements()`` alike: a planted outlier among
    the hand-eye rows is flagged (row 5 + 7 of the 45) and left out; the result is the plain ML
    fit of the data without that row (an independent fit)."""
    bad, truth = _planted_hand_eye_outlier()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the plain fit's degeneracy and consistency warnings
        est = calibrate(bad, robust=robust)
        plain = calibrate(bad)
    d = est.diagnostics
    assert d["inliers"].shape == (45,)
    assert np.flatnonzero(~d["inliers"]).tolist() == [5 + 7]
    assert d["robust"]["rows"]["joint"] == 5 and d["robust"]["rows"]["held_still"] == 40
    if robust != "consensus":
        assert d["robust"]["weights"][12] < 0.05 * np.median(d["robust"]["weights"])
    keep = np.arange(M) != 7
    clean = dataclasses.replace(
        bad, A_he=bad.A_he[keep], B_he=bad.B_he[keep], C_he=bad.C_he[keep], he_group=None
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = calibrate(clean)
    for a, b in zip(est.transforms, ref.transforms):
        assert np.abs(a - b).max() < 1e-7

    # the outlier drags the plain fit's translations by millimetres (2.6 mm measured), not the
    # robust one's (0.1 mm; B noise 0.5 mm per axis)
    def trans_error(e):
        return max(np.abs(a - b)[:3, 3].max() for a, b in zip(e.transforms, truth))

    assert trans_error(plain) > 1.5e-3 > 5e-4 > trans_error(est)
    assert d["consistency"]["rows"] == {"joint": 5, "held_still": 40, "n": 45}


def test_consistency_judges_every_row_the_fit_used(tmp_path, capsys):
    """At the truth, joint rows that fit and 40 held-still rows 5 cm off: inconsistent over the
    45 rows (judged over the 5 joint rows alone, as before, it passed); unpaired, the 5 joint
    rows are the measurements and are consistent. The CLI reports the residuals of all rows."""
    data, truth = two_groups(n=5, noise=B_ONLY, seed=1)
    shift = np.eye(4)
    shift[:3, 3] = [0.05, 0.0, 0.0]
    off = dataclasses.replace(data, B_he=data.B_he @ shift, B_fc=data.B_fc @ shift)
    at_truth = Estimate(*truth, method="truth")
    cons = check_consistency(off, at_truth)
    assert cons["rows"] == {"joint": 5, "held_still": 40, "n": 45}
    assert not cons["consistent"] and cons["median_translation_mm"] > 40
    joint = check_consistency(dataclasses.replace(off, held_still_paired=False), at_truth)
    assert joint["rows"]["n"] == 5 and joint["consistent"]
    assert joint["median_translation_mm"] < 5
    # the CLI's residual line and JSON: every row of the fit, the same figures as the record
    path = tmp_path / "two_groups.csv"
    save(data, path)
    assert main(["calibrate", str(path)]) == 0
    out = capsys.readouterr().out
    assert "(n = 45: 5 joint + 40 held-still)" in out
    assert main(["calibrate", str(path), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["residuals"]["n"] == 45 and res["residuals"]["rows"]["held_still"] == 40
    assert res["diagnostics"]["consistency"]["rows"]["n"] == 45
    # the joint-row objectives fit the joint rows only, and are judged on them
    fro = calibrate(load(path), objective="frobenius")
    assert fro.diagnostics["consistency"]["rows"] == {"joint": 5, "held_still": 0, "n": 5}
