r"""Is this answer the global optimum? A certificate for any estimate, without solving an SDP.

:func:`certify_rotations` takes the rotations of any estimate (for example an
LM result), moves them to the nearest stationary point of the rotation cost
(n-independent local steps on the fixed-size cost matrix), solves the
stationarity conditions for the Lagrange multipliers (minimum-norm solution)
and checks the certificate matrix's extreme eigenvalue
(:mod:`relax.sdp.certificate`). A positive answer proves global optimality;
a negative one is inconclusive (another choice of multipliers might succeed;
the SDP initializers then decide).

The certified problem is the rotation cost
:math:`\sum_i \|R_{A_i} R_X R_{B_i} - R_Y R_{C_i} R_Z\|_F^2` (``problem="joint"``),
or the same with R_Z fixed at the estimate's (``problem="conditional"``). An
estimate refined with another objective (the ML refiner) sits close to, not
at, this cost's optimum: ``estimate_cost`` and ``estimate_gap_relative`` say
how far.
"""

from __future__ import annotations

import time

import numpy as np

from ..quaternion import quaternion_from_matrix
from .certificate import (
    COST_FLOOR,
    DEFAULT_TOL,
    conditional_certificate,
    improve_joint_certificate,
    joint_certificate,
    summarize,
)
from .conditional import (
    conditional_cost_matrix,
    constraint_matrices,
    cost_matrix_19,
    newton_xy,
    stack,
)
from .joint import maximize_product
from .lift import cost_matrix, rotation_cost
from .solver import single_thread

__all__ = ["certify_rotations", "PROBLEMS"]

PROBLEMS = ("joint", "conditional")


def certify_rotations(
    data, estimate, problem="joint", tol=DEFAULT_TOL, local=True, search=True
) -> dict:
    """A-posteriori certificate of an estimate's rotations.

    Parameters
    ----------
    data : CalibrationData
    estimate : Estimate
    problem : {"joint", "conditional"}
    tol : float
        Relative gap accepted as a certificate.
    local : bool
        First move to the nearest stationary point of the rotation cost
        (needed for exact multipliers unless the estimate already is one).
    search : bool
        Joint problem: when the minimum-norm multipliers fail, search the
        stationary multipliers for a PSD certificate (a few L-BFGS steps,
        :func:`relax.sdp.certificate.improve_joint_certificate`).

    Returns
    -------
    dict
        ``certified``, ``lower_bound``, ``gap``, ``gap_relative``, ``tolerance``
        (of the local optimum ``local_cost``), ``estimate_cost``,
        ``estimate_gap_relative``, ``certificate_time_s``.
    """
    if problem not in PROBLEMS:
        raise ValueError(f"Expected `problem` to be one of {PROBLEMS}, got {problem!r}")
    t0 = time.perf_counter()
    n = data.n
    R = [np.asarray(T, float)[:3, :3] for T in estimate.transforms]
    est_cost = rotation_cost(data.A, data.B, data.C, *R)
    with single_thread():
        if problem == "joint":
            W = cost_matrix(data.A, data.B, data.C)
            factors = [quaternion_from_matrix(r) for r in R]
            if local:
                factors, _ = maximize_product(W, factors)
            u = np.kron(np.kron(*factors[:2]), factors[2])
            cert = joint_certificate(W, u, n)
            if search and not summarize(cert["cost"], cert["lower_bound"], n, tol)["certified"]:
                cert = max(
                    cert,
                    improve_joint_certificate(W, u, n, cert["mu"]),
                    key=lambda c: c["lower_bound"],
                )
        else:
            K = conditional_cost_matrix(data.A, data.B, data.C, R[2])
            RX, RY = newton_xy(K, R[0], R[1])[:2] if local else (R[0], R[1])
            cert = conditional_certificate(
                cost_matrix_19(K, n), constraint_matrices(), stack(RX, RY), n
            )
    out = summarize(cert["cost"], cert["lower_bound"], n, tol, seconds=time.perf_counter() - t0)
    out.update(
        problem=problem,
        local_cost=float(cert["cost"]),
        estimate_cost=est_cost,
        estimate_gap_relative=float(
            (est_cost - cert["lower_bound"]) / max(est_cost, COST_FLOOR * n)
        ),
        multipliers="minimum-norm solution of the stationarity conditions"
        + (", then a search among the stationary ones" if "search" in cert else ""),
    )
    return out
