"""Property tests (hypothesis): exact recovery, permutation invariance and frame equivariance.

Every registered closed-form initializer that runs on joint measurements and a
hand-eye group is tested: ``prob1``/``prob2``/``prob3`` (correspondence-free) and ``fu``
need C-held-still groups, and an initializer seeded by ``rng`` (``pem``) is a local
search from random starts, not a closed form; they are left to their own tests. The
default run draws a bounded number of examples (derandomized, so it is reproducible); the
``slow`` variants draw many more.
"""

import inspect

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from relax import CalibrationData, calibrate, pose_errors
from relax.chain import DEFAULT_CHAIN, Chain
from relax.registry import get_initializer, initializers
from relax.residuals import predict_B
from relax.se3 import exp_se3, inverse_transform
from studies.simulate import perturb


def _closed_form_on_hand_eye_data(spec):
    """Needs no group but the hand-eye one, and is not a search from random (``rng``) starts."""
    random_starts = "rng" in inspect.signature(spec.function).parameters
    dual = spec.requirements.serves(Chain.parse(DEFAULT_CHAIN))  # not another chain's ('linear')
    return set(spec.requirements.held_still) <= {"A"} and not random_starts and dual


INITS = sorted(n for n, s in initializers().items() if _closed_form_on_hand_eye_data(s))
FAST = settings(max_examples=8, deadline=None, derandomize=True)
LONG = settings(max_examples=150, deadline=None, derandomize=True)
#: Initializers are closed forms: on noise-free data they are exact to rounding (or to an SDP
#: solver's tolerance).
INIT_TOL = 1e-6
#: After the refiner, noise-free data are fitted to rounding.
REFINED_TOL = 1e-9


def random_transforms(rng, k, angle=np.pi, length=0.5):
    """k random transforms: rotation axis uniform, angle uniform in [0, angle).

    Translations N(0, length^2).
    """
    ax = rng.normal(size=(k, 3))
    ax /= np.linalg.norm(ax, axis=1, keepdims=True)
    w = ax * rng.uniform(0, angle, (k, 1))
    return exp_se3(np.concatenate([w, length * rng.normal(size=(k, 3))], axis=1))


def make_case(seed, n, m=8, noise=None):
    """Random truth and motions (with a hand-eye group); B perturbed by Gaussian ``noise`` (rad, m).

    Noise-free when ``noise`` is not given.
    """
    rng = np.random.default_rng(seed)
    X, Y, Z = random_transforms(rng, 3, length=1.0)
    A, C = random_transforms(rng, n), random_transforms(rng, n)
    A_he = np.repeat(random_transforms(rng, 1), m, axis=0)
    C_he = random_transforms(rng, m)
    B, B_he = predict_B(A, C, X, Y, Z), predict_B(A_he, C_he, X, Y, Z)
    if noise is not None:
        B, B_he = perturb(B, noise, "gaussian", rng), perturb(B_he, noise, "gaussian", rng)
    return CalibrationData(A, B, C, A_he, B_he, C_he), (X, Y, Z)


def max_error(est, truth):
    e = pose_errors(est, truth)
    return max(max(v) for v in e.values())


def transforms_close(a, b, tol):
    return all(np.abs(inverse_transform(Ta) @ Tb - np.eye(4)).max() < tol for Ta, Tb in zip(a, b))


seeds = st.integers(0, 2**32 - 1)
sizes = st.integers(6, 24)


def sizes_for(init, span=18):
    lo = max(6, get_initializer(init).requirements.min_measurements)
    return st.integers(lo, lo + span)


#: The smallest n that every tested initializer accepts (for the tests that run all of them).
N_ALL = max([6] + [get_initializer(i).requirements.min_measurements for i in INITS])
sizes_all = st.integers(N_ALL, N_ALL + 18)


def _exact_recovery(init, seed, n):
    data, truth = make_case(seed, n)
    est = calibrate(data, init=init, refine=False)
    assert max_error(est, truth) < INIT_TOL, init
    refined = calibrate(data, init=init)
    assert max_error(refined, truth) < REFINED_TOL, init


@pytest.mark.parametrize("init", INITS)
def test_exact_recovery(init):
    given(seed=seeds, n=sizes_for(init))(FAST(_exact_recovery_for(init)))()


def _exact_recovery_for(init):
    def check(seed, n):
        _exact_recovery(init, seed, n)

    return check


NOISE = (np.radians(0.2), 0.5e-3)


def _permutation(seed, n, data_seed):
    data, _ = make_case(seed, n, noise=NOISE)
    rng = np.random.default_rng(data_seed)
    p, q = rng.permutation(n), rng.permutation(data.A_he.shape[0])
    perm = CalibrationData(
        data.A[p], data.B[p], data.C[p], data.A_he[q], data.B_he[q], data.C_he[q]
    )
    for init in INITS:
        a, b = calibrate(data, init=init), calibrate(perm, init=init)
        assert transforms_close(a.transforms, b.transforms, 1e-7), init


@settings(
    max_examples=4, deadline=None, derandomize=True
)  # each example runs every initializer twice
@given(seed=seeds, n=sizes_all, data_seed=seeds)
def test_permutation_invariance(seed, n, data_seed):
    _permutation(seed, n, data_seed)


def frame_changes(data, G, H, K_tool, K_cam):
    """The data under four frame changes, with the map each induces on the truth (X, Y, Z)."""
    d = data
    return [
        (
            "navigation base A -> G A",
            CalibrationData(G @ d.A, d.B, d.C, G @ d.A_he, d.B_he, d.C_he),
            lambda X, Y, Z: (X, G @ Y, Z),
        ),
        (
            "operation base C -> H C",
            CalibrationData(d.A, d.B, H @ d.C, d.A_he, d.B_he, H @ d.C_he),
            lambda X, Y, Z: (X, Y @ inverse_transform(H), Z),
        ),
        (
            "tool frame B -> B K",
            CalibrationData(d.A, d.B @ K_tool, d.C, d.A_he, d.B_he @ K_tool, d.C_he),
            lambda X, Y, Z: (X, Y, Z @ K_tool),
        ),
        (
            "camera frame B -> K^-1 B",
            CalibrationData(
                d.A,
                inverse_transform(K_cam) @ d.B,
                d.C,
                d.A_he,
                inverse_transform(K_cam) @ d.B_he,
                d.C_he,
            ),
            lambda X, Y, Z: (X @ K_cam, Y, Z),
        ),
    ]


def _equivariance(seed, n, frame_seed):
    """The ML estimate moves with the frames: its cost is invariant under each change.

    The tool-frame change uses a pure rotation K: with a lever arm the tangent residual's rotation
    and translation blocks mix (Ad_K), so isotropic per-block noise is not invariant, and neither is
    the estimate.
    """
    data, truth = make_case(seed, n, noise=NOISE)
    rng = np.random.default_rng(frame_seed)
    G, H, K_cam = random_transforms(rng, 3, length=1.0)
    K_tool = random_transforms(rng, 1, length=0.0)[0]
    base = calibrate(data, init="dq").transforms
    for name, changed, induced in frame_changes(data, G, H, K_tool, K_cam):
        est = calibrate(changed, init="dq")
        assert transforms_close(est.transforms, induced(*base), 1e-7), name


@pytest.mark.skipif("dq" not in INITS, reason="the equivariance test runs the dq pipeline")
@FAST
@given(seed=seeds, n=sizes, frame_seed=seeds)
def test_frame_equivariance_of_the_ml_estimate(seed, n, frame_seed):
    _equivariance(seed, n, frame_seed)


def _noise_free_equivariance(init, seed, n, frame_seed):
    """Each initializer follows any frame change on noise-free data, a tool-frame lever arm too."""
    data, truth = make_case(seed, n)
    rng = np.random.default_rng(frame_seed)
    G, H, K_tool, K_cam = random_transforms(rng, 4, length=1.0)
    for name, changed, induced in frame_changes(data, G, H, K_tool, K_cam):
        est = calibrate(changed, init=init, refine=False)
        assert max_error(est, induced(*truth)) < INIT_TOL, (init, name)


@pytest.mark.parametrize("init", INITS)
def test_noise_free_frame_equivariance(init):
    def check(seed, n, frame_seed):
        _noise_free_equivariance(init, seed, n, frame_seed)

    settings(max_examples=4, deadline=None, derandomize=True)(
        given(seed=seeds, n=sizes_for(init), frame_seed=seeds)(check)
    )()


# --- the longer fuzz run -----------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("init", INITS)
def test_exact_recovery_long(init):
    given(seed=seeds, n=sizes_for(init, span=50))(LONG(_exact_recovery_for(init)))()


@pytest.mark.slow
@LONG
@given(seed=seeds, n=sizes_all, data_seed=seeds)
def test_permutation_invariance_long(seed, n, data_seed):
    _permutation(seed, n, data_seed)


@pytest.mark.slow
@pytest.mark.skipif("dq" not in INITS, reason="the equivariance test runs the dq pipeline")
@LONG
@given(seed=seeds, n=sizes, frame_seed=seeds)
def test_frame_equivariance_long(seed, n, frame_seed):
    _equivariance(seed, n, frame_seed)
