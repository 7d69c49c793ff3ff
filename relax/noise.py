r"""Measurement noise model and each measurement's residual covariance.

Each measured transform is the true one perturbed on the right,
:math:`T = \bar T \exp(\xi^\wedge)` with :math:`\xi = (\omega, v) \sim
\mathcal N(0, \mathrm{diag}(\sigma_r^2 I_3, \sigma_t^2 I_3))`, independently
for B (tracker) and, optionally, A and C (robot kinematics).

The residual of measurement *i* is :math:`r_i = \log(B_i^{-1}\hat B_i)^\vee`
with the predicted :math:`\hat B_i = (A_i X)^{-1} Y C_i Z`. To first order

.. math::

    \Sigma_i = \Sigma_B + \mathrm{Ad}_{(X \hat B_i)^{-1}}\,\Sigma_A\,\mathrm{Ad}^\top
             + \mathrm{Ad}_{Z^{-1}}\,\Sigma_C\,\mathrm{Ad}_{Z^{-1}}^\top,

since :math:`A \mapsto A\exp(\alpha)` moves :math:`\hat B` to
:math:`\hat B \exp(-\mathrm{Ad}_{(X\hat B)^{-1}}\alpha)` and
:math:`C \mapsto C\exp(\gamma)` moves it to :math:`\hat B\exp(\mathrm{Ad}_{Z^{-1}}\gamma)`.

Identifiability. With :math:`E_v = \mathrm{diag}(0, I_3)`, every adjoint keeps
:math:`\mathrm{Ad}\,E_v\,\mathrm{Ad}^\top = E_v`: translation noise of A, B and
C has exactly the same effect on the residuals, so only its sum is
identifiable. Rotation noise of A and C differs from B's through the lever
arms (the off-diagonal and translation blocks of :math:`\mathrm{Ad}\,E_\omega\,\mathrm{Ad}^\top`).
:func:`relax.variance.fit_variance_components` therefore estimates four variances, B's
rotation and translation (the latter standing for all three sources) and the
rotation of A and of C (see ``docs/noise-model.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .variance.components import _Factors, _model_variances

__all__ = ["NoiseModel"]


def _pair(value, name):
    if value is None:
        return None
    v = np.asarray(value, dtype=float)
    if v.shape != (2,) or not np.all(np.isfinite(v)) or np.any(v < 0):
        raise ValueError(
            f"Expected `{name}` to be (rotation rad, translation m) >= 0, got {value!r}"
        )
    return (float(v[0]), float(v[1]))


@dataclass(frozen=True)
class NoiseModel:
    """Standard deviations per axis, ``(rotation [rad], translation [m])``.

    Parameters
    ----------
    B : (float, float)
        Tracker noise on B; required, strictly positive.
    A, C : (float, float), optional
        Kinematic noise on A and C; ``None`` means exact.
    """

    B: tuple[float, float]
    A: tuple[float, float] | None = None
    C: tuple[float, float] | None = None

    def __post_init__(self):
        for key in ("A", "B", "C"):
            object.__setattr__(self, key, _pair(getattr(self, key), f"noise.{key}"))
        if self.B is None or min(self.B) <= 0:
            raise ValueError(f"Expected `noise.B` to be strictly positive, got {self.B!r}")

    @classmethod
    def _trusted(cls, B, A=None, C=None):
        """From scales the refiner estimated (finite, B positive), without ``__init__``'s checks."""
        model = object.__new__(cls)
        for key, value in (("A", A), ("B", B), ("C", C)):
            object.__setattr__(
                model, key, None if value is None else (float(value[0]), float(value[1]))
            )
        return model

    def to_dict(self) -> dict:
        """JSON-ready form, read back by :meth:`from_dict`.

        Returns
        -------
        dict
            ``{"B": [rotation, translation], "A": [...] or None, "C": [...] or None}``, per-axis
            standard deviations in rad and m.
        """
        pairs = {"B": self.B, "A": self.A, "C": self.C}
        return {key: None if pair is None else list(pair) for key, pair in pairs.items()}

    @classmethod
    def from_dict(cls, record) -> NoiseModel:
        """The model of a :meth:`to_dict` record, checked as by ``__init__``.

        Parameters
        ----------
        record : mapping
            With ``"B"`` and optionally ``"A"``, ``"C"`` (rad, m); other keys (the refiner's
            ``diagnostics["noise"]`` has more) are ignored.
        """
        if "B" not in record:
            raise ValueError(
                f"Expected `record` to have the key 'B' (rad, m), got keys {sorted(record)}"
            )
        return cls(B=tuple(record["B"]), A=record.get("A"), C=record.get("C"))

    @property
    def b_only(self) -> bool:
        return self.A is None and self.C is None

    def covariances(self, A, X, Z, B_pred) -> np.ndarray:
        """Residual covariances (n, 6, 6) at the given estimate (see module docstring)."""
        return _Factors.at(X, Z, B_pred).covariances(_model_variances(self))

    def whitening(self, A, X, Z, B_pred) -> np.ndarray:
        """Matrices ``L_i`` (n, 6, 6) with ``L_i^T L_i = Sigma_i^{-1}``."""
        if self.b_only:
            return np.broadcast_to(np.diag(1.0 / np.repeat(self.B, 3)), (B_pred.shape[0], 6, 6))
        chol = np.linalg.cholesky(self.covariances(A, X, Z, B_pred))  # S = L L^T
        return np.linalg.inv(chol)  # (L^-1)^T L^-1 = S^-1
