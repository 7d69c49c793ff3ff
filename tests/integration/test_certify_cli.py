"""``axbycz calibrate FILE --certify se3``: the whole-estimate certificate in the output."""

import dataclasses
import json

import numpy as np
import pytest

from relax.contracts import SE3CertificateRecord, conformance_errors
from relax.io import save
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
