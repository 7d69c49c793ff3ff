"""Identifiability and degeneracy diagnostics, and the consistency check of calibrate()."""

import dataclasses
import functools
import re
import warnings

import numpy as np
import pytest

from relax import CalibrationData, DegenerateMotionError, calibrate
from relax.diagnostics import (
    analyze_motions,
    check_consistency,
    check_magnitudes,
    check_motions,
    linearised,
    motion_spread,
)
from relax.errors import DegeneracyWarning, InconsistentDataWarning
from relax.noise import NoiseModel
from relax.residuals import predict_B
from relax.se3 import exp_se3, make_transform
from studies.simulate import PAPER_TRUTH, TABLE2, perturb, simulate

X, Y, Z = PAPER_TRUTH
AXIS = np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])


def about_axis(k, n, rng, spread=0.0):
    """Rotations (n, 3, 3) about axis k, optionally with off-axis parts of ``spread`` rad RMS."""
    w = rng.uniform(-2.0, 2.0, n)[:, None] * k + spread * rng.normal(size=(n, 3)) / np.sqrt(3)
    return exp_se3(np.concatenate([w, np.zeros((n, 3))], axis=1))[:, :3, :3]


def build(A, C, rng, noise=None, m=20, paired=False):
    """Data for given A, C and a well-spread hand-eye group, noise-free unless ``noise`` (Noise).

    The group's rows are measurements only when ``paired``; by default they serve the initializers
    alone, so that the joint motions decide what is determined.
    """
    A_he = np.repeat(exp_se3(rng.normal(size=(1, 6))), m, axis=0)
    C_he = exp_se3(rng.normal(size=(m, 6)))
    B, B_he = predict_B(A, C, X, Y, Z), predict_B(A_he, C_he, X, Y, Z)
    if noise is not None:
        A, B, C = (
            perturb(T, lv, noise.distribution, rng)
            for T, lv in ((A, noise.A), (B, noise.B), (C, noise.C))
        )
    return CalibrationData(A, B, C, A_he, B_he, C_he, held_still_paired=paired)


def random_poses(n, rng):
    return exp_se3(rng.normal(size=(n, 6)))


def axis_of(message):
    """The first '(a, b, c)' triple in a message."""
    inner = (
        message.split("(", 2)[2].split(")")[0]
        if message.count("(") > 1
        else message.split("(")[1].split(")")[0]
    )
    return np.array([float(v) for v in inner.split(",")])


def test_spread_of_single_axis_rotations():
    rng = np.random.default_rng(0)
    R = about_axis(AXIS, 30, rng)
    sp = motion_spread(make_transform(R, rng.normal(size=(30, 3))))
    assert sp.rotation_deg[0] > 30 and sp.rotation_deg[1] < 1e-10
    assert abs(abs(sp.axes[0] @ AXIS) - 1) < 1e-12
    # the relative rotations' axis is in the flange frame: a fixed base rotation does not move it
    G = exp_se3(np.r_[1.0, -0.5, 0.3, 0, 0, 0])[:3, :3]
    sp2 = motion_spread(make_transform(G @ R, np.zeros(3)))
    assert abs(abs(sp2.axes[0] @ AXIS) - 1) < 1e-12


@pytest.mark.parametrize("noisy", [False, True])
def test_operation_robot_single_axis_names_z_translation(noisy):
    rng = np.random.default_rng(1)
    n = 30
    C = make_transform(about_axis(AXIS, n, rng), rng.normal(size=(n, 3)))
    data = build(random_poses(n, rng), C, rng, TABLE2 if noisy else None)
    rep = analyze_motions(data)
    errs = rep.errors()
    assert len(errs) == 1 and errs[0].what == "Z.translation"
    msg = errs[0].message
    assert (
        "operation robot's rotations (C) share one axis" in msg
        and "Z's translation along it is not determined" in msg
    )
    assert abs(abs(axis_of(msg) @ AXIS) - 1) < (0.02 if noisy else 1e-3)
    with pytest.raises(DegenerateMotionError, match="Z's translation along it is not determined"):
        calibrate(data)


def test_the_reported_direction_is_truly_unobservable():
    """Independent check of the diagnosis: moving t_Z along the axis (t_Y to match) changes no B."""
    rng = np.random.default_rng(2)
    n = 25
    A = random_poses(n, rng)
    C = make_transform(about_axis(AXIS, n, rng), rng.normal(size=(n, 3)))
    s = 0.37
    Z2 = Z.copy()
    Z2[:3, 3] += s * AXIS
    Y2 = Y.copy()
    Y2[:3, 3] -= s * Y[:3, :3] @ C[0, :3, :3] @ AXIS
    assert np.allclose(predict_B(A, C, X, Y, Z), predict_B(A, C, X, Y2, Z2), atol=1e-12)
    # and the linearised problem's null direction is that one
    lin = linearised(CalibrationData(A, predict_B(A, C, X, Y, Z), C), (X, Y, Z))
    assert lin.null_space.shape[0] == 1
    v = lin.null_space[0]
    dz = Z[:3, :3] @ v[15:18]  # Z's translation change in {F2}
    dy = Y[:3, :3] @ v[9:12]
    assert abs(abs(dz @ AXIS) / np.linalg.norm(dz) - 1) < 1e-8
    assert np.allclose(dy, -Y[:3, :3] @ C[0, :3, :3] @ dz, atol=1e-8)
    assert np.allclose(v[[0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 13, 14]], 0, atol=1e-8)


def test_navigation_robot_single_axis_names_x_translation():
    rng = np.random.default_rng(3)
    n = 30
    A = make_transform(about_axis(AXIS, n, rng), rng.normal(size=(n, 3)))
    data = build(A, random_poses(n, rng), rng)
    errs = analyze_motions(data).errors()
    assert [f.what for f in errs] == ["X.translation"]
    assert (
        "X's translation along it is not determined" in errs[0].message
        and "{F1}" in errs[0].message
    )
    with pytest.raises(DegenerateMotionError, match="navigation robot's rotations"):
        calibrate(data)


@pytest.mark.parametrize("robot", ["A", "C"])
def test_pure_translations(robot):
    rng = np.random.default_rng(4)
    n = 30
    still = make_transform(
        np.broadcast_to(exp_se3(np.r_[0.4, 0.2, -1.0, 0, 0, 0])[:3, :3], (n, 3, 3)),
        rng.normal(size=(n, 3)),
    )
    A, C = (still, random_poses(n, rng)) if robot == "A" else (random_poses(n, rng), still)
    data = build(A, C, rng)
    unknown = "X" if robot == "A" else "Z"
    errs = analyze_motions(data).errors()
    assert len(errs) == 1 and "does not rotate" in errs[0].message
    assert f"{unknown}'s translation is not determined" in errs[0].message
    with pytest.raises(DegenerateMotionError, match="does not rotate"):
        calibrate(data)
    # the linearised problem agrees: exactly the three directions of that translation are lost
    # (with Y's)
    lin = linearised(data, (X, Y, Z))
    assert lin.null_space.shape[0] == 3
    assert f"{unknown}'s translation (every direction)" in lin.findings[0].message


def test_well_spread_motions_give_no_finding_and_a_small_condition_number():
    sim = simulate(40, 30, rng=0)
    rep = analyze_motions(sim.data)
    assert rep.findings == []
    est = calibrate(sim.data)
    ident = est.diagnostics["identifiability"]
    assert ident["null_space_dim"] == 0 and ident["condition"] < 10 and ident["findings"] == []


def test_nearly_single_axis_warns_and_still_solves():
    """1.5 deg RMS off the axis: determined, but poorly along it.

    The warning names the direction and its predicted standard deviation, and that prediction
    covers the actual error.
    """
    rng = np.random.default_rng(5)
    n = 60
    C = make_transform(about_axis(AXIS, n, rng, spread=np.radians(1.5)), rng.normal(size=(n, 3)))
    data = build(random_poses(n, rng), C, rng, TABLE2.scaled(0.2))
    assert [f.level for f in analyze_motions(data).findings] == [
        "note"
    ]  # the spread alone only notes it
    with pytest.warns(DegeneracyWarning) as caught:
        est = calibrate(data)
    messages = [str(w.message) for w in caught]
    # Z's translation along the axis, and Y's (which absorbs it) along R_Y R_C0 k
    assert any(
        re.match(r"Z's translation along \(0.3\d*, 0.5\d*, 0.8\d*\) in \{F2\} is poorly", m)
        for m in messages
    )
    assert any(m.startswith("Y's translation along") for m in messages)
    sd = est.diagnostics["identifiability"]["predicted_sd"]["Z"]
    axis = sd["translation_axes"][0]
    assert abs(abs(axis @ AXIS) - 1) < 0.01
    assert sd["translation_mm"][0] > 10 * sd["translation_mm"][2]
    err = 1e3 * np.abs((est.Z[:3, 3] - Z[:3, 3]) @ axis)
    assert err < 4 * sd["translation_mm"][0]


def test_hand_eye_group_on_one_axis_is_an_error_only_for_its_solvers():
    rng = np.random.default_rng(6)
    m, n = 20, 30
    A_he = np.repeat(random_poses(1, rng), m, axis=0)
    C_he = make_transform(about_axis(AXIS, m, rng), rng.normal(size=(m, 3)))
    A, C = random_poses(n, rng), random_poses(n, rng)
    data = CalibrationData(
        A, predict_B(A, C, X, Y, Z), C, A_he, predict_B(A_he, C_he, X, Y, Z), C_he
    )
    with pytest.raises(DegenerateMotionError, match="hand-eye"):
        check_motions(data, motion_groups=("A",))
    check_motions(data, motion_groups=())  # a solver that ignores the group can proceed
    with pytest.raises(DegenerateMotionError, match="hand-eye step"):
        calibrate(data, init="dq")


def test_too_few_measurements():
    sim = simulate(2, 10, rng=0)
    unpaired = dataclasses.replace(sim.data, held_still_paired=False)
    with pytest.raises(DegenerateMotionError, match="only 2 joint measurement.*at least 3"):
        check_motions(unpaired)
    # the hand-eye group's 10 rows, paired, are measurements too
    assert not [f for f in analyze_motions(sim.data).errors() if f.what == "count"]


def test_paired_held_still_rows_determine_what_the_joint_motions_leave_open():
    """The operation robot rotating about one axis leaves Z's translation along it undetermined
    by the joint rows; the hand-eye group's rows (C moving freely), paired, determine it."""
    rng = np.random.default_rng(1)
    n = 30
    C = make_transform(about_axis(AXIS, n, rng), rng.normal(size=(n, 3)))
    data = build(random_poses(n, rng), C, rng, paired=True)
    assert analyze_motions(data).errors() == []
    est = calibrate(data)
    assert max(np.abs(a - b).max() for a, b in zip(est.transforms, (X, Y, Z))) < 1e-9
    with pytest.raises(DegenerateMotionError, match="Z's translation"):
        calibrate(dataclasses.replace(data, held_still_paired=False))


def test_consistency_flags_shuffled_rows(paper_sim):
    sim = paper_sim(60, 30, 1)
    ok = calibrate(sim.data)
    assert ok.diagnostics["consistency"]["consistent"]
    d = sim.data
    bad = CalibrationData(
        d.A, d.B[np.random.default_rng(0).permutation(60)], d.C, d.A_he, d.B_he, d.C_he
    )
    with pytest.warns(InconsistentDataWarning, match="no X, Y, Z fits"):
        est = calibrate(bad)
    c = est.diagnostics["consistency"]
    assert not c["consistent"] and c["median_rotation_deg"] > 10
    with pytest.warns(InconsistentDataWarning):
        rob = calibrate(bad, robust="consensus+huber")
    assert not rob.diagnostics["consistency"]["consistent"]


def test_consistency_against_a_given_noise_model():
    """Table 2 noise is uniform: per-axis standard deviations are half-widths over sqrt(3)."""
    sim = simulate(80, 30, rng=2)
    sd = lambda lv: (lv[0] / np.sqrt(3), lv[1] / np.sqrt(3))  # noqa: E731
    right = NoiseModel(B=sd(TABLE2.B), A=sd(TABLE2.A), C=sd(TABLE2.C))
    est = calibrate(sim.data)
    c = check_consistency(sim.data, est, noise=right)
    assert c["consistent"] and 0.7 < c["median_whitened"] / 2.3126 < 1.4
    # claiming ten times less noise than there is must be caught
    wrong = NoiseModel(
        B=tuple(v / 10 for v in right.B),
        A=tuple(v / 10 for v in right.A),
        C=tuple(v / 10 for v in right.C),
    )
    assert not check_consistency(sim.data, est, noise=wrong)["consistent"]


def test_huge_translations_are_refused():
    sim = simulate(5, 5, rng=0)
    A = sim.data.A.copy()
    A[2, 0, 3] = 1e300
    with pytest.raises(ValueError, match="`A` translations"):
        check_magnitudes(CalibrationData(A, sim.data.B, sim.data.C))
    check_magnitudes(sim.data)


def test_no_warning_on_well_spread_data():
    sim = simulate(30, 30, rng=3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        calibrate(sim.data)


# --- one verdict (relax.quality), the closed form behind check's speed ----------------------------


@functools.cache
def _planted(kind, seed=3):
    """Data sets as users have them: clean, noisier, in millimetres, robots exchanged, 30 %
    outliers, held-still groups with two joint rows."""
    from relax.se3 import inverse_transform

    if kind == "held-still-only":
        return simulate(2, 30, rng=seed).data
    noise = TABLE2.scaled(6.0) if kind == "noisy" else TABLE2
    d = simulate(40, 0, noise=noise, rng=seed).data
    if kind == "wrong-unit":

        def mm(T):
            T = T.copy()
            T[:, :3, 3] *= 1e3
            return T

        return CalibrationData(mm(d.A), mm(d.B), mm(d.C))
    if kind == "exchanged":  # robot 1 read as robot 2 and the tracker pose inverted with it
        return CalibrationData(d.C, inverse_transform(d.B), d.A)
    if kind == "inverted-B":
        return CalibrationData(d.A, inverse_transform(d.B), d.C)
    if kind == "outliers":
        B = d.B.copy()
        rows = np.random.default_rng(seed).choice(d.n, 12, replace=False)
        B[rows] = B[np.roll(rows, 1)]  # 12 of 40 tracker poses paired with the wrong robot poses
        return CalibrationData(d.A, B, d.C)
    return d


@functools.cache
def _checked(kind):
    """``check_data`` of a planted set, once a session (several tests read one report)."""
    from relax.quality import check_data

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return check_data(_planted(kind), "auto")


def _calibrate_verdict(data, **options):
    """What `calibrate` decides, by the same function: its verdict, or undetermined."""
    from relax.quality import estimate_findings, judge

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            est = calibrate(data, **options)
        except DegenerateMotionError as exc:
            return judge(error=exc)
    return judge(estimate_findings(data, est), est)


@pytest.mark.parametrize(
    "kind, expected",
    [
        ("clean", "ok"),
        ("noisy", None),
        ("wrong-unit", "inconsistent"),
        ("exchanged", None),
        ("inverted-B", "inconsistent"),
        ("outliers", "inconsistent"),
        ("held-still-only", "undetermined"),
    ],
)
def test_check_and_calibrate_give_one_verdict(kind, expected):
    """`check` never says ok where `calibrate` refuses: both judge calibrate's own fit."""
    from relax.quality import EXIT_CODES

    rep, cal = _checked(kind), _calibrate_verdict(_planted(kind))
    assert EXIT_CODES[rep.verdict.verdict] == EXIT_CODES[cal.verdict] == cal.exit_code
    if cal.refused:
        assert rep.verdict.verdict == cal.verdict
    else:  # check's own findings (conventions, outliers) can add warnings, never remove any
        assert VERDICT_RANK[rep.verdict.verdict] >= VERDICT_RANK[cal.verdict]
    if expected is not None:
        assert rep.verdict.verdict == expected, rep.verdict


VERDICT_RANK = {"ok": 0, "warning": 1, "inconsistent": 2, "undetermined": 3}


def test_check_explains_what_it_finds_once_and_names_only_real_options():
    """Inverted B: the convention is named, `--robust` is tried, no sentence twice, no
    `max_nfev` (a Python argument no command has)."""
    rep = _checked("inverted-B")
    messages = [f.message for f in rep.findings]
    assert len(messages) == len(set(messages))
    assert not any("max_nfev" in m for m in messages)
    assert any("much better with inverted B" in m for m in messages)
    refined = [r for r in rep.conventions if r.get("refined")]
    assert [r["convention"] for r in refined] == ["inverted B"]
    # The refined fit of the right convention is at the simulated noise (medians ~0.5 deg).
    assert refined[0]["median_rotation_deg"] < 1.5


def test_outlier_heavy_data_get_the_robust_hint():
    rep = _checked("outliers")
    hint = [f.message for f in rep.findings if f.message.startswith("with `--robust` the data fit")]
    assert rep.verdict.verdict == "inconsistent" and len(hint) == 1
    left_out = int(hint[0].split(": ")[1].split(" of ")[0])
    assert 10 <= left_out <= 16  # 12 planted (a swapped pair can fit by chance; a few borderline)


def test_judge_rules_and_exit_codes():
    from relax.estimate import Estimate
    from relax.quality import EXIT_CODES, Finding, judge

    I4 = np.eye(4)

    def est(consistent):
        return Estimate(
            I4,
            I4,
            I4,
            method="t",
            diagnostics={"consistency": {"consistent": consistent, "message": "m", "reason": "r"}},
        )

    assert judge((), est(True)).verdict == "ok"
    assert judge([Finding("note", "x", "a note")], est(True)).verdict == "ok"
    w = judge([Finding("warning", "x", "w"), Finding("warning", "y", "w")], est(True))
    assert w.verdict == "warning" and w.reasons == ("w",)
    assert judge([Finding("warning", "x", "w")], est(False)).verdict == "inconsistent"
    assert judge(error=DegenerateMotionError("only 2")).verdict == "undetermined"
    assert EXIT_CODES == {"ok": 0, "warning": 0, "inconsistent": 3, "undetermined": 4}


def test_check_reports_progress_in_its_declared_steps():
    from relax.quality import CHECK_STEPS, check_data

    seen = []
    check_data(_planted("clean"), "auto", progress=seen.append)
    assert len(seen) == CHECK_STEPS


def test_check_keeps_a_repair_proposal():
    from relax.quality import check_data

    rep = check_data(_planted("clean"), "auto", repair=lambda data, report: {"changes": []})
    assert rep.repair == {"changes": []} and rep.to_dict()["repair"] == {"changes": []}


@pytest.mark.parametrize("n", [10, 12, 60])
def test_lift_closed_form_is_exact_on_noise_free_data(n):
    from relax.sdp.rounding import lift_estimate, lift_hypothesis
    from studies.simulate import Noise

    sim = simulate(n, 0, noise=Noise(), rng=n)
    est = lift_estimate(sim.data)
    for T, T0 in zip(est.transforms, sim.truth):
        np.testing.assert_allclose(T, T0, atol=1e-6)
    if n >= 40:  # the hypotheses' cap of sweeps suffices where measurements are many
        hyp = lift_hypothesis(sim.data)
        for T, T0 in zip(hyp.transforms, sim.truth):
            np.testing.assert_allclose(T, T0, atol=1e-6)
    with pytest.raises(DegenerateMotionError, match="at least 5"):
        lift_estimate(sim.data.subset(np.arange(4)))


def test_consensus_of_sdp_makes_closed_form_hypotheses_and_finds_the_outliers():
    from relax.robust import consensus

    d = _planted("clean")
    B = d.B.copy()
    rows = np.array([1, 7, 13, 22, 30, 35])
    B[rows] = B[rows] @ exp_se3(np.tile([0.3, 0.0, 0.0, 0.05, 0.0, 0.0], (rows.size, 1)))
    out = consensus(CalibrationData(d.A, B, d.C), init="sdp")
    info = out.diagnostics["robust"]["consensus"]
    assert info["hypotheses"] == "lift" and info["subset_size"] == 6
    np.testing.assert_array_equal(np.flatnonzero(~out.diagnostics["inliers"]), rows)
