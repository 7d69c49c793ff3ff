"""Semidefinite relaxations of the rotation problem of A X B = Y C Z, with optimality certificates.

- :func:`joint_sdp_initializer` (``"sdp"``): all three rotations, no hand-eye group
  (quaternion-tensor lift, :mod:`relax.sdp.joint`).
- :func:`conditional_sdp`: R_X, R_Y given Z0 from the caller (Shor relaxation,
  :mod:`relax.sdp.conditional`); ``"sdp-xy"`` (:mod:`baselines.sdp_xy`) supplies the
  hand-eye group's Z0.
- :func:`formulate`: the relaxations as DPP cvxpy problems, for research
  (:mod:`relax.sdp.formulate`).
- :func:`certify_rotations`: is a given estimate's rotation cost globally
  optimal? (:mod:`relax.sdp.aposteriori`).

Lower bounds are always recomputed from multipliers by
:mod:`relax.sdp.certificate`; a solver's status is reported, never trusted.
"""

from .aposteriori import certify_rotations
from .certificate import COST_FLOOR, DEFAULT_TOL
from .formulate import formulate
from .initializers import conditional_sdp, joint_sdp_initializer

__all__ = [
    "joint_sdp_initializer",
    "conditional_sdp",
    "certify_rotations",
    "formulate",
    "DEFAULT_TOL",
    "COST_FLOOR",
]
