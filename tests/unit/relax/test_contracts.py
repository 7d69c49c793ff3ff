"""The diagnostics contract (relax.contracts), NoiseModel's serialisation and the JSON encoder."""

import json
import math
import warnings

import numpy as np
import pytest

from relax import Estimate, calibrate, refine
from relax.contracts import (
    CalibrateDiagnostics,
    CertificateDiagnostics,
    FarStartRecord,
    NoiseRecord,
    RefineDiagnostics,
    UnrefinedDiagnostics,
    conformance_errors,
    inlier_flags,
    noise_model,
)
from relax.jsonio import dumps, nan_to_none, to_jsonable
from relax.noise import NoiseModel
from relax.se3 import exp_se3
from studies.simulate import TABLE2, simulate

GIVEN = NoiseModel(B=(0.005, 0.0005), A=(0.002, 0.0002))


@pytest.fixture(scope="module")
def sim():
    return simulate(40, 10, TABLE2, rng=0)


def _calibrate(data, **options):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the contract, not the data's verdicts, is under test
        return calibrate(data, **options)


MODES = {
    "default": {},
    "noise given": {"noise": GIVEN},
    "frobenius": {"objective": "frobenius"},
    "two-stage": {"objective": "two-stage"},
    "huber": {"robust": "huber"},
    "consensus+huber": {"robust": "consensus+huber"},
    "init sdp": {"init": "sdp"},
}


@pytest.mark.parametrize("mode", MODES)
def test_calibrate_diagnostics_conform(sim, mode):
    est = _calibrate(sim.data, **MODES[mode])
    assert conformance_errors(est.diagnostics, CalibrateDiagnostics) == []
    optional = {
        "noise": mode not in ("frobenius", "two-stage"),
        "robust": "huber" in mode,
        "length_scale": mode == "frobenius",
        "inliers": "huber" in mode,
    }
    for key, present in optional.items():
        assert (key in est.diagnostics) == present, key


@pytest.mark.parametrize("init", ["sdp", "sdp-xy"])
def test_sdp_initializer_diagnostics_conform(sim, init):
    est = _calibrate(sim.data, init=init)
    assert conformance_errors(est.diagnostics["init"], CertificateDiagnostics) == []


def test_unrefined_and_hand_eye_free_diagnostics_conform(sim):
    unrefined = _calibrate(sim.data, refine=False)
    assert conformance_errors(unrefined.diagnostics, UnrefinedDiagnostics) == []
    no_hand_eye = simulate(40, 0, TABLE2, rng=1).data
    est = _calibrate(no_hand_eye, init="kron")
    assert conformance_errors(est.diagnostics, CalibrateDiagnostics) == []


def test_far_start_diagnostics_conform(sim):
    X, Y, Z = sim.truth
    far = Estimate(X @ exp_se3(np.r_[0.0, 0.0, 2.5, 0.0, 0.0, 0.0]), Y, Z, method="far")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est = refine(sim.data, far)
    assert conformance_errors(est.diagnostics, RefineDiagnostics) == []
    assert conformance_errors(est.diagnostics["far_start"], FarStartRecord) == []


def test_conformance_errors_name_the_path_and_the_types():
    record = {"B": [1.0, 2.0], "A": None, "C": "x", "estimated": 1, "units": "rad, m"}
    errors = conformance_errors(record, NoiseRecord)
    assert "Expected `diagnostics['C']` to be of type list, got str" in errors
    assert "Expected `diagnostics['estimated']` to be of type bool, got int" in errors
    assert any("'B_rotation_deg'" in e and "it has not" in e for e in errors)
    assert conformance_errors({"B": [1.0, "a"]}, dict[str, list[float]]) == [
        "Expected `diagnostics['B'][1]` to be of type float, got str"
    ]


def test_noise_model_round_trips_through_its_dict():
    for model in (GIVEN, NoiseModel(B=(0.01, 0.001)), NoiseModel(B=(0.01, 0.001), C=(0.003, 0.0))):
        record = model.to_dict()
        assert json.loads(json.dumps(record)) == record
        assert NoiseModel.from_dict(record) == model
    assert GIVEN.to_dict() == {"B": [0.005, 0.0005], "A": [0.002, 0.0002], "C": None}
    with pytest.raises(ValueError, match="`record` to have the key 'B'"):
        NoiseModel.from_dict({"A": [0.1, 0.1]})
    with pytest.raises(ValueError, match="noise.B"):
        NoiseModel.from_dict({"B": [0.0, 0.1]})


def test_accessors_read_the_refiners_noise_and_the_inliers(sim):
    est = _calibrate(sim.data, noise=GIVEN)
    assert noise_model(est) == GIVEN
    assert noise_model(_calibrate(sim.data, objective="frobenius")) is None
    assert inlier_flags(est, sim.data.n).tolist() == [True] * sim.data.n
    robust = _calibrate(sim.data, robust="huber")
    assert np.array_equal(inlier_flags(robust, sim.data.n), robust.diagnostics["inliers"])


def test_to_jsonable_and_the_encoder():
    value = {
        1: (np.float64(0.5), np.int64(2), np.bool_(True)),
        "a": np.eye(2),
        "f": math.inf,
        "n": np.float64("nan"),
    }
    assert to_jsonable(value) == {
        "1": [0.5, 2, True],
        "a": [[1.0, 0.0], [0.0, 1.0]],
        "f": "inf",
        "n": "nan",
    }
    assert to_jsonable([math.nan, -math.inf], nan_to_none) == [None, -math.inf]
    assert dumps({"a": np.arange(2), "b": np.bool_(False), "c": NoiseModel}) == (
        '{"a": [0, 1], "b": false, "c": "<class \'relax.noise.NoiseModel\'>"}'
    )
