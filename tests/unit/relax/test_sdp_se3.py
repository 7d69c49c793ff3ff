"""The full-SE(3) surrogate and its lift (:mod:`relax.sdp.se3_lift`, :mod:`relax.sdp.se3_relax`).

Independent checks: the lifted residuals against A X B - Y C Z computed directly; every
constraint set vanishes on lifts of random poses; the tangent Jacobian against finite
differences; the polish against scipy's least_squares on the same surrogate; the bound never
above the surrogate's cost at random local solutions.
"""

import numpy as np
from scipy.optimize import least_squares

from relax.estimate import Estimate
from relax.sdp import se3_lift
from relax.sdp.se3_relax import certify_se3, polish
from relax.se3 import exp_se3
from studies.simulate import TABLE2, simulate

SR, ST = np.radians(0.3), 0.4e-3


def _sim(n=12, scale=1.0, seed=0):
    sim = simulate(n, 30, TABLE2.scaled(scale), np.random.default_rng(seed))
    return sim.data, sim.truth


def test_lifted_residuals_equal_direct_residuals():
    data, (X, Y, Z) = _sim()
    L = 0.7
    r = se3_lift.residual_matrices(data, L, SR, ST) @ se3_lift.lift_vector(X, Y, Z, L)
    D = data.A @ X @ data.B - Y @ data.C @ Z
    np.testing.assert_allclose(
        r[:, :9].reshape(-1, 3, 3) * np.sqrt(2) * SR, D[:, :3, :3], atol=1e-12
    )
    np.testing.assert_allclose(r[:, 9:] * ST, D[:, :3, 3], atol=1e-12)


def test_constraints_hold_on_feasible_points_and_jacobian():
    """private kernel: _random_poses (uniform-ish random SE(3) samples)."""
    rng = np.random.default_rng(4)
    X, Y, Z = se3_lift._random_poses(rng, 3)
    z = se3_lift.lift_vector(X, Y, Z, 0.3)
    for name in ("default", "redundant"):
        v = se3_lift.constraints(name) @ np.outer(z, z).ravel()
        assert abs(v[0] - 1.0) < 1e-12 and np.abs(v[1:]).max() < 1e-12
    xi = rng.normal(size=18) * 1e-6
    z2 = se3_lift.lift_vector(X @ exp_se3(xi[:6]), Y @ exp_se3(xi[6:12]), Z @ exp_se3(xi[12:]), 0.3)
    J = se3_lift.tangent_jacobian(X, Y, Z, 0.3)
    assert np.abs(z2 - z - J @ xi).max() < 1e-4 * np.abs(J @ xi).max()


def test_polish_reaches_the_least_squares_optimum():
    data, (X, Y, Z) = _sim(scale=5.0)
    L = 0.5
    M = se3_lift.residual_matrices(data, L, SR, ST).reshape(-1, se3_lift.DIM)
    Q = M.T @ M
    (Xp, Yp, Zp), *_ = polish(Q, X, Y, Z, L)

    def res(xi):
        return M @ se3_lift.lift_vector(
            Xp @ exp_se3(xi[:6]), Yp @ exp_se3(xi[6:12]), Zp @ exp_se3(xi[12:]), L
        )

    ref = least_squares(res, np.zeros(18), xtol=1e-15, ftol=1e-15, gtol=1e-15)
    assert np.linalg.norm(ref.x) < 1e-7  # scipy finds no better point next to the polished one


def test_bound_is_never_above_random_local_solutions():
    data, truth = _sim(n=10, scale=3.0, seed=2)
    rng = np.random.default_rng(7)
    cert = certify_se3(
        data, Estimate(*truth, method="truth"), noise=(SR, ST), constraints="default", full=False
    )
    L = 1.0
    Q = se3_lift.cost_matrix(data, L, SR, ST)
    costs = []
    for _ in range(20):
        starts = [T @ exp_se3(rng.normal(size=6) * 0.3) for T in truth]
        (X, Y, Z), *_ = polish(Q, *starts, L)
        z = se3_lift.lift_vector(X, Y, Z, L)
        costs.append(z @ Q @ z)
    assert cert["bound"] <= min(costs) * (1 + 1e-9) + 1e-9
    assert cert["cost"] <= min(costs) * (1 + 1e-6) + 1e-9  # the polished truth is the best basin


#: Where the sizes of the se3 constraint sets are written in words, and the phrases that name them.
_COUNTED = (
    "relax/sdp/se3_lift.py",
    "relax/sdp/se3_relax.py",
    "relax/sdp/se3_multipliers.py",
    "studies/catalog/relaxations.py",
    "tests/unit/relax/test_sdp_se3_certificate.py",
    "docs/architecture.md",
    "docs/uncertainty.md",
    "README.md",
)


def test_the_written_constraint_counts_are_the_counted_ones():
    """Every "N default rows", "N redundant rows", "N hand-derived rows" agrees with the sets."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[3]
    default, redundant = (se3_lift.constraint_rows(s) for s in ("default", "redundant"))
    assert se3_lift.constraints("redundant").shape == (redundant, se3_lift.DIM**2)
    expected = {
        "default rows": default,
        "redundant rows": redundant,
        "hand-derived rows": redundant - default,
    }
    seen = {k: 0 for k in expected}
    for rel in _COUNTED:
        text = " ".join((root / rel).read_text(encoding="utf-8").split())  # joined lines
        for phrase, count in expected.items():
            for m in re.finditer(r"(\d[\d,]*) " + re.escape(phrase) + r"\b", text):
                assert int(m.group(1).replace(",", "")) == count, (rel, m.group(0), count)
                seen[phrase] += 1
    assert all(seen.values()), seen  # each phrase is written somewhere (the test can bite)
