r"""Certifying a whole estimate: the SE(3) surrogate (:mod:`relax.sdp.se3_lift`) at its optimum.

:func:`certify_se3` takes a refined estimate and

1. weights the surrogate by the noise model at the estimate (:func:`surrogate_weights`: each
   measurement's residual covariance, B's noise plus A's and C's through the adjoints, so the
   lever arms of the robots' rotation noise are in the translation weights), divided by one
   common scale (:func:`normalised_weights`: scale-invariant, so noise-free data, whose
   estimated noise is the refiner's floor 1e-12, certify with the defaults);
2. polishes the estimate to the surrogate's local optimum (:func:`polish`: Levenberg–Marquardt
   on SE(3)^3 with right perturbations, every step checked to lower the cost; the residuals are
   linear in the lift, so the Jacobian is exact; the undamped Gauss–Newton of before raised
   ``Singular matrix`` at n = 4);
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
stationarity residual (:func:`~relax.sdp.se3_multipliers.bound_from_multipliers`) and
:math:`\|Dz\|^2 \le \sum_i d_i^2 z_{i,\max}^2` over
poses whose translations lie within ``radius`` (m) of the origin (rotation entries are at most
1): valid on that workspace, exact (:math:`\theta_0`) whenever :math:`\mu \ge 0`; no eigenvalue
tolerance. When the rounding-size residual leaves :math:`\mu` just below zero, :math:`\theta_0`
is lowered by the least amount that makes it PSD (measured: 1e-11 of the cost). The surrogate
is a sum of squares, so 0 is a bound too (the better one for exact fits: n = 3, 4, noise-free).
Its arithmetic rounds at about ``rounding`` = :data:`ROUNDING` :math:`|z|^\top|Q||z|` (the
terms that cancel in :math:`z^\top Q z`: metre-size translations against sub-millimetre
noise). The gap is reported relative to the cost, the rounding apart, and tight means
:math:`f - \beta \le \mathrm{tol}\,f + \mathrm{rounding}` (:mod:`relax.sdp.se3_verdict`;
before, the rounding floored the gap's denominator, 68x to 7e5x the cost at 0.1x-0.001x noise,
so a gap of 5.5e-5 of the cost read as 8e-11). ``tight`` is about the polished point;
``estimate_in_basin`` says whether the estimate lies within its own 95 % region of it.

Measured (section 3.1 simulation, the truth as the estimate, weights from the simulation's
noise model; shared 2-core machine at load 5-7):

- The weights (in the noise model's units, ``cost * weight_scale**2``): the optimal cost is
  4.5-6.3 per measurement at every noise level (was ~220 with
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
- With the normalised weights (:data:`WEIGHT_REFERENCE`), the damped polish and the estimate's
  basin, in interleaved runs of ``studies.bench.certify`` (load 11, the joint rows alone):
  median 33.4 ms at n = 120, 1x (49.0 before), 46.7 ms at 10x (60.3 before), 3-5 search
  evaluations (5-13 before); with the 30 hand-eye rows in too, 44.7 and 62.5 ms.
- Through the CLI (ML estimate, noise estimated by the refiner; n = 40 and 120 at the paper's
  noise): tight, the certified optimum 0.013-0.020 deg and 0.09-0.35 mm from the ML estimate.

Reported (:class:`relax.contracts.SE3CertificateRecord`): ``bound``, ``cost`` (surrogate at the
polished optimum, normalised weights), ``gap``, ``relative_gap`` (over the cost), ``rounding``
and ``rounding_relative``, ``tight``, ``tight_by_rounding``, ``reason`` (why not, in words),
``estimate_in_basin`` with its Mahalanobis distance and threshold, ``distance_deg`` /
``distance_mm`` (largest rotation / translation difference of X, Y, Z between the certified
optimum and the estimate), ``degenerate_weights``, ``weight_scale``, the smallest reduced
eigenvalue, the search's evaluations, the times of the check and of the SDP.
"""

from __future__ import annotations

import time

import numpy as np

from ..se3 import exp_se3
from ..so3 import project_so3
from ..units import m_to_mm, rad_to_deg
from ._formulation import Formulation
from .se3_lift import (
    DIM,
    RX,
    RY,
    RZ,
    SETS,
    TX,
    TY,
    TZ,
    gram,
    lift_vector,
    tangent_jacobian,
    weighted_cost_matrix,
    weighted_residual_matrices,
)
from .se3_lift import constraints as constraint_set
from .se3_lift import cost_matrix as se3_cost_matrix
from .se3_multipliers import Stationarity, bound_from_multipliers, dual_check

__all__ = [
    "certify_se3",
    "SE3Formulation",
    "polish",
    "polish_poses",
    "dual_check",
    "surrogate_scales",
]

#: Relative gap accepted as tight for the SE(3) certificate (the issue's goal).
SE3_TOL = 1e-6
#: Relative rounding of the bound: ``DIM`` times the unit roundoff, of the size of the terms that
#: cancel in ``z^T Q z`` (``|z|^T |Q| |z|``). Reported apart from the gap (``rounding``): a gap
#: within it is tight (noise-free data, whose cost is itself rounding), never divided away.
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


def normalised_weights(data, estimate, noise=None):
    r""":func:`surrogate_weights` divided by one common scale, so the surrogate is scale-invariant.

    The scale ``c`` makes the median over measurements of each one's largest weight
    (:math:`\max(1/\sigma_{r,i}, \|W_i\|_2)`) equal to :data:`WEIGHT_REFERENCE`: the weights
    are then the same size whatever the noise level, and so are ``Q`` and its multipliers.
    Before, the weights grew as the estimated noise went to zero (noise-free data: the
    refiner's floor of 1e-12), ``Q`` reached 1e27 and the multiplier search, whose gradient in
    the multipliers shrinks as ``Q`` grows, stopped at once: not certified. The relative gap,
    the eigenvalue tests and the optimum do not depend on ``c``; the cost in the noise model's
    units (a chi-square) is ``c**2`` times the normalised one.

    Returns
    -------
    rotation_sd : ndarray, shape (n,)
    translation_whitening : ndarray, shape (n, 3, 3)
    weight_scale : float
        ``c``.
    """
    return normalise(*surrogate_weights(data, estimate, noise))


def normalise(sd, W):
    """``(sd * c, W / c, c)``: the common scale ``c`` of :func:`normalised_weights` applied to
    per-measurement rotation sds (n,) and translation whitenings (n, 3, 3) of any chain."""
    largest = np.maximum(1.0 / sd, np.linalg.norm(W, ord=2, axis=(1, 2)))
    c = float(np.median(largest)) / WEIGHT_REFERENCE
    return sd * c, W / c, c


#: The median measurement's largest weight after :func:`normalised_weights`. Any fixed value
#: makes the surrogate scale-invariant; the multiplier search (L-BFGS in the multipliers' own
#: units) is not indifferent to which. Measured search evaluations on 10 sets each (the truth as
#: the estimate, paper's Table 2 noise): at n = 120, 10x, references 1 / 3 / 10 / 30 / 100 /
#: 1000 took 4-23 / 3-9 / 3-5 / 3-10 / 5-11 / 8-17; at n = 30, 10x, 1 took 7-600 (one set not
#: certified), 10 took 3-5.
WEIGHT_REFERENCE = 10.0


def length_unit(*poses):
    """The lift's length unit L (m): the RMS translation of the estimate's poses, at least 1 mm."""
    t = np.concatenate([T[:3, 3] for T in poses])
    return max(float(np.sqrt(np.mean(t * t))), 1e-3)


def polish(Q, X, Y, Z, L, max_iter=50, tol=1e-13, M=None):
    """Surrogate's local optimum from (X, Y, Z): Levenberg–Marquardt on SE(3)^3.

    The Gauss–Newton matrix ``J^T Q J`` is exact (``f = z^T Q z``) but singular or ill
    conditioned when the data leave directions free (n = 4, a noise estimate at the refiner's
    floor): the undamped step raised ``Singular matrix`` or diverged (cost 4e38). Each step is
    damped, ``(J^T Q J + lam D) step = -J^T Q z`` with ``D`` its floored diagonal, and taken only
    when it lowers the cost; ``lam`` grows tenfold on a refusal and shrinks tenfold on success
    (from 1e-9: the Gauss–Newton step wherever that is well posed).

    Parameters
    ----------
    Q : ndarray, shape (145, 145)
    X, Y, Z : ndarray, shape (4, 4)
    L : float
        The lift's length unit (m).
    max_iter : int
        Accepted steps at most.
    tol : float
        Converged when a step's norm is below ``tol * (1 + |t| / L)``.
    M : ndarray, shape (m, 145), optional
        Weighted residual matrix with ``Q = M^T M``: the cost as ``|M z|^2`` (no cancellation
        near a zero cost).

    Returns
    -------
    poses : (ndarray, ndarray, ndarray)
    iterations : int
    converged : bool
        The step criterion met, or no step that lowers the cost at any damping (a minimum to
        rounding); False when ``max_iter`` steps were taken before either.
    """
    return polish_poses(Q, (X, Y, Z), L, _lift_xyz, _jacobian_xyz, max_iter, tol, M)


def _lift_xyz(poses, L):
    return lift_vector(*poses, L)


def _jacobian_xyz(poses, L):
    return tangent_jacobian(*poses, L)


def polish_poses(Q, poses, L, lift, jacobian, max_iter=50, tol=1e-13, M=None):
    """:func:`polish` for any lift: ``lift(poses, L) -> z`` (d,), ``jacobian(poses, L)`` (d, 6k)
    in the poses' right perturbations; ``poses`` a sequence of k (4, 4). Returns as
    :func:`polish` (the poses a tuple)."""

    def cost_and_qz(z):
        if M is None:
            qz = Q @ z
            return float(z @ qz), qz
        r = M @ z
        return float(r @ r), M.T @ r

    poses = tuple(poses)
    z = lift(poses, L)
    f, qz = cost_and_qz(z)
    # The cost rounds at about eps |z|^T |Q| |z| (z^T Q z: terms that cancel) or 2 eps |r| ||M||z||
    # (|M z|^2, r = M z): a step within that is no rise, so the steps go on sharpening the
    # stationarity (that the multipliers need) after the cost stops falling visibly.
    eps = float(np.finfo(float).eps)
    absQ, absM = (np.abs(Q), None) if M is None else (None, np.abs(M))

    def slack_at(z, f):
        if M is None:
            return 16 * eps * float(np.abs(z) @ absQ @ np.abs(z))
        return 16 * eps * np.sqrt(f) * float(np.linalg.norm(absM @ np.abs(z)))

    lam = 1e-9
    for it in range(1, max_iter + 1):
        slack = slack_at(z, f)
        J = jacobian(poses, L)
        H = J.T @ Q @ J
        H = 0.5 * (H + H.T)
        g = J.T @ qz
        d = np.maximum(np.diag(H), 1e-12 * max(float(np.max(np.diag(H))), 1e-300))
        while True:
            try:
                step = -np.linalg.solve(H + lam * np.diag(d), g)
            except np.linalg.LinAlgError:
                step = None
            if step is not None and np.all(np.isfinite(step)):
                E = exp_se3(step.reshape(len(poses), 6))  # one batched call for the poses
                moved = tuple(T @ E[k] for k, T in enumerate(poses))
                z_new = lift(moved, L)
                f_new, qz_new = cost_and_qz(z_new)
                if f_new <= f + slack:
                    break
            lam *= 10.0
            if lam > 1e16:  # no step lowers the cost: a minimum to rounding
                return poses, it, True
        poses, z, f, qz = moved, z_new, f_new, qz_new
        lam = max(0.1 * lam, 1e-12)
        t = np.concatenate([T[:3, 3] for T in poses])
        if np.linalg.norm(step) < tol * (1.0 + np.linalg.norm(t) / L):
            return poses, it, True
    return poses, max_iter, False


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
        data = data.as_measurements()  # the paired held-still rows too, as the refiner
        self.data, self.n = data, data.n
        self.L = 1.0 if estimate is None else length_unit(*estimate.transforms)
        if estimate is None:  # no estimate to carry the lever arms: B's scales alone
            self.scales = surrogate_scales(None, self.noise)
            self.Q = se3_cost_matrix(data, self.L, *self.scales)
        else:
            *self.scales, self.weight_scale = normalised_weights(data, estimate, self.noise)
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
    from .se3_verdict import basin, gap_verdict

    t0 = time.perf_counter()
    # Every row of A X B = Y C Z, the paired held-still rows too: what the ML refiner fitted.
    data = data.as_measurements()
    X0, Y0, Z0 = (np.asarray(T, float) for T in estimate.transforms)
    *weights, weight_scale = normalised_weights(data, estimate, noise)
    L = length_unit(X0, Y0, Z0)
    M = weighted_residual_matrices(data, L, *weights).reshape(-1, DIM)
    Q = gram(M)
    A = constraint_set(constraints)
    out, poses, state = lifted_check(
        Q, M, A, (X0, Y0, Z0), L, _lift_xyz, _jacobian_xyz, radius, max_evaluations, t0
    )
    cost, rounding = out["cost"], state["rounding"]
    if full and not gap_verdict(cost, out["bound"], rounding, tol)["tight"]:
        out.update(_full_sdp(data, estimate, noise, constraints, Q, A, L, radius, cost))
        poses = out.pop("poses") or poses
    model = _noise_model(estimate, noise)
    return lifted_verdict(
        out,
        poses,
        (X0, Y0, Z0),
        state,
        model,
        lambda optimum: basin(data, estimate, optimum, model),
        tol,
        t0,
        weight_scale=weight_scale,
        constraints=constraints,
        constraint_rows=int(A.shape[0]),
        radius_m=radius,
        surrogate=SURROGATE,
    )


def lifted_check(Q, M, A, poses0, L, lift, jacobian, radius, max_evaluations, t0, zmax=None):
    """The polish and the dual check of a lifted surrogate ``|M z|^2`` (any chain's lift).

    Parameters
    ----------
    Q, M : ndarray, shape (d, d), (m, d)
        ``Q = M^T M``.
    A : scipy.sparse matrix, shape (k, d * d)
    poses0 : sequence of ndarray, shape (4, 4)
        The estimate's unknowns.
    L : float
    lift, jacobian : callable
        As for :func:`polish_poses`.
    radius : float
    max_evaluations : int
    t0 : float
        ``time.perf_counter()`` at the start of the certificate.
    zmax : ndarray, shape (d,), optional
        Default that of the 145-entry lift.

    Returns
    -------
    out : dict
        The dual check's fields (``cost``, ``bound``, ``method``, eigenvalues, evaluations,
        ``check_time_s``, ``sdp_time_s``).
    poses : tuple of ndarray
        The polished point.
    state : dict
        ``iterations``, ``converged``, ``scale``, ``rounding`` for :func:`lifted_verdict`.
    """
    poses, iters, converged = polish_poses(Q, poses0, L, lift, jacobian, max_iter=POLISH_STEPS, M=M)
    z = lift(poses, L)
    r = M @ z
    cost = float(r @ r)  # not z^T Q z: no cancellation when the cost is ~0
    # The size of the terms that cancel in z^T Q z: what rounding in the bound is relative to.
    scale = float(np.abs(z) @ np.abs(Q) @ np.abs(z))
    rounding = ROUNDING * scale
    # A cost within rounding of zero is certified by f >= 0 (below): the search is kept short.
    budget = max_evaluations if cost > rounding else min(max_evaluations, EXACT_FIT_SEARCH)
    chk = dual_check(Q, A, z, L, radius, max_evaluations=budget, Qz=M.T @ r, zmax=zmax)
    t_check = time.perf_counter() - t0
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
    state = {"iterations": iters, "converged": converged, "scale": scale, "rounding": rounding}
    return out, poses, state


def lifted_verdict(out, poses, poses0, state, model, basin_at, tol, t0, **fields):
    """The verdict of :func:`lifted_check`'s record: the bound, tight or not, why, the basin.

    ``model``: the noise model (a NoiseModel or a chain's mapping of stream to scales);
    ``basin_at(optimum)``: the basin fields of :func:`relax.sdp.se3_verdict.basin`;
    ``fields``: recorded as given. Returns ``out`` updated.
    """
    from .se3_verdict import degenerate_weights, gap_verdict, partly_floored, reason

    cost, rounding = out["cost"], state["rounding"]
    # The surrogate is a sum of squares: 0 is a valid bound too, the better one when the data fit
    # exactly (n = 3, 4 or noise-free) and the multipliers' bound is rounding below it.
    out["multiplier_bound"] = out["bound"]
    out["bound"] = max(out["bound"], 0.0)
    out.update(gap_verdict(cost, out["bound"], rounding, tol), rounding=rounding)
    deg, mm = _distance(poses, poses0)
    out["degenerate_weights"] = degenerate_weights(model)
    # Tight by rounding alone, with one part of the noise at the floor and the other measured:
    # the measured part's cost is below the rounding of the other, so nothing certifies it.
    out["hidden_by_rounding"] = bool(out["tight_by_rounding"] and partly_floored(model))
    if out["hidden_by_rounding"]:
        out["tight"] = out["tight_by_rounding"] = False
    out.update(basin_at(poses) if out["tight"] else _NO_BASIN)
    out.update(
        reason=reason(out, model, state["converged"], POLISH_STEPS),
        distance_deg=deg,
        distance_mm=mm,
        polish_iterations=state["iterations"],
        polish_converged=bool(state["converged"]),
        cost_scale=state["scale"],
        **fields,
        time_s=time.perf_counter() - t0,
    )
    return out


#: Search evaluations when the cost is within rounding of zero (exact fits: n = 3, 4, noise-free);
#: the default 600 took 107 s of process time at n = 4, 10x (shared machine, load 11), to
#: certify nothing that f >= 0 does not.
EXACT_FIT_SEARCH = 20
#: Steps the polish may take from the estimate.
POLISH_STEPS = 100
#: The basin fields of an uncertified point: no certified optimum to compare the estimate with.
_NO_BASIN = {"basin_mahalanobis": None, "basin_threshold": None, "estimate_in_basin": False}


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
    bound, lam, _ = bound_from_multipliers(st, theta, L, radius)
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
