"""The refiner's problem interface and stop reasons: a problem of its own, solved through
Problem."""

import numpy as np
import pytest

from relax.refiner import Problem, StopReason, refine
from relax.refiner.lm import manifold_lm
from relax.refiner.minpack import minpack_lm
from relax.se3 import exp_se3
from studies.simulate import B_ONLY, fixed_design, noisy_data, perturbed_start

_TRANSLATIONS = np.tile(np.r_[np.zeros(3, bool), np.ones(3, bool)], 3)


class _Centroids(Problem):
    """Least squares of the translations of X, Y, Z against m target points each: linear in the
    translation coordinates (a right perturbation moves t by R v), the optimum the targets' means,
    the rotations not fitted. Only what the interface requires, plus a count of evaluations."""

    def __init__(self, targets):
        self.targets = targets  # (m, 3, 3): measurement, transform, xyz
        self.evaluations = 0

    @property
    def free(self):
        return _TRANSLATIONS

    def evaluate(self, Ts):
        self.evaluations += 1
        m = len(self.targets)
        r = (Ts[:, :3, 3][None] - self.targets).reshape(m, 9)
        J = np.zeros((m, 9, 18))
        for k in range(3):
            J[:, 3 * k : 3 * k + 3, 6 * k + 3 : 6 * k + 6] = Ts[k, :3, :3]
        return r, J

    def weigh(self, raw, jacobian=True):
        r, J = raw
        return r.ravel(), J.reshape(-1, 18) if jacobian else None


class _LeavesAtOnce(_Centroids):
    def leaves_early(self, Ts, decrement):
        return True


def _start_and_targets(rng, m=7):
    T0 = exp_se3(np.c_[rng.normal(size=(3, 3)), rng.normal(size=(3, 3))])
    return T0, rng.normal(size=(m, 3, 3))


@pytest.mark.parametrize("solve", [manifold_lm, minpack_lm])
def test_a_custom_problem_is_solved_through_the_interface(solve):
    rng = np.random.default_rng(0)
    T0, targets = _start_and_targets(rng)
    problem = _Centroids(targets)
    result = solve(problem, T0, max_nfev=50)
    assert np.allclose(result.Ts[:, :3, 3], targets.mean(axis=0), atol=1e-12)
    assert np.array_equal(result.Ts[:, :3, :3], T0[:, :3, :3])  # the coordinates not free stay
    assert result.info["converged"]
    if solve is manifold_lm:
        assert result.info["nfev"] == problem.evaluations
        assert StopReason(result.info["status"]).message == result.info["message"]
        rw = (result.Ts[:, :3, 3][None] - targets).ravel()
        assert np.isclose(result.info["cost"], 0.5 * rw @ rw, rtol=1e-12)
        assert result.info["initial_cost"] > result.info["cost"]


def test_the_solver_leaves_where_the_problem_asks():
    rng = np.random.default_rng(1)
    T0, targets = _start_and_targets(rng)
    result = manifold_lm(_LeavesAtOnce(targets), T0, max_nfev=50)
    assert result.info["status"] == StopReason.LEFT_EARLY and result.info["nfev"] == 1
    assert np.array_equal(result.Ts, T0)


def test_problem_is_abstract():
    with pytest.raises(TypeError):
        Problem()


def test_stop_reasons_keep_their_values_and_messages():
    assert [int(s) for s in StopReason] == [0, 1, 2, 3, 4, 5]
    assert StopReason.MAX_EVALUATIONS.message == "maximum number of evaluations reached"
    assert StopReason.SMALL_STEP.message == "Gauss-Newton step below 1e-5 standard errors"
    assert StopReason.ROUNDING_STEP.message == "step at rounding level"
    assert StopReason.DAMPING_EXHAUSTED.message == "no decrease possible (damping exhausted)"
    assert (
        StopReason.ROUNDING_DECREASE.message == "predicted decrease below the rounding of the cost"
    )
    assert StopReason.LEFT_EARLY.message == (
        "A and C noise found: their scales are estimated from here"
    )


def test_diagnostics_status_is_a_plain_integer():
    rng = np.random.default_rng(6)
    sim = fixed_design(20, m=0, seed=1)
    est = refine(noisy_data(sim, B_ONLY, rng), perturbed_start(sim.truth, rng))
    d = est.diagnostics
    assert type(d["status"]) is int and StopReason(d["status"]).message == d["message"]
