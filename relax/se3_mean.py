r"""Mean and covariance of a set of rigid transforms on SE(3).

The mean :math:`M` of transforms :math:`T_1, \dots, T_n` is the fixed point of

.. math::

    \sum_{i=1}^n \log\!\left(M^{-1} T_i\right)^\vee = 0,
    \qquad M \leftarrow M \exp\!\Big(\tfrac1n \sum_i \log(M^{-1} T_i)^\vee\Big)^\wedge ,

(the group's exponential barycentre), and the covariance is taken in the
project's right-perturbation tangent space at the mean,
:math:`T_i = M \exp(\xi_i^\wedge)`:

.. math::

    \Sigma = \frac1n \sum_{i=1}^n \xi_i \xi_i^\top, \qquad \xi_i = \log(M^{-1} T_i)^\vee
    = (\omega_i, v_i),

a 6x6 matrix ordered ``(omega_x, omega_y, omega_z, v_x, v_y, v_z)``, rotation
first, radians and metres (``docs/conventions.md``). The normalisation is
``1/n``, as in the source of the correspondence-free calibration methods.

Because :math:`\log(G^{-1} T G) = \mathrm{Ad}_{G^{-1}} \log T` for the principal
logarithm, the mean is exactly equivariant:
:math:`\mathrm{mean}(L T_i R) = L\,\mathrm{mean}(T_i)\,R` and
:math:`\mathrm{mean}(T_i^{-1}) = \mathrm{mean}(T_i)^{-1}`, while
:math:`\Sigma(L T_i R) = \mathrm{Ad}_{R^{-1}} \Sigma(T_i) \mathrm{Ad}_{R^{-1}}^\top`
and :math:`\Sigma(T_i^{-1}) = \mathrm{Ad}_M \Sigma \mathrm{Ad}_M^\top`. These
identities are what Ma et al.'s closed forms rest on (:mod:`baselines.ma2018`).

References
----------
Q. Ma, Z. Goh, S. Ruan, G. S. Chirikjian, "Probabilistic approaches to the
AXB=YCZ calibration problem in multi-robot systems", Autonomous Robots 42,
2018. https://doi.org/10.1007/s10514-018-9744-8

X. Pennec, V. Arsigny, "Exponential barycenters of the canonical Cartan
connection and invariant means on Lie groups", in *Matrix Information
Geometry*, Springer, 2013. https://doi.org/10.1007/978-3-642-30232-9_7
"""

from __future__ import annotations

import numpy as np

from .se3 import adjoint, exp_se3, inverse_transform, log_se3, make_transform
from .so3 import project_so3
from .validation import check_transforms

__all__ = ["se3_mean", "se3_mean_covariance", "inverse_covariance"]

#: Default stopping tolerance on the norm of the mean's update step.
TOL = 1e-13
MAX_ITER = 100


def se3_mean_covariance(T, tol=TOL, max_iter=MAX_ITER, validate=True):
    r"""Mean and covariance of transforms (see the module docstring).

    Parameters
    ----------
    T : array_like, shape (n, 4, 4)
        The set of transforms, n >= 1 (their order does not matter).
    tol : float
        Stop when the update step's norm :math:`\|\frac1n\sum_i \xi_i\|` falls
        below ``tol``.
    max_iter : int
        Most iterations of the fixed-point update.
    validate : bool
        Check ``T`` with :func:`relax.validation.check_transforms` (callers
        holding validated arrays, such as :class:`relax.CalibrationData`, may skip it).

    Returns
    -------
    mean : ndarray, shape (4, 4)
    cov : ndarray, shape (6, 6)
        Right-perturbation covariance at ``mean`` in the ``(omega, v)`` order.

    Raises
    ------
    ValueError
        When the iteration does not settle within ``max_iter`` steps (the set
        is too spread for the exponential barycentre, e.g. rotations near pi
        apart).
    """
    T = check_transforms(T, "T") if validate else np.asarray(T, dtype=float)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ValueError(f"Expected `T` to have shape (n, 4, 4), got {T.shape}")
    # Start from the projected arithmetic mean: inside the convex basin for any
    # set concentrated enough to have an exponential barycentre.
    M = make_transform(project_so3(T[:, :3, :3].mean(axis=0)), T[:, :3, 3].mean(axis=0))
    for _ in range(1, max_iter + 1):
        xi = log_se3(inverse_transform(M) @ T)
        step = xi.mean(axis=0)
        M = M @ exp_se3(step)
        if np.linalg.norm(step) < tol:
            break
    else:
        raise ValueError(
            f"Expected the SE(3) mean of `T` ({T.shape[0]} transforms) to converge "
            f"within {max_iter} iterations, got a last step of {np.linalg.norm(step):.3g}; "
            f"the set is too spread"
        )
    xi = log_se3(inverse_transform(M) @ T)
    return M, xi.T @ xi / T.shape[0]


def se3_mean(T, tol=TOL, max_iter=MAX_ITER):
    """The mean of :func:`se3_mean_covariance` alone, shape (4, 4)."""
    return se3_mean_covariance(T, tol, max_iter)[0]


def inverse_covariance(mean, cov):
    r"""Covariance of the inverted set :math:`\{T_i^{-1}\}` from that of :math:`\{T_i\}`.

    :math:`\log(M T_i^{-1}) = -\mathrm{Ad}_M \log(M^{-1} T_i)`, so
    :math:`\Sigma_{T^{-1}} = \mathrm{Ad}_M \Sigma \mathrm{Ad}_M^\top` (the mean is :math:`M^{-1}`).

    Parameters
    ----------
    mean : array_like, shape (4, 4)
    cov : array_like, shape (6, 6)

    Returns
    -------
    ndarray, shape (6, 6)
    """
    Ad = adjoint(mean)
    return Ad @ np.asarray(cov, dtype=float) @ Ad.T
