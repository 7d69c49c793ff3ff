"""The cvxpy forms of the relaxations (:func:`relax.sdp.formulate`) against the direct paths.

Independent oracle: the direct Clarabel / certify paths of :mod:`relax.sdp.joint` and
:mod:`relax.sdp.conditional` (a different formulation, solver call and bound computation). Both
are compared on 100 data sets each (n in {10, 30, 60}, Table 2 noise x 0, 1, 10, 30).
The solver tolerance is relative to the objective's constant term (8 n or 6 n), the scale the
solvers measure their gap on.
"""

import numpy as np
import pytest

from relax.sdp import formulate
from relax.sdp.conditional import conditional_cost_matrix, solve_conditional
from relax.sdp.joint import solve_joint
from relax.sdp.lift import cost_matrix
from studies.simulate import TABLE2, simulate

CASES = [(n, s, seed) for seed in range(9) for n in (10, 30, 60) for s in (0.0, 1.0, 10.0, 30.0)]
CASES = CASES[:100]
TIGHT = {"eps": 1e-9, "max_iters": 50000}
CLARABEL = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}


def _data(n, scale, seed):
    sim = simulate(n, 30, TABLE2.scaled(scale), np.random.default_rng(seed))
    return sim.data, sim.truth


def _angle(R1, R2):
    """Rotation angle between R1 and R2 (rad), accurate for tiny angles (arccos is not)."""
    return 2.0 * np.arcsin(min(np.linalg.norm(R1 - R2) / np.sqrt(8.0), 1.0))


def test_formulations_are_dpp_and_reuse_their_compilation():
    data, truth = _data(30, 1.0, 0)
    for f in (formulate(data, "joint"), formulate(data, "conditional", Z=truth[2])):
        assert f.problem.is_dpp()
        assert f.problem.parameters()  # the data are parameters, not constants


@pytest.mark.parametrize(
    "cases",
    [
        pytest.param(CASES[::5], id="20-cases"),
        pytest.param(CASES, id="100-cases", marks=pytest.mark.slow),
    ],
)
def test_joint_cvxpy_agrees_with_direct(cases):
    """SCS through cvxpy, about 0.5 s a case here: 20 cases by default, all 100 with -m slow."""
    f = None
    worst = 0.0
    for n, scale, seed in cases:
        data, _ = _data(n, scale, seed)
        f = formulate(data, "joint") if f is None else f.update(data)
        sol = f.solve(solver="SCS", **TIGHT)
        assert sol["status"] == "optimal"
        direct = solve_joint(cost_matrix(data.A, data.B, data.C), n)
        assert direct["cost"] - direct["lower_bound"] <= 1e-9 * 8 * n
        worst = max(worst, abs(sol["bound"] - direct["lower_bound"]) / (8 * n))
        for R1, R2 in zip(f.round(), direct["rotations"], strict=True):
            assert _angle(R1, R2) < 1e-6
    assert worst < 1e-7


def test_conditional_cvxpy_agrees_with_direct_on_100_cases():
    f = None
    worst = 0.0
    for n, scale, seed in CASES:
        data, truth = _data(n, scale, seed)
        Z = truth[2]
        f = formulate(data, "conditional", Z=Z) if f is None else f.update(data, Z)
        sol = f.solve(solver="CLARABEL", **CLARABEL)
        direct = solve_conditional(conditional_cost_matrix(data.A, data.B, data.C, Z[:3, :3]), n)
        assert direct["certified"]
        worst = max(worst, abs(sol["bound"] - direct["lower_bound"]) / (6 * n))
        for R1, R2 in zip(f.round(), direct["rotations"], strict=True):
            assert _angle(R1, R2) < 1e-8
    assert worst < 1e-7


def test_redundant_and_user_constraints():
    data, truth = _data(10, 30.0, 3)
    base = formulate(data, "conditional", Z=truth[2]).solve(solver="CLARABEL", **CLARABEL)
    red = formulate(data, "conditional", constraints="redundant", Z=truth[2])
    assert len(red.constraint_matrices) == 41 + 18
    # a valid redundant set cannot lower the bound; tight already, so it stays within tolerance
    assert red.solve(solver="CLARABEL", **CLARABEL)["bound"] >= base["bound"] - 1e-7 * 60
    # a user's constraint in one line: pinning V[1, 1] (= R_X[0, 0]^2) to 0 changes the bound
    pinned = formulate(
        data, "conditional", constraints=["default", lambda f: [f.V[1, 1] == 0.0]], Z=truth[2]
    )
    assert pinned.solve(solver="CLARABEL", **CLARABEL)["bound"] > base["bound"] + 1e-3


def test_bad_arguments_name_themselves():
    data, truth = _data(10, 1.0, 0)
    with pytest.raises(ValueError, match="`relaxation`"):
        formulate(data, "kronecker")
    with pytest.raises(ValueError, match="`constraints`"):
        formulate(data, "joint", constraints="tighter")
    with pytest.raises(ValueError, match="`Z`"):
        formulate(data, "conditional")
