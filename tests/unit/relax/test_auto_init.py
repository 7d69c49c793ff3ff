"""``init="auto"``: chosen from the registry's declared requirements and ranks, visibly."""

import warnings

import numpy as np
import pytest

import relax
from relax import (
    CalibrationData,
    DegenerateMotionError,
    Initializer,
    InitializerFallbackWarning,
    Requirements,
    calibrate,
)
from relax.contracts import CalibrateDiagnostics, UnrefinedDiagnostics, conformance_errors
from relax.registry import auto_plan
from studies.simulate import B_ONLY, simulate


@pytest.fixture(scope="module")
def joint_only():
    return simulate(30, 0, B_ONLY, rng=11)


@pytest.fixture(scope="module")
def with_hand_eye():
    return simulate(30, 15, B_ONLY, rng=12)


def _same(a, b):
    return max(np.abs(x - y).max() for x, y in zip(a.transforms, b.transforms))


def test_joint_only_data_get_the_certified_sdp_and_its_optimum(joint_only):
    with warnings.catch_warnings():
        warnings.simplefilter("error", InitializerFallbackWarning)  # the rule, not a fallback
        auto = calibrate(joint_only.data)
    named = calibrate(joint_only.data, init="sdp")
    assert _same(auto, named) == 0.0 and auto.method == named.method == "sdp+ml"
    choice = auto.diagnostics["init_choice"]
    assert choice["requested"] == "auto" and choice["used"] == "sdp" and choice["failed"] == []
    assert [s["name"] for s in choice["skipped"]] == ["dq"]
    assert "'dq' needs a hand-eye group" in choice["reason"]
    assert auto.diagnostics["init"]["certified"]
    assert conformance_errors(auto.diagnostics, CalibrateDiagnostics) == []
    assert named.diagnostics["init_choice"]["reason"] == "named by the caller"


def test_a_hand_eye_group_gives_dq(with_hand_eye):
    auto = calibrate(with_hand_eye.data, refine=False)
    assert _same(auto, calibrate(with_hand_eye.data, init="dq", refine=False)) == 0.0
    choice = auto.diagnostics["init_choice"]
    assert choice["used"] == "dq" and choice["reason"] == "the data have a hand-eye group"
    assert conformance_errors(auto.diagnostics, UnrefinedDiagnostics) == []


def test_options_a_candidate_does_not_take_are_recorded_not_fatal(joint_only, with_hand_eye):
    est = calibrate(joint_only.data, refine=False, init_options={"hand_eye": "park"})
    assert est.diagnostics["init_choice"]["options_ignored"] == ["hand_eye"]
    park = calibrate(with_hand_eye.data, refine=False, init_options={"hand_eye": "park"})
    named = calibrate(
        with_hand_eye.data, init="dq", refine=False, init_options={"hand_eye": "park"}
    )
    assert _same(park, named) == 0.0 and park.diagnostics["init_choice"]["options_ignored"] == []


def _truth_of(data, truth=None):
    return relax.Estimate(*truth, method="oracle")


def _broken(data):
    raise DegenerateMotionError("this method cannot solve these motions")


@pytest.fixture
def plugins():
    """Two plug-ins ranked before dq: one needing a C-fixed group, one that always fails."""
    specs = [
        Initializer("c-oracle", _truth_of, "truth", "a test", Requirements(held_still=("C",)), -2),
        Initializer("broken", _broken, "fails", "a test", Requirements(min_measurements=3), -1),
    ]
    for s in specs:
        relax.register_initializer(s)
    yield specs
    for s in specs:
        relax.registry._REGISTRY.pop(s.name)


def test_the_rule_reads_requirements_and_ranks_and_falls_back_visibly(plugins, with_hand_eye):
    d = with_hand_eye.data
    eligible, skipped = auto_plan(d)
    assert [s.name for s in eligible][:3] == ["broken", "dq", "sdp"]
    assert skipped[0]["name"] == "c-oracle" and "C-fixed group" in skipped[0]["reason"]
    with pytest.warns(
        InitializerFallbackWarning, match="used 'dq' because .*'broken' failed: this method"
    ):
        est = calibrate(d, refine=False)
    choice = est.diagnostics["init_choice"]
    assert choice["used"] == "dq" and choice["failed"] == [
        {"name": "broken", "reason": "this method cannot solve these motions"}
    ]
    assert _same(est, calibrate(d, init="dq", refine=False)) == 0.0
    # With a C-fixed group the plug-in ranked first is eligible, and runs (with its option).
    withC = CalibrationData(d.A, d.B, d.C, A_fc=d.A_he, B_fc=d.B_he, C_fc=d.C_he)
    est = calibrate(withC, refine=False, init_options={"truth": with_hand_eye.truth})
    assert est.method == "oracle" and est.diagnostics["init_choice"]["used"] == "c-oracle"


def test_below_every_minimum_says_which_and_how_many(joint_only):
    few = joint_only.data.subset([0, 1])
    with pytest.raises(DegenerateMotionError) as err:
        calibrate(few)
    msg = str(err.value)
    assert "'sdp' needs at least 3 joint measurements, and this data set has 2" in msg
    assert "'kron' needs at least 10" in msg and "'dq' needs a hand-eye group" in msg


def test_a_named_initializer_below_its_minimum_still_says_so(joint_only):
    with pytest.raises(
        DegenerateMotionError, match="at least 10 joint measurements for init 'kron'"
    ):
        calibrate(joint_only.data.subset(np.arange(9)), init="kron")
