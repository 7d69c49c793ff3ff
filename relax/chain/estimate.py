"""The result of any chain: its unknowns, their covariance, and how they were found."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..jsonio import to_jsonable

__all__ = ["ChainEstimate"]


@dataclass(frozen=True, eq=False)
class ChainEstimate:
    """The unknowns of a chain (``est["X"]`` or ``est.X``) with the method that produced them.

    Attributes
    ----------
    chain : str
        The equation, normalised (``"A X B = Y"``).
    unknowns : dict of str to ndarray, shape (4, 4)
        In the chain's order (metres).
    method : str
        ``"linear"``, ``"linear+ml"``, ...
    covariance : ndarray, shape (6k, 6k), or None
        Of the right perturbations (rotation first, per unknown in order): the inverse of the
        Fisher information at the estimate (its Cramér–Rao bound there).
    wall_time : float
    diagnostics : dict
    initial : ChainEstimate or None
    """

    chain: str
    unknowns: dict
    method: str
    covariance: np.ndarray | None = None
    wall_time: float = 0.0
    diagnostics: dict = field(default_factory=dict)
    initial: ChainEstimate | None = None

    def __getitem__(self, name):
        return self.unknowns[name]

    def __getattr__(self, name):
        # est.X as est["X"]: the unknowns are named by the chain, not by the class
        unknowns = self.__dict__.get("unknowns")
        if unknowns is not None and name in unknowns:
            return unknowns[name]
        raise AttributeError(name)

    @property
    def transforms(self) -> np.ndarray:
        """The unknowns stacked (k, 4, 4), in the chain's order."""
        return np.stack(list(self.unknowns.values()))

    def with_(self, **changes) -> ChainEstimate:
        return replace(self, **changes)

    def standard_errors(self) -> dict:
        """Per unknown: rotation (deg, RMS over the three axes' sd) and translation (mm) standard
        errors from :attr:`covariance`; empty without one."""
        if self.covariance is None:
            return {}
        sd = np.sqrt(np.clip(np.diag(self.covariance), 0.0, None)).reshape(-1, 2, 3)
        return {
            u: {
                "rotation_deg": float(np.degrees(np.sqrt(np.mean(s[0] ** 2)))),
                "translation_mm": float(1e3 * np.sqrt(np.mean(s[1] ** 2))),
            }
            for u, s in zip(self.unknowns, sd, strict=True)
        }

    def to_dict(self) -> dict:
        """JSON-ready: one key per unknown (4x4 nested lists, metres), method, chain,
        covariance, diagnostics."""
        out = {"chain": self.chain, "method": self.method}
        out.update({u: np.asarray(T).tolist() for u, T in self.unknowns.items()})
        out["covariance"] = None if self.covariance is None else self.covariance.tolist()
        out["standard_errors"] = self.standard_errors()
        out["wall_time_s"] = float(self.wall_time)
        out["diagnostics"] = to_jsonable(self.diagnostics)
        if self.initial is not None:
            out["initial"] = self.initial.to_dict()
        return out

    def __repr__(self):
        return f"ChainEstimate({self.chain!r}, method={self.method!r})"
