"""``axbycz calibrate FILE --certify se3``: the whole-estimate certificate in the output."""

import dataclasses
import json

import numpy as np
import pytest
from scipy.stats import chi2

from relax.contracts import SE3CertificateRecord, conformance_errors
from relax.io import save
from relax.sdp.se3_relax import WEIGHT_REFERENCE
from studies.cli import main
from studies.simulate import TABLE2, simulate


@pytest.fixture(scope="module")
def data_file(tmp_path_factory):
    sim = simulate(40, 30, TABLE2, np.random.default_rng(5))
    path = tmp_path_factory.mktemp("certify") / "sim.npz"
    # The SE(3) certificate's surrogate is over the joint rows: so is the ML fit compared with it
    # (the hand-eye rows for the initializer only, recorded in the file).
    save(dataclasses.replace(sim.data, held_still_paired=False), path)
    return path, sim


def test_json_carries_a_tight_certificate_next_to_the_estimate(data_file, capsys):
    path, sim = data_file
    assert main(["calibrate", str(path), "--certify", "se3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    cert = out["diagnostics"]["certificate"]["se3"]
    assert conformance_errors(cert, SE3CertificateRecord) == []
    assert cert["tight"] and cert["relative_gap"] <= 1e-6
    assert cert["bound"] <= cert["cost"] + cert["rounding"]
    # The ML estimate and the surrogate's optimum share the basin: a small distance.
    assert cert["distance_deg"] < 0.05 and cert["distance_mm"] < 0.5
    X = np.array(out["X"])
    assert np.abs(X[:3, 3] - sim.truth[0][:3, 3]).max() < 5e-3


def test_human_output_names_the_verdict(data_file, capsys):
    path, _ = data_file
    assert main(["calibrate", str(path), "--certify", "se3"]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line.startswith("SE(3) certificate (redundant constraints, dual check): tight")


@pytest.mark.parametrize("argv", [["--no-refine"], ["--objective", "frobenius"]])
def test_certify_needs_the_ml_refiner(data_file, capsys, argv):
    path, _ = data_file
    assert main(["calibrate", str(path), "--certify", "se3", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("axbycz: error: --certify se3 needs") and argv[-1] in err


def _certify(path, capsys, *argv):
    """``calibrate PATH --certify se3 --json``: (exit status, the certificate record or None)."""
    rc = main(["calibrate", str(path), "--certify", "se3", "--json", *argv])
    out = capsys.readouterr().out
    return rc, (json.loads(out)["diagnostics"]["certificate"]["se3"] if rc == 0 else None)


def _saved(tmp_path, name, data):
    path = tmp_path / f"{name}.npz"
    save(data, path)
    return path


def test_noise_free_data_certify_with_the_default_noise_estimate(tmp_path, capsys):
    """The refiner estimates B's noise at its floor (1e-12): the weights are normalised.

    Before, the weights grew as 1e12, the surrogate's scale reached 1e27 and the bound -8e18:
    not tight. Exact data: the truth, cost zero, is the global optimum.
    """
    sim = simulate(40, 30, TABLE2.scaled(0.0), np.random.default_rng(0))
    rc, cert = _certify(_saved(tmp_path, "exact", sim.data), capsys)
    assert rc == 0 and conformance_errors(cert, SE3CertificateRecord) == []
    assert cert["tight"] and cert["reason"] is None and cert["estimate_in_basin"]
    # the refiner's floor 1e-12 for both scales: weights 1e12, normalised to WEIGHT_REFERENCE
    assert cert["cost_scale"] < 1e6
    assert cert["weight_scale"] == pytest.approx(1e12 / WEIGHT_REFERENCE, rel=1e-9)
    assert 0.0 <= cert["cost"] <= cert["rounding"] and cert["gap"] <= cert["rounding"]
    assert cert["distance_deg"] < 1e-6 and cert["distance_mm"] < 1e-6


@pytest.mark.parametrize(
    "n,hand_eye,scale,seed,tight",
    [
        (3, 0, 1.0, 0, True),  # 18 equations, 18 unknowns: an exact fit, cost 0 is global
        (4, 0, 1.0, 0, False),  # formerly "Singular matrix" (exit 2): no multipliers found
        (4, 0, 10.0, 2, False),  # likewise at 10x (formerly singular or diverging)
        (3, 30, 1.0, 0, True),  # the 30 hand-eye rows enter the ML fit and the surrogate
        (4, 30, 1.0, 0, True),
        (4, 30, 10.0, 2, True),
    ],
)
def test_certify_below_five_measurements_answers_with_a_reason(
    tmp_path, capsys, n, hand_eye, scale, seed, tight
):
    sim = simulate(n, hand_eye, TABLE2.scaled(scale), np.random.default_rng(seed))
    rc, cert = _certify(_saved(tmp_path, f"n{n}", sim.data), capsys, "--accept-inconsistent")
    assert rc == 0, "calibrate succeeds, so must --certify"
    assert conformance_errors(cert, SE3CertificateRecord) == []
    assert cert["polish_converged"] and np.isfinite(cert["cost"])
    assert cert["tight"] is tight and (cert["reason"] is None) is tight
    # The polished point stays by the estimate (the undamped polish went 9.5e9 mm away).
    assert cert["distance_deg"] < 1.0 and cert["distance_mm"] < 20.0
    assert cert["bound"] <= cert["cost"] + cert["rounding"]
    if tight:
        assert cert["estimate_in_basin"]
    else:
        floored = "refiner's floor" in cert["reason"]
        assert floored == (cert["degenerate_weights"] is not None)
        assert floored or "no multipliers found" in cert["reason"]
    path = tmp_path / f"n{n}.npz"
    assert main(["calibrate", str(path), "--certify", "se3", "--accept-inconsistent"]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert ("NOT certified: " in line) is not tight


def test_tight_is_not_the_estimate_in_basin_with_outliers(tmp_path, capsys):
    """20 % gross outliers, no --robust: the polished point is certified 21 deg from the ML
    estimate, beyond the estimate's own 95 % region (checked with uncertainty.laplace)."""
    from relax.data import CalibrationData
    from relax.estimate import Estimate
    from relax.se3 import exp_se3
    from uncertainty.laplace import laplace_covariance

    rng = np.random.default_rng(0)
    d = simulate(40, 30, TABLE2, rng).data
    idx = rng.choice(d.n, 8, replace=False)
    B = d.B.copy()
    xi = np.c_[rng.normal(size=(8, 3)) * np.deg2rad(60), rng.normal(size=(8, 3)) * 0.2]
    B[idx] = B[idx] @ exp_se3(xi)
    data = CalibrationData(d.A, B, d.C)
    path = _saved(tmp_path, "outliers", data)
    argv = ["calibrate", str(path), "--certify", "se3", "--accept-inconsistent"]
    assert main([*argv, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    cert = out["diagnostics"]["certificate"]["se3"]
    assert cert["tight"] and not cert["estimate_in_basin"] and cert["distance_deg"] > 5.0
    # Independently: for the pose k that is distance_deg away, xi^T S_kk^-1 xi >= |xi|^2 /
    # lambda_max(S_kk) >= distance^2 / max_k lambda_max(S_kk), S the estimate's Laplace covariance.
    est = Estimate(*(np.array(out[k]) for k in "XYZ"), method="ml", diagnostics=out["diagnostics"])
    cov = laplace_covariance(data, est)
    worst = max(np.linalg.eigvalsh(cov[6 * k : 6 * k + 3, 6 * k : 6 * k + 3])[-1] for k in range(3))
    assert np.deg2rad(cert["distance_deg"]) ** 2 / worst > chi2.ppf(0.95, 3)
    assert main(argv) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert ": tight, " in line and "the estimate is NOT in its basin" in line


def test_in_basin_at_the_paper_noise(data_file, capsys):
    path, _ = data_file
    rc, cert = _certify(path, capsys)
    assert rc == 0 and cert["tight"] and cert["estimate_in_basin"]
    assert 0.0 <= cert["basin_mahalanobis"] < cert["basin_threshold"]


@pytest.mark.parametrize("scale", [0.1, 0.01, 0.001])
def test_gap_is_relative_to_the_cost_and_the_rounding_apart(tmp_path, capsys, scale):
    """At low noise the former floor of the denominator was 68x to 7e5x the cost."""
    sim = simulate(30, 30, TABLE2.scaled(scale), np.random.default_rng(7))
    rc, c = _certify(_saved(tmp_path, "low", sim.data), capsys)
    assert rc == 0
    assert c["gap"] == pytest.approx(c["cost"] - c["bound"], rel=0, abs=1e-300)
    assert c["relative_gap"] == pytest.approx((c["cost"] - c["bound"]) / c["cost"], rel=1e-12)
    assert c["rounding_relative"] == pytest.approx(c["rounding"] / c["cost"], rel=1e-12)
    assert c["tight"] == (c["gap"] <= 1e-6 * c["cost"] + c["rounding"])
