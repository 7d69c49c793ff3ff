"""Numerical edge cases: rotations near 180 deg and near identity, n at each method's minimum,
duplicated measurements, tiny and huge translation scales."""

import inspect
import warnings

import numpy as np
import pytest

from relax import CalibrationData, DegenerateMotionError, calibrate, pose_errors
from relax.chain import DEFAULT_CHAIN, Chain
from relax.diagnostics import linearised, motion_spread
from relax.errors import DegeneracyWarning
from relax.noise import NoiseModel
from relax.registry import get_initializer, initializers
from relax.residuals import predict_B
from relax.se3 import exp_se3, inverse_transform, make_transform
from relax.so3 import exp_so3
from studies.simulate import perturb

#: The closed forms that run on joint measurements and a hand-eye group: an initializer seeded by
#: ``rng`` (pem) is a local search from random starts, tested at these edge cases in its own file.
INITS = sorted(
    n
    for n, s in initializers().items()
    if set(s.requirements.held_still) <= {"A"}
    and "rng" not in inspect.signature(s.function).parameters
    and s.requirements.serves(Chain.parse(DEFAULT_CHAIN))  # not another chain's ('linear')
)
TOL = 1e-6  # closed forms on noise-free data (as in test_properties)


def rot(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return exp_so3(angle * axis)


def random_transforms(rng, k, length=0.5):
    ax = rng.normal(size=(k, 3))
    ax /= np.linalg.norm(ax, axis=1, keepdims=True)
    return exp_se3(
        np.concatenate(
            [ax * rng.uniform(0, np.pi, (k, 1)), length * rng.normal(size=(k, 3))], axis=1
        )
    )


def case(truth, n, rng, m=8, A=None, C=None, noise=None):
    X, Y, Z = truth
    A = random_transforms(rng, n) if A is None else A
    C = random_transforms(rng, n) if C is None else C
    A_he = np.repeat(random_transforms(rng, 1), m, axis=0)
    C_he = random_transforms(rng, m)
    B, B_he = predict_B(A, C, X, Y, Z), predict_B(A_he, C_he, X, Y, Z)
    if noise is not None:
        B, B_he = perturb(B, noise, "gaussian", rng), perturb(B_he, noise, "gaussian", rng)
    return CalibrationData(A, B, C, A_he, B_he, C_he)


def max_error(est, truth, length=1.0):
    e = pose_errors(est, truth)
    return max(max(r, t / length) for r, t in e.values())


ANGLES = {
    "180 deg": np.pi,
    "180 deg - 1e-9": np.pi - 1e-9,
    "180 deg - 1e-5": np.pi - 1e-5,
    "identity": 0.0,
    "1e-10 rad": 1e-10,
    "1e-6 rad": 1e-6,
}


# Exactly 180 deg includes a half-turn Z, where Tsai-Lenz's Gibbs vector (the Z0 step of dq and
# sdp-xy) is infinite; the solver then works relative to a linear estimate of R_Z
# (baselines.hand_eye.tsai_lenz).
@pytest.mark.parametrize("init, label", [(i, lb) for lb in ANGLES for i in INITS])
def test_truth_rotations_near_180_and_identity(init, label):
    rng = np.random.default_rng(0)
    th = ANGLES[label]
    truth = (
        make_transform(rot([1, 2, 3], th), [0.1, -0.2, 0.3]),
        make_transform(rot([-2, 1, 0.5], th), [1.0, 0.5, -0.2]),
        make_transform(rot([0, 0, 1], th), [0.02, 0.05, 0.1]),
    )
    n = max(12, get_initializer(init).requirements.min_measurements)
    data = case(truth, n, rng)
    assert max_error(calibrate(data, init=init, refine=False), truth) < TOL
    assert max_error(calibrate(data, init=init), truth) < 1e-9


@pytest.mark.parametrize("hand_eye", ["park", "daniilidis"])
def test_dq_with_another_hand_eye_solver_at_180(hand_eye):
    """The 180 deg limitation above is Tsai's alone: other Z0 solvers recover that truth exactly."""
    rng = np.random.default_rng(0)
    truth = (
        make_transform(rot([1, 2, 3], np.pi), [0.1, -0.2, 0.3]),
        make_transform(rot([-2, 1, 0.5], np.pi), [1.0, 0.5, -0.2]),
        make_transform(rot([0, 0, 1], np.pi), [0.02, 0.05, 0.1]),
    )
    data = case(truth, 12, rng)
    assert max_error(calibrate(data, init="dq", init_options={"hand_eye": hand_eye}), truth) < 1e-9


#: The linear closed forms find a larger null space when every motion is a half-turn, although the
#: problem is well conditioned (condition number about 6 of the whitened Jacobian at the truth);
#: they raise, not answer wrong.
LINEAR_AT_HALF_TURNS = {"kron", "wu"}


@pytest.mark.parametrize(
    "init",
    [
        pytest.param(
            i,
            marks=pytest.mark.xfail(
                strict=True,
                raises=DegenerateMotionError,
                reason="linear null space grows for half-turn motions",
            ),
        )
        if i in LINEAR_AT_HALF_TURNS
        else i
        for i in INITS
    ],
)
def test_motions_of_exactly_180_deg(init):
    """Every A and C a half-turn (random axes): the largest-pivot conversions must keep the sign."""
    rng = np.random.default_rng(1)
    n = max(12, get_initializer(init).requirements.min_measurements)
    ax = rng.normal(size=(2, n, 3))
    A = make_transform(
        exp_so3(np.pi * ax[0] / np.linalg.norm(ax[0], axis=1, keepdims=True)),
        rng.normal(size=(n, 3)),
    )
    C = make_transform(
        exp_so3(np.pi * ax[1] / np.linalg.norm(ax[1], axis=1, keepdims=True)),
        rng.normal(size=(n, 3)),
    )
    truth = tuple(random_transforms(rng, 3, length=1.0))
    data = case(truth, n, rng, A=A, C=C)
    # half-turns about spread axes are not a degenerate set: relative to the first half-turn, the
    # rotations turn about axes perpendicular to its axis (a plane), so two spreads are large and
    # the third vanishes
    sp = motion_spread(A)
    assert sp.rotation_deg[1] > 10 and sp.rotation_deg[2] < 1e-8
    assert linearised(data, truth).condition < 100
    assert max_error(calibrate(data, init=init, refine=False), truth) < TOL


# sdp at n = 3 takes about 12 s: its relaxation is not tight there, and it retries from several
# starts.
@pytest.mark.parametrize(
    "init", [pytest.param(i, marks=pytest.mark.slow) if i == "sdp" else i for i in INITS]
)
def test_n_at_the_minimum_and_below(init):
    """At each method's minimum: the exact answer, or a warning (never a quiet wrong answer).

    Below the minimum, an error. With three joint measurements alone, the 18 equations for 18
    unknowns can have other exact solutions (seen here: sdp finds one, with zero residual, and says
    it is not certified); here the hand-eye group's rows are measurements too.
    """
    rng = np.random.default_rng(2)
    truth = tuple(random_transforms(rng, 3, length=1.0))
    k = get_initializer(init).requirements.min_measurements
    data = case(truth, k, rng)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        est = calibrate(data, init=init)  # est.initial is the initializer's own answer
    assert (max_error(est.initial, truth) < TOL and max_error(est, truth) < 1e-9) or caught, init
    if k == 3:
        flagged = any(
            issubclass(w.category, DegeneracyWarning) and "no redundancy" in str(w.message)
            for w in caught
        )
        # the hand-eye group's 8 paired rows are measurements too: the refiner fits 11 rows, with
        # redundancy, to the exact answer
        assert data.n_measurements == 11 and not flagged and max_error(est, truth) < 1e-9
    if k > 1:
        small = data.subset(np.arange(k - 1))
        with pytest.raises(ValueError):
            calibrate(small, init=init, refine=False)
        with pytest.raises(ValueError):
            calibrate(small, init=init)


@pytest.mark.parametrize(
    "init", [i for i in INITS if "A" in get_initializer(i).requirements.held_still]
)
def test_hand_eye_group_at_its_minimum(init):
    """Z0 needs two relative motions about distinct axes: three still-pose measurements, not two."""
    rng = np.random.default_rng(3)
    truth = tuple(random_transforms(rng, 3, length=1.0))
    data = case(truth, 12, rng, m=3)
    assert max_error(calibrate(data, init=init, refine=False), truth) < TOL
    two = CalibrationData(data.A, data.B, data.C, data.A_he[:2], data.B_he[:2], data.C_he[:2])
    with pytest.raises(DegenerateMotionError):
        calibrate(two, init=init)


def test_duplicated_measurements_change_nothing():
    """Every measurement twice: the ML cost doubles, its minimiser stays (fixed noise model)."""
    rng = np.random.default_rng(4)
    truth = tuple(random_transforms(rng, 3, length=1.0))
    data = case(truth, 30, rng, noise=(np.radians(0.2), 5e-4))
    # the hand-eye group's rows are measurements too (paired): each of them twice as well
    twice = CalibrationData(
        *(np.concatenate([getattr(data, m)] * 2) for m in "ABC"),
        *(np.concatenate([getattr(data, f"{m}_he")] * 2) for m in "ABC"),
    )
    noise = NoiseModel(B=(np.radians(0.2), 5e-4))
    for init in INITS:
        a, b = calibrate(data, init=init, noise=noise), calibrate(twice, init=init, noise=noise)
        for Ta, Tb in zip(a.transforms, b.transforms):
            assert np.abs(inverse_transform(Ta) @ Tb - np.eye(4)).max() < 1e-8, init


@pytest.mark.parametrize("init", INITS)
def test_one_measurement_repeated_is_degenerate(init):
    rng = np.random.default_rng(5)
    truth = tuple(random_transforms(rng, 3, length=1.0))
    data = case(truth, 1, rng)
    k = max(12, get_initializer(init).requirements.min_measurements)
    same = CalibrationData(
        np.repeat(data.A, k, 0),
        np.repeat(data.B, k, 0),
        np.repeat(data.C, k, 0),
        data.A_he,
        data.B_he,
        data.C_he,
    )
    with pytest.raises(DegenerateMotionError):
        calibrate(same, init=init)


@pytest.mark.parametrize("scale", [1e-3, 1e3])
@pytest.mark.parametrize("init", INITS)
def test_tiny_and_huge_translation_scales(init, scale):
    """Millimetre- and kilometre-sized set-ups, noise-free: exact to the same relative precision."""
    rng = np.random.default_rng(6)
    truth = tuple(random_transforms(rng, 3, length=scale))
    n = max(12, get_initializer(init).requirements.min_measurements)
    A, C = random_transforms(rng, n, length=scale), random_transforms(rng, n, length=scale)
    data = case(truth, n, rng, A=A, C=C)
    assert max_error(calibrate(data, init=init, refine=False), truth, length=scale) < TOL
    assert max_error(calibrate(data, init=init), truth, length=scale) < 1e-9


@pytest.mark.parametrize("scale", [1e-3, 1e3])
def test_ml_estimate_is_scale_equivariant(scale):
    """Scaling every translation (so the translation noise) by s scales the ML translations by s."""
    rng = np.random.default_rng(7)
    truth = tuple(random_transforms(rng, 3, length=1.0))
    data = case(truth, 30, rng, noise=(np.radians(0.2), 5e-4))

    def scaled(T):
        T = T.copy()
        T[:, :3, 3] *= scale
        return T

    big = CalibrationData(
        *(scaled(getattr(data, k)) for k in ("A", "B", "C", "A_he", "B_he", "C_he"))
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a, b = calibrate(data), calibrate(big)
    for Ta, Tb in zip(a.transforms, b.transforms):
        assert np.abs(Ta[:3, :3] - Tb[:3, :3]).max() < 1e-8
        assert np.abs(Ta[:3, 3] * scale - Tb[:3, 3]).max() < 1e-8 * scale
