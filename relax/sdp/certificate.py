r"""Lower bounds that are checked here, not taken from a solver, and the a-posteriori certificate.

Joint problem (quaternion-tensor lift, :mod:`relax.sdp.lift`)
    For every :math:`N \in \mathcal L^\perp` and every product vector
    :math:`u = q_X \otimes q_Y \otimes q_Z` of unit quaternions,
    :math:`u^\top W u = u^\top (W - N) u \le \lambda_{\max}(W - N)`, so

    .. math:: f \ge 8n\,\bigl(1 - \lambda_{\max}(W - N)\bigr)

    is a valid lower bound for *any* N; nothing about the solver enters.

Conditional problem (Shor relaxation in :math:`v = [h; \mathrm{vec} R_X; \mathrm{vec} R_Y]`)
    For any multipliers :math:`(\nu, \mu)` of the constraints
    :math:`\langle A_k, V\rangle = b_k`, with
    :math:`S = C - \nu E_{00} - \sum_k \mu_k A_k` and every feasible V
    (trace 7: :math:`h^2 + \|x\|^2 + \|y\|^2`),

    .. math:: f / n = \langle C, V \rangle \ge \nu + 7\,\lambda_{\min}(S).

Certificate of a candidate (Giamou et al. 2019; Wise et al. 2020)
    At a candidate :math:`u^\star` (or :math:`v^\star`), stationarity
    :math:`(W - N)u^\star = \lambda^\star u^\star` (or :math:`S v^\star = 0`)
    is linear in the multipliers; its minimum-norm solution (or the one
    nearest a solver's dual point) is taken, and the bound above is
    evaluated. If it equals the candidate's cost, the candidate is the global
    optimum (and the relaxation is tight). The minimum-norm choice needs one
    64 x 64 (19 x 19) eigendecomposition and a sparse product: no SDP.

References
----------
M. Giamou, Z. Ma, V. Peretroukhin, J. Kelly, "Certifiably globally optimal
extrinsic calibration from per-sensor egomotion", IEEE RA-L 4(2):367-374,
2019. https://doi.org/10.1109/LRA.2019.2893612

E. Wise, M. Giamou, S. Khoubyarian, A. Grover, J. Kelly, "Certifiably optimal
monocular hand-eye calibration", IEEE MFI 2020. arXiv:2005.08298.
https://doi.org/10.48550/arXiv.2005.08298

E. Wise et al., "A certifiably correct algorithm for generalized robot-world
and hand-eye calibration", IJRR, 2026. https://doi.org/10.1177/02783649261420308
"""

from __future__ import annotations

import numpy as np

from .lift import complement_basis, complement_coordinates, complement_matrix, complement_times

__all__ = [
    "joint_certificate",
    "improve_joint_certificate",
    "conditional_certificate",
    "summarize",
    "COST_FLOOR",
    "DEFAULT_TOL",
]

#: Trace of every feasible moment matrix of the conditional problem:
#: h^2 + |vec R_X|^2 + |vec R_Y|^2.
CONDITIONAL_TRACE = 7.0
#: Relative gap accepted for a certificate (Wise et al. accept about 1e-4).
DEFAULT_TOL = 1e-4
#: Cost floor per measurement for the relative gap, so that noise-free data (f = 0) give a finite
#: ratio: 1e-6 is a chordal residual of 1e-3 (0.06 deg), far below the paper's noise.
COST_FLOOR = 1e-6


def _min_norm_correction(J, r):
    """Minimum-norm ``d`` with ``J d = r`` via the (small) Gram matrix ``J J^T``."""
    G = J @ J.T
    G = G.toarray() if hasattr(G, "toarray") else G
    w, V = np.linalg.eigh(G)
    inv = np.where(w > 1e-12 * max(w[-1], 1e-300), 1.0 / np.where(w > 0, w, 1.0), 0.0)
    return J.T @ (V @ (inv * (V.T @ r)))


def joint_certificate(W, u, n, mu0=None):
    """Bound and multipliers for a joint candidate ``u`` (64,) given the cost matrix ``W`` (64, 64).

    Parameters
    ----------
    W : ndarray, shape (64, 64)
        :func:`relax.sdp.lift.cost_matrix`.
    u : ndarray, shape (64,)
        Product vector of the candidate rotations.
    n : int
        Number of measurements (the cost is ``8 n (1 - u^T W u)``).
    mu0 : ndarray, shape (1080,), optional
        A dual point to correct (for example the interior-point solver's);
        default zero, which makes the multipliers the minimum-norm solution.

    Returns
    -------
    dict
        ``cost`` of the candidate, ``lower_bound`` (valid for any multipliers),
        ``mu`` and the certificate matrix's ``spectral_gap`` (its second
        eigenvalue below the top, relative scale).
    """
    mu0 = np.zeros(complement_basis()[0].max() + 1) if mu0 is None else np.asarray(mu0, float)
    lam = float(u @ W @ u)
    r = (W - complement_matrix(mu0)) @ u - lam * u
    mu = mu0 + _min_norm_correction(complement_times(u), r)
    ev = np.linalg.eigvalsh(W - complement_matrix(mu))
    return {
        "cost": 8.0 * n * (1.0 - lam),
        "lower_bound": 8.0 * n * (1.0 - ev[-1]),
        "mu": mu,
        "top_eigenvalues": ev[-2:],
    }


def improve_joint_certificate(W, u, n, mu0, margin=1e-7, max_iter=300):
    r"""Search the multipliers that keep stationarity at ``u`` for a PSD certificate matrix.

    The minimum-norm multipliers are one point of the affine set
    :math:`\{N : (W - N)u = \lambda^\star u\}`; when they fail, this minimises
    the convex, once differentiable spectral function

    .. math::

        \phi(N) = \sum_j \max(0,\ \lambda_j(W - N - 10\,u u^\top) - \lambda^\star + \epsilon)^2

    over that set (L-BFGS, the set's null-space projection applied to the
    gradient). :math:`\phi = 0` means every other eigenvalue is at least
    :math:`\epsilon` below :math:`\lambda^\star`: a certificate. The bound
    returned is recomputed from the final multipliers as in
    :func:`joint_certificate`, whatever the search achieved.
    """
    from scipy.optimize import minimize

    lam = float(u @ W @ u)
    J = complement_times(u)
    G = J @ J.T
    w, V = np.linalg.eigh(G)
    inv = np.where(w > 1e-12 * w[-1], 1.0 / np.where(w > 0, w, 1.0), 0.0)

    def project(d):
        # onto null(J)
        return d - J.T @ (V @ (inv * (V.T @ (J @ d))))

    base = W - 10.0 * np.outer(u, u)
    M0 = base - complement_matrix(mu0)

    def phi(d):
        ev, E = np.linalg.eigh(M0 - complement_matrix(d))
        pos = np.maximum(ev - lam + margin, 0.0)
        grad = -complement_coordinates((E * (2.0 * pos)) @ E.T)
        return float(pos @ pos), project(grad)

    d0 = np.zeros_like(mu0)
    res = minimize(
        phi,
        d0,
        jac=True,
        method="L-BFGS-B",
        options={"maxiter": max_iter, "gtol": 1e-300, "ftol": 1e-300},
    )
    mu = mu0 + project(res.x)
    out = joint_certificate(W, u, n, mu)  # re-imposes stationarity exactly and recomputes the bound
    out["search"] = {"iterations": int(res.nit), "phi": float(res.fun)}
    return out


def conditional_certificate(C, constraints, v, n, theta0=None):
    """Bound and multipliers for a conditional candidate ``v = [1; vec R_X; vec R_Y]`` (19,).

    Parameters
    ----------
    C : ndarray, shape (19, 19)
        Cost matrix per measurement (``v^T C v = f / n``).
    constraints : ndarray, shape (k, 19, 19)
        ``A_k``; the first is ``E_00`` (``h^2 = 1``), the rest homogeneous.
    v : ndarray, shape (19,)
    theta0 : ndarray, shape (k,), optional
        A dual point to correct; default zero (minimum-norm multipliers).
    """
    theta0 = np.zeros(len(constraints)) if theta0 is None else np.asarray(theta0, float)
    J = (constraints @ v).T  # S v = C v - J theta
    S0 = C - np.tensordot(theta0, constraints, 1)
    theta = theta0 + _min_norm_correction(J, S0 @ v)
    S = C - np.tensordot(theta, constraints, 1)
    ev = np.linalg.eigvalsh(S)
    return {
        "cost": float(n * (v @ C @ v)),
        "lower_bound": float(n * (theta[0] + CONDITIONAL_TRACE * ev[0])),
        "theta": theta,
        "bottom_eigenvalues": ev[:2],
    }


def summarize(cost, lower_bound, n, tol=DEFAULT_TOL, seconds=None):
    """The certificate fields reported in every diagnostics mapping.

    ``gap_relative = (cost - lower_bound) / max(cost, COST_FLOOR * n)``;
    ``certified`` when it is at most ``tol``.
    """
    gap = float(cost - lower_bound)
    rel = gap / max(float(cost), COST_FLOOR * n)
    out = {
        "lower_bound": float(lower_bound),
        "gap": gap,
        "gap_relative": rel,
        "certified": bool(rel <= tol),
        "tolerance": {"gap_relative": tol, "cost_floor_per_measurement": COST_FLOOR},
    }
    if seconds is not None:
        out["certificate_time_s"] = float(seconds)
    return out
