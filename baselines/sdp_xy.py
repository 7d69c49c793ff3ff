"""The ``"sdp-xy"`` initializer: Z0 from the hand-eye group, then the conditional SDP relaxation.

The relaxation, its certificate and its fall-back are :func:`relax.sdp.conditional_sdp`; this
module supplies the hand-eye Z0 step (:func:`baselines.qin2022.z0`) and registers the method.
"""

from __future__ import annotations

from functools import partial

from relax.registry import Initializer, Requirements
from relax.sdp import DEFAULT_TOL, conditional_sdp
from relax.sdp.initializers import MIN_MEASUREMENTS

from .qin2022 import z0

__all__ = ["conditional_sdp_initializer", "INITIALIZER"]


def conditional_sdp_initializer(data, hand_eye="tsai", Z=None, tol=DEFAULT_TOL, fallback="dq"):
    """R_X, R_Y from the conditional relaxation given Z (from the hand-eye group, or given).

    Parameters
    ----------
    data : CalibrationData
        Needs the hand-eye group unless ``Z`` is given.
    hand_eye : str
        Hand-eye solver for Z0 (:data:`baselines.hand_eye.HAND_EYE_SOLVERS`).
    Z : ndarray, shape (4, 4), optional
        Use this Z's rotation instead of Z0 (the translations of all three
        transforms are then solved by least squares).
    tol : float
        Relative gap accepted as a certificate.
    fallback : str or None
        Initializer used when the solver fails without a certificate.

    Returns
    -------
    Estimate
        ``method="sdp-xy"``; diagnostics as for :func:`relax.sdp.joint_sdp_initializer`,
        the bound being that of the conditional problem (R_Z fixed).
    """
    step = partial(z0, Z=Z, hand_eye=hand_eye, init="sdp-xy")
    return conditional_sdp(data, step, tol=tol, fallback=fallback)


#: The ``"sdp-xy"`` entry of the initializer registry (entry point ``axbycz.initializers``).
INITIALIZER = Initializer(
    "sdp-xy",
    conditional_sdp_initializer,
    "Z0 by hand-eye calibration, then an SDP relaxation for the rotations of X and Y (certifiable)",
    "Shor relaxation; cf. Giamou et al., RA-L 4(2), 2019. https://doi.org/10.1109/LRA.2019.2893612",
    Requirements(
        min_measurements=MIN_MEASUREMENTS, held_still=("A",), motion_groups=("A",), given_Z=True
    ),
)
