r"""Efficiency: errors of an estimator against the Cramér–Rao bound, per unknown and part.

For every unknown (X, Y, Z) and part (rotation, translation) the ratio

.. math::

    \frac{\tfrac1N\sum_k e_k^2}{\tfrac1N\sum_k \operatorname{tr} S_k}

of the mean squared error (geodesic rotation angle [rad], translation error [m]) to the matching
3x3 block :math:`S_k` of the bound (:func:`uncertainty.laplace.cramer_rao_bound`) is 1 for an
efficient estimator. The study ``axbycz study efficiency`` and the statistical tests of the refiner
compute it from these pieces.

References
----------
S. M. Kay, *Fundamentals of Statistical Signal Processing: Estimation Theory*, Prentice Hall,
1993, chapter 3 (the Cramér–Rao bound).
"""

from __future__ import annotations

import numpy as np

from relax.metrics import pose_errors

from .laplace import summarize_covariance

__all__ = ["PARTS", "squared_errors", "bound_parts", "ratio_spread"]

#: The six columns of every error vector: rotation [rad^2] and translation [m^2] of X, Y, Z.
PARTS = tuple(f"{T}_{p}" for T in "XYZ" for p in ("rotation", "translation"))


def squared_errors(estimate, truth) -> np.ndarray:
    """Squared rotation angle [rad^2] and translation error [m^2] of X, Y, Z (6,).

    Ordered as :data:`PARTS`.
    """
    err = pose_errors(estimate, truth)
    return np.array([v**2 for T in "XYZ" for v in err[T]])


def bound_parts(crb) -> np.ndarray:
    """The bound's expected squared errors in :data:`PARTS` order (6,)."""
    s = summarize_covariance(crb)
    return np.array([s[T][k] for T in "XYZ" for k in ("rotation_sq", "translation_sq")])


def ratio_spread(crb) -> np.ndarray:
    r"""Standard deviation (6,) of one trial's squared error over the bound.

    For an efficient estimator: if :math:`e \sim \mathcal N(0, S)` then :math:`|e|^2` has mean
    :math:`\operatorname{tr} S` and variance :math:`2\operatorname{tr} S^2`; the
    mean of N trials divided by :math:`\operatorname{tr} S` has standard
    deviation ``ratio_spread(crb) / sqrt(N)``.
    """
    crb = np.asarray(crb)
    out = []
    for k in range(6):
        S = crb[3 * k : 3 * k + 3, 3 * k : 3 * k + 3]
        out.append(np.sqrt(2.0 * np.trace(S @ S)) / np.trace(S))
    return np.array(out)
