r"""The Laplace approximation and the Cramér–Rao bound: the inverse Fisher information.

Parameters are the 18 right-perturbation coordinates
:math:`(\delta_X, \delta_Y, \delta_Z)`, each ``(omega, v)``: the order of every
18x18 covariance in this project. With whitened residuals
:math:`L_i r_i` (see :mod:`relax.noise`) the Fisher information is

.. math::

    \mathcal I = \sum_i J_i^\top \Sigma_i^{-1} J_i ,

the Fisher information (:func:`relax.information.fisher_information`), the Cramér–Rao
bound is :math:`\mathcal I^{-1}` evaluated at the truth with noise-free measurements, and
the Laplace approximation is the same expression evaluated at the (maximum-likelihood)
estimate on the measured data.
"""

from __future__ import annotations

import numpy as np

from relax.contracts import NOISE_UNITS
from relax.information import fisher_information, recorded_noise
from relax.noise import NoiseModel
from relax.residuals import predict_B
from relax.units import m_to_mm, rad_to_deg

__all__ = [
    "laplace_covariance",
    "cramer_rao_bound",
    "summarize_covariance",
    "bound_report",
    "PARAMETER_NAMES",
]

#: Names of the 18 coordinates, in order.
PARAMETER_NAMES = tuple(f"{T}.{c}" for T in "XYZ" for c in ("wx", "wy", "wz", "vx", "vy", "vz"))


def _invert(info, what):
    w = np.linalg.eigvalsh(info)
    if w[0] <= 1e-12 * w[-1]:
        cond = w[-1] / w[0] if w[0] > 0 else np.inf
        raise ValueError(
            f"Expected a positive definite Fisher information for the {what}, got condition number "
            f"{cond:.3g}: some coordinate of X, Y, Z is not determined by these motions"
        )
    return np.linalg.inv(info)


def laplace_covariance(data, estimate, noise: NoiseModel | None = None) -> np.ndarray:
    """Laplace approximation (18, 18) of the posterior covariance around ``estimate``.

    ``noise`` defaults to the scales recorded by the ML refiner in
    ``estimate.diagnostics['noise']``, else to scales estimated from the residuals. Every
    measurement row enters (:meth:`~relax.data.CalibrationData.measurements`: the joint rows and
    the paired held-still rows), as in the ML refiner.
    """
    X, Y, Z = estimate.transforms
    if noise is None:
        noise = recorded_noise(data, estimate)
    return _invert(
        fisher_information(*data.measurements(), X, Y, Z, noise), "Laplace approximation"
    )


def cramer_rao_bound(A, C, truth, noise: NoiseModel) -> np.ndarray:
    """Cramér–Rao bound (18, 18) for a design (A, C stacks), the true (X, Y, Z) and noise model.

    For a data set's design pass every measurement row, as the ML refiner uses them:
    ``A, _, C = data.measurements()`` (the joint rows and the paired held-still rows).
    """
    X, Y, Z = (np.asarray(T, dtype=float) for T in truth)
    A = np.asarray(A, dtype=float)
    C = np.asarray(C, dtype=float)
    B = predict_B(A, C, X, Y, Z)
    return _invert(fisher_information(A, B, C, X, Y, Z, noise), "Cramér–Rao bound")


def summarize_covariance(cov) -> dict:
    """Expected squared rotation angle [rad^2] and squared translation error [m^2] of X, Y, Z."""
    cov = np.asarray(cov)
    out = {}
    for k, name in enumerate("XYZ"):
        b = cov[6 * k : 6 * k + 6, 6 * k : 6 * k + 6]
        out[name] = {
            "rotation_sq": float(np.trace(b[:3, :3])),
            "translation_sq": float(np.trace(b[3:, 3:])),
        }
    return out


def bound_report(data, estimate, noise: NoiseModel | None = None) -> dict:
    """The Cramér–Rao bound of a data set's design at an estimate, JSON-ready.

    The truth being unknown, the bound is evaluated at ``estimate`` with the
    measured A and C of every measurement row (the difference is of the order of the noise);
    ``noise`` defaults to :func:`recorded_noise`.

    Returns
    -------
    dict
        ``covariance`` (18x18 nested lists, rad and m, order ``parameters``),
        ``parameters``, ``noise`` (the model, rad and m) and ``summary``: per
        unknown the expected squared errors (``rotation_sq_rad2``,
        ``translation_sq_m2``) and their square roots in degrees and millimetres.
    """
    noise = recorded_noise(data, estimate) if noise is None else noise
    A, _, C = data.measurements()
    crb = cramer_rao_bound(A, C, estimate.transforms, noise)
    summary = {}
    for name, part in summarize_covariance(crb).items():
        summary[name] = {
            "rotation_sq_rad2": part["rotation_sq"],
            "translation_sq_m2": part["translation_sq"],
            "rotation_rms_deg": float(rad_to_deg(np.sqrt(part["rotation_sq"]))),
            "translation_rms_mm": float(m_to_mm(np.sqrt(part["translation_sq"]))),
        }
    return {
        "covariance": crb.tolist(),
        "parameters": list(PARAMETER_NAMES),
        "noise": {**noise.to_dict(), "units": NOISE_UNITS},
        "summary": summary,
    }
