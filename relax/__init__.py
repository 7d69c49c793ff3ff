"""axbycz core: geometry, the data model, the shared refiner, metrics and :func:`calibrate`.

Solves :math:`A_i X B_i = Y C_i Z` for the hand-eye X, robot-robot Y and
flange-tool Z transforms. Conventions (frames, quaternion order, perturbation,
units) are in ``docs/conventions.md``.
"""

from __future__ import annotations

from ._lazy import lazy_exports

# Imported on first use, so that ``import relax.units`` does not import the pipeline and scipy.
__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "calibrate": "relax.calibrate",
        "CalibrationData": "relax.data",
        "ConvergenceWarning": "relax.errors",
        "DegeneracyWarning": "relax.errors",
        "DegenerateMotionError": "relax.errors",
        "InconsistentDataWarning": "relax.errors",
        "InitializerFallbackWarning": "relax.errors",
        "ReorthonormalisedWarning": "relax.errors",
        "SDPWarning": "relax.errors",
        "Estimate": "relax.estimate",
        "load": "relax.io",
        "load_nao": "relax.io",
        "save": "relax.io",
        "b_errors": "relax.metrics",
        "pose_errors": "relax.metrics",
        "summarize_b_errors": "relax.metrics",
        "NoiseModel": "relax.noise",
        "DataReport": "relax.quality",
        "check_data": "relax.quality",
        "refine": "relax.refiner",
        "Initializer": "relax.registry",
        "Requirements": "relax.registry",
        "get_initializer": "relax.registry",
        "initializers": "relax.registry",
        "register_initializer": "relax.registry",
    },
)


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
