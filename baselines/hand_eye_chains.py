r"""The hand-eye and robot-world solvers as initializers of the chain engine.

Three chains (``docs/chains.md`` maps OpenCV's arguments to them):

==================  ====================================================================
``"A X = X B"``     motion pairs: each measurement is one pair of relative motions
``"A X B = Y"``     every pose (eye-in-hand: A gripper->base, X camera->gripper,
                    B target->camera, Y target->base)
``"A X = Y B"``     every pose as Zhuang, Shah and Li write it (OpenCV's
                    ``calibrateRobotWorldHandEye``: A world->camera, X base->world,
                    Y gripper->camera, B base->gripper)
==================  ====================================================================

"A X B = Y" is "A X = Y B" with the B stream inverted: :math:`A_i X B_i = Y \iff A_i X =
Y B_i^{-1}` (:func:`robot_world_streams`), so one solver serves both. The five hand-eye
solvers of :mod:`baselines.hand_eye` (OpenCV's ``calibrateHandEye`` methods) serve all three:
on the pose chains they solve :math:`M X = X N` from every pair of poses j < i
(:math:`M = A_j^{-1} A_i`, :math:`N = B'_j{}^{-1} B'_i` of the pose form :math:`A_i X = Y
B'_i`, as OpenCV does) and then Y as the SE(3) mean of :math:`A_i X B'_i{}^{-1}`. Shah and Li
(:mod:`baselines.robot_world`) solve X and Y from the poses at once and serve the pose chains.

``init="auto"`` tries Shah, then Li, then Park, Daniilidis, Tsai, Horaud, Andreff (ranks 10 to
70, before the generic ``linear`` at 90); on ``"A X = X B"`` Park comes first.
"""

from __future__ import annotations

import functools
import time

from relax.chain import ChainEstimate
from relax.errors import DegenerateMotionError
from relax.registry import Initializer, Requirements
from relax.se3 import inverse_transform
from relax.se3_mean import se3_mean

from .hand_eye import HAND_EYE_SOLVERS, hand_eye_motions
from .robot_world import li, shah

__all__ = [
    "HAND_EYE_CHAIN",
    "ROBOT_WORLD_CHAINS",
    "robot_world_streams",
    "TSAI",
    "PARK",
    "HORAUD",
    "ANDREFF",
    "DANIILIDIS",
    "SHAH",
    "LI",
]

#: Hand-eye calibration from motion pairs.
HAND_EYE_CHAIN = "A X = X B"
#: Robot-world hand-eye calibration from every pose, in its two forms.
ROBOT_WORLD_CHAINS = ("A X B = Y", "A X = Y B")


def robot_world_streams(chain, streams):
    r"""The pose form :math:`A_i X = Y B'_i` of a robot-world chain: ``(A, B')``.

    Parameters
    ----------
    chain : relax.chain.Chain
        ``"A X = Y B"`` (B' = B) or ``"A X B = Y"`` (B' = B^-1).
    streams : mapping of str to ndarray, shape (n, 4, 4)

    Returns
    -------
    A, B : ndarray, shape (n, 4, 4)
    """
    if chain.equation == "A X = Y B":
        return streams["A"], streams["B"]
    if chain.equation == "A X B = Y":
        return streams["A"], inverse_transform(streams["B"])
    raise ValueError(
        f"Expected `chain` to be one of {', '.join(map(repr, ROBOT_WORLD_CHAINS))}, got "
        f"{chain.equation!r}"
    )


def _estimate(chain, unknowns, method, t0, **diagnostics):
    return ChainEstimate(
        chain.equation,
        unknowns,
        method,
        wall_time=time.perf_counter() - t0,
        diagnostics=diagnostics,
    )


def _named(run):
    """Degenerate motions reported as what they leave undetermined, in the chain's words (the
    engine's ``auto`` reads "undetermined" as a property of the data, not of the method)."""

    @functools.wraps(run)
    def wrapped(data, chain, **options):
        try:
            return run(data, chain, **options)
        except DegenerateMotionError as exc:
            raise DegenerateMotionError(
                f"The measurements leave {', '.join(chain.unknowns)} undetermined in "
                f"{chain.equation!r}: {exc}"
            ) from exc

    return wrapped


def _hand_eye(name):
    solver = HAND_EYE_SOLVERS[name]

    @_named
    def run(data, chain, **options):
        t0 = time.perf_counter()
        streams = data.require(chain)
        if chain.equation == HAND_EYE_CHAIN:
            X = solver(streams["A"], streams["B"])
            return _estimate(chain, {"X": X}, name, t0, motions=int(data.n))
        A, B = robot_world_streams(chain, streams)
        M, N, q = hand_eye_motions(A, B, quaternions=True)
        X = solver(M, N, quaternions=q)
        Y = se3_mean(A @ X @ inverse_transform(B))
        return _estimate(chain, {"X": X, "Y": Y}, name, t0, motions=int(M.shape[0]))

    run.__name__ = f"{name}_chain"
    return run


def _robot_world(name, solver):
    @_named
    def run(data, chain, **options):
        t0 = time.perf_counter()
        X, Y = solver(*robot_world_streams(chain, data.require(chain)))
        return _estimate(chain, {"X": X, "Y": Y}, name, t0)

    run.__name__ = f"{name}_chain"
    return run


def _initializer(name, function, summary, reference, rank, chains):
    return Initializer(
        name=name,
        function=function,
        summary=summary,
        reference=reference,
        requirements=Requirements(min_measurements=3, chains=chains),
        auto_rank=rank,
    )


_ALL = (HAND_EYE_CHAIN, *ROBOT_WORLD_CHAINS)
_MOTIONS = " (on the pose chains: every pair of poses, then Y as the SE(3) mean)"

TSAI = _initializer(
    "tsai",
    _hand_eye("tsai"),
    "Tsai-Lenz hand-eye AX = XB: Gibbs vector, then translations" + _MOTIONS,
    "Tsai, Lenz, IEEE T-RA 5(3), 1989, doi:10.1109/70.34770",
    50,
    _ALL,
)
PARK = _initializer(
    "park",
    _hand_eye("park"),
    "Park-Martin hand-eye AX = XB on the Lie algebra, then translations" + _MOTIONS,
    "Park, Martin, IEEE T-RA 10(5), 1994, doi:10.1109/70.326576",
    30,
    _ALL,
)
HORAUD = _initializer(
    "horaud",
    _hand_eye("horaud"),
    "Horaud-Dornaika hand-eye AX = XB: quaternion eigenvector, then translations" + _MOTIONS,
    "Horaud, Dornaika, IJRR 14(3), 1995, doi:10.1177/027836499501400301",
    60,
    _ALL,
)
ANDREFF = _initializer(
    "andreff",
    _hand_eye("andreff"),
    "Andreff-Horaud-Espiau hand-eye AX = XB: one Kronecker linear solve" + _MOTIONS,
    "Andreff, Horaud, Espiau, 3DIM 1999, doi:10.1109/IM.1999.805374",
    70,
    _ALL,
)
DANIILIDIS = _initializer(
    "daniilidis",
    _hand_eye("daniilidis"),
    "Daniilidis hand-eye AX = XB by dual quaternions" + _MOTIONS,
    "Daniilidis, IJRR 18(3), 1999, doi:10.1177/02783649922066213",
    40,
    _ALL,
)
SHAH = _initializer(
    "shah",
    _robot_world("shah", shah),
    "Shah robot-world hand-eye AX = YB (and AXB = Y): Kronecker SVD rotations, then translations",
    "Shah, J. Mechanisms Robotics 5(3), 031007, 2013, doi:10.1115/1.4024473",
    10,
    ROBOT_WORLD_CHAINS,
)
LI = _initializer(
    "li",
    _robot_world("li", li),
    "Li-Wang-Wu robot-world hand-eye AX = YB (and AXB = Y): one Kronecker linear solve",
    "Li, Wang, Wu, Int. J. Physical Sciences 5(10), 1530-1536, 2010",
    20,
    ROBOT_WORLD_CHAINS,
)
