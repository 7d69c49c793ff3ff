"""What :attr:`relax.Estimate.diagnostics` carries for the other layers: typed, documented records.

``diagnostics`` is a plain dict (it is written as JSON by :meth:`relax.Estimate.to_dict`); the
keys that ``uncertainty``, ``studies``, the command line and users read are documented here as
:class:`typing.TypedDict` records, each key with its type. Which record an estimate carries
depends on how it was made:

- :class:`RefineDiagnostics`: an estimate of :func:`relax.refine` (the shared refiner);
- :class:`CalibrateDiagnostics`: one of :func:`relax.calibrate` with ``refine=True`` (the
  refiner's keys, the initializer's diagnostics and the checks of the result);
- :class:`UnrefinedDiagnostics`: one of :func:`relax.calibrate` with ``refine=False`` (the
  initializer's own keys and the consistency check);
- :class:`CertificateDiagnostics`: one of the SDP initializers (``init="sdp"``, ``"sdp-xy"``);
- :class:`SE3CertificateRecord`: ``diagnostics["certificate"]["se3"]``, the whole-estimate
  certificate (``axbycz calibrate FILE --certify se3``, :func:`relax.sdp.se3_relax.certify_se3`).

Records are total where a key is always present; ``NotRequired`` marks the keys that depend on
the options (the objective, a robust loss, a far start). Producers may add keys of their own;
:func:`conformance_errors` checks a mapping against a record, recursively, so that a producer
drifting from what its readers expect fails a test. The accessors (:func:`noise_model`,
:func:`inlier_flags`) are the reads that are not a plain key look-up.
"""

# No ``from __future__ import annotations`` here: TypedDict sees NotRequired only in evaluated
# annotations (with strings every key would count as required).
import types
import typing
from typing import Any, NotRequired, TypedDict

import numpy as np

from .noise import NoiseModel

__all__ = [
    "NOISE_UNITS",
    "NoiseRecord",
    "FarStartRecord",
    "RefineDiagnostics",
    "ConsistencyRecord",
    "MotionSpreadRecord",
    "FindingRecord",
    "PredictedSdRecord",
    "IdentifiabilityRecord",
    "ScalesRecord",
    "ConsensusRecord",
    "RobustRecord",
    "InitChoiceRecord",
    "CalibrateDiagnostics",
    "UnrefinedDiagnostics",
    "CertificateDiagnostics",
    "SE3CertificateRecord",
    "noise_model",
    "inlier_flags",
    "conformance_errors",
]

#: The ``units`` of a noise record: what its ``B``, ``A`` and ``C`` pairs are.
NOISE_UNITS = "rad, m (per-axis standard deviations)"


class NoiseRecord(TypedDict):
    """``diagnostics["noise"]``: the noise model the ML refiner used (given or estimated).

    ``B``, ``A``, ``C`` are :meth:`relax.noise.NoiseModel.to_dict`'s (read back with
    :func:`noise_model`).
    """

    #: B's per-axis (rotation rad, translation m) standard deviations.
    B: list[float]
    #: A's, or None when A is taken as exact.
    A: list[float] | None
    #: C's, or None when C is taken as exact.
    C: list[float] | None
    #: Whether the scales were estimated from the data (else given).
    estimated: bool
    #: What was estimated (``"B"``, ``"ABC"``), None when the model was given.
    estimated_components: str | None
    #: :data:`NOISE_UNITS`.
    units: str
    #: ``B[0]`` in degrees.
    B_rotation_deg: float
    #: ``B[1]`` in millimetres.
    B_translation_mm: float


class FarStartRecord(TypedDict):
    """``diagnostics["far_start"]``: the ML refiner started far off and took two routes."""

    #: Median residual rotation at the start (degrees).
    median_residual_deg: float
    #: The two routes' scores (start, chordal), lower is better.
    score: list[float]
    #: Which end was kept: ``"start"`` or ``"chordal"``.
    kept: str
    #: ``"cost"`` (given noise model) or ``"profiled_nll"`` (estimated scales).
    score_kind: str


class RefineDiagnostics(TypedDict):
    """Diagnostics of an estimate of :func:`relax.refine`."""

    #: Residual evaluations (all runs).
    nfev: int
    #: Jacobian evaluations.
    njev: int
    #: Solver iterations.
    iterations: int
    #: Cost at the start.
    initial_cost: float
    #: Cost at the end.
    cost: float
    #: The solver's stop reason (code).
    status: int
    #: The stop reason in words.
    message: str
    #: Whether the stop rule was met (else the evaluation cap was hit).
    converged: bool
    #: The last predicted decrease of the cost.
    decrement: float
    #: ``"manifold"`` or ``"scipy"``.
    solver: str
    #: ``"ml"``, ``"frobenius"`` or ``"two-stage"``.
    objective: str
    #: ``"ml"``: the noise model used.
    noise: NotRequired[NoiseRecord]
    #: ``"ml"`` with estimated noise (``"auto"``): the score statistic for A or C noise.
    abc_score: NotRequired[float]
    #: ``"ml"`` from a far start.
    far_start: NotRequired[FarStartRecord]
    #: ``"frobenius"``: metres per unit of rotation-matrix entry.
    length_scale: NotRequired[float]
    #: The rows fitted: ``{"joint": n, "held_still": k}`` (the paired held-still rows of
    #: ``CalibrationData.measurements``; 0 for ``"frobenius"`` and ``"two-stage"``).
    rows: NotRequired[dict]


class ConsistencyRecord(TypedDict):
    """``diagnostics["consistency"]``: the residuals against plausible (or the given) noise."""

    median_rotation_deg: float
    median_translation_mm: float
    rms_rotation_deg: float
    rms_translation_mm: float
    #: Fraction of the rows judged that are flagged as inliers.
    inlier_fraction: float
    #: The rows judged, those the fit used: ``{"joint": n, "held_still": k, "n": N}``
    #: (:func:`relax.diagnostics.consistency.fitted_rows`).
    rows: dict
    #: ``"given"`` or ``"plausible default"``: what the residuals were compared with.
    noise: str
    #: Whether some X, Y, Z explains the data.
    consistent: bool
    #: The verdict in words (why not, when not).
    message: str
    #: The message without its advice to run ``axbycz check``.
    reason: NotRequired[str]
    #: Plausible default: the limits on the median residuals.
    limit_rotation_deg: NotRequired[float]
    limit_translation_mm: NotRequired[float]
    #: Given noise: the median whitened residual norm and its limit.
    median_whitened: NotRequired[float]
    limit_whitened: NotRequired[float]


class MotionSpreadRecord(TypedDict):
    """One group's motion spread (:class:`relax.diagnostics.MotionSpread`)."""

    #: RMS rotation about the principal axes (degrees, descending), 3 entries.
    rotation_deg: list[float]
    #: The principal axes (rows), 3 x 3.
    axes: list[list[float]]
    #: RMS spread of the translations along their principal directions (mm), 3 entries.
    translation_mm: list[float]
    n: int


class FindingRecord(TypedDict):
    """One finding of the identifiability checks."""

    #: ``"error"``, ``"warning"`` or ``"note"``.
    level: str
    #: What it is about (for example ``"Z rotation"``).
    what: str
    message: str


class PredictedSdRecord(TypedDict):
    """Predicted standard deviations of one unknown along its principal directions."""

    rotation_deg: np.ndarray
    rotation_axes: np.ndarray
    translation_mm: np.ndarray
    translation_axes: np.ndarray


class IdentifiabilityRecord(TypedDict):
    """``diagnostics["identifiability"]`` (``relax.diagnostics.IdentifiabilityReport.to_dict``)."""

    #: Motion spreads by group (``"A"``, ``"C"``, ``"C_he[0]"``, ...).
    spreads: dict[str, MotionSpreadRecord]
    findings: list[FindingRecord]
    #: Of the linearised problem, at the estimate.
    singular_values: NotRequired[list[float]]
    condition: NotRequired[float]
    null_space_dim: NotRequired[int]
    #: By unknown (``"X"``, ``"Y"``, ``"Z"``), when enough inliers remain to predict it.
    predicted_sd: NotRequired[dict[str, PredictedSdRecord]]


class ScalesRecord(TypedDict):
    """``diagnostics["robust"]["scales"]``: the noise scales the robust stage whitened with."""

    rotation_rad: float
    translation_m: float
    A: tuple[float, float] | None
    C: tuple[float, float] | None
    #: Whether they were estimated (robustly) from the data.
    estimated: bool


class ConsensusRecord(TypedDict):
    """``diagnostics["robust"]["consensus"]``: the consensus (RANSAC) stage."""

    trials: int
    failed_subsets: int
    subset_size: int
    #: The initializer fitted to each subset.
    init: str
    best_median_score: float
    #: Inlier flags of the best hypothesis, shape (N,): the rows of ``data.measurements()``.
    inliers: np.ndarray
    wall_time_s: float


class RobustRecord(TypedDict):
    """``diagnostics["robust"]``: robust estimation (``calibrate(robust=...)``)."""

    #: Inlier flags, shape (N,), one per row of ``CalibrationData.measurements()`` (the joint
    #: rows, then the paired held-still rows; also ``diagnostics["inliers"]``).
    inliers: np.ndarray
    n_inliers: int
    scales: ScalesRecord
    #: What the flags and weights index: ``{"joint": n, "held_still": k, "order": ...}``
    #: (N = n + k; :data:`relax.robust.ROWS_ORDER`).
    rows: dict
    #: A consensus stage ran.
    consensus: NotRequired[ConsensusRecord]
    #: A loss ran (``"huber"``, ``"cauchy"``): its tuning constant, final weights (N,), ...
    loss: NotRequired[str]
    tuning: NotRequired[float]
    weights: NotRequired[np.ndarray]
    iterations: NotRequired[int]
    final_refit: NotRequired[bool]
    wall_time_s: NotRequired[float]


class InitChoiceRecord(TypedDict):
    """``diagnostics["init_choice"]``: which initializer :func:`relax.calibrate` ran, and why.

    With ``init="auto"`` the rule of :func:`relax.registry.auto_plan`: the candidates with a
    declared ``auto_rank``, lowest first, skipping those whose :class:`relax.registry.Requirements`
    the data do not meet, the next one tried when one fails.
    """

    #: ``init`` as given (``"auto"`` or a registered name).
    requested: str
    #: The initializer whose estimate was refined.
    used: str
    #: Why, in words (the candidates skipped or failed before it; "named by the caller").
    reason: str
    #: ``{"name", "reason"}`` per candidate whose requirements the data do not meet.
    skipped: list[dict[str, str]]
    #: ``{"name", "reason"}`` per eligible candidate that raised (each one also warned).
    failed: list[dict[str, str]]
    #: ``init_options`` keys the used initializer does not take (``"auto"`` only).
    options_ignored: list[str]


class CalibrateDiagnostics(RefineDiagnostics):
    """Diagnostics of :func:`relax.calibrate` with ``refine=True``."""

    #: The initializer's own diagnostics (method-specific).
    init: dict[str, Any]
    #: Which initializer ran and why.
    init_choice: InitChoiceRecord
    consistency: ConsistencyRecord
    identifiability: IdentifiabilityRecord
    #: ``robust=...``: the robust stage.
    robust: NotRequired[RobustRecord]
    #: ``robust=...``: each measurement row's inlier flag, shape (N,): the joint rows, then the
    #: paired held-still rows of ``CalibrationData.measurements()`` (read with
    #: :func:`inlier_flags`).
    inliers: NotRequired[np.ndarray]


class UnrefinedDiagnostics(TypedDict):
    """Diagnostics of :func:`relax.calibrate` with ``refine=False``: the initializer's, and this."""

    consistency: ConsistencyRecord
    init_choice: InitChoiceRecord


class CertificateDiagnostics(TypedDict):
    """Diagnostics of an SDP initializer (:mod:`relax.sdp`): the relaxation and its certificate."""

    #: Whether the rotations are certified globally optimal.
    certified: bool
    #: The solve's outcome (``"optimal"``, ...).
    status: str
    #: Rotation cost of the refined rounding, and the certified lower bound under it.
    refined_cost: float
    lower_bound: float
    #: ``refined_cost - lower_bound``, absolute and relative.
    gap: float
    gap_relative: float
    #: Whether an interior-point solve ran (else the certificate alone).
    interior_point: NotRequired[bool]
    #: The closed form used when the relaxation failed.
    fallback: NotRequired[dict[str, Any]]


class SE3CertificateRecord(TypedDict):
    """``diagnostics["certificate"]["se3"]``: the SE(3) surrogate's certificate, and the estimate.

    The surrogate (:mod:`relax.sdp.se3_relax`) is weighted by the refiner's noise model at the
    estimate, normalised (``weight_scale``); the estimate is polished to the surrogate's local
    optimum, whose global optimality is then certified by Lagrange multipliers (the bound is
    recomputed from them, never a solver's word). ``tight`` is about the polished point;
    ``estimate_in_basin`` about the estimate (:mod:`relax.sdp.se3_verdict`).
    """

    #: Certified lower bound on the surrogate over every X, Y, Z (translations within radius_m).
    bound: float
    #: The surrogate (normalised weights) at its polished local optimum.
    cost: float
    #: ``cost - bound`` and ``(cost - bound) / cost`` (no floor).
    gap: float
    relative_gap: float
    #: ``gap <= 1e-6 cost + rounding`` (and the bound not above the cost by more).
    tight: bool
    #: Tight only thanks to the rounding allowance (a cost of rounding size: exact fits).
    tight_by_rounding: bool
    #: Why not tight, in words (None when tight).
    reason: str | None
    #: Whether every pose's rotation and translation difference between the estimate and the
    #: certified optimum lies within the estimate's own 95 % Laplace region (False when not
    #: tight), the largest block's Mahalanobis distance and the threshold (None when not tight).
    estimate_in_basin: bool
    basin_mahalanobis: float | None
    basin_threshold: float | None
    #: Largest rotation (deg) and translation (mm) difference of X, Y, Z between the certified
    #: optimum and the estimate.
    distance_deg: float
    distance_mm: float
    #: ``"dual check"`` (multipliers of stationarity) or ``"sdp"`` (the full relaxation).
    method: str
    #: The constraint set of the lift (``"redundant"`` by default) and its number of rows.
    constraints: str
    constraint_rows: int
    #: Smallest eigenvalue of the balanced certificate matrix on the complement of the optimum
    #: (>= 0: a certificate), and the eigendecompositions the multiplier search used.
    reduced_eigenvalue: float
    evaluations: int
    #: Rounding size of the bound's arithmetic (same units as the cost), and over the cost.
    rounding: float
    rounding_relative: float
    #: The common scale the weights were divided by: ``cost * weight_scale**2`` is the surrogate
    #: in the noise model's units.
    weight_scale: float
    #: The noise components at the refiner's floor, in words (None when there are none).
    degenerate_weights: str | None
    polish_converged: bool
    check_time_s: float
    radius_m: float
    surrogate: str
    min_eigenvalue: NotRequired[float]
    multiplier_bound: NotRequired[float]
    consistent: NotRequired[bool]
    hidden_by_rounding: NotRequired[bool]
    cost_scale: NotRequired[float]
    polish_iterations: NotRequired[int]
    sdp_time_s: NotRequired[float | None]
    time_s: NotRequired[float]


def noise_model(estimate) -> NoiseModel | None:
    """The noise model the ML refiner used (``estimate.diagnostics["noise"]``), else None."""
    record = estimate.diagnostics.get("noise")
    return None if not record else NoiseModel.from_dict(record)


def inlier_flags(estimate, n: int) -> np.ndarray:
    """Each measurement row's inlier flag, shape (n,): ``diagnostics["inliers"]``, else all True.

    ``n`` is the number of rows of ``data.measurements()`` (``data.n_measurements``: the joint
    rows, then the paired held-still rows), which a robust fit's flags index.
    """
    flags = estimate.diagnostics.get("inliers")
    return np.ones(n, bool) if flags is None else np.asarray(flags, bool)


def conformance_errors(value, schema, where: str = "diagnostics") -> list[str]:
    """How ``value`` departs from the record type ``schema``, recursively; empty when it conforms.

    Parameters
    ----------
    value : object
    schema : type
        A record of this module, or a type built of ``dict[str, T]``, ``list[T]``, ``tuple``,
        ``T | None``, ``Any`` and classes.
    where : str
        The path of ``value``, for the messages.

    Returns
    -------
    list of str
        One message per missing key or value of the wrong type.
    """
    if typing.is_typeddict(schema):
        return _record_errors(value, schema, where)
    origin, args = typing.get_origin(schema), typing.get_args(schema)
    if schema is Any:
        return []
    if origin in (types.UnionType, typing.Union):
        found = [conformance_errors(value, option, where) for option in args]
        return [] if any(not f for f in found) else min(found, key=len)
    if origin is None:
        return _class_errors(value, schema, where)
    if not isinstance(value, origin):
        return [_type_error(where, origin.__name__, value)]
    if origin is dict:
        items, hint = ((f"{where}[{k!r}]", v) for k, v in value.items()), args[1]
    elif origin is list:
        items, hint = ((f"{where}[{i}]", v) for i, v in enumerate(value)), args[0]
    else:
        return []
    return [e for path, v in items for e in conformance_errors(v, hint, path)]


def _record_errors(value, schema, where):
    if not isinstance(value, dict):
        return [_type_error(where, f"dict ({schema.__name__})", value)]
    hints = typing.get_type_hints(schema)
    errors = [
        f"Expected `{where}` to have the key {key!r} ({schema.__name__}), it has not"
        for key in sorted(schema.__required_keys__ - value.keys())
    ]
    for key in hints.keys() & value.keys():
        errors += conformance_errors(value[key], hints[key], f"{where}[{key!r}]")
    return errors


def _class_errors(value, cls, where):
    if cls is type(None):
        ok = value is None
    elif cls is float:
        ok = isinstance(value, (float, int)) and not isinstance(value, bool)
    elif cls is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    else:
        ok = isinstance(value, cls)
    return [] if ok else [_type_error(where, cls.__name__, value)]


def _type_error(where, expected, value):
    return f"Expected `{where}` to be of type {expected}, got {type(value).__name__}"
