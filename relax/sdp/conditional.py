r"""Conditional relaxation: :math:`R_X, R_Y` for a given :math:`R_Z` (Shor relaxation of a QCQP).

With :math:`R_{M_i} = R_{C_i} R_Z R_{B_i}^\top`,
:math:`\|R_A R_X R_B - R_Y R_C R_Z\|_F = \|R_A R_X - R_Y R_M\|_F` and

.. math::

    f = \sum_i \|R_{A_i} R_X - R_Y R_{M_i}\|_F^2 = 6n - 2\,x^\top K y, \qquad
    K = \sum_i R_{M_i}^\top \otimes R_{A_i}^\top ,

with :math:`x = \mathrm{vec} R_X`, :math:`y = \mathrm{vec} R_Y` (column-major).
K is 9 x 9 whatever n is. In :math:`v = [h; x; y]` (19 entries) the QCQP's
constraints, for each rotation, are those of Giamou et al. (2019) and Wise et
al. (2020): column orthogonality :math:`R^\top R = h^2 I` (6), row
orthogonality :math:`R R^\top = h^2 I` (6), handedness
:math:`r_i \times r_j = h\, r_k` (9), and :math:`h^2 = 1`. Two of these are
linearly dependent (the traces of :math:`R^\top R` and :math:`R R^\top` agree),
so one of each pair is removed, leaving 41 multipliers (dependent rows are
what made Clarabel fail at its first iteration in the measurement recorded
in DESIGN.md).

The SDP is posed in its dual (Lagrangian) form, which is the small one:

.. math::

    \max_{\nu, \mu}\ \nu \quad\text{s.t.}\quad
    C - \nu E_{00} - \textstyle\sum_k \mu_k A_k \succeq 0 ,

41 variables and one 19 x 19 PSD cone. The constraint matrix does not depend
on the data and is built once, with its Clarabel solver; each solve only
updates the cost vector ``svec(C)``, and the primal moment matrix V is
Clarabel's dual variable.

What was tried (n = 120, Table 2 noise, 12 data sets; CPU time by
``time.process_time`` on the loaded 2-core machine):

- cvxpy + Clarabel with a :class:`cvxpy.Parameter` for K (primal, 19 x 19 PSD
  variable, 41 equalities): first solve 52 ms CPU (compile), later ones
  11.4-12.6 ms CPU, 6 iterations, "optimal"; its objective was about 8e-6
  (relative) above the certified optimum.
- Direct Clarabel on the dual form above (this module): first solve 18-21 ms
  CPU (building the constant data), later ones 8.5-9.5 ms CPU for the whole
  solve (Clarabel 7-8 ms of it, the rounding, the Newton polish and the
  bound the rest), the same at n = 30, 120 and 1000 (the data are reduced to
  K first: 0.02-0.4 ms). Tolerance 1e-9: 7-8 iterations; 1e-8 (default): 6;
  1e-5: 5; the recomputed bound certified all 9 cases tried (n = 30, noise
  1x/30x/100x) at each tolerance, and in the one case tried a solve stopped
  after a single iteration still rounded into the right basin: the bound does
  not depend on the solver's accuracy.
- Rank one (eigenvalue ratio 1e-11 to 4e-10) from 0x to 100x the noise.

References
----------
M. Giamou, Z. Ma, V. Peretroukhin, J. Kelly, "Certifiably globally optimal
extrinsic calibration from per-sensor egomotion", IEEE RA-L 4(2):367-374,
2019. https://doi.org/10.1109/LRA.2019.2893612

E. Wise, M. Giamou, S. Khoubyarian, A. Grover, J. Kelly, "Certifiably optimal
monocular hand-eye calibration", IEEE MFI 2020. arXiv:2005.08298.
https://doi.org/10.48550/arXiv.2005.08298
"""

from __future__ import annotations

import time
from functools import cache

import numpy as np
import scipy.linalg as sl
import scipy.sparse as sp

from ..so3 import exp_so3, hat, project_so3
from .certificate import DEFAULT_TOL, conditional_certificate, summarize
from .solver import single_thread, smat, solve_conic, svec

__all__ = [
    "conditional_cost_matrix",
    "constraint_matrices",
    "solve_conditional",
    "newton_xy",
    "DIM",
]

DIM = 19
_X, _Y = 1, 10  # offsets of vec R_X and vec R_Y in v


def conditional_cost_matrix(A, B, C, RZ):
    """``K`` (9, 9) with ``f = 6 n - 2 vec(R_X)^T K vec(R_Y)`` for the given ``R_Z``."""
    RA = A[:, :3, :3]
    RM = C[:, :3, :3] @ RZ @ np.swapaxes(B[:, :3, :3], 1, 2)
    # kron(RM^T, RA^T)[3a + i, 3b + j] = RM[b, a] RA[j, i]
    return np.einsum("nba,nji->aibj", RM, RA).reshape(9, 9)


def cost_matrix_19(K, n):
    """Homogenised cost per measurement (19, 19): ``v^T C v = f / n`` for ``v = [1; x; y]``."""
    Cm = np.zeros((DIM, DIM))
    Cm[0, 0] = 6.0
    Cm[_X : _X + 9, _Y : _Y + 9] = -K / n
    Cm[_Y : _Y + 9, _X : _X + 9] = -K.T / n
    return Cm


def _sym(i, j, w=1.0):
    M = np.zeros((DIM, DIM))
    M[i, j] += 0.5 * w
    M[j, i] += 0.5 * w
    return M


@cache
def constraint_matrices():
    """``A_k`` (k, 19, 19): ``h^2 = 1``, then the homogeneous SO(3) constraints of R_X and R_Y.

    Linearly dependent ones (found by a pivoted QR of their ``svec``) are removed.
    """
    mats = [_sym(0, 0)]
    for off in (_X, _Y):

        def col(j, i, off=off):
            # entry i of column j (column-major vec)
            return off + 3 * j + i

        for a in range(3):
            for b in range(a, 3):
                for kind in ("columns", "rows"):
                    M = np.zeros((DIM, DIM))
                    for i in range(3):
                        p, q = (
                            (col(a, i), col(b, i)) if kind == "columns" else (col(i, a), col(i, b))
                        )
                        M += _sym(p, q)
                    if a == b:
                        M -= _sym(0, 0)
                    mats.append(M)
        for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
            for c in range(3):  # (r_i x r_j)_c - h r_k,c = 0
                c1, c2 = (c + 1) % 3, (c + 2) % 3
                M = _sym(col(i, c1), col(j, c2)) - _sym(col(i, c2), col(j, c1)) - _sym(0, col(k, c))
                mats.append(M)
    mats = np.array(mats)
    vecs = np.array([svec(M) for M in mats]).T
    _, R, piv = sl.qr(vecs, pivoting=True, mode="economic")
    rank = int(np.sum(np.abs(np.diag(R)) > 1e-10 * abs(R[0, 0])))
    keep = np.sort(piv[:rank])
    if keep[0] != 0:  # pragma: no cover - h^2 = 1 is independent of the homogeneous rows
        raise RuntimeError("the normalisation constraint was dropped")
    out = mats[keep]
    out.setflags(write=False)
    return out


@cache
def _dual_data():
    mats = constraint_matrices()
    A = sp.csc_matrix(np.array([svec(M) for M in mats]).T)  # s = svec(C) - A theta
    q = np.zeros(len(mats))
    q[0] = -1.0  # maximise nu
    return A, q


def _round(V):
    w, E = np.linalg.eigh(V)
    v = E[:, -1] * np.sqrt(max(w[-1], 0.0))
    v = v / v[0] if abs(v[0]) > 1e-12 else v
    RX = project_so3(v[_X : _X + 9].reshape(3, 3).T)
    RY = project_so3(v[_Y : _Y + 9].reshape(3, 3).T)
    return RX, RY, float(w[-2] / w[-1]) if w[-1] > 0 else float("nan")


def stack(RX, RY):
    """``v = [1; vec R_X; vec R_Y]`` (19,)."""
    return np.r_[1.0, RX.T.ravel(), RY.T.ravel()]


def newton_xy(K, RX, RY, max_iter=30, tol=1e-14):
    r"""Local maximiser of :math:`x^\top K y` on SO(3)^2 (Riemannian Newton, right perturbations).

    With :math:`R \mapsto R\exp(\omega^\wedge)` the exact second-order model is
    used (gradient and Hessian from K); a non-negative-definite Hessian is
    shifted, so every step ascends. Independent of n.
    """
    H3 = np.stack([hat(e).T.ravel() for e in np.eye(3)], axis=1)  # vec(hat(w)) = H3 w
    # The count survives the loop: it is returned as the iteration count.
    for it in range(max_iter):  # noqa: B007
        x, y = RX.T.ravel(), RY.T.ravel()
        DX = np.kron(np.eye(3), RX) @ H3  # d vec(R_X exp(w^)) / dw at 0
        DY = np.kron(np.eye(3), RY) @ H3
        g = np.r_[DX.T @ K @ y, DY.T @ K.T @ x]
        MX = RX.T @ (K @ y).reshape(3, 3).T
        MY = RY.T @ (K.T @ x).reshape(3, 3).T
        H = np.zeros((6, 6))
        H[:3, :3] = 0.5 * (MX + MX.T) - np.trace(MX) * np.eye(3)
        H[3:, 3:] = 0.5 * (MY + MY.T) - np.trace(MY) * np.eye(3)
        H[:3, 3:] = DX.T @ K @ DY
        H[3:, :3] = H[:3, 3:].T
        if np.linalg.norm(g) < tol * max(1.0, np.abs(K).max()):
            break
        lmax = np.linalg.eigvalsh(H)[-1]
        if lmax > -1e-9:
            H = H - (lmax + 1e-6 * max(1.0, np.abs(K).max())) * np.eye(6)
        step = -np.linalg.solve(H, g)
        RX, RY = RX @ exp_so3(step[:3]), RY @ exp_so3(step[3:])
    return RX, RY, it


def solve_conditional(K, n, tol=DEFAULT_TOL, solver_tol=1e-8):
    """Solve the conditional relaxation for ``K`` (9, 9) of ``n`` measurements.

    BLAS runs single-threaded.
    """
    with single_thread():
        return _solve_conditional(K, n, tol, solver_tol)


def _solve_conditional(K, n, tol, solver_tol):
    t0 = time.perf_counter()
    Cm = cost_matrix_19(K, n)
    A, q = _dual_data()
    sol = solve_conic(q, A, svec(Cm), 0, DIM, tol=solver_tol, reuse="conditional")
    V = smat(sol.z, DIM)
    RX0, RY0, ratio = _round(V)
    RX, RY, iters = newton_xy(K, RX0, RY0)
    mats = constraint_matrices()
    cert = conditional_certificate(Cm, mats, stack(RX, RY), n, theta0=sol.x)
    cert_min = conditional_certificate(Cm, mats, stack(RX, RY), n)
    bound = max(cert["lower_bound"], cert_min["lower_bound"])
    # The solver's own dual objective is reported, but only the bound recomputed above is used.
    return {
        "rotations": (RX, RY),
        "rounded_cost": float(n * (stack(RX0, RY0) @ Cm @ stack(RX0, RY0))),
        "cost": cert["cost"],
        "lower_bound": bound,
        "solver": sol.solver,
        "solver_status": sol.solver_status,
        "status": sol.status,
        "iterations": sol.iterations,
        "solver_time_s": sol.solve_time,
        "solver_dual_objective": float(n * sol.x[0]),
        "eigenvalue_ratio": ratio,
        "newton_iterations": iters,
        "certified": summarize(cert["cost"], bound, n, tol)["certified"],
        "time_s": time.perf_counter() - t0,
    }
