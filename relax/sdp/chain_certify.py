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
:math:`\hat S^{-1}`). Its weights come from the refiner's residual covariance :math:`\Sigma_i`
(:func:`relax.chain.problem.stream_covariances`: every stream's scales, through the adjoints):
the rotation rows (the chordal :math:`\|\Delta R\|_F^2 = 2\theta^2` to second order) are
divided by :math:`\sqrt 2\,\sigma_{r,i}`, :math:`\sigma_{r,i}^2 = \mathrm{tr}\,
\Sigma_{i,\omega\omega}/3`; the translation rows are :math:`L_i^{-1}(R_{\mathrm{pre}}^\top
\Delta t - t_{\mathrm{post}}^\wedge\,\omega(\Delta R)) = -L_i^{-1}v` to first order, with
:math:`L_iL_i^\top = \Sigma_{i,vv}` and :math:`\omega(\Delta R)` read linearly off the
rotation rows (:func:`chain_weights`): the lever arm :math:`t_{\mathrm{post}}` of the rotation
error after S is taken out. Whitening :math:`\Delta t` by its marginal covariance instead
(which carries :math:`\omega` through the lever arm and counts it twice) moved the surrogate's
optimum off the ML estimate on ``"A X B Y = Z C W D"`` (S = B before Y): 29 of 40 sets at
n = 120 had the estimate in the optimum's basin, against 10 of 10 with the rows above. For
``"A X B = Y C Z"`` (S = B last on its side) the rows are those of
:func:`~relax.sdp.se3_relax.surrogate_weights` (tested). One common scale then normalises them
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


#: ``_VEE[k] @ vec(M)`` (row-major) is the k-th entry of ``vee((M - M^T) / 2)``.
_VEE = np.zeros((3, 9))
for _k, (_i, _j) in enumerate(((2, 1), (0, 2), (1, 0))):
    _VEE[_k, 3 * _i + _j], _VEE[_k, 3 * _j + _i] = 0.5, -0.5


def chain_weights(chain, streams, Ts, scales):
    r"""Each measurement's surrogate weights (module docstring), before normalisation.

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
    translation_rows : ndarray, shape (n, 3, 12)
        :math:`T_i` with :math:`T_i D_i` the whitened translation residual,
        :math:`L_i^{-1}(R_{\mathrm{pre}}^\top \Delta t`
        :math:`- t_{\mathrm{post}}^\wedge\,\omega(\Delta R))`
        (:math:`= -L_i^{-1} v` to first order, :math:`L_iL_i^\top = \Sigma_{i,vv}`,
        :math:`\omega(\Delta R) = -\mathrm{vee}(\mathrm{asym}(R_{\mathrm{pre}}^\top\Delta R\,
        R_{\mathrm{post}}^\top))`) on :math:`D_i` = (vec rotation difference, translation
        difference): the lever arm of the rotation after S taken out of the translation rows;
        :math:`[0,\ L_i^{-1}R_{\mathrm{pre}}^\top]` when S is last on its side (A X B = Y C Z:
        :func:`~relax.sdp.se3_relax.surrogate_weights`).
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
    post = _product(side[cut:], at, U, n)
    rotation_sd = np.sqrt(np.trace(Sigma[:, :3, :3], axis1=1, axis2=2) / 3.0)
    # omega = -vee(asym(R_pre^T dR R_post^T)): vec(P^T dR Q^T) = kron(P^T, Q) vec(dR), row-major
    E = -_VEE @ np.einsum("nba,ndc->nadbc", R_pre, post[:, :3, :3]).reshape(n, 9, 9)
    T = np.concatenate([-hat(post[:, :3, 3]) @ E, R_pre.swapaxes(-1, -2)], axis=-1)
    chol = np.linalg.cholesky(Sigma[:, 3:, 3:])
    return rotation_sd, np.linalg.solve(chol, T)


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
    M[:, 9:] = W @ M  # before the rotation rows are scaled: W reads them unweighted
    M[:, :9] /= (np.sqrt(2.0) * sd)[:, None, None]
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
