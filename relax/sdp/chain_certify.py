r"""``--certify se3`` for any chain: is the ML estimate the global optimum of the SE(3) surrogate?

:func:`certify_chain` is :func:`relax.sdp.se3_relax.certify_se3` with the chain's own lift
(:class:`relax.sdp.chain_lift.ChainLift`) and weights: the same polish, the same dual check
(minimum-norm multipliers, then the search), the same bound and verdict
(:func:`~relax.sdp.se3_relax.lifted_check`, :func:`~relax.sdp.se3_relax.lifted_verdict`).

Surrogate. The residual of measurement i is the top 3 x 4 block of
:math:`D_i = \mathrm{left}_i - \mathrm{right}_i`. With the measured stream S at position k of
its side, :math:`D_i = \mathrm{Pre}\,(S_i - \hat S_i)\,\mathrm{Post}` and
:math:`S_i = \hat S_i\exp(-r_i^\wedge)` (the refiner's residual), so to first order

.. math::

    D_i \approx -\,\mathrm{Pre}\,\hat S_i\; r_i^\wedge\; \mathrm{Post}:\quad
    \Delta R = -R_{\mathrm{pre}}\,\omega^\wedge R_{\mathrm{post}},\quad
    \Delta t = -R_{\mathrm{pre}}\,(v - t_{\mathrm{post}}^\wedge\,\omega)

(for an inverted S, :math:`\mathrm{Pre}` without S and :math:`\mathrm{Post}` with
:math:`S^{-1}`). Its weights come from the refiner's residual covariance :math:`\Sigma_i`
(:func:`relax.chain.problem.stream_covariances`: every stream's scales, through the adjoints):
the rotation rows are divided by :math:`\sqrt 2\,\sigma_{r,i}`,
:math:`\sigma_{r,i}^2 = \mathrm{tr}\,\Sigma_{i,\omega\omega}/3` (the chordal distance is
:math:`2\theta^2` to second order), the translation rows whitened by
:math:`W_i = L_i^{-1}R_{\mathrm{pre}}^\top`, :math:`L_iL_i^\top = G\Sigma_iG^\top`,
:math:`G = [-t_{\mathrm{post}}^\wedge,\ I]` (so the lever arm of the rotation noise after S is
in the translation weight; for ``"A X B = Y C Z"``, S = B last on its side, this is
:func:`~relax.sdp.se3_relax.surrogate_weights`). One common scale then normalises them
(:func:`~relax.sdp.se3_relax.normalise`).

What it certifies: the polished point (the surrogate's local optimum reached from the
estimate) is the global optimum of the surrogate over every pose of the unknowns with
translations within ``radius``, whenever ``tight``; ``estimate_in_basin`` says whether the ML
estimate lies within its own Laplace 95 % region of it (its ``covariance``).
"""

from __future__ import annotations

import time

import numpy as np

from ..chain import Chain, ChainEstimate
from ..chain.calibrate import chain_data
from ..chain.kernel import ChainKernel
from ..chain.problem import stream_covariances
from ..se3 import inverse_transform
from ..so3 import hat
from .chain_lift import chain_lift
from .se3_lift import gram
from .se3_relax import SE3_TOL, length_unit, lifted_check, lifted_verdict, normalise
from .se3_verdict import basin_of

__all__ = ["certify_chain", "chain_weights", "chain_scales"]

#: The surrogate in words (``certify_chain(...)["surrogate"]``).
SURROGATE = (
    "sum_i ||R(left_i) - R(right_i)||_F^2 / (2 s_r,i^2) + |W_i (t(left_i) - t(right_i))|^2, "
    "s_r,i and W_i from the ML residual covariance at the estimate (every stream's noise, lever "
    "arms after the measured stream included)"
)


def chain_scales(estimate, noise=None):
    """Per-stream scales ``{name: (rad, m) or None}``: ``noise``, else the refiner's record."""
    if noise is None:
        noise = (estimate.diagnostics.get("noise") or {}).get("scales")
    if not noise:
        raise ValueError(
            "Expected `noise` (a mapping of stream to (sigma_r rad, sigma_t m)) or an estimate "
            "refined by relax.chain.refine_chain (diagnostics['noise']['scales']), got None"
        )
    return {k: None if v is None else (float(v[0]), float(v[1])) for k, v in noise.items()}


def _product(factors, streams, U, n):
    T = np.broadcast_to(np.eye(4), (n, 4, 4))
    for f in factors:
        F = np.asarray(streams[f.name], float) if f.known else U[f.name]
        T = T @ (inverse_transform(F) if f.inverted else F)
    return T


def chain_weights(chain, streams, Ts, scales):
    """Each measurement's surrogate weights (module docstring), before normalisation.

    Parameters
    ----------
    chain : relax.chain.Chain
    streams : mapping of str to ndarray, shape (n, 4, 4)
    Ts : ndarray, shape (k, 4, 4)
        The unknowns at which the weights are evaluated (the estimate).
    scales : mapping of str to (float, float) or None

    Returns
    -------
    rotation_sd : ndarray, shape (n,)
    translation_whitening : ndarray, shape (n, 3, 3)
    """
    S = chain.measured
    kernel = ChainKernel(chain, streams)
    Sigma = stream_covariances(kernel, Ts, streams, scales)
    side = next(s for s in (chain.left, chain.right) if any(f.name == S for f in s))
    k = next(j for j, f in enumerate(side) if f.name == S)
    cut = k if side[k].inverted else k + 1
    n, U = kernel.n, dict(zip(chain.unknowns, Ts, strict=True))
    # Linearised at the predicted S (as certify_se3 at the predicted B): S - S^ = S^ (exp(-r) - I)
    at = {**streams, S: kernel.predict(Ts)}
    R_pre = _product(side[:cut], at, U, n)[:, :3, :3]
    t_post = _product(side[cut:], at, U, n)[:, :3, 3]
    G = np.concatenate([-hat(t_post), np.broadcast_to(np.eye(3), (n, 3, 3))], axis=-1)
    rotation_sd = np.sqrt(np.trace(Sigma[:, :3, :3], axis1=1, axis2=2) / 3.0)
    chol = np.linalg.cholesky(G @ Sigma @ G.swapaxes(-1, -2))
    return rotation_sd, np.linalg.solve(chol, R_pre.swapaxes(-1, -2))


def certify_chain(
    data,
    chain,
    estimate,
    noise=None,
    constraints="redundant",
    tol=SE3_TOL,
    radius=10.0,
    max_evaluations=600,
):
    """Certificate of a chain's estimate for its SE(3) surrogate (module docstring).

    Parameters
    ----------
    data : ChainData, CalibrationData or dict of str to ndarray (n, 4, 4)
    chain : str or Chain
    estimate : ChainEstimate
        Typically :func:`relax.chain.calibrate_chain`'s (its noise record gives the weights,
        its covariance the basin).
    noise : mapping of str to (float, float), optional
        Per-stream (rad, m) scales; default the estimate's record.
    constraints : {"default", "redundant"}
    tol : float
        Relative gap accepted as tight.
    radius : float
        Workspace radius (m) within which the bound holds when the certificate matrix is not PSD.
    max_evaluations : int
        Evaluations the multiplier search may use.

    Returns
    -------
    dict
        The fields of :func:`relax.sdp.se3_relax.certify_se3` (``tight``, ``bound``, ``cost``,
        ``relative_gap``, ``reason``, ``estimate_in_basin``, ``distance_deg``/``_mm``,
        ``check_time_s``, ...) and ``chain``, ``lift_dim``.

    Raises
    ------
    ValueError
        A chain the lift does not serve (an inverted unknown, more than two unknowns on a side),
        an estimate of another chain, no noise scales.
    """
    t0 = time.perf_counter()
    data = chain_data(data)
    chain = Chain.parse(chain, streams=data.streams)
    if not isinstance(estimate, ChainEstimate) or Chain.parse(estimate.chain).equation != (
        chain.equation
    ):
        raise ValueError(
            f"Expected `estimate` to be a ChainEstimate of {chain.equation!r}, got "
            f"{getattr(estimate, 'chain', type(estimate).__name__)!r}"
        )
    streams = data.require(chain)
    lift = chain_lift(chain)
    A = lift.constraints(constraints)
    Ts0 = estimate.transforms
    scales = chain_scales(estimate, noise)
    sd, W, weight_scale = normalise(*chain_weights(chain, streams, Ts0, scales))
    L = length_unit(*Ts0)
    M = lift.residual_matrices(streams, L)
    M[:, :9] /= (np.sqrt(2.0) * sd)[:, None, None]
    M[:, 9:] = W @ M[:, 9:]
    M = M.reshape(-1, lift.dim)
    Q = gram(M)
    out, poses, state = lifted_check(
        Q,
        M,
        A,
        tuple(Ts0),
        L,
        lift.vector,
        lift.jacobian,
        radius,
        max_evaluations,
        t0,
        zmax=lift.zmax(L, radius),
    )
    cov = estimate.covariance

    def basin_at(optimum):
        if cov is None:
            return {"basin_mahalanobis": None, "basin_threshold": None, "estimate_in_basin": None}
        return basin_of(list(Ts0), optimum, cov)

    return lifted_verdict(
        out,
        poses,
        tuple(Ts0),
        state,
        scales,
        basin_at,
        tol,
        t0,
        chain=chain.equation,
        lift_dim=lift.dim,
        weight_scale=weight_scale,
        constraints=constraints,
        constraint_rows=int(A.shape[0]),
        radius_m=radius,
        surrogate=SURROGATE,
        optimum={u: np.asarray(T) for u, T in zip(chain.unknowns, poses, strict=True)},
    )
