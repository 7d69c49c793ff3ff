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
    """The refiner stopped at its evaluation cap, before its stop rule was met.

    Parameters
    ----------
    finding : str
        What happened, without advice.
    advice : str, optional
        What a Python caller can do (the argument that raises the cap); ``str()`` of the
        warning is the finding with it.
    cli_advice : str, optional
        What a command-line user can do: the command line prints :attr:`cli`, never an
        option it does not have.

    Attributes
    ----------
    finding, cli : str
        The finding alone (for a report that pools several fits, where neither advice
        applies), and the finding with ``cli_advice``.
    """

    def __init__(self, finding, advice="", cli_advice=""):
        self.finding = str(finding)
        super().__init__(f"{self.finding}; {advice}" if advice else self.finding)
        self.cli = f"{self.finding}; {cli_advice}" if cli_advice else self.finding


class ReorthonormalisedWarning(UserWarning):
    """Some rotations deviated from orthonormality and were projected onto SO(3)."""


class SDPWarning(UserWarning):
    """The relaxation gave no certificate, or a fall-back was used."""


class InitializerFallbackWarning(UserWarning):
    """``init="auto"``: the first eligible initializer failed and the next one was used."""
