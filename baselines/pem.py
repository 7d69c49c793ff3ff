r"""PEM, the "physical ensemble method" of Wu, Chen, Hu et al. (LibC3P, 2025).

The closed chain :math:`A_i X B_i = Y C_i Z` is written in three physically
equivalent forms (the chain itself, its inverse, and the chain re-read from the
tracker side), and their 4x4 differences are stacked into one residual,

.. math::

    E_{1,i} &= A_i X B_i - Y C_i Z, \\
    E_{2,i} &= B_i^{-1} X^{-1} A_i^{-1} - Z^{-1} C_i^{-1} Y^{-1}, \\
    E_{3,i} &= C_i Z B_i^{-1} - Y^{-1} A_i X ,

each scaled by :math:`1/\sqrt{n}`. The cost :math:`\tfrac12 \sum \|E\|_F^2`
is minimised over :math:`(X, Y, Z) \in SE(3)^3` by Levenberg–Marquardt with
left updates :math:`T \leftarrow \exp(\delta^\wedge) T` (``(omega, v)``
order), damping :math:`\lambda_0 = 10^{-3}`, :math:`\times 10` on a rejected
step and :math:`\times 0.2` on an accepted one (clamped to
:math:`[10^{-12}, 10^{12}]`), stopping when the gradient or the step norm is
below :math:`10^{-10}` or after 120 iterations. The first run starts at the
identity; each further *restart* starts every unknown at an independent random
transform, :math:`\exp(\hat w)` with :math:`w \sim N(0, 0.8^2 I)` and
translation :math:`\sim N(0, 1\,\mathrm{m}^2 I)`; the run with the smallest
final cost is kept. The defaults are those of the authors' C++
(``solveAXB_YCZ_PEM``, 3 runs in all).

Deviation from the source, with the reason: the Jacobian is analytic
(:math:`\partial(L\,T\,R)/\partial\delta = L\,G_k\,T\,R` for the generators
:math:`G_k`) where the authors difference the residual with a step of
:math:`10^{-6}`; it is the limit of theirs, costs one pass instead of 18, and
does not change which start reaches which minimum. The random starts use
numpy's generator (``rng``), so a seed reproduces a run here but not the C++'s
Armadillo stream; the failure rate over seeds is the comparable statistic
(``tests/fixtures/peers``).

References
----------
J. Wu, Y. Chen, J. Hu et al., "Physical ensemble methods for closed-chain
calibration" (LibC3P), arXiv:2509.06285, 2025; code:
https://github.com/zarathustr/LibC3P (``c3p_accuracy_comparison/src``).
"""

from __future__ import annotations

import time

import numpy as np

from relax.estimate import Estimate
from relax.registry import Initializer, Requirements
from relax.se3 import exp_se3, inverse_transform, make_transform
from relax.so3 import exp_so3, hat

__all__ = ["pem_initializer", "pem_solve", "pem_residual", "INITIALIZER", "RESTARTS"]

#: Runs in all (the identity start and the random ones): the authors' default.
RESTARTS = 3
#: Iterations per run (the authors' ``opts.max_iters`` for AXB = YCZ).
MAX_ITERATIONS = 120
#: Standard deviations of the random starts: rotation vector (rad), translation (m).
START_SIGMA = (0.8, 1.0)
_LAMBDA0, _UP, _DOWN, _TOL = 1e-3, 10.0, 0.2, 1e-10
MIN_MEASUREMENTS = 3


def _generators():
    """The six 4x4 generators of se(3) in the ``(omega, v)`` order, shape (6, 4, 4)."""
    G = np.zeros((6, 4, 4))
    for k in range(3):
        G[k, :3, :3] = hat(np.eye(3)[k])
        G[3 + k, k, 3] = 1.0
    return G


_G = _generators()


def _errors(A, B, C, Ai, Bi, Ci, X, Y, Z):
    """The three forms' residuals (3, n, 3, 4) and the products the Jacobian reuses."""
    Xi, Yi, Zi = inverse_transform(X), inverse_transform(Y), inverse_transform(Z)
    AX, CZ, YC, CiYi = A @ X, C @ Z, Y @ C, Ci @ Yi
    XB, ZBi, YiA, BiXi = X @ B, Z @ Bi, Yi @ A, Bi @ Xi
    E = np.stack([A @ XB - YC @ Z, BiXi @ Ai - Zi @ CiYi, C @ ZBi - YiA @ X])
    parts = (Yi, Zi, AX, CZ, YC, CiYi, XB, ZBi, YiA, BiXi)
    return E[:, :, :3, :], parts


def _lgr(L, R):
    """``L G_k R`` for the six generators: (n, 3, 4, 6) from L, R of shape (n or 1, 4, 4)."""
    # L G_k R = (L[:, :, :3] hat(e_k) R[:, :3]) for rotations, L[:, :, k] R[:, 3] for translations
    out = np.empty(np.broadcast_shapes(L.shape, R.shape)[:1] + (3, 4, 6))
    L3, R3 = L[:, :3, :3], R[:, :3, :]
    for k in range(3):
        out[..., k] = L3 @ (_G[k, :3, :3] @ R3)
    out[..., 3:] = L3[:, :, None, :] * R[:, 3, None, :, None]
    return out


def _jacobian(A, C, X, Y, Z, Ai, parts):
    """Jacobians (3, n, 3, 4, 18) of the three forms under left updates of X, Y, Z."""
    Yi, Zi, AX, CZ, YC, CiYi, XB, ZBi, YiA, BiXi = parts
    X, Y, Z, Yi, Zi = X[None], Y[None], Z[None], Yi[None], Zi[None]
    I4 = np.eye(4)[None]
    n = len(A)
    J = np.empty((3, n, 3, 4, 18))
    # Form 1: A X B - Y C Z
    J[0, ..., 0:6] = _lgr(A, XB)
    J[0, ..., 6:12] = -_lgr(I4, YC @ Z)
    J[0, ..., 12:18] = -_lgr(YC, Z)
    # Form 2: B^-1 X^-1 A^-1 - Z^-1 C^-1 Y^-1 (d T^-1 = -T^-1 G)
    J[1, ..., 0:6] = -_lgr(BiXi, Ai)
    J[1, ..., 6:12] = _lgr(Zi @ CiYi, I4)
    J[1, ..., 12:18] = _lgr(Zi, CiYi)
    # Form 3: C Z B^-1 - Y^-1 A X
    J[2, ..., 0:6] = -_lgr(YiA, X)
    J[2, ..., 6:12] = _lgr(Yi, AX)
    J[2, ..., 12:18] = _lgr(C, ZBi)
    return J


def pem_residual(A, B, C, X, Y, Z):
    """The stacked PEM residual (3 n 12,), scaled by ``1/sqrt(n)`` as in the source."""
    Ai, Bi, Ci = inverse_transform(A), inverse_transform(B), inverse_transform(C)
    E, _ = _errors(A, B, C, Ai, Bi, Ci, X, Y, Z)
    return E.ravel() / np.sqrt(len(A))


def _lm(A, B, C, inv, start, max_iterations):
    """One Levenberg–Marquardt run of the authors' schedule from ``start`` (X, Y, Z)."""
    s = 1.0 / np.sqrt(len(A))
    T = list(start)
    E, parts = _errors(A, B, C, *inv, *T)
    r, Jm = s * E.ravel(), s * _jacobian(A, C, *T, inv[0], parts).reshape(-1, 18)
    cost, lam, done, stop = 0.5 * r @ r, _LAMBDA0, 0, "max_iterations"
    for done in range(max_iterations):  # noqa: B007 - ``done`` is reported after the loop
        g = Jm.T @ r
        if np.linalg.norm(g) < _TOL:
            stop = "gradient"
            break
        d = np.linalg.solve(Jm.T @ Jm + lam * np.eye(18), -g)
        if np.linalg.norm(d) < _TOL:
            stop = "step"
            break
        new = [exp_se3(d[6 * k : 6 * k + 6]) @ T[k] for k in range(3)]
        E, parts = _errors(A, B, C, *inv, *new)
        rn = s * E.ravel()
        cn = 0.5 * rn @ rn
        if cn < cost:
            T, r, cost = new, rn, cn
            Jm = s * _jacobian(A, C, *T, inv[0], parts).reshape(-1, 18)
            lam = max(1e-12, lam * _DOWN)
        else:
            lam = min(1e12, lam * _UP)
    return T, float(cost), done, stop


def _random_start(rng):
    w = START_SIGMA[0] * rng.standard_normal(3)
    return make_transform(exp_so3(w), START_SIGMA[1] * rng.standard_normal(3))


def pem_solve(A, B, C, restarts=RESTARTS, rng=None, max_iterations=MAX_ITERATIONS):
    """PEM on joint measurements: identity start plus ``restarts - 1`` random ones.

    Parameters
    ----------
    A, B, C : ndarray, shape (n, 4, 4)
    restarts : int
        Runs in all, the first from the identity (the authors' ``max_restarts``).
    rng : int or numpy.random.Generator, optional
        Seed of the random starts.
    max_iterations : int

    Returns
    -------
    X, Y, Z : ndarray, shape (4, 4)
    info : dict
        ``cost`` of the kept run, ``run`` (its index, 0 = identity), ``costs`` of
        every run, ``iterations`` and ``stop`` of the kept run.
    """
    rng = np.random.default_rng(rng)
    inv = (inverse_transform(A), inverse_transform(B), inverse_transform(C))
    best, costs = None, []
    for run in range(restarts):
        start = [np.eye(4)] * 3 if run == 0 else [_random_start(rng) for _ in range(3)]
        T, cost, it, stop = _lm(A, B, C, inv, start, max_iterations)
        costs.append(cost)
        if best is None or cost < best[1]:
            best = (T, cost, run, it, stop)
    T, cost, run, it, stop = best
    info = {"cost": cost, "run": run, "costs": costs, "iterations": it, "stop": stop}
    return T[0], T[1], T[2], info


def _check_options(restarts, max_iterations):
    for name, value in (("restarts", restarts), ("max_iterations", max_iterations)):
        if isinstance(value, bool) or int(value) != value or value < 1:
            raise ValueError(f"Expected `{name}` to be a positive integer, got {value!r}")


def pem_initializer(data, restarts=RESTARTS, rng=None, max_iterations=MAX_ITERATIONS) -> Estimate:
    """PEM (LibC3P) on the joint measurements; held-still groups are not used.

    Parameters
    ----------
    data : CalibrationData
    restarts : int
        Runs in all, the first from the identity (default 3, the authors').
    rng : int or numpy.random.Generator, optional
        Seed of the random starts.
    max_iterations : int
        Levenberg–Marquardt iterations per run (default 120, the authors').

    Returns
    -------
    Estimate
        ``method="pem"``; diagnostics from :func:`pem_solve`.
    """
    _check_options(restarts, max_iterations)
    t0 = time.perf_counter()
    X, Y, Z, info = pem_solve(data.A, data.B, data.C, int(restarts), rng, int(max_iterations))
    return Estimate(X, Y, Z, method="pem", wall_time=time.perf_counter() - t0, diagnostics=info)


#: The ``"pem"`` entry of the initializer registry (entry point ``axbycz.initializers``).
INITIALIZER = Initializer(
    "pem",
    pem_initializer,
    "Physical ensemble method: LM on the chain and two equivalent forms, identity "
    "start plus random restarts",
    "J. Wu, Y. Chen, J. Hu et al., arXiv:2509.06285 (LibC3P), 2025. "
    "https://github.com/zarathustr/LibC3P",
    Requirements(min_measurements=MIN_MEASUREMENTS),
)
