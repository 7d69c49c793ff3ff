r"""Accuracy metrics: the paper's B errors, errors against a known truth, held-out prediction.

The paper (eqs. 26–27) compares :math:`B_{cal} = (A X)^{-1} Y C Z` with the
measured (or true) B through the differences of their ZYX Euler angles and
of their translations.
"""

from __future__ import annotations

import numpy as np

from .residuals import predict_B
from .se3 import inverse_transform
from .so3 import rotation_angle
from .units import m_to_mm, rad_to_deg

__all__ = ["euler_zyx", "b_errors", "pose_errors", "summarize_b_errors", "held_out_errors"]


def euler_zyx(R):
    """ZYX Euler angles ``(alpha, beta, gamma)`` in radians.

    The convention is ``R = Rz(alpha) Ry(beta) Rx(gamma)``.
    """
    R = np.asarray(R, dtype=float)
    alpha = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    beta = np.arcsin(np.clip(-R[..., 2, 0], -1.0, 1.0))
    gamma = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    return np.stack([alpha, beta, gamma], axis=-1)


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def b_errors(A, B, C, X, Y, Z):
    """Errors of the predicted ``B_cal`` against ``B``.

    Returns
    -------
    dict of ndarray
        ``euler`` (n, 3) ZYX angle differences [rad], ``translation`` (n, 3)
        [m], ``angle`` (n,) geodesic angle of ``B^-1 B_cal`` [rad] and
        ``distance`` (n,) translation distance [m].
    """
    P = predict_B(A, C, X, Y, Z)
    E = inverse_transform(B) @ P
    return {
        "euler": _wrap(euler_zyx(P[:, :3, :3]) - euler_zyx(B[:, :3, :3])),
        "translation": P[:, :3, 3] - B[:, :3, 3],
        "angle": rotation_angle(E[:, :3, :3]),
        "distance": np.linalg.norm(P[:, :3, 3] - B[:, :3, 3], axis=-1),
    }


def summarize_b_errors(errors) -> dict:
    """Median and RMS of :func:`b_errors` in degrees and millimetres."""
    ang = rad_to_deg(errors["angle"])
    dist = m_to_mm(errors["distance"])
    return {
        "median_rotation_deg": float(np.median(ang)),
        "median_translation_mm": float(np.median(dist)),
        "rms_rotation_deg": float(np.sqrt(np.mean(ang**2))),
        "rms_translation_mm": float(np.sqrt(np.mean(dist**2))),
        "n": int(ang.size),
    }


def pose_errors(estimate, truth) -> dict:
    """Geodesic rotation error [rad] and translation error [m] of X, Y, Z against a truth.

    ``estimate`` and ``truth`` are Estimates or (X, Y, Z) tuples.
    """
    est = estimate.transforms if hasattr(estimate, "transforms") else estimate
    tru = truth.transforms if hasattr(truth, "transforms") else truth
    out = {}
    for name, E, T in zip("XYZ", est, tru):
        D = inverse_transform(T) @ E
        out[name] = (float(rotation_angle(D[:3, :3])), float(np.linalg.norm(E[:3, 3] - T[:3, 3])))
    return out


def held_out_errors(estimate, test) -> dict:
    """Summary of the B errors of ``estimate`` on held-out measurements ``test``.

    ``test`` is a CalibrationData.

    Calibrate on one part of a data set (``train, test = data.split(0.5, rng)``),
    then evaluate the predicted B on the rest; see :func:`summarize_b_errors`.
    """
    return summarize_b_errors(b_errors(test.A, test.B, test.C, *estimate.transforms))
