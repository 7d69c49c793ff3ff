"""One diagnostic finding: what the checks of :mod:`relax.diagnostics` report."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Finding", "LEVELS", "fit_findings"]

#: Levels, most severe first: an error means something cannot be determined or is wrong.
LEVELS = ("error", "warning", "note")


@dataclass(frozen=True)
class Finding:
    """One diagnostic: ``level`` ``"error"`` (cannot be determined), ``"warning"`` or ``"note"``.

    Attributes
    ----------
    level : str
        One of :data:`LEVELS`.
    what : str
        What it is about (``"X.translation"``, ``"count"``, ``"units"``, ...).
    message : str
        The sentence a user reads.
    group : str or None
        The held-still group (``"A"``, ``"C"``, ``"B"``) whose motions it concerns: it matters
        only to solvers that use that group's motions; None for the joint measurements.
    """

    level: str
    what: str
    message: str
    group: str | None = None

    def applies(self, motion_groups) -> bool:
        """Whether it concerns a solver that uses the held-still groups ``motion_groups``."""
        return self.group is None or self.group in motion_groups


def fit_findings(diagnostics) -> list:
    """The findings of a fit's own diagnostics, for every chain: the consistency record
    (``"error"`` when inconsistent), the identifiability findings where recorded, and a refiner
    that stopped before converging."""
    out = []
    cons = diagnostics.get("consistency") or {}
    if cons and not cons.get("consistent", True):
        out.append(Finding("error", "consistency", cons.get("reason", cons["message"])))
    for f in (diagnostics.get("identifiability") or {}).get("findings", []):
        out.append(Finding(f["level"], f["what"], f["message"]))
    if diagnostics.get("converged") is False:
        out.append(
            Finding(
                "warning",
                "convergence",
                "the refiner stopped before converging: the estimate may not be the optimum",
            )
        )
    return out
