"""Every error and warning class of the toolkit, in one place.

Errors are ``ValueError`` subclasses (bad or insufficient input); warnings are
``UserWarning`` subclasses, so that ``warnings.simplefilter("error", ...)`` can
single each out.
"""

from __future__ import annotations

__all__ = [
    "DegenerateMotionError",
    "DegeneracyWarning",
    "InconsistentDataWarning",
    "ConvergenceWarning",
    "ReorthonormalisedWarning",
    "SDPWarning",
    "InitializerFallbackWarning",
]


class DegenerateMotionError(ValueError):
    """The measurements do not determine the unknowns (too few or degenerate motions)."""


class DegeneracyWarning(UserWarning):
    """Some part of X, Y, Z is only weakly determined by the motions."""


class InconsistentDataWarning(UserWarning):
    """No X, Y, Z explains the data within plausible noise."""


class ConvergenceWarning(UserWarning):
    """The refiner stopped at its evaluation cap, before its stop rule was met."""


class ReorthonormalisedWarning(UserWarning):
    """Some rotations deviated from orthonormality and were projected onto SO(3)."""


class SDPWarning(UserWarning):
    """The relaxation gave no certificate, or a fall-back was used."""


class InitializerFallbackWarning(UserWarning):
    """``init="auto"``: the first eligible initializer failed and the next one was used."""
