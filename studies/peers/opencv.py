"""OpenCV's hand-eye and robot-world hand-eye solvers on the data of our chains.

``cv2`` is a test extra: it is imported when a solver is called, never at import time.

The chains and OpenCV's arguments (``docs/chains.md`` has the table for every chain):

* ``"A X B = Y"`` (eye-in-hand, every pose): A = ``gripper2base``, B = ``target2cam``,
  X = ``cam2gripper``, Y = ``target2base``. ``calibrateHandEye(A, B)`` gives X;
  ``calibrateRobotWorldHandEye(world2cam = B, base2gripper = A^-1)`` gives
  ``base2world = Y^-1`` and ``gripper2cam = X^-1``.
* ``"A X = Y B"`` (OpenCV's robot-world orientation): A = ``world2cam``, X = ``base2world``,
  Y = ``gripper2cam``, B = ``base2gripper``. ``calibrateRobotWorldHandEye(A, B)`` gives X, Y;
  ``calibrateHandEye(gripper2base = B^-1, target2cam = A)`` gives ``cam2gripper = Y^-1``.

Other chains have no OpenCV solver (:func:`applies` says so).
"""

from __future__ import annotations

import numpy as np

from relax.se3 import inverse_transform, make_transform

__all__ = ["HAND_EYE", "ROBOT_WORLD", "METHODS", "applies", "solve"]

#: ``calibrateHandEye``'s five methods (OpenCV's flag names, lower case).
HAND_EYE = ("tsai", "park", "horaud", "andreff", "daniilidis")
#: ``calibrateRobotWorldHandEye``'s two.
ROBOT_WORLD = ("shah", "li")
#: Every method, as the study names them.
METHODS = tuple(f"opencv-{m}" for m in HAND_EYE + ROBOT_WORLD)
_CHAINS = ("A X B = Y", "A X = Y B")


def applies(chain, method) -> bool:
    """Whether OpenCV's ``method`` (``"opencv-park"``...) solves ``chain`` (an equation)."""
    return str(chain) in _CHAINS and method in METHODS


def _split(T):
    # OpenCV reads each translation as a contiguous 3x1 matrix (a view of a 4x4 fails its checks)
    T = np.asarray(T, dtype=float)
    return [np.ascontiguousarray(R) for R in T[:, :3, :3]], [
        np.ascontiguousarray(t).reshape(3, 1) for t in T[:, :3, 3]
    ]


def _cv2():
    import cv2  # noqa: PLC0415 - a test extra, only where an OpenCV solver is asked for

    return cv2


def _hand_eye(gripper2base, target2cam, name):
    cv2 = _cv2()
    flag = getattr(cv2, f"CALIB_HAND_EYE_{name.upper()}")
    R, t = cv2.calibrateHandEye(*_split(gripper2base), *_split(target2cam), method=flag)
    return make_transform(np.asarray(R, float), np.ravel(t))


def _robot_world(world2cam, base2gripper, name):
    cv2 = _cv2()
    flag = getattr(cv2, f"CALIB_ROBOT_WORLD_HAND_EYE_{name.upper()}")
    R1, t1, R2, t2 = cv2.calibrateRobotWorldHandEye(
        *_split(world2cam), *_split(base2gripper), method=flag
    )
    return make_transform(np.asarray(R1, float), np.ravel(t1)), make_transform(
        np.asarray(R2, float), np.ravel(t2)
    )


def solve(chain, streams, method) -> dict:
    """OpenCV's estimate of the unknowns it gives, in our chain's names (name -> (4, 4)).

    Parameters
    ----------
    chain : str
        ``"A X B = Y"`` or ``"A X = Y B"``.
    streams : mapping of str to ndarray, shape (n, 4, 4)
    method : str
        One of :data:`METHODS`.

    Raises
    ------
    ValueError
        Where OpenCV has no solver of the chain, or its answer is not finite (Andreff's NaN).
    """
    chain = str(chain)
    if not applies(chain, method):
        raise ValueError(
            f"Expected `method` among {', '.join(METHODS)} and `chain` among "
            f"{', '.join(_CHAINS)}, got {method!r} for {chain!r}"
        )
    name = method.removeprefix("opencv-")
    A, B = (np.asarray(streams[s], float) for s in ("A", "B"))
    if chain == "A X B = Y":
        if name in HAND_EYE:
            out = {"X": _hand_eye(A, B, name)}
        else:
            base2world, gripper2cam = _robot_world(B, inverse_transform(A), name)
            out = {"X": inverse_transform(gripper2cam), "Y": inverse_transform(base2world)}
    elif name in HAND_EYE:
        out = {"Y": inverse_transform(_hand_eye(inverse_transform(B), A, name))}
    else:
        X, Y = _robot_world(A, B, name)
        out = {"X": X, "Y": Y}
    if not all(np.all(np.isfinite(T)) for T in out.values()):
        raise ValueError(f"OpenCV's {name} returned a non-finite transform")
    return out
