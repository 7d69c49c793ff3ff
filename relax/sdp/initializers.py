r"""The ``"sdp"`` initializer and the conditional relaxation behind ``"sdp-xy"``.

``"sdp-xy"`` itself is registered from :mod:`baselines.sdp_xy`, which supplies the hand-eye Z0
step that :func:`conditional_sdp` takes from its caller.

Pipeline (both): reduce the data to the fixed-size cost matrix, solve the
relaxation, round (leading eigenvector, projection to SO(3)), refine the
rotation cost locally from the rounded point, solve the translations by least
squares (:func:`relax.translation.solve_translations`), and recompute the lower
bound at the refined rotations (:mod:`relax.sdp.certificate`). ``certified`` is
claimed only from that recomputed bound, never from the solver's status.

Failure handling: when no certificate is obtained and the solver did not
succeed (not installed, not converged, inaccurate, infeasible), the fall-back
initializer (``"kron"`` for ``"sdp"``, ``"dq"`` for ``"sdp-xy"``; only when it is
registered) is run, its rotations refined the same way, the estimate with the
lower rotation cost is returned, and ``diagnostics["fallback"]`` and a
:class:`SDPWarning` say so. An uncertified answer is always flagged
(``certified: False``, a warning, and the gap).
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from ..errors import SDPWarning
from ..estimate import Estimate
from ..refiner import refine
from ..registry import Initializer, Requirements, initializers
from ..translation import solve_translations
from .certificate import DEFAULT_TOL, conditional_certificate, joint_certificate, summarize
from .rounding import LIFT, check_joint

# The relaxations (and scipy.sparse) are imported where an SDP runs: the registry loads this module
# whenever it reads the entry points, `axbycz calibrate` with a hand-eye group included.

__all__ = ["joint_sdp_initializer", "conditional_sdp", "MIN_MEASUREMENTS", "INITIALIZER"]

MIN_MEASUREMENTS = 3
COST = "sum_i ||R_A R_X R_B - R_Y R_C R_Z||_F^2 (rotation cost)"


def _check(data, name):
    check_joint(data, f"init {name!r}", MIN_MEASUREMENTS)


def _fallback(name, data, options):
    """Run a registered fall-back initializer, or explain why not."""
    available = initializers()
    if name not in available:
        return None, f"fall-back {name!r} is not registered"
    try:
        return available[name](data, **options), None
    except (ValueError, ImportError, np.linalg.LinAlgError) as exc:
        return None, f"fall-back {name!r} failed: {exc}"


def _finish(diag, tol, n, refined_cost, bound):
    from .solver import SOLVED

    diag.update(summarize(refined_cost, bound, n, tol))
    diag["refined_cost"] = float(refined_cost)
    if diag.get("status") != SOLVED and diag["certified"]:
        msg = (
            f"{diag['problem']} relaxation: solver status {diag.get('status')!r} "
            f"({diag.get('solver_error') or diag.get('solver_status')}); "
            f"the certificate rests on the lower bound recomputed from the multipliers "
            f"(relative gap {diag['gap_relative']:.3g})"
        )
        diag.setdefault("warnings", []).append(msg)
        warnings.warn(msg, SDPWarning, stacklevel=3)
    if not diag["certified"]:
        msg = (
            f"{diag['problem']} relaxation: no certificate "
            f"(relative gap {diag['gap_relative']:.3g} > {tol:g}, "
            f"solver status {diag.get('status')!r}); the estimate may be a local optimum"
        )
        diag.setdefault("warnings", []).append(msg)
        warnings.warn(msg, SDPWarning, stacklevel=3)
    return diag


# --- joint ----------------------------------------------------------------------------------


def _refine_joint(data, RX, RY, RZ):
    """Local refinement of the rotation cost (the shared refiner's two-stage objective)."""
    X, Y, Z = solve_translations(data.A, data.B, data.C, RX, RY, RZ)
    out = refine(data, Estimate(X, Y, Z, method="sdp"), objective="two-stage")
    return out.transforms, out.diagnostics


def joint_sdp_initializer(
    data, method="certify", tol=DEFAULT_TOL, fallback="kron", fallback_options=None
):
    """All three rotations from the joint relaxation (no hand-eye group), then translations.

    Parameters
    ----------
    data : CalibrationData
    method : {"certify", "clarabel"}
        How the relaxation is solved (see :mod:`relax.sdp.joint`).
    tol : float
        Relative gap accepted as a certificate.
    fallback : str or None
        Initializer tried when the relaxation fails without a certificate.

    Returns
    -------
    Estimate
        ``method="sdp"``; diagnostics: solver, status, solver_time_s, time_s,
        eigenvalue_ratio, lower_bound, rounded_cost, refined_cost, gap,
        gap_relative, certified, tolerance, and fallback when one was used.
    """
    from .joint import solve_joint
    from .lift import cost_matrix, product_vector, rotation_cost
    from .solver import SOLVED, single_thread

    _check(data, "sdp")
    t0 = time.perf_counter()
    n = data.n
    W = cost_matrix(data.A, data.B, data.C)
    rec = solve_joint(W, n, method=method, tol=tol)
    (X, Y, Z), rdiag = _refine_joint(data, *rec["rotations"])
    R = [T[:3, :3] for T in (X, Y, Z)]
    refined_cost = rotation_cost(data.A, data.B, data.C, *R)
    with single_thread():
        cert = joint_certificate(W, product_vector(*R), n, rec["mu"])
    bound = max(rec["lower_bound"], cert["lower_bound"])
    diag = {
        "problem": "joint",
        "cost": COST,
        "relaxation": "quaternion-tensor lift (64 x 64, 1000 moments)",
        "solver": rec.get("solver"),
        "status": rec.get("status", "failed"),
        "solver_status": rec.get("solver_status"),
        "iterations": rec.get("iterations"),
        "solver_time_s": rec.get("solver_time_s"),
        "interior_point": rec["interior_point"],
        "eigenvalue_ratio": rec.get("eigenvalue_ratio"),
        "rounded_cost": rec["rounded_cost"],
        "relaxation_cost": rec["cost"],
        "refiner_nfev": rdiag.get("nfev"),
        "attempts": [{k: v for k, v in a.items()} for a in rec["attempts"]],
    }
    if "solver_error" in rec:
        diag["solver_error"] = rec["solver_error"]
    if "fallback" in rec:
        diag["fallback"] = {"to": rec["fallback"], "reason": rec.get("solver_error"), "used": True}
    _finish(diag, tol, n, refined_cost, bound)
    if (
        not diag["certified"]
        and fallback
        and (rec.get("status") != SOLVED or "solver_error" in rec)
    ):
        fb, why = _fallback(fallback, data, fallback_options or {})
        diag["fallback"] = {
            "to": fallback,
            "reason": f"solver status {diag['status']!r}, no certificate",
            "previous": diag.get("fallback"),
        }
        if fb is None:
            diag["fallback"]["result"] = why
        else:
            (Xf, Yf, Zf), _ = _refine_joint(data, *(T[:3, :3] for T in fb.transforms))
            Rf = [T[:3, :3] for T in (Xf, Yf, Zf)]
            fb_cost = rotation_cost(data.A, data.B, data.C, *Rf)
            with single_thread():
                fb_cert = joint_certificate(W, product_vector(*Rf), n, rec["mu"])
            diag["fallback"].update(cost=fb_cost, used=bool(fb_cost < refined_cost))
            if fb_cost < refined_cost:
                X, Y, Z = Xf, Yf, Zf
                diag["certified"] = False
                _finish(diag, tol, n, fb_cost, max(bound, fb_cert["lower_bound"]))
        warnings.warn(
            f"init 'sdp': fell back to {fallback!r} ({diag['fallback']})", SDPWarning, stacklevel=2
        )
    return Estimate(X, Y, Z, method="sdp", wall_time=time.perf_counter() - t0, diagnostics=diag)


# --- conditional ----------------------------------------------------------------------------


def conditional_sdp(data, z_step, tol=DEFAULT_TOL, fallback="dq"):
    """R_X, R_Y from the conditional relaxation given the caller's Z0.

    Parameters
    ----------
    data : CalibrationData
    z_step : callable
        ``z_step(data) -> (Z, source)``: Z0 (ndarray, shape (4, 4)), whose rotation is kept
        (the translations of all three transforms are then solved by least squares), and a
        word for where it came from (recorded as ``diagnostics["Z0"]``). Run after the
        measurement count is checked, inside the timed section.
    tol : float
        Relative gap accepted as a certificate.
    fallback : str or None
        Initializer used when the solver fails without a certificate.

    Returns
    -------
    Estimate
        ``method="sdp-xy"``; diagnostics as for :func:`joint_sdp_initializer`,
        the bound being that of the conditional problem (R_Z fixed).
    """
    from .conditional import (
        conditional_cost_matrix,
        constraint_matrices,
        cost_matrix_19,
        newton_xy,
        solve_conditional,
        stack,
    )
    from .lift import rotation_cost
    from .solver import SOLVED, single_thread

    _check(data, "sdp-xy")
    t0 = time.perf_counter()
    Z, source = z_step(data)
    RZ = Z[:3, :3]
    n = data.n
    K = conditional_cost_matrix(data.A, data.B, data.C, RZ)
    diag = {
        "problem": "conditional",
        "cost": COST + " with R_Z fixed",
        "Z0": source,
        "relaxation": "Shor relaxation in [h; vec R_X; vec R_Y] (19 x 19, 41 constraints)",
    }
    try:
        rec = solve_conditional(K, n, tol=tol)
    except ImportError as exc:
        rec = None
        diag.update(
            solver="clarabel", status="missing", solver_error=f"Clarabel is not installed ({exc})"
        )
    if rec is not None:
        RX, RY = rec["rotations"]
        diag.update(
            {
                k: rec[k]
                for k in (
                    "solver",
                    "status",
                    "solver_status",
                    "iterations",
                    "solver_time_s",
                    "eigenvalue_ratio",
                    "rounded_cost",
                    "solver_dual_objective",
                    "newton_iterations",
                )
            }
        )
        bound = rec["lower_bound"]
    else:
        # No relaxation: the dq closed form's rotations, refined locally, still get the
        # a-posteriori check.
        bound = -np.inf
        RX = RY = None
    if RX is None or (diag["status"] != SOLVED and not rec["certified"]):
        fb, why = (
            (None, "no fall-back requested")
            if not fallback
            else _fallback(fallback, data, {"Z": Z})
        )
        diag["fallback"] = {"to": fallback, "reason": f"solver status {diag['status']!r}"}
        if fb is not None:
            RXf, RYf, _ = newton_xy(K, fb.X[:3, :3], fb.Y[:3, :3])
            if (
                RX is None
                or n * (stack(RXf, RYf) @ cost_matrix_19(K, n) @ stack(RXf, RYf)) < rec["cost"]
            ):
                RX, RY = RXf, RYf
                diag["fallback"]["used"] = True
        else:
            diag["fallback"]["result"] = why
        warnings.warn(f"init 'sdp-xy': fall-back ({diag['fallback']})", SDPWarning, stacklevel=2)
        if RX is None:
            raise ValueError(
                f"init 'sdp-xy': the relaxation could not be solved ({diag.get('solver_error')}) "
                f"and {diag['fallback'].get('result', 'no fall-back')}"
            )
    with single_thread():
        cert = conditional_certificate(
            cost_matrix_19(K, n), constraint_matrices(), stack(RX, RY), n
        )
    X, Y, Zt = solve_translations(data.A, data.B, data.C, RX, RY, RZ)
    refined_cost = rotation_cost(data.A, data.B, data.C, RX, RY, RZ)
    _finish(diag, tol, n, refined_cost, max(bound, cert["lower_bound"]))
    return Estimate(X, Y, Zt, method="sdp-xy", wall_time=time.perf_counter() - t0, diagnostics=diag)


#: The ``"sdp"`` entry of the initializer registry (entry point ``axbycz.initializers``).
INITIALIZER = Initializer(
    "sdp",
    joint_sdp_initializer,
    "SDP relaxation of the joint rotation problem (certifiable), then translations and refinement",
    "Shor relaxation; cf. Giamou et al., RA-L 4(2), 2019 and Wise et al., MFI 2020",
    Requirements(min_measurements=MIN_MEASUREMENTS),
    # init="auto" without a hand-eye group: joint measurements alone, and a certificate.
    auto_rank=10,
    # A consensus subset needs a hypothesis, not a certificate: the rounding alone, milliseconds.
    consensus=LIFT,
)
