"""``axbycz calibrate --crb``: the bound in the JSON output, and the noise options."""

import json

import numpy as np
import pytest

from relax.io import save
from studies.cli import main
from studies.simulate import B_ONLY, fixed_design, noise_model, noisy_data
from uncertainty.laplace import PARAMETER_NAMES, cramer_rao_bound, summarize_covariance


@pytest.fixture(scope="module")
def data_file(tmp_path_factory):
    sim = fixed_design(40, m=30, seed=0)
    path = tmp_path_factory.mktemp("crb") / "sim.npz"
    save(noisy_data(sim, B_ONLY, np.random.default_rng(0)), path)
    return path, sim


def test_json_carries_the_bound_for_the_given_noise(data_file, capsys):
    path, sim = data_file
    assert main(["calibrate", str(path), "--crb", "--json", "--noise-B", "0.2,0.5"]) == 0
    out = json.loads(capsys.readouterr().out)
    crb = np.array(out["crb"]["covariance"])
    assert crb.shape == (18, 18) and out["crb"]["parameters"] == list(PARAMETER_NAMES)
    assert np.allclose(out["crb"]["noise"]["B"], noise_model(B_ONLY).B)
    assert out["diagnostics"]["noise"]["estimated"] is False
    # evaluated at the estimate: within a few per cent of the bound at the truth
    A, _, C = sim.data.measurements()  # the joint rows and the hand-eye group's, as the refiner
    truth = cramer_rao_bound(A, C, sim.truth, noise_model(B_ONLY))
    assert np.allclose(crb, truth, rtol=0.05, atol=0.05 * np.abs(np.diag(truth)).min())
    s = summarize_covariance(crb)
    for k in "XYZ":
        part = out["crb"]["summary"][k]
        assert np.isclose(part["rotation_sq_rad2"], s[k]["rotation_sq"])
        assert np.isclose(part["translation_rms_mm"], 1e3 * np.sqrt(s[k]["translation_sq"]))


def test_bound_with_estimated_scales_and_human_output(data_file, capsys):
    path, _ = data_file
    assert main(["calibrate", str(path), "--crb", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["diagnostics"]["noise"]["estimated"] is True
    assert np.allclose(out["crb"]["noise"]["B"], out["diagnostics"]["noise"]["B"])
    assert main(["calibrate", str(path), "--crb"]) == 0
    assert "Cramér-Rao bound (RMS): X" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--noise-B", "0.2"], "--noise-B"),
        (["--noise-A", "0.1,0.1"], "--noise-B"),
    ],
)
def test_bad_noise_options(data_file, capsys, argv, message):
    path, _ = data_file
    assert main(["calibrate", str(path), *argv]) == 2
    assert message in capsys.readouterr().err
