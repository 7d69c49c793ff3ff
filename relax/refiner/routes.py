""":func:`refine`: argument checks, the routes from a start, and the far-start logic."""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import numpy as np

from ..data import CalibrationData
from ..errors import ConvergenceWarning
from ..estimate import Estimate
from ..noise import NoiseModel
from ..units import rad_to_deg
from .frobenius import FrobeniusProblem, TwoStageProblem
from .lm import StopReason, manifold_lm
from .minpack import minpack_lm
from .problem import Problem
from .scales import profiled_nll
from .tangent import ABC_SCORE_THRESHOLD, TangentProblem

__all__ = ["refine", "OBJECTIVES", "SOLVERS", "NOISE_ESTIMATES", "DEFAULT_NOISE", "FAR_START_DEG"]

OBJECTIVES = ("ml", "frobenius", "two-stage")
#: What ``noise=`` may ask to be estimated: B's two scales; also A's and C's rotation scales; or
#: ``"auto"``: B's, then A's and C's too when a score test finds them (see ``docs/noise-model.md``).
NOISE_ESTIMATES = ("auto", "B", "ABC")
#: What ``noise=None`` estimates.
DEFAULT_NOISE = "auto"
SOLVERS = ("manifold", "scipy")
#: From a start whose tangent residuals' median rotation exceeds this (degrees), the ``"ml"``
#: refiner also runs from the start's chordal (Frobenius) refinement and keeps the likelier end.
#: Noisy data from a closed form start at about 1 degree; 30 is far beyond any tracker's or
#: robot's noise.
FAR_START_DEG = 30.0
#: 6 n - 18 residual degrees of freedom must at least match the 4 variances of ``"ABC"``.
_ABC_MIN_MEASUREMENTS = 4


@dataclass
class _Options:
    """What every route of one :func:`refine` call shares."""

    data: CalibrationData
    noise: NoiseModel | str
    length_scale: float
    max_nfev: int
    sw: np.ndarray | None
    solver: str


@dataclass
class Route:
    """One refinement from a start.

    Attributes
    ----------
    Ts : ndarray, shape (3, 4, 4)
        Its end.
    diagnostics : dict
        The solver's, with the route's own entries.
    problem : Problem
        The problem it ended on.
    start_deg : float or None
        For ``"ml"``: the median residual rotation (degrees) at the start.
    """

    Ts: np.ndarray
    diagnostics: dict
    problem: Problem
    start_deg: float | None = None


def refine(
    data: CalibrationData,
    estimate: Estimate,
    objective="ml",
    noise=None,
    length_scale=1.0,
    max_nfev=200,
    weights=None,
    solver="manifold",
) -> Estimate:
    """Refine any estimate of X, Y, Z with Levenberg–Marquardt.

    Parameters
    ----------
    data : CalibrationData
        For ``"ml"``: every row of :meth:`~relax.data.CalibrationData.measurements` (the joint
        rows and the paired held-still rows) is a measurement. ``"frobenius"`` and
        ``"two-stage"``, as published, use the joint rows only.
    estimate : Estimate
        The starting point (from any initializer).
    objective : {"ml", "frobenius", "two-stage"}
        See :mod:`relax.refiner`.
    noise : NoiseModel or {"auto", "B", "ABC"}, optional
        For ``"ml"``: the noise scales, or what to estimate from the data
        jointly with X, Y, Z: B's per-axis rotation and translation scales
        (``"B"``), also A's and C's rotation scales (``"ABC"``; translation
        noise of A and C is not separable from B's and is counted in B's), or
        ``"auto"`` (``None``): ``"B"``, then ``"ABC"`` when a score test finds
        A or C noise (``diagnostics["abc_score"]``).
    length_scale : float
        For ``"frobenius"``: metres per unit of rotation-matrix entry.
    max_nfev : int
        Cap on residual evaluations (per pass for ``solver="scipy"``).
    weights : array_like, shape (n,) or (N,), optional
        Non-negative weight of each joint measurement's squared residual (for
        robust reweighting; 0 drops a measurement), the paired held-still rows
        weighing 1; or one weight per row of ``measurements()`` (N rows, ``"ml"``).
        With estimated scales they are frequency weights in
        :func:`relax.refiner.estimate_noise_scales`.
    solver : {"manifold", "scipy"}
        The hand-rolled manifold LM (default) or MINPACK's (reference).

    Returns
    -------
    Estimate
        ``method`` is ``"<initial>+<objective>"``; diagnostics hold the
        evaluations, initial and final cost, the stop reason, the rows fitted
        (``rows``: ``{"joint": n, "held_still": k}``) and, for ``"ml"``,
        the noise scales used (``diagnostics["noise"]``, estimated or given)
        and, from a far start (see :mod:`relax.refiner`), ``far_start``: the
        start's median residual rotation, the two routes' scores and which end
        was kept.

    Raises
    ------
    ValueError
        Bad arguments, fewer than 3 measurements, or ``noise="ABC"`` with fewer
        than 4 (``"auto"`` then stays with B's scales).

    Warns
    -----
    ConvergenceWarning
        When the refiner stops at ``max_nfev`` before its stop rule is met: its message
        advises a larger ``max_nfev``; its ``cli`` text, what the command line prints, the
        ``check`` command instead (no command has an evaluation cap).
    """
    noise = _checked(data, objective, noise, solver)
    max_nfev = int(max_nfev)
    if max_nfev < 1:
        raise ValueError(f"Expected `max_nfev` to be a positive integer, got {max_nfev}")
    t0 = time.perf_counter()
    T0 = np.stack(estimate.transforms)
    n_joint = data.n
    if objective == "ml":  # every paired row measures A X B = Y C Z (see relax.data)
        data = data.as_measurements()
    sw = _measurement_weights(weights, n_joint, data.n)
    used = _used(sw, data.n)
    if noise == "ABC" and used < _ABC_MIN_MEASUREMENTS:
        raise ValueError(
            f"Expected at least {_ABC_MIN_MEASUREMENTS} "
            f"{'joint measurements' if data.n == n_joint else 'measurements'} to estimate "
            f"A's and C's noise with `noise='ABC'` (6 n - 18 residual degrees of "
            f"freedom for 4 variances), got {used}"
        )
    options = _Options(data, noise, length_scale, max_nfev, sw, solver)
    route = _refine_from(options, T0, objective)
    if objective == "ml" and route.start_deg > FAR_START_DEG:
        route = _far_start(options, T0, route)
    diag = route.diagnostics
    if not diag["converged"]:
        warnings.warn(
            ConvergenceWarning(
                f"The refiner stopped before converging ({diag['message']}, {diag['nfev']} "
                f"evaluations): the estimate may not be the optimum",
                advice=f"pass a larger `max_nfev` (now {max_nfev}; an argument of relax.refine "
                f"and relax.calibrate) or check the data",
                # The command line has no evaluation cap to raise: what it can do is look.
                cli_advice="check the data with `axbycz check` (conventions, units, outliers)",
            ),
            stacklevel=2,
        )
    diag.update(route.problem.diagnostics())
    diag["objective"] = objective
    diag["rows"] = {"joint": n_joint, "held_still": data.n - n_joint}
    Ts = route.problem.complete(route.Ts)
    return Estimate(
        *Ts,
        method=f"{estimate.method}+{objective}",
        wall_time=time.perf_counter() - t0,
        diagnostics=diag,
        initial=estimate,
    )


def _checked(data, objective, noise, solver):
    """The arguments' checks; returns ``noise`` with its default filled in."""
    if objective not in OBJECTIVES:
        raise ValueError(f"Expected `objective` to be one of {OBJECTIVES}, got {objective!r}")
    if solver not in SOLVERS:
        raise ValueError(f"Expected `solver` to be one of {SOLVERS}, got {solver!r}")
    if noise is None:
        noise = DEFAULT_NOISE
    if not isinstance(noise, NoiseModel) and not (
        isinstance(noise, str) and noise in NOISE_ESTIMATES
    ):
        raise ValueError(
            f"Expected `noise` to be a NoiseModel, one of {NOISE_ESTIMATES} or None, got {noise!r}"
        )
    n = data.n_measurements if objective == "ml" else data.n
    if n < 3:
        what = "joint measurements" if n == data.n else "measurements (joint and held-still rows)"
        raise ValueError(f"Expected at least 3 {what} to refine X, Y, Z, got {n}")
    return noise


def _far_start(options, T0, direct):
    """Both routes from a far start, the likelier end kept.

    The tangent residuals' log map wraps at 180 degrees, so far from the optimum their landscape
    has false minima that the chordal (Frobenius) one lacks, and vice versa (studies: basin).
    """
    chordal = _refine_from(options, T0, "frobenius")
    alt = _refine_from(options, chordal.Ts, "ml")
    fixed = isinstance(options.noise, NoiseModel)
    if fixed:  # one fixed weighting: the costs compare directly
        score = [direct.diagnostics["cost"], alt.diagnostics["cost"]]
    else:  # scales estimated (B's, or also A's and C's): B's profiled likelihood compares them
        score = [profiled_nll(options.data, T, options.sw) for T in (direct.Ts, alt.Ts)]
    nfev = direct.diagnostics["nfev"] + chordal.diagnostics["nfev"] + alt.diagnostics["nfev"]
    kept = "chordal" if score[1] < score[0] else "start"
    route = alt if kept == "chordal" else direct
    route.diagnostics["nfev"] = nfev  # all three runs
    route.diagnostics["far_start"] = {
        "median_residual_deg": direct.start_deg,
        "score": score,
        "kept": kept,
        "score_kind": "cost" if fixed else "profiled_nll",
    }
    return Route(route.Ts, route.diagnostics, route.problem)


def _measurement_weights(weights, n_joint, n):
    """Square-root weights (n,) of the ``n`` measurements, or None.

    ``weights`` may also give the ``n_joint`` joint rows only (those ``measurements()`` puts
    first): the held-still rows then weigh 1.
    """
    if weights is None:
        return None
    w = np.asarray(weights, dtype=float)
    if w.shape == (n_joint,) and n > n_joint:
        w = np.concatenate([w, np.ones(n - n_joint)])
    if w.shape != (n,) or not np.all(np.isfinite(w)) or np.any(w < 0):
        expected = f"{n}" if n == n_joint else f"{n_joint} (joint rows) or {n} (all rows)"
        raise ValueError(
            f"Expected `weights` to be {expected} finite non-negative numbers, got shape {w.shape}"
        )
    if np.count_nonzero(w) < 3:
        raise ValueError(f"Expected at least 3 positive `weights`, got {np.count_nonzero(w)}")
    return np.sqrt(w)


def _used(sw, n):
    """Measurements with a positive weight."""
    return n if sw is None else int(np.count_nonzero(sw))


def _median_residual_angle(r, sw=None):
    """Median rotation angle (degrees) of tangent residuals ``r`` (n, 6), over the weighted rows."""
    angles = np.linalg.norm(r[:, :3], axis=1)
    return float(rad_to_deg(np.median(angles if sw is None else angles[sw > 0])))


def _problem(options, objective):
    if objective == "ml":
        return TangentProblem(options.data, options.noise, options.sw)
    if objective == "frobenius":
        return FrobeniusProblem(options.data, options.sw, length_scale=options.length_scale)
    return TwoStageProblem(options.data, options.sw)


def _solve(options, problem, T0, max_nfev, raw0=None):
    """The chosen solver from T0; ``raw0`` (the residuals at T0) is used by the manifold one."""
    if options.solver == "manifold":
        return manifold_lm(problem, T0, max_nfev, raw0=raw0)
    return minpack_lm(problem, T0, max_nfev)


def _refine_from(options, T0, objective):
    """One refinement from ``T0`` (3, 4, 4)."""
    problem = _problem(options, objective)
    if objective != "ml":
        result = _solve(options, problem, T0, options.max_nfev)
        return Route(result.Ts, result.info, problem)
    # The solver's first evaluation, read here too for how far the start is (no extra evaluation).
    raw0 = problem.evaluate(T0)
    start = _median_residual_angle(raw0[0], options.sw)
    if options.solver == "manifold":  # raw0 is the first of the max_nfev evaluations
        result = _solve(options, problem, T0, options.max_nfev - 1, raw0=raw0)
        result.info["nfev"] += 1
    else:
        result = _solve(options, problem, T0, options.max_nfev)
    route = Route(result.Ts, result.info, problem, start)
    if options.noise == "auto":
        route = _escalated(options, route)
    return route


def _escalated(options, route):
    """For ``"auto"``: B's scales first (cheap); A's and C's rotation scales too where a score test
    at the B-only fit asks for them."""
    first, problem = route.diagnostics, route.problem
    left = first["status"] == StopReason.LEFT_EARLY and first["solver"] == "manifold"
    stat = problem.final_score(route.Ts, left_early=left)
    first["abc_score"] = stat
    if stat <= ABC_SCORE_THRESHOLD or _used(options.sw, options.data.n) < _ABC_MIN_MEASUREMENTS:
        return route
    raw0 = problem.residuals_at(route.Ts) if options.solver == "manifold" else None
    abc = problem.with_components()
    result = _solve(options, abc, route.Ts, options.max_nfev, raw0=raw0)
    diag = result.info
    diag["nfev"] += first["nfev"]
    diag["initial_cost"] = first["initial_cost"]
    diag["abc_score"] = stat
    return Route(result.Ts, diag, abc, route.start_deg)
