r"""The ``"chain-sdp"`` initializer: the SDP relaxation of any chain's rotation problem.

Problem. For a chain ``left = right`` (:class:`relax.chain.Chain`) with at most two unknowns on
each side, none inverted,

.. math::

    \min_{R_U \in SO(3)} \sum_i \|R(\mathrm{left}_i) - R(\mathrm{right}_i)\|_F^2 = z^\top Q z,

with :math:`z = [h;\ \mathrm{vec} R_U\ (\text{every unknown});\ R_{U_1}\otimes R_{U_2}\
(\text{every side with two})]`, the rotation-only lift of
:class:`relax.sdp.chain_lift.ChainLift` (``translations=False``): 10 entries for
``"A X = X B"``, 19 for ``"A X B = Y"`` and ``"A X = Y B"``, 109 for ``"A X B = Y C Z"``, 199 for
``"A X B Y = Z C W D"``. Q (d x d) is formed once from the data, whatever n is.

Constraint set used (``constraints="redundant"``, the default; counts from
:meth:`ChainLift.constraints`): :math:`h^2 = 1`; for every unknown the orthogonality of rows and
columns and the handedness of the columns (20 rows each); for every product block the linking
:math:`h\,p_{abcd} = (R_{U_1})_{ab}(R_{U_2})_{cd}` (81), the commutation of its entries, the
orthogonality of both rotations carried into it and its quadratic forms (2052 more), the
families of :mod:`relax.sdp.se3_lift` indexed by the chain's unknowns. ``"default"`` drops the
redundant families. 21 rows for ``"A X = X B"``, 41 for two unknowns, 4347 (default 243) for
``"A X B Y = Z C W D"``.

Relaxation: the Shor relaxation in its dual (Lagrangian) form,
:math:`\max \nu` s.t. :math:`Q - \nu E_{00} - \sum_k \theta_k A_k \succeq 0`, solved by SCS
(:func:`relax.sdp.solver.solve_conic_scs`; one d x d PSD cone, the constraint rows as
variables). The primal moment matrix (SCS's dual variable) is rounded: its leading eigenvector
scaled to :math:`h = 1`, each rotation block projected onto SO(3); the rotations are then
polished to the rotation cost's local optimum and certified a posteriori (the bound recomputed
from multipliers at the polished point, :func:`relax.sdp.se3_relax.lifted_check`; never the
solver's status). ``method="certify"`` (the default) first tries the linear closed form's rotations
(:mod:`relax.chain.linear`) as the candidate and solves the SDP only when they do not certify.
The translations then follow by linear least squares
(:func:`relax.chain.linear.solve_translations`), and :func:`relax.chain.calibrate_chain` refines
the whole by ML.

On noise-free data the cost is zero at the truth and the rounding returns it (exact after the
refiner to 1e-9, tested for ``"A X B = Y"``, ``"A X = Y B"``, ``"A X = X B"`` and
``"A X B Y = Z C W D"``).
"""

from __future__ import annotations

import time

import numpy as np

from ..chain.calibrate import chain_data
from ..chain.estimate import ChainEstimate
from ..chain.linear import linear_closed_form, solve_translations
from ..chain.model import Chain
from ..errors import DegenerateMotionError
from ..registry import Initializer, Requirements

__all__ = ["chain_sdp", "solve_relaxation", "CHAIN_SDP", "METHODS", "TOL"]

METHODS = ("scs", "certify")
#: Relative gap accepted as a certificate of the rotation problem (as :mod:`relax.sdp`).
TOL = 1e-4
#: Workspace radius of the bound (the rotation lift has no translation: unused but required).
_RADIUS = 1.0


def solve_relaxation(Q, A, eps=1e-8, max_iters=20000):
    """The Shor relaxation's dual form through SCS (module docstring).

    Parameters
    ----------
    Q : ndarray, shape (d, d)
    A : scipy.sparse matrix, shape (k, d * d)
        Constraint rows, row 0 ``h^2 = 1``.

    Returns
    -------
    V : ndarray, shape (d, d)
        The primal moment matrix.
    record : dict
        ``solver``, ``status``, ``solver_status``, ``iterations``, ``solver_time_s``,
        ``solver_bound`` (its nu: a lower bound only to its tolerance), ``eigenvalue_ratio``.
    """
    # the solvers (scipy.sparse, SCS) are imported where an SDP runs, not when the registry loads
    from .solver import smat, solve_conic_scs, svec_indices

    d = Q.shape[0]
    r, c, s = svec_indices(d, "scs")
    cols = r * d + c
    G = A.tocsc()[:, cols].multiply(s[None, :]).T.tocsc()  # svec of each A_k, a column
    q = np.zeros(A.shape[0])
    q[0] = -1.0  # maximise nu = theta_0
    sol = solve_conic_scs(q, G, Q[r, c] * s, 0, d, eps=eps, max_iters=max_iters)
    V = smat(sol.z, d, "scs")
    ev = np.linalg.eigvalsh(V)
    return V, {
        "solver": sol.solver,
        "status": sol.status,
        "solver_status": sol.solver_status,
        "iterations": sol.iterations,
        "solver_time_s": sol.solve_time,
        "solver_bound": float(sol.x[0]),
        "eigenvalue_ratio": float(ev[-2] / ev[-1]) if ev[-1] > 0 else float("nan"),
    }


def _candidate(Q, M, A, lift, poses, t0):
    from .se3_relax import lifted_check
    from .se3_verdict import gap_verdict

    out, poses, state = lifted_check(
        Q, M, A, poses, 1.0, lift.vector, lift.jacobian, _RADIUS, 600, t0,
        zmax=lift.zmax(1.0, _RADIUS),
    )  # fmt: skip
    out.update(gap_verdict(out["cost"], max(out["bound"], 0.0), state["rounding"], TOL))
    return out, np.stack(poses)


def chain_sdp(data, chain, method="certify", constraints="redundant", eps=1e-8, **_ignored):
    """Rotations of any chain from its SDP relaxation, then translations (module docstring).

    Parameters
    ----------
    data : ChainData (or what :func:`relax.chain.chain_data` takes)
    chain : str or relax.chain.Chain
    method : {"certify", "scs"}
        First try to certify the linear closed form's rotations, solving the relaxation only
        when they do not certify (milliseconds to a second); or always solve it (SCS: 0.01-0.05 s
        CPU for one or two unknowns, 7-9 s for ``"A X B Y = Z C W D"``'s 199 x 199 cone).
    constraints : {"redundant", "default"}
    eps : float
        SCS's tolerances.

    Returns
    -------
    ChainEstimate
        ``method="chain-sdp"``; diagnostics: ``relaxation``, ``lift_dim``, ``constraints``,
        ``constraint_rows``, the solver's record, ``rounded_cost``, ``cost`` (the rotation cost
        at the polished rotations), ``lower_bound``, ``relative_gap``, ``certified``.

    Raises
    ------
    ValueError
        A chain the lift does not serve, an unknown ``method``.
    DegenerateMotionError
        Translations the motions leave undetermined.
    """
    from .chain_lift import chain_lift
    from .se3_lift import gram
    from .solver import SOLVED, single_thread

    if method not in METHODS:
        raise ValueError(f"Expected `method` to be one of {METHODS}, got {method!r}")
    t0 = time.perf_counter()
    data = chain_data(data)
    chain = Chain.parse(chain, streams=data.streams)
    streams = data.require(chain)
    lift = chain_lift(chain, translations=False)
    A = lift.constraints(constraints)
    M = lift.residual_matrices(streams).reshape(-1, lift.dim)
    Q = gram(M)
    diag = {
        "relaxation": "Shor relaxation of the rotation problem in the rotation-only chain lift",
        "cost_function": "sum_i ||R(left_i) - R(right_i)||_F^2",
        "lift_dim": lift.dim,
        "constraints": constraints,
        "constraint_rows": int(A.shape[0]),
        "method": method,
    }
    best = None
    with single_thread():
        if method == "certify":
            try:
                start = linear_closed_form(chain, streams)[0]
                best = _candidate(Q, M, A, lift, start, time.perf_counter())
                diag["candidate"] = "linear closed form"
            except (ValueError, DegenerateMotionError) as exc:
                diag["candidate_error"] = str(exc)
        if best is None or not best[0]["tight"]:
            V, rec = solve_relaxation(Q, A, eps=eps)
            diag.update(rec)
            v = np.linalg.eigh(V)[1][:, -1]
            rounded = lift.rounded(v)
            z0 = lift.vector(rounded)
            diag["rounded_cost"] = float(np.sum((M @ z0) ** 2))
            cand = _candidate(Q, M, A, lift, rounded, time.perf_counter())
            if best is None or cand[0]["cost"] < best[0]["cost"]:
                best = cand
                diag["candidate"] = "rounded SDP solution"
        else:
            diag.update(solver="certify (candidate, dual from stationarity)", status=SOLVED)
    rec, poses = best
    diag.update(
        cost=rec["cost"],
        lower_bound=rec["bound"],
        relative_gap=rec["relative_gap"],
        certified=bool(rec["tight"]),
        tolerance=TOL,
        reduced_eigenvalue=rec["reduced_eigenvalue"],
        evaluations=rec["evaluations"],
    )
    R = {u: poses[j][:3, :3] for j, u in enumerate(chain.unknowns)}
    Ts, rank = solve_translations(chain, streams, R)
    diag["translation_rank"] = rank
    return ChainEstimate(
        chain.equation,
        dict(zip(chain.unknowns, Ts, strict=True)),
        "chain-sdp",
        wall_time=time.perf_counter() - t0,
        diagnostics=diag,
    )


#: The ``"chain-sdp"`` entry of the initializer registry (entry point ``axbycz.initializers``).
CHAIN_SDP = Initializer(
    "chain-sdp",
    chain_sdp,
    "SDP relaxation of any chain's rotation problem (lift and constraints indexed by the "
    "unknowns), rounded and certified a posteriori, then translations",
    "Shor relaxation; cf. Giamou et al., RA-L 4(2), 2019; Wise et al., IJRR 2026",
    Requirements(min_measurements=3, chains=("*",)),
    # after "linear" (90): the closed form is exact and milliseconds; this one certifies
    auto_rank=95,
)
