r"""A direct, sparse call of Clarabel for the small semidefinite programs of :mod:`relax.sdp`.

Both relaxations are posed in Clarabel's standard form

.. math::

    \min_x\; q^\top x \quad\text{s.t.}\quad A x + s = b,\quad
    s \in \{0\}^{m_0} \times \mathcal S_+^{d},

with the PSD block in Clarabel's ``svec`` order (upper triangle column by
column, off-diagonal entries scaled by :math:`\sqrt 2`; SCS uses the lower
triangle). Calling the solvers directly instead of through cvxpy removes
cvxpy's canonicalisation and lets the constant constraint matrix ``A`` be
built once per shape (measurements in :mod:`relax.sdp.conditional` and
:mod:`relax.sdp.joint`).

The solver's status is reported, never trusted: every bound that
:mod:`relax.sdp` calls a certificate is recomputed from the dual point by
:mod:`relax.sdp.certificate`.

References
----------
P. J. Goulart, Y. Chen, "Clarabel: An interior-point solver for conic programs
with quadratic objectives", arXiv:2405.12762, 2024.
https://doi.org/10.48550/arXiv.2405.12762
"""

from __future__ import annotations

import contextlib
import functools
import time
from dataclasses import dataclass

import numpy as np

__all__ = [
    "svec_indices",
    "svec",
    "smat",
    "ConicSolution",
    "solve_conic",
    "solve_conic_scs",
    "single_thread",
    "SOLVED",
    "INACCURATE",
]

SOLVED = "solved"
INACCURATE = "inaccurate"


def single_thread():
    """Limit BLAS to one thread while the small dense kernels run.

    On a loaded machine a threaded 64 x 64 ``eigh`` took 18 ms against 0.7 ms
    single-threaded (measured here); ``threadpoolctl`` is optional and this is
    a no-op without it. Its library scan (about 7 ms) is done once.
    """
    controller = _controller()
    return (
        contextlib.nullcontext()
        if controller is None
        else controller.limit(limits=1, user_api="blas")
    )


@functools.cache
def _controller():
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:  # pragma: no cover - optional
        return None
    return ThreadpoolController()


def svec_indices(d, order="clarabel"):
    """Row and column indices of a solver's ``svec`` order and the entry scales.

    Each has shape (d (d+1) / 2,).

    Clarabel: upper triangle column by column; SCS: lower triangle column by column.
    """
    r, c = np.triu_indices(d) if order == "clarabel" else np.tril_indices(d)
    idx = np.lexsort((r, c))  # column by column
    r, c = r[idx], c[idx]
    return r, c, np.where(r == c, 1.0, np.sqrt(2.0))


def svec(M, order="clarabel"):
    """``svec`` of a symmetric matrix (d, d) in a solver's order."""
    r, c, s = svec_indices(M.shape[0], order)
    return s * M[r, c]


def smat(v, d, order="clarabel"):
    """Inverse of :func:`svec`: the symmetric (d, d) matrix."""
    r, c, s = svec_indices(d, order)
    M = np.zeros((d, d))
    M[r, c] = v / s
    M[c, r] = v / s
    return M


@dataclass
class ConicSolution:
    """What the solver returned, its status mapped to ``solved`` / ``inaccurate`` / a failure."""

    x: np.ndarray
    z: np.ndarray
    status: str  # "solved", "inaccurate", or the solver's own word for a failure
    solver_status: str  # verbatim
    iterations: int
    solve_time: float
    solver: str


def solve_conic(
    q, A, b, n_zero, psd_dim, tol=1e-9, max_iter=100, threads=1, reuse=None
) -> ConicSolution:
    """Solve the conic program of the module docstring with Clarabel.

    Parameters
    ----------
    q : ndarray, shape (k,)
    A : scipy.sparse matrix, shape (n_zero + d (d+1) / 2, k)
    b : ndarray, shape (n_zero + d (d+1) / 2,)
    n_zero : int
        Rows of the equality (zero) cone, first.
    psd_dim : int
        Side ``d`` of the PSD cone.
    tol : float
        Clarabel's gap and feasibility tolerances.
    reuse : hashable, optional
        Name of a problem whose ``A`` (and sparsity) never changes: its solver
        is built once and later calls only update ``q`` and ``b`` (Clarabel
        keeps the KKT structure; about 0.8 of 8 ms saved on the 19 x 19 cone).

    Raises
    ------
    ImportError
        When Clarabel is not installed (the caller falls back visibly).
    """
    import clarabel  # optional at run time: the callers report its absence

    q, b = np.asarray(q, float), np.asarray(b, float)
    t0 = time.perf_counter()
    key = None if reuse is None else (reuse, A.shape, n_zero, psd_dim, tol, max_iter, threads)
    solver = _SOLVERS.get(key) if key is not None else None
    if solver is not None:
        solver.update(q=q, b=b)
    else:
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.max_iter = max_iter
        settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = tol
        settings.max_threads = threads
        settings.chordal_decomposition_enable = False  # the cones are dense
        try:
            settings.direct_solve_method = (
                "faer"  # supernodal; 5x faster than qdldl on the 64 x 64 cone
            )
        except Exception:  # pragma: no cover - older Clarabel builds
            pass
        cones = ([clarabel.ZeroConeT(n_zero)] if n_zero else []) + [
            clarabel.PSDTriangleConeT(psd_dim)
        ]
        import scipy.sparse as sp  # here: relax.sdp.rounding imports this module, not the solver

        P = sp.csc_matrix((A.shape[1], A.shape[1]))
        solver = clarabel.DefaultSolver(P, q, sp.csc_matrix(A), b, cones, settings)
        if key is not None:
            _SOLVERS[key] = solver
    sol = solver.solve()
    elapsed = time.perf_counter() - t0
    word = str(sol.status).split(".")[-1]
    status = {"Solved": SOLVED, "AlmostSolved": INACCURATE}.get(word, word)
    return ConicSolution(
        np.array(sol.x), np.array(sol.z), status, word, int(sol.iterations), elapsed, "clarabel"
    )


#: Clarabel solvers kept for re-solving a problem of fixed structure (see ``reuse``).
_SOLVERS: dict = {}


def solve_conic_scs(q, A, b, n_zero, psd_dim, eps=1e-7, max_iters=20000) -> ConicSolution:
    """The same program with SCS (first-order, ADMM); ``A``, ``b`` in SCS's ``svec`` order.

    Raises
    ------
    ImportError
        When SCS is not installed.

    References
    ----------
    B. O'Donoghue, E. Chu, N. Parikh, S. Boyd, "Conic optimization via operator
    splitting and homogeneous self-dual embedding", J. Optim. Theory Appl.
    169(3):1042-1068, 2016. https://doi.org/10.1007/s10957-016-0892-3
    """
    import scipy.sparse as sp
    import scs  # optional at run time

    t0 = time.perf_counter()
    solver = scs.SCS(
        {"A": sp.csc_matrix(A), "b": np.asarray(b, float), "c": np.asarray(q, float)},
        {"z": n_zero, "s": [psd_dim]},
        eps_abs=eps,
        eps_rel=eps,
        max_iters=max_iters,
        verbose=False,
    )
    sol = solver.solve()
    elapsed = time.perf_counter() - t0
    word = str(sol["info"]["status"])
    status = {"solved": SOLVED, "solved_inaccurate": INACCURATE}.get(word, word)
    return ConicSolution(
        np.array(sol["x"]),
        np.array(sol["y"]),
        status,
        word,
        int(sol["info"]["iter"]),
        elapsed,
        "scs",
    )
