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

from __future__ import annotations

from .._lazy import lazy_exports

# On first use: relax.quality reads relax.sdp.rounding, which needs none of the relaxations.
__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "certify_rotations": "relax.sdp.aposteriori",
        "COST_FLOOR": "relax.sdp.certificate",
        "DEFAULT_TOL": "relax.sdp.certificate",
        "formulate": "relax.sdp.formulate",
        "conditional_sdp": "relax.sdp.initializers",
        "joint_sdp_initializer": "relax.sdp.initializers",
    },
)

__all__ = [
    "joint_sdp_initializer",
    "conditional_sdp",
    "certify_rotations",
    "formulate",
    "DEFAULT_TOL",
    "COST_FLOOR",
]
