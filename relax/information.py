r"""Fisher information of the tangent-residual model, and the noise model behind an estimate.

Parameters are the 18 right-perturbation coordinates :math:`(\delta_X, \delta_Y, \delta_Z)`, each
``(omega, v)``: the order of every 18x18 matrix in this project. With whitened residuals
:math:`L_i r_i` (see :mod:`relax.noise`) the Fisher information is

.. math::

    \mathcal I = \sum_i J_i^\top \Sigma_i^{-1} J_i .

It lives in the core because the identifiability checks predict precision from it; the Laplace
approximation and the Cramér–Rao bound (:mod:`uncertainty.laplace`) invert it.
"""

from __future__ import annotations

import numpy as np

from .contracts import noise_model
from .noise import NoiseModel
from .refiner import estimate_noise_scales
from .residuals import tangent_residuals

__all__ = ["fisher_information", "fisher_contributions", "recorded_noise"]


def fisher_information(A, B, C, X, Y, Z, noise: NoiseModel) -> np.ndarray:
    """Fisher information of the tangent-residual model at (X, Y, Z).

    Parameters
    ----------
    A, B, C : ndarray, shape (n, 4, 4)
    X, Y, Z : ndarray, shape (4, 4)
    noise : NoiseModel

    Returns
    -------
    ndarray, shape (18, 18)
    """
    W = _whitened_jacobians(A, B, C, X, Y, Z, noise).reshape(-1, 18)
    return W.T @ W


def fisher_contributions(A, B, C, X, Y, Z, noise: NoiseModel) -> np.ndarray:
    """Each measurement's term of :func:`fisher_information` (they sum to it).

    What an experiment design weighs candidate by candidate (:mod:`uncertainty.design`).

    Parameters
    ----------
    A, B, C : ndarray, shape (n, 4, 4)
    X, Y, Z : ndarray, shape (4, 4)
    noise : NoiseModel

    Returns
    -------
    ndarray, shape (n, 18, 18)
        ``J_i^T Sigma_i^{-1} J_i`` of measurement *i*.
    """
    W = _whitened_jacobians(A, B, C, X, Y, Z, noise)
    return np.einsum("nki,nkj->nij", W, W)


def _whitened_jacobians(A, B, C, X, Y, Z, noise):
    """``L_i J_i`` (n, 6, 18): the whitened Jacobians both information functions are made of."""
    _, J, P = tangent_residuals(A, B, C, X, Y, Z)
    L = noise.whitening(A, X, Z, P)
    return L @ J


def recorded_noise(data, estimate) -> NoiseModel:
    """The noise model the ML refiner used (``diagnostics['noise']``), else one from residuals.

    Parameters
    ----------
    data : CalibrationData
        Its residuals over every measurement row (:meth:`~relax.data.CalibrationData.measurements`).
    estimate : Estimate

    Returns
    -------
    NoiseModel
    """
    recorded = noise_model(estimate) if hasattr(estimate, "diagnostics") else None
    if recorded is not None:
        return recorded
    r = tangent_residuals(*data.measurements(), *estimate.transforms, jacobian=False)[0]
    return NoiseModel(B=estimate_noise_scales(r))
