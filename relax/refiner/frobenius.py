r"""The ``"frobenius"`` and ``"two-stage"`` problems: chordal residuals at a fixed weighting.

``"frobenius"`` is the unweighted residual :math:`A X B - Y C Z` (translations divided by
``length_scale``, metres), as most published refiners use. ``"two-stage"`` is the paper's
section 2.3: rotations by LM on :math:`R_A R_X R_B - R_Y R_C R_Z`, then translations by the linear
least squares of eqs. 22–24.
"""

from __future__ import annotations

import numpy as np

from ..residuals import frobenius_residuals
from ..translation import solve_translations
from .problem import Problem

__all__ = ["FrobeniusProblem", "TwoStageProblem"]

#: The rotation coordinates of X, Y, Z.
ROTATION_COORDINATES = np.tile(np.r_[np.ones(3, bool), np.zeros(3, bool)], 3)
ROTATION_COORDINATES.flags.writeable = False


class FrobeniusProblem(Problem):
    """The ``"frobenius"`` problem.

    Parameters
    ----------
    data : CalibrationData
    sw : ndarray, shape (n,), optional
        Square-root weights of the measurements.
    length_scale : float
        Metres per unit of rotation-matrix entry.
    """

    def __init__(self, data, sw, length_scale=1.0):
        self.data, self.sw = data, sw
        self.length_scale = length_scale

    def evaluate(self, Ts):
        d = self.data
        return frobenius_residuals(d.A, d.B, d.C, *Ts, **self._residual_options())

    def weigh(self, raw, jacobian=True):
        r, J = raw
        if self.sw is not None:
            r = r * self.sw[:, None]
            J = J * self.sw[:, None, None] if jacobian else None
        return r.ravel(), J.reshape(-1, 18) if jacobian else None

    def diagnostics(self):
        return {"length_scale": self.length_scale}

    def _residual_options(self):
        return {"length_scale": self.length_scale, "rotation_only": False}


class TwoStageProblem(FrobeniusProblem):
    """The ``"two-stage"`` problem: the rotation residuals over the rotations; the translations by
    linear least squares at the end (:meth:`complete`)."""

    def __init__(self, data, sw):
        super().__init__(data, sw)

    @property
    def free(self):
        return ROTATION_COORDINATES

    def complete(self, Ts):
        d = self.data
        return np.stack(solve_translations(d.A, d.B, d.C, *Ts[:, :3, :3]))

    def diagnostics(self):
        return {}

    def _residual_options(self):
        return {"length_scale": 1.0, "rotation_only": True}
