r"""Certifying a whole estimate: the SE(3) surrogate (:mod:`relax.sdp.se3_lift`) at its optimum.

:func:`certify_se3` takes a refined estimate and

1. weights the surrogate by the noise model at the estimate (:func:`surrogate_weights`: each
   measurement's residual covariance, B's noise plus A's and C's through the adjoints, so the
   lever arms of the robots' rotation noise are in the translation weights);
2. polishes the estimate to the surrogate's local optimum (Gauss–Newton on SE(3)^3 with right
   perturbations; the residuals are linear in the lift, so the Jacobian is exact);
3. **dual check** (Wise et al.): the stationarity :math:`S z^\star = 0` with
   :math:`S = Q - \sum_k \theta_k A_k` is linear in the multipliers; its minimum-norm solution
   first, and when that matrix is not PSD on the complement of :math:`z^\star`, a search over
   the whole affine space of solutions for the multipliers with the largest smallest eigenvalue
   (:mod:`relax.sdp.se3_multipliers`; stops at the first PSD matrix);
4. only when asked (``full=True``: minutes), the **full SDP** (its Lagrangian dual
   :math:`\max \nu` s.t. :math:`Q - \nu E_{00} - \sum_k \theta_k A_k \succeq 0`, through cvxpy/SCS),
   whose multipliers give the bound and whose rounded primal is polished and compared.

The bound is recomputed from the multipliers, never taken from a solver:
:math:`f(z) = (Dz)^\top \tilde S (Dz) + \theta_0 \ge \theta_0 + \min(0, \mu)\,\|Dz\|^2`, with
:math:`\mu` a lower bound of :math:`\lambda_{\min}(\tilde S)` from the reduced matrix and the
stationarity residual (:func:`_bound`) and :math:`\|Dz\|^2 \le \sum_i d_i^2 z_{i,\max}^2` over
poses whose translations lie within ``radius`` (m) of the origin (rotation entries are at most
1): valid on that workspace, exact (:math:`\theta_0`) whenever :math:`\mu \ge 0`; no eigenvalue
tolerance. When the rounding-size residual leaves :math:`\mu` just below zero, :math:`\theta_0`
is lowered by the least amount that makes it PSD (measured: 1e-11 of the cost). Its arithmetic
rounds at about ``rounding`` = :data:`ROUNDING` :math:`|z|^\top|Q||z|` (the terms that cancel
in :math:`z^\top Q z`: metre-size translations against sub-millimetre noise), which floors the
relative gap's denominator (``rounding / tol``) so that noise-free data, whose cost is ~1e-22,
read as a zero gap instead of rounding over a zero cost.

Measured (section 3.1 simulation, the truth as the estimate, weights from the simulation's
noise model; shared 2-core machine at load 5-7):

- The weights: the optimal cost is 4.5-6.3 per measurement at every noise level (was ~220 with
  B's scales alone); at n = 120, 1x the surrogate at the truth is 764.7 against 766.7 for the
  ML cost with block-diagonal covariances and 725.6 with the full ones (tested).
- Constraint sets: with the redundant set the searched multipliers certify (smallest reduced
  eigenvalue +0.004 to +0.02) at n >= 20; the 169 default rows never do (best found -0.13, an SCS
  solve of the same small SDP -0.075 at n = 30); the learned set reaches -0.1 to -5. At n = 10
  (120 residual rows for a 145-entry lift, so Q leaves a cluster of ~25 near-zero eigenvalues)
  the former smooth search stages ended at -2e-4 (1x) to -2e-2 (30x), uncertified; that was
  the search, not the relaxation: the sharp stages of :data:`se3_multipliers.BETAS` certify
  12/12 such data sets at 1x, 10x and 30x (76-149 evaluations, 0.3-0.5 s). Noise-free at
  n = 10 (Q itself, with its null space, is PSD: the former search ended at -4e-10) 2/2
  certified, smallest reduced eigenvalue +7e-8 and +1.7e-7 after 138 and 292 evaluations.
  Study ``relaxations`` for the fractions.
- Time of the whole call at n = 120 (``python -m studies.bench.certify``: CPU time, one BLAS
  thread, 10 data sets per row, load 2-3): median 32.7, 33.2, 44.6 and 56.1 ms in four runs
  minutes apart at the paper's noise (minima 23-41 ms; the host's interference moves the
  medians), 41-67 ms at 10x, with 5-8 (1x) and 6-13 (10x) search evaluations; the code before
  the cuts below took 55.8, 67.1 and 58.7 ms at 1x in runs interleaved with those, with the
  same evaluations and certificates (60 data sets compared, n = 10..120, 1-30x).
  What was cut: the reduced matrix by a Householder rank-two update (no 145^3 products),
  null(J) applied through the sparse J (no dense basis), a Cholesky factorisation as the PSD
  test before any eigendecomposition, the start's eigendecomposition shared with the search
  and ``M^T M`` formed once. The lift's size does not grow with n.
- Through the CLI (ML estimate, noise estimated by the refiner; n = 40 and 120 at the paper's
  noise): tight, the certified optimum 0.013-0.020 deg and 0.09-0.35 mm from the ML estimate.

Reported: ``bound``, ``cost`` (surrogate at the polished optimum), ``relative_gap``, ``tight``
(relative gap below ``tol``), ``distance_deg`` / ``distance_mm`` (largest rotation / translation
difference of X, Y, Z between the certified optimum and the estimate), the smallest reduced
eigenvalue, the search's evaluations, the times of the check and of the SDP.
"""

from __future__ import annotations

import time

import numpy as np

from ..se3 import exp_se3
from ..so3 import project_so3
from ..units import m_to_mm, rad_to_deg
from ._formulation import Formulation
from .certificate import COST_FLOOR
from .se3_lift import (
    DIM,
    RX,
    RY,
    RZ,
    SETS,
    TX,
    TY,
    TZ,
    P,
    gram,
    lift_vector,
    tangent_jacobian,
    weighted_cost_matrix,
    weighted_residual_matrices,
)
from .se3_lift import constraints as constraint_set
from .se3_lift import cost_matrix as se3_cost_matrix
from .se3_multipliers import Stationarity, positive_definite, smallest_eigenvalue
from .se3_multipliers import search as search_multipliers

__all__ = ["certify_se3", "SE3Formulation", "polish", "dual_check", "surrogate_scales"]

#: Relative gap accepted as tight for the SE(3) certificate (the issue's goal).
SE3_TOL = 1e-6
#: Relative rounding of the bound: ``DIM`` times the unit roundoff, of the size of the terms that
#: cancel in ``z^T Q z`` (``|z|^T |Q| |z|``, about 4e9 at the paper's noise in the lift's units).
#: The relative gap's denominator is at least ``ROUNDING * |z|^T |Q| |z| / tol``, so a gap of
#: rounding size reads as at most ``tol`` when the cost itself is about zero (noise-free data).
ROUNDING = DIM * float(np.finfo(float).eps)


def surrogate_scales(estimate=None, noise=None):
    """(sigma_r rad, sigma_t m) of B: ``noise`` (NoiseModel or pair), else the refiner's record."""
    from ..contracts import noise_model

    if noise is None and estimate is not None:
        model = noise_model(estimate)
        if model is not None:
            # Noise on A and C reaches B's frame with unit gain for rotations (isotropic noise
            # is invariant under conjugation); for translations the lever arms are neglected.
            parts = [p for p in (model.B, model.A, model.C) if p is not None]
            noise = tuple(float(np.sqrt(sum(p[k] ** 2 for p in parts))) for k in (0, 1))
    if noise is not None and hasattr(noise, "B"):
        noise = noise.B
    if noise is None or len(noise) != 2 or min(noise) <= 0:
        raise ValueError(
            "Expected `noise` (sigma_r rad, sigma_t m) > 0 or an estimate refined with the 'ml' "
            f"objective (diagnostics['noise']), got {noise!r}"
        )
    return float(noise[0]), float(noise[1])


def _noise_model(estimate, noise):
    """The NoiseModel that weights the surrogate: ``noise`` (model or B's pair), else the record."""
    from ..contracts import noise_model
    from ..noise import NoiseModel

    if noise is None and estimate is not None:
        noise = noise_model(estimate)
    if isinstance(noise, NoiseModel):
        return noise
    if noise is None or len(noise) != 2 or min(noise) <= 0:
        raise ValueError(
            "Expected `noise` (a NoiseModel or B's (sigma_r rad, sigma_t m) > 0) or an estimate "
            f"refined with the 'ml' objective (diagnostics['noise']), got {noise!r}"
        )
    return NoiseModel(B=(float(noise[0]), float(noise[1])))


def surrogate_weights(data, estimate, noise=None):
    r"""Each measurement's weights of the surrogate, from the noise model at the estimate.

    The residual covariance :math:`\Sigma_i` (6 x 6, B's tangent, :meth:`NoiseModel.covariances`:
    B's noise plus A's and C's carried through the adjoints, lever arms included) at the
    estimate gives the rotation scale
    :math:`\sigma_{r,i}^2 = \mathrm{tr}\,\Sigma_{i,\omega\omega}/3`
    and the translation whitening :math:`W_i = L_i^{-1} R_i^\top` with
    :math:`L_i L_i^\top = \Sigma_{i,vv}` and :math:`R_i` the rotation of :math:`A_i X \hat B_i`
    (the translation difference of the lift is in {B1}: :math:`R_i v_i` to first order).

    Parameters
    ----------
    data : CalibrationData
    estimate : Estimate
    noise : NoiseModel or (float, float), optional
        Default: the estimate's refiner record (``diagnostics["noise"]``).

    Returns
    -------
    rotation_sd : ndarray, shape (n,)
    translation_whitening : ndarray, shape (n, 3, 3)
    """
    model = _noise_model(estimate, noise)
    X, Y, Z = (np.asarray(T, float) for T in estimate.transforms)
    AX = data.A @ X
    B_pred = np.linalg.solve(AX, Y @ data.C @ Z)
    S = model.covariances(data.A, X, Z, B_pred)
    rotation_sd = np.sqrt(np.trace(S[:, :3, :3], axis1=1, axis2=2) / 3.0)
    R = (AX @ B_pred)[:, :3, :3]
    chol = np.linalg.cholesky(S[:, 3:, 3:])
    return rotation_sd, np.linalg.solve(chol, np.transpose(R, (0, 2, 1)))


def length_unit(X, Y, Z):
    """The lift's length unit L (m): the RMS translation of the estimate, at least 1 mm."""
    t = np.concatenate([T[:3, 3] for T in (X, Y, Z)])
    return max(float(np.sqrt(np.mean(t * t))), 1e-3)


def polish(Q, X, Y, Z, L, max_iter=50, tol=1e-13):
    """Surrogate's local optimum from (X, Y, Z): Gauss–Newton, exact since ``f = z^T Q z``."""
    for it in range(max_iter):  # noqa: B007 - the count is returned
        z = lift_vector(X, Y, Z, L)
        J = tangent_jacobian(X, Y, Z, L)
        step = -np.linalg.solve(J.T @ Q @ J, J.T @ Q @ z)
        E = exp_se3(step.reshape(3, 6))  # one batched call for the three poses
        X, Y, Z = X @ E[0], Y @ E[1], Z @ E[2]
        if np.linalg.norm(step) < tol * (
            1.0 + np.linalg.norm(np.concatenate([T[:3, 3] for T in (X, Y, Z)]) / L)
        ):
            break
    return (X, Y, Z), it + 1


def _zmax(L, radius):
    """Largest |z_i| over poses with translations within ``radius`` (m)."""
    r = radius / L
    zmax = np.ones(DIM)
    for off in (TX, TY, TZ):
        zmax[off : off + 3] = r
    zmax[P:] = np.tile(np.r_[1.0, 1.0, 1.0, r], 27)
    return zmax


def _bound(st, theta, L, radius, c=None):
    r"""Bound from multipliers ``theta``, valid for every feasible lift in the workspace.

    For every feasible ``z'``, :math:`f(z') = x^\top \tilde S x + \theta_0` with
    :math:`x = D z'`, :math:`\tilde S = D^{-1} S D^{-1}`. Split :math:`x = \alpha \hat z + w`
    (:math:`\hat z = Dz/\|Dz\|`, :math:`w \perp \hat z`): with :math:`a = \hat z^\top \tilde
    S \hat z`, :math:`b = \|P^\top \tilde S \hat z\|` (the stationarity residual) and
    :math:`c = \lambda_{\min}(P^\top \tilde S P)`,
    :math:`x^\top \tilde S x \ge a\alpha^2 - 2b|\alpha|\|w\| + c\|w\|^2 \ge \mu\|x\|^2`,
    :math:`\mu` the smaller eigenvalue of :math:`[[a, -b], [-b, c]]`. So the bound is
    :math:`\theta_0` when :math:`\mu \ge 0`, else :math:`\theta_0 + \mu \max\|Dz'\|^2`. ``a`` and
    ``b`` come from :math:`S z = Qz - J\theta` (accurate ``Qz``), not from an eigenvalue of the
    full matrix, whose rounding (1e-16 of its norm) times the workspace term is 1e-4 of the cost.

    Returns
    -------
    bound : float
    mu : float
    reduced : float
        ``c``, the smallest eigenvalue on the complement of the optimum (given, or computed).
    """
    if c is None:
        c = smallest_eigenvalue(st.reduced(theta))
    Dz = st.z * st.d
    nz = float(np.linalg.norm(Dz))
    v = (st.Qz - st.J @ theta) / st.d / nz  # S~ z^
    zh = Dz / nz
    a = float(zh @ v)
    b = float(np.linalg.norm(v - a * zh))
    mu = 0.5 * (a + c) - float(np.hypot(0.5 * (a - c), b))
    if mu >= 0:
        return float(theta[0]), mu, c
    tau = float(np.sum((st.d * _zmax(L, radius)) ** 2))
    bound = float(theta[0] + mu * tau)
    delta = _shift(a, b, c, zh[0], float(np.linalg.norm(st.P[0] * st.d[0])))
    if delta is not None:  # theta_0 - delta d_0^2 makes the 2 x 2 matrix PSD: a better bound
        bound = max(bound, float(theta[0] - delta * st.d[0] ** 2))
    return bound, mu, c


def _shift(a, b, c, z0, p):
    r"""Smallest :math:`y \ge 0` that makes the 2 x 2 test PSD after :math:`\theta_0 \to
    \theta_0 - y d_0^2`, or None.

    That adds :math:`y e_0 e_0^\top` to :math:`\tilde S`: ``a`` grows by :math:`y z_0^2`, ``b``
    by at most :math:`y |z_0| p` (:math:`p = \|P^\top e_0\|`), ``c`` does not fall (Weyl), so
    :math:`(a + y z_0^2) c \ge (b + y|z_0|p)^2` suffices: a quadratic in ``y``.
    """
    if c <= 0:
        return None
    qa, qb, qc = -((z0 * p) ** 2), z0 * z0 * c - 2.0 * b * abs(z0) * p, a * c - b * b
    if qc >= 0:
        return 0.0
    disc = qb * qb - 4.0 * qa * qc
    if qb <= 0 or disc < 0:
        return None
    return (-qb + np.sqrt(disc)) / (2.0 * qa) if qa < 0 else -qc / qb


def dual_check(Q, A, z, L, radius, search=True, max_evaluations=600, Qz=None):
    """Multipliers of stationarity at ``z`` (minimum-norm, then searched) and their bound.

    Returns
    -------
    dict
        ``theta``, ``bound``, ``min_eigenvalue`` (``mu`` of :func:`_bound`), ``reduced_eigenvalue``
        (on the complement of ``z``: >= 0 is a certificate), ``evaluations``.
    """
    st = Stationarity(Q, A, z, Qz)
    theta = st.minimum_norm()
    R = st.reduced(theta)
    evals = 1
    if positive_definite(R):  # certified at once: one eigenvalue for the record
        lam_r = smallest_eigenvalue(R)
    else:
        eig = np.linalg.eigh(R)  # the search starts from it
        lam_r = float(eig[0][0])
        if lam_r < 0 and search:
            theta, lam_r, evals = search_multipliers(
                st, theta, max_evaluations=max_evaluations, eig=eig
            )
    bound, lam, lam_r = _bound(st, theta, L, radius, lam_r)
    return {
        "theta": theta,
        "bound": bound,
        "min_eigenvalue": lam,
        "reduced_eigenvalue": lam_r,
        "evaluations": evals,
    }


class SE3Formulation(Formulation):
    """The SE(3) surrogate's relaxation as a DPP cvxpy problem (dual form; ``Q`` a Parameter).

    ``V`` is the PSD slack ``Q - nu E_00 - sum theta_k A_k``; :meth:`moment_matrix` returns the
    primal moment matrix (the dual variable of the PSD constraint).
    """

    relaxation = "se3"

    def __init__(self, data, constraints="default", noise=None, estimate=None):
        import cvxpy as cp

        name = constraints if isinstance(constraints, str) else "default"
        if name not in SETS:
            raise ValueError(f"Expected `constraints` in {SETS}, got {constraints!r}")
        self.A = constraint_set(name)
        self.constraint_names = [name]
        d = DIM
        self.Qp = cp.Parameter((d, d), symmetric=True)
        self.theta = cp.Variable(self.A.shape[0])
        self.parameters = {"Q": self.Qp}
        self.V = self.Qp - cp.reshape(self.A.T @ self.theta, (d, d), order="C")
        self._psd = self.V >> 0
        extra = (
            []
            if isinstance(constraints, str)
            else [c for f in constraints if callable(f) for c in f(self)]
        )
        self._build(-self.theta[0], [self._psd] + extra)
        self.noise = noise
        self.update(data, estimate)

    def update(self, data, estimate=None):
        """Set ``Q`` from a data set (scales from ``noise`` or the estimate's refiner record)."""
        self.data, self.n = data, data.n
        self.L = 1.0 if estimate is None else length_unit(*estimate.transforms)
        if estimate is None:  # no estimate to carry the lever arms: B's scales alone
            self.scales = surrogate_scales(None, self.noise)
            self.Q = se3_cost_matrix(data, self.L, *self.scales)
        else:
            self.scales = surrogate_weights(data, estimate, self.noise)
            self.Q = weighted_cost_matrix(data, self.L, *self.scales)
        self.Qp.value = self.Q
        return self

    def solve(self, solver="SCS", **options):
        out = super().solve(solver=solver, **options)
        out["bound"] = -out["bound"]  # the problem minimises -nu
        return out

    def moment_matrix(self):
        return np.asarray(self._psd.dual_value, float)

    def round(self):
        """(X, Y, Z) from the leading eigenvector of the moment matrix, polished."""
        v = np.linalg.eigh(self.moment_matrix())[1][:, -1]
        v = v / v[0]
        poses = []
        for r, t in (
            (RX, TX),
            (RY, TY),
            (RZ, TZ),
        ):
            T = np.eye(4)
            T[:3, :3] = project_so3(v[r : r + 9].reshape(3, 3))
            T[:3, 3] = v[t : t + 3] * self.L
            poses.append(T)
        return polish(self.Q, *poses, self.L)[0]

    def certify(self, estimate, tol=SE3_TOL, radius=10.0):
        return certify_se3(
            self.data,
            estimate,
            noise=self.noise,
            tol=tol,
            radius=radius,
            constraints=self.constraint_names[0],
        )


def _distance(P1, P2):
    deg = max(
        rad_to_deg(np.arccos(np.clip((np.trace(a[:3, :3].T @ b[:3, :3]) - 1) / 2, -1, 1)))
        for a, b in zip(P1, P2, strict=True)
    )
    mm = max(m_to_mm(np.linalg.norm(a[:3, 3] - b[:3, 3])) for a, b in zip(P1, P2, strict=True))
    return float(deg), float(mm)


def certify_se3(
    data,
    estimate,
    noise=None,
    constraints="redundant",
    tol=SE3_TOL,
    radius=10.0,
    full=False,
    max_evaluations=600,
):
    """Certificate of a whole estimate (X, Y, Z) for the SE(3) surrogate (module docstring).

    Parameters
    ----------
    data : CalibrationData
    estimate : Estimate
        Typically the ML refiner's (its ``diagnostics["noise"]`` gives the weights).
    noise : NoiseModel or (float, float), optional
        The noise model that weights the surrogate (a pair: B's rotation rad, translation m);
        default the estimate's record.
    constraints : {"default", "redundant", "learned"}
    tol : float
        Relative gap accepted as tight.
    radius : float
        Workspace radius (m) within which the bound holds when the certificate matrix is not PSD.
    full : bool
        Solve the full SDP (cvxpy/SCS, minutes) when the dual check does not certify.
    max_evaluations : int
        Evaluations the multiplier search may use (200 took 0.63 s CPU at load 3-5).

    Returns
    -------
    dict
        ``bound``, ``cost``, ``relative_gap``, ``tight``, ``distance_deg``, ``distance_mm``,
        ``method`` ("dual check" or "sdp"), ``check_time_s``, ``sdp_time_s``, ``min_eigenvalue``,
        ``reduced_eigenvalue``, ``evaluations``, ``polish_iterations``, ``constraints``,
        ``constraint_rows``,
        ``radius_m``, ``time_s`` and ``surrogate``.
    """
    t0 = time.perf_counter()
    X0, Y0, Z0 = (np.asarray(T, float) for T in estimate.transforms)
    weights = surrogate_weights(data, estimate, noise)
    L = length_unit(X0, Y0, Z0)
    M = weighted_residual_matrices(data, L, *weights).reshape(-1, DIM)
    Q = gram(M)
    A = constraint_set(constraints)
    (X, Y, Z), iters = polish(Q, X0, Y0, Z0, L)
    z = lift_vector(X, Y, Z, L)
    r = M @ z
    cost = float(r @ r)  # not z^T Q z: no cancellation when the cost is ~0
    chk = dual_check(Q, A, z, L, radius, max_evaluations=max_evaluations, Qz=M.T @ r)
    t_check = time.perf_counter() - t0

    # The size of the terms that cancel in z^T Q z: what rounding in the bound is relative to.
    scale = float(np.abs(z) @ np.abs(Q) @ np.abs(z))

    rounding = ROUNDING

    def rel(b):
        return float((cost - b) / max(cost, COST_FLOOR * data.n, rounding * scale / tol))

    out = {
        "cost": cost,
        "bound": chk["bound"],
        "method": "dual check",
        "min_eigenvalue": chk["min_eigenvalue"],
        "reduced_eigenvalue": chk["reduced_eigenvalue"],
        "evaluations": chk["evaluations"],
        "check_time_s": t_check,
        "sdp_time_s": None,
    }
    if rel(chk["bound"]) > tol and full:
        out.update(_full_sdp(data, estimate, noise, constraints, Q, A, L, radius, cost))
        X, Y, Z = out.pop("poses") or (X, Y, Z)
        cost = out["cost"]
    deg, mm = _distance((X, Y, Z), (X0, Y0, Z0))
    gap = rel(out["bound"])
    # A bound above the cost means the multipliers are inaccurate (a PSD matrix cannot give it).
    consistent = gap >= -tol
    out.update(
        relative_gap=gap,
        consistent=bool(consistent),
        tight=bool(consistent and gap <= tol),
        distance_deg=deg,
        distance_mm=mm,
        polish_iterations=iters,
        cost_scale=scale,
        rounding=ROUNDING * scale,
        constraints=constraints,
        constraint_rows=int(A.shape[0]),
        radius_m=radius,
        time_s=time.perf_counter() - t0,
        surrogate=SURROGATE,
    )
    return out


#: The surrogate in words (``certify_se3(...)["surrogate"]``); see the module docstring.
SURROGATE = (
    "sum_i ||R_A R_X R_B - R_Y R_C R_Z||_F^2 / (2 s_r,i^2) + |W_i (t(A X B) - t(Y C Z))|^2, "
    "s_r,i and W_i from the noise model's residual covariance at the estimate (lever arms included)"
)


def _full_sdp(data, estimate, noise, constraints, Q, A, L, radius, cost):
    """The full SDP through cvxpy/SCS: its bound, and its rounding when that is a better basin."""
    t1 = time.perf_counter()
    form = SE3Formulation(data, constraints, noise=noise, estimate=estimate)
    form.solve(solver="SCS", eps=1e-9, max_iters=20000)
    theta = np.asarray(form.theta.value, float)
    st = Stationarity(Q, A, lift_vector(*estimate.transforms, L))
    bound, lam, _ = _bound(st, theta, L, radius)
    cand = form.round()
    zc = lift_vector(*cand, L)
    poses = None
    if float(zc @ Q @ zc) < cost:  # the SDP found a better basin: the estimate is not global
        poses, cost = cand, float(zc @ Q @ zc)
        bound = max(bound, dual_check(Q, A, zc, L, radius)["bound"])
    return {
        "bound": bound,
        "min_eigenvalue": lam,
        "method": "sdp",
        "sdp_time_s": time.perf_counter() - t1,
        "cost": cost,
        "poses": poses,
    }
