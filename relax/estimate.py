"""The one result type: an estimate of X, Y, Z with its provenance."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .jsonio import to_jsonable

__all__ = ["Estimate"]


@dataclass(frozen=True, eq=False)
class Estimate:
    """X, Y, Z with the method that produced them.

    Attributes
    ----------
    X, Y, Z : ndarray, shape (4, 4)
        Hand-eye, robot-robot and flange-tool transforms (metres).
    method : str
        e.g. ``"dq"`` or ``"dq+ml"`` after refinement.
    wall_time : float
        Seconds spent by the method itself (the initializer's time is in
        ``initial.wall_time``).
    diagnostics : dict
        Method-specific: iterations, singular values, cost, stop reason,
        certificate, warnings. The keys other layers read (noise, consistency,
        identifiability, inliers, robust, init, far_start, certificate) are
        documented, with their types, in :mod:`relax.contracts`.
    initial : Estimate or None
        The estimate this one was refined from.
    """

    X: np.ndarray
    Y: np.ndarray
    Z: np.ndarray
    method: str
    wall_time: float = 0.0
    diagnostics: dict = field(default_factory=dict)
    initial: Estimate | None = None

    def with_(self, **changes) -> Estimate:
        """A copy with some fields replaced."""
        return replace(self, **changes)

    @property
    def transforms(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.X, self.Y, self.Z

    def to_dict(self) -> dict:
        """JSON-ready form: nested lists in metres, diagnostics made serialisable."""
        out = {
            "method": self.method,
            "X": np.asarray(self.X).tolist(),
            "Y": np.asarray(self.Y).tolist(),
            "Z": np.asarray(self.Z).tolist(),
            "wall_time_s": float(self.wall_time),
            "diagnostics": to_jsonable(self.diagnostics),
        }
        if self.initial is not None:
            out["initial"] = self.initial.to_dict()
        return out

    def __repr__(self):
        return f"Estimate(method={self.method!r}, wall_time={self.wall_time:.3g} s)"
