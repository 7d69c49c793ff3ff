r"""A closed-form X, Y, Z for joint measurements: the lift's top eigenvector, rounded.

:func:`lift_estimate` is the first step of the ``"sdp"`` initializer without its certificate
and without any refinement: the cost matrix :math:`W` of the quaternion-tensor lift
(:mod:`relax.sdp.lift`, 64 x 64 whatever n is), its leading eigenvector rounded to a product
:math:`q_X \otimes q_Y \otimes q_Z` and improved by alternating 4 x 4 eigenproblems
(:func:`relax.sdp.joint.maximize_product`, monotone, at most :data:`MAX_SWEEPS` sweeps), then
the translations by linear least squares (:func:`relax.translation.solve_translations`). On
noise-free data with n >= 5 the leading eigenvector is the true product vector (the cost is zero
there and nowhere lower), so the answer is exact; with noise it is a starting point, not an
optimum.

It is what a hypothesis needs to be where many are made: the consensus stage's subsets
(:mod:`relax.robust`) and the frame-convention fits of
:func:`relax.diagnostics.check_conventions`, a few milliseconds each where the certified SDP
costs tenths of a second on data it does not fit.
"""

from __future__ import annotations

import time

import numpy as np

from ..data import CalibrationData
from ..errors import DegenerateMotionError
from ..estimate import Estimate
from ..quaternion import matrix_from_quaternion
from ..registry import Initializer, Requirements
from ..translation import solve_translations
from .joint import maximize_product, round_product
from .lift import cost_matrix
from .solver import single_thread

__all__ = ["lift_estimate", "lift_hypothesis", "MIN_MEASUREMENTS", "MAX_SWEEPS", "LIFT"]

#: Sweeps of the alternating maximisation (its own default). Measured on noise-free simulated
#: sets (30-40 seeds each): a cap of 20 left 4 of 30 at n = 10 in a local optimum, 200 none
#: (median 18 sweeps at n = 10, 8 at n = 40).
MAX_SWEEPS = 200
#: The cap where many hypotheses are made (:data:`LIFT`, the convention table): a hypothesis is
#: scored, never returned, and a tighter optimum of a subset or of a wrong convention decides
#: nothing. Measured (Table 2 noise, n = 10): ``calibrate(robust="consensus+huber")`` took 0.2 s
#: CPU with 20 sweeps and 1.5 s with 200, the better-converged subsets scoring worse (145
#: trials against 20).
HYPOTHESIS_SWEEPS = 20
#: Fewest joint measurements at which the leading eigenvector can be the product vector on
#: noise-free data (3 and 4 leave it ambiguous). Near it the rounding is a heuristic: local optima
#: on noise-free data in 7 of 30 seeds at n = 5, 6 of 40 at n = 6, 2 of 40 at n = 7 and 8, none
#: of 30 at n = 10 and 40 -- harmless for consensus hypotheses, which are scored, not trusted.
MIN_MEASUREMENTS = 5


def check_joint(data, what, minimum=MIN_MEASUREMENTS):
    """``data`` a CalibrationData with the ``minimum`` joint rows that ``what`` needs."""
    if not isinstance(data, CalibrationData):
        raise ValueError(f"Expected `data` to be a CalibrationData, got {type(data).__name__}")
    if data.n < minimum:
        raise DegenerateMotionError(
            f"Expected at least {minimum} joint measurements for {what}, got {data.n}"
        )


def lift_estimate(data, max_sweeps=MAX_SWEEPS, **_ignored) -> Estimate:
    """X, Y, Z from the rounded leading eigenvector of the lift's cost matrix, then translations.

    Parameters
    ----------
    data : CalibrationData
        Its joint measurements (n >= 5); held-still groups are not used.
    max_sweeps : int
        Cap on the alternating maximisation's sweeps.
    **_ignored
        Options of the initializer this stands in for (the signature of an initializer).

    Returns
    -------
    Estimate
        ``method="lift"``; diagnostics ``sweeps`` (alternating maximisation) and ``cost``
        (the rotation cost of the rounded point).

    Raises
    ------
    DegenerateMotionError
        Fewer than 3 joint measurements, or translations the motions leave undetermined.
    """
    check_joint(data, "the lift's closed form")
    t0 = time.perf_counter()
    W = cost_matrix(data.A, data.B, data.C)
    with single_thread():
        v = np.linalg.eigh(W)[1][:, -1]
        factors, sweeps = maximize_product(W, round_product(v), max_iter=max_sweeps)
    RX, RY, RZ = (matrix_from_quaternion(q) for q in factors)
    X, Y, Z = solve_translations(data.A, data.B, data.C, RX, RY, RZ)
    u = np.kron(np.kron(*factors[:2]), factors[2])
    return Estimate(
        X,
        Y,
        Z,
        method="lift",
        wall_time=time.perf_counter() - t0,
        diagnostics={"sweeps": int(sweeps), "cost": float(8.0 * data.n * (1.0 - u @ W @ u))},
    )


#: Not registered: the consensus stand-in of ``"sdp"`` (:attr:`Initializer.consensus`).
def lift_hypothesis(data, **_ignored) -> Estimate:
    """:func:`lift_estimate` with :data:`HYPOTHESIS_SWEEPS`: one of many hypotheses."""
    return lift_estimate(data, max_sweeps=HYPOTHESIS_SWEEPS)


LIFT = Initializer(
    "lift",
    lift_hypothesis,
    "the lift's leading eigenvector rounded to rotations, then translations (no certificate)",
    "the first step of the quaternion-tensor SDP (relax.sdp.joint)",
    Requirements(min_measurements=MIN_MEASUREMENTS),
)
