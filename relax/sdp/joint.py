r"""Joint relaxation of the rotation problem over SO(3)^3.

The problem is :math:`\min \sum_i \|R_{A_i} R_X R_{B_i} - R_Y R_{C_i} R_Z\|_F^2`.
The quaternion-tensor lift (:mod:`relax.sdp.lift`) turns the problem into

.. math::

    \max_{U}\ \langle W, U\rangle \quad\text{s.t.}\quad U \succeq 0,\ \operatorname{tr} U = 1,\
    U \in \mathcal L \;(\text{1000 moments}),

whose dual is :math:`\min_{N \in \mathcal L^\perp} \lambda_{\max}(W - N)`.
W is 64 x 64 whatever n is, so a solve costs the same at n = 30 and n = 1000.

Three ways to solve it, all ending in a bound checked by
:mod:`relax.sdp.certificate`:

``method="certify"`` (default, milliseconds)
    A rank-one primal point :math:`u u^\top` from rounding the top
    eigenvector of W (then damped Riemannian Newton steps over the three unit
    quaternions, :func:`polish_product`, which never decrease :math:`u^\top W u`),
    and dual multipliers at u: the minimum-norm
    solution of stationarity, else a short convex search over the multipliers
    that keep stationarity (:func:`relax.sdp.certificate.improve_joint_certificate`).
    When :math:`\lambda_{\max}(W - N) = u^\top W u` the pair is primal and dual
    optimal, so the SDP is solved and tight. Otherwise the top eigenvector of
    :math:`W - N` (the direction the certificate fails along) is rounded as a
    new start, a few times ("escapes"); if still uncertified, SCS and then
    Clarabel solve the SDP.
``method="scs"``
    SCS (first-order) on the primal: 1000 moment variables, one 64 x 64 PSD
    cone and the trace row, sparse data built once. The leading eigenvector
    of U is rounded and the solver's dual point is corrected at the rounded
    candidate.
``method="clarabel"``
    The same with Clarabel (interior point).

Rounding: the leading eigenvector of U (64) is reshaped to a 4 x 4 x 4 tensor
and each factor taken as the leading singular vector of its unfolding; unit
quaternions give exact rotations (the projection to SO(3) is implicit).

What was tried (n = 30 unless stated, Table 2 noise x 0/1/10/30/100, one seed
each; CPU seconds by ``time.process_time``, the 2-core machine being shared and
loaded, so wall times were 1.5-3x larger):

- cvxpy + Clarabel (DESIGN.md): 2.0-2.4 s, "optimal_inaccurate".
- Direct Clarabel, qdldl: 12-14 s wall, 7-8 iterations, "Solved" at 0x and 1x,
  "AlmostSolved" above.
- Direct Clarabel, faer (supernodal LDL): 2.1 s CPU, 7 iterations, "AlmostSolved",
  rank one (eigenvalue ratio < 1e-8) at every level; the dense 2080 x 2080 KKT
  block of the cone dominates, whatever n is (2.1 s CPU at n = 1000 too).
- SCS, eps 1e-7: 150-175 iterations, 0.07 s CPU, "solved", eigenvalue ratio
  < 1e-10; even its raw dual bound is within 1.4e-7 (relative) of the optimum,
  and after the correction at the rounded point the gap is below 1e-10.
- Certify-first: 2.3-2.7 ms CPU per solve at n = 30, 120 and 1000 (reducing the
  data to W: 0.25, 0.5 and 2.6 ms CPU); with rounding, the shared refiner's
  two-stage LM and translations, the whole initializer takes 5-12 ms CPU.
  Without the multiplier search, the minimum-norm multipliers alone failed at
  n = 10-12 although the candidate was the global optimum; the search (3-5
  L-BFGS iterations, about 10 ms) certified it.
- Alternating 4 x 4 eigenproblems (:func:`maximize_product`, 200 sweeps) as the
  candidates' local step: on a NAO half without its hand-eye groups (head
  rotations nearly about one axis) they left every candidate uncertified (the
  first at 9 times the optimum; 5000 sweeps reach it), so the SCS fall-back ran
  (600 iterations, 0.37 s; Clarabel solves it in 9 iterations but 5.05 s CPU,
  the dense KKT block of the 64 x 64 cone): 0.75 s for the initializer. Newton
  steps (:func:`polish_product`, 14 there) certify the first candidate: 43 ms
  CPU, of which the multiplier search is about 25 (issue 24).
- Symmetry reduction: the sign symmetries :math:`q \mapsto -q` act trivially on
  U (U is already the quotient), and the data break every other signed
  permutation, so the cone does not block-diagonalise; what helps is the
  explicit sparse basis of :math:`\mathcal L^\perp` (2 to 8 entries per
  element), which makes stationarity a sparse 64 x 1080 system.
- Dependent constraints: none in this primal (1000 independent moments and the
  trace row).

References
----------
B. O'Donoghue, E. Chu, N. Parikh, S. Boyd, "Conic optimization via operator
splitting and homogeneous self-dual embedding", J. Optim. Theory Appl.
169(3):1042-1068, 2016 (SCS). https://doi.org/10.1007/s10957-016-0892-3

L. Wu, J. Wang, L. Qi, K. Wu, H. Ren, M. Q.-H. Meng, "Simultaneous hand-eye,
tool-flange, and robot-robot calibration for comanipulation by solving the
AXB = YCZ problem", IEEE T-RO 32(2):413-422, 2016 (the quaternion form of the
joint cost). https://doi.org/10.1109/TRO.2016.2530079

J. B. Lasserre, "Global optimization with polynomials and the problem of
moments", SIAM J. Optim. 11(3):796-817, 2001 (moment relaxations).
https://doi.org/10.1137/S1052623400366802
"""

from __future__ import annotations

import time
from functools import cache

import numpy as np

from ..quaternion import matrix_from_quaternion, quaternion_left_matrix
from .certificate import DEFAULT_TOL, improve_joint_certificate, joint_certificate, summarize
from .lift import (
    DIM,
    N_MOMENTS,
    complement_basis,
    complement_coordinates,
    complement_matrix,
    moment_classes,
)
from .solver import SOLVED, single_thread, smat, solve_conic, solve_conic_scs, svec_indices

__all__ = [
    "solve_joint",
    "round_product",
    "round_products",
    "maximize_product",
    "maximize_products",
    "polish_product",
    "METHODS",
]

METHODS = ("certify", "scs", "clarabel")


def round_product(v):
    """Nearest product ``a (x) b (x) c`` direction to ``v`` (64,).

    The factors are the leading singular vectors of the unfoldings.
    """
    return list(round_products(np.asarray(v)[None])[0])


def round_products(V):
    """:func:`round_product` of each row of ``V`` (h, 64): the factors, shape (h, 3, 4)."""
    T = np.asarray(V, float).reshape(-1, 4, 4, 4)
    out = np.empty((T.shape[0], 3, 4))
    for axis in range(3):
        M = np.moveaxis(T, axis + 1, 1).reshape(-1, 4, 16)
        out[:, axis] = np.linalg.svd(M)[0][:, :, 0]
    return out


@cache
def _unfoldings():
    """Index permutations of W (as a 6-way tensor) that put factor k's two indices first."""
    return [(0, 3, 1, 2, 4, 5), (1, 4, 0, 2, 3, 5), (2, 5, 0, 1, 3, 4)]


def maximize_products(W, factors, max_iter=200, tol=1e-15):
    r"""Alternating maximisation of :math:`u^\top W u` over unit a, b, c, for a stack of
    problems at once, each stopping on its own.

    Each step is a 4 x 4 eigenproblem per problem and never decreases its :math:`u^\top W u`;
    a problem stops when a sweep raises it by at most ``tol`` (relative).

    Parameters
    ----------
    W : ndarray, shape (h, 64, 64)
    factors : ndarray, shape (h, 3, 4)
        Starts (normalised here).
    max_iter : int
        Cap on the sweeps per problem.
    tol : float

    Returns
    -------
    factors : ndarray, shape (h, 3, 4)
    sweeps : ndarray of int, shape (h,)
    """
    W = np.asarray(W, float)
    h = W.shape[0]
    W7 = W.reshape(h, 4, 4, 4, 4, 4, 4)
    # Factor k's two indices first, the other factors' four last, as (h, 16 x 16, 16) stacks:
    # the quadratic form in the other two factors is then two batched matrix-vector products.
    views = [
        np.ascontiguousarray(W7.transpose(0, *(1 + np.array(p)))).reshape(h, 256, 16)
        for p in _unfoldings()
    ]
    f = np.array(factors, float)
    f /= np.linalg.norm(f, axis=2, keepdims=True)
    prev = np.full(h, -np.inf)
    sweeps = np.zeros(h, int)
    live = np.arange(h)  # the problems still improving
    for _ in range(max_iter):
        sweeps[live] += 1
        every = live.size == h
        for k in range(3):
            a, b = (j for j in range(3) if j != k)
            w = (f[live, a, :, None] * f[live, b, None, :]).reshape(live.size, 16, 1)
            V = views[k] if every else views[k][live]
            Q = ((V @ w).reshape(live.size, 16, 16) @ w).reshape(live.size, 4, 4)
            lam, E = np.linalg.eigh(Q)
            f[live, k] = E[:, :, -1]
        top = lam[:, -1]
        done = top - prev[live] <= tol * np.maximum(1.0, np.abs(top))
        prev[live] = top
        live = live[~done]
        if not live.size:
            break
    return f, sweeps


def maximize_product(W, factors, max_iter=200, tol=1e-15):
    r"""Alternating maximisation of :math:`u^\top W u` over unit a, b, c.

    Each step is a 4 x 4 eigenproblem.

    Returns the factors and the number of sweeps; every step is monotone.
    """
    f, sweeps = maximize_products(np.asarray(W)[None], np.stack(factors)[None], max_iter, tol)
    return list(f[0]), int(sweeps[0])


@cache
def _primal_data(order):
    """Solver data of the primal, independent of the measurements: ``A`` (1 + 2080, 1000), ``b``."""
    import scipy.sparse as sp  # here: relax.sdp.rounding imports this module, not the solver

    mom = moment_classes()
    r, c, s = svec_indices(DIM, order)
    A_psd = sp.csc_matrix((-s, (np.arange(r.size), mom[r, c])), shape=(r.size, N_MOMENTS))
    diag = mom[np.arange(DIM), np.arange(DIM)]
    A_tr = sp.csc_matrix((np.ones(DIM), (np.zeros(DIM, int), diag)), shape=(1, N_MOMENTS))
    A = sp.vstack([A_tr, A_psd]).tocsc()
    b = np.r_[1.0, np.zeros(r.size)]
    return A, b


def _solve_sdp(W, solver):
    """Primal moments U (64, 64) and the complement part of the dual matrix (SCS or Clarabel)."""
    order = "scs" if solver == "scs" else "clarabel"
    A, b = _primal_data(order)
    q = -np.bincount(moment_classes().ravel(), weights=W.ravel(), minlength=N_MOMENTS)
    sol = (solve_conic_scs if solver == "scs" else solve_conic)(q, A, b, 1, DIM)
    U = sol.x[moment_classes()]
    S = smat(sol.z[1:], DIM, order)  # = lambda I - W + N at the solver's dual point
    return sol, U, complement_coordinates(S)


def _product(f):
    r""":math:`a \otimes b \otimes c` (64,) of three 4-vectors."""
    return (np.multiply.outer(np.multiply.outer(f[0], f[1]), f[2])).ravel()


_I4 = np.eye(4)
#: Where each factor's 4 x 4 block of the (12, 12) Hessian lies.
_BLOCKS = (slice(0, 4), slice(4, 8), slice(8, 12))


def polish_product(W, factors, max_iter=100, tol=1e-15):
    r"""Damped Riemannian Newton ascent of :math:`u^\top W u`, :math:`u = a\otimes b\otimes c`,
    over unit a, b, c (the same local maximum as :func:`maximize_product`, quadratically).

    The alternating 4 x 4 eigenproblems converge linearly, at a rate set by how strongly the
    factors couple: on NAO halves without a hand-eye group (head rotations nearly about one
    axis) 200 sweeps left the cost at 9 times the optimum and 5000 sweeps within 3e-6 (relative)
    of it. Newton's step on the product of spheres (the tangent bases are the last three columns
    of each factor's quaternion product matrix, orthonormal) reaches the optimum to rounding in
    10-15 steps from the same start. A step is kept only where it increases the value; where the
    Riemannian Hessian is not negative definite (far from a maximum) it is shifted until it is
    (Levenberg-Marquardt on the 9 x 9 system), and the shift is quartered after each step.

    Returns the factors and the number of Newton steps.
    """
    f = [np.asarray(x, float) / np.linalg.norm(x) for x in factors]
    u = _product(f)
    Wu = W @ u
    val = float(u @ Wu)
    shift = 0.0
    for it in range(1, max_iter + 1):  # noqa: B007
        a, b, c = f
        T = Wu.reshape(4, 4, 4)
        # u's Jacobian in (a, b, c): e_p (x) b (x) c, a (x) e_p (x) c, a (x) b (x) e_p
        Ju = np.concatenate(
            [
                np.multiply.outer(_I4, np.multiply.outer(b, c)).transpose(1, 0, 2, 3),
                np.multiply.outer(np.multiply.outer(a, _I4), c).transpose(1, 0, 2, 3),
                np.multiply.outer(np.multiply.outer(a, b), _I4).transpose(3, 0, 1, 2),
            ]
        ).reshape(12, 64)
        g = 2.0 * (Ju @ Wu)
        H = 2.0 * (Ju @ W @ Ju.T)
        # the second derivatives of u: e_p (x) e_q (x) c and its like, against W u
        for (i, j), M in (
            ((0, 1), T @ c),
            ((0, 2), np.einsum("pjr,j->pr", T, b)),
            ((1, 2), np.einsum("iqr,i->qr", T, a)),
        ):
            H[_BLOCKS[i], _BLOCKS[j]] += 2.0 * M
            H[_BLOCKS[j], _BLOCKS[i]] += 2.0 * M.T
        B = np.zeros((12, 9))
        for k, x in enumerate(f):
            B[_BLOCKS[k], 3 * k : 3 * k + 3] = quaternion_left_matrix(x)[:, 1:]
        gr = B.T @ g
        # a^T grad_a f = 2 f for each factor: the spheres' curvature term
        Hr = B.T @ H @ B - 2.0 * val * np.eye(9)
        ev = np.linalg.eigvalsh(Hr)
        scale = max(abs(ev[0]), 1e-300)
        if ev[-1] >= -1e-12 * scale:
            shift = max(shift, ev[-1] + 1e-3 * scale)
        for _ in range(40):
            x = B @ np.linalg.solve(shift * np.eye(9) - Hr, gr)
            new = [y / np.linalg.norm(y) for y in (f[k] + x[_BLOCKS[k]] for k in range(3))]
            u_new = _product(new)
            Wu_new = W @ u_new
            value = float(u_new @ Wu_new)
            if value >= val:
                break
            shift = 2.0 * shift + 1e-3 * scale
        else:  # no ascent along any damped step: at a maximum to rounding
            break
        done = value - val <= tol * max(1.0, abs(value))
        f, u, Wu, val = new, u_new, Wu_new, value
        shift = shift / 4.0 if shift > 1e-12 * scale else 0.0
        if done:
            break
    return f, it


def _candidate(W, v):
    factors, steps = polish_product(W, round_product(v))
    return _product(factors), factors, steps


def solve_joint(W, n, method="certify", tol=DEFAULT_TOL, escapes=3):
    """Solve the joint relaxation (see :func:`_solve_joint`).

    BLAS runs single-threaded for its small kernels.
    """
    with single_thread():
        return _solve_joint(W, n, method, tol, escapes)


def _solve_joint(W, n, method, tol, escapes):
    """Solve the joint relaxation for a cost matrix ``W`` (64, 64) of ``n`` measurements.

    Returns
    -------
    dict
        ``rotations`` (R_X, R_Y, R_Z), ``u``, ``mu`` (dual multipliers of the
        best bound), ``rounded_cost`` (cost of the first rounded point),
        ``cost`` (after the alternating maximisation), the certificate fields of
        :func:`relax.sdp.certificate.summarize` and the solver's record.
    """
    if method not in METHODS:
        raise ValueError(f"Expected `method` to be one of {METHODS}, got {method!r}")
    t0 = time.perf_counter()
    record = {"method": method, "attempts": []}
    best = {
        "cost": np.inf,
        "lower_bound": -np.inf,
        "mu": np.zeros(complement_basis()[0].max() + 1),
    }

    def consider(v, mu0=None, source=""):
        factors0 = round_product(v)
        u0 = np.kron(np.kron(*factors0[:2]), factors0[2])
        u, factors, steps = _candidate(W, v)
        certs = [joint_certificate(W, u, n)]
        if (
            mu0 is not None
        ):  # the correction nearest a given dual point may succeed where min-norm fails
            certs.append(joint_certificate(W, u, n, mu0))
        cert = max(certs, key=lambda c: c["lower_bound"])
        if not summarize(cert["cost"], cert["lower_bound"], n, tol)["certified"]:
            cert = max(
                cert, improve_joint_certificate(W, u, n, cert["mu"]), key=lambda c: c["lower_bound"]
            )
        rounded = float(8.0 * n * (1.0 - u0 @ W @ u0))
        record["attempts"].append(
            {
                "source": source,
                "rounded_cost": rounded,
                "cost": cert["cost"],
                "lower_bound": float(cert["lower_bound"]),
                "newton_steps": steps,
                "multiplier_search_iterations": cert.get("search", {}).get("iterations", 0),
            }
        )
        if cert["cost"] < best["cost"]:
            best.update(cost=cert["cost"], u=u, factors=factors, rounded_cost=rounded)
        if cert["lower_bound"] > best["lower_bound"]:
            best.update(lower_bound=cert["lower_bound"], mu=cert["mu"])
        return cert

    def certify_path():
        cert = consider(np.linalg.eigh(W)[1][:, -1], source="top eigenvector of W")
        for k in range(escapes):
            if summarize(best["cost"], best["lower_bound"], n, tol)["certified"]:
                break
            # The certificate matrix's violating direction is a better start.
            v = np.linalg.eigh(W - complement_matrix(cert["mu"]))[1][:, -1]
            cert = consider(v, mu0=cert["mu"], source=f"escape {k + 1}")

    record["interior_point"] = False
    if method == "certify":
        certify_path()
        solvers = (
            ()
            if summarize(best["cost"], best["lower_bound"], n, tol)["certified"]
            else ("scs", "clarabel")
        )
    else:
        solvers = (method,)
    errors = []
    for name in solvers:
        record["interior_point"] = True
        try:
            sol, U, mu0 = _solve_sdp(W, name)
        except ImportError as exc:
            errors.append(f"{name} is not installed ({exc})")
            continue
        ev, V = np.linalg.eigh(U)
        record.update(
            solver=sol.solver,
            solver_status=sol.solver_status,
            status=sol.status,
            iterations=sol.iterations,
            solver_time_s=sol.solve_time,
            eigenvalue_ratio=float(ev[-2] / ev[-1]) if ev[-1] > 0 else float("nan"),
        )
        consider(V[:, -1], mu0=mu0, source=f"leading eigenvector of {name}'s U")
        if summarize(best["cost"], best["lower_bound"], n, tol)["certified"]:
            break
    if errors:
        record["solver_error"] = "; ".join(errors)
        if "status" not in record:
            record.update(solver=solvers[-1], status="missing")
    if not record["interior_point"]:
        record.update(
            solver="certify (rank-one primal, dual from stationarity)",
            status=SOLVED,
            eigenvalue_ratio=0.0,
            solver_time_s=time.perf_counter() - t0,
        )
    if not record["attempts"]:  # the solver asked for is missing
        record["fallback"] = "certify"
        certify_path()
    a, b, c = best["factors"]
    record["rotations"] = tuple(matrix_from_quaternion(q) for q in (a, b, c))
    record.update(
        u=best["u"],
        mu=best["mu"],
        cost=best["cost"],
        rounded_cost=best["rounded_cost"],
        lower_bound=best["lower_bound"],
        time_s=time.perf_counter() - t0,
    )
    return record
