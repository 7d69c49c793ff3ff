"""axbycz core: geometry, the data model, the shared refiner, metrics and :func:`calibrate`.

Solves :math:`A_i X B_i = Y C_i Z` for the hand-eye X, robot-robot Y and
flange-tool Z transforms. Conventions (frames, quaternion order, perturbation,
units) are in ``docs/conventions.md``.
"""

from .calibrate import calibrate
from .data import CalibrationData
from .errors import (
    ConvergenceWarning,
    DegeneracyWarning,
    DegenerateMotionError,
    InconsistentDataWarning,
    InitializerFallbackWarning,
    ReorthonormalisedWarning,
    SDPWarning,
)
from .estimate import Estimate
from .io import load, load_nao, save
from .metrics import b_errors, pose_errors, summarize_b_errors
from .noise import NoiseModel
from .quality import DataReport, check_data
from .refiner import refine
from .registry import Initializer, Requirements, get_initializer, initializers, register_initializer

__all__ = [
    "calibrate",
    "CalibrationData",
    "Estimate",
    "load",
    "load_nao",
    "save",
    "b_errors",
    "pose_errors",
    "summarize_b_errors",
    "NoiseModel",
    "refine",
    "get_initializer",
    "initializers",
    "register_initializer",
    "Initializer",
    "Requirements",
    "check_data",
    "DataReport",
    "DegenerateMotionError",
    "DegeneracyWarning",
    "InconsistentDataWarning",
    "ConvergenceWarning",
    "ReorthonormalisedWarning",
    "SDPWarning",
    "InitializerFallbackWarning",
]
